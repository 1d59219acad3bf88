//! The options of a request resolved once: every default in one place, every value checked, the server's caps
//! applied. The stages read `MeshSettings`, never `Options`.

use super::sizes::{size_request, SizeRequest};
use super::types::{Algorithm, Element, Format, MeshRequest, StepsMode};
use crate::problem::{Problem, ProblemKind, Result};

/// A vertex turning by more than this many degrees (+ `CORNER_SLACK_DEG`) is a corner.
pub const DEFAULT_CORNER_ANGLE_DEG: f64 = 30.0;
/// Without a target edge length, h gives about this many quads: h = √(area / DEFAULT_QUADS).
pub const DEFAULT_QUADS: f64 = 1000.0;
/// The seed of the random choices (dipoles) when the request names none.
pub const DEFAULT_SEED: u64 = 0;
/// Who sets the service's quad cap, named in a refusal so the user knows which knob raises it.
pub const SERVER_QUAD_CAP: &str = "the server's cap, set by `quadmesh serve --max-quads`";

/// The resolved options of one request.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshSettings {
    /// Target quad edge length h in input units; None: from the area (`DEFAULT_QUADS`) or, for mesh input, the
    /// mean boundary edge length.
    pub target_edge_length: Option<f64>,
    /// Degrees, strictly between 0 and 180.
    pub corner_angle_deg: f64,
    pub seed: u64,
    /// The algorithm asked for (the answer says which one produced the mesh).
    pub algorithm: Algorithm,
    /// What to do with steps, when the request has them.
    pub steps_mode: StepsMode,
    /// The request's estimated quad count limit, already capped by the server's.
    pub max_quads: u64,
    /// `max_quads = N` and who set it (the request, or the server's cap over what the request asked), for refusals.
    pub max_quads_text: String,
    /// The job's deadline in milliseconds, when the request sets one (the server caps it).
    pub deadline_ms: Option<u64>,
    /// The output format the options name (a query parameter or Accept header may choose instead).
    pub format: Option<Format>,
    /// The element of an `inp` deck.
    pub element: Element,
    /// 1 (4-node quads) or 2 (8-node quads).
    pub order: u8,
    /// `options.sizes`, checked (values in user units; curve names are checked against the geometry later).
    pub sizes: Vec<SizeRequest>,
}

impl MeshSettings {
    /// Checks the options in a fixed order (size, corner angle, deadline, quad limit) and fills in the defaults;
    /// `server_max_quads` caps `max_quads`.
    pub fn resolve(req: &MeshRequest, server_max_quads: u64) -> Result<MeshSettings> {
        Self::resolve_capped(req, server_max_quads, SERVER_QUAD_CAP)
    }

    /// `resolve`, with `cap_origin` naming who set `server_max_quads` (the server's flag, the CLI's).
    pub fn resolve_capped(
        req: &MeshRequest,
        server_max_quads: u64,
        cap_origin: &str,
    ) -> Result<MeshSettings> {
        let o = req.options.clone().unwrap_or_default();
        if let Some(h) = o.target_edge_length {
            if !(h.is_finite() && h > 0.0) {
                return Err(Problem::at(
                    ProblemKind::InvalidRequest,
                    "/options/target_edge_length",
                    "must be a positive number",
                ));
            }
        }
        let corner_angle_deg = o.corner_angle_deg.unwrap_or(DEFAULT_CORNER_ANGLE_DEG);
        if !(corner_angle_deg.is_finite() && corner_angle_deg > 0.0 && corner_angle_deg < 180.0) {
            return Err(Problem::at(
                ProblemKind::InvalidRequest,
                "/options/corner_angle_deg",
                "must lie strictly between 0 and 180 degrees",
            ));
        }
        if o.deadline_ms == Some(0) {
            return Err(Problem::at(
                ProblemKind::InvalidRequest,
                "/options/deadline_ms",
                "must be at least 1",
            ));
        }
        if o.max_quads == Some(0) {
            return Err(Problem::at(
                ProblemKind::InvalidRequest,
                "/options/max_quads",
                "must be at least 1",
            ));
        }
        if !matches!(o.order, None | Some(1 | 2)) {
            return Err(Problem::at(
                ProblemKind::InvalidRequest,
                "/options/order",
                "must be 1 or 2",
            ));
        }
        let sizes = o
            .sizes
            .iter()
            .flatten()
            .enumerate()
            .map(|(i, e)| size_request(i, e))
            .collect::<Result<Vec<_>>>()?;
        Ok(MeshSettings {
            sizes,
            target_edge_length: o.target_edge_length,
            corner_angle_deg,
            seed: o.seed.unwrap_or(DEFAULT_SEED),
            algorithm: o.algorithm.unwrap_or_default(),
            steps_mode: o.steps_mode.unwrap_or(StepsMode::Optimize),
            max_quads: o
                .max_quads
                .map_or(server_max_quads, |m| m.min(server_max_quads)),
            max_quads_text: quad_limit_text(o.max_quads, server_max_quads, cap_origin),
            deadline_ms: o.deadline_ms,
            format: o.format,
            element: o.element.unwrap_or_default(),
            order: o.order.unwrap_or(1),
        })
    }
}

/// `max_quads = N` and its origin: the request's own limit, or the cap and what the request asked for.
fn quad_limit_text(asked: Option<u64>, cap: u64, cap_origin: &str) -> String {
    match asked {
        Some(m) if m <= cap => format!("max_quads = {m} (options.max_quads)"),
        Some(m) => format!(
            "max_quads = {cap}, {cap_origin}, below the {m} that options.max_quads asked for"
        ),
        None => format!("max_quads = {cap}, {cap_origin}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn req(options: serde_json::Value) -> MeshRequest {
        serde_json::from_value(serde_json::json!({
            "geometry": {"type": "polygon", "outer": [[0, 0], [1, 0], [0, 1]]},
            "options": options
        }))
        .expect("request")
    }

    #[test]
    fn defaults_fill_in_and_the_server_caps_max_quads() {
        let s = MeshSettings::resolve(&req(serde_json::json!({"max_quads": 10_000_000})), 250_000)
            .expect("valid");
        assert_eq!(s.corner_angle_deg, DEFAULT_CORNER_ANGLE_DEG);
        assert_eq!(s.seed, DEFAULT_SEED);
        assert_eq!(s.algorithm, Algorithm::Quadcover);
        assert_eq!(s.steps_mode, StepsMode::Optimize);
        assert_eq!(s.max_quads, 250_000);
        assert!(
            s.max_quads_text.contains("--max-quads") && s.max_quads_text.contains("10000000"),
            "{}",
            s.max_quads_text
        );
        assert_eq!(s.target_edge_length, None);
        assert_eq!((s.element, s.order), (Element::PlaneStrain, 1));
    }

    #[test]
    fn each_bad_option_is_named() {
        for (o, pointer) in [
            (
                serde_json::json!({"target_edge_length": -1.0}),
                "/options/target_edge_length",
            ),
            (
                serde_json::json!({"corner_angle_deg": 180.0}),
                "/options/corner_angle_deg",
            ),
            (
                serde_json::json!({"deadline_ms": 0}),
                "/options/deadline_ms",
            ),
            (serde_json::json!({"max_quads": 0}), "/options/max_quads"),
            (serde_json::json!({"order": 3}), "/options/order"),
            (
                serde_json::json!({"sizes": [{"at": [0, 0], "size": 1}, {"curve": "outer", "size": 0}]}),
                "/options/sizes/1/size",
            ),
            (
                serde_json::json!({"sizes": [{"at": [0, 0], "curve": "outer", "size": 1}]}),
                "/options/sizes/0",
            ),
            (
                serde_json::json!({"sizes": [{"size": 1}]}),
                "/options/sizes/0",
            ),
            (
                serde_json::json!({"sizes": [{"at": [0, 0], "size": 1, "radius": -1}]}),
                "/options/sizes/0/radius",
            ),
            (
                serde_json::json!({"sizes": [{"at": [0, 0], "size": 1, "grading": 0.01}]}),
                "/options/sizes/0/grading",
            ),
        ] {
            let e = MeshSettings::resolve(&req(o), 100).expect_err("refused");
            assert_eq!(e.errors[0].pointer, pointer);
        }
    }
}
