//! `beamscope setup FOOTAGE [hints]`: what setup finds in the first frames, printed with a
//! confidence for each part and drawn on the setup frame, before a recording is extracted.

use super::extract::SceneArgs;
use crate::extract::hints::Hints;
use crate::extract::preview::preview;
use anyhow::Context;
use clap::Args;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Args, Debug)]
pub struct SetupArgs {
    /// Footage: .mraw/.cih/.cihx, .cine, a folder or glob of TIFF/PNG images, or a video.
    pub footage: PathBuf,
    #[command(flatten)]
    pub scene: SceneArgs,
    /// The annotated PNG (default: `<stem>.setup.png` in the current folder).
    #[arg(short, long)]
    pub out: Option<PathBuf>,
    /// Print the findings as JSON instead of text.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub hints: Hints,
}

pub fn run(a: SetupArgs) -> anyhow::Result<ExitCode> {
    let opts = a.scene.options(&a.hints);
    let mut src = crate::footage::open(&a.footage)?;
    let (p, frame) = preview(&mut *src, &opts)?;
    let out = a.out.unwrap_or_else(|| {
        PathBuf::from(format!(
            "{}.setup.png",
            crate::extract::files::stem_of(&a.footage)
        ))
    });
    crate::report::setup_image::write(&frame, &p, &out)
        .with_context(|| format!("drawing the setup of {}", a.footage.display()))?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&p)?);
    } else {
        println!("{}: setup frame {}", a.footage.display(), p.setup.frame);
        for f in &p.findings {
            println!(
                "  {:<10} {:<52} confidence {:.2}  ({})",
                f.part, f.value, f.confidence, f.why
            );
        }
        println!("  method     {}", p.method_note);
        if !p.hints_used.is_empty() {
            println!("  hints      {}", p.hints_used.join("; "));
        }
    }
    eprintln!(
        "beamscope setup: {} in {:.2} s -> {}",
        a.footage.display(),
        p.seconds,
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}
