//! The quadcover pipeline (docs/design.md §3–§7): cross field and topology (`field`), seamless map (`seamless`),
//! integer grid map (`quantize`), quad extraction (`extract`), post-processing of the quads (`post`).

pub mod extract;
pub mod field;
pub mod post;
pub mod quantize;
pub mod seamless;
