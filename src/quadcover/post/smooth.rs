//! Quality-monotone smoothing of the interior vertices of an extracted quad mesh: each vertex tries the
//! parallelogram-rule average of its quads (and shorter steps towards it) and moves only when the worst scaled
//! Jacobian of its quads improves, over the initial geometry and every step. Boundary, feature and corner vertices
//! stay where extraction put them (on the input's loops and feature curves). Moved vertices get a new (triangle, barycentric) origin so that
//! step positions stay exact interpolations.

use crate::mesh::geom::{self, P2};
use crate::mesh::linalg::mat2;
use crate::mesh::locate::{interpolate, locate};
use crate::mesh::trimesh::{edge_matrix, inverse_edges, TriMesh};

/// The least rise of a vertex's worst scaled Jacobian that moves it: smaller gains cascade through a large mesh's
/// regular part for no visible change (at 1e-4 the 30 shared shapes keep their min SJ within 0.015, gear at h/8
/// smooths 3.5× faster).
const MIN_GAIN: f64 = 1e-4;

/// A move may not leave one of its quads with a longest / shortest edge above this unless the quad was already
/// above it, and then not above its ratio before: the scaled Jacobian cannot see a needle (a trapezoid with a
/// vanishing side keeps right-angled corners), so without this bound the smoothing collapsed an edge to 3e-4 h.
/// 4 is the edge ratio a solver still handles well and the target of the meshes' p95.
const MAX_EDGE_RATIO: f64 = 4.0;

/// Quality-monotone smoothing over the initial geometry and every step (none in single geometry): an interior quad
/// vertex moves (parallelogram-rule average in the initial geometry, and shorter steps towards it) only when the
/// worst scaled Jacobian of its quads over the initial geometry and all steps improves. A trial position's step
/// positions follow its origin triangle's deformation gradient; moved vertices are relocated at the end, so step
/// positions stay exact interpolations. `steps` per step, per vertex of `tm`. Returns the number of moves.
///
/// The cost is that of the trials over every step, so: each quad's worst over the steps and its step are kept
/// (the "before" of its vertices), a trial looks first at each quad's worst step and stops at the first quad and
/// step not above, edge lengths are kept per quad and step (a trial recomputes the two edges at the vertex), the
/// deformation gradients per vertex, and a vertex is tried again only when a vertex of its quads (or itself)
/// moved since its last trial. None of this changes a decision: the result is bit for bit that of the plain loop.
pub fn smooth(
    q: &mut crate::mesh::quadmesh::QuadMesh,
    tm: &TriMesh,
    steps: &[Vec<P2>],
    passes: usize,
) -> Averaged {
    let (s, resume) = run(q, tm, steps, passes, false, None);
    Averaged {
        moves: s.moves,
        resume,
    }
}

/// What `smooth` did and where it stopped.
pub struct Averaged {
    pub moves: usize,
    pub resume: Resume,
}

/// Where an averaging stopped: the vertices whose last trial is stale (never tried, or a vertex of their quads
/// moved after it), the vertices it moved (their origins, and so their deformation gradients, are new), and the
/// positions at every step all this refers to. An averaging resumed from it (`smooth_and_polish`) tries only those
/// and the vertices around one that has moved since (the quality slides' boundary vertices, a vertex `relocate`
/// left where it was): every other trial would fail again, so it decides as a fresh one would, and a large mesh is
/// not tried vertex by vertex again.
#[derive(Default)]
pub struct Resume {
    due: Vec<bool>,
    moved: Vec<bool>,
    x: Vec<Vec<P2>>,
}

/// What `smooth_and_polish` did.
#[derive(Debug, Clone, Copy)]
pub struct Smoothed {
    /// Moves of the averaging passes.
    pub moves: usize,
    /// The mesh's min scaled Jacobian (initial geometry) after them, before the polish (NaN without it).
    pub min_sj_before_polish: f64,
    /// Moves of the polish.
    pub polish_moves: usize,
}

/// `smooth` (`passes` may be 0; resumed where an earlier one stopped, if given), then the pattern search over the
/// free vertices of the quads below `POLISH_BELOW` (`Polish`) on the relocated vertices, over the initial geometry
/// and every step. The two share the mesh's adjacency, which on a large mesh costs as much to build as the polish
/// does to run.
pub fn smooth_and_polish(
    q: &mut crate::mesh::quadmesh::QuadMesh,
    tm: &TriMesh,
    steps: &[Vec<P2>],
    passes: usize,
    resume: Option<&Resume>,
) -> Smoothed {
    run(q, tm, steps, passes, true, resume).0
}

/// The averaging passes, then (with `polish`) the polish.
fn run(
    q: &mut crate::mesh::quadmesh::QuadMesh,
    tm: &TriMesh,
    steps: &[Vec<P2>],
    passes: usize,
    polish: bool,
    resume: Option<&Resume>,
) -> (Smoothed, Resume) {
    let n = q.verts.len();
    let around = Around::new(&q.quads, n);
    let fixed = fixed_vertices(q);
    let mut g = Geometry::new(q, tm, steps);
    let mut clock = Clock::new(n);
    if let Some(r) = resume.filter(|r| r.due.len() == n && r.x.len() == g.x.len()) {
        let since = |v: usize| {
            (!steps.is_empty() && r.moved[v]) || g.x.iter().zip(&r.x).any(|(a, b)| a[v] != b[v])
        };
        clock.resume(&r.due, (0..n).filter(|&v| since(v)));
    }
    // per vertex: the deformation gradient of its origin triangle at every step (k = 0: the identity)
    let mut grads: Vec<Vec<[[f64; 2]; 2]>> = vec![Vec::new(); n];
    let mut fresh = Fresh::default();
    let mut moves = 0;
    for _ in 0..passes {
        let mut changed = 0;
        for v in 0..n {
            if fixed[v] || around.incident(v).is_empty() {
                continue;
            }
            if !clock.due(&around, v) {
                continue; // nothing it depends on has moved: the same trial would fail again
            }
            clock.tried_at[v] = Some(clock.now);
            if grads[v].is_empty() {
                grads[v] = gradients(tm, steps, q.origin[v].0 as usize);
            }
            let f = &grads[v];
            if let Some(d) = best_move(&around, &g, f, v, &mut fresh) {
                g.apply(&around, f, v, d, &fresh);
                clock.moved(v);
                changed += 1;
            }
        }
        moves += changed;
        if changed == 0 {
            break;
        }
    }
    // only a plain averaging is resumed (`smooth`); the polish ends a post-processing
    let stopped = if polish {
        Resume::default()
    } else {
        Resume {
            due: (0..n).map(|v| clock.due(&around, v)).collect(),
            moved: clock.moved.clone(),
            x: g.x.clone(),
        }
    };
    relocate(&mut q.verts, &mut q.origin, tm, &g.x[0], &clock.moved);
    let mut out = Smoothed {
        moves,
        min_sj_before_polish: f64::NAN,
        polish_moves: 0,
    };
    if polish {
        out.min_sj_before_polish = q
            .quads
            .iter()
            .map(|quad| crate::quality::quad_min_sj(quad.map(|i| q.verts[i as usize])))
            .fold(f64::INFINITY, f64::min);
        // from the relocated positions and origins, as a separate pass would see them
        for (v, &m) in clock.moved.iter().enumerate() {
            if m {
                grads[v].clear();
            }
        }
        let mut g = if moves > 0 {
            Geometry::new(q, tm, steps)
        } else {
            g
        };
        let mut clock = Clock::new(n);
        let mut search = Polish {
            around: &around,
            fixed: &fixed,
            grads: &mut grads,
            fresh: &mut fresh,
            best: Fresh::default(),
            tm,
            steps,
            origin: &q.origin,
        };
        out.polish_moves = search.run(&mut g, &mut clock);
        relocate(&mut q.verts, &mut q.origin, tm, &g.x[0], &clock.moved);
    }
    (out, stopped)
}

/// The vertices neither smoothing nor polish moves: boundary, feature and corner vertices, which lie on the
/// input's loops and feature curves.
fn fixed_vertices(q: &crate::mesh::quadmesh::QuadMesh) -> Vec<bool> {
    let topo = crate::quality::topology(q.verts.len(), &q.quads);
    let mut fixed = topo.on_boundary;
    for &v in q.features.iter().flatten().chain(&q.corners) {
        if let Some(f) = fixed.get_mut(v as usize) {
            *f = true;
        }
    }
    fixed
}

/// Worst scaled Jacobian below which a quad's free vertices get a pattern search after the averaging passes (the
/// quality slides' bar for boundary vertices): the average stops at a vertex whose quads it cannot all improve,
/// which at a singularity or a thin part leaves the worst quads 0.1–0.3 under what moving their vertices one at a
/// time reaches; the bar sits well above the worst quads so that the vertices of the quads beside them, which
/// bound how far they rise, move too. A good mesh has few quads below it (gear at h/8: 159 vertices of 129k), so
/// the search costs what the poor quads do, not what the mesh does.
const POLISH_BELOW: f64 = 0.9;
/// The pattern search's first step, as a fraction of the vertex's shortest edge, and its last (steps halve in
/// between): the first is the largest the averaging's directional trials take, the last is where a gain is no
/// longer visible.
const POLISH_FIRST: f64 = 0.25;
const POLISH_LAST: f64 = 1.0 / 128.0;
/// At most this many moves per vertex and search, and searches over the worst quads' vertices (each search after
/// the first looks again at the quads below `POLISH_BELOW`, whose vertices' neighbours may have moved).
const POLISH_MOVES: usize = 32;
const POLISH_ROUNDS: usize = 4;

/// The pattern search over the free vertices of the quads below `POLISH_BELOW`: each vertex, worst quads first,
/// takes the best of eight steps of its current length that raises the worst scaled Jacobian of its quads over
/// every step, and halves the length when none does. Monotone like the averaging: no quad's worst falls below the
/// worst of the quads it shares a moved vertex with before the move.
struct Polish<'a> {
    around: &'a Around<'a>,
    fixed: &'a [bool],
    grads: &'a mut Vec<Vec<[[f64; 2]; 2]>>,
    fresh: &'a mut Fresh,
    /// The figures of the best trial of a step length.
    best: Fresh,
    tm: &'a TriMesh,
    steps: &'a [Vec<P2>],
    origin: &'a [(u32, [f64; 3])],
}

impl Polish<'_> {
    /// The searches; returns the number of moves.
    fn run(&mut self, g: &mut Geometry, clock: &mut Clock) -> usize {
        let mut moves = 0;
        for _ in 0..POLISH_ROUNDS {
            let mut todo: Vec<(f64, u32)> = Vec::new();
            for (qk, quad) in self.around.quads.iter().enumerate() {
                if g.qmin[qk] < POLISH_BELOW {
                    todo.extend(
                        quad.iter()
                            .filter(|&&v| !self.fixed[v as usize])
                            .map(|&v| (g.qmin[qk], v)),
                    );
                }
            }
            todo.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            let mut seen = vec![false; self.fixed.len()];
            let mut changed = 0;
            for (_, v) in todo {
                let v = v as usize;
                if std::mem::replace(&mut seen[v], true) {
                    continue;
                }
                changed += self.search(g, clock, v);
            }
            moves += changed;
            if changed == 0 {
                break;
            }
        }
        moves
    }

    /// The pattern search at v; returns its number of moves.
    fn search(&mut self, g: &mut Geometry, clock: &mut Clock, v: usize) -> usize {
        if self.grads[v].is_empty() {
            self.grads[v] = gradients(self.tm, self.steps, self.origin[v].0 as usize);
        }
        let f = &self.grads[v];
        let around = self.around;
        let first = POLISH_FIRST * shortest_edge(around, g, v);
        let mut r = first;
        let mut moves = 0;
        while r >= first * POLISH_LAST / POLISH_FIRST && moves < POLISH_MOVES {
            let before = around
                .incident(v)
                .iter()
                .map(|&(k, _)| g.qmin[k as usize])
                .fold(f64::INFINITY, f64::min);
            // the best trial so far; its figures in `self.best`
            let mut best: Option<(f64, P2)> = None;
            for d in compass(r) {
                if above(around, g, f, v, d, before + MIN_GAIN, self.fresh) {
                    let after = self
                        .fresh
                        .worst
                        .iter()
                        .map(|w| w.0)
                        .fold(f64::INFINITY, f64::min);
                    if best.is_none_or(|(b, _)| after > b) {
                        best = Some((after, d));
                        std::mem::swap(self.fresh, &mut self.best);
                    }
                }
            }
            match best {
                Some((_, d)) => {
                    g.apply(around, f, v, d, &self.best);
                    clock.moved(v);
                    moves += 1;
                }
                None => r *= 0.5,
            }
        }
        moves
    }
}

/// Steps of length r in the eight compass directions, east first, counter-clockwise.
fn compass(r: f64) -> [P2; 8] {
    std::array::from_fn(|j| {
        let a = j as f64 * std::f64::consts::FRAC_PI_4;
        [r * a.cos(), r * a.sin()]
    })
}

/// The shortest quad edge at v, in the initial geometry.
fn shortest_edge(around: &Around, g: &Geometry, v: usize) -> f64 {
    let ns = g.ns;
    around
        .incident(v)
        .iter()
        .map(|&(qk, i)| {
            let base = qk as usize * ns * 4;
            let (i, ip) = (i as usize, (i as usize + 3) % 4);
            g.len[base + i].min(g.len[base + ip])
        })
        .fold(f64::INFINITY, f64::min)
}

/// The quads around each vertex, as the trials look at them.
struct Around<'q> {
    quads: &'q [[u32; 4]],
    /// (quad, position of v in it) of every vertex v, in compressed rows (`incident_at`)
    incident: Vec<(u32, u8)>,
    incident_at: Vec<u32>,
    /// the vertices of v's quads (v included), in compressed rows (`star_at`)
    star: Vec<u32>,
    star_at: Vec<u32>,
}

impl<'q> Around<'q> {
    /// The incident quads and stars of the `n` vertices of `quads`.
    fn new(quads: &'q [[u32; 4]], n: usize) -> Self {
        let crate::mesh::incidence::Incidence {
            start: incident_at,
            items: incident,
        } = crate::mesh::incidence::Incidence::new(quads, n);
        // each vertex once (in quad order): the last vertex whose star took w
        let mut last = vec![u32::MAX; n];
        let mut star = Vec::with_capacity(incident.len() * 3);
        let mut star_at = Vec::with_capacity(n + 1);
        star_at.push(0u32);
        for v in 0..n {
            let (a, b) = (incident_at[v] as usize, incident_at[v + 1] as usize);
            for &(k, _) in &incident[a..b] {
                for w in quads[k as usize] {
                    if last[w as usize] != v as u32 {
                        last[w as usize] = v as u32;
                        star.push(w);
                    }
                }
            }
            star_at.push(star.len() as u32);
        }
        Around {
            quads,
            incident,
            incident_at,
            star,
            star_at,
        }
    }

    /// v's (quad, position of v in it).
    fn incident(&self, v: usize) -> &[(u32, u8)] {
        &self.incident[self.incident_at[v] as usize..self.incident_at[v + 1] as usize]
    }

    /// The vertices of v's quads, v included.
    fn star(&self, v: usize) -> &[u32] {
        &self.star[self.star_at[v] as usize..self.star_at[v + 1] as usize]
    }
}

/// The quad vertices at every step, with each quad's edge lengths per step and its worst over the steps.
struct Geometry {
    /// Number of geometries: the initial one and the steps.
    ns: usize,
    /// x[k][v]: position of quad vertex v at step k (k = 0: initial)
    x: Vec<Vec<P2>>,
    /// len[(qk·ns + k)·4 + j]: length of edge j of quad qk at step k
    len: Vec<f64>,
    /// qmin[qk]: the worst scaled Jacobian of quad qk over the steps, qarg[qk] its step
    qmin: Vec<f64>,
    qarg: Vec<u32>,
}

impl Geometry {
    /// The positions of q's vertices at every step (from their origins) and its quads' figures.
    fn new(q: &crate::mesh::quadmesh::QuadMesh, tm: &TriMesh, steps: &[Vec<P2>]) -> Self {
        use crate::quality::{quad_edges, quad_min_sj_of};
        let nq = q.quads.len();
        let ns = steps.len() + 1;
        // x[k][v]: position of quad vertex v at step k (k = 0: initial)
        let mut x: Vec<Vec<P2>> = Vec::with_capacity(ns);
        x.push(q.verts.clone());
        for s in steps {
            x.push(q.origin.iter().map(|&o| interpolate(tm, o, s)).collect());
        }
        // len[(qk·ns + k)·4 + j]: length of edge j of quad qk at step k; qmin[qk]: its worst over the steps
        let mut len = vec![0.0; nq * ns * 4];
        let mut qmin = vec![f64::INFINITY; nq];
        let mut qarg = vec![0u32; nq];
        for (qk, quad) in q.quads.iter().enumerate() {
            for (k, xk) in x.iter().enumerate() {
                let e = quad_edges(quad.map(|i| xk[i as usize]));
                let l = e.map(geom::norm);
                len[(qk * ns + k) * 4..(qk * ns + k) * 4 + 4].copy_from_slice(&l);
                let s = quad_min_sj_of(&e, &l);
                if s < qmin[qk] {
                    (qmin[qk], qarg[qk]) = (s, k as u32);
                }
            }
        }
        Geometry {
            ns,
            x,
            len,
            qmin,
            qarg,
        }
    }

    /// Moves v by f[k]·d at every step k and takes the figures of its quads from the trial that passed.
    fn apply(&mut self, around: &Around, f: &[[[f64; 2]; 2]], v: usize, d: P2, fresh: &Fresh) {
        let ns = self.ns;
        for k in 0..ns {
            self.x[k][v] = geom::add(self.x[k][v], mat2::vec(&f[k], d));
        }
        for (j, &(qk, i)) in around.incident(v).iter().enumerate() {
            (self.qmin[qk as usize], self.qarg[qk as usize]) = fresh.worst[j];
            let (i, ip) = (i as usize, (i as usize + 3) % 4);
            for k in 0..ns {
                let base = (qk as usize * ns + k) * 4;
                self.len[base + i] = fresh.len[j * ns + k][0];
                self.len[base + ip] = fresh.len[j * ns + k][1];
            }
        }
    }
}

/// What a trial that passed computed for v's quads: each one's new worst over the steps (and its step), and the
/// new lengths of its two edges at v, per step.
#[derive(Default)]
struct Fresh {
    worst: Vec<(f64, u32)>,
    len: Vec<[f64; 2]>,
}

/// Which vertices moved and when, so that a vertex is tried again only when something it depends on has moved.
struct Clock {
    /// Number of moves so far.
    now: u64,
    /// moved_at[v]: the clock after v's last move.
    moved_at: Vec<u64>,
    /// tried_at[v]: the clock at v's last trial.
    tried_at: Vec<Option<u64>>,
    moved: Vec<bool>,
}

impl Clock {
    /// Nothing moved and nothing tried among `n` vertices.
    fn new(n: usize) -> Self {
        Clock {
            now: 0,
            moved_at: vec![0u64; n],
            tried_at: vec![None; n],
            moved: vec![false; n],
        }
    }

    /// Whether v has not been tried yet or a vertex of its quads (or itself) moved since its last trial.
    fn due(&self, around: &Around, v: usize) -> bool {
        if let Some(t0) = self.tried_at[v] {
            if around
                .star(v)
                .iter()
                .all(|&w| self.moved_at[w as usize] <= t0)
            {
                return false;
            }
        }
        true
    }

    /// The clock of an averaging resumed where one stopped: the vertices not `due` then tried at 0, those in
    /// `since` moved after it.
    fn resume(&mut self, due: &[bool], since: impl Iterator<Item = usize>) {
        self.now = 1;
        for (v, _) in due.iter().enumerate().filter(|(_, &d)| !d) {
            self.tried_at[v] = Some(0);
        }
        for v in since {
            self.moved_at[v] = 1;
        }
    }

    /// Records a move of v.
    fn moved(&mut self, v: usize) {
        self.now += 1;
        self.moved_at[v] = self.now;
        self.moved[v] = true;
    }
}

/// The deformation gradient of triangle t at every step, the identity first (and at every step for a flat
/// triangle).
fn gradients(tm: &TriMesh, steps: &[Vec<P2>], t: usize) -> Vec<[[f64; 2]; 2]> {
    let mut f = Vec::new();
    f.push([[1.0, 0.0], [0.0, 1.0]]);
    if mat2::det(&edge_matrix(tm, &tm.verts, t)) == 0.0 {
        f.extend(steps.iter().map(|_| [[1.0, 0.0], [0.0, 1.0]]));
    } else {
        let inv = inverse_edges(tm, &tm.verts, t);
        f.extend(
            steps
                .iter()
                .map(|s| mat2::mul(&edge_matrix(tm, s, t), &inv)),
        );
    }
    f
}

/// The first trial displacement of v (in the initial geometry) under which its quads improve on their worst at
/// every step; `fresh` then holds their new figures.
fn best_move(
    around: &Around,
    g: &Geometry,
    f: &[[[f64; 2]; 2]],
    v: usize,
    fresh: &mut Fresh,
) -> Option<P2> {
    let old = g.x[0][v];
    let before = around
        .incident(v)
        .iter()
        .map(|&(k, _)| g.qmin[k as usize])
        .fold(f64::INFINITY, f64::min);
    let target = parallelogram_target(around, g, v);
    trials(around, g, v, geom::sub(target, old), before)
        .into_iter()
        .find(|&d| above(around, g, f, v, d, before + MIN_GAIN, fresh))
}

/// The parallelogram-rule average of v's quads in the initial geometry.
fn parallelogram_target(around: &Around, g: &Geometry, v: usize) -> P2 {
    let x = &g.x;
    let mut target = [0.0, 0.0];
    for &(k, i) in around.incident(v) {
        let quad = around.quads[k as usize];
        let i = i as usize;
        let (a, b, c) = (
            x[0][quad[(i + 1) % 4] as usize],
            x[0][quad[(i + 2) % 4] as usize],
            x[0][quad[(i + 3) % 4] as usize],
        );
        target = geom::add(target, geom::sub(geom::add(a, c), b));
    }
    geom::scale(target, 1.0 / around.incident(v).len() as f64)
}

/// The displacements v tries, in order, towards the parallelogram average (`to_target` away) and, when its quads'
/// worst `before` is below `BAD_QUAD`, in eight directions.
fn trials(around: &Around, g: &Geometry, v: usize, to_target: P2, before: f64) -> Vec<P2> {
    // the parallelogram average, then shorter steps towards it; for a vertex of a bad quad also steps in
    // eight directions, a fraction of its shortest edge long (untangles a corner the extraction left
    // folded, as beside a tiny step)
    let mut trials: Vec<P2> = [1.0, 0.5, 0.25]
        .iter()
        .map(|&s| geom::scale(to_target, s))
        .collect();
    if before < BAD_QUAD {
        let rmin = shortest_edge(around, g, v);
        for r in [0.5, 0.25, 0.1] {
            trials.extend(compass(r * rmin));
        }
    }
    trials
}

/// Are all quads of v, v displaced by f[k]·d at step k, above `bar` at every step, none with its edge ratio
/// raised above `MAX_EDGE_RATIO`? On success `fresh` holds each incident quad's new worst over the steps and the
/// new lengths of its two edges at v, per step. (A NaN figure is skipped, as f64::min skips it.)
fn above(
    around: &Around,
    g: &Geometry,
    f: &[[[f64; 2]; 2]],
    v: usize,
    d: P2,
    bar: f64,
    fresh: &mut Fresh,
) -> bool {
    use crate::quality::{quad_edges, quad_min_sj_of};
    let (x, len, qarg, ns) = (&g.x, &g.len, &g.qarg, g.ns);
    let (out, out_len) = (&mut fresh.worst, &mut fresh.len);
    let incident = around.incident(v);
    let m = incident.len();
    let sj_at = |k: usize, qk: u32, i: u8, pv: P2| -> ([P2; 4], [f64; 4]) {
        let xk = &x[k];
        let quad = around.quads[qk as usize];
        let i = i as usize;
        let (ip, io) = ((i + 3) % 4, (i + 2) % 4);
        let mut p = [pv; 4];
        p[(i + 1) % 4] = xk[quad[(i + 1) % 4] as usize];
        p[io] = xk[quad[io] as usize];
        p[ip] = xk[quad[ip] as usize];
        let e = quad_edges(p);
        let base = (qk as usize * ns + k) * 4;
        let mut l = [len[base], len[base + 1], len[base + 2], len[base + 3]];
        l[i] = geom::norm(e[i]);
        l[ip] = geom::norm(e[ip]);
        (e, l)
    };
    // first each quad at its current worst step, where a trial that fails mostly fails
    for &(qk, i) in incident {
        let k = qarg[qk as usize] as usize;
        let (e, l) = sj_at(k, qk, i, geom::add(x[k][v], mat2::vec(&f[k], d)));
        if quad_min_sj_of(&e, &l) <= bar {
            return false;
        }
    }
    out.clear();
    out.resize(m, (f64::INFINITY, 0));
    out_len.resize(m * ns, [0.0; 2]);
    for k in 0..ns {
        let xk = &x[k];
        let pv = geom::add(xk[v], mat2::vec(&f[k], d));
        for (j, &(qk, i)) in incident.iter().enumerate() {
            let (e, l) = sj_at(k, qk, i, pv);
            let s = quad_min_sj_of(&e, &l);
            if s <= bar {
                return false;
            }
            let base = (qk as usize * ns + k) * 4;
            if raises_edge_ratio(&len[base..base + 4], &l) {
                return false;
            }
            if s < out[j].0 {
                out[j] = (s, k as u32);
            }
            let (i, ip) = (i as usize, (i as usize + 3) % 4);
            out_len[j * ns + k] = [l[i], l[ip]];
        }
    }
    true
}

/// Does a quad whose edges go from `old` to `new` lengths end above `MAX_EDGE_RATIO` and above its ratio before?
fn raises_edge_ratio(old: &[f64], new: &[f64; 4]) -> bool {
    let ratio = |l: &[f64]| {
        let (lo, hi) = l.iter().fold((f64::INFINITY, 0.0_f64), |(lo, hi), &x| {
            (lo.min(x), hi.max(x))
        });
        hi / lo
    };
    let after = ratio(new);
    after > MAX_EDGE_RATIO && after > ratio(old)
}

/// Gives the moved vertices their new positions with a new (triangle, barycentric) origin; a vertex that has none
/// (outside the triangulation) stays where it was.
fn relocate(
    verts: &mut [P2],
    origin: &mut [(u32, [f64; 3])],
    tm: &TriMesh,
    x0: &[P2],
    moved: &[bool],
) {
    let n = moved.len();
    let idx: Vec<usize> = (0..n).filter(|&v| moved[v]).collect();
    if !idx.is_empty() {
        let pts: Vec<P2> = idx.iter().map(|&v| x0[v]).collect();
        let loc = locate(tm, &pts);
        for (&v, &(t, b)) in idx.iter().zip(&loc) {
            if b.iter().all(|&y| y >= -1e-9) {
                origin[v] = (t, b);
                verts[v] = x0[v];
            }
        }
    }
}

/// Worst scaled Jacobian below which a vertex the parallelogram average cannot improve tries directional steps.
const BAD_QUAD: f64 = 0.2;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::quadcover::post::boundary_fit::{fit_boundary, slide_for_quality, test_support};
    use crate::quality::quad_min_sj;

    /// slotted_plate (boundary weight 50, soft integers) after the fit, the smoothing and the quality slides: the
    /// averaging has stopped, and the polish still raises the worst quad (through the pipeline 0.722 → 0.865)
    /// with every fixed vertex in place and every moved one exactly on its origin.
    #[test]
    fn polish_raises_the_worst_quad_where_the_averaging_stopped() {
        let (tm, mut q) = test_support::extracted("slotted_plate", 50.0, true);
        fit_boundary(&mut q, &tm, &[]);
        smooth(&mut q, &tm, &[], 20);
        slide_for_quality(&mut q, &tm, &[]);
        // the averaging to its end, not only the pipeline's 20 passes
        let rounds = (0..50)
            .take_while(|_| smooth(&mut q, &tm, &[], 20).moves > 0)
            .count();
        assert!(rounds < 50, "the averaging has stopped");
        let worst = |q: &crate::mesh::quadmesh::QuadMesh| {
            q.quads
                .iter()
                .map(|quad| quad_min_sj(quad.map(|i| q.verts[i as usize])))
                .fold(f64::INFINITY, f64::min)
        };
        let (before, fixed, kept) = (worst(&q), fixed_vertices(&q), q.verts.clone());
        let moves = smooth_and_polish(&mut q, &tm, &[], 0, None).polish_moves;
        let after = worst(&q);
        assert!(
            after > before + 0.05,
            "worst quad {before:.3} -> {after:.3} after {moves} moves"
        );
        for (v, &f) in fixed.iter().enumerate() {
            if f {
                assert_eq!(q.verts[v], kept[v], "fixed vertex {v} moved");
            }
        }
        test_support::assert_on_origins(&q, &tm);
    }

    /// slotted_plate after the fit, 20 passes of averaging (which stop short of the end) and the quality slides:
    /// the averaging resumed where it stopped moves the same vertices to the same bits as one that tries every
    /// vertex again, and so does the polish after it.
    #[test]
    fn a_resumed_averaging_decides_as_a_fresh_one() {
        let (tm, mut q) = test_support::extracted("slotted_plate", 50.0, true);
        fit_boundary(&mut q, &tm, &[]);
        let first = smooth(&mut q, &tm, &[], 20);
        assert!(
            first.resume.due.iter().any(|&d| d),
            "20 passes leave vertices to try"
        );
        let slid = slide_for_quality(&mut q, &tm, &[]);
        assert!(slid > 0, "slotted_plate has quality slides");
        let mut fresh = q.clone();
        let resumed = smooth_and_polish(&mut q, &tm, &[], 20, Some(&first.resume));
        let again = smooth_and_polish(&mut fresh, &tm, &[], 20, None);
        assert!(resumed.moves > 0);
        assert_eq!(resumed.moves, again.moves);
        assert_eq!(resumed.polish_moves, again.polish_moves);
        assert_eq!(q.verts, fresh.verts);
        assert_eq!(q.origin, fresh.origin);
    }
}
