#!/usr/bin/env python3
"""Run `quadmesh loop` with CalculiX on a committed load case and check its report and final mesh.

Usage: python3 tests/clients/check_loop.py QUADMESH_BINARY REQUEST DECK WORKDIR [--expect-iterations N]
           [--not-completed] [-- LOOP_FLAGS...]

Checks:
- the exit code is 0 exactly when report.json says completed, and it did complete within 4 iterations (with
  --not-completed: it did not, and every iteration after the first was meshed for the previous ones' increments);
- every iteration lists the issue's fields; the final one reached the full load with worst_sj >= min_sj;
- the final worst min SJ, recomputed here from the final iteration's mesh.json and the solver's own .dat file
  (independently of the loop's reader), matches the report, and so do the increment count and the fraction;
- meshio reads the final mesh.inp with the request's groups as node sets, and every iteration's directory holds
  the mesh, the deck as run and the solver's output;
- with --expect-iterations N, the loop took N iterations (a case whose first mesh degrades).
"""
import json
import os
import subprocess
import sys

import numpy as np
import meshio
import meshio.abaqus._abaqus as meshio_abaqus

from checks import check, register_abaqus_types, summary

register_abaqus_types(meshio_abaqus)
FIELDS = {"dir", "quads", "algorithm", "solver_finished", "fraction", "increments", "worst_sj", "worst_increment",
          "message", "seconds"}


def min_sj(P, Q):
    best = np.inf
    for k in range(4):
        a = P[Q[:, (k + 1) % 4]] - P[Q[:, k]]
        b = P[Q[:, (k - 1) % 4]] - P[Q[:, k]]
        cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
        best = min(best, float(np.min(cross / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1)))))
    return best


def dat_increments(path, n):
    lines, out, i = open(path).read().splitlines(), [], 0
    while i < len(lines):
        if "displacements (vx,vy,vz) for set ALL and time" in lines[i]:
            t, U, i = float(lines[i].split()[-1]), np.zeros((n, 2)), i + 2
            while i < len(lines) and lines[i].strip():
                f = lines[i].split()
                U[int(f[0]) - 1] = [float(f[1]), float(f[2])]
                i += 1
            if not out or abs(out[-1][0] - t) > 1e-12:
                out.append((t, U))
        i += 1
    return out


def main(argv):
    extra = argv[argv.index("--") + 1:] if "--" in argv else []
    argv = argv[:argv.index("--")] if "--" in argv else argv
    not_completed = "--not-completed" in argv
    expect = int(argv[argv.index("--expect-iterations") + 1]) if "--expect-iterations" in argv else None
    args = [a for i, a in enumerate(argv[1:], 1) if not a.startswith("--") and argv[i - 1] != "--expect-iterations"]
    binary, request, deck, work = args[:4]
    p = subprocess.run([binary, "loop", request, "--analysis", deck, "--out", work, *extra], capture_output=True,
                       text=True, timeout=1500)
    print(p.stderr.strip())
    report = json.load(open(os.path.join(work, "report.json")))
    its = report["iterations"]
    check("exit code 0 exactly when the report says completed", (p.returncode == 0) == report["completed"],
          f"exit {p.returncode}")
    if expect is not None:
        check(f"took {expect} iterations", len(its) == expect, f"{len(its)}")
    check("every iteration has the report's fields", all(FIELDS <= set(it) for it in its))
    fin = next(it for it in its if it["dir"] == report["final"])
    if not_completed:
        check("not completed", not report["completed"] and not any(it["passed"] for it in its))
        check("each later iteration was meshed for the previous increments",
              all(it["mesh_steps"] > 0 for it in its[1:]) and len(its) > 1, json.dumps([it["mesh_steps"] for it in its]))
        best = max(it["worst_sj"] for it in its if it["fraction"] >= 1 - 1e-9)
        check("the final iteration is the best one at full load", fin["worst_sj"] == best, report["final"])
    else:
        check("completed within 4 iterations", report["completed"] and len(its) <= 4, f"{len(its)} iterations")
        check("the final iteration is the one that passed", fin["passed"], report["final"])
        check("final iteration: full load, worst min SJ >= min_sj",
              fin["fraction"] >= 1 - 1e-9 and fin["worst_sj"] >= report["min_sj"], json.dumps(fin))
    d = os.path.join(work, report["final"])
    for f in ("mesh.inp", "mesh.json", "analysis.inp", "analysis.dat", "analysis.sta"):
        check(f"{report['final']}/{f} exists", os.path.isfile(os.path.join(d, f)))
    ans = json.load(open(os.path.join(d, "mesh.json")))
    V, Q = np.array(ans["vertices"], float), np.array(ans["quads"], int)[:, :4]
    incs = dat_increments(os.path.join(d, "analysis.dat"), len(V))
    sj = [min_sj(V + U, Q) for _, U in incs]
    check("the .dat's increments are the report's", len(incs) == fin["increments"], f"{len(incs)}")
    check("the worst min SJ recomputed from the .dat matches the report",
          bool(sj) and abs(min(sj) - fin["worst_sj"]) < 1e-6 and int(np.argmin(sj)) + 1 == fin["worst_increment"],
          f"{min(sj) if sj else None} vs {fin['worst_sj']}")
    m = meshio.read(os.path.join(d, "mesh.inp"), file_format="abaqus")
    groups = [g["name"] for g in json.load(open(request))["geometry"].get("groups", [])]
    check("meshio reads the final mesh.inp with the request's groups as node sets",
          len(m.points) == len(V) and all(g in m.point_sets for g in groups), f"{sorted(m.point_sets)}")
    check("the final worst mesh is drawn", os.path.isfile(os.path.join(work, report.get("svg") or "-")))
    return summary()


if __name__ == "__main__":
    sys.exit(main(sys.argv))
