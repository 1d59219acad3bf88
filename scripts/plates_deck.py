#!/usr/bin/env python3
"""Write a CalculiX analysis deck for `quadmesh loop`: a rubber section pressed between two rigid plates.

Usage: scripts/plates_deck.py REQUEST --compression C [--shear S] [--E 5] [--nu 0.45] [--dt 0.05] -o DECK

The section is the request's polygon; its groups must include `bottom` (bonded to the lower plate: fixed),
`top` (bonded to the upper plate: moved with it) and `free` (the rest of the boundary that may touch a plate:
frictionless contact). The upper plate moves down by C x height and sideways by S x height. What the deck holds
(the structure of ../docs/loop.md, after CalculiX 2.20 trials on seals between plates):
- `*INCLUDE, INPUT=mesh.inp` (the loop writes the mesh there); the rubber on ELSET `all`, plane strain, neo-Hookean
  (C10 = mu / 2, D1 = 2 / K from E and nu), `*STEP, NLGEOM`;
- two plates of 12 CPE4 each, 0.1 x height thick, wider than the section by 0.6 x height plus the shear travel on
  each side, steel, every plate node prescribed (no rigid-body definition needed); node and element numbers from
  1,000,001, clear of the mesh's;
- `*CONTACT PAIR` surface-to-surface, `free_surf` (slave) against each plate's facing side, linear
  pressure-overclosure at 50 E per length, no friction.
"""
import argparse
import json

FIRST = 1_000_001
PLATE_ELEMENTS = 12


def plate(x0, x1, y0, y1, node0, elem0):
    """A 12 x 1 CPE4 strip: (node lines, element lines, node ids, element ids)."""
    nodes, elems, nids, eids = [], [], [], []
    for j, y in enumerate((y0, y1)):
        for i in range(PLATE_ELEMENTS + 1):
            nid = node0 + j * (PLATE_ELEMENTS + 1) + i
            x = x0 + (x1 - x0) * i / PLATE_ELEMENTS
            nodes.append(f"{nid}, {x:.9g}, {y:.9g}")
            nids.append(nid)
    for i in range(PLATE_ELEMENTS):
        a, b = node0 + i, node0 + i + 1
        c, d = b + PLATE_ELEMENTS + 1, a + PLATE_ELEMENTS + 1
        eid = elem0 + i
        elems.append(f"{eid}, {a}, {b}, {c}, {d}")
        eids.append(eid)
    return nodes, elems, nids, eids


def ids(name, kind, values):
    out = [f"*{kind}, {kind}={name}"]
    for i in range(0, len(values), 16):
        out.append(", ".join(str(v) for v in values[i:i + 16]))
    return out


def deck(req, compression, shear, e_mod, nu, dt):
    g = req["geometry"]
    pts = g["outer"]
    xs, ys = [p[0] for p in pts], [p[1] for p in pts]
    h = max(ys) - min(ys)
    margin = 0.6 * h + abs(shear) * h
    x0, x1 = min(xs) - margin, max(xs) + margin
    t = 0.1 * h
    names = {grp["name"] for grp in g.get("groups", [])}
    missing = {"bottom", "top", "free"} - names
    if missing:
        raise SystemExit(f"the request needs groups {sorted(missing)} (geometry.groups)")
    bn, be, bnid, beid = plate(x0, x1, min(ys) - t, min(ys), FIRST, FIRST)
    tn, te, tnid, teid = plate(x0, x1, max(ys), max(ys) + t, FIRST + 100, FIRST + 100)
    mu, k = e_mod / (2 * (1 + nu)), e_mod / (3 * (1 - 2 * nu))
    ux, uy = shear * h, -compression * h
    lines = [
        f"** {req.get('name', 'section')} between two plates: compression {compression:.0%}, shear {shear:.0%} "
        f"of the height {h:g}",
        "*INCLUDE, INPUT=mesh.inp",
        "*NODE", *bn, *tn,
        "*ELEMENT, TYPE=CPE4, ELSET=bplate", *be,
        "*ELEMENT, TYPE=CPE4, ELSET=tplate", *te,
        *ids("bplate_n", "NSET", bnid), *ids("tplate_n", "NSET", tnid),
        "*SURFACE, NAME=bplate_surf, TYPE=ELEMENT", *[f"{e}, S3" for e in beid],
        "*SURFACE, NAME=tplate_surf, TYPE=ELEMENT", *[f"{e}, S1" for e in teid],
        "*MATERIAL, NAME=rubber", "*HYPERELASTIC, NEO HOOKE", f"{mu / 2:.6g}, {2 / k:.6g}",
        "*MATERIAL, NAME=steel", "*ELASTIC", "210000., 0.3",
        "*SOLID SECTION, ELSET=all, MATERIAL=rubber", "1.",
        "*SOLID SECTION, ELSET=bplate, MATERIAL=steel", "1.",
        "*SOLID SECTION, ELSET=tplate, MATERIAL=steel", "1.",
        "*SURFACE INTERACTION, NAME=rubber_steel", "*SURFACE BEHAVIOR, PRESSURE-OVERCLOSURE=LINEAR",
        f"{50 * e_mod:g}",
        "*CONTACT PAIR, INTERACTION=rubber_steel, TYPE=SURFACE TO SURFACE", "free_surf, bplate_surf",
        "*CONTACT PAIR, INTERACTION=rubber_steel, TYPE=SURFACE TO SURFACE", "free_surf, tplate_surf",
        "*STEP, NLGEOM, INC=2000", "*STATIC", f"{dt:g}, 1., 1e-7, {2 * dt:g}",
        "*BOUNDARY", "bottom, 1, 2, 0.", "bplate_n, 1, 2, 0.",
        f"top, 1, 1, {ux:.9g}", f"top, 2, 2, {uy:.9g}",
        f"tplate_n, 1, 1, {ux:.9g}", f"tplate_n, 2, 2, {uy:.9g}",
        "*NODE PRINT, NSET=top, TOTALS=ONLY", "RF",
        "*END STEP",
    ]
    return "\n".join(lines) + "\n"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("request")
    ap.add_argument("--compression", type=float, required=True)
    ap.add_argument("--shear", type=float, default=0.0)
    ap.add_argument("--E", type=float, default=5.0, dest="e_mod")
    ap.add_argument("--nu", type=float, default=0.45)
    ap.add_argument("--dt", type=float, default=0.05)
    ap.add_argument("-o", "--out", required=True)
    a = ap.parse_args()
    req = json.load(open(a.request))
    with open(a.out, "w") as f:
        f.write(deck(req, a.compression, a.shear, a.e_mod, a.nu, a.dt))


if __name__ == "__main__":
    main()
