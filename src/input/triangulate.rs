//! PolygonDomain -> TriMesh: constrained Delaunay triangulation (spade) with boundary and feature segments split to
//! at most the triangle size first (spade adds no points on kept constraint edges), refinement to an area bound
//! and a 25° angle limit, triangles classified by their centroid against the rings.

use crate::budget::Budget;
use crate::input::domain::PolygonDomain;
use crate::input::sizing::SizeField;
use crate::mesh::geom::{self, P2};
use crate::mesh::trimesh::{TriMesh, NONE};
use crate::problem::{Problem, ProblemKind, Result};
use spade::{
    AngleLimit, ConstrainedDelaunayTriangulation, Point2, RefinementParameters, Triangulation,
};
use std::collections::HashSet;

/// `triangulate` with the size h everywhere, in spade's numbering at any size (the stage tests' fixtures).
pub fn triangulate_uniform(
    d: &PolygonDomain,
    h_tri: f64,
    h: f64,
    budget: &Budget,
) -> Result<TriMesh> {
    triangulate(d, h_tri, h_tri, h, &SizeField::uniform(h), false, budget)
}

/// Boundary and feature segments split to the local triangle size: the vertices so far and the constraint edges
/// between them.
struct Splitter<'a> {
    size: &'a SizeField,
    h_tri: f64,
    h: f64,
    verts: Vec<P2>,
    constraints: Vec<[usize; 2]>,
}

impl Splitter<'_> {
    /// Splits segment a-b into pieces of length <= the local triangle size; returns the vertex chain a..b.
    fn split(&mut self, a: u32, b: u32) -> Vec<u32> {
        let (size, h_tri, h) = (self.size, self.h_tri, self.h);
        let (pa, pb) = (self.verts[a as usize], self.verts[b as usize]);
        let local = if size.is_uniform() {
            h_tri
        } else {
            let l = size
                .at(pa)
                .min(size.at(pb))
                .min(size.at(geom::lerp(pa, pb, 0.5)));
            h_tri * l / h
        };
        let k = ((geom::dist(pa, pb) / local).ceil() as usize).max(1);
        let mut chain = vec![a];
        for j in 1..k {
            chain.push(self.verts.len() as u32);
            self.verts.push(geom::lerp(pa, pb, j as f64 / k as f64));
        }
        chain.push(b);
        for w in chain.windows(2) {
            self.constraints.push([w[0] as usize, w[1] as usize]);
        }
        chain
    }
}

/// Vertex chains of the split rings (domain on the left, closing vertex not repeated) and features.
struct Chains {
    rings: Vec<Vec<u32>>,
    features: Vec<Vec<u32>>,
}

/// Triangulates the domain with boundary and feature segments of length about `h_tri` (internal units) and
/// interior triangles up to about `h_interior` (≥ h_tri; the angle limit grades between them); `h` is recorded as
/// the quad size of the result.
///
/// `size` (`input::sizing`) refines the boundary split where the local quad size is below h (triangles of about
/// h_tri·L/h there; the angle limit grades the interior), and becomes the mesh's per-vertex `size`.
///
/// `spatial`: renumber a triangulation of `LOCALITY_MIN_TRIS` triangles or more in Z order (`spatial_order`).
pub fn triangulate(
    d: &PolygonDomain,
    h_tri: f64,
    h_interior: f64,
    h: f64,
    size: &SizeField,
    spatial: bool,
    budget: &Budget,
) -> Result<TriMesh> {
    budget.check(crate::budget::Stage::Triangulate)?;
    let (verts, vert_of_point) = unified_vertices(d);
    let mut splitter = Splitter {
        size,
        h_tri,
        h,
        verts,
        constraints: Vec::new(),
    };
    let chains = split_chains(d, &vert_of_point, &mut splitter);
    let Splitter {
        verts, constraints, ..
    } = splitter;
    let n_fixed = verts.len();
    budget.check(crate::budget::Stage::Triangulate)?;

    let ring_pts: Vec<Vec<P2>> = chains
        .rings
        .iter()
        .map(|c| c.iter().map(|&v| verts[v as usize]).collect())
        .collect();
    let (mut cdt, mut excluded, params) = refined_cdt(d, &verts, &constraints, h_interior, budget)?;
    if size.has_requested() {
        let field = FieldRefinement {
            size,
            h_tri,
            ring_pts: &ring_pts,
            has_features: !d.features.is_empty(),
        };
        excluded = field.refine(&mut cdt, excluded, &params, budget)?;
    }
    let all_verts: Vec<P2> = cdt
        .vertices()
        .map(|v| [v.position().x, v.position().y])
        .collect();
    let tris = kept_triangles(
        &cdt,
        &excluded,
        &ring_pts,
        !d.features.is_empty(),
        &all_verts,
    )?;
    let (mut remap, mut new_verts) = compact_vertices(d, &tris, &all_verts, n_fixed)?;
    let mut tris: Vec<[u32; 3]> = tris.iter().map(|t| t.map(|v| remap[v as usize])).collect();
    if spatial && tris.len() >= LOCALITY_MIN_TRIS {
        spatial_order(&mut remap, &mut new_verts, &mut tris, n_fixed);
    }
    let opp = TriMesh::build_opp(&tris).map_err(|(t, _, why)| {
        Problem::new(
            ProblemKind::Internal,
            format!("triangulation triangle {t}: {why}"),
        )
    })?;
    let constrained = constrained_halfedges(&tris, &opp, &constraints, &remap);
    let (loops, loop_reversed) = user_loops(d, &chains.rings, &vert_of_point, &remap);
    let features: Vec<Vec<u32>> = chains
        .features
        .iter()
        .map(|c| c.iter().map(|&v| remap[v as usize]).collect())
        .collect();
    let point_vertex: Vec<u32> = vert_of_point.iter().map(|&v| remap[v as usize]).collect();
    let new_verts_size: Vec<f64> = if size.is_uniform() {
        Vec::new()
    } else {
        new_verts.iter().map(|&p| size.at(p)).collect()
    };
    let (corner, corners) = corner_vertices(d, &point_vertex, new_verts.len());
    let m = TriMesh {
        verts: new_verts,
        tris,
        opp,
        constrained,
        point_vertex,
        loops,
        loop_reversed,
        features,
        corner,
        corners,
        h,
        size: new_verts_size,
        sized: size.has_requested(),
    };
    m.check().map_err(|e| {
        Problem::new(
            ProblemKind::Internal,
            format!("triangulation invariant: {e}"),
        )
    })?;
    Ok(m)
}

/// Unified vertices, one per representative point: (positions, vertex of each point).
fn unified_vertices(d: &PolygonDomain) -> (Vec<P2>, Vec<u32>) {
    let n_pts = d.points.len();
    let mut verts: Vec<P2> = Vec::new();
    let mut vert_of_point = vec![u32::MAX; n_pts];
    for i in 0..n_pts {
        if d.same_as[i].is_none() {
            vert_of_point[i] = verts.len() as u32;
            verts.push(d.points[i]);
        }
    }
    for i in 0..n_pts {
        if let Some(r) = d.same_as[i] {
            vert_of_point[i] = vert_of_point[r];
        }
    }
    (verts, vert_of_point)
}

/// Splits every ring segment, then every feature segment, and chains the pieces.
fn split_chains(d: &PolygonDomain, vert_of_point: &[u32], splitter: &mut Splitter) -> Chains {
    let mut ring_chains: Vec<Vec<u32>> = Vec::new();
    for ring in &d.rings {
        let mut chain = Vec::new();
        for s in 0..ring.len() {
            let (a, b) = (
                vert_of_point[ring[s]],
                vert_of_point[ring[(s + 1) % ring.len()]],
            );
            let c = splitter.split(a, b);
            chain.extend_from_slice(&c[..c.len() - 1]);
        }
        ring_chains.push(chain);
    }
    let mut feature_chains: Vec<Vec<u32>> = Vec::new();
    for f in &d.features {
        let mut chain = vec![vert_of_point[f.points[0]]];
        for w in f.points.windows(2) {
            let c = splitter.split(vert_of_point[w[0]], vert_of_point[w[1]]);
            chain.extend_from_slice(&c[1..]);
        }
        feature_chains.push(chain);
    }
    Chains {
        rings: ring_chains,
        features: feature_chains,
    }
}

type Cdt = ConstrainedDelaunayTriangulation<Point2<f64>>;

/// The constrained Delaunay triangulation of the split segments, refined to the area bound and the angle limit,
/// with the faces spade excluded (outside the domain when there are no features) and the refinement's parameters.
fn refined_cdt(
    d: &PolygonDomain,
    verts: &[P2],
    constraints: &[[usize; 2]],
    h_interior: f64,
    budget: &Budget,
) -> Result<(Cdt, HashSet<usize>, RefinementParameters<f64>)> {
    let n_fixed = verts.len();
    let pts: Vec<Point2<f64>> = verts.iter().map(|p| Point2::new(p[0], p[1])).collect();
    let mut conflict = false;
    let mut cdt = ConstrainedDelaunayTriangulation::<Point2<f64>>::try_bulk_load_cdt(
        pts,
        constraints.to_vec(),
        |_| conflict = true,
    )
    .map_err(|e| {
        Problem::new(
            ProblemKind::InvalidGeometry,
            format!("the triangulator refused the input: {e:?}"),
        )
    })?;
    if conflict || cdt.num_vertices() != n_fixed {
        return Err(Problem::at(
            ProblemKind::InvalidGeometry,
            "/geometry",
            "boundary or feature segments are too close to each other to be triangulated at this size",
        ));
    }
    let has_features = !d.features.is_empty();
    let max_area = 0.5 * h_interior * h_interior;
    let expect = (d.area / (0.4 * h_interior * h_interior)) as usize;
    let params = RefinementParameters::<f64>::new()
        .with_max_allowed_area(max_area)
        .with_min_required_area(max_area * 1e-4)
        .with_angle_limit(AngleLimit::from_deg(25.0))
        .with_max_additional_vertices(expect * 3 + 10 * n_fixed + 1000)
        .keep_constraint_edges()
        .exclude_outer_faces(!has_features);
    let result = cdt.refine(params.clone());
    budget.check(crate::budget::Stage::Triangulate)?;
    let excluded: HashSet<usize> = result.excluded_faces.iter().map(|f| f.index()).collect();
    Ok((cdt, excluded, params))
}

/// Interior refinement to a size field with requested sizes (`options.sizes`): spade's area bound is one global
/// value, and the boundary split alone does not reach a point source inside the domain. Each pass inserts the
/// centroid (inside its triangle, so off every constraint) of every domain triangle larger than the area bound
/// at its local size, 0.5·(h_tri·L/h)² with L the smallest of its corners' sizes, then re-runs spade's refinement
/// for the angle limit. Fields without requested sizes never come here (their triangulations are unchanged).
struct FieldRefinement<'a> {
    size: &'a SizeField,
    h_tri: f64,
    ring_pts: &'a [Vec<P2>],
    has_features: bool,
}

impl FieldRefinement<'_> {
    /// Passes at most: each divides a triangle's edge by about √3, and L ≥ MIN_FRACTION·h needs log_√3(20) ≈ 6.
    const PASSES: usize = 10;

    fn refine(
        &self,
        cdt: &mut Cdt,
        mut excluded: HashSet<usize>,
        params: &RefinementParameters<f64>,
        budget: &Budget,
    ) -> Result<HashSet<usize>> {
        let h = self.size.h();
        for _ in 0..Self::PASSES {
            let (mut add, mut expect) = (Vec::new(), 0.0);
            for f in cdt.inner_faces() {
                if excluded.contains(&f.fix().index()) {
                    continue;
                }
                let ps = f.positions().map(|p| [p.x, p.y]);
                let c = [
                    (ps[0][0] + ps[1][0] + ps[2][0]) / 3.0,
                    (ps[0][1] + ps[1][1] + ps[2][1]) / 3.0,
                ];
                if self.has_features
                    && self
                        .ring_pts
                        .iter()
                        .filter(|r| geom::point_in_loop(c, r))
                        .count()
                        % 2
                        == 0
                {
                    continue;
                }
                let l = ps.iter().map(|&p| self.size.at(p)).fold(h, f64::min);
                let local = self.h_tri * l / h;
                let area = f.area().abs();
                expect += area / (0.4 * local * local);
                if area > 0.5 * local * local {
                    add.push(c);
                }
            }
            // at most the triangles the field asks for (the quad estimate bounded the field before)
            if add.is_empty() || cdt.num_vertices() as f64 > 3.0 * expect + 1000.0 {
                break;
            }
            for c in add {
                cdt.insert(Point2::new(c[0], c[1])).map_err(|e| {
                    Problem::new(
                        ProblemKind::Internal,
                        format!("refinement to the local sizes: {e:?}"),
                    )
                })?;
            }
            budget.check(crate::budget::Stage::Triangulate)?;
            let result = cdt.refine(params.clone());
            budget.check(crate::budget::Stage::Triangulate)?;
            excluded = result.excluded_faces.iter().map(|f| f.index()).collect();
        }
        Ok(excluded)
    }
}

/// The triangles kept, counter-clockwise: not excluded, not flat and, with features, centroid inside the rings.
fn kept_triangles(
    cdt: &ConstrainedDelaunayTriangulation<Point2<f64>>,
    excluded: &HashSet<usize>,
    ring_pts: &[Vec<P2>],
    has_features: bool,
    all_verts: &[P2],
) -> Result<Vec<[u32; 3]>> {
    let mut tris: Vec<[u32; 3]> = Vec::new();
    for f in cdt.inner_faces() {
        if excluded.contains(&f.fix().index()) {
            continue;
        }
        let vs = f.vertices().map(|v| v.fix().index() as u32);
        let c = f.center();
        let c = [c.x, c.y];
        if has_features {
            let inside = ring_pts
                .iter()
                .filter(|r| geom::point_in_loop(c, r))
                .count()
                % 2
                == 1;
            if !inside {
                continue;
            }
        }
        let [a, b, cc] = vs.map(|i| all_verts[i as usize]);
        let o = geom::orient(a, b, cc);
        if o > 0.0 {
            tris.push(vs);
        } else if o < 0.0 {
            tris.push([vs[0], vs[2], vs[1]]);
        }
    }
    if tris.is_empty() {
        return Err(Problem::at(
            ProblemKind::InvalidGeometry,
            "/geometry",
            "the triangulation of the domain is empty",
        ));
    }
    Ok(tris)
}

/// From this many triangles on, the vertices and triangles are renumbered along a Z-order curve: the stages'
/// per-vertex and per-triangle arrays then outgrow a core's L2 cache (1 MiB here), and in spade's numbering (the
/// order refinement inserted the points in) a neighbour is anywhere in memory. gear at h/4 (19k triangles):
/// 232–258 against 305–359 ms a request; at h/8 (61k) 1.18–1.42 against 1.47–1.75 s (alternating runs). Smaller
/// triangulations keep spade's numbering: their arrays fit in cache, and the search's choices depend on the
/// numbering (the combing tree's root, tie-breaks), so a renumbering changes some meshes, which at the default
/// sizes (about 2,500 triangles) buys nothing.
const LOCALITY_MIN_TRIS: usize = 10_000;

/// Renumbers the vertices after the `n_fixed` input ones (boundary and feature vertices keep their numbers) and
/// all triangles in Z order (Morton code of the position, of the centroid for a triangle); updates `remap` (old
/// vertex → new) to match.
fn spatial_order(remap: &mut [u32], verts: &mut [P2], tris: &mut [[u32; 3]], n_fixed: usize) {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in verts.iter() {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let span = (hi[0] - lo[0]).max(hi[1] - lo[1]).max(f64::MIN_POSITIVE);
    let code = |p: P2| -> u64 {
        let q = |k: usize| (((p[k] - lo[k]) / span).clamp(0.0, 1.0) * 65535.0) as u64;
        let spread = |mut x: u64| {
            x &= 0xffff;
            x = (x | (x << 8)) & 0x00ff_00ff;
            x = (x | (x << 4)) & 0x0f0f_0f0f;
            x = (x | (x << 2)) & 0x3333_3333;
            (x | (x << 1)) & 0x5555_5555
        };
        spread(q(0)) | (spread(q(1)) << 1)
    };
    let n = verts.len();
    let mut inner: Vec<u32> = (n_fixed.min(n) as u32..n as u32).collect();
    inner.sort_by_key(|&v| code(verts[v as usize]));
    let mut new_of = (0..n as u32).collect::<Vec<u32>>();
    for (k, &v) in inner.iter().enumerate() {
        new_of[v as usize] = (n_fixed + k) as u32;
    }
    let old = verts.to_vec();
    for (v, &w) in new_of.iter().enumerate() {
        verts[w as usize] = old[v];
    }
    for r in remap.iter_mut().filter(|r| **r != u32::MAX) {
        *r = new_of[*r as usize];
    }
    for t in tris.iter_mut() {
        *t = t.map(|v| new_of[v as usize]);
    }
    let centroid = |t: &[u32; 3]| {
        let (a, b, c) = (
            verts[t[0] as usize],
            verts[t[1] as usize],
            verts[t[2] as usize],
        );
        [(a[0] + b[0] + c[0]) / 3.0, (a[1] + b[1] + c[1]) / 3.0]
    };
    tris.sort_by_cached_key(|t| code(centroid(t)));
}

/// Compacts the vertices: drops those used by no kept triangle (Steiner points in holes or the hull), keeps input
/// order; refuses a lost boundary or feature vertex. Returns (new index per vertex or u32::MAX, kept positions).
fn compact_vertices(
    d: &PolygonDomain,
    tris: &[[u32; 3]],
    all_verts: &[P2],
    n_fixed: usize,
) -> Result<(Vec<u32>, Vec<P2>)> {
    let mut used = vec![false; all_verts.len()];
    for t in tris {
        for &v in t {
            used[v as usize] = true;
        }
    }
    for (v, u) in used.iter_mut().enumerate().take(n_fixed) {
        if !*u {
            // a boundary or feature vertex must be in the mesh
            return Err(Problem::at(
                ProblemKind::InvalidGeometry,
                "/geometry",
                format!(
                    "boundary vertex at {:?} lost in triangulation (segments too close)",
                    d.transform.to_user(all_verts[v])
                ),
            ));
        }
        *u = true;
    }
    let mut remap = vec![u32::MAX; all_verts.len()];
    let mut new_verts = Vec::new();
    for (v, &u) in used.iter().enumerate() {
        if u {
            remap[v] = new_verts.len() as u32;
            new_verts.push(all_verts[v]);
        }
    }
    Ok((remap, new_verts))
}

/// Per half-edge: on the boundary or on a constraint (boundary or feature) segment?
fn constrained_halfedges(
    tris: &[[u32; 3]],
    opp: &[u32],
    constraints: &[[usize; 2]],
    remap: &[u32],
) -> Vec<bool> {
    let constraint_set: HashSet<(u32, u32)> = constraints
        .iter()
        .map(|c| (remap[c[0]].min(remap[c[1]]), remap[c[0]].max(remap[c[1]])))
        .collect();
    let mut constrained = vec![false; opp.len()];
    for (h, c) in constrained.iter_mut().enumerate() {
        let t = tris[h / 3];
        let (a, b) = (t[h % 3], t[(h % 3 + 1) % 3]);
        *c = opp[h] == NONE || constraint_set.contains(&(a.min(b), a.max(b)));
    }
    constrained
}

/// Loops in the user's order: start at the user's first point, run in the user's direction; with, per loop,
/// whether that is against the ring's direction.
fn user_loops(
    d: &PolygonDomain,
    ring_chains: &[Vec<u32>],
    vert_of_point: &[u32],
    remap: &[u32],
) -> (Vec<Vec<u32>>, Vec<bool>) {
    let mut loops = Vec::new();
    let mut loop_reversed = Vec::new();
    for (k, l) in d.loops.iter().enumerate() {
        let mut chain: Vec<u32> = ring_chains[k].iter().map(|&v| remap[v as usize]).collect();
        if l.reversed {
            chain.reverse();
        }
        let first = remap[vert_of_point[l.user_order[0]] as usize];
        if let Some(pos) = chain.iter().position(|&v| v == first) {
            chain.rotate_left(pos);
        }
        loops.push(chain);
        loop_reversed.push(l.reversed);
    }
    (loops, loop_reversed)
}

/// The domain's corners as mesh vertices: (flag per vertex, each corner vertex once in input order).
fn corner_vertices(d: &PolygonDomain, point_vertex: &[u32], nv: usize) -> (Vec<bool>, Vec<u32>) {
    let mut corner = vec![false; nv];
    let mut corners = Vec::new();
    for p in d.corner_points() {
        let v = point_vertex[p];
        if !corner[v as usize] {
            corner[v as usize] = true;
            corners.push(v);
        }
    }
    (corner, corners)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::input::domain::validate_polygon;
    #[test]
    fn square_with_hole_and_feature() {
        let outer = vec![[0., 0.], [10., 0.], [10., 10.], [0., 10.]];
        let holes = vec![vec![[4., 4.], [4., 6.], [6., 6.], [6., 4.]]];
        let feats = vec![vec![[1., 2.], [2.5, 5.], [1., 8.]]];
        let d = validate_polygon(&outer, &holes, &feats, 30.0).expect("valid");
        let h = 0.5 / d.transform.scale;
        let m = crate::input::triangulate::triangulate_uniform(&d, h, h, &Budget::unlimited())
            .expect("triangulates");
        let area = m.area() * d.transform.scale.powi(2);
        assert!((area - 96.0).abs() < 1e-9, "area {area}");
        assert_eq!(m.loops.len(), 2);
        assert_eq!(m.features.len(), 1);
        // every loop and feature edge is a constrained mesh edge
        let mut edges = HashSet::new();
        for h in 0..m.opp.len() as u32 {
            if m.constrained[h as usize] {
                edges.insert((m.from(h).min(m.to(h)), m.from(h).max(m.to(h))));
            }
        }
        for c in m.loops.iter() {
            for i in 0..c.len() {
                let (a, b) = (c[i], c[(i + 1) % c.len()]);
                assert!(edges.contains(&(a.min(b), a.max(b))));
            }
        }
        for w in m.features[0].windows(2) {
            assert!(edges.contains(&(w[0].min(w[1]), w[0].max(w[1]))));
        }
        assert_eq!(m.corners.len(), 4 + 4 + 3);
    }
}
