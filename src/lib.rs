//! quadmesh: all-quad meshes of 2D CAD sections.
//!
//! Read bottom-up: `problem` and `budget` (errors, deadline), `request` (the API's data), `mesh` (geometry and the
//! two mesh types), `input` (validation, triangulation), `quadcover` (the stages of the method), `multi`
//! (multi-geometry data the stages take), `baseline` (tri-split), `quality`, `pipeline` (the one call the CLI and
//! the service share), `io` (writers), `service` (HTTP), `simloop` (mesh → solver → re-mesh, the CLI's), `bench`.
#![allow(clippy::needless_range_loop)]
pub mod baseline;
pub mod bench;
pub mod budget;
pub mod input;
pub mod io;
pub mod mesh;
pub mod multi;
pub mod pipeline;
pub mod problem;
pub mod quadcover;
pub mod quality;
pub mod request;
pub mod service;
pub mod simloop;
