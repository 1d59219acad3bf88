//! The API's data: what a client sends and what it gets back (serde + utoipa schemas).

pub mod types;

pub use types::*;
