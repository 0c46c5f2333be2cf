//! beamscope's luma reader: decodes a video's luma plane in order through FFmpeg alone, for
//! `beamscope`, which starts it for a video whose stream has one and moves to
//! `beamscope-video` (OpenCV) for everything else (see `beamscope::footage::video`).

fn main() -> std::process::ExitCode {
    beamscope::footage::video::serve_luma_helper(std::env::args_os().skip(1).collect())
}
