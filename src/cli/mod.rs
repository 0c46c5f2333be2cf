//! The `beamscope` command line: one module per subcommand, each a `run` that returns an
//! exit code or an error with context. Parsing lives here; work lives in the stages.

use clap::{Parser, Subcommand};
use std::process::ExitCode;

pub mod calibrate;
pub mod demo;
pub mod evaluate;
pub mod extract;
pub mod footage;
pub mod frf;
pub mod progress;
pub mod report;
pub mod run;
pub mod solve;
pub mod synth;

#[derive(Parser, Debug)]
#[command(
    name = "beamscope",
    version,
    about = "Cantilever footage → centrelines, frequency responses and calibrated models"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Solve the exact or third-order model: frequency response with stability and folds.
    Solve(Box<solve::SolveArgs>),
    /// Extract centrelines and tip motion from footage.
    Extract(extract::ExtractArgs),
    /// Accuracy of an extraction of rendered footage against its exact truth.
    Evaluate(evaluate::EvaluateArgs),
    /// Render footage of the experiment with known truth from a scene file.
    Synth(synth::SynthArgs),
    /// Render a whole experiment (every run of every level) from the model, with its manifest.
    SynthExperiment(synth::SynthExperimentArgs),
    /// Measured frequency responses from a manifest's runs (extract, steady state, peaks).
    Frf(frf::FrfArgs),
    /// The whole job on a manifest: frequency responses, calibration, validation, report.
    Run(run::RunArgs),
    /// The whole pipeline on the bundled default experiment, rendered on first use.
    Demo(demo::DemoArgs),
    /// Redraw the figures, overlay videos and report.html from a results folder.
    Report(report::ReportArgs),
    /// Draw the benchmark results (bench/extract.json, bench/solver.json) as charts.
    BenchCharts(report::BenchChartsArgs),
    /// Calibrate the Kelvin–Voigt damping against the model at one level; validate at the others.
    Calibrate(calibrate::CalibrateArgs),
    /// Print a footage file's metadata as JSON.
    Probe(footage::ProbeArgs),
    /// Write one frame of a footage file as PNG.
    Frame(footage::FrameArgs),
}

pub fn run() -> anyhow::Result<ExitCode> {
    let cli = Cli::parse();
    match cli.command {
        Command::Solve(a) => solve::run(*a),
        Command::Synth(a) => synth::run(a),
        Command::Extract(a) => extract::run(a),
        Command::Evaluate(a) => evaluate::run(a),
        Command::SynthExperiment(a) => synth::run_experiment(a),
        Command::Frf(a) => frf::run(a),
        Command::Calibrate(a) => calibrate::run(a),
        Command::Run(a) => run::run(a),
        Command::Report(a) => report::run(a),
        Command::BenchCharts(a) => report::bench_charts(a),
        Command::Demo(a) => demo::run(a),
        Command::Probe(a) => footage::probe(a),
        Command::Frame(a) => footage::frame(a),
    }
}
