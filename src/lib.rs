//! beamscope: high-speed footage of base-excited cantilevers in; centrelines, frequency
//! responses and calibrated models out.
//!
//! Stages, each a folder that talks to the next through plain data types:
//! [`footage`] (camera files → streamed grey frames) → extract → experiment → calibrate →
//! report; the theory comes from the `beamscope-model` crate. [`cli`] holds one module
//! per subcommand; [`io`] the atomic file writes every stage uses.

// Image kernels index parallel arrays (kernel taps, rows, pixels) with one counter;
// iterator chains over zipped slices would hide the formulas they implement.
#![allow(clippy::needless_range_loop)]

pub mod bundled;
pub mod calibrate;
pub mod cli;
pub mod experiment;
pub mod extract;
pub mod footage;
pub mod io;
pub mod minimise;
pub mod records;
pub mod report;
pub mod results;
pub mod special;
pub mod synth;
