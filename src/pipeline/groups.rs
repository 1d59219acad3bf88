//! Named boundary groups → the quad edges on them: the answer's `groups`, which the `inp` and MSH writers read.
//!
//! The quad mesh keeps the input boundary: every vertex of a loop's boundary chain lies on that loop's input
//! polyline (to rounding) and every input corner is a chain vertex. Each chain vertex is located by arc length
//! along its loop's input polyline (`second_order::Polyline::locate`, searching outwards from the previous
//! vertex's segment, so a vertex is found on its own part of the loop even where the loop comes back near
//! itself). A quad edge (u, v) of the chain belongs to the input edge holding the arc length halfway between its
//! ends, the shorter way round the loop: the point where order 2 puts its mid-side node. The assignment therefore
//! does not depend on how densely the loop is sampled: with many input points per quad edge, the edge goes to the
//! input edge under its middle; with many quad edges per input edge, each goes to that input edge. A quad edge
//! across an input vertex that is not a corner (so not always a mesh vertex) goes to the side holding its middle.
//! A group whose input edges hold no quad edge's middle (input edges much shorter than h) gets the quad edge over
//! the middle of its longest input edge, so that no group the request names is empty.
//!
//! Invariants: every quad edge of a loop belongs to exactly one input edge of that loop (groups of disjoint input
//! edges have disjoint quad edges, up to the non-empty rule); a group's edges keep the chain's direction and order
//! (loop by loop, in the order the entries name them); entries of one name (a DXF layer on several loops) are one
//! group; `vertices` are the edges' ends and, with order 2, their mid-side nodes, ascending.

use super::job::Meshed;
use super::second_order::{Polyline, ON_POLYLINE_REL};
use crate::io::NamedChain;
use crate::request::{BoundaryGroup, GroupAnswer, Pt};
use std::collections::{BTreeSet, HashMap};

/// One quad edge of a loop chain located on the loop's input polyline.
struct LocatedEdge {
    ends: [u32; 2],
    /// Arc length of the first end and the signed arc length to the second (the shorter way round).
    start: f64,
    delta: f64,
    /// The input edge holding the middle.
    input_edge: usize,
}

/// The quad edges of a closed chain, each with the input edge it belongs to (edges whose ends cannot be located
/// are left out: a chain vertex the mesh does not have, an empty polyline).
fn locate_edges(verts: &[Pt], chain: &NamedChain, h: f64) -> Vec<LocatedEdge> {
    let poly = Polyline::new(&chain.input, true);
    let len = poly.length();
    let tol = ON_POLYLINE_REL * h;
    let mut hint = 0;
    let located: Vec<Option<f64>> = chain
        .vertices
        .iter()
        .map(|&v| {
            let r = verts
                .get(v as usize)
                .and_then(|&p| poly.locate(p, hint, tol));
            if let Some((_, i)) = r {
                hint = i;
            }
            r.map(|r| r.0)
        })
        .collect();
    let n = chain.vertices.len();
    // a NaN length (non-finite input) counts as empty
    if n < 3 || len.is_nan() || len <= 0.0 {
        return Vec::new();
    }
    (0..n)
        .filter_map(|i| {
            let j = (i + 1) % n;
            let (su, sv) = (located[i]?, located[j]?);
            let delta = (sv - su + 0.5 * len).rem_euclid(len) - 0.5 * len;
            Some(LocatedEdge {
                ends: [chain.vertices[i], chain.vertices[j]],
                start: su,
                delta,
                input_edge: poly.position(su + 0.5 * delta).0,
            })
        })
        .collect()
}

/// The edge of `edges` whose arc-length span holds arc length `s` of a loop of length `len` (the nearest by its
/// middle when rounding leaves `s` in none).
fn edge_over(edges: &[LocatedEdge], s: f64, len: f64) -> Option<usize> {
    let gap = |e: &LocatedEdge| {
        let mid = e.start + 0.5 * e.delta;
        let d = (s - mid + 0.5 * len).rem_euclid(len) - 0.5 * len;
        (d.abs() - 0.5 * e.delta.abs()).max(0.0) + 1e-3 * d.abs()
    };
    (0..edges.len()).min_by(|&a, &b| gap(&edges[a]).total_cmp(&gap(&edges[b])))
}

/// The cumulative arc length at each input vertex of a closed loop, and the loop's length last.
fn arc_lengths(pts: &[Pt]) -> Vec<f64> {
    let mut cum = vec![0.0];
    for i in 0..pts.len() {
        let (a, b) = (pts[i], pts[(i + 1) % pts.len()]);
        cum.push(cum[i] + (b[0] - a[0]).hypot(b[1] - a[1]));
    }
    cum
}

/// One group entry's quad edges on its loop.
fn entry_edges(g: &BoundaryGroup, chain: &NamedChain, located: &[LocatedEdge]) -> Vec<[u32; 2]> {
    let wanted: BTreeSet<usize> = g.edges.iter().copied().collect();
    let edges: Vec<[u32; 2]> = located
        .iter()
        .filter(|e| wanted.contains(&e.input_edge))
        .map(|e| e.ends)
        .collect();
    if !edges.is_empty() {
        return edges;
    }
    // no quad edge's middle on these input edges: the one over the middle of the longest of them
    let cum = arc_lengths(&chain.input);
    let len = cum.last().copied().unwrap_or(0.0);
    let longest = wanted
        .iter()
        .filter(|&&e| e + 1 < cum.len())
        .max_by(|&&a, &&b| (cum[a + 1] - cum[a]).total_cmp(&(cum[b + 1] - cum[b])));
    longest
        .and_then(|&e| edge_over(located, 0.5 * (cum[e] + cum[e + 1]), len))
        .map(|i| vec![located[i].ends])
        .unwrap_or_default()
}

/// Sets `m.answer.groups` from the geometry's group entries (after order 2, whose mid-side nodes join the vertex
/// lists). Entries naming a loop the mesh has no closed chain for are skipped (the request checks refuse them).
pub fn attach(m: &mut Meshed, groups: &[BoundaryGroup]) {
    if groups.is_empty() {
        return;
    }
    let h = m.answer.diagnostics.target_edge_length;
    let mut located: HashMap<usize, Vec<LocatedEdge>> = HashMap::new();
    let mut out: Vec<GroupAnswer> = Vec::new();
    for g in groups {
        let Some(chain) = m.chains.get(g.loop_index).filter(|c| c.closed) else {
            continue;
        };
        let loc = located
            .entry(g.loop_index)
            .or_insert_with(|| locate_edges(&m.answer.vertices, chain, h));
        let edges = entry_edges(g, chain, loc);
        let k = match out.iter().position(|o| o.name == g.name) {
            Some(k) => k,
            None => {
                out.push(GroupAnswer {
                    name: g.name.clone(),
                    loops: Vec::new(),
                    edges: Vec::new(),
                    vertices: Vec::new(),
                });
                out.len() - 1
            }
        };
        if !out[k].loops.contains(&g.loop_index) {
            out[k].loops.push(g.loop_index);
        }
        out[k].edges.extend(edges);
    }
    let mids = crate::io::edge_mids(&m.answer);
    for o in &mut out {
        let mut v: BTreeSet<u32> = BTreeSet::new();
        for &[a, b] in &o.edges {
            v.insert(a);
            v.insert(b);
            if let Some(&mid) = mids.get(&(a.min(b), a.max(b))) {
                v.insert(mid);
            }
        }
        o.vertices = v.into_iter().collect();
    }
    m.answer.groups = out;
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chain(input: Vec<Pt>, vertices: Vec<u32>) -> NamedChain {
        NamedChain {
            name: "outer".into(),
            closed: true,
            vertices,
            input,
        }
    }

    /// A 4 x 1 rectangle's boundary as 10 mesh edges (4 along the bottom, at `xs`, and the top, 1 on each side).
    fn rectangle_mesh_at(xs: [f64; 5]) -> Vec<Pt> {
        let mut v: Vec<Pt> = xs.iter().map(|&x| [x, 0.0]).collect();
        for i in (0..=4).rev() {
            v.push([i as f64, 1.0]);
        }
        v
    }

    fn rectangle_mesh() -> Vec<Pt> {
        rectangle_mesh_at([0.0, 1.0, 2.0, 3.0, 4.0])
    }

    #[test]
    fn coarse_input_many_mesh_edges_per_input_edge() {
        let verts = rectangle_mesh();
        let c = chain(
            vec![[0.0, 0.0], [4.0, 0.0], [4.0, 1.0], [0.0, 1.0]],
            (0..10).collect(),
        );
        let loc = locate_edges(&verts, &c, 1.0);
        let owners: Vec<usize> = loc.iter().map(|e| e.input_edge).collect();
        assert_eq!(owners, [0, 0, 0, 0, 1, 2, 2, 2, 2, 3]);
    }

    #[test]
    fn dense_input_many_input_edges_per_mesh_edge() {
        // the same rectangle sampled every 0.1 along the bottom (40 input edges there), mesh vertices every 1
        let mut input: Vec<Pt> = (0..40).map(|i| [i as f64 * 0.1, 0.0]).collect();
        input.extend([[4.0, 0.0], [4.0, 1.0], [0.0, 1.0]]);
        let verts = rectangle_mesh_at([0.0, 0.97, 2.02, 3.01, 4.0]);
        let c = chain(input, (0..10).collect());
        let loc = locate_edges(&verts, &c, 1.0);
        // the bottom mesh edges' middles: x = 0.485, 1.495, 2.515, 3.505
        let owners: Vec<usize> = loc.iter().map(|e| e.input_edge).collect();
        assert_eq!(owners, [4, 14, 25, 35, 40, 41, 41, 41, 41, 42]);
        // input edge 7 (x from 0.7 to 0.8) holds no middle: it gets the mesh edge over it
        let g = BoundaryGroup {
            name: "tiny".into(),
            loop_index: 0,
            edges: vec![7],
        };
        assert_eq!(entry_edges(&g, &c, &loc), [[0, 1]]);
        let g = BoundaryGroup {
            name: "first".into(),
            loop_index: 0,
            edges: (0..10).collect(),
        };
        assert_eq!(entry_edges(&g, &c, &loc), [[0, 1]]);
    }

    #[test]
    fn reversed_chain_and_start_anywhere() {
        // the chain runs clockwise and starts at the top right corner
        let verts = rectangle_mesh();
        let vertices: Vec<u32> = [4u32, 3, 2, 1, 0, 9, 8, 7, 6, 5].to_vec();
        let c = chain(
            vec![[0.0, 0.0], [4.0, 0.0], [4.0, 1.0], [0.0, 1.0]],
            vertices,
        );
        let loc = locate_edges(&verts, &c, 1.0);
        let owners: Vec<usize> = loc.iter().map(|e| e.input_edge).collect();
        assert_eq!(owners, [0, 0, 0, 0, 3, 2, 2, 2, 2, 1]);
    }
}
