//! Overlay videos of one run: every frame of the footage with the extracted centreline
//! (red) and the model's shape at the frame's base phase (green) drawn on it, anchored at
//! the frame's measured root; and a side-by-side variant with the two shapes drawn in the
//! clamp's frame beside the footage. Frames are streamed from the footage one at a time,
//! captioned with their number, time and the legend, and written through OpenCV's video
//! writer in what a browser's `<video>` plays (H.264 in MP4, else VP9 in WebM) at a chosen
//! playback rate; the recording rate is not the playback rate.

use super::figures::ImageFrame;
use super::tables::ShapePeriod;
use crate::extract::files::Outputs;
use crate::footage::video::{Codec, VideoWriter};
use crate::records::shapes_in;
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
        c.polyline(&[at(v, -0.3), at(v, 1.1)], 0.55, GRID);
        c.polyline(&[at(-1.1, v), at(1.1, v)], 0.55, GRID);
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

/// The largest side of an overlay's footage panel, px: a size a web page shows whole and
/// a browser decodes at once. Larger footage is scaled down.
const OVERLAY_MAX_SIDE_PX: usize = 640;

/// Height of the caption strip drawn on each frame, px.
const CAPTION_PX: usize = 22;

/// What an overlay writer needs beside the frames.
pub struct OverlaySettings<'a> {
    /// Playback rate, frames per second (not the recording rate).
    pub playback_fps: f64,
    /// The video helper program (None: found as usual).
    pub helper: Option<&'a Path>,
}

/// Opens a writer for `<dir>/<name>.<suffix>.<ext>` in the first codec a browser plays
/// that this system can encode: H.264 in MP4, else VP9 in WebM.
fn browser_video(
    dir: &Path,
    name: &str,
    suffix: &str,
    size: (usize, usize),
    settings: &OverlaySettings,
) -> anyhow::Result<(VideoWriter, PathBuf)> {
    let mut refusals = Vec::new();
    for codec in [Codec::H264, Codec::Vp9] {
        let path = dir.join(format!("{name}.{suffix}.{}", codec.extension()));
        match VideoWriter::create_using(
            settings.helper,
            &path,
            codec,
            settings.playback_fps,
            size,
            true,
        ) {
            Ok(w) => return Ok((w, path)),
            Err(e) => refusals.push(e.to_string()),
        }
    }
    anyhow::bail!(
        "no encoder a browser plays (H.264, VP9) could be opened: {}",
        refusals.join("; ")
    )
}

/// The grey frame smoothed (a [1 2 1]/4 kernel each way: the camera's pixel noise, which
/// costs an encoder most of its bits, is not what an overlay shows), resampled bilinearly to
/// `ow`×`oh` and contrast-stretched to [lo, hi].
fn panel_pixels(
    grey: &[f32],
    (w, h): (usize, usize),
    (ow, oh): (usize, usize),
    (lo, hi): (f32, f32),
) -> Canvas {
    let mut c = Canvas::new(ow, oh, 0);
    let grey = &smoothed(grey, w, h);
    let (sx, sy) = (w as f64 / ow as f64, h as f64 / oh as f64);
    for y in 0..oh {
        let fy = ((y as f64 + 0.5) * sy - 0.5).clamp(0.0, (h - 1) as f64);
        let (y0, ty) = (fy.floor() as usize, (fy - fy.floor()) as f32);
        let y1 = (y0 + 1).min(h - 1);
        for x in 0..ow {
            let fx = ((x as f64 + 0.5) * sx - 0.5).clamp(0.0, (w - 1) as f64);
            let (x0, tx) = (fx.floor() as usize, (fx - fx.floor()) as f32);
            let x1 = (x0 + 1).min(w - 1);
            let top = grey[y0 * w + x0] * (1.0 - tx) + grey[y0 * w + x1] * tx;
            let bottom = grey[y1 * w + x0] * (1.0 - tx) + grey[y1 * w + x1] * tx;
            let v = ((top * (1.0 - ty) + bottom * ty - lo) / (hi - lo)).clamp(0.0, 1.0);
            let b = (v * 255.0) as u8;
            let i = (y * ow + x) * 3;
            c.bgr[i..i + 3].copy_from_slice(&[b, b, b]);
        }
    }
    c
}

fn smoothed(grey: &[f32], w: usize, h: usize) -> Vec<f32> {
    let pass = |src: &[f32], step: usize, len: usize| -> Vec<f32> {
        let mut out = src.to_vec();
        for (i, o) in out.iter_mut().enumerate() {
            let k = (i / step) % len;
            let a = if k > 0 { src[i - step] } else { src[i] };
            let b = if k + 1 < len { src[i + step] } else { src[i] };
            *o = 0.25 * a + 0.5 * src[i] + 0.25 * b;
        }
        out
    };
    // along rows (neighbours a column apart; the row restarts every w), then along columns
    pass(&pass(grey, 1, w), w, h)
}

/// Draws `text` in white on a dark strip across the top of `c`, with the legend's marks:
/// a red dot for the measured centreline, a green line for the model.
fn caption(c: &mut Canvas, text: &str, legend: bool) {
    use plotters::prelude::{BitMapBackend, Circle, IntoDrawingArea, IntoFont, PathElement};
    use plotters::prelude::{Color, RGBColor, Text, WHITE};
    super::plot::register_font();
    let (w, h) = (c.w, CAPTION_PX.min(c.h));
    let mut rgb = vec![24u8; w * h * 3];
    {
        let area = BitMapBackend::with_buffer(&mut rgb, (w as u32, h as u32)).into_drawing_area();
        let font = (super::plot::FAMILY, 14).into_font().color(&WHITE);
        let _ = area.draw(&Text::new(text.to_string(), (6, 4), font.clone()));
        if legend && w > 330 {
            let x = w as i32 - 200;
            let red = RGBColor(RED[2], RED[1], RED[0]);
            let green = RGBColor(GREEN[2], GREEN[1], GREEN[0]);
            let _ = area.draw(&Circle::new((x, 11), 4, red.filled()));
            let _ = area.draw(&Text::new("measured", (x + 8, 4), font.clone()));
            let _ = area.draw(&PathElement::new(
                vec![(x + 84, 11), (x + 104, 11)],
                green.stroke_width(3),
            ));
            let _ = area.draw(&Text::new("model", (x + 110, 4), font));
        }
        let _ = area.present();
    }
    for (i, px) in rgb.chunks_exact(3).enumerate() {
        c.bgr[i * 3..i * 3 + 3].copy_from_slice(&[px[2], px[1], px[0]]);
    }
}

/// Writes `<dir>/<name>.overlay.<ext>` and `<dir>/<name>.side_by_side.<ext>` (H.264 in MP4,
/// or VP9 in WebM where no H.264 encoder is installed), every frame captioned with its
/// number, its time and the legend, the footage scaled to at most 640 px a side.
pub fn write_overlays(
    footage: &Path,
    outputs: &Outputs,
    model: Option<&ShapePeriod>,
    dir: &Path,
    name: &str,
    settings: &OverlaySettings,
) -> anyhow::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let summary = super::read_json(&outputs.summary_json)?;
    // the shapes are read as the frames are drawn, both in frame order
    let mut shapes = shapes_in(&outputs.shapes_csv)?.peekable();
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
    let frames = summary["frames"]
        .as_u64()
        .map_or(info.frames, |n| n as usize);
    let scale = (OVERLAY_MAX_SIDE_PX as f64 / info.width.max(info.height) as f64).min(1.0);
    // even sizes: H.264 and VP9 in 4:2:0 refuse odd ones
    let even = |v: usize| ((v as f64 * scale).round() as usize).max(2) & !1;
    let (w, h) = (even(info.width), even(info.height));
    let panel = h;
    let (mut overlay, overlay_path) = browser_video(dir, name, "overlay", (w, h), settings)?;
    let (mut side, side_path) = browser_video(dir, name, "side_by_side", (w + panel, h), settings)?;
    // one contrast stretch for the whole video, from the first frame
    let first = src.read_frame(0)?.to_unit_f32();
    let mut sorted = first.clone();
    sorted.sort_by(|a, b| a.total_cmp(b));
    let lo = sorted[sorted.len() / 100];
    let hi = sorted[sorted.len() * 99 / 100].max(lo + 1e-6);
    // image pixels to overlay pixels
    let (kx, ky) = (w as f64 / info.width as f64, h as f64 / info.height as f64);
    let to_panel = |pts: Vec<[f64; 2]>| -> Vec<[f64; 2]> {
        pts.into_iter()
            .map(|p| [(p[0] + 0.5) * kx - 0.5, (p[1] + 0.5) * ky - 0.5])
            .collect()
    };
    for index in 0..frames {
        let grey = if index == 0 {
            first.clone()
        } else {
            match src.read_frame(index) {
                Ok(f) => f.to_unit_f32(),
                // the stream ended before its estimate: the video ends there too
                Err(crate::footage::FootageError::EndOfStream { .. }) => break,
                Err(e) => return Err(e.into()),
            }
        };
        let mut c = panel_pixels(&grey, (info.width, info.height), (w, h), (lo, hi));
        while shapes
            .next_if(|s| s.as_ref().is_ok_and(|s| s.frame < index))
            .is_some()
        {}
        let measured = match shapes.next_if(|s| s.as_ref().map_or(true, |s| s.frame == index)) {
            Some(s) => Some(s?.stations),
            None => None,
        };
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
                c.polyline(&to_panel(shape_in_image(&ifr, m)), 1.0, GREEN);
            }
            if let Some(s) = &measured {
                for p in to_panel(shape_in_image(&ifr, s)) {
                    c.disk(p, 1.6, RED);
                }
            }
        }
        let label = format!("frame {index}   t = {:.4} s", index as f64 / fps);
        caption(&mut c, &label, w > 330);
        overlay.write(&c.bgr)?;
        let mut both = Canvas::new(w + panel, h, 255);
        both.paste(&c, 0);
        let mut right = shape_panel(panel, measured.as_deref(), model_shape.as_deref());
        caption(&mut right, "clamp frame: x/L up, w/L right", true);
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

    #[test]
    fn captions_carry_text_and_the_legend_and_panels_keep_where_things_are() {
        let mut c = Canvas::new(400, 40, 128);
        caption(&mut c, "frame 12   t = 0.0075 s", true);
        let px = |x: usize, y: usize| &c.bgr[(y * 400 + x) * 3..(y * 400 + x) * 3 + 3];
        let strip: Vec<&[u8]> = (0..CAPTION_PX)
            .flat_map(|y| (0..400).map(move |x| (x, y)))
            .map(|(x, y)| px(x, y))
            .collect();
        assert!(
            strip.iter().any(|p| p.iter().all(|&v| v > 200)),
            "white text"
        );
        assert!(
            strip.iter().any(|p| p[2] > 150 && p[1] < 100),
            "the red legend dot"
        );
        assert!(
            strip.iter().any(|p| p[1] > 120 && p[2] < 100),
            "the green key"
        );
        assert_eq!(px(10, 30), &[128, 128, 128], "below the strip untouched");
        // a bright square at (30..40, 10..20) of 100×50, halved: at (15..20, 5..10)
        let mut grey = vec![0.0f32; 100 * 50];
        for y in 10..20 {
            for x in 30..40 {
                grey[y * 100 + x] = 1.0;
            }
        }
        let p = panel_pixels(&grey, (100, 50), (50, 25), (0.0, 1.0));
        let at = |x: usize, y: usize| p.bgr[(y * 50 + x) * 3];
        assert!(at(17, 7) > 200 && at(5, 7) == 0 && at(17, 20) == 0);
    }
}
