//! Puts the commit the binary was built from into `--version` (`BEAMSCOPE_COMMIT`): the
//! short hash from git, or `unknown` outside a checkout; and compiles the video helper's
//! luma decoder (`src/footage/video/luma.c`) against the system's FFmpeg, found with
//! pkg-config (Debian's `libavformat-dev` and `libavcodec-dev`, which `libopencv-dev`
//! already brings).

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn main() {
    let commit = git(&["rev-parse", "--short=10", "HEAD"]).unwrap_or_else(|| "unknown".into());
    println!("cargo:rustc-env=BEAMSCOPE_COMMIT={commit}");
    // a new commit moves the branch HEAD points to
    println!("cargo:rerun-if-changed=.git/HEAD");
    if let Ok(head) = std::fs::read_to_string(".git/HEAD") {
        if let Some(r) = head.trim().strip_prefix("ref: ") {
            println!("cargo:rerun-if-changed=.git/{r}");
        }
    }
    println!("cargo:rerun-if-changed=build.rs");
    luma_decoder();
}

fn luma_decoder() {
    let mut build = cc::Build::new();
    for lib in ["libavformat", "libavcodec", "libavutil"] {
        let found = pkg_config::Config::new()
            .probe(lib)
            .unwrap_or_else(|e| panic!("{lib} not found (install libavformat-dev): {e}"));
        build.includes(&found.include_paths);
    }
    build
        .file("src/footage/video/luma.c")
        .warnings(true)
        .compile("beamscope_luma");
    println!("cargo:rerun-if-changed=src/footage/video/luma.c");
}
