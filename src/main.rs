use std::process::ExitCode;

/// The version and the commit the binary was built from (build.rs).
const VERSION: &str = concat!(
    env!("CARGO_PKG_VERSION"),
    " (",
    env!("BEAMSCOPE_COMMIT"),
    ")"
);

fn main() -> ExitCode {
    match beamscope::cli::run(VERSION) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("beamscope: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
