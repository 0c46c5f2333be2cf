//! Every integration test of the `beamscope` crate, in one binary: each test binary links
//! the whole crate, and linking is most of what a test build costs. One module a stage,
//! plus the end-to-end experiment.

mod boundaries;
mod calibrate;
mod experiment;
mod extract;
mod footage;
mod free_end;
mod fuzz_corpus;
mod hardening;
mod header_mutations;
mod real_footage;
mod report_checks;
mod rest_axis;
mod setups;
mod synth;
mod video;

/// The `beamscope` binary with its video helper named, as an installed copy finds it
/// beside itself.
pub(crate) fn beamscope() -> std::process::Command {
    let mut command = std::process::Command::new(env!("CARGO_BIN_EXE_beamscope"));
    command.env(
        "BEAMSCOPE_VIDEO_HELPER",
        env!("CARGO_BIN_EXE_beamscope-video"),
    );
    command
}

/// Runs `command`, which must succeed; its standard error is the failure's message.
pub(crate) fn succeeded(command: &mut std::process::Command) -> std::process::Output {
    let out = command.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}
