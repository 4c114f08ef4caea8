//! culdesac: a deterministic simulator of a Pioneer P3-DX and the genetic-fuzzy
//! way-finding navigator of Motlagh et al., with GA tuning and an HTTP service.

pub mod store;
