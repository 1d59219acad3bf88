#!/usr/bin/env python3
"""Run CalculiX (ccx) on the Abaqus decks quadmesh writes and check the answers.

Usage: python3 tests/clients/check_ccx.py QUADMESH_BINARY WORKDIR

For each case the script meshes a request with `quadmesh mesh REQUEST -o mesh.inp` (and `-o mesh.json`), builds an
analysis deck that `*INCLUDE`s the mesh deck, runs `ccx`, and checks that it finished, that every increment of
the step converged at its first attempt (the .sta file), and the reaction force (`*NODE PRINT, TOTALS=ONLY`):

1. linear, exact: the square 100 x 100 (tests/data/shapes/square), plane strain (CPE4 and CPE8), E = 210000,
   nu = 0.3, thickness 1; bottom edge u_y = 0 (one corner also u_x = 0), top edge u_y = -0.1 (strain -0.001),
   sides free. The stress is uniform (sigma_x = 0, eps_z = 0, sigma_y = E / (1 - nu^2) eps_y), which both
   element orders reproduce exactly (patch test), so the bottom reaction must be E / (1 - nu^2) * 0.001 * 100 * 1
   = 23076.92 to 1e-6.
2. linear, a shared shape: plate_holes (160 x 100 with holes), same load, order 1 and 2: the reactions agree within
   LINEAR_ORDER_TOL and lie below the solid plate's E / (1 - nu^2) * 0.001 * 160 (holes only remove stiffness).
3. large deformation: bumper_block's quadcover mesh (tests/data/deform/bumper_block.json without its steps,
   target_edge_length 0.8), plane strain, *HYPERELASTIC, NEO HOOKE (C10 = 0.5, D1 = 0.2: mu = 1, K = 10),
   *STEP, NLGEOM; bottom edge (y = 0) fixed, the flat top (y = 12) moved down 3.6 (30 % of the height) with u_x = 0.
   Order 1 and 2 reactions agree within HYPER_ORDER_TOL, both lie between two 1D models of the block, and order 2
   is within HYPER_REF_TOL of the converged value HYPER_REF (see hyper_bracket and the constants).

The bottom and top node sets are the deck's `outer` node set restricted by coordinate (y = min / y = max) and read
with meshio; the deck defines no side sets. Prints PASS/FAIL lines and "N passed, M failed"; exits 1 on failure.
"""

import json
import os
import shutil
import subprocess
import sys
import time

import numpy as np
import meshio
import meshio.abaqus._abaqus as meshio_abaqus

from checks import RESULTS, register_abaqus_types  # noqa: E402 - beside this script
from checks import check as _check  # noqa: E402

register_abaqus_types(meshio_abaqus)

E, NU = 210000.0, 0.3
STRAIN = 0.001
# Order 1 and order 2 reactions of the coarse plate_holes mesh differ by the discretisation error only.
LINEAR_ORDER_TOL = 0.05
# The neo-Hookean compression at 30 %, h = 0.8 (344 quads). Top reaction (order 1, order 2) at h = 1.6 / 0.8 / 0.5:
# 16.1 / 19.3 / 19.8 and 20.3 / 20.4 / 20.3: order 2 has converged, order 1 approaches it from below (and at h = 1.6
# its top set, the outer nodes at y = 12, is 3 nodes against 7). At h = 0.8 they differ by 5 %.
HYPER_H = 0.8
HYPER_ORDER_TOL = 0.10
HYPER_LAMBDA = 0.7
# The converged top reaction: order 2 at h = 1.6 / 0.8 / 0.5 gives 18.89 / 20.39 / 20.26 (order 1: 14.53 / 19.36 /
# 19.84), so order 2 at h = 0.8 is within 0.6 % of the finest; 3 % leaves room for another quad layout at h = 0.8
# and nothing for a mesh whose elements distort the answer.
HYPER_REF = 20.26
HYPER_REF_TOL = 0.03
C10, D1 = 0.5, 0.2


def neo_hooke_nominal(lam1):
    """Compressible plane-strain neo-Hooke (CalculiX: U = C10 (I1bar - 3) + (J - 1)^2 / D1), stretched lam1 along y
    with the lateral stress zero: the lateral stretch by bisection, then |P_yy| = |sigma_yy| J / lam1."""
    mu, k = 2 * C10, 2 / D1
    lam1 = np.asarray(lam1, dtype=float)

    def sigma(l1, l2):
        j = l1 * l2
        i1 = l1 * l1 + l2 * l2 + 1
        c = mu * j ** (-5.0 / 3.0)
        return c * (l1 * l1 - i1 / 3) + k * (j - 1), c * (l2 * l2 - i1 / 3) + k * (j - 1), j

    lo, hi = np.full_like(lam1, 0.5), np.full_like(lam1, 3.0)
    for _ in range(80):  # sigma_xx grows with the lateral stretch
        mid = (lo + hi) / 2
        pos = sigma(lam1, mid)[1] > 0
        hi, lo = np.where(pos, mid, hi), np.where(pos, lo, mid)
    s1, _, j = sigma(lam1, (lo + hi) / 2)
    return -s1 * j / lam1


def hyper_bracket():
    """The top reaction of the bumper block (16 wide, 8 high, then quarter circles r = 4 up to the flat top 8
    wide at y = 12) compressed to lambda = 0.7, between two 1D models with the exact homogeneous nominal stress:
    - low: only the column under the flat top carries the load, its ends free to slide: 8 P(0.7). The real block
      holds that column and more material, and its ends are bonded, which only stiffens it;
    - high: every horizontal slice is compressed evenly over its whole width w(y) (16 below y = 8, 8 + 2 sqrt(16 -
      (y - 8)^2) above), the force F = P(lambda(y)) w(y) the same in each, the shortening 3.6. A slice's
      outer material under the free quarter circles carries less than that, so this is the stiffer one."""
    lam = np.linspace(0.3, 0.999, 4000)
    p = neo_hooke_nominal(lam)  # decreasing in lam
    y = np.linspace(0.0, 12.0, 2401)
    w = np.where(y <= 8, 16.0, 8 + 2 * np.sqrt(np.clip(16 - (y - 8) ** 2, 0, None)))

    def shortening(force):
        lam_y = np.interp(force / w, p[::-1], lam[::-1])
        return np.trapezoid(1 - lam_y, y)

    lo, hi = 1e-3, float(p[0]) * 8
    for _ in range(80):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if shortening(mid) < 12 * (1 - HYPER_LAMBDA) else (lo, mid)
    return 8 * float(neo_hooke_nominal(HYPER_LAMBDA)), (lo + hi) / 2


def check(label, ok, detail=""):
    return _check(label, ok, detail, always=True)


def mesh(binary, request, work, tag):
    req = os.path.join(work, f"{tag}.request.json")
    with open(req, "w") as f:
        json.dump(request, f)
    deck, answer = os.path.join(work, f"{tag}.mesh.inp"), os.path.join(work, f"{tag}.mesh.json")
    for out in (deck, answer):
        subprocess.run([binary, "mesh", req, "-o", out], check=True, capture_output=True)
    with open(answer) as f:
        return deck, json.load(f)


def edge_sets(deck, tol):
    """Node ids (1-based) of the `outer` set at the lowest and at the highest y."""
    m = meshio.read(deck, file_format="abaqus")
    outer = np.asarray(m.point_sets["outer"])
    y = m.points[outer, 1]
    bottom = outer[np.abs(y - y.min()) <= tol] + 1
    top = outer[np.abs(y - y.max()) <= tol] + 1
    x = m.points[bottom - 1, 0]
    return sorted(bottom.tolist()), sorted(top.tolist()), int(bottom[np.argmin(x)])


def nset(name, ids):
    lines = [f"*NSET, NSET={name}"]
    for i in range(0, len(ids), 16):
        lines.append(", ".join(str(v) for v in ids[i:i + 16]))
    return "\n".join(lines) + "\n"


def run_ccx(work, job, text):
    with open(os.path.join(work, f"{job}.inp"), "w") as f:
        f.write(text)
    t = time.time()
    env = dict(os.environ, OMP_NUM_THREADS="1", CCX_NPROC_EQUATION_SOLVER="1")
    p = subprocess.run(["ccx", "-i", job], cwd=work, capture_output=True, text=True, env=env, timeout=120)
    log = p.stdout + p.stderr
    ok = p.returncode == 0 and "Job finished" in log and "*ERROR" not in log
    check(f"ccx {job}: finished", ok, f"{time.time() - t:.1f} s" + ("" if ok else "; " + log[-600:]))
    return ok


def increments(work, job):
    """(attempt, total time) of every converged increment in the .sta file."""
    rows = []
    for line in open(os.path.join(work, f"{job}.sta")):
        f = line.split()
        if len(f) >= 7 and f[0].isdigit() and f[1].isdigit():
            rows.append((int(f[2].rstrip("U")), float(f[5])))
    return rows


def total_force(work, job, setname):
    """The last `total force (fx,fy,fz) for set NAME` of the .dat file: [fx, fy, fz]."""
    lines = open(os.path.join(work, f"{job}.dat")).read().splitlines()
    last = None
    for i, line in enumerate(lines):
        if "total force" in line and f"set {setname.upper()}" in line:
            for nxt in lines[i + 1:]:
                if nxt.strip():
                    last = [float(v) for v in nxt.split()]
                    break
    return last


def converged(work, job, want_time=1.0):
    inc = increments(work, job)
    ok = bool(inc) and all(a == 1 for a, _ in inc) and abs(inc[-1][1] - want_time) < 1e-9
    check(f"ccx {job}: every increment converged at its first attempt, total time 1", ok,
          f"{len(inc)} increments" + ("" if ok else f": {inc}"))


def linear_deck(mesh_deck, bottom, top, fix_x, disp):
    return (
        f"*INCLUDE, INPUT={os.path.basename(mesh_deck)}\n"
        + nset("bottom", bottom) + nset("top", top)
        + "*MATERIAL, NAME=steel\n*ELASTIC\n"
        + f"{E}, {NU}\n"
        + "*SOLID SECTION, ELSET=all, MATERIAL=steel\n1.\n"
        + "*STEP\n*STATIC\n*BOUNDARY\n"
        + f"bottom, 2, 2, 0.\n{fix_x}, 1, 1, 0.\ntop, 2, 2, {disp}\n"
        + "*NODE PRINT, NSET=bottom, TOTALS=ONLY\nRF\n*END STEP\n"
    )


def linear_case(binary, work, shape, h, order):
    req = json.load(open(f"tests/data/shapes/{shape}.json"))
    req.setdefault("options", {}).update({"target_edge_length": h, "order": order})
    tag = f"{shape}_o{order}"
    deck, ans = mesh(binary, req, work, tag)
    v = np.array(ans["vertices"])
    height = v[:, 1].max() - v[:, 1].min()
    bottom, top, fix = edge_sets(deck, 1e-9 * height)
    job = f"{tag}_linear"
    if not run_ccx(work, job, linear_deck(deck, bottom, top, fix, -STRAIN * height)):
        return None, ans
    converged(work, job)
    rf = total_force(work, job, "bottom")
    return (rf[1] if rf else None), ans


def hyper_case(binary, work, order):
    req = json.load(open("tests/data/deform/bumper_block.json"))
    req.pop("steps", None)
    req["options"] = {"target_edge_length": HYPER_H, "order": order}
    tag = f"bumper_o{order}"
    deck, ans = mesh(binary, req, work, tag)
    check(f"{tag}: quadcover mesh", ans["diagnostics"]["algorithm"] == "quadcover",
          f"{len(ans['quads'])} quads, {ans['diagnostics']['algorithm']}")
    bottom, top, _ = edge_sets(deck, 1e-6)
    height = 12.0
    text = (
        f"*INCLUDE, INPUT={os.path.basename(deck)}\n" + nset("bottom", bottom) + nset("top", top)
        + "*MATERIAL, NAME=rubber\n*HYPERELASTIC, NEO HOOKE\n0.5, 0.2\n"
        + "*SOLID SECTION, ELSET=all, MATERIAL=rubber\n1.\n"
        + "*STEP, NLGEOM, INC=200\n*STATIC\n0.05, 1., 1e-6, 0.05\n*BOUNDARY\n"
        + f"bottom, 1, 2, 0.\ntop, 1, 1, 0.\ntop, 2, 2, {-0.3 * height}\n"
        + "*NODE PRINT, NSET=top, TOTALS=ONLY\nRF\n*END STEP\n"
    )
    job = f"{tag}_neohooke"
    if not run_ccx(work, job, text):
        return None
    converged(work, job)
    rf = total_force(work, job, "top")
    return rf[1] if rf else None


def main(argv):
    if len(argv) != 3:
        print(__doc__.strip().splitlines()[2])
        return 2
    binary, work = os.path.abspath(argv[1]), argv[2]
    if shutil.which("ccx") is None:
        print("FAIL ccx not found (apt-get install calculix-ccx)")
        return 2
    os.makedirs(work, exist_ok=True)
    start = time.time()

    exact = E / (1 - NU * NU) * STRAIN * 100.0 * 1.0
    for order in (1, 2):
        r, _ = linear_case(binary, work, "square", 25.0, order)
        check(f"square order {order}: bottom reaction = E/(1-nu^2) eps W t = {exact:.4f}",
              r is not None and abs(r - exact) <= 1e-6 * exact, f"{r}")

    r = {}
    for order in (1, 2):
        r[order], ans = linear_case(binary, work, "plate_holes", 12.0, order)
        print(f"     plate_holes order {order}: {len(ans['quads'])} quads, reaction {r[order]}")
    solid = E / (1 - NU * NU) * STRAIN * 160.0
    if check("plate_holes: reactions of both orders", None not in r.values()):
        check(f"plate_holes: order 1 and 2 reactions within {LINEAR_ORDER_TOL:.0%}",
              abs(r[1] - r[2]) <= LINEAR_ORDER_TOL * abs(r[2]), f"{r[1]:.2f} vs {r[2]:.2f}")
        check(f"plate_holes: 0 < reaction < solid plate {solid:.1f}", all(0 < x < solid for x in r.values()))

    hr = {order: hyper_case(binary, work, order) for order in (1, 2)}
    lo, hi = hyper_bracket()
    print(f"     bumper top reactions (order 1, 2): {hr[1]}, {hr[2]}; 1D models [{lo:.2f}, {hi:.2f}]")
    if check("bumper: reactions of both orders", None not in hr.values()):
        check(f"bumper: order 1 and 2 reactions within {HYPER_ORDER_TOL:.0%}",
              abs(hr[1] - hr[2]) <= HYPER_ORDER_TOL * abs(hr[2]), f"{hr[1]:.3f} vs {hr[2]:.3f}")
        check(f"bumper: top reaction compressive (RF_y < 0), |RF_y| between the 1D models [{lo:.2f}, {hi:.2f}]",
              all(lo <= -x <= hi for x in hr.values()))
        check(f"bumper: order 2 |RF_y| within {HYPER_REF_TOL:.0%} of the converged {HYPER_REF}",
              abs(-hr[2] - HYPER_REF) <= HYPER_REF_TOL * HYPER_REF, f"{-hr[2]:.3f}")
    passed = sum(RESULTS)
    print(f"{passed} passed, {len(RESULTS) - passed} failed ({time.time() - start:.1f} s)")
    return 1 if passed != len(RESULTS) else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
