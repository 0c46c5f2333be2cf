//! A whole experiment rendered from the model: every run of every level as footage with
//! truth, and the manifest that lists them, so the experiment stage can be measured end to
//! end against a known damping.
//!
//! One continuation per level (exact model, the spec's η_d and N) gives the branch; each
//! run's orbit is Newton-solved at its frequency on the branch its sweep direction reaches
//! (first crossing going up, last going down). A run may instead start from rest, so its
//! footage shows the transient still decaying, or state a wrong frequency in the manifest:
//! both are how the experiment stage's checks are tested.

use super::motion::{ModelMotion, Motion, Sweep};
use super::{render_motion, MotionSpec, Scene};
use crate::experiment::manifest::{
    Camera, Environment, Level, Manifest, RingDownRun, Run, SweepDirection, RING_DOWN,
};
use crate::io::write_atomic;
use anyhow::{bail, Context};
use beamscope_model::continuation::{
    continue_branch, orbits_crossing, ContinuationSettings, OrbitMethod, Silent,
};
use beamscope_model::orbit::{Parameter, ShootingSettings};
use beamscope_model::quadrature::QuadratureOrder;
use beamscope_model::{Beam, ExactModel, Excitation};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Start {
    /// On the periodic orbit: steady from the first frame.
    #[default]
    Orbit,
    /// From rest at t = 0: the transient is still decaying in the footage.
    Rest,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpecRun {
    pub f_hz: f64,
    #[serde(default)]
    pub sweep: Sweep,
    #[serde(default)]
    pub start: Start,
    /// The frequency the manifest states, where it should differ from the true one.
    #[serde(default)]
    pub stated_f_hz: Option<f64>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpecLevel {
    pub name: String,
    pub base_rms_g: f64,
    pub runs: Vec<SpecRun>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentSpec {
    pub eta_d: f64,
    /// The strip's drag coefficient in air at 1.204 kg/m³; 0 (the default) renders the
    /// experiment in vacuo. The manifest says "in air" where it is above 0, and nothing
    /// about the environment otherwise.
    #[serde(default)]
    pub drag_cd: f64,
    #[serde(default = "six")]
    pub modes: usize,
    /// Base cycles recorded per run.
    pub cycles: f64,
    /// Camera, optics, clamp and output format of every run (frames and motion are set
    /// per run).
    #[serde(default)]
    pub scene: Scene,
    /// Whether the manifest states the scale (otherwise it is inferred from the length).
    #[serde(default)]
    pub state_scale: bool,
    pub levels: Vec<SpecLevel>,
    /// A ring-down recording beside the sweeps, where wanted.
    #[serde(default)]
    pub ring_down: Option<SpecRingDown>,
}

/// A ring-down recording: the beam released from its first mode's shape and left to decay.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpecRingDown {
    /// The released tip's deflection, ÷ L.
    #[serde(default = "release")]
    pub tip_w_d: f64,
    /// Cycles of the first mode recorded.
    #[serde(default = "ring_cycles")]
    pub cycles: f64,
}

fn release() -> f64 {
    0.06
}

fn ring_cycles() -> f64 {
    20.0
}

fn six() -> usize {
    6
}

impl ExperimentSpec {
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        Self::parse(&text, &path.display().to_string())
    }

    /// Parses a spec's text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> anyhow::Result<Self> {
        let spec: ExperimentSpec =
            toml::from_str(text).with_context(|| format!("{origin}: invalid spec"))?;
        if spec.levels.is_empty() || spec.cycles <= 0.0 || spec.eta_d <= 0.0 {
            bail!("{origin}: needs levels, cycles > 0 and eta_d > 0");
        }
        if !(spec.drag_cd.is_finite() && spec.drag_cd >= 0.0) {
            bail!("{origin}: drag_cd must be 0 or more, got {}", spec.drag_cd);
        }
        Ok(spec)
    }

    /// The rendered strip's drag group.
    pub fn drag_group(&self) -> f64 {
        super::scene_drag_group(&self.scene, self.drag_cd)
    }

    /// What the manifest states about the environment: air where drag was rendered.
    pub fn environment(&self) -> Environment {
        if self.drag_cd > 0.0 {
            Environment::Air {
                density_kg_m3: beamscope_model::params::AIR_DENSITY_KG_M3,
                drag_cd: None,
            }
        } else {
            Environment::Unstated
        }
    }

    /// The damping the model renders with.
    fn damping(&self) -> super::motion::Damping {
        super::motion::Damping {
            eta_d: self.eta_d,
            drag: self.drag_group(),
        }
    }

    /// The manifest's beam: the reference beam with the scene's length and thickness.
    pub fn beam(&self) -> Beam {
        Beam {
            length_m: self.scene.beam.length_mm * 1e-3,
            thickness_m: self.scene.beam.thickness_mm * 1e-3,
            ..Beam::default()
        }
    }
}

/// The run's file stem: frequency in mHz and sweep direction, no dots.
pub fn run_stem(run: &SpecRun) -> String {
    format!(
        "f{:05}mHz_{}{}",
        (run.f_hz * 1000.0).round() as i64,
        match run.sweep {
            Sweep::Up => "up",
            Sweep::Down => "down",
        },
        match run.start {
            Start::Orbit => "",
            Start::Rest => "_from_rest",
        }
    )
}

/// Renders every run into `out/footage/<level>/` (and the ring-down, where the spec asks
/// for one, into `out/footage/ring_down/`) and writes `out/manifest.toml`.
/// Runs already rendered (their scene.json present) are kept.
pub fn render_experiment(
    spec: &ExperimentSpec,
    out: &Path,
    progress: impl Fn(&str) + Sync,
) -> anyhow::Result<PathBuf> {
    let beam = spec.beam();
    let groups = beam.dimensionless()?;
    let levels = spec
        .levels
        .iter()
        .map(|lv| render_level(spec, groups, lv, out, &progress))
        .collect::<anyhow::Result<Vec<Level>>>()?;
    let ring_down = spec
        .ring_down
        .as_ref()
        .map(|r| render_ring_down(spec, groups, r, out, &progress))
        .transpose()?;
    let manifest_path = out.join("manifest.toml");
    let manifest = Manifest {
        natural_frequency_hz: None,
        path: manifest_path.clone(),
        beam,
        beam_is_default: false,
        camera: Camera {
            fps: Some(spec.scene.camera.fps),
            mm_per_px: spec.state_scale.then_some(spec.scene.camera.mm_per_px),
            hints: Default::default(),
        },
        levels,
        ring_down,
        environment: spec.environment(),
        problems: Vec::new(),
    };
    let header = format!(
        "# Rendered by `beamscope synth-experiment` from the exact model (N = {}, eta_d = {}, drag_cd = {}).\n",
        spec.modes, spec.eta_d, spec.drag_cd
    );
    write_atomic(
        &manifest_path,
        format!("{header}{}", manifest.to_toml()).as_bytes(),
    )?;
    Ok(manifest_path)
}

/// The footage path a rendered scene named `stem` in `dir` has, by the spec's format.
fn footage_path(spec: &ExperimentSpec, dir: &Path, stem: &str) -> PathBuf {
    match spec.scene.format {
        super::OutputFormat::Png => dir.join(format!("{stem}_png")),
        super::OutputFormat::Tiff => dir.join(format!("{stem}_tif")),
        f if f.cine_packing().is_some() => dir.join(format!("{stem}.cine")),
        f => match f.video_codec() {
            Some(c) => dir.join(format!("{stem}.{}", c.extension())),
            None => dir.join(format!("{stem}.mraw")),
        },
    }
}

/// The ring-down recording, rendered unless already there.
fn render_ring_down(
    spec: &ExperimentSpec,
    groups: beamscope_model::BeamGroups,
    r: &SpecRingDown,
    out: &Path,
    progress: &(impl Fn(&str) + Sync),
) -> anyhow::Result<RingDownRun> {
    let dir = out.join("footage").join(RING_DOWN);
    let stem = RING_DOWN;
    if !dir.join(format!("{stem}.scene.json")).exists() {
        progress("rendering the ring-down");
        let f1 = super::motion::first_mode_hz(groups, spec.modes);
        let mut scene = spec.scene.clone();
        scene.name = stem.into();
        scene.frames = (r.cycles * scene.camera.fps / f1).ceil() as usize;
        scene.start_time_s = 0.0;
        scene.motion = MotionSpec::RingDown {
            tip_w_d: r.tip_w_d,
            eta_d: spec.eta_d,
            modes: spec.modes,
            drag_cd: spec.drag_cd,
        };
        scene.optics.seed = spec.scene.optics.seed.wrapping_mul(7_919).wrapping_add(17);
        let motion =
            super::ring_down_motion(groups, &scene, r.tip_w_d, spec.damping(), spec.modes)?;
        render_motion(&scene, &Motion::Model(Box::new(motion)), &dir, |_, _| {})
            .context("rendering the ring-down")?;
    }
    let footage = footage_path(spec, &dir, stem);
    Ok(RingDownRun {
        name: crate::extract::files::stem_of(&footage),
        footage,
        hints: Default::default(),
        line: 0,
    })
}

/// One level's runs, rendered where not already there, as the manifest lists them.
fn render_level(
    spec: &ExperimentSpec,
    groups: beamscope_model::BeamGroups,
    lv: &SpecLevel,
    out: &Path,
    progress: &(impl Fn(&str) + Sync),
) -> anyhow::Result<Level> {
    let model = ExactModel::new(groups, spec.modes, QuadratureOrder::for_modes(spec.modes));
    let a_z = groups.a_z_from_rms_g(lv.base_rms_g);
    let dir = out.join("footage").join(&lv.name);
    let (fmin, fmax) = lv.runs.iter().fold((f64::INFINITY, 0.0f64), |(a, b), r| {
        (a.min(r.f_hz), b.max(r.f_hz))
    });
    let pending: Vec<&SpecRun> = lv
        .runs
        .iter()
        .filter(|r| !dir.join(format!("{}.scene.json", run_stem(r))).exists())
        .collect();
    if !pending.is_empty() {
        progress(&format!("solving the {} response", lv.name));
        let start = groups.omega_from_hz(fmin - 0.3);
        let exc = Excitation {
            a_z,
            eta_d: spec.eta_d,
            omega: start,
            drag: spec.drag_group(),
        };
        let mut settings =
            ContinuationSettings::frequency_sweep(start, groups.omega_from_hz(fmax + 0.3));
        // the branch only guides the shooting Newton at each run's frequency
        settings.method = OrbitMethod::harmonic_balance();
        let branch = continue_branch(&model, &exc, &settings, None, &mut Silent)
            .map_err(|e| anyhow::anyhow!("level {}: {}", lv.name, e.error))?;
        let shooting = ShootingSettings {
            samples: 2048,
            ..Default::default()
        };
        pending.par_iter().try_for_each(|r| -> anyhow::Result<()> {
            let omega = groups.omega_from_hz(r.f_hz);
            let motion = match r.start {
                Start::Orbit => {
                    let mut orbits =
                        orbits_crossing(&model, &branch, omega, Parameter::Omega, &shooting);
                    if orbits.is_empty() {
                        bail!("level {}: no orbit at {} Hz", lv.name, r.f_hz);
                    }
                    let o = match r.sweep {
                        Sweep::Up => orbits.remove(0),
                        Sweep::Down => orbits.pop().unwrap(),
                    };
                    ModelMotion::from_orbit(groups, &o, spec.modes)
                }
                Start::Rest => {
                    let periods = (spec.cycles.ceil() as usize) + 2;
                    ModelMotion::from_rest(
                        groups,
                        Excitation {
                            a_z,
                            eta_d: spec.eta_d,
                            omega,
                            drag: spec.drag_group(),
                        },
                        spec.modes,
                        periods,
                    )?
                }
            };
            let mut scene = spec.scene.clone();
            scene.name = run_stem(r);
            scene.frames = (spec.cycles * scene.camera.fps / r.f_hz).ceil() as usize;
            scene.start_time_s = 0.0;
            scene.motion = MotionSpec::Model {
                base_rms_g: lv.base_rms_g,
                f_hz: r.f_hz,
                eta_d: spec.eta_d,
                sweep: r.sweep,
                modes: spec.modes,
                drag_cd: spec.drag_cd,
            };
            // Different noise per run, deterministic per spec.
            scene.optics.seed = spec
                .scene
                .optics
                .seed
                .wrapping_mul(1_000_003)
                .wrapping_add((r.f_hz * 1000.0) as u64 + lv.base_rms_g.to_bits() % 997);
            render_motion(&scene, &Motion::Model(Box::new(motion)), &dir, |_, _| {})
                .with_context(|| format!("rendering {}/{}", lv.name, scene.name))?;
            progress(&format!("rendered {}/{}", lv.name, scene.name));
            Ok(())
        })?;
    }
    let runs = lv
        .runs
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let footage = footage_path(spec, &dir, &run_stem(r));
            // named as the manifest, read back, names it
            let name = crate::extract::files::stem_of(&footage);
            Run {
                id: format!("{}/{name}", lv.name),
                name,
                footage,
                f_hz: r.stated_f_hz.unwrap_or(r.f_hz),
                sweep: Some(match r.sweep {
                    Sweep::Up => SweepDirection::Up,
                    Sweep::Down => SweepDirection::Down,
                }),
                order: Some(i + 1),
                hints: Default::default(),
                line: 0,
            }
        })
        .collect();
    Ok(Level {
        name: lv.name.clone(),
        base_rms_g: lv.base_rms_g,
        runs,
        line: 0,
    })
}
