//! Footage streaming speed (`cargo run --release --example read_speed -- FOOTAGE`): reads
//! every frame whole (`read_frame`, a fresh frame each), then into one reused frame
//! (`read_rows_into`, all rows), then, where the format maps (8-bit MRAW), in place from
//! windows of 32 mapped frames with every byte of every frame summed (what extraction
//! does, less the measuring), and prints frames/s for each as JSON. Run it on a file in
//! the page cache (scripts/bench.sh does, for a rendered 1024x1024 8-bit MRAW).

use std::time::Instant;

fn main() -> anyhow::Result<()> {
    let path = std::env::args()
        .nth(1)
        .ok_or_else(|| anyhow::anyhow!("usage: read_speed FOOTAGE"))?;
    let mut source = beamscope::footage::open(std::path::Path::new(&path))?;
    let info = source.info().clone();
    let n = info.frames;
    anyhow::ensure!(n > 0, "{path}: no frames");
    let t = Instant::now();
    let mut checksum = 0u64;
    for i in 0..n {
        let f = source.read_frame(i)?;
        checksum = checksum.wrapping_add(f.index as u64);
    }
    let whole = n as f64 / t.elapsed().as_secs_f64();
    let mut frame = source.read_frame(0)?;
    let t = Instant::now();
    for i in 0..n {
        source.read_rows_into(i, 0..info.height, &mut frame)?;
    }
    let reused = n as f64 / t.elapsed().as_secs_f64();
    let t = Instant::now();
    let mut mapped = None;
    let mut start = 0;
    while start < n {
        let Some(window) = source.map_frames(start..(start + 32).min(n)) else {
            break;
        };
        let window = window?;
        for i in window.frames() {
            let px = window.bytes(i).expect("frame in its window");
            // every byte read, eight at a time (the frame size is a multiple of 8 here)
            let sum = px
                .chunks_exact(8)
                .map(|c| u64::from_le_bytes(c.try_into().expect("8 bytes")))
                .fold(0u64, u64::wrapping_add);
            checksum = checksum.wrapping_add(sum);
        }
        start = window.frames().end;
        mapped = Some(n as f64 / t.elapsed().as_secs_f64());
    }
    let mapped = mapped.map_or("null".to_string(), |m| format!("{m:.0}"));
    println!(
        "{{\"footage\": {:?}, \"width\": {}, \"height\": {}, \"frames\": {n}, \"read_frame_per_second\": {whole:.0}, \"read_rows_into_per_second\": {reused:.0}, \"mapped_read_in_place_per_second\": {mapped}, \"target_frames_per_second\": 5000, \"checksum\": {checksum}}}",
        path, info.width, info.height
    );
    Ok(())
}
