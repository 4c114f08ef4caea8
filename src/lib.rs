//! culdesac: a deterministic simulator of a Pioneer P3-DX and the
//! genetic-fuzzy way-finding navigator of Motlagh, Tang, Ismail and Samin,
//! with GA tuning, baselines and an HTTP service.
//!
//! The crate is a pure, synchronous core — [`geometry`], [`world`],
//! [`robot`], [`scenario`], [`fuzzy`], [`nav`], [`sim`], [`builtin`],
//! [`render`], [`ga`] — with adapters around it: [`store`] (SQLite, the job
//! queue), [`jobs`] (workers), [`api`] (HTTP) and [`app`] (running them). The core does no
//! I/O, reads no clock and uses no global randomness; see `ARCHITECTURE.md`
//! for the invariants.

pub mod api;
pub mod app;
pub mod builtin;
pub mod compare;
pub mod config;
pub mod fll;
pub mod fuzzy;
pub mod ga;
pub mod geometry;
pub mod import;
pub mod jobs;
pub mod keys;
pub mod metrics;
pub mod nav;
pub mod render;
pub mod retention;
pub mod robot;
pub mod scenario;
pub mod shortest;
pub mod sim;
pub mod store;
pub mod tuning;
pub mod validation;
pub mod world;
