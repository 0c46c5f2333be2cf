//! beamscope's video helper: decodes and encodes ordinary video files through OpenCV for
//! `beamscope`, which starts it only when footage or output is a video (see
//! `beamscope::footage::video`).

fn main() -> std::process::ExitCode {
    beamscope::footage::video::serve_helper(std::env::args_os().skip(1).collect())
}
