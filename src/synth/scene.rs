//! The scene a render draws: the camera, the optics, the beam and its clamp, what moves and
//! what is written, read from TOML and checked before anything is drawn.

use super::motion::{Prescribed, Sweep};
use crate::footage::cine::CinePacking;
use crate::footage::video::Codec;
use anyhow::{bail, Context};
use serde::{Deserialize, Serialize};
use std::path::Path;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Camera {
    pub width: usize,
    pub height: usize,
    /// Recording rate, frames/s.
    pub fps: f64,
    pub mm_per_px: f64,
    /// Camera roll: the beam's rest axis is turned by this angle from the image vertical.
    pub roll_deg: f64,
    /// Exposure time (shutter), s.
    pub shutter_s: f64,
    /// Clamp root (beam axis at the clamp face) at rest, pixels (x = column, y = row).
    /// Default: centred, 8 % above the bottom edge.
    pub root_px: Option<[f64; 2]>,
}

impl Default for Camera {
    fn default() -> Self {
        Camera {
            width: 1024,
            height: 1024,
            fps: 1600.0,
            mm_per_px: 0.14,
            roll_deg: 0.0,
            shutter_s: 1.0 / 8000.0,
            root_px: None,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Polarity {
    /// Backlit: a dark beam on a bright background.
    #[default]
    Dark,
    /// Front-lit: a bright beam on a dark background.
    Bright,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Optics {
    /// Sub-pixel samples per axis for pixel integration near the free end, and everywhere
    /// when `analytic_pixels` is off.
    pub supersample: usize,
    /// Integrate the beam over each pixel exactly by a tabulated profile (away from the
    /// free end), instead of by supersampling.
    pub analytic_pixels: bool,
    /// Gaussian optical blur, px.
    pub blur_sigma_px: f64,
    /// Sub-exposures averaged over the shutter time.
    pub motion_samples: usize,
    pub polarity: Polarity,
    /// Background level (dark beam) or beam level (bright beam), 8-bit DN.
    pub light_dn: f64,
    /// Level of the unlit side (beam if dark, background if bright), 8-bit DN.
    pub dark_dn: f64,
    /// Fall-off of illumination towards the corners (fraction at the corner).
    pub vignette: f64,
    /// Left-to-right illumination gradient (fraction across the frame).
    pub gradient: f64,
    /// Lighting flicker amplitude (fraction) and frequency.
    pub flicker: f64,
    pub flicker_hz: f64,
    /// Electrons at 255 DN; shot noise σ = √(signal·255/full_well) DN. 0 disables it.
    pub full_well_e: f64,
    pub read_noise_dn: f64,
    pub hot_pixels: usize,
    /// Pixels `[x, y]` stuck at full scale besides the random `hot_pixels` (one placed on
    /// the tip's path tests what a stuck pixel there does).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub hot_pixels_at: Vec<[usize; 2]>,
    /// Pixels `[x, y]` stuck at zero (dead).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub dead_pixels_at: Vec<[usize; 2]>,
    pub seed: u64,
    /// A window-frame edge and bar in the background.
    pub clutter: bool,
    /// A second, still line parallel to the beam's rest axis this far from it along +w,
    /// mm, as long as the beam (a fork's other tine, a ruler's edge, a cable).
    pub parallel_line_mm: Option<f64>,
    /// Colour footage: the light's red, green and blue gains. Each channel is the grey
    /// image times its gain with its own read noise, written as colour PNG, TIFF or video
    /// (MRAW and CINE are grey only).
    pub colour: Option<[f64; 3]>,
    /// The free end drawn as a half-disc cap as wide as the strip (as a stroking renderer
    /// draws a line), blurred exactly; false: a flat cut, as a strip is.
    pub round_end: bool,
    /// A front light's specular highlight on the strip, which moves along it as it bends.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub highlight: Option<Highlight>,
    /// A backdrop with folds: the backdrop's level (not the beam's or the clamp's) times
    /// 1 + folds·cos(2π a/fold_period_px), a measured 20° from the image's rows (a cloth's
    /// soft pleats); 0: none.
    pub folds: f64,
    pub fold_period_px: f64,
}

/// Where a front-lit strip shines: each part brightened by gain·exp(−½((θ − angle_deg)/
/// width_deg)²), θ its tangent's angle from the rest axis towards +w, degrees.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Highlight {
    pub gain: f64,
    pub angle_deg: f64,
    pub width_deg: f64,
}

impl Default for Optics {
    fn default() -> Self {
        Optics {
            supersample: 4,
            analytic_pixels: true,
            blur_sigma_px: 0.8,
            motion_samples: 8,
            polarity: Polarity::Dark,
            light_dn: 200.0,
            dark_dn: 20.0,
            vignette: 0.15,
            gradient: 0.08,
            flicker: 0.01,
            flicker_hz: 100.0,
            full_well_e: 60_000.0,
            read_noise_dn: 0.6,
            hot_pixels: 4,
            hot_pixels_at: Vec::new(),
            dead_pixels_at: Vec::new(),
            seed: 1,
            clutter: false,
            parallel_line_mm: None,
            colour: None,
            round_end: false,
            highlight: None,
            folds: 0.0,
            fold_period_px: 90.0,
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BeamGeometry {
    pub length_mm: f64,
    pub thickness_mm: f64,
    /// A block at the free end (a tip mass, a magnet, a marker), as dark or as bright as
    /// the beam; its near face is at the free length. Drawn only: the motion stays the
    /// massless beam's.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tip_mass: Option<TipMass>,
}

impl Default for BeamGeometry {
    fn default() -> Self {
        BeamGeometry {
            length_mm: 81.5,
            thickness_mm: 0.0762,
            tip_mass: None,
        }
    }
}

/// A rectangle carried at the beam's free end, turning with the tip's tangent.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TipMass {
    /// Along the beam beyond its free end, mm.
    pub length_mm: f64,
    /// Across the beam, centred on it, mm.
    pub width_mm: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClampBlock {
    /// Transverse width and height of the clamp block, mm.
    pub width_mm: f64,
    pub height_mm: f64,
    /// Its grey level, 8-bit DN.
    pub level_dn: f64,
    /// Drawn (false: the clamp is out of view, and only the beam from its root is seen).
    pub visible: bool,
    /// The block turned from the beam's axis, degrees, towards +w: a strip clamped askew.
    /// The beam's own axis stays the truth's rest axis.
    pub askew_deg: f64,
    /// The beam's distance from the block's midline, mm, towards +w: a strip clamped
    /// off-centre.
    pub offset_mm: f64,
}

impl Default for ClampBlock {
    fn default() -> Self {
        ClampBlock {
            width_mm: 14.0,
            height_mm: 12.0,
            level_dn: 45.0,
            visible: true,
            askew_deg: 0.0,
            offset_mm: 0.0,
        }
    }
}

// No deny_unknown_fields here: serde does not support it together with `flatten`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum MotionSpec {
    /// The exact model's periodic orbit.
    Model {
        base_rms_g: f64,
        f_hz: f64,
        #[serde(default = "default_eta")]
        eta_d: f64,
        #[serde(default)]
        sweep: Sweep,
        #[serde(default = "default_modes")]
        modes: usize,
        /// The strip's drag coefficient in air at 1.204 kg/m³ (0: in vacuo).
        #[serde(default)]
        drag_cd: f64,
    },
    /// A free decay of the exact model: the base still, the beam released at rest from its
    /// first linear mode with the tip at `tip_w_d` (÷ L); what a ring-down test records.
    RingDown {
        #[serde(default = "default_release")]
        tip_w_d: f64,
        #[serde(default = "default_eta")]
        eta_d: f64,
        #[serde(default = "default_modes")]
        modes: usize,
        /// As for `model`.
        #[serde(default)]
        drag_cd: f64,
    },
    /// Prescribed shapes.
    Prescribed {
        #[serde(flatten)]
        shape: Prescribed,
        #[serde(default)]
        base_amplitude_mm: f64,
        #[serde(default = "default_base_hz")]
        base_frequency_hz: f64,
    },
}

fn default_eta() -> f64 {
    0.0037
}
fn default_release() -> f64 {
    0.06
}
fn default_modes() -> usize {
    6
}
fn default_base_hz() -> f64 {
    9.0
}

impl Default for MotionSpec {
    fn default() -> Self {
        MotionSpec::Model {
            base_rms_g: 0.2,
            f_hz: 9.2,
            eta_d: 0.0037,
            sweep: Sweep::Up,
            modes: 6,
            drag_cd: 0.0,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum OutputFormat {
    #[default]
    Mraw8,
    Mraw12,
    Mraw16,
    Png,
    Tiff,
    /// Lossless FFV1 in Matroska, through OpenCV (8-bit grey). The container's rate is the
    /// recording rate rounded by the muxer; readers must take the rate from elsewhere.
    Mkv,
    /// H.264 in MP4 (libx264's defaults: lossy, a key frame every 250 frames), as phones
    /// and camera software export.
    Mp4,
    /// Motion JPEG in AVI: every frame its own JPEG.
    Avi,
    /// Phantom CINE, unpacked 8-bit, stored bottom-up.
    Cine8,
    /// Phantom CINE, packed 10-bit through the camera's 10→12-bit table (12-bit values).
    Cine10,
    /// Phantom CINE, packed 12-bit.
    Cine12,
    /// Phantom CINE, unpacked 16-bit holding 12-bit values, stored bottom-up.
    Cine16,
}

impl OutputFormat {
    /// The video codec of the video formats (None for MRAW and image sequences).
    pub fn video_codec(self) -> Option<Codec> {
        match self {
            OutputFormat::Mkv => Some(Codec::Ffv1),
            OutputFormat::Mp4 => Some(Codec::H264),
            OutputFormat::Avi => Some(Codec::Mjpeg),
            _ => None,
        }
    }

    /// The CINE packing of the CINE formats.
    pub fn cine_packing(self) -> Option<CinePacking> {
        match self {
            OutputFormat::Cine8 => Some(CinePacking::Unpacked8),
            OutputFormat::Cine10 => Some(CinePacking::Packed10),
            OutputFormat::Cine12 => Some(CinePacking::Packed12),
            OutputFormat::Cine16 => Some(CinePacking::Unpacked16),
            _ => None,
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scene {
    pub name: String,
    pub frames: usize,
    /// Time of frame 0's exposure centre, s.
    pub start_time_s: f64,
    pub format: OutputFormat,
    pub camera: Camera,
    pub optics: Optics,
    pub beam: BeamGeometry,
    pub clamp: ClampBlock,
    pub motion: MotionSpec,
}

impl Default for Scene {
    fn default() -> Self {
        Scene {
            name: "scene".into(),
            frames: 32,
            start_time_s: 0.0,
            format: OutputFormat::Mraw8,
            camera: Camera::default(),
            optics: Optics::default(),
            beam: BeamGeometry::default(),
            clamp: ClampBlock::default(),
            motion: MotionSpec::default(),
        }
    }
}

impl Scene {
    pub fn from_toml_file(path: &Path) -> anyhow::Result<Self> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let scene: Scene =
            toml::from_str(&text).with_context(|| format!("{}: invalid scene", path.display()))?;
        scene
            .validate()
            .with_context(|| format!("{}: invalid scene", path.display()))?;
        Ok(scene)
    }

    pub fn validate(&self) -> anyhow::Result<()> {
        let c = &self.camera;
        if c.width < 16 || c.height < 16 || c.width > 8192 || c.height > 8192 {
            bail!("camera size {}x{} outside 16..8192", c.width, c.height);
        }
        for (name, v) in [
            ("camera.fps", c.fps),
            ("camera.mm_per_px", c.mm_per_px),
            ("camera.shutter_s", c.shutter_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                bail!("{name} must be positive, got {v}");
            }
        }
        if c.shutter_s > 1.0 / c.fps {
            bail!(
                "camera.shutter_s {} is longer than the frame interval 1/{}",
                c.shutter_s,
                c.fps
            );
        }
        if self.frames == 0 {
            bail!("frames must be at least 1");
        }
        if self.optics.supersample == 0 || self.optics.motion_samples == 0 {
            bail!("optics.supersample and optics.motion_samples must be at least 1");
        }
        if matches!(self.format, OutputFormat::Mraw12) && c.width % 2 == 1 {
            bail!("12-bit MRAW needs an even width");
        }
        if let Some(g) = self.optics.colour {
            if !matches!(
                self.format,
                OutputFormat::Png
                    | OutputFormat::Tiff
                    | OutputFormat::Mkv
                    | OutputFormat::Mp4
                    | OutputFormat::Avi
            ) {
                bail!("optics.colour needs an image or video format (MRAW and CINE are grey)");
            }
            if g.iter()
                .any(|v| !(v.is_finite() && (0.0..=4.0).contains(v)))
            {
                bail!("optics.colour gains must lie in [0, 4], not {g:?}");
            }
        }
        let o = &self.optics;
        if !(o.folds.is_finite() && (0.0..0.9).contains(&o.folds) && o.fold_period_px > 2.0) {
            bail!(
                "optics.folds must lie in [0, 0.9) with fold_period_px above 2, not {} and {}",
                o.folds,
                o.fold_period_px
            );
        }
        if let Some(h) = o.highlight {
            let sane = h.gain.is_finite()
                && (0.0..=20.0).contains(&h.gain)
                && h.angle_deg.is_finite()
                && h.width_deg.is_finite()
                && h.width_deg > 0.0;
            if !sane {
                bail!("optics.highlight needs a gain in [0, 20], an angle and a positive width, not {h:?}");
            }
        }
        if let Some(m) = self.beam.tip_mass {
            let sized = m.length_mm.is_finite()
                && m.length_mm > 0.0
                && m.width_mm.is_finite()
                && m.width_mm >= self.beam.thickness_mm;
            if !sized {
                bail!(
                    "beam.tip_mass needs a positive length and a width no less than the beam's \
                     thickness, not {} × {} mm",
                    m.length_mm,
                    m.width_mm
                );
            }
        }
        let pixels = c.width * c.height;
        if matches!(self.format, OutputFormat::Cine10) && !pixels.is_multiple_of(4) {
            bail!("packed 10-bit CINE needs width × height a multiple of 4");
        }
        if matches!(self.format, OutputFormat::Cine12) && !pixels.is_multiple_of(2) {
            bail!("packed 12-bit CINE needs width × height even");
        }
        Ok(())
    }

    pub(super) fn root_px(&self) -> [f64; 2] {
        self.camera.root_px.unwrap_or([
            0.5 * (self.camera.width as f64 - 1.0),
            0.92 * self.camera.height as f64,
        ])
    }

    /// Image directions of the beam's rest axis (clamp → tip) and of +w.
    pub fn directions(&self) -> ([f64; 2], [f64; 2]) {
        let r = self.camera.roll_deg.to_radians();
        ([-r.sin(), -r.cos()], [r.cos(), -r.sin()])
    }
}
