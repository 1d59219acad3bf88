#!/usr/bin/env python3
"""Check quadmesh's finite-element outputs with real readers: the Abaqus / CalculiX deck (.inp) with meshio,
an order-2 Gmsh file (.msh) with the gmsh API (8-node quads, 3-node boundary lines, positive Jacobians at the
Gauss points), an order-2 .vtu with meshio (quad8 cells).

Usage: python3 tests/clients/check_fem.py ANSWER.json FILE.inp|FILE.msh|FILE.vtu ...

ANSWER.json is the JSON answer of the same request (quads with 4 or 8 indices; its `groups`, when listed, must be
node sets, element sets and surfaces `<name>_surf` of the deck). Prints one line per check and a
closing "N passed, M failed" line; exits 1 on any failure, 2 on bad usage or missing modules.

Reader quirk: meshio 5.3 knows CPS4 and S8R but not the plane-strain / axisymmetric names (CPE4, CPE8, CAX4,
CAX8, CPS8), so this script adds them to meshio's Abaqus type table before reading; it skips *SURFACE blocks, so
the surfaces are checked by parsing the deck here.
"""

import json
import re
import sys

try:
    import numpy as np
    import meshio
    import meshio.abaqus._abaqus as meshio_abaqus
except ImportError as exc:  # pragma: no cover - environment problem
    print(f"FAIL import: {exc} (pip install meshio numpy gmsh)")
    sys.exit(2)

from checks import check, guarded, register_abaqus_types, summary  # noqa: E402 - beside this script
from corners import chain_kinds, corners_match, expected_corners  # noqa: E402 - beside this script

register_abaqus_types(meshio_abaqus)


def chain_names(exp):
    """The chain names in answer order: outer, hole_k ..., feature_k ... (a chain is a loop when it closes)."""
    n_loops = len(exp["boundary"]) - count_features(exp)
    names = ["outer"] + [f"hole_{k}" for k in range(1, n_loops)]
    return names + [f"feature_{k}" for k in range(1, count_features(exp) + 1)]


def count_features(exp):
    # the answer's chains that are not loops of the mesh boundary (corners.chain_kinds), not the deck's feature sets
    return sum(1 for is_loop in chain_kinds(exp) if not is_loop)


def chain_edges(chain, closed):
    e = [(chain[i], chain[i + 1]) for i in range(len(chain) - 1)]
    if closed and len(chain) >= 3:
        e.append((chain[-1], chain[0]))
    return e


def surfaces(path):
    """*SURFACE, NAME=x, TYPE=ELEMENT blocks: name -> [(element id, face 1..4)]."""
    out, cur = {}, None
    for line in open(path):
        line = line.strip()
        if line.startswith("*"):
            m = re.match(r"\*SURFACE,\s*NAME=([^,]+),\s*TYPE=ELEMENT", line, re.I)
            cur = m.group(1) if m else None
            if cur:
                out[cur] = []
        elif cur and line:
            e, s = [t.strip() for t in line.split(",")]
            out[cur].append((int(e), int(s[1:])))
    return out


def check_inp(path, exp):
    verts = np.array(exp["vertices"], dtype=float).reshape(-1, 2)
    quads = [list(q) for q in exp["quads"]]
    per = len(quads[0])
    kind = "quad8" if per == 8 else "quad"
    m = meshio.read(path, file_format="abaqus")
    check("meshio inp: node count", len(m.points) == len(verts), f"{len(m.points)} != {len(verts)}")
    # exact, except numbers whose shortest form is longer than CalculiX's 20 characters (13+ digits then)
    same = m.points.shape == verts.shape
    scale = np.abs(verts).max() if len(verts) else 1.0
    exact = same and np.mean(np.all(m.points == verts, axis=1))
    check("meshio inp: node coordinates (>= 99 % exact, all within 1e-13 of the size)",
          same and exact >= 0.99 and np.abs(m.points - verts).max() <= 1e-13 * scale, f"{exact}")
    cells = [c for c in m.cells if c.type == kind]
    check(f"meshio inp: one {kind} block", len(cells) == 1 and len(m.cells) == 1, f"{[c.type for c in m.cells]}")
    if cells:
        check(f"meshio inp: {kind} count", len(cells[0].data) == len(quads), f"{len(cells[0].data)}")
        check("meshio inp: connectivity == answer quads", np.array_equal(cells[0].data, np.array(quads)))
    check("meshio inp: NSET all", sorted(m.point_sets.get("all", [])) == list(range(len(verts))))
    check("meshio inp: ELSET all", np.array_equal(np.concatenate(m.cell_sets.get("all", [[]])), np.arange(len(quads))))
    # the corners: the input's (from the repository request of the answer's name or else from the answer's
    # boundary chains, corners.py; neither from this deck nor from diagnostics.corners) are corner_1 ... corner_n,
    # in input order when they come from the request; every corner_k set is one node and the elements at it, and
    # any further one a boundary chain vertex
    n_corners, corner_pts, source, ordered = expected_corners(exp)
    corners = sum(1 for k in m.point_sets if re.fullmatch(r"corner_\d+", k))
    # from the request the corners are exact (no snapped point is a corner_k); from the chains, at least
    if ordered:
        check(f"meshio inp: exactly the {n_corners} corners of {source}", corners == n_corners,
              f"{corners} corner_k sets", always=True)
    else:
        check(f"meshio inp: at least the {n_corners} corners of {source}", corners >= n_corners,
              f"{corners} corner_k sets", always=True)
    nodes = []
    for k in range(1, corners + 1):
        node = m.point_sets.get(f"corner_{k}", np.zeros(0))
        at = {qi for qi, q in enumerate(quads) if len(node) == 1 and int(node[0]) in q[:4]}
        got = set(np.concatenate(m.cell_sets.get(f"corner_{k}", [[]])).astype(int).tolist())
        if not check(f"meshio inp: corner_{k} is one node and the elements at it", len(node) == 1 and got == at and at):
            break
        nodes.append(int(node[0]))
    check(f"meshio inp: corner_1 ... corner_{n_corners} at those corners" + (" in input order" if ordered else ""),
          corners_match(verts.tolist(), nodes[:n_corners], corner_pts, ordered), f"{len(nodes)} nodes")
    on_chains = {v for c in exp["boundary"] for v in c}
    check("meshio inp: any further corner_k is a boundary chain vertex",
          all(v in on_chains for v in nodes[n_corners:]), f"{len(nodes) - n_corners} further")
    groups = exp.get("groups") or []
    want_sets = chain_names(exp) + [f"corner_{k}" for k in range(1, corners + 1)] + [g["name"] for g in groups]
    check("meshio inp: NSETs (chains, corners, groups, all)", sorted(m.point_sets) == sorted(want_sets + ["all"]),
          f"{sorted(m.point_sets)}")
    check("meshio inp: ELSETs (chains, corners, groups, all)", sorted(m.cell_sets) == sorted(want_sets + ["all"]),
          f"{sorted(m.cell_sets)}")
    # each chain's node set: its vertices (and with order 2 the mid-side nodes of its edges)
    faces = {}
    for qi, q in enumerate(quads):
        for f in range(4):
            u, v = q[f], q[(f + 1) % 4]
            faces.setdefault((min(u, v), max(u, v)), []).append((qi, f))
    surf = surfaces(path)
    for name, chain in zip(chain_names(exp), exp["boundary"]):
        closed = not name.startswith("feature_")
        edges = chain_edges(chain, closed)
        want = set(chain)
        if per == 8:
            for u, v in edges:
                qi, f = faces[(min(u, v), max(u, v))][0]
                want.add(quads[qi][4 + f])
        check(f"meshio inp: NSET {name} = its nodes", set(m.point_sets.get(name, []).tolist()) == want,
              f"{len(m.point_sets.get(name, []))} vs {len(want)}")
        elems = {qi for u, v in edges for qi, _ in faces.get((min(u, v), max(u, v)), [])}
        got = set(np.concatenate(m.cell_sets.get(name, [[]])).astype(int).tolist())
        check(f"meshio inp: ELSET {name} = the elements on it", got == elems, f"{len(got)} vs {len(elems)}")
        names = [f"{name}_surf"] if closed else [f"{name}_left_surf", f"{name}_right_surf"]
        got_faces = set()
        for s in names:
            for e, f in surf.get(s, []):
                q = quads[e - 1]
                u, v = q[f - 1], q[f % 4]
                got_faces.add((min(u, v), max(u, v)))
        want_faces = {(min(u, v), max(u, v)) for u, v in edges}
        check(f"deck: *SURFACE {'/'.join(names)} faces = the chain's edges", got_faces == want_faces,
              f"{len(got_faces)} vs {len(want_faces)}")
    # each named boundary group: its nodes (with order 2 its edges' mid-side nodes), the elements with an edge in
    # it, and the faces of its surface <name>_surf, all from the answer's group edges
    loop_edges = {(min(u, v), max(u, v)) for c, name in zip(exp["boundary"], chain_names(exp))
                  if not name.startswith("feature_") for u, v in chain_edges(c, True)}
    for g in groups:
        name, edges = g["name"], [tuple(e) for e in g["edges"]]
        keys = {(min(u, v), max(u, v)) for u, v in edges}
        check(f"answer: group {name} has edges, all on boundary loops", bool(keys) and keys <= loop_edges)
        want = {v for e in edges for v in e}
        if per == 8:
            for k in keys:
                qi, f = faces[k][0]
                want.add(quads[qi][4 + f])
        check(f"answer: group {name} vertices = its edges' nodes", set(g["vertices"]) == want)
        check(f"meshio inp: NSET {name} = the group's nodes", set(m.point_sets.get(name, []).tolist()) == want,
              f"{len(m.point_sets.get(name, []))} vs {len(want)}")
        elems = {qi for k in keys for qi, _ in faces.get(k, [])}
        got = set(np.concatenate(m.cell_sets.get(name, [[]])).astype(int).tolist())
        check(f"meshio inp: ELSET {name} = the elements with a group edge", got == elems,
              f"{len(got)} vs {len(elems)}")
        got_faces = set()
        for e, f in surf.get(f"{name}_surf", []):
            q = quads[e - 1]
            u, v = q[f - 1], q[f % 4]
            got_faces.add((min(u, v), max(u, v)))
        check(f"deck: *SURFACE {name}_surf faces = the group's edges", got_faces == keys,
              f"{len(got_faces)} vs {len(keys)}")


def check_msh2(path, exp):
    import gmsh

    verts = np.array(exp["vertices"], dtype=float).reshape(-1, 2)
    quads = np.array(exp["quads"], dtype=np.int64)
    gmsh.initialize(readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 1)
        gmsh.option.setNumber("General.Verbosity", 2)
        gmsh.open(path)
        tags, coords, _ = gmsh.model.mesh.getNodes()
        check("gmsh order 2: node count", len(tags) == len(verts), f"{len(tags)} != {len(verts)}")
        types, etags, enodes = gmsh.model.mesh.getElements(2)
        check("gmsh order 2: one block of 8-node quads (type 16)", list(types) == [16], f"{list(types)}")
        if list(types) == [16]:
            conn = np.asarray(enodes[0], dtype=np.int64).reshape(-1, 8) - 1
            check("gmsh order 2: connectivity == answer quads", np.array_equal(conn, quads))
            for rule, n in (("Gauss3", 4), ("Gauss4", 9)):  # gmsh's quad rules with 2x2 and 3x3 points
                local, _ = gmsh.model.mesh.getIntegrationPoints(16, rule)
                _, dets, _ = gmsh.model.mesh.getJacobians(16, local)
                dets = np.asarray(dets)
                check(f"gmsh order 2: det J > 0 at the {len(local) // 3} {rule} points of every quad",
                      len(local) == 3 * n and len(dets) == n * len(quads) and dets.min() > 0,
                      f"min {dets.min() if len(dets) else None}")
        ltypes, _, _ = gmsh.model.mesh.getElements(1)
        check("gmsh order 2: boundary lines are 3-node (type 8)", list(ltypes) == [8], f"{list(ltypes)}")
    finally:
        gmsh.finalize()


def check_vtu2(path, exp):
    m = meshio.read(path, file_format="vtu")
    cells = [c for c in m.cells if c.type == "quad8"]
    check("meshio vtu order 2: quad8 cells", len(cells) == 1 and len(cells[0].data) == len(exp["quads"]))
    if cells:
        check("meshio vtu order 2: connectivity == answer quads", np.array_equal(cells[0].data, np.array(exp["quads"])))


def main(argv):
    if len(argv) < 3:
        print(__doc__.strip().splitlines()[4])
        return 2
    with open(argv[1]) as f:
        exp = json.load(f)
    for path in argv[2:]:
        if path.endswith(".inp"):
            guarded(f"meshio inp: read {path}", lambda p=path: check_inp(p, exp))
        elif path.endswith(".msh"):
            guarded(f"gmsh order 2: read {path}", lambda p=path: check_msh2(p, exp))
        elif path.endswith(".vtu"):
            guarded(f"meshio vtu order 2: read {path}", lambda p=path: check_vtu2(p, exp))
        else:
            print(f"unknown file type: {path}")
            return 2
    return summary()


if __name__ == "__main__":
    sys.exit(main(sys.argv))
