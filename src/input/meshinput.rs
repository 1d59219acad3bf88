//! Triangle- and quad-mesh input: validation into a `TriMesh` (indices, degenerate and duplicate elements,
//! orientation, manifoldness, features as existing edges), boundary loops, corners, and the quad-to-triangle split
//! along the diagonal with the better worst angle over all steps.

use crate::input::domain::Transform;
use crate::mesh::geom::{self, P2};
use crate::mesh::trimesh::{TriMesh, NONE};
use crate::problem::{Problem, ProblemKind, Result};
use crate::request::Pt;
use std::collections::{HashMap, HashSet};

fn bad(ptr: impl Into<String>, reason: impl Into<String>) -> Problem {
    Problem::at(ProblemKind::InvalidMesh, ptr, reason)
}

fn check_vertices(vertices: &[Pt]) -> Result<Transform> {
    for (i, p) in vertices.iter().enumerate() {
        if !p[0].is_finite() || !p[1].is_finite() {
            return Err(bad(
                format!("/geometry/vertices/{i}"),
                "coordinates must be finite numbers",
            ));
        }
    }
    if vertices.len() < 3 {
        return Err(bad(
            "/geometry/vertices",
            format!(
                "a mesh needs at least 3 vertices, it has {}",
                vertices.len()
            ),
        ));
    }
    Transform::fit(vertices).map_err(|r| bad("/geometry/vertices", r))
}

fn check_index(i: i64, n: usize, ptr: String) -> Result<u32> {
    if i < 0 || i as u64 >= n as u64 {
        return Err(bad(
            ptr,
            format!(
                "vertex index {i} is out of range 0..{}",
                n.saturating_sub(1)
            ),
        ));
    }
    Ok(i as u32)
}

/// How the input elements are named in messages: the element list ("triangles" or "quads") and, per triangle,
/// its input element.
struct ElemNames<'a> {
    elem: &'a str,
    elem_of_tri: &'a [usize],
}

impl ElemNames<'_> {
    /// JSON pointer of input element e.
    fn pointer(&self, e: usize) -> String {
        format!("/geometry/{}/{e}", self.elem)
    }
}

/// The feature edges of the mesh: constrained half-edges (boundary and features) and each feature vertex's
/// feature neighbours.
struct FeatureEdges {
    constrained: Vec<bool>,
    fadj: HashMap<u32, Vec<u32>>,
}

/// Validates a triangle mesh (indices into `vertices`) and builds the TriMesh. `names.elem` names the element
/// list in pointers ("triangles"); `names.elem_of_tri` maps each triangle back to its input element for messages.
fn build(
    vertices: &[Pt],
    tris_in: Vec<[u32; 3]>,
    names: ElemNames,
    features: &[[i64; 2]],
    corner_angle_deg: f64,
    transform: Transform,
    steps: &[Vec<P2>],
) -> Result<TriMesh> {
    let n = vertices.len();
    let pts: Vec<P2> = vertices.iter().map(|&p| transform.to_internal(p)).collect();
    let mut tris = tris_in;
    check_elements(&pts, &mut tris, &names)?;
    check_inverted_at_steps(&tris, &names, steps)?;
    let (remap, verts) = compact_vertices(&pts, &tris);
    let tris: Vec<[u32; 3]> = tris.iter().map(|t| t.map(|v| remap[v as usize])).collect();
    let opp = TriMesh::build_opp(&tris).map_err(|(t, _, why)| {
        bad(
            format!("/geometry/{}/{}", names.elem, names.elem_of_tri[t]),
            why.to_string(),
        )
    })?;
    let nv = verts.len();
    let out_b = boundary_fans(&tris, &opp, &remap, nv)?;
    let FeatureEdges { constrained, fadj } = feature_edges(features, n, &remap, &tris, &opp)?;
    let loops = boundary_loops(&tris, &opp, &out_b, &verts)?;
    let corner = corner_flags(&loops, &verts, &out_b, &fadj, corner_angle_deg);
    let fchains = feature_chains(&fadj, &corner);
    let mut corners: Vec<u32> = (0..nv as u32).filter(|&v| corner[v as usize]).collect();
    corners.sort_by_key(|&v| remap.iter().position(|&r| r == v).unwrap_or(usize::MAX));
    let m = TriMesh {
        verts,
        tris,
        opp,
        constrained,
        point_vertex: remap,
        loop_reversed: vec![false; loops.len()],
        loops,
        features: fchains,
        corner,
        corners,
        h: 0.0,
        size: Vec::new(),
        sized: false,
    };
    m.check()
        .map_err(|e| Problem::new(ProblemKind::Internal, format!("mesh invariant: {e}")))?;
    Ok(m)
}

/// Refuses degenerate, duplicate and mixed-orientation elements; turns a clockwise mesh counter-clockwise.
fn check_elements(pts: &[P2], tris: &mut [[u32; 3]], names: &ElemNames) -> Result<()> {
    let elem_of_tri = names.elem_of_tri;
    let mut seen: HashMap<[u32; 3], usize> = HashMap::new();
    let mut sign = 0.0f64;
    for (t, tri) in tris.iter().enumerate() {
        let e = elem_of_tri[t];
        if tri[0] == tri[1] || tri[1] == tri[2] || tri[0] == tri[2] {
            return Err(bad(names.pointer(e), "repeats a vertex"));
        }
        let o = geom::orient(
            pts[tri[0] as usize],
            pts[tri[1] as usize],
            pts[tri[2] as usize],
        );
        if o == 0.0 {
            return Err(bad(names.pointer(e), "has zero area"));
        }
        if sign == 0.0 {
            sign = o.signum();
        } else if o.signum() != sign {
            return Err(bad(
                names.pointer(e),
                "is oriented against the others (mixed orientation)",
            ));
        }
        let mut key = *tri;
        key.sort_unstable();
        if let Some(&first) = seen.get(&key) {
            if elem_of_tri[first] != e {
                return Err(bad(
                    names.pointer(e),
                    format!("duplicates element {}", elem_of_tri[first]),
                ));
            }
            return Err(bad(
                names.pointer(e),
                "is degenerate (its split triangles coincide)",
            ));
        }
        seen.insert(key, t);
    }
    if sign < 0.0 {
        for t in tris.iter_mut() {
            t.swap(1, 2);
        }
    }
    Ok(())
}

/// Refuses a triangle that is inverted or flat at a step.
fn check_inverted_at_steps(tris: &[[u32; 3]], names: &ElemNames, steps: &[Vec<P2>]) -> Result<()> {
    for (k, s) in steps.iter().enumerate() {
        for (t, tri) in tris.iter().enumerate() {
            if geom::orient(s[tri[0] as usize], s[tri[1] as usize], s[tri[2] as usize]) <= 0.0 {
                return Err(Problem::at(
                    ProblemKind::InvalidSteps,
                    format!("/steps/{k}"),
                    format!(
                        "{} {} is inverted or flat at step {}",
                        names.elem.trim_end_matches('s'),
                        names.elem_of_tri[t],
                        k + 1
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// Drops vertices no triangle references: (new index per input vertex or u32::MAX, kept positions in input
/// order).
fn compact_vertices(pts: &[P2], tris: &[[u32; 3]]) -> (Vec<u32>, Vec<P2>) {
    let mut remap = vec![u32::MAX; pts.len()];
    let mut verts = Vec::new();
    for tri in tris {
        for &v in tri {
            if remap[v as usize] == u32::MAX {
                remap[v as usize] = 0;
            }
        }
    }
    for (v, r) in remap.iter_mut().enumerate() {
        if *r == 0 {
            *r = verts.len() as u32;
            verts.push(pts[v]);
        }
    }
    (remap, verts)
}

/// Per vertex, its outgoing boundary half-edge (NONE inside); refuses a vertex where two boundary fans meet.
fn boundary_fans(tris: &[[u32; 3]], opp: &[u32], remap: &[u32], nv: usize) -> Result<Vec<u32>> {
    let mut out_b = vec![NONE; nv];
    for h in 0..opp.len() {
        if opp[h] == NONE {
            let t = tris[h / 3];
            let a = t[h % 3] as usize;
            if out_b[a] != NONE {
                let orig = remap.iter().position(|&r| r == a as u32).unwrap_or(0);
                return Err(bad(
                    format!("/geometry/vertices/{orig}"),
                    "non-manifold vertex: two boundary fans meet here",
                ));
            }
            out_b[a] = h as u32;
        }
    }
    Ok(out_b)
}

/// Features as existing edges of the mesh: their half-edges constrained, their vertices' feature neighbours.
fn feature_edges(
    features: &[[i64; 2]],
    n: usize,
    remap: &[u32],
    tris: &[[u32; 3]],
    opp: &[u32],
) -> Result<FeatureEdges> {
    let mut edge_he: HashMap<(u32, u32), u32> = HashMap::new();
    for (h, _) in opp.iter().enumerate() {
        let t = tris[h / 3];
        edge_he.insert((t[h % 3], t[(h % 3 + 1) % 3]), h as u32);
    }
    let mut constrained: Vec<bool> = opp.iter().map(|&o| o == NONE).collect();
    let mut fadj: HashMap<u32, Vec<u32>> = HashMap::new();
    let mut fset: HashSet<(u32, u32)> = HashSet::new();
    for (k, f) in features.iter().enumerate() {
        let a = check_index(f[0], n, format!("/geometry/features/{k}/0"))?;
        let b = check_index(f[1], n, format!("/geometry/features/{k}/1"))?;
        let (ra, rb) = (remap[a as usize], remap[b as usize]);
        let h1 = if ra == u32::MAX || rb == u32::MAX {
            None
        } else {
            edge_he
                .get(&(ra, rb))
                .or_else(|| edge_he.get(&(rb, ra)))
                .copied()
        };
        let Some(h) = h1 else {
            return Err(bad(
                format!("/geometry/features/{k}"),
                format!("[{a}, {b}] is not an edge of the mesh"),
            ));
        };
        constrained[h as usize] = true;
        if opp[h as usize] != NONE {
            constrained[opp[h as usize] as usize] = true;
        }
        if fset.insert((ra.min(rb), ra.max(rb))) {
            fadj.entry(ra).or_default().push(rb);
            fadj.entry(rb).or_default().push(ra);
        }
    }
    Ok(FeatureEdges { constrained, fadj })
}

/// The closed boundary loops (each from its smallest vertex), largest signed area first.
fn boundary_loops(
    tris: &[[u32; 3]],
    opp: &[u32],
    out_b: &[u32],
    verts: &[P2],
) -> Result<Vec<Vec<u32>>> {
    let mut visited = vec![false; opp.len()];
    let mut loops: Vec<Vec<u32>> = Vec::new();
    for h0 in 0..opp.len() {
        if opp[h0] != NONE || visited[h0] {
            continue;
        }
        let mut chain = Vec::new();
        let mut h = h0;
        while !visited[h] {
            visited[h] = true;
            let t = tris[h / 3];
            chain.push(t[h % 3]);
            let b = t[(h % 3 + 1) % 3];
            h = out_b[b as usize] as usize;
            if h == NONE as usize {
                return Err(bad("/geometry", "the boundary is not closed"));
            }
        }
        if let Some(pos) = chain
            .iter()
            .enumerate()
            .min_by_key(|(_, &v)| v)
            .map(|(i, _)| i)
        {
            chain.rotate_left(pos);
        }
        loops.push(chain);
    }
    let area_of =
        |c: &Vec<u32>| geom::loop_area(&c.iter().map(|&v| verts[v as usize]).collect::<Vec<_>>());
    loops.sort_by(|a, b| area_of(b).total_cmp(&area_of(a)).then(a[0].cmp(&b[0])));
    Ok(loops)
}

/// Does the polyline a-b-c turn at b by more than thr (radians)?
fn turns_over(a: P2, b: P2, c: P2, thr: f64) -> bool {
    let (u, w) = (geom::sub(b, a), geom::sub(c, b));
    geom::cross(u, w).atan2(geom::dot(u, w)).abs() > thr
}

/// Corners: boundary turning angle over the threshold, feature ends / kinks / junctions.
fn corner_flags(
    loops: &[Vec<u32>],
    verts: &[P2],
    out_b: &[u32],
    fadj: &HashMap<u32, Vec<u32>>,
    corner_angle_deg: f64,
) -> Vec<bool> {
    let nv = verts.len();
    let thr = (corner_angle_deg + 1e-3).to_radians();
    let mut corner = vec![false; nv];
    for l in loops {
        let m = l.len();
        for i in 0..m {
            let (a, b, c) = (
                verts[l[(i + m - 1) % m] as usize],
                verts[l[i] as usize],
                verts[l[(i + 1) % m] as usize],
            );
            if turns_over(a, b, c, thr) {
                corner[l[i] as usize] = true;
            }
        }
    }
    let is_bv: Vec<bool> = (0..nv).map(|v| out_b[v] != NONE).collect();
    for (&v, adj) in fadj {
        if adj.len() != 2 || is_bv[v as usize] {
            corner[v as usize] = true;
        } else {
            let (a, b, c) = (
                verts[adj[0] as usize],
                verts[v as usize],
                verts[adj[1] as usize],
            );
            if turns_over(a, b, c, thr) {
                corner[v as usize] = true;
            }
        }
    }
    corner
}

/// Feature chains between corners, walked from the corners first, then from the other feature vertices.
fn feature_chains(fadj: &HashMap<u32, Vec<u32>>, corner: &[bool]) -> Vec<Vec<u32>> {
    let mut used: HashSet<(u32, u32)> = HashSet::new();
    let mut fchains: Vec<Vec<u32>> = Vec::new();
    let mut starts: Vec<u32> = fadj
        .keys()
        .copied()
        .filter(|&v| corner[v as usize])
        .collect();
    starts.sort_unstable();
    let mut rest: Vec<u32> = fadj.keys().copied().collect();
    rest.sort_unstable();
    starts.extend(rest);
    for s in starts {
        let mut adj_s = fadj[&s].clone();
        adj_s.sort_unstable();
        for nb in adj_s {
            if used.contains(&(s.min(nb), s.max(nb))) {
                continue;
            }
            let mut chain = vec![s];
            let (mut prev, mut cur) = (s, nb);
            loop {
                used.insert((prev.min(cur), prev.max(cur)));
                chain.push(cur);
                if corner[cur as usize] || cur == s {
                    break;
                }
                let next = fadj[&cur]
                    .iter()
                    .copied()
                    .find(|&x| x != prev && !used.contains(&(cur.min(x), cur.max(x))));
                match next {
                    Some(x) => {
                        prev = cur;
                        cur = x;
                    }
                    None => break,
                }
            }
            fchains.push(chain);
        }
    }
    fchains
}

/// Triangle-mesh input -> (TriMesh, transform, steps in internal coordinates).
pub fn from_triangles(
    vertices: &[Pt],
    triangles: &[[i64; 3]],
    features: &[[i64; 2]],
    corner_angle_deg: f64,
    steps: &[Vec<Pt>],
) -> Result<(TriMesh, Transform, Vec<Vec<P2>>)> {
    let t = check_vertices(vertices)?;
    if triangles.is_empty() {
        return Err(bad("/geometry/triangles", "the mesh has no triangles"));
    }
    let n = vertices.len();
    let mut tris = Vec::with_capacity(triangles.len());
    for (k, tri) in triangles.iter().enumerate() {
        let mut out = [0u32; 3];
        for j in 0..3 {
            out[j] = check_index(tri[j], n, format!("/geometry/triangles/{k}/{j}"))?;
        }
        tris.push(out);
    }
    let st = crate::input::steps::check_steps(steps, n, &t)?;
    let elem: Vec<usize> = (0..tris.len()).collect();
    let names = ElemNames {
        elem: "triangles",
        elem_of_tri: &elem,
    };
    let m = build(vertices, tris, names, features, corner_angle_deg, t, &st)?;
    Ok((m, t, st))
}

fn worst_angle(p: [P2; 3]) -> f64 {
    let mut w = f64::INFINITY;
    for i in 0..3 {
        let a = geom::sub(p[(i + 1) % 3], p[i]);
        let b = geom::sub(p[(i + 2) % 3], p[i]);
        w = w.min(geom::cross(a, b).atan2(geom::dot(a, b)));
    }
    w
}

/// Quad-mesh input: each quad split along the diagonal with the better worst angle over the initial geometry and
/// all steps; a quad that inverts at a step whichever diagonal splits it is refused.
pub fn from_quads(
    vertices: &[Pt],
    quads: &[[i64; 4]],
    features: &[[i64; 2]],
    corner_angle_deg: f64,
    steps: &[Vec<Pt>],
) -> Result<(TriMesh, Transform, Vec<Vec<P2>>)> {
    let t = check_vertices(vertices)?;
    if quads.is_empty() {
        return Err(bad("/geometry/quads", "the mesh has no quads"));
    }
    let n = vertices.len();
    let st = crate::input::steps::check_steps(steps, n, &t)?;
    let pts: Vec<P2> = vertices.iter().map(|&p| t.to_internal(p)).collect();
    // orientation of the whole mesh from the sum of areas
    let mut qs = Vec::with_capacity(quads.len());
    let mut total = 0.0;
    for (k, q) in quads.iter().enumerate() {
        let mut out = [0u32; 4];
        for j in 0..4 {
            out[j] = check_index(q[j], n, format!("/geometry/quads/{k}/{j}"))?;
        }
        let mut s = out.to_vec();
        s.sort_unstable();
        s.dedup();
        if s.len() < 4 {
            return Err(bad(format!("/geometry/quads/{k}"), "repeats a vertex"));
        }
        total += geom::loop_area(&out.map(|i| pts[i as usize]));
        qs.push(out);
    }
    let sign = if total < 0.0 { -1.0 } else { 1.0 };
    let mut tris = Vec::with_capacity(2 * qs.len());
    let mut elem = Vec::with_capacity(2 * qs.len());
    let geoms: Vec<&Vec<P2>> = std::iter::once(&pts).chain(st.iter()).collect();
    for (k, q) in qs.iter().enumerate() {
        let splits = [
            [[q[0], q[1], q[2]], [q[0], q[2], q[3]]],
            [[q[1], q[2], q[3]], [q[1], q[3], q[0]]],
        ];
        let mut score = [(0usize, f64::INFINITY); 2];
        for (d, sp) in splits.iter().enumerate() {
            for g in &geoms {
                for tri in sp {
                    let p = tri.map(|i| g[i as usize]);
                    let o = geom::orient(p[0], p[1], p[2]) * sign;
                    if o <= 0.0 {
                        score[d].0 += 1;
                    }
                    let p = if sign < 0.0 { [p[0], p[2], p[1]] } else { p };
                    score[d].1 = score[d].1.min(worst_angle(p));
                }
            }
        }
        // a step where both splits invert
        for (kk, g) in st.iter().enumerate() {
            let inv = |sp: &[[u32; 3]; 2]| {
                sp.iter().any(|tri| {
                    geom::orient(g[tri[0] as usize], g[tri[1] as usize], g[tri[2] as usize]) * sign
                        <= 0.0
                })
            };
            if inv(&splits[0]) && inv(&splits[1]) {
                return Err(Problem::at(
                    ProblemKind::InvalidSteps,
                    format!("/steps/{kk}"),
                    format!(
                        "quad {k} is inverted at step {} whichever diagonal splits it",
                        kk + 1
                    ),
                ));
            }
        }
        let d = if score[0].0 < score[1].0 || (score[0].0 == score[1].0 && score[0].1 >= score[1].1)
        {
            0
        } else {
            1
        };
        for tri in splits[d] {
            tris.push(tri);
            elem.push(k);
        }
    }
    // inverted-at-step triangles of the chosen split are reported in quality, not refused
    let names = ElemNames {
        elem: "quads",
        elem_of_tri: &elem,
    };
    let m = build(vertices, tris, names, features, corner_angle_deg, t, &[])?;
    Ok((m, t, st))
}

#[cfg(test)]
mod tests {
    use super::*;
    fn grid(n: usize) -> (Vec<Pt>, Vec<[i64; 3]>) {
        let mut v = Vec::new();
        for j in 0..=n {
            for i in 0..=n {
                v.push([i as f64, j as f64]);
            }
        }
        let mut t = Vec::new();
        let id = |i: usize, j: usize| (j * (n + 1) + i) as i64;
        for j in 0..n {
            for i in 0..n {
                t.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                t.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
            }
        }
        (v, t)
    }
    #[test]
    fn grid_mesh_loops_and_corners() {
        let (v, t) = grid(3);
        let (m, _, _) = from_triangles(&v, &t, &[[5, 6]], 30.0, &[]).expect("valid");
        assert_eq!(m.loops.len(), 1);
        assert_eq!(m.loops[0].len(), 12);
        assert!(m.corner[0] && m.corner[3] && m.corner[12] && m.corner[15]);
        assert_eq!(m.features.len(), 1);
    }
    #[test]
    fn errors_name_the_element() {
        let (v, mut t) = grid(2);
        t[3][1] = 99;
        let e = from_triangles(&v, &t, &[], 30.0, &[]).unwrap_err();
        assert_eq!(e.errors[0].pointer, "/geometry/triangles/3/1");
        let (v, mut t) = grid(2);
        t.push(t[0]);
        let e = from_triangles(&v, &t, &[], 30.0, &[]).unwrap_err();
        assert_eq!(e.errors[0].pointer, "/geometry/triangles/8");
        // a fin: a third triangle on edge (0,4)
        let (mut v, mut t) = grid(2);
        v.push([1.0, -1.0]);
        t.push([0, 9, 4]);
        let e = from_triangles(&v, &t, &[], 30.0, &[]).unwrap_err();
        assert_eq!(e.kind, ProblemKind::InvalidMesh);
    }
    #[test]
    fn inverted_step_is_named() {
        let (v, t) = grid(1);
        let mut s = v.clone();
        s[3] = [2.0, -1.0];
        let e = from_triangles(&v, &t, &[], 30.0, &[s]).unwrap_err();
        assert_eq!(e.kind, ProblemKind::InvalidSteps);
        assert_eq!(e.errors[0].pointer, "/steps/0");
    }
    #[test]
    fn quads_split() {
        let v = vec![[0., 0.], [1., 0.], [1., 1.], [0., 1.]];
        let (m, _, _) = from_quads(&v, &[[0, 1, 2, 3]], &[], 30.0, &[]).expect("valid");
        assert_eq!(m.tris.len(), 2);
    }
}
