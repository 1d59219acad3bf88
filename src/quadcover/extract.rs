//! IntegerGridMap -> QuadMesh: exact extraction of the quads of an integer grid map (docs/design.md §7).
//!
//! The map is given per triangle corner. Transitions across interior edges are recomputed from it (rotation by
//! quarter turns, integer translation); the uv are then made exactly consistent by propagating one rounded value
//! around each vertex fan through the transitions and scaled to integers, so that every later test is exact
//! (i128 orientation predicates on local coordinates). Grid points (integer uv) are found at vertices, on edges and
//! inside triangles; from each, the isolines in its ±u, ±v directions are traced through the triangles (crossing
//! cut edges with their transitions) to the next grid point; the quads are the faces of that graph, found by
//! turning left at every grid point inside its own fan of charts (so valence 3 and 5 need no special case).

use crate::mesh::locate::interpolate;
use crate::mesh::trimesh::{TriMesh, NONE};
use crate::mesh::FastMap;

/// Scale of the integer uv: one quad edge = 2^20 units.
const S: i64 = 1 << 20;

/// Per-corner (3t + i) uv of an integer grid map on a triangle mesh.
#[derive(Debug, Clone)]
pub struct IntegerGridMap<'a> {
    pub tm: &'a TriMesh,
    pub uv: Vec<[f64; 2]>,
}

type V2 = [i64; 2];

#[inline]
fn rot(r: u8, v: V2) -> V2 {
    match r & 3 {
        0 => v,
        1 => [-v[1], v[0]],
        2 => [-v[0], -v[1]],
        _ => [v[1], -v[0]],
    }
}
#[inline]
fn sub(a: V2, b: V2) -> V2 {
    [a[0] - b[0], a[1] - b[1]]
}
#[inline]
fn add(a: V2, b: V2) -> V2 {
    [a[0] + b[0], a[1] + b[1]]
}
#[inline]
fn cross(a: V2, b: V2) -> i128 {
    a[0] as i128 * b[1] as i128 - a[1] as i128 * b[0] as i128
}
#[inline]
fn dot(a: V2, b: V2) -> i128 {
    a[0] as i128 * b[0] as i128 + a[1] as i128 * b[1] as i128
}
/// Orientation of (a, b, c), exact.
#[inline]
fn orient(a: V2, b: V2, c: V2) -> i128 {
    cross(sub(b, a), sub(c, a))
}

/// Transition of an interior halfedge: maps the chart of its triangle to the chart of the opposite one,
/// X' = R^r X + t (t in scaled units).
#[derive(Debug, Clone, Copy, Default)]
struct Tr {
    r: u8,
    t: V2,
}
impl Tr {
    fn apply(&self, x: V2) -> V2 {
        add(rot(self.r, x), self.t)
    }
    fn dir(&self, d: V2) -> V2 {
        rot(self.r, d)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum Key {
    V(u32),
    /// canonical halfedge (the smaller of the pair) and the point in its triangle's chart
    E(u32, V2),
    T(u32, V2),
}

/// One sector of the neighbourhood of a grid point: a triangle, the point in its chart, and the two bounding
/// directions (CCW from e1 to e2). `closed` includes e2 (the last sector at the boundary).
#[derive(Debug, Clone, Copy)]
struct Sector {
    t: u32,
    e1: V2,
    e2: V2,
    full: bool,
    closed: bool,
    /// halfedge crossed to reach the CW neighbour (through e1), NONE when none
    cw: u32,
}

fn in_sector(s: &Sector, d: V2) -> bool {
    if s.full {
        return true;
    }
    let c1 = cross(s.e1, d);
    let c12 = cross(s.e1, s.e2);
    let on_e1 = c1 == 0 && dot(s.e1, d) > 0;
    if c12 > 0 {
        let c2 = cross(d, s.e2);
        (c1 > 0 && c2 > 0) || on_e1 || (s.closed && c2 == 0 && dot(s.e2, d) > 0)
    } else {
        // half-plane (edge point): e2 = -e1
        c1 > 0 || on_e1 || (s.closed && c1 == 0 && dot(s.e2, d) > 0)
    }
}

struct GridPoint {
    /// sectors in CCW order (each in its triangle's chart), the point's position in each
    sectors: Vec<(Sector, V2)>,
    on_boundary: bool,
    origin: (u32, [f64; 3]),
}

/// Extraction statistics.
#[derive(Debug, Clone, Default)]
pub struct ExtractStats {
    pub grid_points: usize,
    pub quad_edges: usize,
    pub max_transition_error: f64,
}

pub struct Extracted {
    pub quads: crate::mesh::quadmesh::QuadMesh,
    pub stats: ExtractStats,
}

struct Ctx<'a> {
    tm: &'a TriMesh,
    /// exact scaled uv per corner
    iuv: Vec<V2>,
    tr: Vec<Tr>,
    /// per vertex, the corner that starts its CCW fan (the outgoing boundary halfedge on the boundary)
    vstart: Vec<u32>,
}

impl Ctx<'_> {
    fn corner(&self, t: u32, i: u32) -> V2 {
        self.iuv[(3 * t + i) as usize]
    }
    fn tri(&self, t: u32) -> [V2; 3] {
        [self.corner(t, 0), self.corner(t, 1), self.corner(t, 2)]
    }
}

/// Rotation r (quarter turns) with e' ≈ R^r e.
fn best_rotation(e: [f64; 2], e2: [f64; 2]) -> u8 {
    let mut best = (f64::INFINITY, 0u8);
    for r in 0..4u8 {
        let re = match r {
            0 => e,
            1 => [-e[1], e[0]],
            2 => [-e[0], -e[1]],
            _ => [e[1], -e[0]],
        };
        let d = (re[0] - e2[0]).powi(2) + (re[1] - e2[1]).powi(2);
        if d < best.0 {
            best = (d, r);
        }
    }
    best.1
}

/// Why an integer grid map gave no quads: the reason, and where (internal coordinates) when it is a place.
#[derive(Debug, Clone, PartialEq)]
pub struct ExtractError {
    pub reason: String,
    pub at: Vec<[f64; 2]>,
}

impl From<String> for ExtractError {
    fn from(reason: String) -> Self {
        ExtractError {
            reason,
            at: Vec::new(),
        }
    }
}

impl From<&str> for ExtractError {
    fn from(reason: &str) -> Self {
        reason.to_string().into()
    }
}

impl std::fmt::Display for ExtractError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.reason)?;
        if !self.at.is_empty() {
            f.write_str(" at internal")?;
            for p in &self.at {
                write!(f, " ({:.4}, {:.4})", p[0], p[1])?;
            }
        }
        Ok(())
    }
}

/// Transitions from the uv (rotation by the edge vectors, integer translation) and the largest distance of a
/// translation from its integer; refuses a map whose translations are not integers.
fn transitions(igm: &IntegerGridMap) -> Result<(Vec<Tr>, f64), ExtractError> {
    let tm = igm.tm;
    let nt = tm.n_tris();
    let mut max_transition_error = 0.0f64;
    let mut tr = vec![Tr::default(); 3 * nt];
    for h in 0..3 * nt {
        let o = tm.opp[h];
        if o == NONE || (o as usize) < h {
            continue;
        }
        let (t, i) = (h / 3, h % 3);
        let (t2, j) = (o as usize / 3, o as usize % 3);
        let (ca, cb) = (3 * t + i, 3 * t + (i + 1) % 3);
        let (cb2, ca2) = (3 * t2 + j, 3 * t2 + (j + 1) % 3);
        let e = [igm.uv[cb][0] - igm.uv[ca][0], igm.uv[cb][1] - igm.uv[ca][1]];
        let e2 = [
            igm.uv[cb2][0] - igm.uv[ca2][0],
            igm.uv[cb2][1] - igm.uv[ca2][1],
        ];
        let r = best_rotation(e, e2);
        let ra = match r {
            0 => igm.uv[ca],
            1 => [-igm.uv[ca][1], igm.uv[ca][0]],
            2 => [-igm.uv[ca][0], -igm.uv[ca][1]],
            _ => [igm.uv[ca][1], -igm.uv[ca][0]],
        };
        let tf = [igm.uv[ca2][0] - ra[0], igm.uv[ca2][1] - ra[1]];
        let ti = [tf[0].round(), tf[1].round()];
        max_transition_error = max_transition_error
            .max((tf[0] - ti[0]).abs())
            .max((tf[1] - ti[1]).abs());
        let t_s = [ti[0] as i64 * S, ti[1] as i64 * S];
        tr[h] = Tr { r, t: t_s };
        // inverse: X = R^-r (X' - t)
        let ri = (4 - r) & 3;
        let inv_t = rot(ri, [-t_s[0], -t_s[1]]);
        tr[o as usize] = Tr { r: ri, t: inv_t };
    }
    if max_transition_error > 1e-6 {
        return Err(format!(
            "not an integer grid map: a transition translation is off an integer by {max_transition_error:.3e}"
        )
        .into());
    }
    Ok((tr, max_transition_error))
}

/// Per vertex, the corner that starts its CCW fan: the outgoing boundary halfedge on the boundary, else its first
/// corner (u32::MAX for a vertex in no triangle).
fn fan_starts(tm: &TriMesh) -> Vec<u32> {
    let nv = tm.n_verts();
    let mut first_corner = vec![u32::MAX; nv];
    let mut boundary_start = vec![u32::MAX; nv];
    for t in 0..tm.n_tris() {
        for i in 0..3 {
            let h = 3 * t + i;
            let v = tm.tris[t][i] as usize;
            if first_corner[v] == u32::MAX {
                first_corner[v] = h as u32;
            }
            if tm.opp[h] == NONE {
                boundary_start[v] = h as u32; // outgoing boundary halfedge: its corner starts the CCW sweep
            }
        }
    }
    (0..nv)
        .map(|v| {
            if boundary_start[v] != u32::MAX {
                boundary_start[v]
            } else {
                first_corner[v]
            }
        })
        .collect()
}

/// Exact scaled uv per corner: one rounded value per vertex (snapped to the lattice when within 1e-7), carried
/// around its fan through the transitions; refuses a map that does not close around a vertex.
fn exact_uv(igm: &IntegerGridMap, tr: &[Tr], vstart: &[u32]) -> Result<Vec<V2>, ExtractError> {
    let tm = igm.tm;
    let mut iuv = vec![[i64::MIN, i64::MIN]; 3 * tm.n_tris()];
    let round_s = |x: f64| -> i64 { (x * S as f64).round() as i64 };
    for (v, &start) in vstart.iter().enumerate() {
        if start == u32::MAX {
            continue;
        }
        let c0 = start as usize;
        let u = igm.uv[c0];
        let mut x = [round_s(u[0]), round_s(u[1])];
        // snap values within 1e-7 of an integer to it (boundary isolines, singularities, corners)
        for k in 0..2 {
            let r = u[k].round();
            if (u[k] - r).abs() < 1e-7 {
                x[k] = r as i64 * S;
            }
        }
        let mut c = c0;
        let mut guard = 0;
        loop {
            iuv[c] = x;
            // sweep CCW: cross the halfedge pointing into v, (t, i+2)
            let (t, i) = (c / 3, c % 3);
            let h = 3 * t + (i + 2) % 3;
            let o = tm.opp[h];
            if o == NONE {
                break;
            }
            x = tr[h].apply(x);
            // in the neighbour, v is the start of halfedge o
            c = o as usize;
            if c == c0 {
                if x != iuv[c0] {
                    return Err(format!("the map does not close around vertex {v} (a singular vertex off the integer lattice?)").into());
                }
                break;
            }
            guard += 1;
            if guard > 10_000 {
                return Err("vertex fan walk did not terminate".into());
            }
        }
    }
    Ok(iuv)
}

/// The exact charts: transitions, exact uv and fan starts; refuses a triangle that is not positively oriented.
fn charts<'a>(igm: &IntegerGridMap<'a>, tr: Vec<Tr>) -> Result<Ctx<'a>, ExtractError> {
    let tm = igm.tm;
    let vstart = fan_starts(tm);
    let iuv = exact_uv(igm, &tr, &vstart)?;
    let ctx = Ctx {
        tm,
        iuv,
        tr,
        vstart,
    };
    for t in 0..tm.n_tris() {
        let [a, b, c] = ctx.tri(t as u32);
        if orient(a, b, c) <= 0 {
            return Err(
                format!("triangle {t} is not positively oriented in the integer grid map").into(),
            );
        }
    }
    Ok(ctx)
}

/// The id of each grid point's key, in arrays by vertex, canonical halfedge and triangle (the few points of one
/// halfedge or triangle in a list): lookups in triangle order stay local in memory, as a hash map's do not.
struct PointIds {
    vertex: Vec<u32>,
    edge_head: Vec<u32>,
    tri_head: Vec<u32>,
    /// (point in the chart, id, next in the same list)
    list: Vec<(V2, u32, u32)>,
}

impl PointIds {
    fn new(tm: &TriMesh) -> Self {
        PointIds {
            vertex: vec![NONE; tm.n_verts()],
            edge_head: vec![NONE; 3 * tm.n_tris()],
            tri_head: vec![NONE; tm.n_tris()],
            list: Vec::new(),
        }
    }

    fn get(&self, key: &Key) -> Option<u32> {
        let (mut at, x) = match *key {
            Key::V(v) => {
                return self
                    .vertex
                    .get(v as usize)
                    .copied()
                    .filter(|&id| id != NONE)
            }
            Key::E(h, x) => (self.edge_head.get(h as usize).copied()?, x),
            Key::T(t, x) => (self.tri_head.get(t as usize).copied()?, x),
        };
        while at != NONE {
            let (y, id, next) = self.list[at as usize];
            if y == x {
                return Some(id);
            }
            at = next;
        }
        None
    }

    /// Records a key not yet recorded (`get` is None).
    fn insert(&mut self, key: Key, id: u32) {
        let (head, x) = match key {
            Key::V(v) => {
                self.vertex[v as usize] = id;
                return;
            }
            Key::E(h, x) => (&mut self.edge_head[h as usize], x),
            Key::T(t, x) => (&mut self.tri_head[t as usize], x),
        };
        self.list.push((x, id, *head));
        *head = (self.list.len() - 1) as u32;
    }
}

/// The grid points: their neighbourhoods by id, the id of each key, and per canonical halfedge the points on it.
struct Grid {
    ids: PointIds,
    points: Vec<GridPoint>,
    /// canonical halfedge -> (param from its from-vertex, id)
    edge_points: FastMap<u32, Vec<(f64, u32)>>,
}

impl Grid {
    /// Position (internal coordinates) of grid point g.
    fn pos(&self, tm: &TriMesh, g: u32) -> [f64; 2] {
        interpolate(tm, self.points[g as usize].origin, &tm.verts)
    }
}

/// The grid points (integer uv) of every triangle, each once: at vertices, on edges and inside triangles.
fn grid_points(ctx: &Ctx) -> Result<Grid, ExtractError> {
    let mut ids = PointIds::new(ctx.tm);
    let mut points: Vec<GridPoint> = Vec::new();
    let mut edge_points: FastMap<u32, Vec<(f64, u32)>> = FastMap::default(); // canonical halfedge -> (param from its from-vertex, id)
    for t in 0..ctx.tm.n_tris() as u32 {
        let p = ctx.tri(t);
        let lo = [
            p.iter().map(|q| q[0]).min().unwrap_or(0),
            p.iter().map(|q| q[1]).min().unwrap_or(0),
        ];
        let hi = [
            p.iter().map(|q| q[0]).max().unwrap_or(0),
            p.iter().map(|q| q[1]).max().unwrap_or(0),
        ];
        let (kx0, kx1) = (
            lo[0].div_euclid(S) + (lo[0].rem_euclid(S) != 0) as i64,
            hi[0].div_euclid(S),
        );
        let (ky0, ky1) = (
            lo[1].div_euclid(S) + (lo[1].rem_euclid(S) != 0) as i64,
            hi[1].div_euclid(S),
        );
        if (kx1 - kx0 + 1).max(0) * (ky1 - ky0 + 1).max(0) > 1_000_000 {
            return Err(format!("triangle {t} covers too many grid points").into());
        }
        for kx in kx0..=kx1 {
            for ky in ky0..=ky1 {
                let x = [kx * S, ky * S];
                let o = [
                    orient(p[1], p[2], x),
                    orient(p[2], p[0], x),
                    orient(p[0], p[1], x),
                ];
                if o.iter().any(|&v| v < 0) {
                    continue;
                }
                let key = classify(ctx, t, x, &o);
                if ids.get(&key).is_some() {
                    continue;
                }
                let gp = build_point(ctx, key, t, x, &o)?;
                let id = points.len() as u32;
                if let Key::E(hc, _) = key {
                    let param = gp_param(ctx, hc, &gp);
                    edge_points.entry(hc).or_default().push((param, id));
                }
                ids.insert(key, id);
                points.push(gp);
            }
        }
    }
    Ok(Grid {
        ids,
        points,
        edge_points,
    })
}

/// The quad edges: every out-edge (point, sector index, direction in the sector's chart), the index of each, and
/// its arrival (target point, triangle, direction in that triangle's chart).
struct QuadEdges {
    /// the out-edge of (point g, sector k, direction DIRS[j]) at `out_slot[(sector_at[g] + k)·4 + j]` (NONE: none)
    sector_at: Vec<u32>,
    out_slot: Vec<u32>,
    edges: Vec<(u32, u32, V2)>,
    arrival: Vec<(u32, u32, V2)>,
}

/// The four directions of a quad edge in a chart.
const DIRS: [V2; 4] = [[S, 0], [0, S], [-S, 0], [0, -S]];

/// The out-edges of every grid point in its ±u, ±v directions, each traced to the next grid point.
fn quad_edges(ctx: &Ctx, grid: &Grid) -> Result<QuadEdges, ExtractError> {
    // out-edge: (point, sector index, direction in sector chart)
    let mut sector_at: Vec<u32> = Vec::with_capacity(grid.points.len() + 1);
    sector_at.push(0);
    for gp in &grid.points {
        sector_at.push(sector_at[sector_at.len() - 1] + gp.sectors.len() as u32);
    }
    let mut out_slot = vec![NONE; 4 * sector_at[grid.points.len()] as usize];
    let mut edges: Vec<(u32, u32, V2)> = Vec::new();
    for (g, gp) in grid.points.iter().enumerate() {
        for (k, (s, _)) in gp.sectors.iter().enumerate() {
            for (j, d) in DIRS.into_iter().enumerate() {
                if in_sector(s, d) {
                    out_slot[(sector_at[g] as usize + k) * 4 + j] = edges.len() as u32;
                    edges.push((g as u32, k as u32, d));
                }
            }
        }
    }
    // arrival of each out-edge: (target point, triangle, direction in that triangle's chart)
    let mut arrival: Vec<(u32, u32, V2)> = Vec::with_capacity(edges.len());
    for &(g, k, d) in &edges {
        let (s, x) = grid.points[g as usize].sectors[k as usize];
        arrival.push(trace(ctx, &grid.ids, s.t, x, d)?);
    }
    Ok(QuadEdges {
        sector_at,
        out_slot,
        edges,
        arrival,
    })
}

/// Per out-edge, the next edge of its face: turn left at the target (u32::MAX when there is none).
fn next_edges(ctx: &Ctx, grid: &Grid, qe: &QuadEdges) -> Result<Vec<u32>, ExtractError> {
    let mut next = vec![u32::MAX; qe.edges.len()];
    for (e, &(g2, ta, da)) in qe.arrival.iter().enumerate() {
        let gp = &grid.points[g2 as usize];
        let Some(k0) = gp.sectors.iter().position(|(s, _)| s.t == ta) else {
            return Err("arrival triangle is not in the target's neighbourhood".into());
        };
        let mut k = k0;
        let mut d = rot(1, da);
        let mut found = None;
        for _ in 0..=gp.sectors.len() {
            let (s, _) = gp.sectors[k];
            if in_sector(&s, d) {
                found = Some((k, d));
                break;
            }
            // move to the CW neighbour through e1
            if s.cw == NONE || gp.sectors.len() == 1 {
                break;
            }
            d = ctx.tr[s.cw as usize].dir(d);
            k = (k + gp.sectors.len() - 1) % gp.sectors.len();
        }
        if let Some((k, d)) = found {
            if let Some(j) = DIRS.iter().position(|&x| x == d) {
                next[e] = qe.out_slot[(qe.sector_at[g2 as usize] as usize + k) * 4 + j];
            }
        }
    }
    Ok(next)
}

/// The quads: the closed cycles of `next`, each of 4 sides; refuses any other face and an interior edge with none.
fn faces(
    tm: &TriMesh,
    grid: &Grid,
    qe: &QuadEdges,
    next: &[u32],
) -> Result<Vec<[u32; 4]>, ExtractError> {
    let edges = &qe.edges;
    let mut quads: Vec<[u32; 4]> = Vec::new();
    let mut seen = vec![false; edges.len()];
    for e0 in 0..edges.len() {
        if seen[e0] || next[e0] == u32::MAX {
            continue;
        }
        let mut cyc = vec![e0 as u32];
        let mut e = next[e0];
        while e != e0 as u32 && e != u32::MAX && cyc.len() <= 8 {
            cyc.push(e);
            e = next[e as usize];
        }
        for &c in &cyc {
            seen[c as usize] = true;
        }
        if e != e0 as u32 {
            continue; // an open walk: ends at the boundary (outer side of a boundary edge)
        }
        if cyc.len() != 4 {
            return Err(ExtractError {
                reason: format!("a face of the grid graph has {} sides, not 4,", cyc.len()),
                at: cyc
                    .iter()
                    .take(8)
                    .map(|&c| grid.pos(tm, edges[c as usize].0))
                    .collect(),
            });
        }
        quads.push([
            edges[cyc[0] as usize].0,
            edges[cyc[1] as usize].0,
            edges[cyc[2] as usize].0,
            edges[cyc[3] as usize].0,
        ]);
    }
    // boundary-side edges must have no face; every interior edge exactly one
    for (e, &n) in next.iter().enumerate() {
        if n == u32::MAX {
            let (g, _, _) = edges[e];
            let (g2, _, _) = qe.arrival[e];
            if !(grid.points[g as usize].on_boundary && grid.points[g2 as usize].on_boundary) {
                return Err(ExtractError {
                    reason: "an interior quad edge has no face on its left".into(),
                    at: vec![grid.pos(tm, g), grid.pos(tm, g2)],
                });
            }
        }
    }
    Ok(quads)
}

/// The grid points along a chain of mesh vertices (closed: back to its start), in order.
fn chain(
    tm: &TriMesh,
    grid: &Grid,
    he_of: &FastMap<(u32, u32), u32>,
    c: &[u32],
    closed: bool,
) -> Vec<u32> {
    let mut out = Vec::new();
    let m = c.len();
    for i in 0..m {
        if let Some(id) = grid.ids.get(&Key::V(c[i])) {
            out.push(id);
        }
        if i + 1 == m && !closed {
            break;
        }
        let (a, b) = (c[i], c[(i + 1) % m]);
        let Some(&h) = he_of.get(&(a, b)).or_else(|| he_of.get(&(b, a))) else {
            continue;
        };
        let o = tm.opp[h as usize];
        let hc = if o != NONE && o < h { o } else { h };
        if let Some(list) = grid.edge_points.get(&hc) {
            let mut l = list.clone();
            l.sort_by(|x, y| x.0.total_cmp(&y.0));
            if tm.from(hc) != a {
                l.reverse();
            }
            out.extend(l.iter().map(|p| p.1));
        }
    }
    out
}

/// The quad mesh: positions of the grid points, boundary loops and feature chains through them, corners.
fn quad_mesh(
    tm: &TriMesh,
    grid: &Grid,
    quads: Vec<[u32; 4]>,
) -> Result<crate::mesh::quadmesh::QuadMesh, ExtractError> {
    let points = &grid.points;
    let verts: Vec<[f64; 2]> = points
        .iter()
        .map(|gp| interpolate(tm, gp.origin, &tm.verts))
        .collect();
    let mut he_of: FastMap<(u32, u32), u32> =
        FastMap::with_capacity_and_hasher(3 * tm.n_tris(), Default::default());
    for h in 0..3 * tm.n_tris() as u32 {
        he_of.insert((tm.from(h), tm.to(h)), h);
    }
    let loops: Vec<Vec<u32>> = tm
        .loops
        .iter()
        .map(|c| chain(tm, grid, &he_of, c, true))
        .collect();
    let features: Vec<Vec<u32>> = tm
        .features
        .iter()
        .map(|c| chain(tm, grid, &he_of, c, false))
        .collect();
    let mut corners = Vec::new();
    for &c in &tm.corners {
        match grid.ids.get(&Key::V(c)) {
            Some(id) => corners.push(id),
            None => return Err(format!("corner vertex {c} is not on the integer lattice").into()),
        }
    }
    let on_boundary = points.iter().map(|p| p.on_boundary).collect();
    let origin = points.iter().map(|p| p.origin).collect();
    Ok(crate::mesh::quadmesh::QuadMesh {
        verts,
        quads,
        origin,
        loops,
        features,
        corners,
        on_boundary,
    })
}

pub fn extract(igm: &IntegerGridMap) -> Result<Extracted, ExtractError> {
    let tm = igm.tm;
    let nt = tm.n_tris();
    if igm.uv.len() != 3 * nt {
        return Err("uv must have one entry per triangle corner".into());
    }
    let mut stats = ExtractStats::default();
    // 1. transitions from the uv: rotation by the edge vectors, integer translation
    let (tr, max_transition_error) = transitions(igm)?;
    stats.max_transition_error = max_transition_error;
    // 2. exact uv: one rounded value per vertex, propagated around its fan
    let ctx = charts(igm, tr)?;

    // 3. grid points
    let grid = grid_points(&ctx)?;
    stats.grid_points = grid.points.len();

    // 4. out-edges and tracing
    let qe = quad_edges(&ctx, &grid)?;
    stats.quad_edges = qe.edges.len();

    // 5. faces: next edge = turn left at the target
    let next = next_edges(&ctx, &grid, &qe)?;
    let quads = faces(tm, &grid, &qe, &next)?;

    // 6. positions, chains, corners
    let quads = quad_mesh(tm, &grid, quads)?;
    Ok(Extracted { quads, stats })
}

/// The canonical key of an integer point x inside closed triangle t (orientations o against the three edges,
/// o[i] against the edge opposite corner i).
fn classify(ctx: &Ctx, t: u32, x: V2, o: &[i128; 3]) -> Key {
    let tri = ctx.tm.tris[t as usize];
    let zeros = o.iter().filter(|&&v| v == 0).count();
    if zeros >= 2 {
        // at the corner whose own orientation is non-zero
        let i = (0..3).find(|&i| o[i] != 0).unwrap_or(0);
        return Key::V(tri[i]);
    }
    if zeros == 1 {
        let i = (0..3).find(|&i| o[i] == 0).unwrap_or(0);
        // edge opposite corner i: halfedge (t, i+1) from tri[i+1] to tri[i+2]
        let h = 3 * t + ((i as u32 + 1) % 3);
        let opp = ctx.tm.opp[h as usize];
        if opp != NONE && opp < h {
            return Key::E(opp, ctx.tr[h as usize].apply(x));
        }
        return Key::E(h, x);
    }
    Key::T(t, x)
}

fn barycentric(p: &[V2; 3], x: V2) -> [f64; 3] {
    let a = orient(p[0], p[1], p[2]) as f64;
    let b = [
        orient(p[1], p[2], x) as f64 / a,
        orient(p[2], p[0], x) as f64 / a,
        orient(p[0], p[1], x) as f64 / a,
    ];
    // exact zeros stay zero; renormalise the rest
    let s = b[0] + b[1] + b[2];
    [b[0] / s, b[1] / s, b[2] / s]
}

fn gp_param(ctx: &Ctx, hc: u32, gp: &GridPoint) -> f64 {
    // parameter along halfedge hc from its from-vertex, from the barycentric origin
    let t = hc / 3;
    let i = (hc % 3) as usize;
    let (ot, b) = gp.origin;
    if ot == t {
        return b[(i + 1) % 3];
    }
    let a = ctx.tm.verts[ctx.tm.from(hc) as usize];
    let c = ctx.tm.verts[ctx.tm.to(hc) as usize];
    let x = interpolate(ctx.tm, (ot, b), &ctx.tm.verts);
    let e = [c[0] - a[0], c[1] - a[1]];
    ((x[0] - a[0]) * e[0] + (x[1] - a[1]) * e[1]) / (e[0] * e[0] + e[1] * e[1])
}

/// The neighbourhood of a grid point found at x in triangle t.
fn build_point(ctx: &Ctx, key: Key, t: u32, x: V2, _o: &[i128; 3]) -> Result<GridPoint, String> {
    let tm = ctx.tm;
    let p = ctx.tri(t);
    let origin = (t, barycentric(&p, x));
    match key {
        Key::T(..) => Ok(GridPoint {
            sectors: vec![(
                Sector {
                    t,
                    e1: [S, 0],
                    e2: [S, 0],
                    full: true,
                    closed: false,
                    cw: NONE,
                },
                x,
            )],
            on_boundary: false,
            origin,
        }),
        Key::E(..) => {
            // the edge of t the point lies on: halfedge h of t from a to b
            let o = [
                orient(p[1], p[2], x),
                orient(p[2], p[0], x),
                orient(p[0], p[1], x),
            ];
            let i = (0..3).find(|&i| o[i] == 0).unwrap_or(0) as u32;
            let h = 3 * t + (i + 1) % 3;
            let (li, lj) = (((i + 1) % 3) as usize, ((i + 2) % 3) as usize);
            let e = sub(p[lj], p[li]);
            let opp = tm.opp[h as usize];
            let mut sectors = vec![(
                Sector {
                    t,
                    e1: e,
                    e2: [-e[0], -e[1]],
                    full: false,
                    closed: opp == NONE,
                    cw: if opp == NONE { NONE } else { h },
                },
                x,
            )];
            if opp != NONE {
                let t2 = opp / 3;
                let tr = ctx.tr[h as usize];
                let x2 = tr.apply(x);
                let e2 = tr.dir([-e[0], -e[1]]);
                sectors.push((
                    Sector {
                        t: t2,
                        e1: e2,
                        e2: [-e2[0], -e2[1]],
                        full: false,
                        closed: false,
                        cw: opp,
                    },
                    x2,
                ));
            }
            Ok(GridPoint {
                sectors,
                on_boundary: opp == NONE,
                origin,
            })
        }
        Key::V(v) => {
            // the fan of v in CCW order, starting at the outgoing boundary halfedge if any
            let h0 = ctx.vstart[v as usize];
            let boundary = tm.opp[h0 as usize] == NONE;
            let mut sectors: Vec<(Sector, V2)> = Vec::new();
            let mut c = h0;
            for _ in 0..10_000 {
                let (tt, i) = (c / 3, c % 3);
                let pp = ctx.tri(tt);
                let at = pp[i as usize];
                let e1 = sub(pp[((i + 1) % 3) as usize], at);
                let e2 = sub(pp[((i + 2) % 3) as usize], at);
                let cw = if tm.opp[c as usize] == NONE { NONE } else { c };
                sectors.push((
                    Sector {
                        t: tt,
                        e1,
                        e2,
                        full: false,
                        closed: false,
                        cw,
                    },
                    at,
                ));
                let hin = 3 * tt + (i + 2) % 3;
                let o = tm.opp[hin as usize];
                if o == NONE {
                    if let Some(last) = sectors.last_mut() {
                        last.0.closed = true;
                    }
                    break;
                }
                c = o;
                if c == h0 {
                    break;
                }
            }
            // the CW neighbour of sector k is sector k-1: crossing e1 of k = halfedge (t, i) from v
            // (its transition maps chart k to chart k-1)
            Ok(GridPoint {
                sectors,
                on_boundary: boundary,
                origin,
            })
        }
    }
}

/// Traces the isoline from x (in the chart of t) by d to the next grid point; returns (target, arrival triangle,
/// direction in the arrival triangle's chart).
fn trace(ctx: &Ctx, ids: &PointIds, t0: u32, x0: V2, d0: V2) -> Result<(u32, u32, V2), String> {
    let tm = ctx.tm;
    let (mut t, mut x, mut d) = (t0, x0, d0);
    let mut y = add(x, d);
    let mut entry: u32 = NONE; // local edge index we entered through
    for _ in 0..100_000 {
        let p = ctx.tri(t);
        // local coordinates relative to p[0] keep the products small
        let o_of = |q: V2, k: usize| -> i128 { orient(p[k], p[(k + 1) % 3], q) };
        let oy = [o_of(y, 0), o_of(y, 1), o_of(y, 2)];
        if oy.iter().all(|&v| v >= 0) {
            // arrived: y in closed t
            let o = [oy[1], oy[2], oy[0]]; // against edges opposite corners 0, 1, 2
            let key = classify(ctx, t, y, &o);
            let Some(id) = ids.get(&key) else {
                return Err("traced to an integer point that is not a grid point".into());
            };
            return Ok((id, t, d));
        }
        let ox = [o_of(x, 0), o_of(x, 1), o_of(x, 2)];
        // exit edge: smallest crossing parameter among edges with x on the inside and y outside
        let mut best: Option<(usize, i128, i128)> = None; // (edge, num, den)
        for k in 0..3 {
            if k as u32 == entry {
                continue;
            }
            if oy[k] < 0 && ox[k] >= 0 {
                let (num, den) = (ox[k], ox[k] - oy[k]);
                match best {
                    None => best = Some((k, num, den)),
                    Some((_, bn, bd)) => {
                        if num * bd < bn * den {
                            best = Some((k, num, den));
                        }
                    }
                }
            }
        }
        let Some((k, num, den)) = best else {
            return Err("isoline trace lost its way".into());
        };
        // does the exit point coincide with an end of edge k?
        let on_line = |j: usize| -> bool { ox[j] * den + num * (oy[j] - ox[j]) == 0 };
        let at_vertex = if on_line((k + 2) % 3) {
            Some(k) // start vertex of edge k
        } else if on_line((k + 1) % 3) {
            Some((k + 1) % 3)
        } else {
            None
        };
        match at_vertex {
            None => {
                let h = 3 * t + k as u32;
                let o = tm.opp[h as usize];
                if o == NONE {
                    return Err("isoline left the domain".into());
                }
                let trh = ctx.tr[h as usize];
                x = trh.apply(x);
                y = trh.apply(y);
                d = trh.dir(d);
                t = o / 3;
                entry = o % 3;
            }
            Some(i) => {
                // pass through vertex p[i]: find the fan triangle whose sector contains d
                let v = tm.tris[t as usize][i];
                let (nt, nx, ny, nd) = through_vertex(ctx, t, i as u32, v, x, y, d)?;
                t = nt;
                x = nx;
                y = ny;
                d = nd;
                entry = NONE;
            }
        }
    }
    Err("isoline trace did not terminate".into())
}

/// Walks the fan of v (corner i of t) from t, CCW and then (at the boundary) CW, until a triangle whose half-open
/// sector contains d; returns that triangle and x, y, d in its chart.
#[allow(clippy::too_many_arguments)]
fn through_vertex(
    ctx: &Ctx,
    t: u32,
    i: u32,
    v: u32,
    x: V2,
    y: V2,
    d: V2,
) -> Result<(u32, V2, V2, V2), String> {
    let tm = ctx.tm;
    let sector_of = |c: u32| -> Sector {
        let (tt, ii) = (c / 3, c % 3);
        let pp = ctx.tri(tt);
        let at = pp[ii as usize];
        Sector {
            t: tt,
            e1: sub(pp[((ii + 1) % 3) as usize], at),
            e2: sub(pp[((ii + 2) % 3) as usize], at),
            full: false,
            closed: tm.opp[(3 * tt + (ii + 2) % 3) as usize] == NONE,
            cw: NONE,
        }
    };
    for ccw in [true, false] {
        let (mut c, mut xx, mut yy, mut dd) = (3 * t + i, x, y, d);
        for _ in 0..10_000 {
            let (tt, ii) = (c / 3, c % 3);
            // cross to the next fan triangle: CCW through (t, i+2), CW through (t, i)
            let h = if ccw { 3 * tt + (ii + 2) % 3 } else { c };
            let o = tm.opp[h as usize];
            if o == NONE {
                break;
            }
            let trh = ctx.tr[h as usize];
            xx = trh.apply(xx);
            yy = trh.apply(yy);
            dd = trh.dir(dd);
            c = if ccw {
                o
            } else {
                3 * (o / 3) + (o % 3 + 1) % 3
            };
            if c / 3 == t {
                return Err(format!("no sector of vertex {v} continues the isoline"));
            }
            if in_sector(&sector_of(c), dd) {
                return Ok((c / 3, xx, yy, dd));
            }
        }
    }
    Err(format!(
        "isoline reaches boundary vertex {v} off the lattice"
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::input::meshinput::from_triangles;
    use crate::quality;

    /// Builds a TriMesh from triangles with per-corner uv given by `uv_of(triangle index, corner position)`.
    fn mesh_and_uv(
        verts: Vec<[f64; 2]>,
        tris: Vec<[i64; 3]>,
        uv_of: impl Fn(usize, usize) -> [f64; 2],
    ) -> (TriMesh, Vec<[f64; 2]>) {
        let (tm, _, _) = from_triangles(&verts, &tris, &[], 30.0, &[]).expect("valid mesh");
        assert_eq!(tm.n_verts(), verts.len(), "all vertices referenced");
        // from_triangles may flip orientation only when all are clockwise; ours are CCW, so corners match
        let mut uv = Vec::with_capacity(3 * tm.n_tris());
        for t in 0..tm.n_tris() {
            for i in 0..3 {
                uv.push(uv_of(t, i));
            }
        }
        (tm, uv)
    }

    fn grid_tris(nx: usize, ny: usize, keep: impl Fn(usize, usize) -> bool) -> Vec<[i64; 3]> {
        let id = |i: usize, j: usize| (j * (nx + 1) + i) as i64;
        let mut t = Vec::new();
        for j in 0..ny {
            for i in 0..nx {
                if keep(i, j) {
                    t.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                    t.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
                }
            }
        }
        t
    }

    fn check(
        tm: &TriMesh,
        uv: Vec<[f64; 2]>,
        quads: usize,
        irregular: &[(u32, usize)],
    ) -> crate::mesh::quadmesh::QuadMesh {
        let ex = extract(&IntegerGridMap { tm, uv }).expect("extracts");
        let q = ex.quads;
        assert_eq!(q.quads.len(), quads, "quad count");
        q.check().expect("valid quads");
        let topo = quality::topology(q.verts.len(), &q.quads);
        let mut interior_irr: Vec<u32> = (0..q.verts.len())
            .filter(|&v| !topo.on_boundary[v] && topo.incident[v] != 4)
            .map(|v| topo.incident[v])
            .collect();
        interior_irr.sort_unstable();
        let mut want: Vec<u32> = irregular
            .iter()
            .flat_map(|&(val, n)| std::iter::repeat_n(val, n))
            .collect();
        want.sort_unstable();
        assert_eq!(interior_irr, want, "interior irregular valences");
        // every quad vertex lies on its origin triangle
        for (i, &(t, b)) in q.origin.iter().enumerate() {
            assert!(b.iter().all(|&x| x >= -1e-12), "barycentric of {i}: {b:?}");
            let p = crate::mesh::locate::interpolate(tm, (t, b), &tm.verts);
            assert!((p[0] - q.verts[i][0]).abs() < 1e-12 && (p[1] - q.verts[i][1]).abs() < 1e-12);
        }
        q
    }

    #[test]
    fn square_grid() {
        // [0,2]^2 sampled at 0.4, interior vertices jittered; uv = xy
        let n = 5;
        let mut v = Vec::new();
        for j in 0..=n {
            for i in 0..=n {
                let (mut x, mut y) = (i as f64 * 0.4, j as f64 * 0.4);
                if i > 0 && i < n && j > 0 && j < n {
                    x += 0.05 * ((i * 7 + j * 3) % 5) as f64 / 5.0;
                    y -= 0.05 * ((i * 3 + j * 5) % 5) as f64 / 5.0;
                }
                v.push([x, y]);
            }
        }
        let tris = grid_tris(n, n, |_, _| true);
        let vv = v.clone();
        let tt = tris.clone();
        let (tm, uv) = mesh_and_uv(v, tris, move |t, i| {
            let p = vv[tt[t][i] as usize];
            [p[0], p[1]]
        });
        let q = check(&tm, uv, 4, &[]);
        assert_eq!(q.verts.len(), 9);
        assert_eq!(q.loops[0].len(), 8);
        assert_eq!(q.corners.len(), 4);
    }

    #[test]
    fn l_shape_and_exact_lattice_vertices() {
        // L = [0,2]x[0,1] ∪ [0,1]x[0,2] at spacing 0.25 (grid points at mesh vertices and on edges)
        let n = 8;
        let mut v = Vec::new();
        for j in 0..=n {
            for i in 0..=n {
                v.push([i as f64 * 0.25, j as f64 * 0.25]);
            }
        }
        let tris = grid_tris(n, n, |i, j| i < 4 || j < 4);
        let used: std::collections::BTreeSet<i64> = tris.iter().flatten().copied().collect();
        let remap: FastMap<i64, i64> = used
            .iter()
            .enumerate()
            .map(|(k, &o)| (o, k as i64))
            .collect();
        let v2: Vec<[f64; 2]> = used.iter().map(|&o| v[o as usize]).collect();
        let t2: Vec<[i64; 3]> = tris.iter().map(|t| t.map(|x| remap[&x])).collect();
        let vv = v2.clone();
        let tt = t2.clone();
        let (tm, uv) = mesh_and_uv(v2, t2, move |t, i| vv[tt[t][i] as usize]);
        let q = check(&tm, uv, 3, &[]);
        assert_eq!(q.corners.len(), 6);
    }

    #[test]
    fn annulus_with_cut_translation() {
        let (nt, nr) = (24usize, 4usize);
        let mut v = Vec::new();
        for j in 0..=nr {
            for k in 0..nt {
                let r = 1.0 + 0.5 * j as f64;
                let a = k as f64 / nt as f64 * std::f64::consts::TAU;
                v.push([r * a.cos(), r * a.sin()]);
            }
        }
        let id = |k: usize, j: usize| (j * nt + k % nt) as i64;
        let mut tris = Vec::new();
        let mut cols = Vec::new();
        for j in 0..nr {
            for k in 0..nt {
                // counter-clockwise: tangential (CCW) then inward
                tris.push([id(k, j), id(k + 1, j + 1), id(k + 1, j)]);
                cols.push([(k, j), (k + 1, j + 1), (k + 1, j)]);
                tris.push([id(k, j), id(k, j + 1), id(k + 1, j + 1)]);
                cols.push([(k, j), (k, j + 1), (k + 1, j + 1)]);
            }
        }
        let (tm, uv) = mesh_and_uv(v, tris, move |t, i| {
            let (k, j) = cols[t][i];
            [k as f64 / nt as f64 * 8.0, 2.0 - 0.5 * j as f64]
        });
        let q = check(&tm, uv, 16, &[]);
        assert_eq!(q.loops.len(), 2);
        assert_eq!(q.loops[0].len() + q.loops[1].len(), 16);
    }

    fn rhombi(k: usize, n: usize, m: usize) -> (TriMesh, Vec<[f64; 2]>) {
        // k rhombi around the origin; rhombus j spanned by a_j, a_{j+1}; chart uv = R^j (s, t), (s, t) in [0, n]^2
        let a = |j: usize| {
            let ang = j as f64 / k as f64 * std::f64::consts::TAU;
            [ang.cos(), ang.sin()]
        };
        let mut verts: Vec<[f64; 2]> = Vec::new();
        let mut index: FastMap<(i64, i64), i64> = FastMap::default();
        let mut tris = Vec::new();
        let mut st = Vec::new();
        let h = n as f64 / m as f64;
        for j in 0..k {
            let (aj, aj1) = (a(j), a(j + 1));
            let mut vid = |s: usize, t: usize| -> i64 {
                let p = [
                    (s as f64 * aj[0] + t as f64 * aj1[0]) * h,
                    (s as f64 * aj[1] + t as f64 * aj1[1]) * h,
                ];
                let key = ((p[0] * 1e9).round() as i64, (p[1] * 1e9).round() as i64);
                *index.entry(key).or_insert_with(|| {
                    verts.push(p);
                    verts.len() as i64 - 1
                })
            };
            for t in 0..m {
                for s in 0..m {
                    let (p00, p10, p11, p01) =
                        (vid(s, t), vid(s + 1, t), vid(s + 1, t + 1), vid(s, t + 1));
                    tris.push([p00, p10, p11]);
                    st.push((j, [(s, t), (s + 1, t), (s + 1, t + 1)]));
                    tris.push([p00, p11, p01]);
                    st.push((j, [(s, t), (s + 1, t + 1), (s, t + 1)]));
                }
            }
        }
        mesh_and_uv(verts, tris, move |t, i| {
            let (j, c) = st[t];
            let (s, tt) = c[i];
            let x = [s as f64 * h, tt as f64 * h];
            match j % 4 {
                0 => x,
                1 => [-x[1], x[0]],
                2 => [-x[0], -x[1]],
                _ => [x[1], -x[0]],
            }
        })
    }

    #[test]
    fn valence_3_vertex() {
        let (tm, uv) = rhombi(3, 2, 5);
        check(&tm, uv, 12, &[(3, 1)]);
    }

    #[test]
    fn valence_5_vertex() {
        let (tm, uv) = rhombi(5, 2, 5);
        check(&tm, uv, 20, &[(5, 1)]);
    }

    #[test]
    fn non_integer_map_is_refused() {
        let v = vec![[0., 0.], [1., 0.], [1., 1.], [0., 1.]];
        let tris = vec![[0, 1, 2], [0, 2, 3]];
        let (tm, mut uv) = mesh_and_uv(v.clone(), tris.clone(), |t, i| v[tris[t][i] as usize]);
        // shift the second triangle by half a unit: the seam translation is not an integer
        for c in 3..6 {
            uv[c][0] += 0.5;
        }
        assert!(extract(&IntegerGridMap { tm: &tm, uv }).is_err());
    }
}
