"""Input corners for the client checks (check_formats.py, check_fem.py), found without the file being checked
and without quadmesh's own corner count (diagnostics.corners):

- from the request, when the answer's `name` is that of a request in the repository (tests/data/shapes/NAME.json,
  tests/data/deform/NAME.json) whose loops the answer's boundary chains follow: the README's rule, a loop point
  that turns by more than corner_angle_deg (default 30) + 1e-3 degrees, a feature's ends and kinks, a feature point
  on a loop; for a triangle mesh the same on its boundary loops and feature edges (a feature vertex of degree other
  than 2 or on the boundary is a corner);
- from the answer's own boundary chains otherwise (a request written elsewhere, a DXF drawing): a chain that runs
  along the mesh boundary (every edge in one quad) is a loop, any other a feature; the same rule on the quad
  vertices of the chains. This fallback is exact where the chains meet the loops at the corners only (the CI
  cases without a repository request: the featured square, the DXF flange); where quadcover snapped a boundary
  singularity onto a loop vertex the chain turns there too (seal_glazing: 22 against the request's 18), so the
  request is used whenever there is one.
"""

import json
import math
import os

REPO = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))
DEFAULT_CORNER_ANGLE_DEG = 30.0


def threshold(request=None):
    deg = ((request or {}).get("options") or {}).get("corner_angle_deg", DEFAULT_CORNER_ANGLE_DEG)
    return math.radians(deg + 1e-3)


def turn(a, b, c):
    """Signed turning angle of the polyline a-b-c at b (radians)."""
    ux, uy = b[0] - a[0], b[1] - a[1]
    wx, wy = c[0] - b[0], c[1] - b[1]
    return math.atan2(ux * wy - uy * wx, ux * wx + uy * wy)


def repository_request(answer):
    """The repository request of the answer's name, or None (no name, no such file)."""
    name = answer.get("name") or ""
    if not name or os.sep in name or "/" in name:
        return None
    for d in ("tests/data/shapes", "tests/data/deform"):
        path = os.path.join(REPO, d, f"{name}.json")
        if os.path.isfile(path):
            with open(path) as f:
                return json.load(f)
    return None


def _on_segment(p, a, b, tol):
    ex, ey = b[0] - a[0], b[1] - a[1]
    ll = ex * ex + ey * ey
    if ll == 0:
        return math.dist(p, a) <= tol
    t = ((p[0] - a[0]) * ex + (p[1] - a[1]) * ey) / ll
    if t < 0 or t > 1:
        return False
    return math.hypot(p[0] - a[0] - t * ex, p[1] - a[1] - t * ey) <= tol


def polygon_corners(request):
    """Corner points of a polygon request, each once: loop corners, then feature ends, kinks and points on a loop."""
    g = request["geometry"]
    thr = threshold(request)
    loops = [g["outer"]] + list(g.get("holes") or [])
    feats = list(g.get("features") or [])
    ext = max([abs(c) for l in loops for p in l for c in p] + [1.0])
    tol = 1e-12 * ext
    out = []

    def add(p):
        if not any(math.dist(p, q) <= tol for q in out):
            out.append(list(p))

    for l in loops:
        m = len(l)
        for i in range(m):
            if abs(turn(l[i - 1], l[i], l[(i + 1) % m])) > thr:
                add(l[i])
    for f in feats:
        add(f[0])
        add(f[-1])
        for i in range(1, len(f) - 1):
            if abs(turn(f[i - 1], f[i], f[i + 1])) > thr:
                add(f[i])
            elif any(_on_segment(f[i], l[k], l[(k + 1) % len(l)], tol) for l in loops for k in range(len(l))):
                add(f[i])
    return out


def _loops_of_edges(directed):
    """Closed vertex loops from directed edges (each vertex has one outgoing edge per loop it is on)."""
    nxt = {}
    for a, b in directed:
        nxt.setdefault(a, []).append(b)
    loops, used = [], set()
    for a, b in directed:
        if (a, b) in used:
            continue
        loop, u, v = [a], a, b
        used.add((u, v))
        while v != a:
            loop.append(v)
            cand = [w for w in nxt.get(v, []) if (v, w) not in used]
            if not cand:
                break
            u, v = v, cand[0]
            used.add((u, v))
        loops.append(loop)
    return loops


def triangles_corners(request):
    """Corner points of a triangle-mesh request: boundary loop turns, feature ends, junctions, kinks."""
    g = request["geometry"]
    thr = threshold(request)
    pts = g["vertices"]
    count = {}
    for t in g["triangles"]:
        for k in range(3):
            a, b = t[k], t[(k + 1) % 3]
            count[(a, b)] = count.get((a, b), 0) + 1
    boundary = [(a, b) for (a, b) in count if (b, a) not in count]
    on_boundary = {a for a, _ in boundary}
    corner = set()
    for loop in _loops_of_edges(boundary):
        m = len(loop)
        for i in range(m):
            if abs(turn(pts[loop[i - 1]], pts[loop[i]], pts[loop[(i + 1) % m]])) > thr:
                corner.add(loop[i])
    fadj = {}
    for a, b in g.get("features") or []:
        fadj.setdefault(a, []).append(b)
        fadj.setdefault(b, []).append(a)
    for v, adj in fadj.items():
        if len(adj) != 2 or v in on_boundary or abs(turn(pts[adj[0]], pts[v], pts[adj[1]])) > thr:
            corner.add(v)
    return [list(pts[v]) for v in sorted(corner)]


def request_corners(request):
    """Corner points of a polygon or triangle-mesh request; None for other geometry types."""
    kind = request["geometry"].get("type")
    if kind == "polygon":
        return polygon_corners(request)
    if kind == "triangles":
        return triangles_corners(request)
    return None


def chain_kinds(answer):
    """Per boundary chain of the answer: True for a loop (every edge, the closing one too, on the mesh boundary:
    in one quad), False for a feature."""
    count = {}
    for q in answer["quads"]:
        for k in range(4):
            a, b = q[k], q[(k + 1) % 4]
            e = (min(a, b), max(a, b))
            count[e] = count.get(e, 0) + 1
    kinds = []
    for c in answer["boundary"]:
        edges = [(c[i], c[(i + 1) % len(c)]) for i in range(len(c))]
        kinds.append(len(c) >= 3 and all(count.get((min(a, b), max(a, b))) == 1 for a, b in edges))
    return kinds


def chain_corners(answer, request=None):
    """Corner vertex indices from the answer's boundary chains (the rule above on the quad vertices)."""
    thr = threshold(request)
    v = answer["vertices"]
    corner = set()
    on_loop = set()
    for c, is_loop in zip(answer["boundary"], chain_kinds(answer)):
        m = len(c)
        if is_loop:
            on_loop.update(c)
            for i in range(m):
                if abs(turn(v[c[i - 1]], v[c[i]], v[c[(i + 1) % m]])) > thr:
                    corner.add(c[i])
    for c, is_loop in zip(answer["boundary"], chain_kinds(answer)):
        if is_loop:
            continue
        corner.update((c[0], c[-1]))
        for i in range(1, len(c) - 1):
            if c[i] in on_loop or abs(turn(v[c[i - 1]], v[c[i]], v[c[i + 1]])) > thr:
                corner.add(c[i])
    return sorted(corner)


def expected_corners(answer):
    """(count, points, source, ordered): from the repository request when there is one (points in input order),
    else from the answer's boundary chains (ordered False)."""
    req = repository_request(answer)
    pts = request_corners(req) if req is not None else None
    if pts is not None:
        return len(pts), pts, f"the request tests/data/.../{answer.get('name')}.json", True
    idx = chain_corners(answer)
    return len(idx), [answer["vertices"][i] for i in idx], "the answer's boundary chains", False


def corners_match(verts, got, pts, ordered, rel=1e-9):
    """Whether the vertices `got` (indices into verts) are the points `pts` (within rel of the extent), one each,
    in the same order when `ordered`."""
    if len(got) != len(pts):
        return False
    ext = max([abs(c) for p in verts for c in p] + [1.0])
    near = [[k for k, c in enumerate(pts) if math.dist(verts[g][:2], c) <= rel * ext] for g in got]
    if any(len(n) != 1 for n in near):
        return False
    ks = [n[0] for n in near]
    return ks == list(range(len(pts))) if ordered else sorted(ks) == list(range(len(pts)))
