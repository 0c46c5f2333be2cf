//! Text `.cih` headers: a header or a named error, never a panic. The body is in `fuzz/bodies.rs`, which the corpus replay test shares.
#![no_main]
use libfuzzer_sys::fuzz_target;

#[path = "../bodies.rs"]
mod bodies;

fuzz_target!(|data: &[u8]| bodies::cih_text(data));
