//! Seamless parametrisation (design.md §5): constraint elimination and the seamless map with reweighting.

pub mod constraints;
pub mod seamless;
pub mod untangle;
