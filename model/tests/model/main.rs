//! The model crate's integration tests in one binary (one link instead of four).

mod bundled;
mod drag;
mod harmonic;
mod oracles;
mod orbits;
