//! Every integration test of the `beamscope` crate, in one binary: each test binary links
//! the whole crate, and linking is most of what a test build costs. One module a stage,
//! plus the end-to-end experiment.

mod boundaries;
mod calibrate;
mod experiment;
mod extract;
mod footage;
mod free_end;
mod fuzz_corpus;
mod hardening;
mod header_mutations;
mod real_footage;
mod report_checks;
mod rest_axis;
mod setups;
mod synth;
mod video;
