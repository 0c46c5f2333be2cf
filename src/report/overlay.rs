//! Overlay videos of one run: every frame of the footage with the extracted centreline
//! (red) and the model's shape at the frame's base phase (green) drawn on it, anchored at
//! the frame's measured root; and a side-by-side variant with the two shapes drawn in the
//! clamp's frame beside the footage. Frames are streamed from the footage one at a time and
//! written through OpenCV's video writer (MPEG-4 part 2 in MP4, for viewing) at a chosen
//! playback rate; the recording rate is not the playback rate.

use super::figures::ImageFrame;
use super::tables::ShapePeriod;
use crate::extract::files::Outputs;
use crate::footage::video::{Codec, VideoWriter};
use crate::records::read_shapes_csv;
use anyhow::Context;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

const RED: [u8; 3] = [40, 40, 230];
const GREEN: [u8; 3] = [40, 190, 40];
const GRID: [u8; 3] = [215, 215, 215];
const AXIS: [u8; 3] = [120, 120, 120];

/// A BGR canvas with the few strokes the overlays need.
struct Canvas {
    w: usize,
    h: usize,
    bgr: Vec<u8>,
}

impl Canvas {
    fn new(w: usize, h: usize, fill: u8) -> Self {
        Canvas {
            w,
            h,
            bgr: vec![fill; w * h * 3],
        }
    }

    fn disk(&mut self, c: [f64; 2], r: f64, colour: [u8; 3]) {
        let (x0, x1) = ((c[0] - r).floor() as i64, (c[0] + r).ceil() as i64);
        let (y0, y1) = ((c[1] - r).floor() as i64, (c[1] + r).ceil() as i64);
        for y in y0.max(0)..=y1.min(self.h as i64 - 1) {
            for x in x0.max(0)..=x1.min(self.w as i64 - 1) {
                let (dx, dy) = (x as f64 - c[0], y as f64 - c[1]);
                if dx * dx + dy * dy <= r * r {
                    let i = (y as usize * self.w + x as usize) * 3;
                    self.bgr[i..i + 3].copy_from_slice(&colour);
                }
            }
        }
    }

    fn polyline(&mut self, pts: &[[f64; 2]], r: f64, colour: [u8; 3]) {
        for w in pts.windows(2) {
            let (a, b) = (w[0], w[1]);
            let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
            let steps = (len / 0.5).ceil().max(1.0) as usize;
            for s in 0..=steps {
                let t = s as f64 / steps as f64;
                self.disk(
                    [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])],
                    r,
                    colour,
                );
            }
        }
    }

    /// Pastes another canvas with its top-left corner at column `x0`.
    fn paste(&mut self, other: &Canvas, x0: usize) {
        for y in 0..other.h.min(self.h) {
            let n = other.w.min(self.w.saturating_sub(x0));
            let src = &other.bgr[y * other.w * 3..(y * other.w + n) * 3];
            let d = (y * self.w + x0) * 3;
            self.bgr[d..d + n * 3].copy_from_slice(src);
        }
    }
}

fn shape_in_image(ifr: &ImageFrame, shape: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let n = shape.len();
    (0..n).map(|k| ifr.to_image(k, n, shape[k])).collect()
}

/// The clamp-frame panel: x/L upward, w/L to the right, a grid every 0.25 L.
fn shape_panel(size: usize, measured: Option<&[[f64; 2]]>, model: Option<&[[f64; 2]]>) -> Canvas {
    let mut c = Canvas::new(size, size, 255);
    let scale = size as f64 / 2.3;
    let origin = [size as f64 / 2.0, size as f64 * 0.8];
    let at = |w: f64, x: f64| [origin[0] + w * scale, origin[1] - x * scale];
    for i in -4..=4 {
        let v = i as f64 * 0.25;
        c.polyline(&[at(v, -0.3), at(v, 1.1)], 0.3, GRID);
        c.polyline(&[at(-1.1, v), at(1.1, v)], 0.3, GRID);
    }
    c.polyline(&[at(0.0, -0.3), at(0.0, 1.1)], 0.5, AXIS);
    c.polyline(&[at(-1.1, 0.0), at(1.1, 0.0)], 0.5, AXIS);
    let lab = |s: &[[f64; 2]]| -> Vec<[f64; 2]> {
        let n = s.len();
        s.iter()
            .enumerate()
            .map(|(k, p)| at(p[0], k as f64 / (n.max(2) - 1) as f64 + p[1]))
            .collect()
    };
    if let Some(m) = model {
        c.polyline(&lab(m), 1.5, GREEN);
    }
    if let Some(m) = measured {
        for p in lab(m) {
            c.disk(p, 2.2, RED);
        }
    }
    c
}

/// Writes `<dir>/<name>.overlay.mp4` and `<dir>/<name>.side_by_side.mp4`.
pub fn write_overlays(
    footage: &Path,
    outputs: &Outputs,
    model: Option<&ShapePeriod>,
    dir: &Path,
    name: &str,
    playback_fps: f64,
) -> anyhow::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let summary = super::read_json(&outputs.summary_json)?;
    let shapes: HashMap<usize, Vec<[f64; 2]>> = read_shapes_csv(&outputs.shapes_csv)?
        .into_iter()
        .map(|s| (s.frame, s.stations))
        .collect();
    let roots: HashMap<usize, [f64; 2]> = super::read_roots(&outputs.root_px_csv)?
        .into_iter()
        .filter_map(|(f, r)| Some((f, r?)))
        .collect();
    let phase_of = super::base_phase(&summary);
    let mut src = crate::footage::open(footage)?;
    let info = src.info().clone();
    let fps = summary["recording_rate_hz"]
        .as_f64()
        .or(info.recording_rate_hz)
        .context("no recording rate for the overlay's phases")?;
    // even sizes: MPEG-4 encoders refuse odd ones
    let (w, h) = (info.width & !1, info.height & !1);
    let panel = h;
    let overlay_path = dir.join(format!("{name}.overlay.mp4"));
    let side_path = dir.join(format!("{name}.side_by_side.mp4"));
    let mut overlay = VideoWriter::create(&overlay_path, Codec::Mp4v, playback_fps, w, h, true)?;
    let mut side = VideoWriter::create(&side_path, Codec::Mp4v, playback_fps, w + panel, h, true)?;
    // one contrast stretch for the whole video, from the first frame
    let first = src.read_frame(0)?.to_unit_f32();
    let mut sorted = first.clone();
    sorted.sort_by(|a, b| a.total_cmp(b));
    let lo = sorted[sorted.len() / 100];
    let hi = sorted[sorted.len() * 99 / 100].max(lo + 1e-6);
    for index in 0..info.frames {
        let grey = if index == 0 {
            first.clone()
        } else {
            src.read_frame(index)?.to_unit_f32()
        };
        let mut c = Canvas::new(w, h, 0);
        for y in 0..h {
            for x in 0..w {
                let v = ((grey[y * info.width + x] - lo) / (hi - lo)).clamp(0.0, 1.0);
                let b = (v * 255.0) as u8;
                let i = (y * w + x) * 3;
                c.bgr[i..i + 3].copy_from_slice(&[b, b, b]);
            }
        }
        let measured = shapes.get(&index);
        let model_shape = match (model, phase_of) {
            (Some(m), Some((f, phi))) => {
                let t = index as f64 / fps;
                m.at((f * t + phi / std::f64::consts::TAU).rem_euclid(1.0))
            }
            _ => None,
        };
        if let Some(ifr) = roots
            .get(&index)
            .and_then(|&r| super::image_frame(&summary, r))
        {
            if let Some(m) = &model_shape {
                c.polyline(&shape_in_image(&ifr, m), 1.0, GREEN);
            }
            if let Some(s) = measured {
                for p in shape_in_image(&ifr, s) {
                    c.disk(p, 1.6, RED);
                }
            }
        }
        overlay.write(&c.bgr)?;
        let mut both = Canvas::new(w + panel, h, 255);
        both.paste(&c, 0);
        let right = shape_panel(
            panel,
            measured.map(|v| v.as_slice()),
            model_shape.as_deref(),
        );
        both.paste(&right, w);
        side.write(&both.bgr)?;
    }
    overlay.finish()?;
    side.finish()?;
    Ok(vec![overlay_path, side_path])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strokes_stay_inside_the_canvas_and_land_where_asked() {
        let mut c = Canvas::new(20, 10, 0);
        c.polyline(&[[-5.0, 5.0], [30.0, 5.0]], 1.0, [1, 2, 3]);
        c.disk([100.0, 100.0], 3.0, [9, 9, 9]);
        let at = |x: usize, y: usize| &c.bgr[(y * 20 + x) * 3..(y * 20 + x) * 3 + 3];
        assert_eq!(at(10, 5), &[1, 2, 3]);
        assert_eq!(at(10, 0), &[0, 0, 0]);
        assert!(!c.bgr.contains(&9));
    }
}
