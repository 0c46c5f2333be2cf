//! A Photron header with its `.mraw`: the header's claims against the raw file's size
//! (truncation, contradiction), whole and partial frame reads and mapped windows.
//! Input: one byte choosing `.cihx` or `.cih`, two bytes of header length, the header, then
//! the raw bytes.
#![no_main]
use beamscope::footage::FrameSource;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if data.len() < 3 {
        return;
    }
    let ext = if data[0] % 2 == 0 { "cihx" } else { "cih" };
    let len = (u16::from_le_bytes([data[1], data[2]]) as usize).min(data.len() - 3);
    let (header, raw) = data[3..].split_at(len);
    let dir = tempfile::tempdir().unwrap();
    let stem = dir.path().join("f");
    std::fs::write(stem.with_extension(ext), header).unwrap();
    std::fs::write(stem.with_extension("mraw"), raw).unwrap();
    let Ok(mut mraw) = beamscope::footage::photron::Mraw::open(&stem.with_extension("mraw")) else {
        return;
    };
    let (frames, height) = (mraw.info().frames, mraw.info().height);
    for i in [0, frames.saturating_sub(1), frames] {
        if let Ok(mut f) = mraw.read_frame(i) {
            let _ = mraw.read_rows_into(i, height / 3..height, &mut f);
        }
    }
    if let Some(Ok(w)) = mraw.map_frames(0..frames.min(2)) {
        let _ = w.pixels(0).map(|p| p.len());
    }
});
