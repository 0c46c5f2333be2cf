use std::process::ExitCode;

fn main() -> ExitCode {
    match beamscope::cli::run() {
        Ok(code) => code,
        Err(e) => {
            eprintln!("beamscope: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
