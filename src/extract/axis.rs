//! The rest axis: the direction of the undeformed beam in the image, and +w across it.
//!
//! It comes from the clamp block's midline (the camera may be rolled, so the image's
//! vertical is never assumed): first from a sample of frames spread over the recording
//! (a video's first frames), before tracking, so that every frame is tracked in the right frame; then, once every
//! frame's midline has been measured during tracking, from all of them.

use super::clamp::ClampGeometry;
use super::image::{Image, Rect};
use super::{ExtractError, Setup};
use crate::footage::FrameSource;

/// Frames of the recording the first estimate of the axis is taken from.
const BLOCK_SAMPLE_FRAMES: usize = 64;

/// Frames of a video's first estimate: its first frames, read in order (a spread sample
/// would cost a seek a frame).
const BLOCK_PREFIX_FRAMES: usize = 16;

/// How the first estimate of the axis was made: the frames whose block midline was
/// measured, and the spread of their directions (degrees, robust σ).
#[derive(Debug, Clone, Copy, Default)]
pub struct BlockSample {
    pub frames: usize,
    pub spread_deg: f64,
}

/// Sets the setup's axis from the clamp's midline in up to 64 frames spread over the
/// recording, or a video's first 16. The block is followed from frame to frame, so each
/// frame's window is right. Without a block (a root given as a hint) nothing is sampled.
pub fn axis_from_block_sample(
    src: &mut dyn FrameSource,
    su: &mut Setup,
) -> Result<BlockSample, ExtractError> {
    let Some(block_half_width_px) = su.clamp.block.as_ref().map(|b| b.half_width_px) else {
        return Ok(BlockSample::default());
    };
    let (width, height, frames) = (src.info().width, src.info().height, src.info().frames);
    let reference_frame = src.read_frame(su.frame)?;
    let reference = Image::from_frame(&reference_frame);
    let mut frame = reference_frame.clone();
    let sample: Vec<usize> = if src.sequential() {
        (0..frames.min(BLOCK_PREFIX_FRAMES)).collect()
    } else {
        let step = (frames / BLOCK_SAMPLE_FRAMES).max(1);
        (0..frames)
            .step_by(step)
            .take(BLOCK_SAMPLE_FRAMES)
            .collect()
    };
    let mut dirs = Vec::new();
    let mut delta = 0.0;
    for i in sample {
        // only the block is looked at: its window, grown by what the three steps below
        // can follow it (each reaches at most the window's own half width further)
        let travel = 3.0 * (block_half_width_px + 12.0);
        let mut b = su.clamp.window(delta);
        b = [b[0] - travel, b[1] - travel, b[2] + travel, b[3] + travel];
        let r = Rect::around(b, 4.0, width, height);
        let r = if r.x1 > r.x0 && r.y1 > r.y0 {
            r
        } else {
            Rect::full(width, height)
        };
        match src.read_rows_into(i, r.y0..r.y1, &mut frame) {
            // a stream shorter than its estimate: the sample is what there is
            Err(crate::footage::FootageError::EndOfStream { .. }) => break,
            read => read?,
        }
        let img = Image::view(&frame, r);
        // follow the block in small steps: frames may be far apart in time
        for _ in 0..3 {
            if let Some(d) = su.clamp.base_displacement(&img, delta) {
                delta = d;
            }
        }
        if let Some(d) = su.clamp.midline_direction(&img, delta) {
            dirs.push(d);
        }
    }
    su.clamp.set_axis(&dirs, &reference);
    let axis = su.clamp.axis;
    let mut off: Vec<f64> = dirs
        .iter()
        .map(|d| (d[0] * axis[1] - d[1] * axis[0]).asin().to_degrees().abs())
        .collect();
    Ok(BlockSample {
        frames: dirs.len(),
        spread_deg: if off.is_empty() {
            f64::NAN
        } else {
            1.4826 * super::median(&mut off)
        },
    })
}

/// The rest axis from every tracked frame's clamp midline: the axis does not move, and a
/// sample of 64 frames left it 0.01° off (0.1 px at the tip). Kept as it is where fewer
/// than eight frames measured the midline.
pub fn axis_from_all_midlines(midlines: &[[f64; 2]], clamp: &mut ClampGeometry) {
    if midlines.len() < 8 {
        return;
    }
    let (sx, sy) = midlines
        .iter()
        .fold((0.0, 0.0), |a, d| (a.0 + d[0], a.1 + d[1]));
    let n = (sx * sx + sy * sy).sqrt();
    clamp.set_direction([sx / n, sy / n]);
}
