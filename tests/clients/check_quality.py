#!/usr/bin/env python3
"""Recompute an answer's quality figures with tests/tools/quality.py and compare them with what the answer reports.

Usage:
    python3 tests/clients/check_quality.py ANSWER.json SHAPE.json [ANSWER.json SHAPE.json ...]
    python3 tests/clients/check_quality.py --bin BIN SHAPE.json [SHAPE.json ...]   # meshes each with `BIN mesh`

ANSWER.json is a quadmesh JSON answer (vertices, quads, quality, diagnostics); SHAPE.json the request it answers.
The figures are recomputed from the answer's vertices and quads with quality.quad_quality(polygon = the request's
geometry, h = diagnostics.target_edge_length) and compared with:

  figure                    answer field                          recomputed                         tolerance
  min scaled Jacobian       quality.min_scaled_jacobian           sj_min                             |d| <= 1e-3 * max(1, |sj|)
  irregular interior        quality.irregular_interior            irr_interior                       exact
  irregular boundary        quality.irregular_boundary            irr_boundary                       exact
  boundary Hausdorff / h    quality.boundary_hausdorff_rel        hausdorff_rel                      1e-3 absolute
  quad count                quality.quads                         quads                              exact
  h                         diagnostics.target_edge_length        options.target_edge_length, or     1e-9 relative
                                                                  sqrt(area / 1000) when absent

  mean / p5 scaled Jacobian quality.mean_ / p5_scaled_jacobian      sj_mean / sj_p5                    1e-3 relative
  max edge ratio            quality.max_edge_ratio                edge_ratio_max                     1e-3 relative
  inverted, flat            quality.inverted (SJ < -1e-6),        quality.py's per-quad SJ counted   exact
                            quality.flat (|SJ| <= 1e-6)           the same way
  vertices                  quality.vertices                      vertices (used by a quad)          exact

Definitions (design.md section 9 against quality.py's docstring): the scaled Jacobian, the percentile (numpy's
default), the edge ratio and both irregular counts are the same definitions (an interior vertex's edge valence is
its quad count in a manifold quad mesh). Two differ on purpose and are handled here:
  * inverted: the service counts SJ < -1e-6 and reports |SJ| <= 1e-6 as `flat`; quality.py's `inverted` counts
    SJ <= 0. Both service counts are recomputed from quality.py's per-quad SJ with the service's thresholds, and
    quality.py's own count is printed beside them.
  * Hausdorff: both sample the two boundaries and take the largest nearest-segment distance, at different points
    (the service: pieces of at most h/20, 1-1000 per segment; quality.py: min(h/20, diag/2000)). A sampled
    figure is at most step/2 below the exact one, so they could differ by up to about 0.025 h; measured on the 30
    shapes they agree to 1e-14 (the largest distances fall on points both sample, presumably segment ends),
    so the tolerance stays 1e-3 absolute: a disagreement is reported, not absorbed.

Also printed, not compared (the answer carries no such figure): quads / (area / h^2) with the input polygon's area
(quality.py's quads_rel) and with the quads' area (`quadmesh bench`'s density), and the answer's algorithm.

Exit status: 0 when every figure of every answer agrees, 1 otherwise (2 on bad usage).
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tools"))
from quality import _corners, polygon_area, quad_quality, signed_areas  # noqa: E402

SJ_REL = 1e-3
MAXDIFF = {}  # figure -> (largest |answer - recomputed| so far, shape)
REL = 1e-3
MAXDIFF = {}  # figure -> (largest |answer - recomputed| so far, shape)
HD_ABS = 1e-3
H_REL = 1e-9


def _per_quad_sj(V, Q):
    """Per-quad min corner scaled Jacobian as quality.py computes it (one global flip of a clockwise mesh)."""
    if signed_areas(V, Q).sum() < 0:
        Q = Q[:, ::-1]
    return _corners(V[Q])[0].min(axis=1)


def check_one(answer_path, shape_path):
    """Prints one line per figure; returns the number of disagreements."""
    ans = json.loads(Path(answer_path).read_text())
    req = json.loads(Path(shape_path).read_text())
    geom = req["geometry"]
    name = req.get("name") or Path(shape_path).stem
    qa = ans["quality"]
    diag = ans["diagnostics"]
    h = float(diag["target_edge_length"])
    V = np.asarray(ans["vertices"], float)[:, :2]
    Q = np.asarray(ans["quads"], dtype=np.int64).reshape(-1, 4)
    q = quad_quality(V, Q, None, polygon=geom, h=h)
    bad = []

    def cmp(label, got, want, ok, note="", diff=None):
        if diff is not None and diff >= MAXDIFF.get(label, (-1.0, ""))[0]:
            MAXDIFF[label] = (diff, name)
        line = f"  {label:26s} answer {got!s:>22s}  recomputed {want!s:>22s}" + (f"  ({note})" if note else "")
        if not ok:
            bad.append(label)
            line = "FAIL" + line[4:] if line.startswith("    ") else "FAIL " + line.lstrip()
        print(line)

    print(f"{name} ({answer_path}): {len(Q)} quads, algorithm {diag.get('algorithm')}, h {h:.6g}")
    h_req = (req.get("options") or {}).get("target_edge_length")
    h_want = float(h_req) if h_req else math.sqrt(polygon_area(geom) / 1000.0)
    cmp("h", f"{h:.10g}", f"{h_want:.10g}", abs(h - h_want) <= H_REL * h_want,
        "options.target_edge_length" if h_req else "sqrt(area / 1000)")
    cmp("quads", qa.get("quads"), q["quads"], qa.get("quads") == q["quads"])
    sj_a, sj_q = float(qa["min_scaled_jacobian"]), q["sj_min"]
    tol = SJ_REL * max(1.0, abs(sj_q))
    cmp("min_scaled_jacobian", f"{sj_a:.6f}", f"{sj_q:.6f}", abs(sj_a - sj_q) <= tol, f"tol {tol:.1e}",
        abs(sj_a - sj_q))
    cmp("irregular_interior", qa["irregular_interior"], q["irr_interior"], qa["irregular_interior"] == q["irr_interior"])
    cmp("irregular_boundary", qa["irregular_boundary"], q["irr_boundary"], qa["irregular_boundary"] == q["irr_boundary"])
    hd_a, hd_q = float(qa["boundary_hausdorff_rel"]), q["hausdorff_rel"]
    for label, key, mine in (("mean_scaled_jacobian", "mean_scaled_jacobian", q["sj_mean"]),
                             ("p5_scaled_jacobian", "p5_scaled_jacobian", q["sj_p5"]),
                             ("max_edge_ratio", "max_edge_ratio", q["edge_ratio_max"])):
        got = float(qa[key])
        if got >= 1e300 and not math.isfinite(mine):   # a zero-length edge: f64::MAX against inf
            got = mine = math.inf
            d = 0.0
        else:
            d = abs(got - mine)
        tol = REL * max(1.0, abs(mine))
        cmp(label, f"{got:.6f}", f"{mine:.6f}", d <= tol, f"tol {tol:.1e}", d)
    sjq = _per_quad_sj(V, Q)
    inv_a, flat_a = int(qa["inverted"]), int(qa["flat"])
    inv_q, flat_q = int((sjq < -1e-6).sum()), int((np.abs(sjq) <= 1e-6).sum())
    cmp("inverted (SJ < -1e-6)", inv_a, inv_q, inv_a == inv_q, f"quality.py's SJ <= 0: {q['inverted']}")
    cmp("flat (|SJ| <= 1e-6)", flat_a, flat_q, flat_a == flat_q)
    cmp("vertices", qa.get("vertices"), q["vertices"], qa.get("vertices") == q["vertices"])
    cmp("boundary_hausdorff_rel", f"{hd_a:.6f}", f"{hd_q:.6f}", abs(hd_a - hd_q) <= HD_ABS,
        f"tol {HD_ABS:.0e}", abs(hd_a - hd_q))
    mesh_area = float(signed_areas(V, Q).sum())
    density = len(Q) / (abs(mesh_area) / h ** 2) if mesh_area else math.nan
    print(f"  {'quads/(area/h^2)':26s} polygon area {q['quads_rel']:.4f}, quads' area (bench density) {density:.4f}"
          f"; inverted {q['inverted']}, sj_bound {q['sj_bound']:.4f}")
    print(f"  {'=> ' + ('OK' if not bad else 'DISAGREE: ' + ', '.join(bad))}")
    return len(bad)


def _maxdiff_line():
    if MAXDIFF:
        print("largest |answer - recomputed|: " + ", ".join(f"{k} {d:.1e} ({n})" for k, (d, n) in MAXDIFF.items()))


def main(argv):
    if len(argv) >= 2 and argv[0] == "--bin":
        binary, shapes = argv[1], argv[2:]
        if not shapes:
            print(__doc__, file=sys.stderr)
            return 2
        failed, total = [], 0
        with tempfile.TemporaryDirectory() as tmp:
            for s in shapes:
                out = Path(tmp) / (Path(s).stem + ".json")
                r = subprocess.run([binary, "mesh", s, "-o", str(out)], capture_output=True, text=True)
                total += 1
                if r.returncode != 0:
                    print(f"FAIL {s}: `{binary} mesh` exited {r.returncode}: {r.stderr.strip()[-400:]}")
                    failed.append(Path(s).stem)
                    continue
                if check_one(out, s):
                    failed.append(Path(s).stem)
        _maxdiff_line()
        print(f"{total - len(failed)}/{total} answers agree with tests/tools/quality.py"
              + (f"; disagree: {', '.join(failed)}" if failed else ""))
        return 1 if failed else 0
    if len(argv) < 2 or len(argv) % 2:
        print(__doc__, file=sys.stderr)
        return 2
    pairs = list(zip(argv[0::2], argv[1::2]))
    failed = [a for a, s in pairs if check_one(a, s)]
    _maxdiff_line()
    print(f"{len(pairs) - len(failed)}/{len(pairs)} answers agree with tests/tools/quality.py"
          + (f"; disagree: {', '.join(failed)}" if failed else ""))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
