//! Singularities next to the boundary (docs/design.md §6's "a singularity on a boundary isoline"): a valence-3 vertex
//! inside a rounded convex corner, or a valence-5 one beside a small hole or a concave fillet, lies less than one
//! quad from the boundary. Quantization must then put the singularity and the boundary chain on integers less than
//! one apart, which collapses or folds the quads between them. The cure is to move the singularity onto the
//! boundary: a path edit from the singular vertex to a boundary vertex b changes the singularity to valence 4 and
//! b's quad count by one (valence 3: n_b − 1, valence 5: n_b + 1), and b becomes a corner (a chain break). The
//! boundary vertex is chosen by its angle at the scale of one quad, α (to the boundary points about h away), so
//! that its new count n gives quad corners α/n close to 90°: a fillet of radius below h becomes one sharp quad
//! corner, a hole of diameter about h gets three quads at a boundary vertex instead of a valence-5 vertex beside it.

use super::topology::Topology;
use crate::budget::Budget;
use crate::mesh::geom::{self, P2};
use crate::mesh::trimesh::TriMesh;
use crate::problem::Result;

/// A singularity is snapped when a boundary vertex lies within this many h of it.
pub const SNAP_DISTANCE: f64 = 1.5;
/// Boundary vertices considered, within this many h of the singularity.
const CANDIDATE_RADIUS: f64 = 2.0;
/// A singularity that no boundary vertex takes is moved to about this many h from the boundary.
const PUSH_TO: f64 = 1.1;
/// Smallest sin(α/n) accepted at the boundary vertex (quad corners between 48.6° and 131.4°).
const MIN_CORNER_SIN: f64 = 0.75;
/// A new corner keeps this many h from the other corners.
const CORNER_GAP: f64 = 0.75;

/// The edits: singularities moved onto the boundary, and those moved inwards (from, to).
#[derive(Debug, Clone, Default)]
pub struct Snapped {
    pub snaps: Vec<Snap>,
    pub pushed: Vec<(u32, u32)>,
}

#[derive(Debug, Clone)]
pub struct Snap {
    /// The singular vertex (regular after the edit) and its valence before.
    pub singular: u32,
    pub valence: i32,
    /// The boundary vertex that took the singularity, and its new count.
    pub boundary: u32,
    pub count: i32,
}

/// Snaps every interior valence-3 and valence-5 vertex within `SNAP_DISTANCE`·h of the boundary onto the boundary
/// vertex (within `CANDIDATE_RADIUS`·h) whose new count gives the best quad corner, nearest first; marks those
/// boundary vertices as corners. `keep`: singular vertices placed on purpose (the ends of low-angle corner fixes),
/// left where they are. Returns the edits made.
pub fn snap_singularities(
    tm: &mut TriMesh,
    topo: &mut Topology,
    keep: &[u32],
    budget: &Budget,
) -> Result<Snapped> {
    let h = tm.h;
    let plain = plain_boundary(tm, topo);
    let sing = near_singularities(tm, topo, keep, &plain.verts);
    let depth = topo.boundary_depth(tm);
    let mut out = Vec::new();
    let mut pushed = Vec::new();
    for (_, s, val) in sing {
        budget.check(crate::budget::Stage::Topology)?;
        if topo.count(tm, s) != val {
            continue; // changed by an earlier snap
        }
        let delta = 4 - val;
        let first = topo.fans.fan(tm, s);
        // the path cost adds h on reaching a boundary vertex
        let (dist, par) = topo.dijkstra(tm, s, &first, (CANDIDATE_RADIUS + 1.5) * h);
        let mv = Move {
            s,
            val,
            delta,
            dist,
            par,
        };
        let Some((b, n_new)) = best_boundary_vertex(tm, topo, &plain, &mv) else {
            // no boundary vertex takes it well (a fillet resolved by two or more quads): move the singularity
            // inwards instead, to a regular vertex about PUSH_TO·h from the boundary
            if let Some(w) = push_inwards(tm, topo, &depth, &mv) {
                pushed.push((s, w));
            }
            continue;
        };
        out.push(snap_onto(tm, topo, &mv, b, n_new));
    }
    Ok(Snapped { snaps: out, pushed })
}

/// The boundary vertices with one sector (corners included) and their domain angles at quad scale.
struct Plain {
    /// The vertices, in the order `quad_scale_neighbours` gives them.
    verts: Vec<u32>,
    /// Per triangulation vertex: its angle (NaN off `verts`).
    angle: Vec<f64>,
}

/// The boundary vertices a singularity may be snapped onto, with their angles to the points about h away.
fn plain_boundary(tm: &TriMesh, topo: &Topology) -> Plain {
    // boundary vertices with one sector (corners included): (prev, v, next) at quad scale
    let plain: Vec<(u32, u32, u32)> = crate::mesh::boundary::quad_scale_neighbours(tm)
        .into_iter()
        .filter(|&(_, v, _)| topo.fans.n_constrained[v as usize] == 2)
        .collect();
    let mut angle = vec![f64::NAN; tm.n_verts()];
    for &(a, v, b) in &plain {
        angle[v as usize] = crate::mesh::boundary::domain_angle(&tm.verts, a, v, b);
    }
    let verts: Vec<u32> = plain.iter().map(|&(_, v, _)| v).collect();
    Plain { verts, angle }
}

/// The interior valence-3 and valence-5 vertices (not in `keep`) within `SNAP_DISTANCE`·h of a vertex of
/// `bverts`, as (distance, vertex, valence), nearest first.
fn near_singularities(
    tm: &TriMesh,
    topo: &Topology,
    keep: &[u32],
    bverts: &[u32],
) -> Vec<(f64, u32, i32)> {
    let h = tm.h;
    let near_boundary = |tm: &TriMesh, s: u32| -> f64 {
        let ps = tm.verts[s as usize];
        bverts
            .iter()
            .map(|&b| geom::dist(ps, tm.verts[b as usize]))
            .fold(f64::INFINITY, f64::min)
    };
    let mut sing: Vec<(f64, u32, i32)> = topo
        .singularities(tm)
        .into_iter()
        .filter(|&(s, val)| {
            !keep.contains(&s)
                && (val == 3 || val == 5)
                && !topo.fans.boundary[s as usize]
                && topo.fans.n_constrained[s as usize] == 0
        })
        .map(|(s, val)| (near_boundary(tm, s), s, val))
        .filter(|&(d, _, _)| d <= SNAP_DISTANCE * h)
        .collect();
    sing.sort_by(|a, b| a.0.total_cmp(&b.0));
    sing
}

/// A singularity to move: the vertex, its valence, the change of count a path edit from it makes, and its paths
/// (distance and parent halfedge per vertex reached).
struct Move {
    s: u32,
    val: i32,
    delta: i32,
    dist: Vec<f64>,
    par: Vec<u32>,
}

/// The boundary vertex that takes the singularity with the best quad corner (and nearest), with its new count;
/// None when none takes it well.
fn best_boundary_vertex(
    tm: &TriMesh,
    topo: &Topology,
    plain: &Plain,
    mv: &Move,
) -> Option<(u32, i32)> {
    let h = tm.h;
    let (dist, delta, angle) = (&mv.dist, mv.delta, &plain.angle);
    let ps = tm.verts[mv.s as usize];
    let mut best: Option<(f64, u32, i32)> = None;
    for &b in &plain.verts {
        if !dist[b as usize].is_finite() {
            continue;
        }
        // a new corner at least CORNER_GAP·h from every other corner: a chain shorter than that collapses
        let pb = tm.verts[b as usize];
        if !tm.corner[b as usize]
            && tm
                .corners
                .iter()
                .any(|&c| geom::dist(tm.verts[c as usize], pb) < CORNER_GAP * h)
        {
            continue;
        }
        let d = geom::dist(ps, tm.verts[b as usize]);
        if d > CANDIDATE_RADIUS * h {
            continue;
        }
        let n_new = topo.count(tm, b) - delta;
        if n_new < 1 {
            continue;
        }
        let q = (angle[b as usize] / n_new as f64).sin();
        if q < MIN_CORNER_SIN || angle[b as usize] / n_new as f64 >= std::f64::consts::PI {
            continue;
        }
        let score = q - 0.25 * d / h;
        if best.is_none_or(|(bs, _, _)| score > bs) {
            best = Some((score, b, n_new));
        }
    }
    best.map(|(_, b, n_new)| (b, n_new))
}

/// Moves the singularity inwards, to the regular vertex nearest `PUSH_TO`·h from the boundary (and to it) that is
/// at least h from the other singularities; the vertex it went to, None when there is none.
fn push_inwards(tm: &TriMesh, topo: &mut Topology, depth: &[f64], mv: &Move) -> Option<u32> {
    let h = tm.h;
    let (s, val, dist) = (mv.s, mv.val, &mv.dist);
    let ps = tm.verts[s as usize];
    let others: Vec<P2> = topo
        .singularities(tm)
        .iter()
        .filter(|&&(x, _)| x != s)
        .map(|&(x, _)| tm.verts[x as usize])
        .collect();
    let mut best: Option<(f64, u32)> = None;
    for w in 0..tm.n_verts() as u32 {
        if !dist[w as usize].is_finite()
            || topo.fans.boundary[w as usize]
            || topo.fans.n_constrained[w as usize] != 0
            || topo.count(tm, w) != 4
            || depth[w as usize] < PUSH_TO * h
        {
            continue;
        }
        let pw = tm.verts[w as usize];
        if others.iter().any(|&o| geom::dist(o, pw) < h) {
            continue;
        }
        let score = (depth[w as usize] - PUSH_TO * h).abs() + 0.5 * geom::dist(ps, pw);
        if best.is_none_or(|(bs, _)| score < bs) {
            best = Some((score, w));
        }
    }
    let (_, w) = best?;
    let path = Topology::path_to(tm, &mv.par, s, w);
    topo.edit_path(tm, &path, mv.delta);
    debug_assert_eq!(topo.count(tm, s), 4);
    debug_assert_eq!(topo.count(tm, w), val);
    debug_assert!(topo.poincare_hopf(tm), "Poincaré–Hopf broken by a push");
    Some(w)
}

/// Moves the singularity onto boundary vertex b (new count `n_new`) and makes b a corner.
fn snap_onto(tm: &mut TriMesh, topo: &mut Topology, mv: &Move, b: u32, n_new: i32) -> Snap {
    let s = mv.s;
    let path = Topology::path_to(tm, &mv.par, s, b);
    topo.edit_path(tm, &path, mv.delta);
    debug_assert_eq!(topo.count(tm, s), 4);
    debug_assert_eq!(topo.count(tm, b), n_new);
    debug_assert!(topo.poincare_hopf(tm), "Poincaré–Hopf broken by a snap");
    if !tm.corner[b as usize] {
        tm.corner[b as usize] = true;
        tm.corners.push(b);
    }
    Snap {
        singular: s,
        valence: mv.val,
        boundary: b,
        count: n_new,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::quadcover::field::cross::cross_field;
    use crate::quadcover::field::topology::tests::shape;

    /// u_channel: its concave fillets of radius 3h put valence-5 vertices about 1.2 h inside; each is snapped
    /// onto a fillet vertex that then takes 3 quads (60° corners) and becomes a corner, Poincaré–Hopf holds.
    #[test]
    fn near_boundary_singularities_move_onto_the_boundary() {
        let b = Budget::unlimited();
        let mut tm = shape("u_channel");
        let cf = cross_field(&tm, &b).expect("field");
        let mut topo = Topology::new(&tm, &cf);
        let near = |tm: &TriMesh, topo: &Topology| {
            let bnd: Vec<P2> = (0..tm.n_verts())
                .filter(|&v| topo.fans.boundary[v])
                .map(|v| tm.verts[v])
                .collect();
            topo.singularities(tm)
                .iter()
                .filter(|&&(s, _)| {
                    bnd.iter()
                        .any(|&p| geom::dist(p, tm.verts[s as usize]) <= SNAP_DISTANCE * tm.h)
                })
                .count()
        };
        let before = near(&tm, &topo);
        assert!(
            before >= 2,
            "u_channel has singularities near its fillets: {before}"
        );
        let n_sing = topo.singularities(&tm).len();
        let out = snap_singularities(&mut tm, &mut topo, &[], &b).expect("snap");
        assert!(!out.snaps.is_empty());
        assert!(topo.poincare_hopf(&tm));
        for s in &out.snaps {
            assert_eq!(topo.count(&tm, s.singular), 4);
            assert_eq!(topo.count(&tm, s.boundary), s.count);
            assert!(tm.corner[s.boundary as usize]);
            assert!((1..=3).contains(&s.count));
        }
        assert_eq!(topo.singularities(&tm).len(), n_sing - out.snaps.len());
        assert_eq!(
            near(&tm, &topo),
            before - out.snaps.len() - out.pushed.len()
        );
    }
}
