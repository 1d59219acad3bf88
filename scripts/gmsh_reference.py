#!/usr/bin/env python3
"""Gmsh reference figures on the 30 development shapes (tests/data/shapes/*.json), two ways, measured with
tests/tools/quality.py: the table the README's Gmsh columns come from.

Usage: python3 scripts/gmsh_reference.py [--out tests/data/gmsh_reference.csv] [--shapes DIR] [--only NAME ...]
       [--repeat 3]

Methods
  quadqs     Mesh.Algorithm 11 (quasi-structured quad). Uniform size: Mesh.MeshSizeMax = f * h with the point
             sizes, the curvature and the boundary extension off. QuadQS ends in a subdivision of its own, so
             f = 1 gives about 4x area/h^2 quads; f is tuned per shape so that quads / (area / h^2) falls within
             0.9-1.1 (see tune_factor; at most MAX_TUNE meshings, the closest one kept if none lands inside).
  frontal    exactly scripts/gmsh_quad.py (the `quadmesh bench --scale` comparison): Frontal-Delaunay for quads
             (Mesh.Algorithm 8), recombination (Mesh.RecombinationAlgorithm 1), one subdivision step
             (Mesh.SubdivisionAlgorithm 1), Mesh.MeshSizeMax = 2 h, point sizes / curvature / extension off.
             Not tuned: its quads_rel is what that script meshes.

Both: the geometry of scripts/gmsh_quad.py (gmsh.model.geo, one point per input vertex, one line per edge, one
curve loop per ring, a plane surface with the holes); feature polylines (none in the 30 shapes today) are
embedded curves, a feature end on a boundary edge splits that edge. General.NumThreads 1. h is the request's
options.target_edge_length, or sqrt(area / 1000) as the service does when it is absent.

ms: gmsh.model.mesh.generate(2) only (for frontal it includes the recombination and the subdivision), the
median of --repeat runs at the final size, each in a fresh process (see mesh_once); cpu_ms the same runs' process
CPU time (single-threaded, so the figure to compare on a loaded machine). The quality figures are the first
run's; quads_runs and min_sj_runs list every run's (QuadQS is not reproducible run to run, see mesh_once).

Quality (tests/tools/quality.py quad_quality, with the shape's polygon and h): min_sj = sj_min,
irregular = irr_interior + irr_boundary, hausdorff_rel, quads_rel = quads / (area / h^2),
max_edge_ratio = edge_ratio_max; valid = the generate did not fail, quads > 0, no triangle left and no
inverted quad (scaled Jacobian <= 0). Summary medians are over the shapes that produced a mesh.

Exits 3 when gmsh cannot be imported (pip install gmsh; the wheel needs libglu1-mesa libgl1 libopengl0 libglx0
libxcursor1 libxft2 libxinerama1 even headless).
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests" / "tools"))
from quality import polygon_area, quad_quality  # noqa: E402

MAX_TUNE = 8           # QuadQS meshings spent on the size factor at most
BAND = (0.9, 1.1)      # accepted quads / (area / h^2)
START_FACTOR = 2.0     # QuadQS's own subdivision: f = 2 gives about area/h^2 quads
F_RANGE = (1.0, 8.0)   # Mesh.MeshSizeMax between h and 8 h
COLUMNS = ["shape", "method", "quads", "quads_rel", "min_sj", "irregular", "hausdorff_rel", "max_edge_ratio",
           "valid", "ms", "cpu_ms", "size_factor", "triangles", "inverted", "quads_runs", "min_sj_runs", "gmsh"]


def open_ring(ring):
    ring = [(float(p[0]), float(p[1])) for p in ring]
    if len(ring) > 1 and ring[0] == ring[-1]:
        ring = ring[:-1]
    return ring


def _on_segment(p, a, b, tol):
    """Parameter t in (0, 1) of p's projection when p lies within tol of segment ab's interior, else None."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    l2 = dx * dx + dy * dy
    if l2 == 0:
        return None
    t = ((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / l2
    if t <= 0 or t >= 1:
        return None
    qx, qy = a[0] + t * dx, a[1] + t * dy
    return t if math.hypot(p[0] - qx, p[1] - qy) <= tol else None


def build_model(gmsh, geom, h):
    """scripts/gmsh_quad.py's geometry, plus feature polylines as embedded curves."""
    rings = [open_ring(geom["outer"])] + [open_ring(r) for r in geom.get("holes", [])]
    features = [[(float(p[0]), float(p[1])) for p in f] for f in geom.get("features", [])]
    xs = [p[0] for p in rings[0]]
    ys = [p[1] for p in rings[0]]
    tol = 1e-9 * math.hypot(max(xs) - min(xs), max(ys) - min(ys))
    # a feature end on a boundary edge's interior becomes a vertex of that ring
    for f in features:
        for end in (f[0], f[-1]):
            for ring in rings:
                for i in range(len(ring)):
                    if _on_segment(end, ring[i], ring[(i + 1) % len(ring)], tol) is not None:
                        ring.insert(i + 1, end)
                        break
                else:
                    continue
                break
    gmsh.model.add("case")
    geo = gmsh.model.geo
    tags = {}  # coordinates -> point tag, so features reuse boundary points

    def point(p):
        for q, t in tags.items():
            if math.hypot(p[0] - q[0], p[1] - q[1]) <= tol:
                return t
        t = geo.addPoint(p[0], p[1], 0.0, 2.0 * h)
        tags[p] = t
        return t

    loops = []
    for ring in rings:
        pts = [point(p) for p in ring]
        lines = [geo.addLine(pts[i], pts[(i + 1) % len(pts)]) for i in range(len(pts))]
        loops.append(geo.addCurveLoop(lines))
    surf = geo.addPlaneSurface(loops)
    flines = []
    for f in features:
        pts = [point(p) for p in f]
        flines += [geo.addLine(pts[i], pts[i + 1]) for i in range(len(pts) - 1) if pts[i] != pts[i + 1]]
    geo.synchronize()
    if flines:
        gmsh.model.mesh.embed(1, flines, 2, surf)


def set_options(gmsh, method, h, factor):
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.option.setNumber("General.NumThreads", 1)
    gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
    gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
    gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
    if method == "quadqs":
        gmsh.option.setNumber("Mesh.Algorithm", 11)
        gmsh.option.setNumber("Mesh.MeshSizeMax", factor * h)
    else:  # scripts/gmsh_quad.py
        gmsh.option.setNumber("Mesh.Algorithm", 8)
        gmsh.option.setNumber("Mesh.RecombineAll", 1)
        gmsh.option.setNumber("Mesh.RecombinationAlgorithm", 1)
        gmsh.option.setNumber("Mesh.SubdivisionAlgorithm", 1)
        gmsh.option.setNumber("Mesh.MeshSizeMax", 2.0 * h)


def _mesh_in_fresh_process(geom, h, method, factor):
    """Runs in a process of its own (see mesh_once): gmsh session, model, generate(2), elements."""
    import gmsh
    import numpy as np
    gmsh.initialize(["-noenv"])
    try:
        set_options(gmsh, method, h, factor)
        build_model(gmsh, geom, h)
        t0, c0 = time.perf_counter(), time.process_time()
        gmsh.model.mesh.generate(2)
        ms = ((time.perf_counter() - t0) * 1e3, (time.process_time() - c0) * 1e3)
        ntags, coords, _ = gmsh.model.mesh.getNodes()
        V = np.asarray(coords, float).reshape(-1, 3)[:, :2]
        index = np.full(int(ntags.max()) + 1 if len(ntags) else 1, -1, dtype=np.int64)
        index[np.asarray(ntags, dtype=np.int64)] = np.arange(len(ntags))
        quads, tris = np.zeros((0, 4), np.int64), np.zeros((0, 3), np.int64)
        types, _, enodes = gmsh.model.mesh.getElements(2)
        for t, en in zip(types, enodes):
            en = index[np.asarray(en, dtype=np.int64)]
            if t == 3:
                quads = np.vstack([quads, en.reshape(-1, 4)])
            elif t == 2:
                tris = np.vstack([tris, en.reshape(-1, 3)])
            else:
                raise RuntimeError(f"unexpected 2D element type {t}")
        return ms, V, quads, tris
    finally:
        gmsh.finalize()


EXECUTOR = None  # a process pool whose processes each run one meshing


def mesh_once(geom, h, method, factor):
    """One generate(2) in a fresh process: ((wall ms, cpu ms), vertices, quads, triangles), or raises.

    Gmsh 4.15.2 is not reproducible within one process: the same model meshed again after gmsh.clear(), or even
    after finalize() and initialize(), gave 2244 or 2246 quads (seal_door_bulb, frontal) and 1507 or 1538
    (plate_holes, QuadQS), while a fresh process gave the same mesh every time (8 of 8, 4 of 4). So every
    meshing, tuning included, runs in a new process, as scripts/gmsh_quad.py's single meshing does; its timing
    therefore includes what gmsh does the first time in a process inside generate (QuadQS loads its patterns).
    With that, frontal gave identical rows in two full runs; QuadQS still varies on a few shapes between fresh
    processes (quads_runs / min_sj_runs show it per row; cause not identified)."""
    return EXECUTOR.submit(_mesh_in_fresh_process, geom, h, method, factor).result()


def tune_factor(geom, h, n0, log):
    """QuadQS size factor f (Mesh.MeshSizeMax = f h) with quads / n0 in BAND.

    Start at START_FACTOR. Quads fall with f about as f^-2: the first step is f * sqrt(r), r = quads / n0; the
    next ones are secant steps on (log f, log r) through the last two meshings, kept inside the bracket of the
    meshings seen on either side of r = 1 (a log-bisection of the bracket when the secant leaves it or is flat).
    f stays within F_RANGE: where the boundary's own edges (one gmsh line per input edge) or QuadQS's pattern
    remeshing of a simple face fix the count, the factor stops mattering, and the search ends once it has
    meshed at a bound. Returns (f, result of the meshing at f) for the meshing closest to r = 1 (in |log r|;
    on a tie the f nearest START_FACTOR)."""
    seen = []  # (f, r, result)
    f = START_FACTOR
    for _ in range(MAX_TUNE):
        res = mesh_once(geom, h, "quadqs", f)
        r = len(res[2]) / n0
        seen.append((f, r, res))
        log.append(f"f={f:.4f} quads={len(res[2])} r={r:.3f}")
        if BAND[0] <= r <= BAND[1] or len(res[2]) == 0:
            break
        lo = max((s[0] for s in seen if s[1] > 1), default=None)   # too many quads: f too small
        hi = min((s[0] for s in seen if s[1] < 1), default=None)   # too few quads: f too large
        if len(seen) == 1:
            nf = f * math.sqrt(r)
        else:
            (f1, r1, _), (f2, r2, _) = seen[-2], seen[-1]
            slope = (math.log(r2) - math.log(r1)) / (math.log(f2) - math.log(f1)) if f1 != f2 else 0.0
            nf = math.exp(math.log(f2) - math.log(r2) / slope) if slope < -0.1 else f * math.sqrt(r)
        if lo is not None and hi is not None and not (lo < nf < hi):
            nf = math.sqrt(lo * hi)
        nf = min(max(nf, F_RANGE[0]), F_RANGE[1])
        if any(abs(nf - s[0]) <= 1e-9 * nf for s in seen):
            break   # at a bound already meshed: the count does not follow the factor any further
        f = nf
    best = min(seen, key=lambda s: (round(abs(math.log(s[1])), 9) if s[1] > 0 else math.inf,
                                    abs(math.log(s[0] / START_FACTOR))))
    return best[0], best[2]


def _min_sj(res):
    _, V, Q, T = res
    return quad_quality(V, Q, T)["sj_min"] if len(Q) else float("nan")


def run_method(version, name, geom, h, method, repeat):
    area = polygon_area(geom)
    n0 = area / h ** 2
    row = {"shape": name, "method": method, "gmsh": version, "valid": False}
    log = []
    try:
        if method == "quadqs":
            factor, first = tune_factor(geom, h, n0, log)
        else:
            factor, first = 2.0, None
        runs = [first] if first is not None else []   # the tuning's meshing at the final factor counts
        while len(runs) < repeat:
            runs.append(mesh_once(geom, h, method, factor))
        res = runs[0]   # the figures are the first run's (for quadqs: the meshing the tuning accepted)
    except Exception as e:  # noqa: BLE001 - a failed generate is a row, not a crash
        row.update(quads=0, ms="", cpu_ms="", size_factor="", triangles="", inverted="", quads_rel=0.0)
        log.append(f"error: {e}")
        return row, log
    _, V, Q, T = res
    row["quads_runs"] = " ".join(str(len(r[2])) for r in runs)
    row["min_sj_runs"] = " ".join(f"{_min_sj(r):.4f}" for r in runs)
    row["ms"] = round(statistics.median(r[0][0] for r in runs), 1)
    row["cpu_ms"] = round(statistics.median(r[0][1] for r in runs), 1)
    row["size_factor"] = round(factor, 4)
    row["quads"] = len(Q)
    row["triangles"] = len(T)
    if len(Q) == 0:
        row.update(quads_rel=0.0, inverted="")
        return row, log
    q = quad_quality(V, Q, T, polygon=geom, h=h)
    row["quads_rel"] = round(q["quads_rel"], 4)
    row["min_sj"] = round(q["sj_min"], 4)
    row["irregular"] = q["irr_interior"] + q["irr_boundary"]
    row["hausdorff_rel"] = round(q["hausdorff_rel"], 5)
    row["max_edge_ratio"] = round(q["edge_ratio_max"], 3)
    row["inverted"] = q["inverted"]
    row["valid"] = bool(len(Q) > 0 and len(T) == 0 and q["inverted"] == 0)
    return row, log


def summary(rows, methods):
    print()
    print(f"{'method':10s} {'valid':>7s} {'median min SJ':>14s} {'median irregular':>17s} {'median ms':>10s} "
          f"{'median cpu ms':>14s} {'quads_rel range':>16s}")
    for m in methods:
        rs = [r for r in rows if r["method"] == m]
        meshed = [r for r in rs if r.get("quads")]
        valid = sum(1 for r in rs if r["valid"])

        def med(key):
            return statistics.median(r[key] for r in meshed) if meshed else float("nan")

        qr = [r["quads_rel"] for r in meshed]
        rng = f"{min(qr):.2f}-{max(qr):.2f}" if qr else "-"
        print(f"{m:10s} {valid:>3d}/{len(rs):<3d} {med('min_sj'):14.3f} {med('irregular'):17g} {med('ms'):10.1f} "
              f"{med('cpu_ms'):14.1f} {rng:>16s}")


def shape_rows(job):
    """Both methods on one shape: (rows, printed lines)."""
    path, methods, repeat, version = job
    case = json.loads(Path(path).read_text())
    geom = case["geometry"]
    if geom.get("type", "polygon") != "polygon":
        return [], [f"{Path(path).stem}: not a polygon, skipped"]
    h = (case.get("options") or {}).get("target_edge_length")
    if not h:
        h = math.sqrt(polygon_area(geom) / 1000.0)
    rows, lines = [], []
    for m in methods:
        row, log = run_method(version, Path(path).stem, geom, float(h), m, repeat)
        rows.append(row)
        lines.append(f"{row['shape']:22s} {m:8s} quads={row['quads']:<6} rel={row.get('quads_rel', 0):<6} "
                     f"sj={row.get('min_sj', '')!s:<7} irr={row.get('irregular', '')!s:<4} valid={row['valid']!s:5} "
                     f"ms={row['ms']} cpu={row['cpu_ms']}  " + "; ".join(log))
    return rows, lines


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=str(ROOT / "tests" / "data" / "gmsh_reference.csv"))
    ap.add_argument("--shapes", default=str(ROOT / "tests" / "data" / "shapes"))
    ap.add_argument("--only", nargs="*", help="shape names (default: all)")
    ap.add_argument("--methods", nargs="*", default=["quadqs", "frontal"], choices=["quadqs", "frontal"])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--jobs", type=int, default=1,
                    help="shapes meshed at once (each meshing in a process of its own, gmsh single-threaded; "
                         "ms is wall time: on a loaded machine read cpu_ms)")
    a = ap.parse_args()
    try:
        import gmsh
        version = gmsh.__version__
    except Exception as e:  # noqa: BLE001 - the wheel also fails on missing shared libraries
        print(f"gmsh unavailable: {e}", file=sys.stderr)
        return 3
    files = sorted(Path(a.shapes).glob("*.json"))
    if a.only:
        files = [f for f in files if f.stem in a.only]
    jobs = [(str(f), a.methods, a.repeat, version) for f in files]
    rows = []
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
    global EXECUTOR
    EXECUTOR = ProcessPoolExecutor(max_workers=max(1, a.jobs), mp_context=mp.get_context("spawn"),
                                   max_tasks_per_child=1)
    with EXECUTOR, ThreadPoolExecutor(max_workers=max(1, a.jobs)) as shapes:
        for r, lines in shapes.map(shape_rows, jobs):
            rows += r
            print("\n".join(lines), flush=True)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS, lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k, "")) for k in COLUMNS})
    print(f"wrote {out} ({len(rows)} rows)")
    summary(rows, a.methods)
    return 0


if __name__ == "__main__":
    sys.exit(main())
