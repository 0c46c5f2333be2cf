//! Extraction on arbitrary pixels: no panic on any frame content. The body is in `fuzz/bodies.rs`, which the corpus replay test shares.
#![no_main]
use libfuzzer_sys::fuzz_target;

#[path = "../bodies.rs"]
mod bodies;

fuzz_target!(|data: &[u8]| bodies::extract_frames(data));
