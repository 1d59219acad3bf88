//! DXF input: a CAD drawing's section → the outer loop and holes of one region, flattened for a mesh size h.
//!
//! Stages, each pure: `read` parses the file with the `dxf` crate and turns the model-space entities into exact
//! curves (`curve::Shape`: segments, circular arcs, elliptic arcs, NURBS), one per line, arc or polyline segment;
//! `loops` joins their ends within `JOIN_TOL_REL` of the drawing's extent into closed loops, refuses free ends,
//! branches and loops that cross or touch (each located by its coordinates and entity handle), and nests the loops
//! into regions; one region is chosen (the only one, or the `region`-th largest; `layer` restricts the entities
//! first); its loops are flattened under the h the mesh will use (`options.target_edge_length`, or √(area /
//! `DEFAULT_QUADS`) of the region as for a polygon): chords at most h / 2 long, within 0.01 h of the curve
//! (`SAGITTA_REL`), turning at most `MAX_TURN_DEG` or half the corner angle. Every entity end stays a polyline
//! vertex, so the pipeline's corner rule sees the drawing's real turn where entities meet: a tangent join turns by
//! half a chord's angle, a sharp one by its angle.
//! Every layer holding entities of the chosen region's loops becomes a named boundary group of the polyline
//! segments flattened from them (`DxfSection::groups`, named by `request::groups::layer_group_names`).
//! Each loop's curved pieces are kept beside its polyline (`DxfSection::curves`, `input::curves`): the run of
//! vertices each curve was flattened into and the curve parameter at each, for placing order 2's boundary nodes on
//! the exact curve; adjacent arcs of one circle are one piece there.
//! Invariants of a `DxfSection`: loops closed, closing point not repeated, no two loops crossing at the fine
//! flattening (the mesher's polygon validation checks the final one), at most `Choice::max_points` points;
//! `curves.loops` parallel to outer then holes, each piece's vertices the curve's points at its parameters.

pub mod curve;
pub mod loops;
pub mod read;

#[cfg(test)]
mod tests;

use crate::input::curves::BoundaryCurves;
use crate::mesh::geom::{self, P2};
use crate::problem::{Problem, ProblemKind, Result};
use crate::request::groups::layer_group_names;
use crate::request::BoundaryGroup;
use curve::Tol;
use loops::{FineLoop, Gap, Region};
use read::{Piece, Read};

/// Ends closer than this fraction of the drawing's extent are joined: CAD files written with 6 to 16 digits keep
/// joined ends far closer, while a gap a user drew is far larger.
pub const JOIN_TOL_REL: f64 = 1e-6;
/// Adjacent arcs of a loop whose centres and radii agree within this fraction of the extent are one curve for
/// order 2 (`LoopCurves::merge_cocircular`). Far below the join tolerance: a merged piece places nodes on its first
/// arc's circle, which must be the later arcs' too up to rounding; arcs that differ more stay separate pieces,
/// which order 2 handles as well.
pub const COCIRCULAR_REL: f64 = 1e-10;
/// Sagitta of the fine flattening used to nest loops and find crossings, as a fraction of the extent.
const FINE_SAGITTA_REL: f64 = 1e-5;
/// Chords of the final flattening stay within this fraction of h of the curve.
pub const SAGITTA_REL: f64 = 0.01;
/// Chords of the final flattening are at most this fraction of h long.
pub const CHORD_REL: f64 = 0.5;
/// Largest turn of a curve along one chord (degrees): below the default corner angle (30°), so a flattened curve
/// never looks like a row of corners.
pub const MAX_TURN_DEG: f64 = 10.0;
/// Located reasons listed in one problem at most (the detail names how many there are).
const MAX_REASONS: usize = 20;

/// Where the DXF fields sit in a request.
const CONTENT: &str = "/geometry/content";
const LAYER: &str = "/geometry/layer";
const REGION: &str = "/geometry/region";

/// What the request chooses about a drawing.
#[derive(Debug, Clone)]
pub struct Choice<'a> {
    /// Only the entities of this layer (compared without case).
    pub layer: Option<&'a str>,
    /// The index of the region, largest area first, when the drawing holds several.
    pub region: Option<u32>,
    /// The mesh size h; None: from the region's area.
    pub target_edge_length: Option<f64>,
    pub corner_angle_deg: f64,
    /// The most points the flattened loops may have (the request's vertex limit).
    pub max_points: usize,
}

/// One region of a drawing as a polygon, with the exact curves its loops were flattened from.
#[derive(Debug, Clone, PartialEq)]
pub struct DxfSection {
    pub outer: Vec<P2>,
    pub holes: Vec<Vec<P2>>,
    /// The h the curves were flattened for.
    pub h: f64,
    /// Per loop (outer, then the holes in order) its curved pieces and their parameters at its vertices.
    pub curves: BoundaryCurves,
    /// Each layer that holds entities of the section's loops as a boundary group of its segments (`layer_groups`).
    pub groups: Vec<BoundaryGroup>,
}

/// The section of a DXF drawing: parse, read, assemble, nest, choose, flatten.
pub fn section(content: &str, choice: &Choice<'_>) -> Result<DxfSection> {
    let drawing = parse(content)?;
    let read = read_checked(&drawing, choice.layer)?;
    let (lo, hi) = geom::bbox(read.pieces.iter().flat_map(|p| p.shape.samples()));
    let extent = (hi[0] - lo[0]).max(hi[1] - lo[1]);
    if !(extent.is_finite() && extent > 0.0) {
        return Err(geometry("the drawing's curves have no extent".into()));
    }
    let tol = JOIN_TOL_REL * extent;
    // pieces shorter than the join tolerance are gaps of zero width, not boundary
    let pieces: Vec<Piece> = read
        .pieces
        .iter()
        .filter(|p| {
            let s = p.shape.start();
            p.shape.samples().iter().any(|&q| geom::dist(q, s) > tol)
        })
        .cloned()
        .collect();
    let loops = loops::assemble(&pieces, tol).map_err(|g| gap_problem(&g, &pieces, &read, tol))?;
    let fine_tol = Tol {
        chord: f64::INFINITY,
        sagitta: FINE_SAGITTA_REL * extent,
        turn: MAX_TURN_DEG.to_radians(),
    };
    let mut budget = choice.max_points.saturating_mul(4);
    let fine = loops
        .iter()
        .map(|l| loops::flatten_loop(l, &pieces, &fine_tol, &mut budget))
        .collect::<std::result::Result<Vec<FineLoop>, _>>()
        .map_err(|_| {
            too_many(
                choice.max_points,
                "nesting the drawing's loops",
                "the drawing has too many curves",
            )
        })?;
    if let Some(c) = loops::first_crossing(&fine) {
        let (a, b) = (
            read.sources[pieces[c.pieces.0].source].label(),
            read.sources[pieces[c.pieces.1].source].label(),
        );
        let what = if c.loops.0 == c.loops.1 {
            "a loop crosses or touches itself"
        } else {
            "two loops cross or touch"
        };
        return Err(geometry(format!("{what} at {} ({a} and {b})", at(c.at))));
    }
    let regions = loops::regions(&fine);
    let r = choose(&regions, &fine, &loops, &pieces, &read, choice)?;
    let h = match choice.target_edge_length {
        Some(h) => h,
        None => (r.area / crate::request::settings::DEFAULT_QUADS).sqrt(),
    };
    if !(h.is_finite() && h > 0.0) {
        return Err(geometry(format!(
            "the chosen region encloses no area (h = {h}): its loops are degenerate"
        )));
    }
    let tol = Tol {
        chord: CHORD_REL * h,
        sagitta: SAGITTA_REL * h,
        turn: MAX_TURN_DEG.min(0.5 * choice.corner_angle_deg).to_radians(),
    };
    let mut budget = choice.max_points;
    let mut flat = |i: usize| {
        loops::flatten_loop(&loops[i], &pieces, &tol, &mut budget)
            .map(|mut f| {
                f.curves.merge_cocircular(COCIRCULAR_REL * extent);
                let layers: Vec<&str> = f
                    .piece_of
                    .iter()
                    .map(|&p| read.sources[pieces[p].source].layer.as_str())
                    .collect();
                (f.points, f.curves, layers)
            })
            .map_err(|_| {
                too_many(
                    choice.max_points,
                    &format!("flattening the curves at h = {}", num(h)),
                    "use a larger target_edge_length",
                )
            })
    };
    let (outer, outer_curves, outer_layers) = flat(r.outer)?;
    let mut curves = BoundaryCurves {
        loops: vec![outer_curves],
    };
    let mut layers = vec![outer_layers];
    let mut holes = Vec::with_capacity(r.holes.len());
    for &i in &r.holes {
        let (points, c, l) = flat(i)?;
        holes.push(points);
        curves.loops.push(c);
        layers.push(l);
    }
    Ok(DxfSection {
        outer,
        holes,
        h,
        curves,
        groups: layer_groups(&layers),
    })
}

/// The section's layers as boundary groups: `segment_layers[k][e]` is the layer of the entity that loop k's
/// segment e (vertex e to e + 1) was flattened from. One entry per layer and loop, layers in the order of their
/// names, named by `request::groups::layer_group_names` (valid, unique set names).
fn layer_groups(segment_layers: &[Vec<&str>]) -> Vec<BoundaryGroup> {
    let mut distinct: Vec<&str> = segment_layers.iter().flatten().copied().collect();
    distinct.sort_unstable();
    distinct.dedup();
    let names = layer_group_names(&distinct.iter().map(|l| l.to_string()).collect::<Vec<_>>());
    let mut groups = Vec::new();
    for (layer, name) in distinct.iter().zip(names) {
        for (k, segs) in segment_layers.iter().enumerate() {
            let edges: Vec<usize> = (0..segs.len()).filter(|&e| segs[e] == *layer).collect();
            if !edges.is_empty() {
                groups.push(BoundaryGroup {
                    name: name.clone(),
                    loop_index: k,
                    edges,
                });
            }
        }
    }
    groups
}

/// The drawing, or a 422 naming the parser's reason. The parser is third-party code on untrusted text: a panic in
/// it is caught and answered as an unreadable file.
fn parse(content: &str) -> Result<dxf::Drawing> {
    let content = without_header_dates(content);
    let loaded = std::panic::catch_unwind(|| {
        dxf::Drawing::load_with_encoding(&mut content.as_bytes(), encoding_rs::UTF_8)
    });
    match loaded {
        Ok(Ok(d)) => Ok(d),
        Ok(Err(e)) => Err(geometry(format!("not a readable DXF file: {e}"))),
        Err(_) => Err(geometry(
            "not a readable DXF file (the reader failed)".into(),
        )),
    }
}

/// The text without the HEADER's date and time variables (`$TD…`: $TDCREATE, $TDUPDATE, $TDINDWG, …). The dxf
/// crate turns them into chrono values and panics on a Julian date out of chrono's range (found by fuzzing); a
/// section needs none of them. Group-code / value line pairs; everything else is kept as it is.
fn without_header_dates(content: &str) -> String {
    let lines: Vec<&str> = content.lines().collect();
    let mut out = String::with_capacity(content.len());
    let (mut in_header, mut skipping) = (false, false);
    let mut i = 0;
    while i < lines.len() {
        let code = lines[i].trim();
        let value = lines.get(i + 1).map_or("", |v| v.trim());
        if code == "0" {
            skipping = false;
            in_header = false;
        } else if code == "2" && value == "HEADER" {
            in_header = true;
        } else if in_header && code == "9" {
            skipping = value.starts_with("$TD");
        }
        if !skipping {
            for l in &lines[i..(i + 2).min(lines.len())] {
                out.push_str(l);
                out.push('\n');
            }
        }
        i += 2;
    }
    out
}

/// The pieces, or a problem listing the entities that cannot be read.
fn read_checked(drawing: &dxf::Drawing, layer: Option<&str>) -> Result<Read> {
    let read = read::read_entities(drawing, layer).map_err(|errs| {
        let kind = if errs.iter().any(|e| e.unsupported) {
            ProblemKind::Unsupported
        } else {
            ProblemKind::InvalidGeometry
        };
        listed(kind, errs.into_iter().map(|e| e.reason).collect())
    })?;
    if read.pieces.is_empty() {
        let layers = layer_list(&read.layers);
        return Err(match layer {
            Some(l) => Problem::at(
                ProblemKind::InvalidGeometry,
                LAYER,
                format!("no LINE, ARC, CIRCLE, LWPOLYLINE, POLYLINE, ELLIPSE or SPLINE on layer '{l}' (layers: {layers})"),
            ),
            None => geometry(format!(
                "no LINE, ARC, CIRCLE, LWPOLYLINE, POLYLINE, ELLIPSE or SPLINE in the model space (layers: {layers})"
            )),
        });
    }
    Ok(read)
}

fn layer_list(layers: &[String]) -> String {
    if layers.is_empty() {
        "none".into()
    } else {
        layers.join(", ")
    }
}

/// The region the request asks for.
fn choose<'r>(
    regions: &'r [Region],
    fine: &[FineLoop],
    loops: &[loops::Loop],
    pieces: &[Piece],
    read: &Read,
    choice: &Choice<'_>,
) -> Result<&'r Region> {
    let describe = |k: usize, r: &Region| {
        let (lo, hi) = geom::bbox(fine[r.outer].points.iter().copied());
        let mut layers: Vec<&str> = loops[r.outer]
            .pieces
            .iter()
            .map(|&(i, _)| read.sources[pieces[i].source].layer.as_str())
            .collect();
        layers.sort_unstable();
        layers.dedup();
        format!(
            "region {k}: area {}, from {} to {}, {} hole(s), layer {}",
            num(r.area),
            at(lo),
            at(hi),
            r.holes.len(),
            layers.join(", ")
        )
    };
    match (choice.region, regions.len()) {
        (_, 0) => Err(geometry("the drawing encloses no region".into())),
        (Some(k), n) => regions.get(k as usize).ok_or_else(|| {
            Problem::at(
                ProblemKind::InvalidGeometry,
                REGION,
                format!("the drawing has {n} region(s): 0 to {}", n - 1),
            )
        }),
        (None, 1) => Ok(&regions[0]),
        (None, n) => {
            let mut p = Problem::at(
                ProblemKind::InvalidGeometry,
                CONTENT,
                format!(
                    "the drawing holds {n} disjoint regions: choose one with geometry.region (0 = the largest) or \
                     geometry.layer"
                ),
            );
            for (k, r) in regions.iter().enumerate().take(MAX_REASONS) {
                p = p.with_error(REGION, describe(k, r));
            }
            Err(p)
        }
    }
}

fn gap_problem(gaps: &[Gap], all: &[Piece], read: &Read, tol: f64) -> Problem {
    let label = |i: usize| read.sources[all[i].source].label();
    let reasons = gaps
        .iter()
        .map(|g| match g {
            Gap::Open { at: p, piece } => {
                format!("open loop: free end at {} ({})", at(*p), label(*piece))
            }
            Gap::Branch { at: p, pieces } => {
                let mut names: Vec<String> = pieces.iter().map(|&i| label(i)).collect();
                names.dedup();
                // most often one curve drawn twice (CAD exports repeat lines on two layers): two pieces with the
                // same ends
                let ends = |i: usize| (all[i].shape.start(), all[i].shape.end());
                let same = |i: usize, j: usize| {
                    let ((a0, a1), (b0, b1)) = (ends(i), ends(j));
                    let near = |p: P2, q: P2| geom::dist(p, q) <= tol;
                    (near(a0, b0) && near(a1, b1)) || (near(a0, b1) && near(a1, b0))
                };
                let twice = pieces.iter().enumerate().find_map(|(k, &i)| {
                    pieces[k + 1..]
                        .iter()
                        .find(|&&j| j != i && same(i, j))
                        .map(|&j| (i, j))
                });
                let hint = twice.map_or(String::new(), |(i, j)| {
                    format!(" ({} and {} have the same ends: drawn twice?)", label(i), label(j))
                });
                format!(
                    "{} entity ends meet at {} ({}): a loop must continue through exactly one other{hint}",
                    pieces.len(),
                    at(*p),
                    names.join(", ")
                )
            }
        })
        .collect();
    listed(ProblemKind::InvalidGeometry, reasons)
}

/// A problem with one reason per item (at most `MAX_REASONS`), all about the file's content.
fn listed(kind: ProblemKind, reasons: Vec<String>) -> Problem {
    let n = reasons.len();
    let mut it = reasons.into_iter();
    let first = it.next().unwrap_or_default();
    let mut p = Problem::at(kind, CONTENT, first);
    for r in it.take(MAX_REASONS - 1) {
        p = p.with_error(CONTENT, r);
    }
    if n > 1 {
        p.detail = format!(
            "{CONTENT}: {n} problems in the drawing, the first: {}",
            p.errors[0].reason
        );
    }
    p
}

fn geometry(reason: String) -> Problem {
    Problem::at(ProblemKind::InvalidGeometry, CONTENT, reason)
}

fn too_many(limit: usize, what: &str, advice: &str) -> Problem {
    Problem::at(
        ProblemKind::TooLarge,
        CONTENT,
        format!("{what} would need more than {limit} polygon points (the vertex limit): {advice}"),
    )
}

/// A number as messages show it: up to 6 significant digits, no trailing zeros.
fn num(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let digits = (5 - x.abs().log10().floor() as i32).clamp(0, 17) as usize;
    let s = format!("{x:.digits$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

fn at(p: P2) -> String {
    format!("({}, {})", num(p[0]), num(p[1]))
}

/// A polygon problem of the flattened section, moved to the DXF field: the mesher's polygon validation points
/// into `/geometry/outer` or `/geometry/holes`, which the request does not have; the point it names is given by
/// its coordinates instead.
pub fn relocate(mut p: Problem, s: &DxfSection) -> Problem {
    for e in &mut p.errors {
        let rest = match e.pointer.strip_prefix("/geometry") {
            Some("") => "",
            Some(r) if r.starts_with("/outer") || r.starts_with("/holes") => &r[1..],
            _ => continue,
        };
        let parts: Vec<usize> = rest.split('/').filter_map(|x| x.parse().ok()).collect();
        let point = match (rest.starts_with("outer"), parts.as_slice()) {
            (true, [k, ..]) => s.outer.get(*k),
            (false, [i, k, ..]) => s.holes.get(*i).and_then(|hl| hl.get(*k)),
            _ => None,
        };
        let near = point
            .map(|&q| format!(" near {}", at(q)))
            .unwrap_or_default();
        e.reason = format!(
            "the loops flattened at h = {}{near}: {}",
            num(s.h),
            e.reason
        );
        e.pointer = CONTENT.into();
    }
    if let Some(e) = p.errors.first() {
        p.detail = format!("{CONTENT}: {}", e.reason);
    }
    p
}
