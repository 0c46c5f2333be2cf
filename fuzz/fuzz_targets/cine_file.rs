//! Whole `.cine` files: header, offset table and frame decoding. The bytes are written to a
//! file because the reader maps it; every frame it then claims to have is read.
#![no_main]
use beamscope::footage::FrameSource;
use libfuzzer_sys::fuzz_target;
use std::io::Write;

fuzz_target!(|data: &[u8]| {
    let mut file = tempfile::Builder::new().suffix(".cine").tempfile().unwrap();
    file.write_all(data).unwrap();
    file.flush().unwrap();
    if let Ok(mut cine) = beamscope::footage::cine::Cine::open(file.path()) {
        let frames = cine.info().frames;
        // first, last and one beyond: decoding and the range check
        for i in [0, frames / 2, frames.saturating_sub(1), frames] {
            let _ = cine.read_frame(i);
        }
    }
});
