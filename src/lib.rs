//! beamscope: high-speed footage of base-excited cantilevers in; centrelines, frequency
//! responses and calibrated models out.
//!
//! Stages, each a folder that talks to the next through plain data types:
//! [`footage`] (camera files → streamed grey frames) → extract → experiment → calibrate →
//! report; the theory comes from the `beamscope-model` crate. [`cli`] holds one module
//! per subcommand; [`io`] the atomic file writes every stage uses.

pub mod cli;
pub mod footage;
pub mod io;
pub mod records;
pub mod synth;
