#!/usr/bin/env python3
"""Gmsh's fast quad path on a quadmesh request, for `quadmesh bench --scale`: Frontal-Delaunay for quads
(Mesh.Algorithm 8), recombination, then one subdivision step (Mesh.SubdivisionAlgorithm 1: all quads, every edge
halved, so the characteristic length is 2 h to end at h).

Usage: python3 scripts/gmsh_quad.py CASE.json H
Prints one JSON line: {"ms": meshing time (generate(2) + subdivision), "quads": count, "gmsh": version}.
Exits 3 when gmsh cannot be imported (pip install gmsh), 2 on bad usage or a geometry it does not take.
"""

import json
import sys
import time


def main() -> int:
    if len(sys.argv) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    try:
        import gmsh
    except Exception as e:  # noqa: BLE001 - the wheel also fails on missing shared libraries
        print(f"gmsh unavailable: {e}", file=sys.stderr)
        return 3
    case = json.load(open(sys.argv[1]))
    h = float(sys.argv[2])
    g = case.get("geometry", {})
    if g.get("type") != "polygon":
        print("only polygon geometry", file=sys.stderr)
        return 2
    gmsh.initialize(["-noenv"])
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.option.setNumber("General.NumThreads", 1)
    gmsh.model.add("case")
    geo = gmsh.model.geo
    loops = []
    for ring in [g["outer"]] + list(g.get("holes", [])):
        if len(ring) > 1 and ring[0] == ring[-1]:
            ring = ring[:-1]
        pts = [geo.addPoint(x, y, 0.0, 2.0 * h) for x, y in ring]
        lines = [geo.addLine(pts[i], pts[(i + 1) % len(pts)]) for i in range(len(pts))]
        loops.append(geo.addCurveLoop(lines))
    geo.addPlaneSurface(loops)
    geo.synchronize()
    gmsh.option.setNumber("Mesh.Algorithm", 8)
    gmsh.option.setNumber("Mesh.RecombineAll", 1)
    gmsh.option.setNumber("Mesh.RecombinationAlgorithm", 1)
    gmsh.option.setNumber("Mesh.SubdivisionAlgorithm", 1)
    gmsh.option.setNumber("Mesh.MeshSizeMax", 2.0 * h)
    gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
    gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
    gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
    t0 = time.perf_counter()
    gmsh.model.mesh.generate(2)
    ms = (time.perf_counter() - t0) * 1e3
    quads = 0
    types, tags, _ = gmsh.model.mesh.getElements(2)
    for t, tg in zip(types, tags):
        if t == 3:
            quads += len(tg)
    print(json.dumps({"ms": ms, "quads": quads, "gmsh": gmsh.__version__}))
    gmsh.finalize()
    return 0


if __name__ == "__main__":
    sys.exit(main())
