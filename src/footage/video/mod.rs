//! Ordinary video files (AVI, MKV, MP4, MOV, …), read and written through OpenCV's FFmpeg
//! backend in a helper process, `beamscope-video`.
//!
//! A container's frame rate is the rate it plays at, not the rate the camera recorded at:
//! high-speed cameras export at 30 fps, and AVI/MKV muxers round rates above 1000 fps. So a
//! [`VideoFile`] never takes its recording rate from the container; it reports the
//! container's rate as `container_rate_hz` and waits for `--fps` or the manifest, noting
//! the mismatch when both exist. Frames are decoded one at a time (sequential reads are
//! cheap; out-of-order reads seek). The [`VideoWriter`] writes lossless FFV1 in MKV by
//! default, grey or colour, to a temporary name renamed on [`VideoWriter::finish`].
//!
//! Why a helper: OpenCV's video I/O links some 240 shared libraries, and resolving their
//! symbols cost every beamscope command 0.12 s at start, video or not. The helper
//! ([`opencv`], protocol in [`wire`]) is started only for a video file; the types here
//! speak to it over its standard input and output, and behave as an in-process reader and
//! writer would (the same errors, naming the same files).

pub mod opencv;
pub mod wire;

use super::{apply_rate, check_index, time_of, FootageError, FootageInfo, Frame, FrameSource};
use super::{Pixels, Result};
use std::ffi::OsString;
use std::io::{BufRead, BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};

/// Which codec a [`VideoWriter`] uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Codec {
    /// Lossless FFV1 (MKV): for footage that will be measured again.
    Ffv1,
    /// MPEG-4 part 2 (`mp4v`): small files for viewing overlays.
    Mp4v,
}

impl Codec {
    fn name(self) -> &'static str {
        match self {
            Codec::Ffv1 => "ffv1",
            Codec::Mp4v => "mp4v",
        }
    }

    fn from_name(s: &str) -> Option<Codec> {
        match s {
            "ffv1" => Some(Codec::Ffv1),
            "mp4v" => Some(Codec::Mp4v),
            _ => None,
        }
    }
}

/// The helper's file name.
pub const HELPER: &str = "beamscope-video";

/// Where the helper is: `BEAMSCOPE_VIDEO_HELPER`, else beside the running program (or one
/// folder up, where cargo puts test programs), else on `PATH`.
fn helper_program() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("BEAMSCOPE_VIDEO_HELPER") {
        return Some(PathBuf::from(p));
    }
    let exe = std::env::current_exe().ok()?;
    let beside = exe
        .parent()
        .into_iter()
        .flat_map(|d| [d.join(HELPER), d.join("..").join(HELPER)]);
    let on_path = std::env::var_os("PATH")
        .map(|p| {
            std::env::split_paths(&p)
                .map(|d| d.join(HELPER))
                .collect::<Vec<_>>()
        })
        .unwrap_or_default();
    beside.chain(on_path).find(|p| p.is_file())
}

/// A running helper and its pipes.
struct Helper {
    child: Child,
    to: Option<BufWriter<ChildStdin>>,
    from: BufReader<ChildStdout>,
    /// The video it works on, for errors.
    path: PathBuf,
}

impl Helper {
    fn start(path: &Path, args: Vec<OsString>) -> Result<Helper> {
        let program = helper_program().ok_or_else(|| FootageError::Unsupported {
            path: path.to_path_buf(),
            reason: format!(
                "video files are decoded and encoded by the helper program {HELPER}, which is not beside {} nor on PATH (it is built with beamscope: cargo build --release)",
                std::env::current_exe()
                    .map(|e| e.display().to_string())
                    .unwrap_or_else(|_| "this program".into())
            ),
        })?;
        let mut child = Command::new(&program)
            .args(args)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .map_err(|e| FootageError::Unsupported {
                path: path.to_path_buf(),
                reason: format!(
                    "could not start the video helper {}: {e}",
                    program.display()
                ),
            })?;
        let to = child.stdin.take().map(BufWriter::new);
        let from = BufReader::new(child.stdout.take().expect("piped stdout"));
        Ok(Helper {
            child,
            to,
            from,
            path: path.to_path_buf(),
        })
    }

    fn broken(&self, what: std::io::Error) -> FootageError {
        FootageError::Unsupported {
            path: self.path.clone(),
            reason: format!("the video helper {HELPER} stopped answering: {what}"),
        }
    }

    fn send(&mut self, line: &str, payload: &[u8]) -> Result<()> {
        let Some(to) = self.to.as_mut() else {
            return Err(self.broken(std::io::Error::other("its input is closed")));
        };
        let sent = writeln!(to, "{line}")
            .and_then(|_| to.write_all(payload))
            .and_then(|_| to.flush());
        sent.map_err(|e| self.broken(e))
    }

    /// The fields of an `ok` reply, or the helper's error as it would have been raised here.
    fn reply(&mut self) -> Result<String> {
        match wire::read_reply(&mut self.from) {
            Ok(Some(Ok(fields))) => Ok(fields),
            Ok(Some(Err(json))) => Err(match serde_json::from_str::<wire::WireError>(&json) {
                Ok(e) => e.into(),
                Err(_) => self.broken(std::io::Error::other(json)),
            }),
            Ok(None) => Err(self.broken(std::io::Error::other("it exited"))),
            Err(e) => Err(self.broken(e)),
        }
    }
}

impl Drop for Helper {
    fn drop(&mut self) {
        // End of input tells the helper to stop (abandoning an unfinished video); waiting
        // means its files are settled when this returns.
        drop(self.to.take());
        let _ = self.child.wait();
    }
}

/// A video file, decoded by the helper.
pub struct VideoFile {
    info: FootageInfo,
    container_rate_hz: Option<f64>,
    helper: Helper,
}

impl VideoFile {
    pub fn open(path: &Path) -> Result<Self> {
        if !path.is_file() {
            return Err(FootageError::io(
                path,
                std::io::Error::from(std::io::ErrorKind::NotFound),
            ));
        }
        let mut helper = Helper::start(path, vec!["read".into(), path.as_os_str().into()])?;
        let fields = helper.reply()?;
        let opened: wire::Opened =
            serde_json::from_str(&fields).map_err(|e| helper.broken(std::io::Error::other(e)))?;
        Ok(VideoFile {
            info: opened.info,
            container_rate_hz: opened.container_rate_hz,
            helper,
        })
    }

    /// The rate the container plays at (not the recording rate).
    pub fn container_rate_hz(&self) -> Option<f64> {
        self.container_rate_hz
    }
}

impl FrameSource for VideoFile {
    fn info(&self) -> &FootageInfo {
        &self.info
    }

    fn read_frame(&mut self, index: usize) -> Result<Frame> {
        check_index(&self.info, index)?;
        self.helper.send(&format!("frame {index}"), &[])?;
        let fields = self.helper.reply()?;
        let bad = |h: &Helper| h.broken(std::io::Error::other(format!("frame header {fields:?}")));
        let f: Vec<usize> = fields
            .split_whitespace()
            .map(|v| v.parse::<usize>())
            .collect::<std::result::Result<_, _>>()
            .map_err(|_| bad(&self.helper))?;
        let [width, height, bit_depth, bytes_per_px] = f[..] else {
            return Err(bad(&self.helper));
        };
        if width != self.info.width
            || height != self.info.height
            || !(1..=2).contains(&bytes_per_px)
        {
            return Err(bad(&self.helper));
        }
        let mut bytes = vec![0u8; width * height * bytes_per_px];
        self.helper
            .from
            .read_exact(&mut bytes)
            .map_err(|e| self.helper.broken(e))?;
        let pixels = if bytes_per_px == 1 {
            Pixels::U8(bytes)
        } else {
            Pixels::U16(
                bytes
                    .chunks_exact(2)
                    .map(|b| u16::from_le_bytes([b[0], b[1]]))
                    .collect(),
            )
        };
        Ok(Frame {
            index,
            time_s: time_of(index, self.info.recording_rate_hz),
            width,
            height,
            bit_depth: bit_depth as u32,
            pixels,
        })
    }

    fn set_recording_rate(&mut self, fps: f64) -> Option<String> {
        let note = apply_rate(&mut self.info, fps);
        if let Some(c) = self.container_rate_hz {
            if ((c - fps) / fps).abs() > 1e-6 {
                let n = format!(
                    "the container plays at {c} fps; the recording rate {fps} fps (given) is used"
                );
                self.info.warnings.push(n.clone());
                return Some(note.map_or(n.clone(), |m| format!("{m}; {n}")));
            }
        }
        note
    }
}

/// Streams frames into a video file at a chosen playback rate, encoded by the helper.
pub struct VideoWriter {
    helper: Helper,
    final_path: PathBuf,
    width: usize,
    height: usize,
    colour: bool,
    frames: usize,
}

impl VideoWriter {
    /// `colour` frames are BGR-interleaved bytes; grey frames are one byte per pixel.
    pub fn create(
        path: &Path,
        codec: Codec,
        playback_fps: f64,
        width: usize,
        height: usize,
        colour: bool,
    ) -> Result<Self> {
        let args: Vec<OsString> = vec![
            "write".into(),
            path.as_os_str().into(),
            codec.name().into(),
            playback_fps.to_string().into(),
            width.to_string().into(),
            height.to_string().into(),
            (colour as u8).to_string().into(),
        ];
        let mut helper = Helper::start(path, args)?;
        helper.reply()?;
        Ok(VideoWriter {
            helper,
            final_path: path.to_path_buf(),
            width,
            height,
            colour,
            frames: 0,
        })
    }

    /// Writes one frame: grey bytes, or BGR-interleaved bytes for a colour writer.
    pub fn write(&mut self, bytes: &[u8]) -> Result<()> {
        let want = self.width * self.height * if self.colour { 3 } else { 1 };
        if bytes.len() != want {
            return Err(FootageError::BadFrame {
                path: self.final_path.clone(),
                index: self.frames,
                reason: format!("{} bytes given, {want} expected", bytes.len()),
            });
        }
        self.helper.send(&format!("frame {}", bytes.len()), bytes)?;
        self.helper.reply()?;
        self.frames += 1;
        Ok(())
    }

    /// Writes a grey 8-bit frame (16-bit frames are scaled to 8 bits).
    pub fn write_frame(&mut self, frame: &Frame) -> Result<()> {
        if self.colour {
            let grey = to_u8(frame);
            let bgr: Vec<u8> = grey.iter().flat_map(|&g| [g, g, g]).collect();
            self.write(&bgr)
        } else {
            self.write(&to_u8(frame))
        }
    }

    /// Closes the container and moves it to its final name.
    pub fn finish(mut self) -> Result<usize> {
        self.helper.send("finish", &[])?;
        let fields = self.helper.reply()?;
        fields.trim().parse().map_err(|_| {
            self.helper
                .broken(std::io::Error::other(format!("finish {fields:?}")))
        })
    }
}

/// A frame's pixels as 8-bit grey.
pub fn to_u8(frame: &Frame) -> Vec<u8> {
    match &frame.pixels {
        Pixels::U8(p) => p.clone(),
        Pixels::U16(p) => {
            let shift = frame.bit_depth.saturating_sub(8);
            p.iter().map(|&v| (v >> shift).min(255) as u8).collect()
        }
    }
}

/// The helper's side: `beamscope-video read PATH` or `beamscope-video write …` (see
/// [`wire`]), serving one client over standard input and output until its input ends.
pub fn serve_helper(args: Vec<OsString>) -> std::process::ExitCode {
    let stdin = std::io::stdin().lock();
    let stdout = std::io::stdout().lock();
    let (mut input, mut output) = (BufReader::new(stdin), BufWriter::new(stdout));
    let args: Vec<String> = args
        .into_iter()
        .map(|a| a.to_string_lossy().into_owned())
        .collect();
    let served = match args.iter().map(String::as_str).collect::<Vec<_>>()[..] {
        ["read", path] => opencv::serve_read(Path::new(path), &mut input, &mut output),
        ["write", path, codec, fps, width, height, colour] => {
            let parsed = (
                Codec::from_name(codec),
                fps.parse::<f64>().ok(),
                width.parse::<usize>().ok(),
                height.parse::<usize>().ok(),
                colour.parse::<u8>().ok(),
            );
            match parsed {
                (Some(codec), Some(fps), Some(w), Some(h), Some(c)) => opencv::serve_write(
                    Path::new(path),
                    (codec, fps, w, h, c == 1),
                    &mut input,
                    &mut output,
                ),
                _ => {
                    eprintln!("{HELPER}: bad write arguments {args:?}");
                    return std::process::ExitCode::from(2);
                }
            }
        }
        _ => {
            eprintln!(
                "{HELPER}: beamscope's video helper, started by beamscope itself.\nusage: {HELPER} read PATH | {HELPER} write PATH CODEC FPS WIDTH HEIGHT COLOUR"
            );
            return std::process::ExitCode::from(2);
        }
    };
    match served {
        Ok(()) => std::process::ExitCode::SUCCESS,
        // the client has gone: nothing to tell it
        Err(_) => std::process::ExitCode::FAILURE,
    }
}

/// Reads request lines until input ends.
fn next_request(input: &mut impl BufRead) -> std::io::Result<Option<String>> {
    let mut line = String::new();
    Ok((input.read_line(&mut line)? > 0).then_some(line))
}
