//! After extraction: boundary quad vertices onto the input polyline (`boundary_fit`), quad chords split where a
//! boundary edge still cuts across the input (`refine`), quality-monotone smoothing (`smooth`).

pub mod boundary_fit;
pub mod refine;
pub mod smooth;
