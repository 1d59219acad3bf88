//! The first half of the quadcover pipeline: prepared triangulation → cross field → topology (period jumps,
//! low-angle corners, dipoles) → seamless map (docs/design.md §3–§5).

pub mod constraints;
pub mod integrate;
pub mod untangle;

use crate::budget::Budget;
use crate::mesh::trimesh::TriMesh;
use crate::multi::Steps;
use crate::problem::{Problem, Result};
use crate::quadcover::field::corner_angle;
use crate::quadcover::field::cross::cross_field;
use crate::quadcover::field::prep::try_prepare;
use crate::quadcover::field::topology::{rng, Topology};
use crate::quadcover::seamless::untangle::untangle;
use crate::request::diagnostics::{
    BoundaryCount, Dipole, FieldDiagnostics, SeamlessDiagnostics, Singularity, SnappedSingularity,
};
pub use integrate::SeamlessParams;
use integrate::{flipped, integrate, layout, Integration, Integrator, Layout};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::time::Instant;

#[derive(Debug, Clone, Serialize, PartialEq, Default)]
pub struct StageTimings {
    pub field_ms: f64,
    pub topology_ms: f64,
    pub integration_ms: f64,
}

/// What the first half of the pipeline hands to quantization and extraction.
#[derive(Debug, Clone)]
pub struct SeamlessOutcome {
    /// The prepared triangulation every per-triangle, per-corner and per-halfedge array below refers to.
    pub mesh: TriMesh,
    /// Topology: θ per triangle (uncombed, consistent with p), p per halfedge (authoritative), fans.
    pub topology: Topology,
    /// Combing, cut graph, rotations per halfedge, corner variables, seam relations and pin.
    pub layout: Layout,
    /// The variables x (layout.corner_var indexes them).
    pub x: Vec<f64>,
    /// (u, v) per triangle corner 3t + i, in quad units (1 = one quad edge).
    pub uv: Vec<[f64; 2]>,
    /// Per halfedge h (of t facing t'): T with U_t' = R^rot[h] U_t + T (≈ 0 off the cut graph).
    pub translation: Vec<[f64; 2]>,
    /// Final per-triangle weights of the integration energy.
    pub weights: Vec<f64>,
    /// Per variable x, its place in the integration's fill-reducing elimination order (`Integrator::var_rank`):
    /// quantization's systems, the same graph with variables merged or fixed, are ordered by it.
    pub var_rank: Vec<u32>,
    pub field: FieldDiagnostics,
    pub seamless: SeamlessDiagnostics,
    pub timings: StageTimings,
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

fn check_ph(tm: &TriMesh, topo: &Topology, when: &str) -> Result<()> {
    let ok = topo.poincare_hopf(tm);
    debug_assert!(ok, "Poincaré–Hopf fails {when}");
    if ok {
        Ok(())
    } else {
        Err(Problem::internal(format!("Poincaré–Hopf fails {when}")))
    }
}

/// One integration attempt on a topology: layout, reweighted solve.
fn attempt(
    tm: &TriMesh,
    topo: &Topology,
    boundary_weight: f64,
    budget: &Budget,
) -> Result<(Layout, Integrator, Integration)> {
    let mut lay = layout(tm, topo)?;
    lay.boundary_weight = boundary_weight;
    let mut integ = Integrator::new(tm, &lay, &[])?;
    let res = integrate(tm, &lay, &mut integ, integrate::MAX_REWEIGHT, budget)?;
    Ok((lay, integ, res))
}

pub const MAX_DIPOLES: usize = 3;

/// The backstop: foldover-free optimisation near the flips (16 vertex rings, then everywhere). Returns how many
/// flips it removed.
fn untangle_flips(
    tm: &TriMesh,
    lay: &Layout,
    integ: &Integrator,
    best: &mut Integration,
    budget: &Budget,
) -> Result<usize> {
    let before = best.flipped;
    for rings in [Some(16), None] {
        if best.flipped == 0 {
            break;
        }
        let u = untangle(tm, lay, integ.red(), &best.x, rings, budget)?;
        if u.flipped < best.flipped {
            best.uv = integrate::corner_uv(lay, &u.x);
            best.x = u.x;
            best.flipped = u.flipped;
        }
    }
    Ok(before - best.flipped)
}

/// The integration with its retries.
pub struct Integrated {
    pub topo: Topology,
    pub layout: Layout,
    pub integrator: Integrator,
    pub best: Integration,
    pub dipoles: Vec<Dipole>,
    /// Flips removed by the foldover-free optimiser.
    pub untangled: usize,
}

/// Reweighted integration; while flips remain, up to `MAX_DIPOLES` seeded dipoles near them (each followed by
/// re-smoothing θ and a new integration, kept only if it has fewer flips); then the foldover-free backstop.
pub fn integrate_with_retries(
    mesh: &TriMesh,
    topo: Topology,
    boundary_weight: f64,
    rng: &mut ChaCha8Rng,
    budget: &Budget,
) -> Result<Integrated> {
    let (layout, integrator, best) = attempt(mesh, &topo, boundary_weight, budget)?;
    let mut r = Integrated {
        topo,
        layout,
        integrator,
        best,
        dipoles: Vec::new(),
        untangled: 0,
    };
    for _ in 0..MAX_DIPOLES {
        if r.best.flipped == 0 {
            break;
        }
        let fl = flipped(&r.best.uv);
        let mut t2 = r.topo.clone();
        let Some((a, b)) = t2.insert_dipole(mesh, &fl, rng) else {
            break;
        };
        t2.resmooth(mesh, budget)?;
        check_ph(mesh, &t2, "after a dipole")?;
        let (l2, i2, b2) = attempt(mesh, &t2, boundary_weight, budget)?;
        if b2.flipped < r.best.flipped {
            r.topo = t2;
            r.layout = l2;
            r.integrator = i2;
            r.best = b2;
            r.dipoles.push(Dipole {
                from: mesh.verts[a as usize],
                to: mesh.verts[b as usize],
            });
        }
    }
    r.untangled = untangle_flips(mesh, &r.layout, &r.integrator, &mut r.best, budget)?;
    Ok(r)
}

/// The local quad size (`input::sizing`) as the integration target: ∇u ≈ (h/L_t)·M_t a_t/h, i.e. the target model
/// M_t (identity in single geometry) scaled by h/L_t.
fn apply_size_field(mesh: &TriMesh, topo: &mut Topology) {
    if mesh.size.len() != mesh.verts.len() {
        return;
    }
    let nt = mesh.n_tris();
    let base = topo
        .target
        .take()
        .unwrap_or_else(|| vec![[[1.0, 0.0], [0.0, 1.0]]; nt]);
    topo.target = Some(
        (0..nt)
            .map(|t| {
                let f = mesh.h / mesh.tri_size(t);
                base[t].map(|row| row.map(|x| x * f))
            })
            .collect(),
    );
}

/// The topology edits a field report counts.
#[derive(Debug, Clone)]
struct Edits {
    corners_fixed: usize,
    corners_fixed_to_valence5: usize,
    steps_count_edits: usize,
    snaps: crate::quadcover::field::snap::Snapped,
}

/// The field's figures: singularities, boundary counts, the edits made (internal coordinates).
fn field_report(
    mesh: &TriMesh,
    topo: &Topology,
    edits: &Edits,
    dipoles: Vec<Dipole>,
) -> FieldDiagnostics {
    let singularities = topo
        .singularities(mesh)
        .into_iter()
        .map(|(v, d)| Singularity {
            position: mesh.verts[v as usize],
            valence: d,
        })
        .collect();
    let boundary_counts = mesh
        .corners
        .iter()
        .map(|&c| BoundaryCount {
            position: mesh.verts[c as usize],
            angle_deg: topo
                .fans
                .sectors(mesh, c)
                .iter()
                .flatten()
                .map(|&h| corner_angle(mesh, h))
                .sum::<f64>()
                .to_degrees(),
            quads: topo.count(mesh, c),
        })
        .collect();
    FieldDiagnostics {
        singularities,
        boundary_counts,
        corners_fixed: edits.corners_fixed,
        corners_fixed_to_valence5: edits.corners_fixed_to_valence5,
        dipoles,
        poincare_hopf: topo.poincare_hopf(mesh),
        steps_count_edits: edits.steps_count_edits,
        pushed: edits.snaps.pushed.len(),
        snapped: edits
            .snaps
            .snaps
            .iter()
            .map(|s| SnappedSingularity {
                position: mesh.verts[s.boundary as usize],
                quads: s.count,
                valence: s.valence,
            })
            .collect(),
    }
}

/// The cross field and its topology on the prepared triangulation (§3–§5: field, period jumps, corner fixes,
/// snaps, multi-geometry counts, size field): what every seamless map of one triangulation shares, whatever its
/// boundary weight or seed, so that the driver's variants of one triangulation compute it once.
#[derive(Debug, Clone)]
pub struct FieldStage {
    /// The prepared triangulation (`field::prep`) the topology refers to.
    pub mesh: TriMesh,
    pub topology: Topology,
    edits: Edits,
    pub field_ms: f64,
    pub topology_ms: f64,
}

/// Prepared mesh → cross field → topology. With `steps` (multi-geometry, `steps` per vertex of `tm`), the boundary
/// counts come from the steps' angles and the integration targets the steps' models.
pub fn field_stage(tm: &TriMesh, steps: Option<Steps<'_>>, budget: &Budget) -> Result<FieldStage> {
    let t0 = Instant::now();
    budget.check(crate::budget::Stage::Field)?;
    let mut mesh = try_prepare(tm.clone())?;
    let cf = cross_field(&mesh, budget)?;
    let field_ms = ms(t0);

    let t1 = Instant::now();
    let mut topo = Topology::new(&mesh, &cf);
    check_ph(&mesh, &topo, "after the cross field")?;
    let mut edited = topo.split_high_index(&mesh)? > 0;
    edited |= topo.straighten_steps(&mesh) > 0;
    let fixes = topo.fix_low_corners(&mesh, budget)?;
    edited |= !fixes.is_empty();
    let snaps = crate::quadcover::field::snap::snap_singularities(
        &mut mesh,
        &mut topo,
        &fixes.iter().map(|f| f.end).collect::<Vec<_>>(),
        budget,
    )?;
    edited |= !snaps.snaps.is_empty() || !snaps.pushed.is_empty();
    let steps_count_edits = match steps {
        Some(st) => {
            let n =
                crate::multi::counts::count_edits(tm, st.positions, &mut mesh, &mut topo, budget)?;
            crate::multi::models::set_target(st.model, tm, st.positions, &mesh, &mut topo, budget)?;
            n
        }
        None => 0,
    };
    edited |= steps_count_edits > 0;
    apply_size_field(&mesh, &mut topo);
    let mesh = mesh;
    if edited {
        topo.resmooth(&mesh, budget)?;
    }
    check_ph(&mesh, &topo, "after the corner fixes")?;
    let topology_ms = ms(t1);
    let edits = Edits {
        corners_fixed: fixes.len(),
        corners_fixed_to_valence5: fixes.iter().filter(|f| f.to_valence5).count(),
        steps_count_edits,
        snaps,
    };
    Ok(FieldStage {
        mesh,
        topology: topo,
        edits,
        field_ms,
        topology_ms,
    })
}

/// Prepared mesh → cross field → topology → seamless map (`field_stage`, then `integrate_stage`).
pub fn seamless_stage(
    tm: &TriMesh,
    steps: Option<Steps<'_>>,
    params: SeamlessParams,
    budget: &Budget,
) -> Result<SeamlessOutcome> {
    integrate_stage(&field_stage(tm, steps, budget)?, params, budget)
}

/// A field stage's topology → seamless map with `params`, with diagnostics and timings (the field stage's own
/// times among them).
pub fn integrate_stage(
    fs: &FieldStage,
    params: SeamlessParams,
    budget: &Budget,
) -> Result<SeamlessOutcome> {
    let (mesh, topo) = (fs.mesh.clone(), fs.topology.clone());
    let t2 = Instant::now();
    let Integrated {
        topo,
        layout: lay,
        integrator: integ,
        best,
        dipoles,
        untangled,
    } = integrate_with_retries(
        &mesh,
        topo,
        params.boundary_weight,
        &mut rng(params.seed),
        budget,
    )?;
    let integration_ms = ms(t2);

    let uv = best.uv.clone();
    let max_seam_error = integrate::max_seam_error(&mesh, &lay, &uv);
    let translation = integrate::translations(&mesh, &lay, &uv);
    let field = field_report(&mesh, &topo, &fs.edits, dipoles);
    let seamless = SeamlessDiagnostics {
        flipped: best.flipped,
        iterations: best.iterations,
        max_seam_error,
        untangled,
        cut_edges: lay.cut.iter().filter(|&&c| c).count() / 2,
        variables: lay.n_vars,
        free_variables: integ.red().n_y,
        redundant_relations: integ.red().redundant,
    };
    let var_rank = integ.var_rank();
    Ok(SeamlessOutcome {
        mesh,
        topology: topo,
        layout: lay,
        x: best.x,
        uv,
        translation,
        weights: best.weights,
        var_rank,
        field,
        seamless,
        timings: StageTimings {
            field_ms: fs.field_ms,
            topology_ms: fs.topology_ms,
            integration_ms,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    #[allow(unused_imports)]
    use crate::bench::seamless::{bench_seamless, load_shape};
    use crate::quadcover::field::prep::prepare;

    fn topo_of(name: &str) -> (TriMesh, Topology) {
        let tm = prepare(
            load_shape(
                &crate::quadcover::field::topology::tests::shapes_dir()
                    .join(format!("{name}.json")),
            )
            .expect("load")
            .1,
        );
        let cf = cross_field(&tm, &Budget::unlimited()).expect("field");
        let mut topo = Topology::new(&tm, &cf);
        topo.fix_low_corners(&tm, &Budget::unlimited())
            .expect("fix");
        topo.resmooth(&tm, &Budget::unlimited()).expect("re");
        (tm, topo)
    }

    fn all_shapes() -> Vec<std::path::PathBuf> {
        let mut v: Vec<_> =
            std::fs::read_dir(crate::quadcover::field::topology::tests::shapes_dir())
                .expect("shapes")
                .filter_map(|e| e.ok())
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|x| x == "json"))
                .collect();
        v.sort();
        v
    }

    /// The acceptance: on every shape Poincaré–Hopf holds, every corner (and every boundary vertex) has
    /// n ≥ 1, no triangle is flipped, at most 3 dipoles, seams exact to 1e-9.
    #[test]
    fn every_shape_integrates() {
        let t = Instant::now();
        let shapes = all_shapes();
        assert_eq!(shapes.len(), 30);
        for p in shapes {
            let name = p
                .file_stem()
                .map(|s| s.to_string_lossy().to_string())
                .unwrap_or_default();
            let tm = load_shape(&p).expect("load").1;
            let o = seamless_stage(&tm, None, SeamlessParams::default(), &Budget::unlimited())
                .unwrap_or_else(|e| panic!("{name}: {e}"));
            assert!(o.field.poincare_hopf, "{name}: Poincaré–Hopf");
            for c in &o.field.boundary_counts {
                assert!(
                    c.quads >= 1,
                    "{name}: corner at {:?} ({:.1}°) has {} quads",
                    c.position,
                    c.angle_deg,
                    c.quads
                );
            }
            for v in 0..o.mesh.n_verts() as u32 {
                if o.topology.fans.boundary[v as usize] {
                    assert!(
                        o.topology.count(&o.mesh, v) >= 1,
                        "{name}: boundary vertex {v}"
                    );
                }
            }
            assert_eq!(o.seamless.flipped, 0, "{name}: flipped");
            assert!(o.field.dipoles.len() <= MAX_DIPOLES, "{name}: dipoles");
            assert!(
                o.seamless.max_seam_error < 1e-9,
                "{name}: seam error {:e}",
                o.seamless.max_seam_error
            );
            assert_eq!(o.uv.len(), 3 * o.mesh.n_tris());
            assert!(o
                .mesh
                .tris
                .iter()
                .enumerate()
                .all(|(t, _)| integrate::uv_det(&o.uv, t) > 0.0));
            assert!(o.field.poincare_hopf);
            assert_eq!(o.seamless.flipped, 0);
        }
        eprintln!("every_shape_integrates: {:.1} s", t.elapsed().as_secs_f64());
    }

    #[test]
    fn annulus_hole_cut_carries_a_translation() {
        let p = crate::quadcover::field::topology::tests::shapes_dir().join("annulus.json");
        let tm = load_shape(&p).expect("load").1;
        let o = seamless_stage(&tm, None, SeamlessParams::default(), &Budget::unlimited())
            .expect("stage");
        assert!(o.field.singularities.is_empty());
        // Σp = ±4 around the hole: over the fans of the hole's vertices
        let topo = &o.topology;
        let s: i32 = o.mesh.loops[1]
            .iter()
            .map(|&v| {
                let f = topo.fans.fan(&o.mesh, v);
                f[..f.len() - 1]
                    .iter()
                    .map(|&h| topo.p[TriMesh::prev(h) as usize])
                    .sum::<i32>()
            })
            .sum();
        assert_eq!(s.abs(), 4);
        // the cut joins the hole to the outer boundary, with identity rotation and a translation of many quads
        let cut: Vec<u32> = (0..o.mesh.opp.len() as u32)
            .filter(|&h| o.layout.cut[h as usize])
            .collect();
        assert!(!cut.is_empty());
        for &h in &cut {
            assert_eq!(o.layout.rot[h as usize].rem_euclid(4), 0);
            let t = o.translation[h as usize];
            assert!(t[0].abs().max(t[1].abs()) > 10.0, "translation {t:?}");
        }
        assert!(o.seamless.max_seam_error < 1e-9);
    }

    #[test]
    fn non_integrable_field_gets_a_dipole() {
        // a square whose cross field is twisted on purpose by a rotation bump (6 rad, radius 3h) that p does not
        // record: its curl is far from integrable and reweighting leaves hundreds of flips; the retry (a dipole
        // near the flips, θ re-smoothed with p fixed, a new integration) integrates
        let tm = crate::quadcover::field::topology::tests::mesh(
            &[[0., 0.], [20., 0.], [20., 20.], [0., 20.]],
            &[],
            1.0,
        );
        let cf = cross_field(&tm, &Budget::unlimited()).expect("field");
        let mut topo = Topology::new(&tm, &cf);
        let r = 3.0 * tm.h;
        for t in 0..tm.n_tris() {
            if !topo.held[t] {
                let c = tm.centroid(t);
                topo.theta[t] += 6.0 * (-(c[0] * c[0] + c[1] * c[1]) / (r * r)).exp();
            }
        }
        assert!(topo.poincare_hopf(&tm));
        let (_, _, plain) = attempt(&tm, &topo, 1.0, &Budget::unlimited()).expect("attempt");
        assert!(plain.flipped > 0, "the field should not integrate");
        let res = integrate_with_retries(&tm, topo, 1.0, &mut rng(7), &Budget::unlimited())
            .expect("retries");
        assert!(!res.dipoles.is_empty(), "no dipole");
        assert_eq!(res.best.flipped, 0);
        assert!(integrate::max_seam_error(&tm, &res.layout, &res.best.uv) < 1e-9);
        assert!(res.topo.poincare_hopf(&tm));
    }

    /// A system with about 1 % of the variables held, as quantization holds its integers, ordered by the
    /// integration's order (`Integrator::ranked`) solves to the same map as with its own AMD analysis, with a factor
    /// at most 10 % larger (4 % here).
    #[test]
    fn a_system_ordered_by_the_integrations_rank_keeps_its_solution_and_fill() {
        let (tm, topo) = topo_of("plate_holes");
        let lay = layout(&tm, &topo).expect("layout");
        let w = vec![1.0; tm.n_tris()];
        let mut base = Integrator::new(&tm, &lay, &[]).expect("base");
        let x = base.solve(&w).expect("solve");
        let rank = base.var_rank();
        // every 97th variable held at its rounded value
        let held: Vec<super::constraints::Relation> = (0..lay.n_vars)
            .step_by(97)
            .map(|j| super::constraints::Relation::new(vec![(j as u32, 1.0)], x[j].round()))
            .collect();
        let mut own = Integrator::new(&tm, &lay, &held).expect("own order");
        let mut ranked = Integrator::ranked(&tm, &lay, &held, Some(&rank)).expect("ranked");
        let (xa, xb) = (own.solve(&w).expect("a"), ranked.solve(&w).expect("b"));
        let scale = xa.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        let diff = xa
            .iter()
            .zip(&xb)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(
            diff <= 1e-9 * scale,
            "solutions differ by {diff:e} (scale {scale})"
        );
        let (fa, fb) = (own.factor_entries(), ranked.factor_entries());
        assert!(
            fb as f64 <= 1.1 * fa as f64,
            "factor entries {fb} in the integration's order against {fa} in its own"
        );
    }

    #[test]
    fn untangler_removes_flips_of_an_unweighted_solve() {
        // the 30° star without reweighting: hundreds of flips at the valleys
        let (tm, topo) = topo_of("star8_tip30");
        let lay = layout(&tm, &topo).expect("layout");
        let mut integ = Integrator::new(&tm, &lay, &[]).expect("integ");
        let x = integ.solve(&vec![1.0; tm.n_tris()]).expect("solve");
        let uv = integrate::corner_uv(&lay, &x);
        let n0 = flipped(&uv).len();
        assert!(n0 > 50, "{n0} flips");
        let mut best = Integration {
            x,
            uv,
            weights: vec![1.0; tm.n_tris()],
            flipped: n0,
            iterations: 1,
        };
        let removed =
            untangle_flips(&tm, &lay, &integ, &mut best, &Budget::unlimited()).expect("untangle");
        assert_eq!(best.flipped, 0, "{} flips left of {n0}", best.flipped);
        assert_eq!(removed, n0);
        assert!(integrate::max_seam_error(&tm, &lay, &best.uv) < 1e-9);
    }

    #[test]
    fn penalties_added_on_top_of_a_factorisation_give_the_refactorised_map() {
        // the greedy rounding's Woodbury update against the penalised refactorisation it replaces
        let (tm, topo) = topo_of("l_shape");
        let lay = layout(&tm, &topo).expect("layout");
        // single-variable forms of a few vertices far from the pinned one, each at an offset target
        let vars: Vec<u32> = (0..tm.n_verts())
            .step_by(tm.n_verts() / 5)
            .skip(1)
            .map(|v| {
                let c = (0..tm.opp.len())
                    .find(|&c| tm.from(c as u32) as usize == v)
                    .expect("corner");
                lay.corner_var[c][v % 2]
            })
            .collect();
        let forms: Vec<Vec<(u32, f64)>> = vars.iter().map(|&v| vec![(v, 1.0)]).collect();
        let mut pint = integrate::PenalizedIntegrator::new(&tm, &lay, &forms, None).expect("pint");
        let w = vec![1.0; tm.n_tris()];
        let n = forms.len();
        let target: Vec<f64> = (0..n).map(|k| k as f64 - 1.5).collect();
        let pen = 1e7;
        let all = vec![pen; n];
        let x_all = pint.solve(&w, &all, &target).expect("all");
        let mut first = vec![0.0; n];
        first[0] = pen;
        pint.solve(&w, &first, &target).expect("first");
        let held: Vec<(usize, f64)> = (1..n).map(|k| (k, target[k])).collect();
        let x_top = pint
            .solve_held(&held, pen)
            .expect("held")
            .expect("a factorisation to build on");
        let scale = x_all.iter().fold(1.0_f64, |m, v| m.max(v.abs()));
        let diff = x_all
            .iter()
            .zip(&x_top)
            .fold(0.0_f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(diff < 1e-8 * scale, "max difference {diff} (scale {scale})");
        for (k, &v) in vars.iter().enumerate() {
            assert!((x_top[v as usize] - target[k]).abs() < 1e-4, "form {k} off");
        }
    }

    #[test]
    #[ignore]
    fn bench_print() {
        let dir = crate::quadcover::field::topology::tests::shapes_dir();
        eprintln!("{}", bench_seamless(&dir));
    }
}

/// Debug pictures: `QC_SHAPE=star8_tip30 cargo test --lib dump_svgs -- --ignored` writes /tmp/qc_<shape>_*.svg.
#[cfg(test)]
#[allow(dead_code)]
pub(crate) mod svg_debug {
    use super::*;
    #[allow(unused_imports)]
    use crate::bench::seamless::{bench_seamless, load_shape};
    use std::fmt::Write;

    #[test]
    #[ignore]
    fn dump_svgs() {
        let name = std::env::var("QC_SHAPE").unwrap_or_else(|_| "star8_tip30".into());
        let tm = load_shape(
            &crate::quadcover::field::topology::tests::shapes_dir().join(format!("{name}.json")),
        )
        .expect("load")
        .1;
        let o = seamless_stage(&tm, None, SeamlessParams::default(), &Budget::unlimited())
            .expect("stage");
        field_svg(
            &o.mesh,
            &o.topology,
            Some(&o.layout),
            &flipped(&o.uv),
            &format!("/tmp/qc_{name}_field.svg"),
        );
        uv_svg(&o.mesh, &o.uv, &format!("/tmp/qc_{name}_uv.svg"));
    }

    /// Mesh-space picture: boundary, crosses every few triangles, singularities, flipped triangles, cut graph.
    pub fn field_svg(
        tm: &TriMesh,
        topo: &Topology,
        lay: Option<&Layout>,
        flips: &[usize],
        path: &str,
    ) {
        let (lo, hi) = crate::mesh::geom::bbox(tm.verts.iter().copied());
        let s = 1000.0 / (hi[0] - lo[0]).max(hi[1] - lo[1]);
        let tx = |p: [f64; 2]| ((p[0] - lo[0]) * s + 10.0, (hi[1] - p[1]) * s + 10.0);
        let mut o = String::new();
        let _ = writeln!(o, "<svg xmlns='http://www.w3.org/2000/svg' width='1020' height='1020'><rect width='100%' height='100%' fill='white'/>");
        for h in 0..tm.opp.len() as u32 {
            if tm.constrained[h as usize] {
                let (a, b) = (
                    tx(tm.verts[tm.from(h) as usize]),
                    tx(tm.verts[tm.to(h) as usize]),
                );
                let _ = writeln!(o, "<line x1='{:.1}' y1='{:.1}' x2='{:.1}' y2='{:.1}' stroke='black' stroke-width='1.5'/>", a.0, a.1, b.0, b.1);
            }
            if let Some(l) = lay {
                if l.cut[h as usize] && h < tm.opp[h as usize] {
                    let (a, b) = (
                        tx(tm.verts[tm.from(h) as usize]),
                        tx(tm.verts[tm.to(h) as usize]),
                    );
                    let _ = writeln!(o, "<line x1='{:.1}' y1='{:.1}' x2='{:.1}' y2='{:.1}' stroke='orange' stroke-width='1'/>", a.0, a.1, b.0, b.1);
                }
            }
        }
        let step = (tm.n_tris() / 3000).max(1);
        let r = 0.35 * tm.h;
        for t in (0..tm.n_tris()).step_by(step) {
            let c = tm.centroid(t);
            let th = topo.theta[t];
            for k in 0..2 {
                let a = th + k as f64 * std::f64::consts::FRAC_PI_2;
                let d = [r * a.cos(), r * a.sin()];
                let (p, q) = (
                    tx(crate::mesh::geom::sub(c, d)),
                    tx(crate::mesh::geom::add(c, d)),
                );
                let _ = writeln!(o, "<line x1='{:.1}' y1='{:.1}' x2='{:.1}' y2='{:.1}' stroke='#88a' stroke-width='0.5'/>", p.0, p.1, q.0, q.1);
            }
        }
        for &t in flips {
            let pts: Vec<String> = tm.tris[t]
                .iter()
                .map(|&v| {
                    let p = tx(tm.verts[v as usize]);
                    format!("{:.1},{:.1}", p.0, p.1)
                })
                .collect();
            let _ = writeln!(o, "<polygon points='{}' fill='red'/>", pts.join(" "));
        }
        for (v, d) in topo.singularities(tm) {
            let p = tx(tm.verts[v as usize]);
            let col = if d < 4 { "blue" } else { "green" };
            let _ = writeln!(
                o,
                "<circle cx='{:.1}' cy='{:.1}' r='4' fill='{col}'/>",
                p.0, p.1
            );
        }
        let _ = writeln!(o, "</svg>");
        let _ = std::fs::write(path, o);
    }

    /// uv picture: every triangle, flipped ones red.
    pub fn uv_svg(tm: &TriMesh, uv: &[[f64; 2]], path: &str) {
        let (lo, hi) = crate::mesh::geom::bbox(uv.iter().copied());
        let s = 1000.0 / (hi[0] - lo[0]).max(hi[1] - lo[1]);
        let tx = |p: [f64; 2]| ((p[0] - lo[0]) * s + 10.0, (hi[1] - p[1]) * s + 10.0);
        let mut o = String::new();
        let _ = writeln!(o, "<svg xmlns='http://www.w3.org/2000/svg' width='1020' height='1020'><rect width='100%' height='100%' fill='white'/>");
        for t in 0..tm.n_tris() {
            let pts: Vec<String> = (0..3)
                .map(|i| {
                    let p = tx(uv[3 * t + i]);
                    format!("{:.1},{:.1}", p.0, p.1)
                })
                .collect();
            let fl = integrate::uv_det(uv, t) <= 0.0;
            let _ = writeln!(
                o,
                "<polygon points='{}' fill='{}' stroke='#999' stroke-width='0.2'/>",
                pts.join(" "),
                if fl { "red" } else { "none" }
            );
        }
        let _ = writeln!(o, "</svg>");
        let _ = std::fs::write(path, o);
    }
}

#[cfg(test)]
mod profile {
    use super::*;
    #[allow(unused_imports)]
    use crate::bench::seamless::{bench_seamless, load_shape};
    use crate::quadcover::field::prep::prepare;

    #[test]
    #[ignore]
    fn profile_l_shape() {
        let name = std::env::var("QC_SHAPE").unwrap_or_else(|_| "l_shape".into());
        let tm = load_shape(
            &crate::quadcover::field::topology::tests::shapes_dir().join(format!("{name}.json")),
        )
        .expect("load")
        .1;
        for _ in 0..2 {
            let t = Instant::now();
            let m = prepare(tm.clone());
            let a = ms(t);
            let t = Instant::now();
            let cf = cross_field(&m, &Budget::unlimited()).expect("f");
            let b = ms(t);
            let t = Instant::now();
            let topo = Topology::new(&m, &cf);
            let ph = topo.poincare_hopf(&m);
            let c = ms(t);
            let t = Instant::now();
            let lay = layout(&m, &topo).expect("l");
            let d = ms(t);
            let t = Instant::now();
            let mut integ = Integrator::new(&m, &lay, &[]).expect("i");
            let e = ms(t);
            let t = Instant::now();
            let _x = integ.solve(&vec![1.0; m.n_tris()]).expect("s");
            let f = ms(t);
            eprintln!("prep {a:.1} field {b:.1} topo+ph {c:.1} ({ph}) layout {d:.1} integrator {e:.1} solve {f:.1}  n_y {}", integ.red().n_y);
        }
    }
}

#[cfg(test)]
mod feature_tests {
    use super::*;
    #[allow(unused_imports)]
    use crate::bench::seamless::{bench_seamless, load_shape};
    use crate::input::domain::validate_polygon;

    fn run(
        outer: &[[f64; 2]],
        holes: &[Vec<[f64; 2]>],
        feats: &[Vec<[f64; 2]>],
        h_user: f64,
    ) -> SeamlessOutcome {
        let d = validate_polygon(outer, holes, feats, 30.0).expect("valid");
        let h = h_user / d.transform.scale;
        let tm =
            crate::input::triangulate::triangulate_uniform(&d, h / 3.0, h, &Budget::unlimited())
                .expect("tri");
        seamless_stage(&tm, None, SeamlessParams::default(), &Budget::unlimited()).expect("stage")
    }

    fn check(o: &SeamlessOutcome) {
        assert!(o.field.poincare_hopf);
        assert_eq!(o.seamless.flipped, 0);
        assert!(
            o.seamless.max_seam_error < 1e-9,
            "{:e}",
            o.seamless.max_seam_error
        );
        for v in 0..o.mesh.n_verts() as u32 {
            for (_, n) in o.topology.sector_counts(&o.mesh, v) {
                assert!(
                    n >= 1 || o.topology.fans.closed(v),
                    "vertex {v} has a sector with {n} quads"
                );
            }
        }
    }

    #[test]
    fn square_with_hole_and_feature() {
        let outer = vec![[0., 0.], [10., 0.], [10., 10.], [0., 10.]];
        let holes = vec![vec![[4., 4.], [4., 6.], [6., 6.], [6., 4.]]];
        let feats = vec![vec![[1., 2.], [2.5, 5.], [1., 8.]]];
        check(&run(&outer, &holes, &feats, 0.5));
    }

    #[test]
    fn sharp_feature_kink_and_feature_to_boundary() {
        let outer = vec![[0., 0.], [20., 0.], [20., 10.], [0., 10.]];
        // a 20° V feature (kink at (10, 2)) and a feature from the boundary into the domain
        let a = 10f64.to_radians();
        let feats = vec![
            vec![
                [10.0 - 6.0 * a.sin(), 2.0 + 6.0 * a.cos()],
                [10., 2.],
                [10.0 + 6.0 * a.sin(), 2.0 + 6.0 * a.cos()],
            ],
            vec![[0., 5.], [4., 5.]],
        ];
        let o = run(&outer, &[], &feats, 0.8);
        check(&o);
        assert!(o.field.corners_fixed >= 1, "the 20° kink needs a fix");
    }
}
