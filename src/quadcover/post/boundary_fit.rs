//! Boundary fitting of an extracted quad mesh (issue 4: the quad boundary within 0.05 h of the polyline). The
//! extraction puts boundary quad vertices where the integer isolines meet the boundary, so a quad edge can cut across
//! a polyline vertex that turns (a chamfer vertex, a coarse fillet): (L/2)·sin(τ/2) away for an edge of length L
//! centred on a vertex turning by τ. Where a boundary quad edge leaves the polyline by more than `TOLERANCE`·h, one
//! of its ends (not a corner) slides along the boundary onto the polyline vertex that is farthest from it — a
//! triangulation vertex, so its (triangle, barycentric) origin stays exact and so do its positions at every step —
//! when that lowers the deviation of both edges at the moved vertex and keeps every quad around it at a scaled
//! Jacobian of at least `MIN_SJ` (or, where it was lower, no lower than before) at the initial geometry and at every
//! step.

use crate::mesh::geom::{self, P2};
use crate::mesh::quadmesh::QuadMesh;
use crate::mesh::trimesh::TriMesh;
use crate::quality::quad_min_sj;
use std::collections::HashMap;

/// Deviation (in h) above which a boundary edge is refitted.
pub const TOLERANCE: f64 = 0.04;
/// Smallest scaled Jacobian a slide may leave in the quads around the moved vertex (or the one before, if lower);
/// measured on the 30 shapes: 0.6 kept 18 / 29 within 0.05 h at a median min SJ of 0.759, 0.4 gives 20 / 29 at 0.734.
const MIN_SJ: f64 = 0.4;
const PASSES: usize = 3;

pub(crate) fn seg_dist(p: P2, a: P2, b: P2) -> f64 {
    let d = geom::sub(b, a);
    let l2 = geom::dot(d, d);
    let t = if l2 > 0.0 {
        (geom::dot(geom::sub(p, a), d) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    geom::dist(p, geom::add(a, geom::scale(d, t)))
}

/// Positions along one triangulation boundary loop: a quad vertex's parameter (loop index + fraction along the edge
/// to the next loop vertex) from its (triangle, barycentric) origin, and the loop vertices between two parameters.
pub(crate) struct LoopParam<'a> {
    pub tloop: &'a [u32],
    pub index: HashMap<u32, usize>,
}

impl<'a> LoopParam<'a> {
    pub fn new(tm: &'a TriMesh, li: usize) -> Self {
        let tloop = tm.loops.get(li).map(|l| l.as_slice()).unwrap_or(&[]);
        let index = tloop.iter().enumerate().map(|(i, &v)| (v, i)).collect();
        LoopParam { tloop, index }
    }
    /// The parameter of a point given by its origin, None when it is not on this loop.
    pub fn param(&self, tm: &TriMesh, origin: (u32, [f64; 3])) -> Option<f64> {
        let n = self.tloop.len();
        let tri = tm.tris[origin.0 as usize];
        let on: Vec<(usize, f64)> = (0..3)
            .filter(|&i| origin.1[i] > 1e-12)
            .filter_map(|i| self.index.get(&tri[i]).map(|&j| (j, origin.1[i])))
            .collect();
        match on.as_slice() {
            [(j, _)] => Some(*j as f64),
            [(i, bi), (j, bj)] => {
                if (i + 1) % n == *j {
                    Some(*i as f64 + bj / (bi + bj))
                } else if (j + 1) % n == *i {
                    Some(*j as f64 + bi / (bi + bj))
                } else {
                    None
                }
            }
            _ => None,
        }
    }
    /// The loop vertices strictly between parameters s0 and s1 (in loop order, wrapping around).
    pub fn between(&self, s0: f64, s1: f64) -> Vec<u32> {
        let n = self.tloop.len();
        let mut out = Vec::new();
        if n == 0 {
            return out;
        }
        let span = (s1 - s0).rem_euclid(n as f64);
        let mut j = (s0.floor() as usize + 1) % n;
        for _ in 0..n {
            let dj = (j as f64 - s0).rem_euclid(n as f64);
            if dj <= 0.0 || dj >= span {
                break;
            }
            out.push(self.tloop[j]);
            j = (j + 1) % n;
        }
        out
    }
}

/// Slides boundary quad vertices onto polyline vertices (see the module doc). `steps`: per step, per vertex of `tm`.
/// Returns the number of slides.
pub fn fit_boundary(q: &mut QuadMesh, tm: &TriMesh, steps: &[Vec<P2>]) -> usize {
    let h = tm.h;
    let nq = q.verts.len();
    let mut quads_of: Vec<Vec<u32>> = vec![Vec::new(); nq];
    for (k, quad) in q.quads.iter().enumerate() {
        for &v in quad {
            quads_of[v as usize].push(k as u32);
        }
    }
    let is_corner = {
        let mut c = vec![false; nq];
        for &v in &q.corners {
            c[v as usize] = true;
        }
        for f in &q.features {
            for &v in f {
                c[v as usize] = true; // feature vertices stay on their features
            }
        }
        c
    };
    // per-step positions of the quad vertices, from their origins
    let at_step = |origin: (u32, [f64; 3]), k: usize| -> P2 {
        let tri = tm.tris[origin.0 as usize];
        let b = origin.1;
        let s = &steps[k];
        (0..3).fold([0.0, 0.0], |acc, i| {
            geom::add(acc, geom::scale(s[tri[i] as usize], b[i]))
        })
    };
    let mut pos_steps: Vec<Vec<P2>> = (0..steps.len())
        .map(|k| q.origin.iter().map(|&o| at_step(o, k)).collect())
        .collect();
    // worst scaled Jacobian of the quads around v over the initial geometry and the steps
    let worst = |q: &QuadMesh, pos_steps: &[Vec<P2>], v: usize| -> f64 {
        let mut w = f64::INFINITY;
        for &k in &quads_of[v] {
            let quad = q.quads[k as usize];
            w = w.min(quad_min_sj(quad.map(|i| q.verts[i as usize])));
            for ps in pos_steps {
                w = w.min(quad_min_sj(quad.map(|i| ps[i as usize])));
            }
        }
        w
    };
    // the origin of a vertex moved onto a triangulation vertex
    let vertex_origin = tm.vertex_origins();
    let mut slides = 0;
    for (li, qloop) in q.loops.clone().iter().enumerate() {
        let Some(tloop) = tm.loops.get(li) else {
            continue;
        };
        let n = tloop.len();
        let m = qloop.len();
        if n < 3 || m < 3 {
            continue;
        }
        let lp = LoopParam::new(tm, li);
        let param = |origin: (u32, [f64; 3])| lp.param(tm, origin);
        let index = &lp.index;
        for _ in 0..PASSES {
            let mut moved = false;
            for e in 0..m {
                let (a, b) = (qloop[e] as usize, qloop[(e + 1) % m] as usize);
                let (Some(sa), Some(sb)) = (param(q.origin[a]), param(q.origin[b])) else {
                    continue;
                };
                let between = lp.between(sa, sb);
                let (pa, pb) = (q.verts[a], q.verts[b]);
                let Some((dev, p)) = between
                    .iter()
                    .map(|&v| (seg_dist(tm.verts[v as usize], pa, pb), v))
                    .max_by(|x, y| x.0.total_cmp(&y.0))
                else {
                    continue;
                };
                if dev <= TOLERANCE * h {
                    continue;
                }
                // try moving a or b onto p; keep the better one that helps
                let mut best: Option<(f64, usize, (u32, [f64; 3]))> = None;
                for v in [a, b] {
                    if is_corner[v] || !q.on_boundary[v] {
                        continue;
                    }
                    let Some(origin) = vertex_origin[p as usize] else {
                        continue;
                    };
                    // the deviation of the two boundary edges at v, before and after
                    let k = qloop.iter().position(|&x| x as usize == v).unwrap_or(0);
                    let (u, w) = (qloop[(k + m - 1) % m] as usize, qloop[(k + 1) % m] as usize);
                    let dev_of = |q: &QuadMesh, v_pos: P2, v_param: f64| -> f64 {
                        let mut d = 0.0f64;
                        for (x, y) in [(u, v), (v, w)] {
                            let (px, py) = (
                                if x == v { v_pos } else { q.verts[x] },
                                if y == v { v_pos } else { q.verts[y] },
                            );
                            let (Some(s0), Some(s1)) = (
                                param(q.origin[x]).or(Some(0.0)),
                                param(q.origin[y]).or(Some(0.0)),
                            ) else {
                                continue;
                            };
                            let s0 = if x == v { v_param } else { s0 };
                            let s1 = if y == v { v_param } else { s1 };
                            for j in lp.between(s0, s1) {
                                d = d.max(seg_dist(tm.verts[j as usize], px, py));
                            }
                        }
                        d
                    };
                    let Some(sv) = param(q.origin[v]) else {
                        continue;
                    };
                    let before = dev_of(q, q.verts[v], sv);
                    // p must stay between v's neighbours along the loop
                    let (Some(su), Some(sw)) = (param(q.origin[u]), param(q.origin[w])) else {
                        continue;
                    };
                    let sp = index[&p] as f64;
                    let inside = {
                        let a = (sp - su).rem_euclid(n as f64);
                        let b = (sw - su).rem_euclid(n as f64);
                        a > 0.0 && a < b
                    };
                    if !inside {
                        continue;
                    }
                    let old = (q.verts[v], q.origin[v]);
                    let sj_before = worst(q, &pos_steps, v);
                    q.verts[v] = tm.verts[p as usize];
                    q.origin[v] = origin;
                    let old_steps: Vec<P2> = pos_steps.iter().map(|ps| ps[v]).collect();
                    for (ps, s) in pos_steps.iter_mut().zip(steps) {
                        ps[v] = s[p as usize];
                    }
                    let sj_after = worst(q, &pos_steps, v);
                    let after = dev_of(q, q.verts[v], index[&p] as f64);
                    // undo (the choice is made below)
                    q.verts[v] = old.0;
                    q.origin[v] = old.1;
                    for (ps, s) in pos_steps.iter_mut().zip(&old_steps) {
                        ps[v] = *s;
                    }
                    if after < before && sj_after >= MIN_SJ.min(sj_before) {
                        let score = after;
                        if best.is_none_or(|(bs, _, _)| score < bs) {
                            best = Some((score, v, origin));
                        }
                    }
                }
                if let Some((_, v, origin)) = best {
                    q.verts[v] = tm.verts[p as usize];
                    q.origin[v] = origin;
                    for (ps, s) in pos_steps.iter_mut().zip(steps) {
                        ps[v] = s[p as usize];
                    }
                    slides += 1;
                    moved = true;
                }
            }
            if !moved {
                break;
            }
        }
    }
    slides
}

/// Test support shared with src/refine.rs: the quads of a shared shape straight from extraction, and their
/// deviation from the polyline.
#[cfg(test)]
pub(crate) mod test_support {
    use super::*;
    use crate::budget::Budget;

    /// Largest distance of the triangulation's boundary vertices from the quad boundary chains, in h.
    pub fn deviation(q: &QuadMesh, tm: &TriMesh) -> f64 {
        let mut segs = Vec::new();
        for l in &q.loops {
            for i in 0..l.len() {
                segs.push((
                    q.verts[l[i] as usize],
                    q.verts[l[(i + 1) % l.len()] as usize],
                ));
            }
        }
        tm.loops
            .iter()
            .flatten()
            .map(|&v| {
                segs.iter()
                    .map(|&(a, b)| seg_dist(tm.verts[v as usize], a, b))
                    .fold(f64::INFINITY, f64::min)
            })
            .fold(0.0, f64::max)
            / tm.h
    }

    /// The extracted quads of shared shape `name` (uniform triangulation, the given boundary weight and soft
    /// integers), with the triangulation they lie on.
    pub fn extracted(name: &str, boundary_weight: f64, soft: bool) -> (TriMesh, QuadMesh) {
        let path =
            crate::quadcover::field::topology::tests::shapes_dir().join(format!("{name}.json"));
        let (_, mut tm) = crate::bench::seamless::load_shape(&path).expect("shape");
        tm.boundary_weight = boundary_weight;
        let b = Budget::unlimited();
        let so = crate::quadcover::seamless::seamless_stage(&tm, None, 0, &b).expect("seamless");
        let qz = crate::quadcover::quantize::quantize(&so, &b, soft).expect("quantize");
        assert_eq!(qz.flipped, 0);
        let ex = crate::quadcover::extract::extract(&crate::quadcover::extract::IntegerGridMap {
            tm: &so.mesh,
            uv: qz.uv,
        })
        .expect("extract");
        (so.mesh, ex.quads)
    }
}

#[cfg(test)]
mod tests {
    use super::test_support::{deviation, extracted};
    use super::*;

    /// seal_ucup's chamfered corners (30° polyline vertices, not corners) are cut by the extracted quad edges; the
    /// fit slides quad vertices onto them, lowers the deviation, and keeps every quad counter-clockwise and convex.
    #[test]
    fn slides_lower_the_deviation_and_keep_the_quads_valid() {
        let (mesh, mut q) = extracted("seal_ucup", 1.0, false);
        let before = deviation(&q, &mesh);
        let slides = fit_boundary(&mut q, &mesh, &[]);
        let after = deviation(&q, &mesh);
        assert!(slides > 0, "nothing slid (deviation {before:.3} h)");
        assert!(after < before, "deviation {before:.3} -> {after:.3} h");
        for (k, quad) in q.quads.iter().enumerate() {
            let sj = quad_min_sj(quad.map(|i| q.verts[i as usize]));
            assert!(sj > 0.0, "quad {k} has SJ {sj}");
        }
        // the moved vertices sit exactly on their origins
        for (v, &(t, bary)) in q.origin.iter().enumerate() {
            let tri = mesh.tris[t as usize];
            let p = (0..3).fold([0.0, 0.0], |acc, i| {
                geom::add(acc, geom::scale(mesh.verts[tri[i] as usize], bary[i]))
            });
            assert!(geom::dist(p, q.verts[v]) < 1e-9 * mesh.h);
        }
    }
}
