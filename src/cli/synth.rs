//! `beamscope synth SCENE.toml --out DIR`: render footage with known truth.

use crate::synth::{render, Scene};
use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Args, Debug)]
pub struct SynthArgs {
    /// Scene (TOML): what moves, the camera and optics, what to write.
    pub scene: PathBuf,
    /// Folder for the footage and its truth files.
    #[arg(short, long, default_value = "out/synth")]
    pub out: PathBuf,
    /// Override the scene's frame count.
    #[arg(long)]
    pub frames: Option<usize>,
}

pub fn run(a: SynthArgs) -> anyhow::Result<ExitCode> {
    let mut scene = Scene::from_toml_file(&a.scene)?;
    if let Some(n) = a.frames {
        scene.frames = n;
    }
    let bar = ProgressBar::new(scene.frames as u64);
    if !crate::cli::progress::interactive() {
        bar.set_draw_target(ProgressDrawTarget::hidden());
    }
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} frames {per_sec} ETA {eta}")
            .unwrap(),
    );
    bar.set_prefix(scene.name.clone());
    let summary = render(&scene, &a.out, |done, _| bar.set_position(done as u64))?;
    bar.finish_and_clear();
    eprintln!(
        "beamscope synth: {} frames at {:.0} frames/s -> {} (truth in {})",
        scene.frames,
        summary.frames_per_second_rendered,
        summary.footage.display(),
        summary.truth_frames.display()
    );
    Ok(ExitCode::SUCCESS)
}

#[derive(Args, Debug)]
pub struct SynthExperimentArgs {
    /// Experiment spec (TOML): η_d, cycles per run, a scene template, levels and runs.
    pub spec: PathBuf,
    /// Folder for every run's footage and the experiment's manifest.
    #[arg(short, long, default_value = "out/experiment")]
    pub out: PathBuf,
}

/// `beamscope synth-experiment SPEC --out DIR`: every run's footage and the manifest.
pub fn run_experiment(a: SynthExperimentArgs) -> anyhow::Result<ExitCode> {
    let spec = crate::synth::experiment::ExperimentSpec::load(&a.spec)?;
    let bar = crate::cli::progress::spinner("synth-experiment");
    let manifest = crate::synth::experiment::render_experiment(&spec, &a.out, |m| {
        bar.set_message(m.to_string());
        bar.tick();
    })?;
    bar.finish_and_clear();
    eprintln!(
        "beamscope synth-experiment: manifest -> {}",
        manifest.display()
    );
    Ok(ExitCode::SUCCESS)
}
