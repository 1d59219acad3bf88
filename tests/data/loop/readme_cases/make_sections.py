#!/usr/bin/env python3
"""Write the three seal sections written from the README alone (polygon requests, mm) for `quadmesh loop`.

Usage: python3 tests/data/loop/readme_cases/make_sections.py [--h-lip H] [--h-bulb H] [--h-c H]

Written from README.md ("API", "Simulation loop (CalculiX)") only. Every outer loop is counter-clockwise,
holes clockwise; curved parts are sampled with segments of about h/2. Groups: `bottom` (base edge on the
lower plate), `top` (a short flat pad on the upper plate), `free` (every other outer edge). Hole edges are
left out of every group (they cannot touch a plate).
"""
import argparse
import json
import math
import os

HERE = os.path.dirname(os.path.abspath(__file__))


def arc(cx, cy, r, a0, a1, ds, include_end=True):
    """Points on a circle from angle a0 to a1 (radians, either sense), segments of at most ds."""
    n = max(2, math.ceil(abs(a1 - a0) * r / ds))
    last = n + 1 if include_end else n
    return [(cx + r * math.cos(a0 + (a1 - a0) * i / n), cy + r * math.sin(a0 + (a1 - a0) * i / n))
            for i in range(last)]


def rounded_polygon(corners, ds):
    """corners: [(x, y, radius, label of the edge leaving this corner)]; returns (points, edge labels)."""
    pts, labels = [], []
    n = len(corners)
    for i, (x, y, r, lab) in enumerate(corners):
        if r <= 0:
            pts.append((x, y))
            labels.append(lab)
            continue
        px, py = corners[i - 1][:2]
        nx, ny = corners[(i + 1) % n][:2]
        d1 = (x - px, y - py)
        l1 = math.hypot(*d1)
        d1 = (d1[0] / l1, d1[1] / l1)
        d2 = (nx - x, ny - y)
        l2 = math.hypot(*d2)
        d2 = (d2[0] / l2, d2[1] / l2)
        cross = d1[0] * d2[1] - d1[1] * d2[0]
        theta = math.acos(max(-1.0, min(1.0, d1[0] * d2[0] + d1[1] * d2[1])))
        t = r * math.tan(theta / 2)
        tin = (x - d1[0] * t, y - d1[1] * t)
        side = 1 if cross > 0 else -1
        normal = (-d1[1] * side, d1[0] * side)
        c = (tin[0] + normal[0] * r, tin[1] + normal[1] * r)
        a0 = math.atan2(tin[1] - c[1], tin[0] - c[0])
        a1 = a0 + side * theta
        for p in arc(c[0], c[1], r, a0, a1, ds):
            pts.append(p)
            labels.append("free")
        labels[-1] = lab  # the edge leaving the arc's last point is the corner's outgoing edge
    return pts, labels


def request(name, outer, labels, holes, h):
    groups = []
    for g in ("bottom", "top", "free"):
        edges = [i for i, lab in enumerate(labels) if lab == g]
        assert edges, (name, g)
        groups.append({"name": g, "loop": 0, "edges": edges})
    geom = {"type": "polygon", "outer": [[round(x, 6), round(y, 6)] for x, y in outer]}
    if holes:
        geom["holes"] = [[[round(x, 6), round(y, 6)] for x, y in hole] for hole in holes]
    geom["groups"] = groups
    return {"name": name, "geometry": geom, "options": {"target_edge_length": h}}


def signed_area(pts):
    return 0.5 * sum(pts[i - 1][0] * pts[i][1] - pts[i][0] * pts[i - 1][1] for i in range(len(pts)))


def lip_seal(h):
    """A 12 x 3 base block with one slanted lip (2.4 wide at the root, 1.2 at the tip) up to y = 10."""
    ds = h / 2
    corners = [
        (0, 0, 0, "bottom"),
        (12, 0, 0, "free"),
        (12, 3, 0, "free"),
        (6.4, 3, 1.0, "free"),   # lip root, right (concave fillet)
        (9.2, 10, 0, "top"),     # lip tip: flat pad 1.2 wide
        (8.0, 10, 0, "free"),
        (4.0, 3, 1.0, "free"),   # lip root, left (concave fillet)
        (0, 3, 0, "free"),
    ]
    pts, labels = rounded_polygon(corners, ds)
    return request("lip_seal", pts, labels, [], h)


def hollow_bulb(h):
    """A 12 x 2 base, a bulb of outer diameter 11 (centre (5, 7)) with a flat top pad at y = 12.3 and a
    round hole of diameter 7.33 (wall 1.83 = diameter / 6); concave fillets r = 0.8 at the neck."""
    ds = h / 2
    cx, cy, R, rf, ytop = 5.0, 7.0, 5.5, 0.8, 12.3
    base_top = 2.0
    # fillet centre tangent to y = base_top (above) and outside the bulb circle
    fy = base_top + rf
    fdx = math.sqrt((R + rf) ** 2 - (fy - cy) ** 2)
    pts, labels = [], []

    def add(points, lab):
        for p in points:
            pts.append(p)
            labels.append(lab)

    add([(-1, 0)], "bottom")
    add([(11, 0), (11, base_top)], "free")
    # right fillet: from (cx + fdx, base_top) clockwise around its centre to the bulb tangent point
    fxr = cx + fdx
    tr = (cx + (fxr - cx) * R / (R + rf), cy + (fy - cy) * R / (R + rf))
    a_start = -math.pi / 2
    a_end = math.atan2(tr[1] - fy, tr[0] - fxr)
    if a_end > a_start:
        a_end -= 2 * math.pi
    add(arc(fxr, fy, rf, a_start, a_end, ds, include_end=False), "free")
    # bulb, right side up to the pad
    b0 = math.atan2(tr[1] - cy, tr[0] - cx)
    w = math.sqrt(R ** 2 - (ytop - cy) ** 2)
    b1 = math.atan2(ytop - cy, w)
    add(arc(cx, cy, R, b0, b1, ds, include_end=False), "free")
    add([(cx + w, ytop)], "top")
    b2 = math.pi - b1
    b3 = math.pi - b0
    add(arc(cx, cy, R, b2, b3, ds)[:-1], "free")
    # left fillet, mirror of the right one
    fxl = cx - fdx
    tl = (2 * cx - tr[0], tr[1])
    a0 = math.atan2(tl[1] - fy, tl[0] - fxl)
    a1 = -math.pi / 2
    if a1 > a0:
        a1 -= 2 * math.pi
    add(arc(fxl, fy, rf, a0, a1, ds), "free")
    add([(-1, base_top)], "free")
    rh = R - 2 * R / 6
    hole = arc(cx, cy, rh, 2 * math.pi, 0, ds, include_end=False)  # clockwise
    return request("hollow_bulb", pts, labels, [hole], h)


def c_profile(h):
    """A C ring sector (outer radius 5.3, wall 2) opening to +x between -45 and 45 degrees, round end caps,
    flat pads 3.5 wide at the bottom (y = 0) and the top (y = 10)."""
    ds = h / 2
    ro, ri, cut = 5.3, 3.3, 0.3
    rm, rc = (ro + ri) / 2, (ro - ri) / 2
    cx, cy = ro, ro - cut  # bottom pad at y = 0
    y_pad = ro - cut
    w = math.sqrt(ro ** 2 - y_pad ** 2)
    a_pad = math.atan2(y_pad, w)
    q = math.radians(45)
    pts, labels = [], []

    def add(points, lab):
        for p in points:
            pts.append((p[0] + cx, p[1] + cy))
            labels.append(lab)

    add(arc(0, 0, ro, q, a_pad, ds, include_end=False), "free")
    add([(w, y_pad)], "top")
    add(arc(0, 0, ro, math.pi - a_pad, math.pi + a_pad, ds, include_end=False), "free")
    add([(-w, -y_pad)], "bottom")
    add(arc(0, 0, ro, 2 * math.pi - a_pad, 2 * math.pi - q, ds, include_end=False), "free")
    # lower end cap: centre at rm, angle -45; from the outer point counter-clockwise to the inner point
    ccx, ccy = rm * math.cos(-q), rm * math.sin(-q)
    add(arc(ccx, ccy, rc, -q, -q + math.pi, ds, include_end=False), "free")
    # inner arc, clockwise from -45 round the back to +45
    add(arc(0, 0, ri, 2 * math.pi - q, q, ds, include_end=False), "free")
    # upper end cap: centre at rm, angle 45; from the inner point counter-clockwise to the outer point
    ccx, ccy = rm * math.cos(q), rm * math.sin(q)
    add(arc(ccx, ccy, rc, q + math.pi, q + 2 * math.pi, ds, include_end=False), "free")
    return request("c_profile", pts, labels, [], h)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--h-lip", type=float, default=0.35)
    ap.add_argument("--h-bulb", type=float, default=0.45)
    ap.add_argument("--h-c", type=float, default=0.33)
    a = ap.parse_args()
    for req in (lip_seal(a.h_lip), hollow_bulb(a.h_bulb), c_profile(a.h_c)):
        g = req["geometry"]
        outer = g["outer"]
        assert signed_area(outer) > 0, req["name"]
        for hole in g.get("holes", []):
            assert signed_area(hole) < 0, req["name"]
        # no duplicate consecutive points
        for loop in [outer] + g.get("holes", []):
            for i in range(len(loop)):
                assert math.dist(loop[i - 1], loop[i]) > 1e-6, (req["name"], i)
        path = os.path.join(HERE, req["name"] + ".json")
        with open(path, "w") as f:
            json.dump(req, f, indent=1)
            f.write("\n")
        ys = [p[1] for p in outer]
        print(f"{path}: {len(outer)} outer vertices, area {signed_area(outer):.2f}, height {max(ys) - min(ys):.2f}, "
              + ", ".join(f"{grp['name']} {len(grp['edges'])} edges" for grp in g["groups"]))


if __name__ == "__main__":
    main()
