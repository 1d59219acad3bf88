//! The API's data: what a client sends (`types`), what it gets back (`answer`, `diagnostics`), how a body is read
//! (`parse`), the rules of named boundary groups (`groups`) and the one resolved set of options with every default (`settings`).

pub mod answer;
pub mod diagnostics;
pub mod groups;
pub mod parse;
pub mod settings;
pub mod sizes;
pub mod types;

pub use answer::*;
pub use parse::parse_request;
pub use settings::MeshSettings;
pub use types::*;
