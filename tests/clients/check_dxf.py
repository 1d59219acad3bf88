#!/usr/bin/env python3
"""DXF input with drawings another program wrote: ezdxf writes DXF versions of shared shapes with real curve
entities, the quadmesh CLI meshes them, and every boundary vertex of the answer must lie within 0.05 h of the true
curve (h: the answer's diagnostics.target_edge_length) in a quadcover mesh, and only the sharp joins between
entities are corners (tangent joins of arcs and lines are not). With options.order 2 (a request file holding the
drawing) the corner vertices are those of the order-1 mesh, and every boundary mid-side node is on a source entity's
exact curve (within 1e-9 of the drawing's extent of a line, arc, circle or bulge; within 1e-5 h of a dense polyline
of an ellipse or a spline): an edge whose ends lie on one entity has its node on that entity, between the ends; an
edge across a join of two entities (a fillet meeting its line, the two bulges of a bore) on one of them.

Usage: python3 tests/clients/check_dxf.py QUADMESH_BIN OUT_DIR

The drawings (their true curves known exactly):
  plate_holes    R2010: the 160 x 100 plate of tests/data/shapes/plate_holes.json with its 6 holes as CIRCLEs and
                 its corners rounded by tangent ARCs (r 8) between LINEs;
  slotted_plate  R2000: a 120 x 60 plate as one closed LWPOLYLINE with bulged corners (r 6), three slots (0, 90,
                 45 degrees) as closed LWPOLYLINEs with half-circle bulges, like tests/data/shapes/slotted_plate.json;
  flange_r12     R12: the round flange of tests/data/shapes/flange.json, its rim and bolt holes as CIRCLEs, the bore
                 as a 2D POLYLINE of two half-circle bulges (R12 has no LWPOLYLINE);
  ellipse_spline R2010: a plate whose top edge is a clamped cubic SPLINE, with a rotated ELLIPSE hole.
Prints one line per check and a closing "N passed, M failed" line; exits 1 on any failure, 2 on bad usage or a
missing module.

Requirements: pip install ezdxf numpy (tested with ezdxf 1.4.5, numpy 2.4).
"""

import json
import math
import subprocess
import sys
from pathlib import Path

try:
    import ezdxf
    import numpy as np
    from ezdxf.math import BSpline
except ImportError as e:  # pragma: no cover
    print(f"missing module: {e} (pip install ezdxf numpy)")
    sys.exit(2)

# every boundary vertex lies within this fraction of h of the true curve
TOL_REL = 0.05
# points per curve when a curve's distance is measured to a dense polyline (its chord error is far below 0.05 h)
DENSE = 20000
# order 2: a mid-side node on a line, arc, circle or bulge lies this close to it (fraction of the drawing's extent:
# rounding only; the flattened polyline's midpoint is off by up to the chords' sagitta, 0.01 h)
MID_EXACT_REL = 1e-9
# order 2: ... and this close to the dense polyline of an ellipse or a spline (fraction of h: that polyline's own
# chord error is below 1e-6 h here)
MID_DENSE_REL = 1e-5
# a vertex within this fraction of h of an entity lies on its flattened chords (their sagitta is at most 0.01 h)
ON_BAND_REL = 0.02
# angle and parameter slack when telling whether a vertex lies inside an entity's range (rounding only)
RANGE_EPS = 1e-9


def seg_dist(p, a, b):
    """Distances of points p (n x 2) to segment ab."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    ab = b - a
    t = np.clip(((p - a) @ ab) / max(ab @ ab, 1e-300), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)


def polyline_dist(p, pts):
    d = np.full(len(p), np.inf)
    for a, b in zip(pts[:-1], pts[1:]):
        d = np.minimum(d, seg_dist(p, a, b))
    return d


def on_segment(p, a, b, band):
    """Do points p lie within band of segment ab, their projection inside it?"""
    a, b = np.asarray(a, float), np.asarray(b, float)
    ab = b - a
    t = ((p - a) @ ab) / max(ab @ ab, 1e-300)
    return (seg_dist(p, a, b) <= band) & (t >= -RANGE_EPS) & (t <= 1 + RANGE_EPS)


def on_arc(p, c, r, a0, a1, band):
    """Do points p lie within band of the circle, inside the counter-clockwise arc from a0 to a1 (degrees)?"""
    q = p - np.asarray(c, float)
    ang = np.degrees(np.arctan2(q[:, 1], q[:, 0]))
    sweep = (a1 - a0) % 360.0 or 360.0
    rel = (ang - a0) % 360.0
    inside = (rel <= sweep + RANGE_EPS) | (rel >= 360.0 - RANGE_EPS)
    return (np.abs(np.linalg.norm(q, axis=1) - r) <= band) & inside


def arc_dist(p, c, r, a0, a1):
    """Distance to the counter-clockwise arc from a0 to a1 (degrees)."""
    c = np.asarray(c, float)
    q = p - c
    ang = np.degrees(np.arctan2(q[:, 1], q[:, 0]))
    sweep = (a1 - a0) % 360.0 or 360.0
    on = ((ang - a0) % 360.0) <= sweep
    d_circ = np.abs(np.linalg.norm(q, axis=1) - r)
    ends = [c + r * np.array([math.cos(math.radians(t)), math.sin(math.radians(t))]) for t in (a0, a0 + sweep)]
    d_end = np.minimum(np.linalg.norm(p - ends[0], axis=1), np.linalg.norm(p - ends[1], axis=1))
    return np.where(on, d_circ, d_end)


def bulge_arc(p, q, b):
    """(centre, radius, start deg, end deg) of the counter-clockwise arc of a bulge segment."""
    p, q = np.asarray(p, float), np.asarray(q, float)
    d = np.linalg.norm(q - p)
    m = 0.5 * (p + q)
    u = (q - p) / d
    left = np.array([-u[1], u[0]])
    c = m + left * (0.5 * d * (1 - b * b) / (2 * b))
    r = 0.25 * d * (1 + b * b) / abs(b)
    ap = math.degrees(math.atan2(*(p - c)[::-1]))
    aq = math.degrees(math.atan2(*(q - c)[::-1]))
    return (c, r, ap, aq) if b > 0 else (c, r, aq, ap)


class Drawing:
    """An ezdxf document and the true curves of what was added to it."""

    def __init__(self, version):
        self.doc = ezdxf.new(version)
        self.msp = self.doc.modelspace()
        self.curves = []  # callables: points (n x 2) -> distances
        self.on = []  # per curve, callables: (points, band) -> bool mask of the points on its flattened chords
        self.exact = True  # every curve's distance is exact (no ellipse or spline)
        self.dense = []  # per curve: is its distance to a dense polyline (ellipse, spline)?

    def line(self, a, b):
        self.msp.add_line(a, b)
        self.curves.append(lambda p, a=a, b=b: seg_dist(p, a, b))
        self.dense.append(False)
        self.on.append(lambda p, band, a=a, b=b: on_segment(p, a, b, band))

    def arc(self, c, r, a0, a1):
        self.msp.add_arc(c, r, a0, a1)
        self.curves.append(lambda p: arc_dist(p, c, r, a0, a1))
        self.dense.append(False)
        self.on.append(lambda p, band: on_arc(p, c, r, a0, a1, band))

    def circle(self, c, r):
        self.msp.add_circle(c, r)
        self.curves.append(lambda p: np.abs(np.linalg.norm(p - np.asarray(c, float), axis=1) - r))
        self.dense.append(False)
        self.on.append(lambda p, band: on_arc(p, c, r, 0.0, 360.0, band))

    def bulged(self, v, lw=True):
        """A closed polyline of (x, y, bulge): LWPOLYLINE, or a 2D POLYLINE (R12)."""
        if lw:
            self.msp.add_lwpolyline(v, format="xyb", close=True)
        else:
            self.msp.add_polyline2d([(x, y) for x, y, _ in v], close=True)
            pl = list(self.msp)[-1]
            for vx, (_, _, b) in zip(pl.vertices, v):
                vx.dxf.bulge = b
        for i, (x, y, b) in enumerate(v):
            q = v[(i + 1) % len(v)][:2]
            if b == 0:
                self.curves.append(lambda p, a=(x, y), q=q: seg_dist(p, a, q))
                self.dense.append(False)
                self.on.append(lambda p, band, a=(x, y), q=q: on_segment(p, a, q, band))
            else:
                c, r, a0, a1 = bulge_arc((x, y), q, b)
                self.curves.append(lambda p, c=c, r=r, a0=a0, a1=a1: arc_dist(p, c, r, a0, a1))
                self.dense.append(False)
                self.on.append(lambda p, band, c=c, r=r, a0=a0, a1=a1: on_arc(p, c, r, a0, a1, band))

    def ellipse(self, c, major, ratio):
        self.msp.add_ellipse(c, major_axis=major, ratio=ratio)
        t = np.linspace(0, 2 * math.pi, DENSE)
        u = np.asarray(major, float)
        v = ratio * np.array([-u[1], u[0]])
        pts = np.asarray(c, float) + np.outer(np.cos(t), u) + np.outer(np.sin(t), v)
        self.curves.append(lambda p: polyline_dist(p, pts))
        self.dense.append(True)
        self.on.append(lambda p, band: polyline_dist(p, pts) <= band)
        self.exact = False

    def spline(self, ctrl):
        s = self.msp.add_open_spline(ctrl, degree=3)
        pts = np.array([(v.x, v.y) for v in BSpline(s.control_points, order=4, knots=s.knots).approximate(DENSE)])
        self.curves.append(lambda p: polyline_dist(p, pts))
        self.dense.append(True)
        self.on.append(lambda p, band: polyline_dist(p, pts) <= band)
        self.exact = False

    def distance(self, p):
        return np.min(np.vstack([f(p) for f in self.curves]), axis=0)

    def distances(self, p, dense):
        """Distances of points p to the nearest exact (dense False) or densely sampled (dense True) curve."""
        fs = [f for f, k in zip(self.curves, self.dense) if k == dense]
        return np.min(np.vstack([f(p) for f in fs]), axis=0) if fs else np.full(len(p), np.inf)


def rounded_rect_lines(d, x0, y0, w, hgt, r):
    """A rectangle with corners rounded by tangent ARCs between LINEs."""
    x1, y1 = x0 + w, y0 + hgt
    d.line((x0 + r, y0), (x1 - r, y0))
    d.arc((x1 - r, y0 + r), r, 270, 360)
    d.line((x1, y0 + r), (x1, y1 - r))
    d.arc((x1 - r, y1 - r), r, 0, 90)
    d.line((x1 - r, y1), (x0 + r, y1))
    d.arc((x0 + r, y1 - r), r, 90, 180)
    d.line((x0, y1 - r), (x0, y0 + r))
    d.arc((x0 + r, y0 + r), r, 180, 270)


def slot(cx, cy, half, r, deg):
    """A closed slot of (x, y, bulge): two straight sides, two half-circle ends."""
    u = np.array([math.cos(math.radians(deg)), math.sin(math.radians(deg))])
    n = np.array([-u[1], u[0]])
    c = np.array([cx, cy])
    pts = [c - half * u - r * n, c + half * u - r * n, c + half * u + r * n, c - half * u + r * n]
    return [(*pts[0], 0.0), (*pts[1], 1.0), (*pts[2], 0.0), (*pts[3], 1.0)]


def drawings():
    out = {}
    d = Drawing("R2010")
    rounded_rect_lines(d, 0, 0, 160, 100, 8)
    for c, r in [((30, 30), 12), ((28, 76), 8), ((80, 50), 18), ((128, 24), 9), ((128, 76), 11), ((152, 50), 4)]:
        d.circle(c, r)
    out["plate_holes"] = (d, 3.0, 6, 0)

    d = Drawing("R2000")
    r = 6.0
    k = math.tan(math.pi / 8)  # the bulge of a quarter circle
    d.bulged([(r, 0, 0), (120 - r, 0, k), (120, r, 0), (120, 60 - r, k), (120 - r, 60, 0), (r, 60, k), (0, 60 - r, 0),
              (0, r, k)])
    for cx, deg in [(30, 0), (60, 90), (90, 45)]:
        d.bulged(slot(cx, 30, 12, 4, deg))
    out["slotted_plate"] = (d, 2.1, 3, 0)

    d = Drawing("R12")
    d.circle((0, 0), 50)
    d.bulged([(-15, 0, 1.0), (15, 0, 1.0)], lw=False)
    for k in range(6):
        a = math.radians(30 + 60 * k)
        d.circle((35 * math.cos(a), 35 * math.sin(a)), 5.5)
    out["flange_r12"] = (d, 2.1, 7, 0)

    d = Drawing("R2010")
    d.line((0, 0), (100, 0))
    d.line((100, 0), (100, 25))
    d.spline([(100, 25), (70, 45), (40, 10), (15, 40), (0, 30)])
    d.line((0, 30), (0, 0))
    d.ellipse((50, 17), (12 * math.cos(math.radians(20)), 12 * math.sin(math.radians(20))), 0.45)
    out["ellipse_spline"] = (d, 2.0, 1, 4)
    return out


def boundary_edges(a):
    """(end, end, mid-side node) vertex indices of an order-2 answer's boundary edges."""
    edges = {frozenset((c[k], c[(k + 1) % len(c)])) for c in a["boundary"] for k in range(len(c))}
    out = []
    for q in a["quads"]:
        for f in range(4):
            if frozenset((q[f], q[(f + 1) % 4])) in edges:
                out.append((q[f], q[(f + 1) % 4], q[4 + f]))
    return np.array(out, dtype=int).reshape(-1, 3)


def check_order2(check, binary, name, d, h, path, first, out_dir):
    """Order 2 of the drawing at `path`: corners as in the order-1 answer `first`, boundary mid-side nodes on the
    exact curve of the entity that holds both ends of their edge."""
    req = out_dir / f"{name}_order2_request.json"
    req.write_text(json.dumps({"name": name, "geometry": {"type": "dxf", "content": path.read_text()},
                               "options": {"target_edge_length": h, "order": 2}}))
    ans = out_dir / f"{name}_order2.json"
    run = subprocess.run([binary, "mesh", str(req), "-o", str(ans)], capture_output=True, text=True, timeout=300)
    check(run.returncode == 0, f"{name} order 2: quadmesh mesh exits 0 {run.stderr.strip()[-300:]}")
    if run.returncode != 0:
        return
    a = json.loads(ans.read_text())
    v = np.asarray(a["vertices"], float)
    v1 = np.asarray(first["vertices"], float)
    q = np.asarray(a["quads"], int)
    check(q.shape[1:] == (8,) and np.array_equal(v[: len(v1)], v1) and np.array_equal(q[:, :4], first["quads"]),
          f"{name} order 2: {len(q)} 8-node quads on the order-1 corners")
    hh = a["diagnostics"]["target_edge_length"]
    e = boundary_edges(a)
    ends = [v[e[:, 0]], v[e[:, 1]]]
    band = ON_BAND_REL * hh
    # per edge, the distance of its node to the entities holding both its ends (inf: none, the edge spans a join)
    dist = np.full(len(e), np.inf)
    for on, f in zip(d.on, d.curves):
        both = on(ends[0], band) & on(ends[1], band)
        if both.any():
            dist[both] = np.minimum(dist[both], f(v[e[both, 2]]))
    held = np.isfinite(dist)
    lo, hi = v1.min(axis=0), v1.max(axis=0)
    limit = MID_EXACT_REL * float(np.max(hi - lo)) if d.exact else MID_DENSE_REL * hh
    worst = float(dist[held].max()) if held.any() else math.inf
    check(held.sum() > len(e) // 2 and worst <= limit,
          f"{name} order 2: {held.sum()} of {len(e)} boundary mid-side nodes on one entity's curve, farthest "
          f"{worst:.3g} (limit {limit:.3g})")
    m = v[e[:, 2]]
    chord = np.linalg.norm(ends[1] - ends[0], axis=1)
    between = (np.linalg.norm(m - ends[0], axis=1) < chord) & (np.linalg.norm(m - ends[1], axis=1) < chord)
    check(bool(between[held].all()), f"{name} order 2: every such node between its edge's ends")
    # every boundary mid-side node, the edges across joins included, on some entity's curve
    exact_limit = MID_EXACT_REL * float(np.max(hi - lo))
    d_exact, d_dense = d.distances(m, False), d.distances(m, True)
    on_some = (d_exact <= exact_limit) | (d_dense <= MID_DENSE_REL * hh)
    off = np.flatnonzero(~on_some)
    worst_off = ", ".join(f"{float(min(d_exact[k], d_dense[k])):.3g} at {m[k].round(6).tolist()}" for k in off[:3])
    check(on_some.all(), f"{name} order 2: {on_some.sum()} of {len(e)} boundary mid-side nodes on some entity's curve "
          f"({len(e) - held.sum()} across joins){'; off: ' + worst_off if len(off) else ''}")


def main():
    if len(sys.argv) != 3:
        print(__doc__)
        return 2
    binary, out_dir = sys.argv[1], Path(sys.argv[2])
    out_dir.mkdir(parents=True, exist_ok=True)
    passed = failed = 0

    def check(ok, what):
        nonlocal passed, failed
        print(("ok   " if ok else "FAIL ") + what)
        passed, failed = passed + ok, failed + (not ok)

    for name, (d, h, holes, corners) in drawings().items():
        path = out_dir / f"{name}.dxf"
        d.doc.saveas(path)
        ans = out_dir / f"{name}.json"
        run = subprocess.run([binary, "mesh", str(path), "--target-edge-length", str(h), "-o", str(ans)],
                             capture_output=True, text=True, timeout=300)
        check(run.returncode == 0, f"{name} ({d.doc.dxfversion}): quadmesh mesh exits 0 {run.stderr.strip()[-300:]}")
        if run.returncode != 0:
            continue
        a = json.loads(ans.read_text())
        diag = a["diagnostics"]
        check(diag["algorithm"] == "quadcover", f"{name}: algorithm {diag['algorithm']} "
              f"{diag.get('fallback_reason', '')}")
        check(len(a["boundary"]) == 1 + holes, f"{name}: {len(a['boundary'])} boundary loops (1 + {holes} holes)")
        check(diag["corners"] == corners, f"{name}: {diag['corners']} corners ({corners} sharp joins)")
        hh = diag["target_edge_length"]
        check(abs(hh - h) < 1e-9 * h, f"{name}: h = {hh}")
        v = np.asarray(a["vertices"], float)
        on = sorted({i for chain in a["boundary"] for i in chain})
        dist = d.distance(v[on])
        worst = float(dist.max()) / hh
        check(worst <= TOL_REL, f"{name}: {len(on)} boundary vertices, {len(a['quads'])} quads, farthest from the "
              f"true curves {worst:.4f} h (limit {TOL_REL} h)")
        check_order2(check, binary, name, d, h, path, a, out_dir)
    print(f"{passed} passed, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
