#!/usr/bin/env python3
"""Check quadmesh's Gmsh / VTK outputs with the real readers (the gmsh Python API and meshio).

Usage: python3 tests/clients/check_formats.py OUT.msh OUT.vtu OUT.vtk EXPECT.json

EXPECT.json is the JSON answer of the same request (fields vertices, quads, boundary, steps; optional name,
diagnostics.algorithm, groups: each named boundary group must be a physical curve of its own holding exactly its
edges, for gmsh and for meshio, and in the VTU / VTK files a point mask group_<name> that is 1 exactly on its
nodes). The input corners the physical points must name come from the repository request of the
answer's name (tests/data/shapes, tests/data/deform) or else from the answer's boundary chains (corners.py), not
from the file checked nor from diagnostics.corners. Prints one line per check and a closing "N passed, M failed"
line; exits 1 on any failure, 2 on bad usage or missing modules.

Requirements:
  pip:    pip install gmsh meshio numpy      (tested with gmsh 4.15.2, meshio 5.3.5, numpy 2.4)
  Debian: the gmsh wheel's libgmsh.so links X11/OpenGL libraries even when used headless. On Debian 12 (bookworm)
          they come from:
            apt-get install -y libglu1-mesa libgl1 libopengl0 libglx0 libglvnd0 libx11-6 libxext6 libxrender1 \
              libxcursor1 libxfixes3 libxft2 libxinerama1 libfontconfig1 libfreetype6 libgomp1
          (all of them are already present on the project's `rust` machine image; `import gmsh` fails with
          "OSError: libGLU.so.1: cannot open shared object file" or similar when one is missing).

Reader quirks this script knows about:
  - meshio maps $ElementData onto the element blocks by position and refuses data that does not cover every
    element, so quadmesh writes the quad block first and gives the line / point elements a value too (the minimum
    over their adjacent quads);
  - meshio keeps only the last $NodeData of a given view name: the .msh has one view "displacement" with one
    time step per request step, so meshio sees one "displacement" array (the last step) while gmsh sees
    NbTimeStep == K; the .vtu/.vtk carry one array "displacement_step_k" per step;
  - meshio rejects VTK XML type="String" arrays, so the .vtu FieldData strings are UInt8 bytes ending in 0;
  - meshio adds "gmsh:dim_tags" point data for .msh files, ignored here.
"""

import json
import re
import sys

try:
    import numpy as np
    import meshio
    import gmsh
except ImportError as exc:  # pragma: no cover - environment problem, not a format problem
    print(f"FAIL import: {exc} (pip install gmsh meshio numpy; see the Debian packages at the top of this file)")
    sys.exit(2)

from checks import check, guarded, summary  # noqa: E402 - beside this script
from corners import corners_match, expected_corners  # noqa: E402 - beside this script


def chain_is_closed(name):
    return name == "outer" or name.startswith("hole_")


def chain_edges(chain, closed):
    edges = [(chain[i], chain[i + 1]) for i in range(len(chain) - 1)]
    if closed and len(chain) >= 3:
        edges.append((chain[-1], chain[0]))
    return edges


def check_gmsh(path, exp):
    verts = np.array(exp["vertices"], dtype=float).reshape(-1, 2)
    quads = np.array(exp["quads"], dtype=np.int64).reshape(-1, 4)
    boundary = exp["boundary"]
    steps = exp.get("steps") or []
    gmsh.initialize(readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 1)
        gmsh.option.setNumber("General.Verbosity", 2)  # errors and warnings only
        gmsh.open(path)

        tags, coords, _ = gmsh.model.mesh.getNodes()
        check("gmsh: node count", len(tags) == len(verts), f"{len(tags)} != {len(verts)}")
        xyz = np.full((len(verts), 3), np.nan)
        idx = np.asarray(tags, dtype=np.int64) - 1
        if len(idx) and idx.min() >= 0 and idx.max() < len(verts):
            xyz[idx] = np.asarray(coords).reshape(-1, 3)
        check("gmsh: node coordinates exact", np.array_equal(xyz[:, :2], verts) and not np.any(xyz[:, 2]))

        types, etags2, enodes = gmsh.model.mesh.getElements(2)
        nq = sum(len(enodes[i]) // 4 for i, t in enumerate(types) if t == 3)
        check("gmsh: quad elements (type 3)", nq == len(quads), f"{nq} != {len(quads)}")
        conn = np.concatenate([np.asarray(enodes[i]) for i, t in enumerate(types) if t == 3] or [np.zeros(0)])
        check("gmsh: quad connectivity", np.array_equal(conn.reshape(-1, 4).astype(np.int64) - 1, quads))

        g2 = gmsh.model.getPhysicalGroups(2)
        check("gmsh: one dim-2 physical group", len(g2) == 1, f"{g2}")
        check("gmsh: dim-2 name", [gmsh.model.getPhysicalName(2, t) for _, t in g2] == ["surface"])

        g1 = sorted(gmsh.model.getPhysicalGroups(1), key=lambda dt: dt[1])
        # the chains' physical curves, then one per named boundary group (the answer's groups, in order)
        groups = exp.get("groups") or []
        check("gmsh: dim-1 physical groups == len(boundary) + len(groups)", len(g1) == len(boundary) + len(groups),
              f"{len(g1)} != {len(boundary)} + {len(groups)}")
        names1 = [gmsh.model.getPhysicalName(1, t) for _, t in g1]
        pattern = re.compile(r"^(outer|hole_\d+|feature_\d+)$")
        chain_names1 = names1[:len(boundary)]
        check("gmsh: dim-1 names", all(pattern.match(n) for n in chain_names1)
              and len(set(chain_names1)) == len(chain_names1)
              and (not names1 or names1[0] == "outer"), f"{names1}")

        def curve_edges(ptag):
            edges = []
            for ent in gmsh.model.getEntitiesForPhysicalGroup(1, ptag):
                ltypes, _, lnodes = gmsh.model.mesh.getElements(1, int(ent))
                for i, t in enumerate(ltypes):
                    if t == 1:
                        n = np.asarray(lnodes[i], dtype=np.int64) - 1
                        edges += [tuple(e) for e in n.reshape(-1, 2).tolist()]
            return edges

        for (_, ptag), name, chain in zip(g1, names1, boundary):
            edges = curve_edges(ptag)
            want = chain_edges(chain, chain_is_closed(name))
            check(f"gmsh: curve '{name}' edges follow its boundary chain", edges == want,
                  f"{len(edges)} edges vs {len(want)} expected")
        if groups:
            check("gmsh: group curve names (after the chains, in answer order)",
                  names1[len(boundary):] == [g["name"] for g in groups], f"{names1[len(boundary):]}")
            loop_edges = {frozenset(e) for c in boundary for e in chain_edges(c, True)}
            for (_, ptag), g in zip(g1[len(boundary):], groups):
                edges = curve_edges(ptag)
                want = [tuple(e) for e in g["edges"]]
                check(f"gmsh: group '{g['name']}' curve = its edges", edges == want,
                      f"{len(edges)} edges vs {len(want)} expected")
                check(f"gmsh: group '{g['name']}' edges are boundary loop edges",
                      bool(want) and all(frozenset(e) in loop_edges for e in want))

        g0 = sorted(gmsh.model.getPhysicalGroups(0), key=lambda dt: dt[1])
        names0 = [gmsh.model.getPhysicalName(0, t) for _, t in g0]
        # the input corners, found without this file (corners.py), are corner_1 ... corner_n, one 1-node point
        # element (type 15) each, in input order when they come from the request; any further corner_k is one node
        # on a boundary chain
        n_corners, corner_pts, source, ordered = expected_corners(exp)
        check("gmsh: dim-0 names", names0 == [f"corner_{i + 1}" for i in range(len(names0))], f"{names0}")
        at = []
        for _, ptag in g0:
            nodes = []
            for ent in gmsh.model.getEntitiesForPhysicalGroup(0, ptag):
                ptypes, _, pnodes = gmsh.model.mesh.getElements(0, int(ent))
                nodes += [int(t) - 1 for i, ty in enumerate(ptypes) if ty == 15 for t in pnodes[i]]
            at.append(nodes)
        check("gmsh: every corner_k is one node", all(len(n) == 1 and 0 <= n[0] < len(verts) for n in at),
              f"{[len(n) for n in at]}")
        # from the request the corners are exact (no snapped point is a corner_k); from the chains, at least
        if ordered:
            check(f"gmsh: exactly the {n_corners} corners of {source}", len(g0) == n_corners,
                  f"{len(g0)} dim-0 groups", always=True)
        else:
            check(f"gmsh: at least the {n_corners} corners of {source}", len(g0) >= n_corners,
                  f"{len(g0)} dim-0 groups", always=True)
        got = [n[0] for n in at[:n_corners] if len(n) == 1 and 0 <= n[0] < len(verts)]
        check(f"gmsh: corner_1 ... corner_{n_corners} at those corners" + (" in input order" if ordered else ""),
              corners_match(verts, got, corner_pts, ordered), f"{len(got)} nodes")
        on_chains = {v for c in boundary for v in c}
        extra = [n[0] for n in at[n_corners:] if len(n) == 1]
        check("gmsh: any further corner_k is a boundary chain vertex", all(v in on_chains for v in extra),
              f"{len(extra)} further")
        views = {gmsh.option.getString(f"View[{i}].Name"): t for i, t in enumerate(gmsh.view.getTags())}
        if check("gmsh: view scaled_jacobian", "scaled_jacobian" in views, f"views {sorted(views)}"):
            _, etags, data, _, ncomp = gmsh.view.getModelData(views["scaled_jacobian"], 0)
            quad_tags = {int(t) for i, ty in enumerate(types) if ty == 3 for t in etags2[i]}
            have = {int(t) for t, v in zip(etags, np.asarray(data).reshape(-1)) if np.isfinite(v)}
            check("gmsh: scaled_jacobian on every quad", ncomp == 1 and quad_tags <= have,
                  f"{len(quad_tags - have)} quads without a value")
        if steps:
            if check("gmsh: view displacement", "displacement" in views, f"views {sorted(views)}"):
                v = views["displacement"]
                nsteps = int(gmsh.option.getNumber(f"View[{gmsh.view.getIndex(v)}].NbTimeStep"))
                check("gmsh: displacement time steps == len(steps)", nsteps == len(steps), f"{nsteps}")
                for k, step in enumerate(steps[:nsteps]):
                    _, ntags, data, time, ncomp = gmsh.view.getModelData(v, k)
                    d = np.full((len(verts), 3), np.nan)
                    d[np.asarray(ntags, dtype=np.int64) - 1] = np.asarray(data).reshape(-1, 3)
                    want = np.array(step, dtype=float).reshape(-1, 2) - verts
                    check(f"gmsh: displacement step {k + 1} (time {time:g}) exact",
                          ncomp == 3 and np.array_equal(d[:, :2], want) and not np.any(d[:, 2]))
        else:
            check("gmsh: no displacement view without steps", "displacement" not in views)
    finally:
        gmsh.finalize()


def quad_cells(mesh):
    return [c for c in mesh.cells if c.type == "quad"]


def check_meshio(path, fmt, exp):
    verts = np.array(exp["vertices"], dtype=float).reshape(-1, 2)
    quads = np.array(exp["quads"], dtype=np.int64).reshape(-1, 4)
    steps = exp.get("steps") or []
    m = meshio.read(path, file_format=fmt)
    check(f"meshio {fmt}: points count", len(m.points) == len(verts), f"{len(m.points)} != {len(verts)}")
    check(f"meshio {fmt}: points exact", m.points.shape[0] == len(verts) and np.array_equal(m.points[:, :2], verts))
    qc = quad_cells(m)
    nq = sum(len(c.data) for c in qc)
    check(f"meshio {fmt}: quad cells", nq == len(quads), f"{nq} != {len(quads)}")
    if qc:
        check(f"meshio {fmt}: quad connectivity", np.array_equal(np.concatenate([c.data for c in qc]), quads))
    groups = exp.get("groups") or []
    if fmt != "gmsh":
        # VTK: each named boundary group is a 0/1 point mask "group_<name>", 1 exactly on its nodes
        for g in groups:
            key = f"group_{g['name']}"
            mask = m.point_data.get(key)
            if check(f"meshio {fmt}: point mask {key}", mask is not None, f"{sorted(m.point_data)}"):
                got = sorted(np.flatnonzero(np.asarray(mask).reshape(-1)).tolist())
                check(f"meshio {fmt}: {key} is 1 exactly on the group's nodes", got == sorted(g["vertices"]),
                      f"{len(got)} vs {len(g['vertices'])}")
    names = sorted(k for k in m.point_data if not k.startswith("gmsh:") and not k.startswith("group_"))
    if fmt == "gmsh":
        want = ["displacement"] if steps else []
        check(f"meshio {fmt}: point data names (one view, last step kept)", names == want, f"{names}")
        if steps and names == want:
            d = np.asarray(m.point_data["displacement"])
            last = np.array(steps[-1], dtype=float).reshape(-1, 2) - verts
            check(f"meshio {fmt}: displacement = last step", np.array_equal(d[:, :2], last))
    else:
        check(f"meshio {fmt}: point data count == steps", len(names) == len(steps), f"{names}")
        want = sorted(f"displacement_step_{k + 1}" for k in range(len(steps)))
        check(f"meshio {fmt}: point data names", names == want, f"{names}")
        for k, step in enumerate(steps):
            key = f"displacement_step_{k + 1}"
            if key in m.point_data:
                d = np.asarray(m.point_data[key])
                want_d = np.array(step, dtype=float).reshape(-1, 2) - verts
                check(f"meshio {fmt}: {key} exact", d.shape == (len(verts), 3) and np.array_equal(d[:, :2], want_d))
    if fmt == "gmsh" and groups:
        # meshio: each group is a named dim-1 physical tag whose line cells are exactly its edges
        phys = m.cell_data.get("gmsh:physical")
        for g in groups:
            tag_dim = m.field_data.get(g["name"])
            ok_name = tag_dim is not None and int(tag_dim[1]) == 1
            if not check(f"meshio {fmt}: group '{g['name']}' is a dim-1 physical name", ok_name,
                         f"{sorted(m.field_data)}"):
                continue
            got = []
            for i, c in enumerate(m.cells):
                if c.type == "line" and phys is not None:
                    got += [tuple(e) for e in np.asarray(c.data)[np.asarray(phys[i]) == int(tag_dim[0])].tolist()]
            want = [tuple(e) for e in g["edges"]]
            check(f"meshio {fmt}: group '{g['name']}' line cells = its edges", got == want,
                  f"{len(got)} vs {len(want)}")
    sj = m.cell_data.get("scaled_jacobian")
    if check(f"meshio {fmt}: cell data scaled_jacobian", sj is not None, f"{sorted(m.cell_data)}"):
        blocks = [np.asarray(sj[i]) for i, c in enumerate(m.cells) if c.type == "quad"]
        ok = sum(len(b) for b in blocks) == len(quads) and all(np.all(np.isfinite(b)) for b in blocks)
        check(f"meshio {fmt}: scaled_jacobian on the quads", ok)
    if fmt == "vtu":
        def text(key):
            a = np.asarray(m.field_data.get(key, []), dtype=np.uint8)
            return bytes(a[:-1]).decode("utf-8") if len(a) and a[-1] == 0 else None
        check("meshio vtu: field data name", text("name") == (exp.get("name") or ""), f"{text('name')!r}")
        alg = (exp.get("diagnostics") or {}).get("algorithm")
        if alg is not None:
            check("meshio vtu: field data algorithm", text("algorithm") == alg, f"{text('algorithm')!r}")
        reason = (exp.get("diagnostics") or {}).get("fallback_reason") or ""
        check("meshio vtu: field data fallback_reason", text("fallback_reason") == reason)


def main(argv):
    if len(argv) != 5:
        print(__doc__.strip().splitlines()[2])
        return 2
    msh, vtu, vtk, expect = argv[1:]
    with open(expect) as f:
        exp = json.load(f)
    guarded("gmsh: read", lambda: check_gmsh(msh, exp))
    guarded("meshio gmsh: read", lambda: check_meshio(msh, "gmsh", exp))
    guarded("meshio vtu: read", lambda: check_meshio(vtu, "vtu", exp))
    guarded("meshio vtk: read", lambda: check_meshio(vtk, "vtk", exp))
    return summary()


if __name__ == "__main__":
    sys.exit(main(sys.argv))
