//! Quad quality (docs/design.md §9): scaled Jacobian, shape, angles, edge ratio, irregular vertices, boundary
//! fidelity, per step.

use crate::mesh::geom::{self, P2};
use crate::mesh::FastMap;
use crate::request::{Quality, ShapeFigures, StepQuality};

/// Per-corner figures of one quad: (min scaled Jacobian, min shape, min angle°, max angle°, edge ratio).
/// The min scaled Jacobian of a quad alone: the first figure of `quad_figures`, bit for bit, with each edge's
/// length computed once (the corner at i uses e_i and −e_{i−1}; negation is exact in floating point).
pub fn quad_min_sj(p: [P2; 4]) -> f64 {
    let e = quad_edges(p);
    quad_min_sj_of(&e, &e.map(geom::norm))
}

/// The edge ratio of a quad: its longest edge over its shortest (infinite for a collapsed edge): what
/// `max_edge_ratio` reports the maximum of.
pub fn edge_ratio(p: [P2; 4]) -> f64 {
    let l = [0, 1, 2, 3].map(|i| geom::dist(p[i], p[(i + 1) % 4]));
    let (lo, hi) = l.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &x| {
        (lo.min(x), hi.max(x))
    });
    if lo > 0.0 {
        hi / lo
    } else {
        f64::INFINITY
    }
}

/// The edge vectors e_i = p_{i+1} − p_i of a quad.
pub fn quad_edges(p: [P2; 4]) -> [P2; 4] {
    [
        geom::sub(p[1], p[0]),
        geom::sub(p[2], p[1]),
        geom::sub(p[3], p[2]),
        geom::sub(p[0], p[3]),
    ]
}

/// `quad_min_sj` from the edge vectors and their lengths (`geom::norm` of each).
pub fn quad_min_sj_of(e: &[P2; 4], l: &[f64; 4]) -> f64 {
    let mut sj = f64::INFINITY;
    for i in 0..4 {
        let (a, la) = (e[i], l[i]);
        let (b, lb) = (geom::scale(e[(i + 3) % 4], -1.0), l[(i + 3) % 4]);
        let cr = geom::cross(a, b);
        let s = if la > 0.0 && lb > 0.0 {
            cr / (la * lb)
        } else {
            0.0
        };
        sj = sj.min(s);
    }
    sj
}

pub fn quad_figures(p: [P2; 4]) -> (f64, f64, f64, f64, f64) {
    let mut sj = f64::INFINITY;
    let mut shape = f64::INFINITY;
    let mut amin = f64::INFINITY;
    let mut amax = f64::NEG_INFINITY;
    let mut lmin = f64::INFINITY;
    let mut lmax = 0.0f64;
    for i in 0..4 {
        let a = geom::sub(p[(i + 1) % 4], p[i]);
        let b = geom::sub(p[(i + 3) % 4], p[i]);
        let (la, lb) = (geom::norm(a), geom::norm(b));
        let cr = geom::cross(a, b);
        let s = if la > 0.0 && lb > 0.0 {
            cr / (la * lb)
        } else {
            0.0
        };
        let sh = if la > 0.0 || lb > 0.0 {
            2.0 * cr / (la * la + lb * lb)
        } else {
            0.0
        };
        let ang = cr.atan2(geom::dot(a, b)).to_degrees().rem_euclid(360.0);
        sj = sj.min(s);
        shape = shape.min(sh);
        amin = amin.min(ang);
        amax = amax.max(ang);
        lmin = lmin.min(la);
        lmax = lmax.max(la);
    }
    let ratio = if lmin > 0.0 {
        lmax / lmin
    } else {
        f64::INFINITY
    };
    (sj, shape, amin, amax, ratio)
}

/// Min scaled Jacobian of every quad at the given positions.
pub fn scaled_jacobians(verts: &[P2], quads: &[[u32; 4]]) -> Vec<f64> {
    quads
        .iter()
        .map(|q| quad_figures(q.map(|i| verts[i as usize])).0)
        .collect()
}

/// Shape figures of all quads at the given positions.
pub fn shape_figures(verts: &[P2], quads: &[[u32; 4]]) -> ShapeFigures {
    if quads.is_empty() {
        return ShapeFigures::default();
    }
    let mut sjs = Vec::with_capacity(quads.len());
    let mut f = ShapeFigures {
        min_scaled_jacobian: f64::INFINITY,
        min_shape: f64::INFINITY,
        min_angle_deg: f64::INFINITY,
        max_angle_deg: f64::NEG_INFINITY,
        ..Default::default()
    };
    for q in quads {
        let (sj, sh, amin, amax, ratio) = quad_figures(q.map(|i| verts[i as usize]));
        sjs.push(sj);
        f.min_shape = f.min_shape.min(sh);
        f.min_angle_deg = f.min_angle_deg.min(amin);
        f.max_angle_deg = f.max_angle_deg.max(amax);
        f.max_edge_ratio = f.max_edge_ratio.max(ratio);
        if sj < -crate::mesh::quadmesh::MIN_CORNER_SJ {
            f.inverted += 1;
        } else if sj.abs() <= crate::mesh::quadmesh::MIN_CORNER_SJ {
            f.flat += 1;
        }
    }
    let n = sjs.len();
    f.min_scaled_jacobian = sjs.iter().copied().fold(f64::INFINITY, f64::min);
    f.mean_scaled_jacobian = sjs.iter().sum::<f64>() / n as f64;
    f.fraction_below_0_3 = sjs.iter().filter(|&&s| s < 0.3).count() as f64 / n as f64;
    sjs.sort_by(f64::total_cmp);
    // numpy's default (linear) percentile
    let pos = 0.05 * (n - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = (lo + 1).min(n - 1);
    f.p5_scaled_jacobian = sjs[lo] + (sjs[hi] - sjs[lo]) * (pos - lo as f64);
    if !f.max_edge_ratio.is_finite() {
        f.max_edge_ratio = f64::MAX;
    }
    f
}

/// Topology of a quad mesh: incident quad count per vertex, boundary edges (directed, domain on the left).
pub struct QuadTopology {
    pub incident: Vec<u32>,
    pub boundary_edges: Vec<(u32, u32)>,
    pub on_boundary: Vec<bool>,
}

pub fn topology(n_verts: usize, quads: &[[u32; 4]]) -> QuadTopology {
    let mut incident = vec![0u32; n_verts];
    for q in quads {
        for &v in q {
            incident[v as usize] += 1;
        }
    }
    // the directed edges a → b of the quads by a (compressed rows, each row sorted and without repeats): an edge
    // is on the boundary when b's row has no b → a
    let mut start = vec![0usize; n_verts + 1];
    for (v, &c) in incident.iter().enumerate() {
        start[v + 1] = start[v] + c as usize;
    }
    let mut fill = start.clone();
    let mut to = vec![0u32; start[n_verts]];
    for q in quads {
        for i in 0..4 {
            let a = q[i] as usize;
            to[fill[a]] = q[(i + 1) % 4];
            fill[a] += 1;
        }
    }
    let mut len = vec![0usize; n_verts];
    for v in 0..n_verts {
        let row = &mut to[start[v]..start[v + 1]];
        row.sort_unstable();
        let mut k = 0;
        for j in 0..row.len() {
            if k == 0 || row[j] != row[k - 1] {
                row[k] = row[j];
                k += 1;
            }
        }
        len[v] = k;
    }
    let row = |v: usize| &to[start[v]..start[v] + len[v]];
    let mut boundary_edges: Vec<(u32, u32)> = Vec::new();
    for a in 0..n_verts {
        for &b in row(a) {
            if row(b as usize).binary_search(&(a as u32)).is_err() {
                boundary_edges.push((a as u32, b));
            }
        }
    }
    let mut on_boundary = vec![false; n_verts];
    for &(a, b) in &boundary_edges {
        on_boundary[a as usize] = true;
        on_boundary[b as usize] = true;
    }
    QuadTopology {
        incident,
        boundary_edges,
        on_boundary,
    }
}

/// Irregular vertices: (vertex, valence or quad count) for interior valence != 4 and boundary count != ideal.
pub fn irregular_vertices(
    verts: &[P2],
    quads: &[[u32; 4]],
    topo: &QuadTopology,
) -> (Vec<(u32, u32)>, usize, usize) {
    let n = verts.len();
    let mut out = Vec::new();
    let (mut ni, mut nb) = (0, 0);
    let mut nxt = vec![u32::MAX; n];
    let mut prv = vec![u32::MAX; n];
    let mut bdeg = vec![0u32; n];
    for &(a, b) in &topo.boundary_edges {
        nxt[a as usize] = b;
        prv[b as usize] = a;
        bdeg[a as usize] += 1;
    }
    // corner-angle sums, for the 0/360° ambiguity and non-manifold boundary vertices
    let mut corner_sum = vec![0.0f64; n];
    for q in quads {
        for i in 0..4 {
            let p = verts[q[i] as usize];
            let a = geom::sub(verts[q[(i + 1) % 4] as usize], p);
            let b = geom::sub(verts[q[(i + 3) % 4] as usize], p);
            corner_sum[q[i] as usize] += geom::cross(a, b)
                .atan2(geom::dot(a, b))
                .rem_euclid(2.0 * std::f64::consts::PI);
        }
    }
    for v in 0..n {
        let inc = topo.incident[v];
        if inc == 0 {
            continue;
        }
        if !topo.on_boundary[v] {
            if inc != 4 {
                ni += 1;
                out.push((v as u32, inc));
            }
            continue;
        }
        let ang = if bdeg[v] == 1 && nxt[v] != u32::MAX && prv[v] != u32::MAX {
            let a = geom::sub(verts[nxt[v] as usize], verts[v]);
            let b = geom::sub(verts[prv[v] as usize], verts[v]);
            let t = geom::cross(a, b)
                .atan2(geom::dot(a, b))
                .rem_euclid(2.0 * std::f64::consts::PI);
            if t < 1e-9 || (t - 2.0 * std::f64::consts::PI).abs() < 1e-9 {
                corner_sum[v]
            } else {
                t
            }
        } else {
            corner_sum[v]
        };
        let ideal = ((ang / std::f64::consts::FRAC_PI_2 + 0.5).floor() as u32).max(1);
        if inc != ideal {
            nb += 1;
            out.push((v as u32, inc));
        }
    }
    (out, ni, nb)
}

/// A uniform grid of segments for nearest-distance queries.
struct SegGrid {
    segs: Vec<(P2, P2)>,
    lo: P2,
    cell: f64,
    nx: usize,
    ny: usize,
    cells: FastMap<(usize, usize), Vec<u32>>,
}

impl SegGrid {
    fn new(segs: Vec<(P2, P2)>, extra: &[P2]) -> SegGrid {
        let (lo, hi) = geom::bbox(
            segs.iter()
                .flat_map(|s| [s.0, s.1])
                .chain(extra.iter().copied()),
        );
        let ext = (hi[0] - lo[0]).max(hi[1] - lo[1]).max(1e-300);
        let mean =
            segs.iter().map(|s| geom::dist(s.0, s.1)).sum::<f64>() / segs.len().max(1) as f64;
        let cell = mean.max(ext / 2048.0).max(1e-300);
        let nx = ((hi[0] - lo[0]) / cell) as usize + 1;
        let ny = ((hi[1] - lo[1]) / cell) as usize + 1;
        let mut cells: FastMap<(usize, usize), Vec<u32>> = FastMap::default();
        for (i, s) in segs.iter().enumerate() {
            let (a, b) = geom::bbox([s.0, s.1]);
            let (x0, y0) = (
                ((a[0] - lo[0]) / cell) as usize,
                ((a[1] - lo[1]) / cell) as usize,
            );
            let (x1, y1) = (
                ((b[0] - lo[0]) / cell) as usize,
                ((b[1] - lo[1]) / cell) as usize,
            );
            for x in x0..=x1.min(nx - 1) {
                for y in y0..=y1.min(ny - 1) {
                    cells.entry((x, y)).or_default().push(i as u32);
                }
            }
        }
        SegGrid {
            segs,
            lo,
            cell,
            nx,
            ny,
            cells,
        }
    }
    fn nearest(&self, p: P2) -> f64 {
        let cx = ((p[0] - self.lo[0]) / self.cell).floor().max(0.0) as usize;
        let cy = ((p[1] - self.lo[1]) / self.cell).floor().max(0.0) as usize;
        let mut best = f64::INFINITY;
        let maxr = self.nx.max(self.ny) + 1;
        for r in 0..=maxr {
            // ring r around (cx, cy)
            let (x0, x1) = (cx.saturating_sub(r), (cx + r).min(self.nx - 1));
            let (y0, y1) = (cy.saturating_sub(r), (cy + r).min(self.ny - 1));
            for x in x0..=x1 {
                for y in y0..=y1 {
                    if x != x0 && x != x1 && y != y0 && y != y1 && r > 0 {
                        continue;
                    }
                    if let Some(list) = self.cells.get(&(x, y)) {
                        for &i in list {
                            let s = self.segs[i as usize];
                            best = best.min(geom::point_segment_distance(p, s.0, s.1));
                        }
                    }
                }
            }
            if best <= r as f64 * self.cell {
                break;
            }
        }
        best
    }
}

/// Two-sided Hausdorff distance between two segment sets, sampling both at `step`.
pub fn hausdorff(
    a: &[(P2, P2)],
    b: &[(P2, P2)],
    step: f64,
    budget: &crate::budget::Budget,
) -> crate::problem::Result<f64> {
    if a.is_empty() || b.is_empty() {
        return Ok(0.0);
    }
    let one = |from: &[(P2, P2)], to: &[(P2, P2)]| -> crate::problem::Result<f64> {
        let samples: Vec<P2> = from
            .iter()
            .flat_map(|&(p, q)| {
                let k = ((geom::dist(p, q) / step).ceil() as usize).clamp(1, 1000);
                (0..=k).map(move |j| geom::lerp(p, q, j as f64 / k as f64))
            })
            .collect();
        let grid = SegGrid::new(to.to_vec(), &samples);
        let mut m: f64 = 0.0;
        for (k, &x) in samples.iter().enumerate() {
            if k % 8192 == 0 {
                budget.check(crate::budget::Stage::Quality)?;
            }
            m = m.max(grid.nearest(x));
        }
        Ok(m)
    };
    Ok(one(a, b)?.max(one(b, a)?))
}

/// The shortest edge of any quad (0 without quads).
fn shortest_edge(verts: &[P2], quads: &[[u32; 4]]) -> f64 {
    let m = quads
        .iter()
        .flat_map(|q| (0..4).map(move |i| (q[i], q[(i + 1) % 4])))
        .map(|(a, b)| crate::mesh::geom::dist(verts[a as usize], verts[b as usize]))
        .fold(f64::INFINITY, f64::min);
    if m.is_finite() {
        m
    } else {
        0.0
    }
}

/// Everything but `per_step`: figures at the initial positions, topology, boundary fidelity against the input
/// boundary segments (closed loops), relative to h.
pub fn quality(
    verts: &[P2],
    quads: &[[u32; 4]],
    input_boundary: &[(P2, P2)],
    h: f64,
    budget: &crate::budget::Budget,
) -> crate::problem::Result<(Quality, Vec<(u32, u32)>)> {
    let topo = topology(verts.len(), quads);
    let (irr, ni, nb) = irregular_vertices(verts, quads, &topo);
    let mesh_b: Vec<(P2, P2)> = topo
        .boundary_edges
        .iter()
        .map(|&(a, b)| (verts[a as usize], verts[b as usize]))
        .collect();
    budget.check(crate::budget::Stage::Quality)?;
    let hd = hausdorff(&mesh_b, input_boundary, h / 20.0, budget)?;
    let q = Quality {
        quads: quads.len(),
        vertices: topo.incident.iter().filter(|&&c| c > 0).count(),
        figures: shape_figures(verts, quads),
        irregular_interior: ni,
        irregular_boundary: nb,
        boundary_hausdorff_rel: if h > 0.0 { hd / h } else { 0.0 },
        min_edge_rel: if h > 0.0 {
            shortest_edge(verts, quads) / h
        } else {
            0.0
        },
        per_step: None,
        worst_step: None,
    };
    Ok((q, irr))
}

/// Per-step figures (k = 1..K) and the worst step (lowest min scaled Jacobian, first on ties).
pub fn per_step(steps: &[Vec<P2>], quads: &[[u32; 4]]) -> (Vec<StepQuality>, Option<usize>) {
    let list: Vec<StepQuality> = steps
        .iter()
        .enumerate()
        .map(|(k, pos)| StepQuality {
            step: k + 1,
            figures: shape_figures(pos, quads),
        })
        .collect();
    let worst = list
        .iter()
        .min_by(|a, b| {
            a.figures
                .min_scaled_jacobian
                .total_cmp(&b.figures.min_scaled_jacobian)
        })
        .map(|s| s.step);
    (list, worst)
}

/// The highest min scaled Jacobian a quad mesh of the domain can have at its loop corners: a corner of interior
/// angle θ split into n = max(1, round(θ / 90°)) quads has quad corners of θ / n at best, scaled Jacobian sin(θ / n)
/// (a 10° tip caps any mesher at 0.17). `loops`: closed vertex chains, `reversed`: whether a chain runs against the
/// domain-on-the-left orientation, `corner`: per vertex.
pub fn corner_sj_cap(verts: &[P2], loops: &[Vec<u32>], reversed: &[bool], corner: &[bool]) -> f64 {
    let mut cap = 1.0f64;
    for (li, l) in loops.iter().enumerate() {
        let n = l.len();
        if n < 3 {
            continue;
        }
        let rev = reversed.get(li).copied().unwrap_or(false);
        for i in 0..n {
            if !corner.get(l[i] as usize).copied().unwrap_or(false) {
                continue;
            }
            let (mut a, b, mut c) = (
                verts[l[(i + n - 1) % n] as usize],
                verts[l[i] as usize],
                verts[l[(i + 1) % n] as usize],
            );
            if rev {
                std::mem::swap(&mut a, &mut c);
            }
            let (u, w) = (geom::sub(b, a), geom::sub(c, b));
            let turn = geom::cross(u, w).atan2(geom::dot(u, w));
            let interior = std::f64::consts::PI - turn;
            let k = (interior / std::f64::consts::FRAC_PI_2).round().max(1.0);
            cap = cap.min((interior / k).sin());
        }
    }
    cap
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_edge_ratio_is_the_longest_edge_over_the_shortest() {
        let r = edge_ratio([[0.0, 0.0], [4.0, 0.0], [4.0, 1.0], [0.0, 1.0]]);
        assert!((r - 4.0).abs() < 1e-12);
        assert!(edge_ratio([[0.0, 0.0], [0.0, 0.0], [4.0, 1.0], [0.0, 1.0]]).is_infinite());
    }
    const SQ: [P2; 4] = [[0., 0.], [1., 0.], [1., 1.], [0., 1.]];
    #[test]
    fn min_sj_alone_is_bit_identical() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for _ in 0..20000 {
            let p: [P2; 4] =
                std::array::from_fn(|_| [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)]);
            assert_eq!(
                quad_min_sj(p).to_bits(),
                quad_figures(p).0.to_bits(),
                "{p:?}"
            );
        }
        let deg = [[0., 0.], [0., 0.], [1., 1.], [0., 1.]];
        assert_eq!(quad_min_sj(deg).to_bits(), quad_figures(deg).0.to_bits());
    }
    #[test]
    fn square() {
        let (sj, sh, amin, amax, r) = quad_figures(SQ);
        assert!((sj - 1.0).abs() < 1e-15 && (sh - 1.0).abs() < 1e-15);
        assert!(
            (amin - 90.0).abs() < 1e-12 && (amax - 90.0).abs() < 1e-12 && (r - 1.0).abs() < 1e-15
        );
    }
    #[test]
    fn rhombus_60() {
        let s3 = 3f64.sqrt() / 2.0;
        let p = [[0., 0.], [1., 0.], [1.5, s3], [0.5, s3]];
        let (sj, sh, amin, amax, _) = quad_figures(p);
        assert!((sj - s3).abs() < 1e-12, "{sj}");
        assert!((sh - s3).abs() < 1e-12);
        assert!((amin - 60.0).abs() < 1e-9 && (amax - 120.0).abs() < 1e-9);
    }
    #[test]
    fn dart_is_negative_at_reflex_corner() {
        // arrow head: (0,0) (2,1) (0,2) (0.5,1): reflex at (0.5,1)
        let p = [[0., 0.], [2., 1.], [0., 2.], [0.5, 1.]];
        let (sj, _, _, amax, _) = quad_figures(p);
        assert!(sj < 0.0, "{sj}");
        assert!(amax > 180.0);
        let f = shape_figures(&p, &[[0, 1, 2, 3]]);
        assert_eq!(f.inverted, 1);
    }
    #[test]
    fn inverted_clockwise() {
        let p = [SQ[0], SQ[3], SQ[2], SQ[1]];
        let f = shape_figures(&p, &[[0, 1, 2, 3]]);
        assert_eq!(f.inverted, 1);
        assert!((f.min_scaled_jacobian + 1.0).abs() < 1e-15);
    }
    #[test]
    fn grid_2x2_is_regular_and_on_boundary() {
        let v: Vec<P2> = (0..9).map(|i| [(i % 3) as f64, (i / 3) as f64]).collect();
        let q = vec![[0, 1, 4, 3], [1, 2, 5, 4], [3, 4, 7, 6], [4, 5, 8, 7]];
        let b = vec![
            ([0., 0.], [2., 0.]),
            ([2., 0.], [2., 2.]),
            ([2., 2.], [0., 2.]),
            ([0., 2.], [0., 0.]),
        ];
        let (qq, irr) =
            quality(&v, &q, &b, 1.0, &crate::budget::Budget::unlimited()).expect("quality");
        assert_eq!(qq.irregular_interior, 0);
        assert_eq!(qq.irregular_boundary, 0, "{irr:?}");
        assert!(qq.boundary_hausdorff_rel < 1e-12);
        let shifted = vec![
            ([0., 0.], [2., 0.]),
            ([2., 0.], [2.5, 2.]),
            ([2.5, 2.], [0., 2.]),
            ([0., 2.], [0., 0.]),
        ];
        let (qq, _) =
            quality(&v, &q, &shifted, 1.0, &crate::budget::Budget::unlimited()).expect("quality");
        assert!(
            (qq.boundary_hausdorff_rel - 0.5).abs() < 0.05,
            "{}",
            qq.boundary_hausdorff_rel
        );
    }

    #[test]
    fn the_corner_cap_is_the_sine_of_the_best_split_of_the_sharpest_corner() {
        let corner = vec![true; 4];
        // a square: every corner one quad of 90°
        let sq = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        let cap = corner_sj_cap(&sq, &[vec![0, 1, 2, 3]], &[false], &corner);
        assert!((cap - 1.0).abs() < 1e-12, "{cap}");
        // the same square as a hole (clockwise around the domain): 270° corners, three quads of 90° each
        let cap = corner_sj_cap(&sq, &[vec![0, 1, 2, 3]], &[true], &corner);
        assert!((cap - 1.0).abs() < 1e-12, "{cap}");
        // a 20° tip
        let t = 20f64.to_radians();
        let tri = [[0.0, 0.0], [1.0, 0.0], [t.cos(), t.sin()]];
        let cap = corner_sj_cap(&tri, &[vec![0, 1, 2]], &[false], &corner);
        assert!((cap - t.sin()).abs() < 1e-12, "{cap}");
    }
}
