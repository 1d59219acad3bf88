"""The pass/fail bookkeeping the client check scripts share (check_formats.py, check_fem.py, check_ccx.py) and the
Abaqus element names meshio 5.3.5 does not know."""

RESULTS = []


def check(label, ok, detail="", always=False):
    """One PASS/FAIL line; `detail` follows a failure (or every line with `always`)."""
    ok = bool(ok)
    RESULTS.append(ok)
    if always:
        print(f"{'PASS' if ok else 'FAIL'} {label}" + (f" ({detail})" if detail else ""))
    else:
        print(f"{'PASS' if ok else 'FAIL'} {label}" + (f": {detail}" if detail and not ok else ""))
    return ok


def guarded(label, fn):
    """Run a group of checks; an exception inside counts as one failure."""
    try:
        fn()
    except Exception as exc:  # noqa: BLE001 - any reader error is a failed check
        check(label, False, f"{type(exc).__name__}: {exc}")


def summary():
    """Prints "N passed, M failed"; the exit code: 1 on a failure or when nothing was checked."""
    passed = sum(RESULTS)
    failed = len(RESULTS) - passed
    print(f"{passed} passed, {failed} failed")
    return 1 if failed or not RESULTS else 0


def register_abaqus_types(meshio_abaqus):
    """meshio 5.3.5 reads CPS4 but not CPE4 / CAX4 (quad) nor the 8-node CPE8 / CPS8 / CAX8 (quad8)."""
    for name in ("CPE4", "CAX4"):
        meshio_abaqus.abaqus_to_meshio_type.setdefault(name, "quad")
    for name in ("CPE8", "CPS8", "CAX8"):
        meshio_abaqus.abaqus_to_meshio_type.setdefault(name, "quad8")
