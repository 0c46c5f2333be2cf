//! Text `.cih` headers: a header or a named error, never a panic.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let _ = beamscope::footage::photron::parse_cih_text(std::path::Path::new("fuzz.cih"), &text);
});
