//! Cross field and its topology (docs/design.md §1, §3, §4): mesh preparation, per-triangle cross field, period
//! jumps, valences and boundary quad counts, path edits (low-angle corners, dipoles).

pub mod cross;
pub mod prep;
pub mod snap;
pub mod topology;

use crate::mesh::geom;
use crate::mesh::trimesh::{TriMesh, NONE};

/// Vertex fans: for each vertex the outgoing halfedge its counter-clockwise sweep starts from (the outgoing
/// boundary halfedge on the boundary, else a constrained one if any), so that every sector between constrained
/// edges starts right after one. Rotating an outgoing halfedge h counter-clockwise gives opp(prev(h)); the sweep
/// crosses prev(h), the halfedge of h's triangle that points into the vertex.
#[derive(Debug, Clone)]
pub struct Fans {
    pub out: Vec<u32>,
    pub boundary: Vec<bool>,
    /// Constrained (boundary or feature) edges incident to each vertex.
    pub n_constrained: Vec<u32>,
}

impl Fans {
    pub fn new(tm: &TriMesh) -> Fans {
        let nv = tm.n_verts();
        let mut out = vec![NONE; nv];
        let mut rank = vec![0u8; nv];
        let mut boundary = vec![false; nv];
        let mut n_constrained = vec![0u32; nv];
        for h in 0..tm.opp.len() as u32 {
            let v = tm.from(h) as usize;
            let r = if tm.opp[h as usize] == NONE {
                3
            } else if tm.constrained[h as usize] {
                2
            } else {
                1
            };
            if tm.opp[h as usize] == NONE {
                boundary[v] = true;
                boundary[tm.to(h) as usize] = true;
            }
            if tm.constrained[h as usize] && (tm.opp[h as usize] == NONE || h < tm.opp[h as usize])
            {
                n_constrained[v] += 1;
                n_constrained[tm.to(h) as usize] += 1;
            }
            if r > rank[v] {
                rank[v] = r;
                out[v] = h;
            }
        }
        Fans {
            out,
            boundary,
            n_constrained,
        }
    }
    /// The next outgoing halfedge counter-clockwise, NONE past the last triangle of a boundary fan.
    #[inline]
    pub fn ccw(tm: &TriMesh, h: u32) -> u32 {
        tm.opp[TriMesh::prev(h) as usize]
    }
    /// Outgoing halfedges of v in counter-clockwise order from `out[v]`.
    pub fn fan(&self, tm: &TriMesh, v: u32) -> Vec<u32> {
        let h0 = self.out[v as usize];
        let mut f = Vec::with_capacity(8);
        if h0 == NONE {
            return f;
        }
        let mut h = h0;
        loop {
            f.push(h);
            h = Fans::ccw(tm, h);
            if h == NONE || h == h0 || f.len() > tm.opp.len() {
                break;
            }
        }
        f
    }
    /// Sectors of v between constrained edges: each a run of outgoing halfedges (counter-clockwise); the sweep
    /// crosses prev(h) for every h but the last. An interior vertex without constrained edges has one closed sector
    /// (its last crossing, back to the first triangle, is implied).
    pub fn sectors(&self, tm: &TriMesh, v: u32) -> Vec<Vec<u32>> {
        let fan = self.fan(tm, v);
        let mut out: Vec<Vec<u32>> = Vec::new();
        let mut cur = Vec::new();
        for &h in &fan {
            cur.push(h);
            if tm.constrained[TriMesh::prev(h) as usize] {
                out.push(std::mem::take(&mut cur));
            }
        }
        if !cur.is_empty() {
            out.push(cur);
        }
        out
    }
    /// Does the sector close on itself (interior vertex without constrained edges)?
    pub fn closed(&self, v: u32) -> bool {
        !self.boundary[v as usize] && self.n_constrained[v as usize] == 0
    }
}

/// Angle of triangle corner h (at from(h)), radians.
pub fn corner_angle(tm: &TriMesh, h: u32) -> f64 {
    let a = tm.verts[tm.from(h) as usize];
    let b = tm.verts[tm.to(h) as usize];
    let c = tm.verts[tm.from(TriMesh::prev(h)) as usize];
    let (u, w) = (geom::sub(b, a), geom::sub(c, a));
    geom::cross(u, w).atan2(geom::dot(u, w))
}

/// Boundary and feature chains: runs of constrained edges between corners, each a vertex sequence (closed
/// corner-free loops start and end at the same vertex).
#[derive(Debug, Clone, Default)]
pub struct Chains {
    pub chains: Vec<Vec<u32>>,
    /// Per vertex: (chain, position in chain).
    pub of_vertex: Vec<Vec<(u32, u32)>>,
}

impl Chains {
    pub fn new(tm: &TriMesh) -> Chains {
        let mut chains: Vec<Vec<u32>> = Vec::new();
        let mut cut = |seq: &[u32], closed: bool| {
            let n = seq.len();
            let starts: Vec<usize> = (0..n)
                .filter(|&i| tm.corner[seq[i] as usize] || (!closed && (i == 0 || i + 1 == n)))
                .collect();
            if closed && starts.is_empty() {
                let mut c = seq.to_vec();
                c.push(seq[0]);
                chains.push(c);
                return;
            }
            for (k, &s) in starts.iter().enumerate() {
                let e = if k + 1 < starts.len() {
                    starts[k + 1]
                } else if closed {
                    starts[0] + n
                } else {
                    break;
                };
                chains.push((s..=e).map(|i| seq[i % n]).collect());
            }
        };
        for l in &tm.loops {
            cut(l, true);
        }
        for f in &tm.features {
            cut(f, false);
        }
        let mut of_vertex = vec![Vec::new(); tm.n_verts()];
        for (c, ch) in chains.iter().enumerate() {
            for (i, &v) in ch.iter().enumerate() {
                if !of_vertex[v as usize].iter().any(|&(cc, _)| cc == c as u32) {
                    of_vertex[v as usize].push((c as u32, i as u32));
                }
            }
        }
        Chains { chains, of_vertex }
    }
    /// Is there a chain holding both a and b?
    pub fn share(&self, a: u32, b: u32) -> bool {
        let none = Vec::new();
        let of = |v: u32| self.of_vertex.get(v as usize).unwrap_or(&none);
        of(a)
            .iter()
            .any(|&(c, _)| of(b).iter().any(|&(d, _)| c == d))
    }
}
