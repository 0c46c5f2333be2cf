//! Footage streaming speed (`cargo run --release --example read_speed -- FOOTAGE`): reads
//! every frame whole (`read_frame`, a fresh frame each) and then into one reused frame
//! (`read_rows_into`, all rows), and prints frames/s for each as JSON. Run it on a file in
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
    println!(
        "{{\"footage\": {:?}, \"width\": {}, \"height\": {}, \"frames\": {n}, \"read_frame_per_second\": {whole:.0}, \"read_rows_into_per_second\": {reused:.0}, \"target_frames_per_second\": 5000, \"checksum\": {checksum}}}",
        path, info.width, info.height
    );
    Ok(())
}
