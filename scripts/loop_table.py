#!/usr/bin/env python3
"""The simulation-loop table of docs/loop.md: per load case, three meshes through CalculiX on the same deck.

Usage: scripts/loop_table.py --bin target/release/quadmesh --out DIR CASE.json:DECK.inp[:MIN_SJ] [...]

Rows per case:
- gmsh frontal: Gmsh's frontal-Delaunay for quads with blossom recombination and subdivision into all quads
  (scripts/gmsh_reference.py's model and options) at the request's h; written as mesh.inp with the same set
  names as quadmesh's deck (all, and per request group <name> / <name>_surf, each mesh boundary edge in the group
  of the input edge nearest its middle), run with the deck exactly as `quadmesh loop` prepares it;
- quadcover: the plain mesh of the initial section (`quadmesh loop`'s iteration 0);
- loop: `quadmesh loop`'s final iteration.
Each row: finished (the solver's word), load fraction reached, the worst deformed min SJ over the converged
increments and its increment, iterations, total time (meshing + solver). Prints a markdown table.
"""
import argparse
import json
import os
import re
import subprocess
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(HERE, "..", "tests", "clients"))
import gmsh_reference  # noqa: E402
from check_loop import dat_increments, min_sj  # noqa: E402 - the CI check's readers, one copy


def total_time(deck):
    total, lines = 0.0, deck.splitlines()
    for i, line in enumerate(lines):
        if line.strip().upper().startswith("*STATIC"):
            f = lines[i + 1].split(",") if i + 1 < len(lines) else []
            total += float(f[1]) if len(f) > 1 else 1.0
    return total


def gmsh_mesh(req, h):
    import gmsh
    gmsh.initialize(["-noenv"])
    try:
        gmsh_reference.set_options(gmsh, "frontal", h, 1.0)
        gmsh_reference.build_model(gmsh, req["geometry"], h)
        gmsh.model.mesh.generate(2)
        ntags, coords, _ = gmsh.model.mesh.getNodes()
        V = np.asarray(coords, float).reshape(-1, 3)[:, :2]
        index = {int(t): i for i, t in enumerate(ntags)}
        quads = []
        types, _, enodes = gmsh.model.mesh.getElements(2)
        for t, en in zip(types, enodes):
            if t != 3:
                raise RuntimeError(f"gmsh left element type {t}")
            quads += [[index[int(v)] for v in en[k:k + 4]] for k in range(0, len(en), 4)]
    finally:
        gmsh.finalize()
    used = sorted({v for q in quads for v in q})
    renum = {v: i for i, v in enumerate(used)}
    Q = np.array([[renum[v] for v in q] for q in quads])
    V = V[used]
    # counter-clockwise
    for q in Q:
        p = V[q]
        if sum(p[k][0] * p[(k + 1) % 4][1] - p[(k + 1) % 4][0] * p[k][1] for k in range(4)) < 0:
            q[:] = q[::-1]
    return V, Q


def seg_dist(p, a, b):
    d = b - a
    t = np.clip(np.dot(p - a, d) / max(np.dot(d, d), 1e-300), 0, 1)
    return np.linalg.norm(p - (a + t * d))


def gmsh_inp(req, V, Q):
    g = req["geometry"]
    loops = [np.array(g["outer"], float)] + [np.array(r, float) for r in g.get("holes", [])]
    count = {}
    for e, q in enumerate(Q):
        for k in range(4):
            key = tuple(sorted((q[k], q[(k + 1) % 4])))
            count.setdefault(key, []).append((e, k))
    groups = {grp["name"]: (grp["loop"], set(grp["edges"])) for grp in g.get("groups", [])}
    faces = {name: [] for name in groups}
    for key, owners in count.items():
        if len(owners) != 1:
            continue
        e, k = owners[0]
        mid = (V[key[0]] + V[key[1]]) / 2
        best = None
        for li, ring in enumerate(loops):
            for j in range(len(ring)):
                d = seg_dist(mid, ring[j], ring[(j + 1) % len(ring)])
                if best is None or d < best[0]:
                    best = (d, li, j)
        for name, (loop, edges) in groups.items():
            if best[1] == loop and best[2] in edges:
                faces[name].append((e, k))
    out = ["*NODE"] + [f"{i + 1}, {p[0]:.12g}, {p[1]:.12g}" for i, p in enumerate(V)]
    out += ["*ELEMENT, TYPE=CPE4, ELSET=all"] + [f"{e + 1}, " + ", ".join(str(v + 1) for v in q) for e, q in enumerate(Q)]
    out += ["*NSET, NSET=all, GENERATE", f"1, {len(V)}, 1"]
    for name, fl in faces.items():
        nodes = sorted({int(Q[e][kk]) + 1 for e, k in fl for kk in (k, (k + 1) % 4)})
        out.append(f"*NSET, NSET={name}")
        out += [", ".join(map(str, nodes[i:i + 16])) for i in range(0, len(nodes), 16)]
        els = sorted({e + 1 for e, _ in fl})
        out.append(f"*ELSET, ELSET={name}")
        out += [", ".join(map(str, els[i:i + 16])) for i in range(0, len(els), 16)]
        out.append(f"*SURFACE, NAME={name}_surf, TYPE=ELEMENT")
        out += [f"{e + 1}, S{k + 1}" for e, k in fl]
    return "\n".join(out) + "\n"


def gmsh_row(req, deck_text, work):
    os.makedirs(work, exist_ok=True)
    h = req["options"]["target_edge_length"]
    t0 = time.time()
    V, Q = gmsh_mesh(req, h)
    open(os.path.join(work, "mesh.inp"), "w").write(gmsh_inp(req, V, Q))
    deck = re.sub(r"(?im)^\*END STEP", "*NODE PRINT, NSET=all\nU\n*END STEP", deck_text)
    open(os.path.join(work, "analysis.inp"), "w").write(deck)
    p = subprocess.run(["ccx", "-i", "analysis"], cwd=work, capture_output=True, text=True)
    log = p.stdout + p.stderr
    finished = p.returncode == 0 and "Job finished" in log and "*ERROR" not in log
    incs = dat_increments(os.path.join(work, "analysis.dat"), len(V))
    sj = [min_sj(V + U, Q) for _, U in incs]
    worst = int(np.argmin(sj)) if sj else None
    return {
        "mesh": "gmsh frontal", "quads": len(Q), "finished": finished,
        "fraction": incs[-1][0] / total_time(deck_text) if incs else 0.0,
        "worst_sj": sj[worst] if sj else None, "worst_increment": worst + 1 if sj else None,
        "iterations": 1, "seconds": time.time() - t0,
    }


def loop_rows(binary, case, deck, work, min_sj):
    t0 = time.time()
    p = subprocess.run([binary, "loop", case, "--analysis", deck, "--out", work, "--min-sj", str(min_sj)],
                       capture_output=True, text=True)
    sys.stderr.write(p.stderr)
    r = json.load(open(os.path.join(work, "report.json")))
    its = r["iterations"]
    first, last = its[0], next(it for it in its if it["dir"] == r["final"])

    def row(name, it, n, seconds):
        return {"mesh": name, "quads": it["quads"], "finished": it["solver_finished"], "fraction": it["fraction"],
                "worst_sj": it["worst_sj"], "worst_increment": it["worst_increment"], "iterations": n,
                "seconds": seconds}
    return [row("quadcover (plain)", first, 1, first["seconds"]),
            row("quadmesh loop", last, len(its), time.time() - t0)]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("cases", nargs="+", help="REQUEST.json:DECK.inp")
    a = ap.parse_args()
    rows = []
    gmsh_done = {}
    for c in a.cases:
        case, deck, *rest = c.split(":")
        min_sj = float(rest[0]) if rest else 0.3
        name = os.path.splitext(os.path.basename(deck))[0]
        req = json.load(open(case))
        work = os.path.join(a.out, f"{name}_sj{min_sj}")
        if deck not in gmsh_done:
            gmsh_done[deck] = gmsh_row(req, open(deck).read(), os.path.join(work, "gmsh"))
            rows.append((name, gmsh_done[deck]))
        rows += [(f"{name} (--min-sj {min_sj})", r)
                 for r in loop_rows(os.path.abspath(a.bin), case, deck, os.path.join(work, "loop"), min_sj)]
        print(f"{name} done", file=sys.stderr)
    print("| case | mesh | quads | finished | load reached | worst min SJ (increment) | iterations | time |")
    print("|---|---|---|---|---|---|---|---|")
    for name, r in rows:
        w = "-" if r["worst_sj"] is None else f"{r['worst_sj']:.3f} ({r['worst_increment']})"
        print(f"| {name} | {r['mesh']} | {r['quads']} | {'yes' if r['finished'] else 'no'} | {r['fraction']:.2f} | "
              f"{w} | {r['iterations']} | {r['seconds']:.0f} s |")


if __name__ == "__main__":
    main()
