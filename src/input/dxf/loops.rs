//! Pieces → closed loops → nested regions.
//!
//! Assembly: piece ends closer than the join tolerance are one node (a grid of tolerance-sized cells finds the
//! neighbours); every node must hold exactly two ends, else the drawing has a free end (an open loop) or a branch.
//! Walking from node to node gives each loop as a sequence of pieces, each forwards or reversed.
//! Nesting works on a fine flattening of the loops (`FineLoop`): no two loops may cross or touch (checked on the
//! fine chords, located at the crossing), a loop's parent is the smallest loop around it, even depths are outer
//! boundaries and odd depths their holes. A region is one outer boundary with its holes.

use super::curve::{Flat, Shape, Tol};
use super::read::Piece;
use crate::input::curves::{CurvePiece, LoopCurves};
use crate::mesh::geom::{self, Contact, P2};
use std::collections::HashMap;

/// One closed loop: (piece index, traversed reversed).
#[derive(Debug, Clone, PartialEq)]
pub struct Loop {
    pub pieces: Vec<(usize, bool)>,
}

/// Why the pieces do not close into loops.
#[derive(Debug, Clone, PartialEq)]
pub enum Gap {
    /// A piece end that meets no other end.
    Open { at: P2, piece: usize },
    /// Three or more ends at one point.
    Branch { at: P2, pieces: Vec<usize> },
}

/// Joins the piece ends within `tol` into loops.
pub fn assemble(pieces: &[Piece], tol: f64) -> Result<Vec<Loop>, Vec<Gap>> {
    // end 2i is piece i's start, 2i + 1 its end
    let ends: Vec<P2> = pieces
        .iter()
        .flat_map(|p| [p.shape.start(), p.shape.end()])
        .collect();
    let cell = |p: P2| ((p[0] / tol).floor() as i64, (p[1] / tol).floor() as i64);
    let mut grid: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
    let mut node_at: Vec<P2> = Vec::new();
    let mut node_of = vec![0usize; ends.len()];
    for (e, &p) in ends.iter().enumerate() {
        let (cx, cy) = cell(p);
        let mut found = None;
        'search: for dx in -1..=1 {
            for dy in -1..=1 {
                if let Some(ns) = grid.get(&(cx.saturating_add(dx), cy.saturating_add(dy))) {
                    if let Some(&n) = ns.iter().find(|&&n| geom::dist(node_at[n], p) <= tol) {
                        found = Some(n);
                        break 'search;
                    }
                }
            }
        }
        node_of[e] = found.unwrap_or_else(|| {
            node_at.push(p);
            grid.entry((cx, cy)).or_default().push(node_at.len() - 1);
            node_at.len() - 1
        });
    }
    let mut node_ends: Vec<Vec<usize>> = vec![Vec::new(); node_at.len()];
    for (e, &n) in node_of.iter().enumerate() {
        node_ends[n].push(e);
    }
    let gaps: Vec<Gap> = node_ends
        .iter()
        .zip(&node_at)
        .filter(|(es, _)| es.len() != 2)
        .map(|(es, &at)| {
            if es.len() == 1 {
                Gap::Open {
                    at,
                    piece: es[0] / 2,
                }
            } else {
                Gap::Branch {
                    at,
                    pieces: es.iter().map(|e| e / 2).collect(),
                }
            }
        })
        .collect();
    if !gaps.is_empty() {
        return Err(gaps);
    }
    let mut used = vec![false; pieces.len()];
    let mut loops = Vec::new();
    for first in 0..pieces.len() {
        if used[first] {
            continue;
        }
        used[first] = true;
        let mut l = vec![(first, false)];
        let mut at = 2 * first + 1;
        loop {
            let es = &node_ends[node_of[at]];
            let other = if es[0] == at { es[1] } else { es[0] };
            let piece = other / 2;
            if piece == first {
                break;
            }
            used[piece] = true;
            // arriving at a piece's end means walking it backwards
            l.push((piece, other % 2 == 1));
            at = other ^ 1;
        }
        loops.push(Loop { pieces: l });
    }
    Ok(loops)
}

/// A loop's polyline, per point the piece whose chord starts there, and its curved pieces with their parameters.
#[derive(Debug, Clone)]
pub struct FineLoop {
    pub points: Vec<P2>,
    pub piece_of: Vec<usize>,
    /// The loop's curves (every piece but the straight ones), in loop order.
    pub curves: LoopCurves,
}

/// Flattens a loop under `tol` (closing point not repeated). Err: out of point budget.
pub fn flatten_loop(
    l: &Loop,
    pieces: &[Piece],
    tol: &Tol,
    budget: &mut usize,
) -> Result<FineLoop, super::curve::OverBudget> {
    let mut out = FineLoop {
        points: Vec::new(),
        piece_of: Vec::new(),
        curves: LoopCurves::default(),
    };
    for &(i, rev) in &l.pieces {
        let shape = &pieces[i].shape;
        let Flat {
            points: mut pts,
            mut params,
        } = shape.flatten_with_params(tol, budget)?;
        if rev {
            pts.reverse();
            params.reverse();
        }
        // the piece's last point is the next piece's first (or the loop's first): kept once
        pts.pop();
        if !matches!(shape, Shape::Line { .. }) {
            out.curves.pieces.push(CurvePiece {
                first: out.points.len(),
                params,
                shape: shape.clone(),
            });
        }
        out.piece_of.extend(std::iter::repeat_n(i, pts.len()));
        out.points.extend(pts);
    }
    out.curves.points = out.points.len();
    Ok(out)
}

/// Where two loops (or one loop with itself) meet: the point and the two pieces.
#[derive(Debug, Clone, PartialEq)]
pub struct Crossing {
    pub at: P2,
    pub loops: (usize, usize),
    pub pieces: (usize, usize),
}

/// The first contact between chords of different loops or non-adjacent chords of one loop.
pub fn first_crossing(loops: &[FineLoop]) -> Option<Crossing> {
    let mut segs = Vec::new();
    let mut tag = Vec::new();
    for (li, l) in loops.iter().enumerate() {
        let n = l.points.len();
        for k in 0..n {
            segs.push((l.points[k], l.points[(k + 1) % n]));
            tag.push((li, k));
        }
    }
    let mut found = None;
    geom::candidate_pairs(&segs, |i, j| {
        let ((li, ki), (lj, kj)) = (tag[i], tag[j]);
        if li == lj {
            let n = loops[li].points.len();
            if (ki + 1) % n == kj || (kj + 1) % n == ki {
                return true;
            }
        }
        let (a, b, c, d) = (segs[i].0, segs[i].1, segs[j].0, segs[j].1);
        if geom::segment_contact(a, b, c, d) == Contact::None {
            return true;
        }
        found = Some(Crossing {
            at: meeting_point(a, b, c, d),
            loops: (li, lj),
            pieces: (loops[li].piece_of[ki], loops[lj].piece_of[kj]),
        });
        false
    });
    found
}

/// A point common to two segments that meet: the crossing of their lines, or the end of one lying closest to the
/// other (touching or collinear segments).
fn meeting_point(a: P2, b: P2, c: P2, d: P2) -> P2 {
    let (r, s) = (geom::sub(b, a), geom::sub(d, c));
    let den = geom::cross(r, s);
    if den != 0.0 {
        let t = geom::cross(geom::sub(c, a), s) / den;
        if (0.0..=1.0).contains(&t) {
            return geom::add(a, geom::scale(r, t));
        }
    }
    let cands = [
        (a, geom::point_segment_distance(a, c, d)),
        (b, geom::point_segment_distance(b, c, d)),
        (c, geom::point_segment_distance(c, a, b)),
        (d, geom::point_segment_distance(d, a, b)),
    ];
    cands
        .iter()
        .min_by(|x, y| x.1.total_cmp(&y.1))
        .map_or(a, |x| x.0)
}

/// One outer loop with its holes (indices into the loops) and its area less the holes'.
#[derive(Debug, Clone, PartialEq)]
pub struct Region {
    pub outer: usize,
    pub holes: Vec<usize>,
    pub area: f64,
}

/// Regions of loops that neither cross nor touch, largest area first.
pub fn regions(loops: &[FineLoop]) -> Vec<Region> {
    let area: Vec<f64> = loops
        .iter()
        .map(|l| geom::loop_area(&l.points).abs())
        .collect();
    let boxes: Vec<(P2, P2)> = loops
        .iter()
        .map(|l| geom::bbox(l.points.iter().copied()))
        .collect();
    let mut order: Vec<usize> = (0..loops.len()).collect();
    order.sort_by(|&a, &b| area[b].total_cmp(&area[a]));
    let mut parent: Vec<Option<usize>> = vec![None; loops.len()];
    let mut depth = vec![0usize; loops.len()];
    for (k, &i) in order.iter().enumerate() {
        let p = loops[i].points[0];
        // the smallest larger loop around loop i's first point (loops do not cross: any point tells)
        let inside = order[..k].iter().rev().copied().find(|&j| {
            let (lo, hi) = boxes[j];
            p[0] >= lo[0]
                && p[0] <= hi[0]
                && p[1] >= lo[1]
                && p[1] <= hi[1]
                && geom::point_in_loop(p, &loops[j].points)
        });
        parent[i] = inside;
        depth[i] = inside.map_or(0, |j| depth[j] + 1);
    }
    let mut out: Vec<Region> = order
        .iter()
        .filter(|&&i| depth[i] % 2 == 0)
        .map(|&i| {
            let holes: Vec<usize> = order
                .iter()
                .copied()
                .filter(|&j| parent[j] == Some(i))
                .collect();
            let a = area[i] - holes.iter().map(|&j| area[j]).sum::<f64>();
            Region {
                outer: i,
                holes,
                area: a,
            }
        })
        .collect();
    out.sort_by(|a, b| b.area.total_cmp(&a.area));
    out
}
