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
pub mod setup;
pub mod solve;
pub mod synth;

/// The developers' commands, listed apart from the user's in `--help`.
const DEVELOPER_COMMANDS: &str = "Developer commands (rendering truth, scoring, benchmarks):
  synth             Render footage with known truth from a scene file
  synth-experiment  Render a whole experiment (every run of every level) with its manifest
  evaluate          Accuracy of an extraction of rendered footage against its truth
  bench-charts      Draw the benchmark results (bench/*.json) as charts
See `beamscope help <command>` for each.";

#[derive(Parser, Debug)]
#[command(
    name = "beamscope",
    version,
    about = "Cantilever footage → centrelines, frequency responses and calibrated models",
    after_help = DEVELOPER_COMMANDS
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// The whole job on a manifest: frequency responses, calibration, validation, report.
    Run(run::RunArgs),
    /// The whole pipeline on the bundled default experiment, rendered on first use.
    Demo(demo::DemoArgs),
    /// What setup finds in the first frames, with confidences, drawn on the frame as a PNG.
    Setup(setup::SetupArgs),
    /// Extract centrelines and tip motion from footage.
    Extract(extract::ExtractArgs),
    /// Measured frequency responses from a manifest's runs (extract, steady state, peaks).
    Frf(frf::FrfArgs),
    /// Calibrate the Kelvin–Voigt damping against the model at one level; validate at the others.
    Calibrate(calibrate::CalibrateArgs),
    /// Redraw the figures, overlay videos and report.html from a results folder.
    Report(report::ReportArgs),
    /// Solve the exact or third-order model: frequency response with stability and folds.
    Solve(Box<solve::SolveArgs>),
    /// Print a footage file's metadata as JSON.
    Probe(footage::ProbeArgs),
    /// Write one frame of a footage file as PNG.
    Frame(footage::FrameArgs),
    /// Print a shell completion script (bash, zsh, fish, elvish, powershell).
    Completions(CompletionsArgs),
    /// Write beamscope's manual pages (roff), one per command, into a folder.
    Man(ManArgs),
    #[command(hide = true)]
    Synth(synth::SynthArgs),
    #[command(hide = true)]
    SynthExperiment(synth::SynthExperimentArgs),
    #[command(hide = true)]
    Evaluate(evaluate::EvaluateArgs),
    #[command(hide = true)]
    BenchCharts(report::BenchChartsArgs),
}

#[derive(clap::Args, Debug)]
pub struct CompletionsArgs {
    /// The shell to complete for.
    pub shell: clap_complete::Shell,
}

#[derive(clap::Args, Debug)]
pub struct ManArgs {
    /// Folder for beamscope.1 and beamscope-<command>.1.
    #[arg(short, long, default_value = "man")]
    pub out: std::path::PathBuf,
}

fn completions(a: CompletionsArgs, cmd: &mut clap::Command) -> anyhow::Result<ExitCode> {
    clap_complete::generate(a.shell, cmd, "beamscope", &mut std::io::stdout());
    Ok(ExitCode::SUCCESS)
}

fn man_pages(a: ManArgs, cmd: clap::Command) -> anyhow::Result<ExitCode> {
    use anyhow::Context;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let mut written = 0;
    let mut write = |name: String, page: &clap::Command| -> anyhow::Result<()> {
        let mut roff = Vec::new();
        clap_mangen::Man::new(page.clone()).render(&mut roff)?;
        let path = a.out.join(format!("{name}.1"));
        crate::io::write_atomic(&path, &roff)
            .with_context(|| format!("writing {}", path.display()))?;
        written += 1;
        Ok(())
    };
    write("beamscope".into(), &cmd)?;
    for sub in cmd.get_subcommands().filter(|s| !s.is_hide_set()) {
        let name = format!("beamscope-{}", sub.get_name());
        write(
            name.clone(),
            &sub.clone().display_name(name.clone()).bin_name(name),
        )?;
    }
    eprintln!("beamscope man: {written} pages in {}", a.out.display());
    Ok(ExitCode::SUCCESS)
}

/// Parses the command line and runs the command; `version` is what `--version` prints
/// (the binary adds the commit it was built from).
pub fn run(version: &'static str) -> anyhow::Result<ExitCode> {
    use clap::{CommandFactory, FromArgMatches};
    let mut cmd = Cli::command().version(version);
    let cli = Cli::from_arg_matches(&cmd.clone().get_matches())?;
    match cli.command {
        Command::Solve(a) => solve::run(*a),
        Command::Synth(a) => synth::run(a),
        Command::Extract(a) => extract::run(a),
        Command::Setup(a) => setup::run(a),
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
        Command::Completions(a) => completions(a, &mut cmd),
        Command::Man(a) => man_pages(a, cmd),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    fn undocumented(cmd: &clap::Command, path: &str, out: &mut Vec<String>) {
        for arg in cmd.get_arguments() {
            let id = arg.get_id().as_str();
            if matches!(id, "help" | "version") {
                continue;
            }
            if arg.get_help().is_none() && arg.get_long_help().is_none() {
                out.push(format!("{path} {id}"));
            }
        }
        for sub in cmd.get_subcommands() {
            if sub.get_about().is_none() && !sub.is_hide_set() {
                out.push(format!("{path} {} (no about)", sub.get_name()));
            }
            undocumented(sub, &format!("{path} {}", sub.get_name()), out);
        }
    }

    #[test]
    fn every_command_option_and_argument_has_help() {
        let mut missing = Vec::new();
        undocumented(&Cli::command(), "beamscope", &mut missing);
        assert!(missing.is_empty(), "no help text: {missing:#?}");
    }

    #[test]
    fn the_results_folder_is_shared_by_frf_calibrate_run_and_report() {
        let out = |args: &[&str]| -> std::path::PathBuf {
            let cli = Cli::try_parse_from(args).unwrap();
            match cli.command {
                Command::Frf(a) => a.out,
                Command::Calibrate(a) => a.out,
                Command::Run(a) => a.out,
                Command::Report(a) => a.out,
                _ => unreachable!(),
            }
        };
        for c in ["frf", "calibrate", "run", "report"] {
            assert_eq!(
                out(&["beamscope", c, "m.toml"]),
                std::path::Path::new(crate::results::DEFAULT_RESULTS_DIR),
                "{c}"
            );
        }
        // short flags for the common options
        assert_eq!(
            out(&["beamscope", "run", "m.toml", "-o", "x"]),
            std::path::Path::new("x")
        );
        Cli::try_parse_from([
            "beamscope",
            "calibrate",
            "m.toml",
            "-l",
            "0.5g",
            "-m",
            "exact",
        ])
        .unwrap();
        Cli::try_parse_from(["beamscope", "extract", "a.mraw", "-f", "1600", "-o", "x"]).unwrap();
    }
}
