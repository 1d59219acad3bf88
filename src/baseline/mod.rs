//! The baseline mesher and last resort: every triangle split into three quads.

pub mod tri_split;
