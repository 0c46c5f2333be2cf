//! `beamscope synth`: footage of the shaker experiment with known truth, the yardstick of
//! every accuracy claim in beamscope.
//!
//! A [`Scene`] (TOML, [`scene`]) says what moves ([`motion`]: the model's periodic orbit at a level and
//! frequency, or prescribed shapes), how the camera sees it ([`Camera`], [`Optics`]) and
//! what to write. [`render`] draws each frame ([`raster`]), streams it to the chosen writer,
//! and writes the truth in the extract stage's own formats (`<stem>.truth.frames.csv`,
//! `<stem>.truth.shapes.csv`) and the resolved scene as JSON. Frames are rendered in
//! parallel in small batches; each frame's noise is seeded by (seed, frame), so the output
//! does not depend on the thread count.

pub mod evaluate;
pub mod experiment;
pub mod motion;
pub mod raster;
pub mod scene;
pub mod sweep;

pub use scene::*;

use crate::footage::cine::CineWriter;
use crate::footage::photron::MrawWriter;
use crate::footage::sequence::{write_image, ImageFormat};
use crate::footage::video::VideoWriter;
use crate::footage::{Frame, Pixels};
use crate::io::write_atomic;
use crate::records::{
    frames_csv, shapes_csv, FrameRecord, FrameStatus, ShapeRecord, SHAPE_STATIONS,
};
use anyhow::Context;
use beamscope_model::BeamGroups;
use motion::{Damping, ModelMotion, Motion, Prescribed};
use raster::{CoverageCanvas, NormalTable, Profile, Rng};
use rayon::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// What the render wrote and the derived numbers a reader of the scene needs.
#[derive(Debug, Clone, Serialize)]
pub struct RenderSummary {
    pub scene: Scene,
    #[serde(with = "crate::io::lossless_path")]
    pub footage: PathBuf,
    #[serde(with = "crate::io::lossless_path")]
    pub truth_frames: PathBuf,
    #[serde(with = "crate::io::lossless_path")]
    pub truth_shapes: PathBuf,
    pub clamp_root_px: [f64; 2],
    pub beam_up_unit_px: [f64; 2],
    pub w_positive_unit_px: [f64; 2],
    pub base_amplitude_mm: f64,
    pub beam_width_px: f64,
    /// Depth of the line's centre below (or above) the background, 8-bit DN.
    pub line_contrast_dn: f64,
    /// Noise σ at the background level, 8-bit DN.
    pub noise_dn: f64,
    pub model_peak_w_d: Option<f64>,
    pub model_peak_rotation_deg: Option<f64>,
    /// The lag of the orbit's tip w behind the base, degrees (a periodic orbit only).
    pub model_w_lag_deg: Option<f64>,
    pub frames_per_second_rendered: f64,
}

/// The beam a single scene renders: the reference beam's groups at the scene's length.
pub(crate) fn scene_groups(scene: &Scene) -> BeamGroups {
    let g = BeamGroups::reference();
    BeamGroups {
        length_m: scene.beam.length_mm * 1e-3,
        time_scale_s: (g.gamma * scene.beam.length_mm * 1e-3
            / beamscope_model::params::GRAVITY_M_S2)
            .sqrt(),
        ..g
    }
}

/// The drag group of the scene's strip in air at 1.204 kg/m³ with drag coefficient
/// `drag_cd` (the reference beam's density).
pub fn scene_drag_group(scene: &Scene, drag_cd: f64) -> f64 {
    beamscope_model::Beam {
        length_m: scene.beam.length_mm * 1e-3,
        thickness_m: scene.beam.thickness_mm * 1e-3,
        ..Default::default()
    }
    .drag_group(beamscope_model::params::AIR_DENSITY_KG_M3, drag_cd)
}

/// The scene's motion, solved (for a model scene) as the renderer uses it.
pub fn build_motion(scene: &Scene) -> anyhow::Result<Motion> {
    Ok(match &scene.motion {
        MotionSpec::Model {
            base_rms_g,
            f_hz,
            eta_d,
            sweep,
            modes,
            drag_cd,
        } => {
            let groups = scene_groups(scene);
            let a_z = groups.a_z_from_rms_g(*base_rms_g);
            let damping = Damping {
                eta_d: *eta_d,
                drag: scene_drag_group(scene, *drag_cd),
            };
            Motion::Model(Box::new(ModelMotion::solve(
                groups, a_z, damping, *f_hz, *sweep, *modes,
            )?))
        }
        MotionSpec::RingDown {
            tip_w_d,
            eta_d,
            modes,
            drag_cd,
        } => Motion::Model(Box::new(ring_down_motion(
            scene_groups(scene),
            scene,
            *tip_w_d,
            Damping {
                eta_d: *eta_d,
                drag: scene_drag_group(scene, *drag_cd),
            },
            *modes,
        )?)),
        MotionSpec::Prescribed {
            shape,
            base_amplitude_mm,
            base_frequency_hz,
        } => Motion::Prescribed {
            shape: *shape,
            base_amplitude_m: base_amplitude_mm * 1e-3,
            base_frequency_hz: *base_frequency_hz,
        },
    })
}

/// A ring-down long enough for the scene's frames (from its start time).
pub fn ring_down_motion(
    groups: BeamGroups,
    scene: &Scene,
    tip_w_d: f64,
    damping: Damping,
    modes: usize,
) -> anyhow::Result<ModelMotion> {
    let seconds = scene.start_time_s + scene.frames as f64 / scene.camera.fps;
    ModelMotion::ring_down(groups, damping, modes, seconds, tip_w_d)
}

/// Points of the beam in pixel coordinates at time t (clamp → tip), extended into the
/// clamp by a few pixels so the strip has no visible end there.
fn curve_px(scene: &Scene, motion: &Motion, t: f64, stations: usize) -> Vec<[f64; 2]> {
    let (up, wdir) = scene.directions();
    let root = scene.root_px();
    let scale = scene.beam.length_mm / scene.camera.mm_per_px;
    let base_px = motion.base_m(t) * 1e3 / scene.camera.mm_per_px;
    let c = motion.centreline(t, stations);
    let mut pts = Vec::with_capacity(stations + 1);
    let inside = 6.0;
    pts.push([
        root[0] + base_px * wdir[0] - inside * up[0],
        root[1] + base_px * wdir[1] - inside * up[1],
    ]);
    for k in 0..stations {
        let s = k as f64 / (stations - 1) as f64;
        let x = (s + c.u_d[k]) * scale;
        let w = c.w_d[k] * scale + base_px;
        pts.push([
            root[0] + x * up[0] + w * wdir[0],
            root[1] + x * up[1] + w * wdir[1],
        ]);
    }
    pts
}

struct Renderer<'a> {
    scene: &'a Scene,
    motion: &'a Motion,
    profile: Profile,
    pixel_profile: Option<std::sync::Arc<raster::PixelProfile>>,
    normals: NormalTable,
    hot: Vec<usize>,
    dead: Vec<usize>,
    /// background illumination (before flicker), per pixel
    illumination: Vec<f32>,
    /// the backdrop's level where it has folds (`optics.folds`), per pixel
    folds: Option<Vec<f32>>,
    /// the clutter's shading: a window-frame post by column, a bar by row
    clutter_columns: Vec<f32>,
    clutter_rows: Vec<f32>,
}

impl<'a> Renderer<'a> {
    fn new(scene: &'a Scene, motion: &'a Motion) -> Self {
        let (w, h) = (scene.camera.width, scene.camera.height);
        let o = &scene.optics;
        let mut rng = Rng::new(o.seed.wrapping_mul(31).wrapping_add(7));
        let at = |p: &[usize; 2]| (p[0] < w && p[1] < h).then(|| p[1] * w + p[0]);
        let hot = (0..o.hot_pixels)
            .map(|_| (rng.next_u64() % (w * h) as u64) as usize)
            .chain(o.hot_pixels_at.iter().filter_map(at))
            .collect();
        let dead = o.dead_pixels_at.iter().filter_map(at).collect();
        let (cx, cy) = (0.5 * w as f64, 0.5 * h as f64);
        let r2max = cx * cx + cy * cy;
        let mut illumination = vec![0.0f32; w * h];
        for y in 0..h {
            for x in 0..w {
                let (dx, dy) = (x as f64 - cx, y as f64 - cy);
                let v = (1.0 - o.vignette * (dx * dx + dy * dy) / r2max)
                    * (1.0 + o.gradient * (x as f64 / w as f64 - 0.5));
                illumination[y * w + x] = v as f32;
            }
        }
        // a cloth's soft pleats, slanted 20° from the columns: the backdrop's level only
        let folds = (o.folds > 0.0).then(|| {
            (0..w * h)
                .map(|i| {
                    let a = (i % w) as f64 * 0.94 + (i / w) as f64 * 0.34;
                    (1.0 + o.folds * (std::f64::consts::TAU * a / o.fold_period_px).cos()) as f32
                })
                .collect()
        });
        let profile = Profile::new(
            scene.beam.thickness_mm / scene.camera.mm_per_px,
            o.blur_sigma_px,
        );
        let ramp = |d: f64| {
            (0.5 * (1.0 + raster::erf(d / (o.blur_sigma_px.max(0.3) * std::f64::consts::SQRT_2))))
                as f32
        };
        let (clutter_x, clutter_y) = (0.12 * w as f64, 0.10 * h as f64);
        let clutter_columns = (0..w).map(|x| ramp(clutter_x - x as f64) * 0.6).collect();
        let clutter_rows = (0..h)
            .map(|y| ramp(8.0 - (y as f64 - clutter_y).abs()) * 0.4)
            .collect();
        Renderer {
            folds,
            clutter_columns,
            clutter_rows,
            scene,
            motion,
            pixel_profile: o
                .analytic_pixels
                .then(|| raster::PixelProfile::shared(&profile)),
            profile,
            normals: NormalTable::new(o.seed),
            hot,
            dead,
            illumination,
        }
    }

    /// The strip's free end as the optics draw it: flat, or capped by a half-disc as wide
    /// as the strip.
    fn end_drawing(&self) -> raster::EndDrawing {
        let s = self.scene;
        raster::EndDrawing {
            sigma_px: s.optics.blur_sigma_px,
            cap_radius_px: s
                .optics
                .round_end
                .then(|| 0.5 * s.beam.thickness_mm / s.camera.mm_per_px),
        }
    }

    /// Each segment's brightness under the front light's highlight (`optics.highlight`):
    /// 1 + gain·exp(−½((θ − θ₀)/w)²), θ the segment's angle from the rest axis towards +w,
    /// so the highlight slides along the strip as it bends.
    fn highlight_gains(&self, curve: &[[f64; 2]]) -> Option<Vec<f32>> {
        let h = self.scene.optics.highlight?;
        let (up, wdir) = self.scene.directions();
        Some(
            curve
                .windows(2)
                .map(|p| {
                    let d = [p[1][0] - p[0][0], p[1][1] - p[0][1]];
                    let along = d[0] * up[0] + d[1] * up[1];
                    let across = d[0] * wdir[0] + d[1] * wdir[1];
                    let theta = across.atan2(along).to_degrees();
                    let z = (theta - h.angle_deg) / h.width_deg;
                    (1.0 + h.gain * (-0.5 * z * z).exp()) as f32
                })
                .collect(),
        )
    }

    /// The block at the free end (`beam.tip_mass`), its near face on the end of `curve`
    /// and its length along the last segment's direction.
    fn tip_mass(&self, curve: &[[f64; 2]]) -> Option<raster::Rectangle> {
        let (s, n) = (self.scene, curve.len());
        let mass = s.beam.tip_mass?;
        let (end, before) = (curve[n - 1], curve[n - 2]);
        let (dx, dy) = (end[0] - before[0], end[1] - before[1]);
        let l = dx.hypot(dy).max(1e-12);
        let axis = [dx / l, dy / l];
        let half_len = 0.5 * mass.length_mm / s.camera.mm_per_px;
        Some(raster::Rectangle {
            centre: [end[0] + half_len * axis[0], end[1] + half_len * axis[1]],
            axis,
            half_len,
            half_width: 0.5 * mass.width_mm / s.camera.mm_per_px,
        })
    }

    /// The still line beside the beam (`optics.parallel_line_mm`), where the scene has one.
    fn draw_parallel_line(
        &self,
        canvas: &mut CoverageCanvas,
        root: [f64; 2],
        (up, wdir): ([f64; 2], [f64; 2]),
        stations: usize,
    ) {
        let (s, o) = (self.scene, &self.scene.optics);
        let Some(off_mm) = o.parallel_line_mm else {
            return;
        };
        let (off, l) = (
            off_mm / s.camera.mm_per_px,
            s.beam.length_mm / s.camera.mm_per_px,
        );
        let line: Vec<[f64; 2]> = (0..=stations)
            .map(|i| {
                let a = l * i as f64 / stations as f64;
                [
                    root[0] + off * wdir[0] + a * up[0],
                    root[1] + off * wdir[1] + a * up[1],
                ]
            })
            .collect();
        canvas.add_curve(
            &line,
            &self.profile,
            self.pixel_profile.as_deref(),
            o.supersample,
            raster::Weight::uniform(1.0),
            self.end_drawing(),
        );
    }

    /// The strip (with its highlight and tip mass) over the exposure centred at `t`: the
    /// mean of the sub-exposures' coverages.
    fn draw_beam(&self, t: f64, stations: usize, canvas: &mut CoverageCanvas) {
        let (s, o) = (self.scene, &self.scene.optics);
        let m = o.motion_samples;
        for k in 0..m {
            let tk = t + s.camera.shutter_s * ((k as f64 + 0.5) / m as f64 - 0.5);
            let curve = curve_px(s, self.motion, tk, stations);
            let gains = self.highlight_gains(&curve);
            canvas.add_curve(
                &curve,
                &self.profile,
                self.pixel_profile.as_deref(),
                o.supersample,
                raster::Weight {
                    overall: 1.0 / m as f32,
                    segment_gain: gains.as_deref(),
                },
                self.end_drawing(),
            );
            if let Some(mass) = self.tip_mass(&curve) {
                canvas.add_rectangle(&mass, o.blur_sigma_px, 1.0 / m as f32);
            }
        }
    }

    fn frame(&self, index: usize, canvas: &mut CoverageCanvas) -> Frame {
        let s = self.scene;
        let o = &s.optics;
        let (w, h) = (s.camera.width, s.camera.height);
        let t = s.start_time_s + index as f64 / s.camera.fps;
        canvas.clear();
        let stations = 241;
        self.draw_beam(t, stations, canvas);
        let (up, wdir) = s.directions();
        let root = s.root_px();
        self.draw_parallel_line(canvas, root, (up, wdir), stations);
        let flicker = 1.0 + o.flicker * (2.0 * std::f64::consts::PI * o.flicker_hz * t).sin();
        let base_px = self.motion.base_m(t) * 1e3 / s.camera.mm_per_px;
        let clamp_half_len = 0.5 * s.clamp.height_mm / s.camera.mm_per_px;
        let clamp_half_w = 0.5 * s.clamp.width_mm / s.camera.mm_per_px;
        // the block turned by askew_deg towards +w, the beam off its midline by offset_mm;
        // its face passes through the root
        let (sn, cs) = s.clamp.askew_deg.to_radians().sin_cos();
        let clamp_axis = [up[0] * cs + wdir[0] * sn, up[1] * cs + wdir[1] * sn];
        let clamp_w = [wdir[0] * cs - up[0] * sn, wdir[1] * cs - up[1] * sn];
        let offset_px = s.clamp.offset_mm / s.camera.mm_per_px;
        let clamp_centre = [
            root[0] + base_px * wdir[0] - clamp_half_len * clamp_axis[0] - offset_px * clamp_w[0],
            root[1] + base_px * wdir[1] - clamp_half_len * clamp_axis[1] - offset_px * clamp_w[1],
        ];
        let clamp = raster::Rectangle {
            centre: clamp_centre,
            axis: clamp_axis,
            half_len: clamp_half_len,
            half_width: clamp_half_w,
        };
        let clamp_r = clamp_half_len.max(clamp_half_w) * 1.5 + 2.0;
        let mut rng = Rng::new(o.seed ^ (index as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15));
        let shot_gain = if o.full_well_e > 0.0 {
            255.0 / o.full_well_e
        } else {
            0.0
        };
        let (light, dark) = (o.light_dn as f32, o.dark_dn as f32);
        let (bits, scale, max) = match s.format {
            OutputFormat::Mraw8
            | OutputFormat::Png
            | OutputFormat::Tiff
            | OutputFormat::Mkv
            | OutputFormat::Mp4
            | OutputFormat::Avi
            | OutputFormat::Cine8 => (8, 1.0f32, 255.0f32),
            OutputFormat::Mraw12
            | OutputFormat::Mraw16
            | OutputFormat::Cine10
            | OutputFormat::Cine12
            | OutputFormat::Cine16 => (12, 16.0, 4095.0),
        };
        // round half away from zero, then clamp: written out because f32::round is a
        // library call here (4 % of the render); exact for the clamped range
        let quant = |v: f32| {
            let c = (v * scale).clamp(0.0, max);
            let t = c as u32;
            if c - t as f32 >= 0.5 {
                t + 1
            } else {
                t
            }
        };
        let read2 = (o.read_noise_dn * o.read_noise_dn) as f32;
        let flicker = flicker as f32;
        // One pass per pixel, in the order the noise generator is drawn: illumination,
        // the beam's coverage, clutter, the clamp, then shot and read noise and the
        // quantisation, straight into the output pixels.
        let mut row_out = vec![0.0f32; w];
        let mut pixels = if bits == 8 {
            Pixels::U8(vec![0; w * h])
        } else {
            Pixels::U16(vec![0; w * h])
        };
        for y in 0..h {
            let fy = y as f64;
            let bar = self.clutter_rows.get(y).copied().unwrap_or(0.0);
            let near_clamp_row = (fy - clamp_centre[1]).abs() < clamp_r;
            let illumination = &self.illumination[y * w..(y + 1) * w];
            let coverage = &canvas.coverage[y * w..(y + 1) * w];
            for x in 0..w {
                let illum = illumination[x] * flicker;
                let cov = coverage[x].min(1.0);
                let fold = self.folds.as_ref().map_or(1.0, |f| f[y * w + x]);
                let mut v = match o.polarity {
                    Polarity::Dark => illum * (light * fold - (light * fold - dark) * cov),
                    Polarity::Bright => illum * (dark * fold + (light - dark * fold) * cov),
                };
                if o.clutter {
                    // a dark window-frame post on the left and a bar across the top
                    let shade = 1.0 - self.clutter_columns[x].max(bar);
                    v *= shade;
                }
                let fx = x as f64;
                if s.clamp.visible && near_clamp_row && (fx - clamp_centre[0]).abs() < clamp_r {
                    let c = clamp.cover(fx, fy, o.blur_sigma_px) as f32;
                    v = v * (1.0 - c) + c * s.clamp.level_dn as f32 * illum;
                }
                let sigma = (v.max(0.0) * shot_gain as f32 + read2).sqrt();
                let (n1, _) = self.normals.sample(&mut rng);
                row_out[x] = v + sigma * n1;
            }
            match &mut pixels {
                Pixels::U8(p) => {
                    for (d, &v) in p[y * w..(y + 1) * w].iter_mut().zip(&row_out) {
                        *d = quant(v) as u8;
                    }
                }
                Pixels::U16(p) => {
                    for (d, &v) in p[y * w..(y + 1) * w].iter_mut().zip(&row_out) {
                        *d = quant(v) as u16;
                    }
                }
            }
        }
        let hot = quant(255.0);
        let stuck = self
            .hot
            .iter()
            .map(|&p| (p, hot))
            .chain(self.dead.iter().map(|&p| (p, 0)));
        for (p, v) in stuck {
            match &mut pixels {
                Pixels::U8(px) => px[p] = v as u8,
                Pixels::U16(px) => px[p] = v as u16,
            }
        }
        Frame {
            index,
            time_s: Some(t - s.start_time_s),
            width: w,
            height: h,
            bit_depth: bits,
            pixels,
        }
    }
}

fn truth(scene: &Scene, motion: &Motion) -> (Vec<FrameRecord>, Vec<ShapeRecord>) {
    let l = scene.beam.length_mm;
    let mut frames = Vec::with_capacity(scene.frames);
    let mut shapes = Vec::with_capacity(scene.frames);
    for i in 0..scene.frames {
        let t = scene.start_time_s + i as f64 / scene.camera.fps;
        let c = motion.centreline(t, SHAPE_STATIONS);
        frames.push(FrameRecord {
            frame: i,
            t_s: i as f64 / scene.camera.fps,
            base_mm: Some(motion.base_m(t) * 1e3),
            tip_w_mm: Some(c.w_d[SHAPE_STATIONS - 1] * l),
            tip_u_mm: Some(c.u_d[SHAPE_STATIONS - 1] * l),
            tip_rot_deg: Some(c.tip_rotation_rad.to_degrees()),
            length_mm: Some(l),
            quality: 1.0,
            status: FrameStatus::Ok,
            flag: None,
        });
        shapes.push(ShapeRecord {
            frame: i,
            stations: (0..SHAPE_STATIONS).map(|k| [c.w_d[k], c.u_d[k]]).collect(),
        });
    }
    (frames, shapes)
}

/// Renders a scene into `out_dir`: footage, truth files and `<name>.scene.json`.
pub fn render(
    scene: &Scene,
    out_dir: &Path,
    progress: impl FnMut(usize, usize),
) -> anyhow::Result<RenderSummary> {
    scene.validate()?;
    let motion = build_motion(scene).context("solving the scene's motion")?;
    render_motion(scene, &motion, out_dir, progress)
}

/// Where rendered frames go: an MRAW writer, a folder of images, or a video writer.
enum Sink {
    Mraw(MrawWriter),
    Images(PathBuf, ImageFormat),
    Video(VideoWriter, PathBuf),
    Cine(CineWriter),
}

/// The writer for the scene's output format, created under `out_dir` (`stem` is the MRAW's
/// path without its extension).
fn open_sink(scene: &Scene, out_dir: &Path, stem: &Path) -> anyhow::Result<Sink> {
    let (w, h) = (scene.camera.width, scene.camera.height);
    let mraw = |storage_bits: u32, effective_bits: u32| -> anyhow::Result<Sink> {
        Ok(Sink::Mraw(MrawWriter::create(
            stem,
            w,
            h,
            storage_bits,
            effective_bits,
            scene.camera.fps,
            scene.camera.shutter_s,
        )?))
    };
    Ok(match scene.format {
        OutputFormat::Mraw8 => mraw(8, 8)?,
        OutputFormat::Mraw12 => mraw(12, 12)?,
        OutputFormat::Mraw16 => mraw(16, 12)?,
        OutputFormat::Png => Sink::Images(
            out_dir.join(format!("{}_png", scene.name)),
            ImageFormat::Png,
        ),
        OutputFormat::Tiff => Sink::Images(
            out_dir.join(format!("{}_tif", scene.name)),
            ImageFormat::Tiff,
        ),
        OutputFormat::Cine8
        | OutputFormat::Cine10
        | OutputFormat::Cine12
        | OutputFormat::Cine16 => Sink::Cine(CineWriter::create(
            &stem.with_extension("cine"),
            (w, h),
            scene.format.cine_packing().expect("a CINE format"),
            scene.frames,
            scene.camera.fps,
            scene.camera.shutter_s,
        )?),
        OutputFormat::Mkv | OutputFormat::Mp4 | OutputFormat::Avi => {
            let codec = scene.format.video_codec().expect("a video format");
            let path = out_dir.join(format!("{}.{}", scene.name, codec.extension()));
            // Muxers mangle rates above 1000 fps; the playback rate is only for viewing.
            let playback = scene.camera.fps.min(1000.0);
            let colour = scene.optics.colour.is_some();
            Sink::Video(
                VideoWriter::create(&path, codec, playback, w, h, colour)?,
                path,
            )
        }
    })
}

/// Colour footage from a grey frame: each channel the grey value times its gain, with its
/// own read noise (a colour sensor's channels are read separately).
struct Tint {
    gains: [f64; 3],
    read_noise_dn: f64,
    seed: u64,
    normals: NormalTable,
}

impl Tint {
    /// Red, green and blue, 8 bits each, pixel by pixel.
    fn rgb(&self, f: &Frame) -> Vec<u8> {
        let grey = crate::footage::video::to_u8(f);
        let mut rng =
            Rng::new(self.seed ^ 0xc010 ^ (f.index as u64).wrapping_mul(0x2545_f491_4f6c_dd1d));
        let mut out = Vec::with_capacity(3 * grey.len());
        for &g in &grey {
            let (n1, n2) = self.normals.sample(&mut rng);
            let (n3, _) = self.normals.sample(&mut rng);
            for (gain, n) in self.gains.iter().zip([n1, n2, n3]) {
                let v = g as f64 * gain + self.read_noise_dn * n as f64;
                out.push(v.round().clamp(0.0, 255.0) as u8);
            }
        }
        out
    }

    /// Blue, green and red, as OpenCV's writer takes them.
    fn bgr(&self, f: &Frame) -> Vec<u8> {
        let mut px = self.rgb(f);
        px.chunks_exact_mut(3).for_each(|c| c.swap(0, 2));
        px
    }

    fn write_image(&self, f: &Frame, path: &Path, fmt: ImageFormat) -> anyhow::Result<()> {
        let (w, h) = (f.width as u32, f.height as u32);
        let img = image::RgbImage::from_raw(w, h, self.rgb(f))
            .ok_or_else(|| anyhow::anyhow!("frame {} is not {w}×{h}", f.index))?;
        let format = match fmt {
            ImageFormat::Png => image::ImageFormat::Png,
            ImageFormat::Tiff => image::ImageFormat::Tiff,
        };
        let mut buf = std::io::Cursor::new(Vec::new());
        image::DynamicImage::ImageRgb8(img)
            .write_to(&mut buf, format)
            .with_context(|| format!("encoding {}", path.display()))?;
        write_atomic(path, buf.get_ref()).with_context(|| format!("writing {}", path.display()))
    }
}

/// Renders a scene whose motion is already solved (the experiment renderer solves one
/// continuation per level and renders every run from it).
pub fn render_motion(
    scene: &Scene,
    motion: &Motion,
    out_dir: &Path,
    mut progress: impl FnMut(usize, usize),
) -> anyhow::Result<RenderSummary> {
    scene.validate()?;
    std::fs::create_dir_all(out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    let renderer = Renderer::new(scene, motion);
    let stem = out_dir.join(&scene.name);
    let started = std::time::Instant::now();
    let (w, h) = (scene.camera.width, scene.camera.height);
    let mut sink = open_sink(scene, out_dir, &stem)?;
    // Rendering and writing overlap: a writer thread takes each finished batch while the
    // pool renders the next (the page-cache copy of 1 MB a frame otherwise idles a core).
    // Canvases are pooled across batches, not reallocated (16 MB each).
    let batch = 4 * rayon::current_num_threads().max(1);
    let canvases = std::sync::Mutex::new(Vec::<CoverageCanvas>::new());
    let (to_writer, from_renderer) = std::sync::mpsc::sync_channel::<Vec<Frame>>(1);
    let tint = scene.optics.colour.map(|gains| Tint {
        gains,
        read_noise_dn: scene.optics.read_noise_dn,
        seed: scene.optics.seed,
        normals: NormalTable::new(scene.optics.seed ^ 0xc010),
    });
    let sink = std::thread::scope(|scope| -> anyhow::Result<Sink> {
        let writer = scope.spawn(move || -> anyhow::Result<Sink> {
            for frames in from_renderer {
                for f in &frames {
                    match &mut sink {
                        Sink::Mraw(m) => m.write(f)?,
                        Sink::Cine(c) => c.write(f)?,
                        Sink::Video(v, _) => match &tint {
                            Some(t) => v.write(&t.bgr(f))?,
                            None => v.write_frame(f)?,
                        },
                        Sink::Images(dir, fmt) => {
                            let ext = if *fmt == ImageFormat::Png {
                                "png"
                            } else {
                                "tif"
                            };
                            let path = dir.join(format!("frame_{:06}.{ext}", f.index));
                            match &tint {
                                Some(t) => t.write_image(f, &path, *fmt)?,
                                None => write_image(f, &path, *fmt)?,
                            }
                        }
                    }
                }
            }
            Ok(sink)
        });
        let mut done = 0;
        while done < scene.frames {
            let end = (done + batch).min(scene.frames);
            let frames: Vec<Frame> = (done..end)
                .into_par_iter()
                .map(|i| {
                    let pooled = canvases.lock().ok().and_then(|mut p| p.pop());
                    let mut canvas = pooled.unwrap_or_else(|| CoverageCanvas::new(w, h));
                    let f = renderer.frame(i, &mut canvas);
                    if let Ok(mut p) = canvases.lock() {
                        p.push(canvas);
                    }
                    f
                })
                .collect();
            if to_writer.send(frames).is_err() {
                break; // the writer stopped on an error, which its join reports
            }
            done = end;
            progress(done, scene.frames);
        }
        drop(to_writer);
        writer
            .join()
            .map_err(|_| anyhow::anyhow!("the frame writer panicked"))?
    })?;
    let footage = match sink {
        Sink::Mraw(m) => m.finish()?,
        Sink::Cine(c) => c.finish()?,
        Sink::Images(dir, _) => dir,
        Sink::Video(v, path) => {
            v.finish()?;
            path
        }
    };
    let elapsed = started.elapsed().as_secs_f64();
    let (frames, shapes) = truth(scene, motion);
    let truth_frames = out_dir.join(format!("{}.truth.frames.csv", scene.name));
    let truth_shapes = out_dir.join(format!("{}.truth.shapes.csv", scene.name));
    write_atomic(&truth_frames, frames_csv(&frames).as_bytes())?;
    write_atomic(&truth_shapes, shapes_csv(&shapes).as_bytes())?;
    let (up, wdir) = scene.directions();
    let o = &scene.optics;
    let peak = renderer.profile.peak() as f64;
    let noise = ((o.light_dn
        * if o.full_well_e > 0.0 {
            255.0 / o.full_well_e
        } else {
            0.0
        })
        + o.read_noise_dn.powi(2))
    .sqrt();
    let summary = RenderSummary {
        scene: scene.clone(),
        footage,
        truth_frames,
        truth_shapes,
        clamp_root_px: scene.root_px(),
        beam_up_unit_px: up,
        w_positive_unit_px: wdir,
        base_amplitude_mm: match motion {
            Motion::Model(m) => m.base_amplitude_m * 1e3,
            Motion::Prescribed {
                base_amplitude_m, ..
            } => base_amplitude_m * 1e3,
        },
        beam_width_px: scene.beam.thickness_mm / scene.camera.mm_per_px,
        line_contrast_dn: peak * (o.light_dn - o.dark_dn),
        noise_dn: noise,
        model_peak_w_d: match motion {
            Motion::Model(m) => Some(m.peak_w_d),
            _ => None,
        },
        model_peak_rotation_deg: match motion {
            Motion::Model(m) => Some(m.peak_rotation_deg),
            _ => None,
        },
        model_w_lag_deg: match motion {
            Motion::Model(m) => Some(m.w_lag_deg).filter(|v| v.is_finite()),
            _ => None,
        },
        frames_per_second_rendered: scene.frames as f64 / elapsed.max(1e-9),
    };
    write_atomic(
        &out_dir.join(format!("{}.scene.json", scene.name)),
        serde_json::to_string_pretty(&summary)?.as_bytes(),
    )?;
    Ok(summary)
}
