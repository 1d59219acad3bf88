//! What the pipeline's stages share about one request: the job, the server's limits, the meshed answer.

use crate::input::curves::BoundaryCurves;
use crate::io::{Export, NamedChain};
use crate::request::settings::SERVER_QUAD_CAP;
use crate::request::{Element, Geometry, MeshSettings, Pt};

/// Server-side limits applied before any work.
#[derive(Debug, Clone)]
pub struct Limits {
    pub max_vertices: usize,
    pub max_quads: u64,
    /// Who set `max_quads`, named in a refusal so the user knows which knob raises it.
    pub max_quads_origin: &'static str,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_vertices: 250_000,
            max_quads: 250_000,
            max_quads_origin: SERVER_QUAD_CAP,
        }
    }
}

/// A meshed, validated answer plus what the writers need.
#[derive(Debug, Clone)]
pub struct Meshed {
    pub answer: crate::request::MeshAnswer,
    /// Cross-field and uv overlays of the quadcover stages (`?format=svg&layers=field,uv`), when asked for.
    pub overlays: Option<(crate::io::svg::FieldOverlay, crate::io::svg::UvOverlay)>,
    pub chains: Vec<NamedChain>,
    pub corners: Vec<u32>,
    pub scaled_jacobian: Vec<f64>,
    pub irregular: Vec<(u32, u32)>,
    /// The element an `inp` deck names.
    pub element: Element,
}

impl Meshed {
    pub fn export(&self) -> Export<'_> {
        Export {
            answer: &self.answer,
            chains: self.chains.clone(),
            corners: self.corners.clone(),
            scaled_jacobian: self.scaled_jacobian.clone(),
            irregular: self.irregular.clone(),
            element: self.element,
        }
    }
}

/// One request as the stages see it.
pub struct Job<'a> {
    pub name: Option<String>,
    pub geometry: &'a Geometry,
    pub steps: &'a [Vec<Pt>],
    pub settings: &'a MeshSettings,
    pub limits: &'a Limits,
    /// Keep the field and uv pictures for an SVG preview.
    pub overlays: bool,
    /// The exact curves the polygon's loops were flattened from (DXF input), for order 2's boundary nodes.
    pub curves: Option<&'a BoundaryCurves>,
    /// The interior motion of the steps when a simulation knows it (the loop); None: harmonic.
    pub motion: Option<&'a dyn crate::multi::motion::Motion>,
}
