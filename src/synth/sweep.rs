//! Scene variants along one imaging parameter at a time, from the reference scenes in
//! `fixtures/scenes/`: what the failure-boundary sweep and its tests push until the
//! extraction fails.

use super::{MotionSpec, Prescribed, Scene};
use std::path::Path;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Knob {
    /// Additive Gaussian read noise, 8-bit DN (the line is about 40 DN deep).
    Noise,
    /// Background minus beam level, 8-bit DN (the reference scene has 180).
    Contrast,
    /// Gaussian optical blur, px.
    OpticalBlur,
    /// Exposure time, 1/s (1/8000 s is the reference; motion smears the tip).
    Shutter,
    /// Largest tip rotation of a prescribed free-end bend, degrees.
    Bend,
}

impl Knob {
    pub const ALL: [Knob; 5] = [
        Knob::Noise,
        Knob::Contrast,
        Knob::OpticalBlur,
        Knob::Shutter,
        Knob::Bend,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Knob::Noise => "noise",
            Knob::Contrast => "contrast",
            Knob::OpticalBlur => "optical_blur",
            Knob::Shutter => "shutter",
            Knob::Bend => "bend",
        }
    }

    pub fn unit(self) -> &'static str {
        match self {
            Knob::Noise => "read noise, 8-bit DN",
            Knob::Contrast => "background minus beam level, 8-bit DN",
            Knob::OpticalBlur => "Gaussian blur sigma, px",
            Knob::Shutter => "1/exposure, 1/s",
            Knob::Bend => "largest tip rotation, degrees",
        }
    }

    pub fn what(self) -> &'static str {
        match self {
            Knob::Noise | Knob::Contrast | Knob::OpticalBlur | Knob::Shutter => {
                "moderate scene (0.2 g, 9.2 Hz, about 80 degrees of tip rotation), its fastest quarter period"
            }
            Knob::Bend => "bend150 scene's prescribed free-end bend, frames around the largest rotation",
        }
    }

    /// Frames per trial: enough to include the fastest part of the motion.
    pub fn frames(self) -> usize {
        match self {
            Knob::Bend => 40,
            _ => 48,
        }
    }

    /// Values from the reference towards failure, in the order the sweep tries them.
    pub fn sweep(self, quick: bool) -> Vec<f64> {
        let all: &[f64] = match self {
            Knob::Noise => &[0.6, 2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 16.0, 24.0],
            Knob::Contrast => &[180.0, 90.0, 45.0, 30.0, 20.0, 15.0, 10.0, 6.0],
            Knob::OpticalBlur => &[0.8, 1.2, 1.6, 2.0, 2.5, 3.0, 4.0, 5.0],
            Knob::Shutter => &[8000.0, 5000.0, 4000.0, 3200.0, 2400.0, 2000.0, 1600.0],
            Knob::Bend => &[60.0, 90.0, 120.0, 150.0, 165.0, 180.0, 195.0, 210.0, 240.0],
        };
        if quick {
            all.iter().step_by(2).copied().collect()
        } else {
            all.to_vec()
        }
    }
}

/// The reference scene for `knob` (under `root/fixtures/scenes`) with the knob set to `value`.
pub fn scene_with(root: &Path, knob: Knob, value: f64) -> anyhow::Result<Scene> {
    let file = match knob {
        Knob::Bend => "bend150.toml",
        _ => "moderate.toml",
    };
    let mut s = Scene::from_toml_file(&root.join("fixtures/scenes").join(file))?;
    s.frames = knob.frames();
    match knob {
        Knob::Noise => s.optics.read_noise_dn = value,
        Knob::Contrast => s.optics.dark_dn = s.optics.light_dn - value,
        Knob::OpticalBlur => s.optics.blur_sigma_px = value,
        Knob::Shutter => s.camera.shutter_s = 1.0 / value,
        Knob::Bend => {
            if let MotionSpec::Prescribed {
                shape:
                    Prescribed::Bend {
                        max_tip_rotation_deg,
                        frequency_hz,
                        ..
                    },
                ..
            } = &mut s.motion
            {
                *max_tip_rotation_deg = value;
                // frames centred on the largest rotation, a quarter period in
                let peak_s = 0.25 / *frequency_hz;
                s.start_time_s = peak_s - 0.5 * s.frames as f64 / s.camera.fps;
            }
        }
    }
    // frames 36-84 of the moderate scene hold the fastest part of its swing
    if knob != Knob::Bend {
        s.start_time_s = 36.0 / s.camera.fps;
    }
    Ok(s)
}
