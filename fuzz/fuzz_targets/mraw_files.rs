//! A Photron header with its `.mraw` (input: kind byte, header length, header, raw bytes). The body is in `fuzz/bodies.rs`, which the corpus replay test shares.
#![no_main]
use libfuzzer_sys::fuzz_target;

#[path = "../bodies.rs"]
mod bodies;

fuzz_target!(|data: &[u8]| bodies::mraw_files(data));
