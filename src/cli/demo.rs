//! `beamscope demo [--out DIR]`: the whole pipeline on the bundled default experiment
//! (`fixtures/experiments/ci.toml`, compiled in). Its footage is rendered from the exact
//! model at both levels into a cache folder on first use (deterministic: same spec, same
//! frames) and then processed like any recording: extraction, frequency responses,
//! calibration at 0.2 g, validation at 0.5 g, figures, overlays and `report.html`.
//! Two runs are bad on purpose (one recorded before the transient died out, one with a
//! mislabelled frequency); the demo succeeds when they are found and reported.

use crate::calibrate::Objective;
use crate::cli::calibrate::{AcrossLevelsChoice, ModelChoice, TimeScaleChoice};
use crate::cli::run::{run_pipeline, RunArgs};
use crate::extract::Method;
use crate::synth::experiment::{render_experiment, ExperimentSpec};
use anyhow::Context;
use clap::Args;
use std::path::PathBuf;
use std::process::ExitCode;

/// The default experiment, the same file the end-to-end tests render.
pub const DEFAULT_EXPERIMENT: &str = include_str!("../../fixtures/experiments/ci.toml");

#[derive(Args, Debug, Clone)]
pub struct DemoArgs {
    /// Results folder for the demo's report and every file behind it.
    #[arg(short, long, default_value = "out/demo")]
    pub out: PathBuf,
    /// Where the rendered footage is kept between runs (default: the user's cache folder).
    #[arg(long)]
    pub cache: Option<PathBuf>,
    /// Leave out the overlay videos.
    #[arg(long)]
    pub no_overlays: bool,
}

/// FNV-1a: a stable name for the cache of one spec and one renderer version.
fn fingerprint(text: &str) -> u64 {
    let mut h: u64 = 0xcbf29ce484222325;
    for b in text.bytes().chain(env!("CARGO_PKG_VERSION").bytes()) {
        h ^= b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    h
}

fn default_cache() -> PathBuf {
    let base = std::env::var_os("XDG_CACHE_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")))
        .unwrap_or_else(|| PathBuf::from("out/cache"));
    base.join("beamscope")
        .join(format!("demo-{:016x}", fingerprint(DEFAULT_EXPERIMENT)))
}

pub fn run(a: DemoArgs) -> anyhow::Result<ExitCode> {
    let started = std::time::Instant::now();
    let spec = ExperimentSpec::parse(DEFAULT_EXPERIMENT, "the bundled default experiment")?;
    let cache = a.cache.clone().unwrap_or_else(default_cache);
    let runs: usize = spec.levels.iter().map(|l| l.runs.len()).sum();
    eprintln!(
        "beamscope demo: footage of {runs} runs at {} levels in {} (rendered on first use)",
        spec.levels.len(),
        cache.display()
    );
    let bar = crate::cli::progress::spinner("render");
    let manifest = render_experiment(&spec, &cache, |m| {
        bar.set_message(m.to_string());
        bar.tick();
    })
    .with_context(|| format!("rendering the default experiment into {}", cache.display()))?;
    bar.finish_and_clear();
    let rendered_s = started.elapsed().as_secs_f64();
    let outcome = run_pipeline(&RunArgs {
        manifest,
        out: a.out.clone(),
        method: Method::Auto,
        level: None,
        objective: Objective::Auto,
        no_overlays: a.no_overlays,
        model: ModelChoice::Auto,
        modes: 6,
        time_scale: TimeScaleChoice::Auto,
        across_levels: AcrossLevelsChoice::Each,
        drag: crate::cli::calibrate::DragChoice::Auto,
        amplitudes_only: false,
    })?;
    eprintln!(
        "beamscope demo: {:.0} s (footage ready after {rendered_s:.0} s)",
        started.elapsed().as_secs_f64()
    );
    match &outcome.report {
        Some(r) => {
            println!("Report: {}", r.html.display());
            Ok(if outcome.calibrated {
                ExitCode::SUCCESS
            } else {
                ExitCode::FAILURE
            })
        }
        None => Ok(ExitCode::FAILURE),
    }
}
