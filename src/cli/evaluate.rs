//! `beamscope evaluate SCENE.toml --extracted DIR`: accuracy of an extraction of rendered
//! footage against the scene's exact truth, as JSON.

use crate::records::{read_frames_csv, read_shapes_csv};
use crate::synth::{build_motion, evaluate::evaluate, Scene};
use anyhow::Context;
use clap::Args;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Args, Debug)]
pub struct EvaluateArgs {
    /// The scene (TOML) the footage was rendered from by `beamscope synth`.
    pub scene: PathBuf,
    /// Folder with `<name>.frames.csv` and `<name>.shapes.csv` from `beamscope extract`.
    #[arg(long)]
    pub extracted: PathBuf,
    /// Stem of the extracted files (default: the scene's name).
    #[arg(long)]
    pub stem: Option<String>,
    /// Frames the footage was rendered with, where `synth --frames` overrode the scene's.
    #[arg(long)]
    pub frames: Option<usize>,
}

pub fn run(a: EvaluateArgs) -> anyhow::Result<ExitCode> {
    let mut scene = Scene::from_toml_file(&a.scene)?;
    if let Some(n) = a.frames {
        scene.frames = n;
    }
    let stem = a.stem.unwrap_or_else(|| scene.name.clone());
    let frames = read_frames_csv(&a.extracted.join(format!("{stem}.frames.csv")))
        .context("reading frames")?;
    let shapes = read_shapes_csv(&a.extracted.join(format!("{stem}.shapes.csv")))
        .context("reading shapes")?;
    let motion = build_motion(&scene)?;
    let acc = evaluate(&scene, &motion, &frames, &shapes, false);
    // frames reported ok although more than a pixel off: each is a failure of the flags
    let over: Vec<serde_json::Value> = acc
        .frame_max_px
        .iter()
        .zip(&acc.status)
        .zip(&frames)
        .filter(|((m, s), _)| **m > 1.0 && **s == crate::records::FrameStatus::Ok)
        .map(|((m, _), f)| serde_json::json!({"frame": f.frame, "worst_px": m, "quality": f.quality}))
        .collect();
    let v = serde_json::json!({
        "accuracy": acc,
        "ok_frames_over_1px": over.len(),
        "ok_frames_over_1px_list": over,
    });
    println!("{}", serde_json::to_string_pretty(&v)?);
    Ok(ExitCode::SUCCESS)
}
