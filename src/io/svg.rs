//! SVG preview of a quad mesh: quads coloured by scaled Jacobian, edges, irregular vertices, the input boundary
//! on top, a title and a legend. 1000 px wide, y axis up.

use super::{bbox, xml_escape, Export};
use crate::request::Pt;
use std::collections::{BTreeMap, HashMap, HashSet};
use std::f64::consts::{FRAC_PI_2, PI};
use std::fmt::Write;

/// Cross-field overlay, user coordinates: the triangulation, one cross per triangle (centre, angle), the
/// singularities (position, valence) and the boundary counts at corners (position, quads).
#[derive(Debug, Clone, Default)]
pub struct FieldOverlay {
    pub triangles: Vec<[Pt; 3]>,
    pub crosses: Vec<(Pt, f64)>,
    pub singularities: Vec<(Pt, i32)>,
    pub boundary_counts: Vec<(Pt, i32)>,
    /// Half the arm length of a cross (user units).
    pub size: f64,
}

/// Seamless-map overlay: isoline segments (user coordinates) of u (family 0) and v (family 1).
#[derive(Debug, Clone, Default)]
pub struct UvOverlay {
    pub segments: Vec<(Pt, Pt, u8)>,
}

/// What to draw besides the input boundary, title and legend.
#[derive(Debug, Clone, Default)]
pub struct Layers {
    /// Quads (filled by scaled Jacobian), edges and irregular vertices.
    pub mesh: bool,
    /// Triangulation, crosses, singularities (valence 3 and 5 in two colours), boundary counts.
    pub field: Option<FieldOverlay>,
    /// Isolines of the seamless map.
    pub uv: Option<UvOverlay>,
}

impl Layers {
    /// Whether a layer needs the quadcover stages' pictures.
    pub fn wants_overlays(&self) -> bool {
        self.field.is_some() || self.uv.is_some()
    }
}

impl Layers {
    pub fn mesh_only() -> Layers {
        Layers {
            mesh: true,
            field: None,
            uv: None,
        }
    }
}

const WIDTH: f64 = 1000.0;
const MARGIN: f64 = 20.0;
const TITLE_BAND: f64 = 36.0;
const LEGEND_BAND: f64 = 56.0;
/// Largest drawing height (tall parts are drawn narrower than the page, centred).
const MAX_DRAW_H: f64 = 1000.0;
const BELOW_COLOUR: &str = "#1f4fe0";
const ABOVE_COLOUR: &str = "#d01c8b";

/// Colour ramp of the scaled Jacobian: red at <= 0, yellow at 0.5, green at 1; grey for NaN.
pub fn ramp(s: f64) -> [u8; 3] {
    if s.is_nan() {
        return [150, 150, 150];
    }
    const RED: [f64; 3] = [215.0, 48.0, 39.0];
    const YELLOW: [f64; 3] = [254.0, 224.0, 60.0];
    const GREEN: [f64; 3] = [26.0, 152.0, 80.0];
    let t = s.clamp(0.0, 1.0);
    let (a, b, u) = if t < 0.5 {
        (RED, YELLOW, t / 0.5)
    } else {
        (YELLOW, GREEN, (t - 0.5) / 0.5)
    };
    let c = |i: usize| (a[i] + (b[i] - a[i]) * u).round() as u8;
    [c(0), c(1), c(2)]
}

fn hex(c: [u8; 3]) -> String {
    format!("#{:02x}{:02x}{:02x}", c[0], c[1], c[2])
}

/// World -> pixel transform.
struct View {
    min_x: f64,
    max_y: f64,
    s: f64,
    x0: f64,
    y0: f64,
}

impl View {
    fn px(&self, p: Pt) -> (f64, f64) {
        (
            self.x0 + (p[0] - self.min_x) * self.s,
            self.y0 + (self.max_y - p[1]) * self.s,
        )
    }
}

fn push_xy(out: &mut String, (x, y): (f64, f64)) {
    let _ = write!(out, "{x:.2} {y:.2}");
}

/// Interior angle (radians, [0, 2π)) of a counter-clockwise quad at its corner `i`.
fn corner_angle(v: &[Pt], q: &[u32; 4], i: usize) -> Option<f64> {
    let p = *v.get(q[i] as usize)?;
    let next = *v.get(q[(i + 1) % 4] as usize)?;
    let prev = *v.get(q[(i + 3) % 4] as usize)?;
    let n = [next[0] - p[0], next[1] - p[1]];
    let m = [prev[0] - p[0], prev[1] - p[1]];
    let a = (n[0] * m[1] - n[1] * m[0]).atan2(n[0] * m[0] + n[1] * m[1]);
    Some(if a < 0.0 { a + 2.0 * PI } else { a })
}

/// For each irregular vertex: true when its valence / count is above the ideal one (max(1, round(angle / 90°)),
/// the angle being the sum of its quad corners: 360° inside, the domain angle on the boundary).
fn irregular_above(e: &Export) -> Vec<(u32, bool)> {
    let a = e.answer;
    let mut sum: HashMap<u32, f64> = e.irregular.iter().map(|&(v, _)| (v, 0.0)).collect();
    for q in &a.quads {
        for i in 0..4 {
            if let Some(s) = sum.get_mut(&q[i]) {
                *s += corner_angle(&a.vertices, q, i).unwrap_or(0.0);
            }
        }
    }
    e.irregular
        .iter()
        .map(|&(v, val)| {
            let ideal = ((sum[&v] / FRAC_PI_2).round() as u32).max(1);
            let above = if val != ideal { val > ideal } else { val > 4 };
            (v, above)
        })
        .collect()
}

/// The SVG text of an export with the given layers.
pub fn write_svg(e: &Export, layers: &Layers) -> String {
    let a = e.answer;
    let page = Page::new(e);
    let edges = unique_edges(&a.quads);
    let pens = Pens::new(a, &edges, page.view.s);
    let mut out = String::with_capacity(120 * a.quads.len() + 40 * edges.len() + 4096);
    write_header(&mut out, &page);
    write_title(&mut out, e);
    if layers.mesh {
        write_quads(&mut out, e, &page.view);
        write_edges(&mut out, e, &page.view, &edges, &pens);
    }
    if let Some(f) = &layers.field {
        write_field(&mut out, f, &page.view, &pens);
    }
    if let Some(uv) = &layers.uv {
        write_uv(&mut out, uv, &page.view, &pens);
    }
    write_input(&mut out, e, &page.view, &pens);
    // Irregular vertices, above the boundary so that boundary ones show.
    if layers.mesh && !e.irregular.is_empty() {
        write_irregular(&mut out, e, &page.view, &pens);
    }
    write_legend(&mut out, layers, &page);
    out
}

/// The page: the world -> pixel transform, the page height and the height of the drawing.
struct Page {
    view: View,
    height: f64,
    draw_h: f64,
}

impl Page {
    /// Fits the export's vertices and input boundary into the page: `WIDTH` wide at most `MAX_DRAW_H` high,
    /// centred, between the title and the legend bands.
    fn new(e: &Export) -> Page {
        let a = e.answer;
        let inputs = e.chains.iter().flat_map(|c| c.input.iter());
        let b = bbox(a.vertices.iter().chain(inputs)).unwrap_or([0.0, 0.0, 1.0, 1.0]);
        let (mut w, mut h) = (b[2] - b[0], b[3] - b[1]);
        let (mut min_x, mut max_y) = (b[0], b[3]);
        if w <= 0.0 && h <= 0.0 {
            // A single point: a unit box around it.
            min_x -= 0.5;
            max_y += 0.5;
            w = 1.0;
            h = 1.0;
        }
        let avail_w = WIDTH - 2.0 * MARGIN;
        let s = (if w > 0.0 { avail_w / w } else { f64::INFINITY }).min(if h > 0.0 {
            MAX_DRAW_H / h
        } else {
            f64::INFINITY
        });
        let (draw_w, draw_h) = (w * s, h * s);
        let height = (TITLE_BAND + draw_h + LEGEND_BAND + MARGIN).ceil();
        let view = View {
            min_x,
            max_y,
            s,
            x0: MARGIN + (avail_w - draw_w) / 2.0,
            y0: TITLE_BAND,
        };
        Page {
            view,
            height,
            draw_h,
        }
    }
}

/// The quads' edges, each once as (smaller vertex, larger vertex), sorted.
fn unique_edges(quads: &[[u32; 4]]) -> Vec<(u32, u32)> {
    let mut edges: HashSet<(u32, u32)> = HashSet::new();
    for q in quads {
        for i in 0..4 {
            let (u, v) = (q[i], q[(i + 1) % 4]);
            edges.insert((u.min(v), u.max(v)));
        }
    }
    let mut edges: Vec<(u32, u32)> = edges.into_iter().collect();
    edges.sort_unstable();
    edges
}

/// Stroke widths and the marker radius, in pixels.
struct Pens {
    stroke: f64,
    boundary_stroke: f64,
    radius: f64,
}

impl Pens {
    /// Sizes from the mean edge length on screen (`s` pixels per unit).
    fn new(a: &crate::request::MeshAnswer, edges: &[(u32, u32)], s: f64) -> Pens {
        // Mean edge length on screen, for the stroke widths and marker sizes.
        let vert = |i: u32| a.vertices.get(i as usize).copied();
        let (mut len_sum, mut len_n) = (0.0, 0usize);
        for &(u, v) in edges {
            if let (Some(p), Some(q)) = (vert(u), vert(v)) {
                len_sum += (p[0] - q[0]).hypot(p[1] - q[1]) * s;
                len_n += 1;
            }
        }
        let edge_px = if len_n > 0 && len_sum > 0.0 {
            len_sum / len_n as f64
        } else {
            50.0
        };
        let stroke = (0.08 * edge_px).clamp(0.05, 1.0);
        let boundary_stroke = (2.5 * stroke).clamp(1.0, 2.0);
        let radius = (0.35 * edge_px).clamp(2.0, 5.0);
        Pens {
            stroke,
            boundary_stroke,
            radius,
        }
    }
}

/// The `<svg>` element, the view comment and the white background.
fn write_header(out: &mut String, page: &Page) {
    let (view, height) = (&page.view, page.height);
    let _ = writeln!(
        out,
        "<svg xmlns=\"http://www.w3.org/2000/svg\" version=\"1.1\" width=\"{WIDTH}\" height=\"{height}\" viewBox=\"0 0 {WIDTH} {height}\">"
    );
    // the world -> pixel map, for tools that zoom into a region
    let _ = writeln!(
        out,
        "<!-- view: x = {:.6} + (X - {:.9e}) * {:.9e}; y = {:.6} + ({:.9e} - Y) * {:.9e} -->",
        view.x0, view.min_x, view.s, view.y0, view.max_y, view.s
    );
    let _ = writeln!(
        out,
        "<rect x=\"0\" y=\"0\" width=\"{WIDTH}\" height=\"{height}\" fill=\"#ffffff\"/>"
    );
}

/// Title: name, algorithm, quad count and the fallback reason if any.
fn write_title(out: &mut String, e: &Export) {
    let a = e.answer;
    let name = a.name.as_deref().unwrap_or("(unnamed)");
    let mut title = format!(
        "{name} \u{2014} {} \u{2014} {} quads",
        a.diagnostics.algorithm,
        a.quads.len()
    );
    if let Some(r) = &a.diagnostics.fallback_reason {
        let _ = write!(title, " (fallback: {r})");
    }
    let _ = writeln!(
        out,
        "<text x=\"{MARGIN}\" y=\"24\" font-family=\"sans-serif\" font-size=\"16\" fill=\"#111111\">{}</text>",
        xml_escape(&title)
    );
}

/// Quads, grouped by (quantized) colour.
fn write_quads(out: &mut String, e: &Export, view: &View) {
    let a = e.answer;
    let vert = |i: u32| a.vertices.get(i as usize).copied();
    let mut by_colour: BTreeMap<[u8; 3], String> = BTreeMap::new();
    for (qi, q) in a.quads.iter().enumerate() {
        let Some(pts) = q.iter().map(|&v| vert(v)).collect::<Option<Vec<Pt>>>() else {
            continue;
        };
        let sj = e.scaled_jacobian.get(qi).copied().unwrap_or(f64::NAN);
        let sj = if sj.is_nan() {
            sj
        } else {
            (sj * 100.0).round() / 100.0
        };
        let d = by_colour.entry(ramp(sj)).or_default();
        for (i, p) in pts.iter().enumerate() {
            d.push(if i == 0 { 'M' } else { 'L' });
            push_xy(d, view.px(*p));
        }
        d.push('Z');
    }
    out.push_str("<g id=\"quads\" stroke=\"none\">\n");
    for (c, d) in &by_colour {
        let _ = writeln!(out, "<path fill=\"{}\" d=\"{d}\"/>", hex(*c));
    }
    out.push_str("</g>\n");
}

/// Edges, one path.
fn write_edges(out: &mut String, e: &Export, view: &View, edges: &[(u32, u32)], pens: &Pens) {
    let a = e.answer;
    let stroke = pens.stroke;
    let vert = |i: u32| a.vertices.get(i as usize).copied();
    let mut d = String::with_capacity(32 * edges.len());
    for &(u, v) in edges {
        if let (Some(p), Some(q)) = (vert(u), vert(v)) {
            d.push('M');
            push_xy(&mut d, view.px(p));
            d.push('L');
            push_xy(&mut d, view.px(q));
        }
    }
    let _ = writeln!(
        out,
        "<path id=\"edges\" fill=\"none\" stroke=\"#2b2b2b\" stroke-width=\"{stroke:.3}\" stroke-linecap=\"round\" d=\"{d}\"/>"
    );
}

/// The cross-field layer: triangulation, crosses, singularities and boundary counts.
fn write_field(out: &mut String, f: &FieldOverlay, view: &View, pens: &Pens) {
    let (stroke, radius) = (pens.stroke, pens.radius);
    let mut d = String::new();
    for t in &f.triangles {
        for (i, p) in t.iter().enumerate() {
            d.push(if i == 0 { 'M' } else { 'L' });
            push_xy(&mut d, view.px(*p));
        }
        d.push('Z');
    }
    let _ = writeln!(out, "<path id=\"triangulation\" fill=\"none\" stroke=\"#b0b0b0\" stroke-width=\"{:.3}\" d=\"{d}\"/>", (0.5 * stroke).max(0.05));
    let mut d = String::new();
    for &(c, th) in &f.crosses {
        for k in 0..2 {
            let a = th + k as f64 * FRAC_PI_2;
            let (dx, dy) = (f.size * a.cos(), f.size * a.sin());
            d.push('M');
            push_xy(&mut d, view.px([c[0] - dx, c[1] - dy]));
            d.push('L');
            push_xy(&mut d, view.px([c[0] + dx, c[1] + dy]));
        }
    }
    let _ = writeln!(
        out,
        "<path id=\"crosses\" fill=\"none\" stroke=\"#1a7f37\" stroke-width=\"{:.3}\" d=\"{d}\"/>",
        stroke.max(0.3)
    );
    out.push_str("<g id=\"singularities\">\n");
    for &(p, val) in &f.singularities {
        let (x, y) = view.px(p);
        let colour = if val < 4 { BELOW_COLOUR } else { ABOVE_COLOUR };
        let _ = writeln!(out, "<circle cx=\"{x:.2}\" cy=\"{y:.2}\" r=\"{:.2}\" fill=\"{colour}\"><title>valence {val}</title></circle>", radius * 1.3);
    }
    out.push_str("</g>\n<g id=\"boundary-counts\" font-family=\"sans-serif\" font-size=\"11\" fill=\"#7a3e00\">\n");
    for &(p, n) in &f.boundary_counts {
        let (x, y) = view.px(p);
        let _ = writeln!(
            out,
            "<text x=\"{:.2}\" y=\"{:.2}\">{n}</text>",
            x + 3.0,
            y - 3.0
        );
    }
    out.push_str("</g>\n");
}

/// The seamless-map layer: the u and v isolines, one path each.
fn write_uv(out: &mut String, uv: &UvOverlay, view: &View, pens: &Pens) {
    let stroke = pens.stroke;
    for fam in 0..2u8 {
        let mut d = String::new();
        for &(p, q, f) in &uv.segments {
            if f == fam {
                d.push('M');
                push_xy(&mut d, view.px(p));
                d.push('L');
                push_xy(&mut d, view.px(q));
            }
        }
        let colour = if fam == 0 { "#c2410c" } else { "#1d4ed8" };
        let _ = writeln!(out, "<path id=\"uv-{}\" fill=\"none\" stroke=\"{colour}\" stroke-width=\"{:.3}\" d=\"{d}\"/>", if fam == 0 { "u" } else { "v" }, stroke.max(0.3));
    }
}

/// Input boundary on top.
fn write_input(out: &mut String, e: &Export, view: &View, pens: &Pens) {
    let boundary_stroke = pens.boundary_stroke;
    out.push_str(&format!(
        "<g id=\"input\" fill=\"none\" stroke=\"#000000\" stroke-width=\"{boundary_stroke:.2}\" stroke-linejoin=\"round\">\n"
    ));
    for c in &e.chains {
        if c.input.len() < 2 {
            continue;
        }
        let mut pts = String::new();
        for (i, p) in c.input.iter().enumerate() {
            if i > 0 {
                pts.push(' ');
            }
            let (x, y) = view.px(*p);
            let _ = write!(pts, "{x:.2},{y:.2}");
        }
        let tag = if c.closed { "polygon" } else { "polyline" };
        let _ = writeln!(
            out,
            "<{tag} points=\"{pts}\"><title>{}</title></{tag}>",
            xml_escape(&c.name)
        );
    }
    out.push_str("</g>\n");
}

/// Irregular vertices, coloured by whether their valence is below or above the ideal one.
fn write_irregular(out: &mut String, e: &Export, view: &View, pens: &Pens) {
    let a = e.answer;
    let radius = pens.radius;
    let vert = |i: u32| a.vertices.get(i as usize).copied();
    out.push_str(&format!(
        "<g id=\"irregular\" stroke=\"#ffffff\" stroke-width=\"{:.2}\">\n",
        (radius * 0.25).min(1.0)
    ));
    for ((v, above), &(_, val)) in irregular_above(e).into_iter().zip(&e.irregular) {
        let Some(p) = vert(v) else { continue };
        let (x, y) = view.px(p);
        let colour = if above { ABOVE_COLOUR } else { BELOW_COLOUR };
        let _ = writeln!(
            out,
            "<circle cx=\"{x:.2}\" cy=\"{y:.2}\" r=\"{radius:.2}\" fill=\"{colour}\"><title>{val}</title></circle>"
        );
    }
    out.push_str("</g>\n");
}

/// Legend: the scaled Jacobian ramp and the valence colours (with the mesh layer), the input line; closes the
/// document.
fn write_legend(out: &mut String, layers: &Layers, page: &Page) {
    let ly = TITLE_BAND + page.draw_h + 22.0;
    out.push_str(
        "<g id=\"legend\" font-family=\"sans-serif\" font-size=\"12\" fill=\"#111111\">\n",
    );
    if layers.mesh {
        write_mesh_legend(out, ly);
    }
    let bx = WIDTH - MARGIN - 110.0;
    let _ = writeln!(
        out,
        "<line x1=\"{bx}\" y1=\"{:.1}\" x2=\"{:.1}\" y2=\"{:.1}\" stroke=\"#000000\" stroke-width=\"2\"/><text x=\"{:.1}\" y=\"{:.1}\">input</text>",
        ly + 6.0,
        bx + 30.0,
        ly + 6.0,
        bx + 38.0,
        ly + 10.0
    );
    out.push_str("</g>\n</svg>\n");
}

/// The mesh layer's legend at height `ly`: the scaled Jacobian ramp and the two valence colours.
fn write_mesh_legend(out: &mut String, ly: f64) {
    out.push_str("<defs><linearGradient id=\"sj-ramp\" x1=\"0\" x2=\"1\" y1=\"0\" y2=\"0\">");
    for t in [0.0, 0.25, 0.5, 0.75, 1.0] {
        let _ = write!(
            out,
            "<stop offset=\"{t}\" stop-color=\"{}\"/>",
            hex(ramp(t))
        );
    }
    out.push_str("</linearGradient></defs>\n");
    let (gx, gw) = (MARGIN + 110.0, 200.0);
    let _ = writeln!(
        out,
        "<text x=\"{MARGIN}\" y=\"{:.1}\">scaled Jacobian</text>",
        ly + 10.0
    );
    let _ = writeln!(
        out,
        "<rect x=\"{gx}\" y=\"{ly:.1}\" width=\"{gw}\" height=\"12\" fill=\"url(#sj-ramp)\" stroke=\"#2b2b2b\" stroke-width=\"0.5\"/>"
    );
    for (t, label) in [(0.0, "\u{2264}0"), (0.5, "0.5"), (1.0, "1")] {
        let _ = writeln!(
            out,
            "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{label}</text>",
            gx + t * gw,
            ly + 26.0
        );
    }
    let cx = gx + gw + 40.0;
    for (i, (colour, label)) in [
        (BELOW_COLOUR, "valence below ideal (3)"),
        (ABOVE_COLOUR, "valence above ideal (5+)"),
    ]
    .into_iter()
    .enumerate()
    {
        let x = cx + i as f64 * 200.0;
        let _ = writeln!(
            out,
            "<circle cx=\"{x:.1}\" cy=\"{:.1}\" r=\"5\" fill=\"{colour}\"/>",
            ly + 6.0
        );
        let _ = writeln!(
            out,
            "<text x=\"{:.1}\" y=\"{:.1}\">{label}</text>",
            x + 10.0,
            ly + 10.0
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::testutil::*;

    #[test]
    fn ramp_ends() {
        assert_eq!(ramp(-3.0), ramp(0.0));
        assert_eq!(ramp(0.0), [215, 48, 39]);
        assert_eq!(ramp(0.5), [254, 224, 60]);
        assert_eq!(ramp(1.0), [26, 152, 80]);
        assert_eq!(ramp(2.0), ramp(1.0));
    }

    #[test]
    fn tiny_svg() {
        let a = tiny_answer();
        let e = tiny_export(&a);
        let s = write_svg(&e, &Layers::mesh_only());
        assert!(s.starts_with("<svg xmlns=\"http://www.w3.org/2000/svg\""));
        assert!(s.ends_with("</svg>\n"));
        assert!(!s.contains("a<b"));
        assert!(s.contains("a&lt;b&amp;c &quot;x&quot; \u{2014} tri-split \u{2014} 2 quads"));
        assert!(s.contains("field &lt;failed&gt; &amp; fell back"));
        // Two colours (1.0 and 0.3), 7 unique edges, outer closed + feature open.
        assert_eq!(s.matches("<path fill=").count(), 2);
        let edges = s
            .split("id=\"edges\"")
            .nth(1)
            .unwrap()
            .split("/>")
            .next()
            .unwrap();
        assert_eq!(edges.matches('M').count(), 7);
        assert_eq!(s.matches("<polygon ").count(), 1);
        assert_eq!(s.matches("<polyline ").count(), 1);
        // Vertex 1 is on the straight boundary (ideal 2), count 3 -> above.
        assert_eq!(
            s.matches(&format!("fill=\"{ABOVE_COLOUR}\"><title>3</title>"))
                .count(),
            1
        );
        // 1000 px wide, a 2:1 part -> 480 px drawing.
        assert!(s.contains("width=\"1000\" height=\"592\""), "{}", &s[..200]);
        // y up: vertex (0,1) is above (smaller y than) vertex (0,0).
        assert!(s.contains("M20.00 516.00L500.00 516.00L500.00 36.00L20.00 36.00Z"));
        // Every opened element is closed (cheap well-formedness check).
        assert_eq!(s.matches("<g ").count(), s.matches("</g>").count());
        assert_eq!(s.matches("<text ").count(), s.matches("</text>").count());
    }

    #[test]
    fn irregular_classes() {
        let a = grid_answer(3, 0);
        let e = grid_export(&a, 3);
        let cls = irregular_above(&e);
        assert_eq!(cls, vec![(5, false), (10, true)]);
        let s = write_svg(&e, &Layers::mesh_only());
        assert_eq!(s.matches("<circle cx").count(), 2 + 2);
    }

    #[test]
    fn boundary_only_and_empty() {
        let a = tiny_answer();
        let e = tiny_export(&a);
        let s = write_svg(&e, &Layers::default());
        assert!(!s.contains("id=\"quads\"") && s.contains("<polygon "));
        let empty = answer("e", vec![], vec![], vec![], vec![]);
        let e = Export {
            answer: &empty,
            chains: vec![],
            corners: vec![],
            scaled_jacobian: vec![],
            irregular: vec![],
            element: Default::default(),
        };
        let s = write_svg(&e, &Layers::mesh_only());
        assert!(s.ends_with("</svg>\n") && !s.contains("NaN") && !s.contains("inf"));
    }
}
