//! `.cihx` headers, plain XML or wrapped in the binary form newer software writes.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = beamscope::footage::photron::parse_cihx(std::path::Path::new("fuzz.cihx"), data);
});
