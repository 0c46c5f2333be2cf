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
//! writer would (the same errors, naming the same files). A stream with an 8-bit luma
//! plane is read in order by a lighter helper, `beamscope-luma` ([`luma_reader`]), which
//! loads FFmpeg alone; a [`VideoFile`] moves to the OpenCV helper for a frame the luma
//! reader cannot reach going forward.

mod luma;
mod luma_reader;
pub mod opencv;
pub mod ring;
mod serve;
pub mod wire;

use super::{apply_rate, time_of, FootageError, FootageInfo, Frame, FrameSource};
use super::{Pixels, Result};
use std::collections::VecDeque;
use std::ffi::OsString;
use std::io::{BufRead, BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::sync::mpsc::{sync_channel, Receiver, RecvTimeoutError, SyncSender};
use std::sync::{Arc, OnceLock};
use std::time::Duration;

/// Which codec a [`VideoWriter`] uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Codec {
    /// Lossless FFV1 (MKV): for footage that will be measured again.
    Ffv1,
    /// MPEG-4 part 2 (`mp4v`): small files most players take, but no browser.
    Mp4v,
    /// H.264 (`avc1`, through libx264) in MP4: what browsers play.
    H264,
    /// VP9 in WebM: what browsers play where no H.264 encoder is installed.
    Vp9,
    /// Motion JPEG in AVI: every frame a key frame, as some cameras export.
    Mjpeg,
}

impl Codec {
    fn name(self) -> &'static str {
        match self {
            Codec::Ffv1 => "ffv1",
            Codec::Mp4v => "mp4v",
            Codec::H264 => "h264",
            Codec::Vp9 => "vp9",
            Codec::Mjpeg => "mjpeg",
        }
    }

    fn from_name(s: &str) -> Option<Codec> {
        [
            Codec::Ffv1,
            Codec::Mp4v,
            Codec::H264,
            Codec::Vp9,
            Codec::Mjpeg,
        ]
        .into_iter()
        .find(|c| c.name() == s)
    }

    /// The file extension of the container this codec is written in.
    pub fn extension(self) -> &'static str {
        match self {
            Codec::Ffv1 => "mkv",
            Codec::Mp4v | Codec::H264 => "mp4",
            Codec::Vp9 => "webm",
            Codec::Mjpeg => "avi",
        }
    }

    /// The MIME type a web page declares for it. H.264's profile is libx264's choice (High
    /// at its defaults), so no `codecs` parameter claims one.
    pub fn mime(self) -> &'static str {
        match self {
            Codec::Ffv1 => "video/x-matroska",
            Codec::Mp4v => "video/mp4",
            Codec::H264 => "video/mp4",
            Codec::Vp9 => "video/webm; codecs=\"vp9\"",
            Codec::Mjpeg => "video/x-msvideo",
        }
    }
}

/// Where a video is written until it is whole: a hidden name beside the final one, keeping
/// its extension (OpenCV picks the container from it).
pub fn partial_path(path: &Path, writer_pid: u32) -> PathBuf {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().into_owned())
        .unwrap_or_else(|| "mkv".into());
    let stem = path
        .file_stem()
        .map(|e| e.to_string_lossy().into_owned())
        .unwrap_or_default();
    // the writing process's id keeps two writers of one name (two runs on one folder) apart
    path.with_file_name(format!(".{stem}.{writer_pid}.partial.{ext}"))
}

/// The helper's file name.
pub const HELPER: &str = "beamscope-video";

/// The file name of the helper that reads a stream's luma plane forward, without OpenCV
/// ([`luma_reader`]); it is looked for beside [`HELPER`].
pub const LUMA_HELPER: &str = "beamscope-luma";

/// Frames a decoder steps forward through rather than seek over: decoding a few dozen
/// frames costs less than a seek, which in a file without a seek index costs about a second.
const STEP_FORWARD_FRAMES: usize = 96;

/// Whether a decoder that reads only forward, next returning frame `next`, can give frame
/// `index`: by stepping a few frames on, or by reopening for one of the first frames.
fn luma_reaches(next: usize, index: usize) -> bool {
    if index >= next {
        index - next <= STEP_FORWARD_FRAMES
    } else {
        index <= STEP_FORWARD_FRAMES
    }
}

/// The luma helper beside the OpenCV one, unless `BEAMSCOPE_VIDEO_DECODER=opencv` asks
/// for OpenCV alone (the escape hatch, and the benchmark's A/B).
fn luma_helper_program() -> Option<PathBuf> {
    if std::env::var_os("BEAMSCOPE_VIDEO_DECODER").is_some_and(|v| v == "opencv") {
        return None;
    }
    let beside = helper_program()?.parent()?.join(LUMA_HELPER);
    beside.is_file().then_some(beside)
}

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

/// How long the client waits for any one answer of the helper before it gives the video up
/// as hung: long enough for a seek in a long file without a seek index, short enough that
/// a decoder stuck on a crafted file ends in an error. `BEAMSCOPE_VIDEO_TIMEOUT_S` overrides.
const DEFAULT_TIMEOUT_S: f64 = 120.0;

/// What a [`VideoFile`] keeps of the frames it read last: enough for extraction's first
/// frames (setup reads 5, the axis 16) at 1024² in 8 bits, and one frame of any size.
const RECENT_FRAMES_BYTES: usize = 24 << 20;
const RECENT_FRAMES_MAX: usize = 20;

/// Frames a sequential reader asks for ahead of the one it is reading, so that the helper
/// decodes the next frames while the caller works on this one.
const READ_AHEAD_FRAMES: usize = 8;

fn helper_timeout() -> Duration {
    let s = std::env::var("BEAMSCOPE_VIDEO_TIMEOUT_S")
        .ok()
        .and_then(|v| v.parse::<f64>().ok())
        .filter(|s| s.is_finite() && *s > 0.0)
        .unwrap_or(DEFAULT_TIMEOUT_S);
    Duration::from_secs_f64(s)
}

/// One answer of the helper, as its reading thread delivers it.
enum Reply {
    Ok(String),
    Frame(wire::FrameHeader, Vec<u8>),
    Err(FootageError),
    /// The pipe broke or the helper exited.
    Gone(std::io::Error),
}

/// A running helper and its pipes. A thread reads its answers as they come, so that the
/// helper never waits on a full pipe while the client works, and so that a helper that
/// stops answering is noticed after the timeout rather than waited on for ever.
struct Helper {
    child: Child,
    to: Option<BufWriter<ChildStdin>>,
    replies: Option<Receiver<Reply>>,
    /// The video it works on, for errors.
    path: PathBuf,
    timeout: Duration,
    /// Where the helper puts decoded pixels once it has been told (see [`ring`]).
    ring: Arc<OnceLock<ring::ClientRing>>,
}

impl Helper {
    fn start_program(
        program: Option<&Path>,
        path: &Path,
        args: Vec<OsString>,
        share: Option<&ring::SharedFile>,
    ) -> Result<Helper> {
        let program = program.map(Path::to_path_buf).or_else(helper_program);
        let program = program.ok_or_else(|| FootageError::Unsupported {
            path: path.to_path_buf(),
            reason: format!(
                "video files are decoded and encoded by the helper program {HELPER}, which is not beside {} nor on PATH (it is built with beamscope: cargo build --release)",
                std::env::current_exe()
                    .map(|e| e.display().to_string())
                    .unwrap_or_else(|_| "this program".into())
            ),
        })?;
        let mut command = Command::new(&program);
        command
            .args(args)
            .env(PARENT_ENV, std::process::id().to_string())
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit());
        #[cfg(unix)]
        if let Some(share) = share {
            use std::os::unix::process::CommandExt;
            let fd = share.raw_fd();
            command.env(ring::FD_ENV, fd.to_string());
            // SAFETY: the hook runs between fork and exec and makes only fcntl calls.
            unsafe {
                command.pre_exec(move || ring::keep_open_across_exec(fd));
            }
        }
        #[cfg(not(unix))]
        let _ = share;
        let mut child = command.spawn().map_err(|e| FootageError::Unsupported {
            path: path.to_path_buf(),
            reason: format!(
                "could not start the video helper {}: {e}",
                program.display()
            ),
        })?;
        let to = child.stdin.take().map(BufWriter::new);
        let from = BufReader::new(child.stdout.take().expect("piped stdout"));
        let (send, replies) = sync_channel(READ_AHEAD_FRAMES + 1);
        let video = path.to_path_buf();
        let ring = Arc::new(OnceLock::new());
        let ring_for_reader = Arc::clone(&ring);
        std::thread::Builder::new()
            .name(format!("{HELPER} reader"))
            .spawn(move || read_replies(from, &video, send, &ring_for_reader))
            .map_err(|e| FootageError::Unsupported {
                path: path.to_path_buf(),
                reason: format!("could not start the thread reading the video helper: {e}"),
            })?;
        Ok(Helper {
            child,
            to,
            replies: Some(replies),
            path: path.to_path_buf(),
            timeout: helper_timeout(),
            ring,
        })
    }

    fn broken(&self, what: impl std::fmt::Display) -> FootageError {
        FootageError::Unsupported {
            path: self.path.clone(),
            reason: format!("the video helper {HELPER} stopped answering: {what}"),
        }
    }

    fn send(&mut self, line: &str, payload: &[u8]) -> Result<()> {
        let Some(to) = self.to.as_mut() else {
            return Err(self.broken("its input is closed"));
        };
        let sent = writeln!(to, "{line}")
            .and_then(|_| to.write_all(payload))
            .and_then(|_| to.flush());
        sent.map_err(|e| self.broken(e))
    }

    /// The next answer; a helper silent for the timeout is killed, and the error says so.
    fn next(&mut self, waiting_for: &str) -> Result<Reply> {
        let Some(replies) = self.replies.as_ref() else {
            return Err(self.broken("it was stopped after an earlier failure"));
        };
        match replies.recv_timeout(self.timeout) {
            Ok(Reply::Gone(e)) => Err(self.broken(e)),
            Ok(r) => Ok(r),
            Err(RecvTimeoutError::Disconnected) => Err(self.broken("it exited")),
            Err(RecvTimeoutError::Timeout) => {
                self.stop();
                Err(FootageError::Unsupported {
                    path: self.path.clone(),
                    reason: format!(
                        "the video helper gave no answer for {:.0} s while {waiting_for}: the decoder hangs on this file (stopped; BEAMSCOPE_VIDEO_TIMEOUT_S sets the wait)",
                        self.timeout.as_secs_f64()
                    ),
                })
            }
        }
    }

    /// The fields of an `ok` answer, or the helper's error as it would have been raised here.
    fn reply(&mut self, waiting_for: &str) -> Result<String> {
        match self.next(waiting_for)? {
            Reply::Ok(fields) => Ok(fields),
            Reply::Err(e) => Err(e),
            Reply::Frame(..) => Err(self.broken("a frame came where none was asked for")),
            Reply::Gone(e) => Err(self.broken(e)),
        }
    }

    /// Sizes the shared file for frames of `info`'s size and tells the helper to use it.
    /// A helper that cannot map it keeps sending pixels on the pipe, as it would without.
    fn share_ring(&mut self, share: ring::SharedFile, info: &FootageInfo) -> Result<()> {
        let bytes_per_px = if info.storage_bits > 8 { 2 } else { 1 };
        let Ok(r) = share.into_ring(info.width * info.height * bytes_per_px) else {
            return Ok(());
        };
        self.send(&format!("ring {} {}", ring::SLOTS, r.slot_bytes()), &[])?;
        match self.next("setting up the shared ring")? {
            Reply::Ok(_) => {
                let _ = self.ring.set(r);
                Ok(())
            }
            Reply::Err(_) => Ok(()),
            Reply::Frame(..) => Err(self.broken("a frame came where none was asked for")),
            Reply::Gone(e) => Err(self.broken(e)),
        }
    }

    /// Kills the helper: nothing it was doing is wanted.
    fn stop(&mut self) {
        drop(self.to.take());
        drop(self.replies.take());
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The helper's answers, read as they come: the reading thread of [`Helper`]. It ends when
/// the helper's output closes or the client has gone. A frame in the shared ring is copied
/// out here, before the next line is read (the ring's invariant, [`ring`]).
fn read_replies(
    mut from: BufReader<ChildStdout>,
    path: &Path,
    send: SyncSender<Reply>,
    ring: &OnceLock<ring::ClientRing>,
) {
    loop {
        let reply = match wire::read_reply(&mut from) {
            Ok(Some(wire::ReplyLine::Ok(fields))) => Reply::Ok(fields),
            Ok(Some(wire::ReplyLine::Frame(h))) => match h.slot {
                Some(slot) => match ring.get().and_then(|r| r.copy_out(slot, h.payload_len())) {
                    Some(bytes) => Reply::Frame(h, bytes),
                    None => Reply::Gone(std::io::Error::other(format!(
                        "a frame of {} bytes in slot {slot} of a shared ring that does not hold it",
                        h.payload_len()
                    ))),
                },
                None => {
                    let mut bytes = vec![0u8; h.payload_len()];
                    match from.read_exact(&mut bytes) {
                        Ok(()) => Reply::Frame(h, bytes),
                        Err(e) => Reply::Gone(e),
                    }
                }
            },
            Ok(Some(wire::ReplyLine::Err(json))) => {
                match serde_json::from_str::<wire::WireError>(&json) {
                    Ok(e) => Reply::Err(e.into()),
                    Err(_) => Reply::Err(FootageError::Unsupported {
                        path: path.to_path_buf(),
                        reason: format!("the video helper said {json:?}"),
                    }),
                }
            }
            Ok(None) => Reply::Gone(std::io::Error::other("it exited")),
            Err(e) => Reply::Gone(e),
        };
        let last = matches!(reply, Reply::Gone(_));
        if send.send(reply).is_err() || last {
            return;
        }
    }
}

impl Drop for Helper {
    fn drop(&mut self) {
        self.close_and_wait();
    }
}

impl Helper {
    /// End of input tells the helper to stop (abandoning an unfinished video); waiting
    /// means its files are settled when this returns. A helper that does not end within a
    /// few seconds is stuck, and killed.
    fn close_and_wait(&mut self) {
        drop(self.to.take());
        drop(self.replies.take());
        let deadline = std::time::Instant::now() + Duration::from_secs(5);
        while std::time::Instant::now() < deadline {
            match self.child.try_wait() {
                Ok(Some(_)) | Err(_) => return,
                Ok(None) => std::thread::sleep(Duration::from_millis(5)),
            }
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A video file, decoded by the helper. Read in order, the helper decodes a few frames
/// ahead of the caller; out of order, the frames asked for ahead are drained and the helper
/// seeks (or steps forward) to the new one.
pub struct VideoFile {
    info: FootageInfo,
    container_rate_hz: Option<f64>,
    helper: Helper,
    /// While the luma helper reads (`beamscope-luma`), the frame its decoder gives next
    /// once every request sent is answered; None once the OpenCV helper reads.
    luma_next: Option<usize>,
    /// Frames asked for and not yet read, in the order asked.
    requested: VecDeque<usize>,
    /// The stream's first frames as read, up to [`RECENT_FRAMES_BYTES`]: extraction's setup
    /// and axis read them before tracking reads them all, and get them again without a
    /// second decode (which would reopen the file).
    recent: VecDeque<Frame>,
    /// The frame read last, to tell reading in order from a jump.
    last_read: Option<usize>,
    /// The first index past the stream's end, once decoding has stopped.
    end: Option<usize>,
}

impl VideoFile {
    pub fn open(path: &Path) -> Result<Self> {
        if !path.is_file() {
            return Err(FootageError::io(
                path,
                std::io::Error::from(std::io::ErrorKind::NotFound),
            ));
        }
        // the luma helper where it can read the stream, else (its error is OpenCV's to
        // give, in its own words) the OpenCV one
        let on_luma = luma_helper_program().and_then(|p| Self::start_reader(Some(&p), path).ok());
        let luma_next = on_luma.is_some().then_some(1);
        let (helper, opened) = match on_luma {
            Some(started) => started,
            None => Self::start_reader(None, path)?,
        };
        Ok(VideoFile {
            info: opened.info,
            container_rate_hz: opened.container_rate_hz,
            helper,
            luma_next,
            requested: VecDeque::new(),
            recent: VecDeque::new(),
            last_read: None,
            end: None,
        })
    }

    /// A reading helper (`program`, else the OpenCV one) started on `path`, with its
    /// shared ring set up, and what it says of the video.
    fn start_reader(program: Option<&Path>, path: &Path) -> Result<(Helper, wire::Opened)> {
        let share = ring::SharedFile::create();
        let args = vec!["read".into(), path.as_os_str().into()];
        let mut helper = Helper::start_program(program, path, args, share.as_ref())?;
        let fields = helper.reply("opening the video")?;
        let opened: wire::Opened = serde_json::from_str(&fields).map_err(|e| helper.broken(e))?;
        if let Some(share) = share {
            helper.share_ring(share, &opened.info)?;
        }
        Ok((helper, opened))
    }

    /// Hands reading over from the luma helper to the OpenCV one, for a frame the luma
    /// helper cannot reach going forward: OpenCV seeks. What is known of the video (its
    /// rate, its end) stays; OpenCV must see the frames at the same size.
    fn move_to_opencv(&mut self) -> Result<()> {
        self.drain()?;
        let (helper, opened) = Self::start_reader(None, &self.info.path)?;
        let (w, h) = (opened.info.width, opened.info.height);
        if (w, h) != (self.info.width, self.info.height) || opened.info.storage_bits > 8 {
            return Err(FootageError::Unsupported {
                path: self.info.path.clone(),
                reason: format!(
                    "OpenCV reads this video as {w}×{h} at {} bits, FFmpeg's luma decoder as {}×{} at 8 bits",
                    opened.info.storage_bits, self.info.width, self.info.height
                ),
            });
        }
        self.helper = helper;
        self.luma_next = None;
        Ok(())
    }

    /// The rate the container plays at (not the recording rate).
    pub fn container_rate_hz(&self) -> Option<f64> {
        self.container_rate_hz
    }

    /// Reads and drops the answers to frames asked for ahead: after a jump they are not
    /// wanted, and neither is the end of the stream one of them met.
    fn drain(&mut self) -> Result<()> {
        while let Some(i) = self.requested.pop_front() {
            match self.receive(i) {
                Ok(_) | Err(FootageError::EndOfStream { .. }) => {}
                Err(e) => return Err(e),
            }
        }
        Ok(())
    }

    fn ask(&mut self, index: usize) -> Result<()> {
        self.helper.send(&format!("frame {index}"), &[])?;
        self.requested.push_back(index);
        if let Some(next) = self.luma_next.as_mut() {
            *next = index + 1;
        }
        Ok(())
    }

    /// The answer to the request for frame `index` (the oldest one outstanding).
    fn receive(&mut self, index: usize) -> Result<Frame> {
        let reply = self.helper.next(&format!("decoding frame {index}"))?;
        let (h, bytes) = match reply {
            Reply::Frame(h, bytes) => (h, bytes),
            Reply::Err(e) => {
                if let FootageError::EndOfStream { index: end, .. } = e {
                    self.end = Some(end);
                }
                return Err(e);
            }
            Reply::Ok(f) => return Err(self.helper.broken(format!("frame header {f:?}"))),
            Reply::Gone(e) => return Err(self.helper.broken(e)),
        };
        if h.width != self.info.width || h.height != self.info.height {
            return Err(FootageError::BadFrame {
                path: self.info.path.clone(),
                index,
                reason: format!(
                    "frame is {}×{}, the container says {}×{}",
                    h.width, h.height, self.info.width, self.info.height
                ),
            });
        }
        let pixels = if h.bytes_per_px == 1 {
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
            width: h.width,
            height: h.height,
            bit_depth: h.bit_depth,
            pixels,
        })
    }
}

impl FrameSource for VideoFile {
    fn info(&self) -> &FootageInfo {
        &self.info
    }

    fn sequential(&self) -> bool {
        true
    }

    fn frame_count_is_estimate(&self) -> bool {
        true
    }

    fn read_frame(&mut self, index: usize) -> Result<Frame> {
        if let Some(end) = self.end.filter(|&e| index >= e) {
            return Err(FootageError::EndOfStream {
                path: self.info.path.clone(),
                index: end,
                announced: self.info.frames,
            });
        }
        if let Some(f) = self.recent.iter().find(|f| f.index == index) {
            self.last_read = Some(index);
            return Ok(f.clone());
        }
        let in_order = self.last_read.is_some_and(|i| i + 1 == index);
        if self.requested.front() != Some(&index) {
            self.drain()?;
            if self
                .luma_next
                .is_some_and(|next| !luma_reaches(next, index))
            {
                self.move_to_opencv()?;
            }
            self.ask(index)?;
        }
        if in_order || index == 0 {
            while self.requested.len() <= READ_AHEAD_FRAMES {
                let next = self.requested.back().map_or(index, |&i| i + 1);
                if self.end.is_some_and(|e| next >= e) {
                    break;
                }
                self.ask(next)?;
            }
        }
        self.requested.pop_front();
        let frame = self.receive(index)?;
        self.last_read = Some(index);
        let bytes = self.info.width * self.info.height * frame.pixels.bytes_per_px();
        let keep = (RECENT_FRAMES_BYTES / bytes.max(1)).clamp(1, RECENT_FRAMES_MAX);
        // Only the stream's first frames are read twice (setup, then tracking); a copy of
        // every later one cost the tracking thread a megabyte a frame at 1024².
        if index < keep {
            while self.recent.len() >= keep {
                self.recent.pop_front();
            }
            self.recent.push_back(frame.clone());
        }
        Ok(frame)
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

/// Streams frames into a video file at a chosen playback rate, encoded by the helper. A
/// writer that fails or is dropped unfinished leaves nothing under the final name, and
/// removes the partial file even where the helper died before it could.
pub struct VideoWriter {
    helper: Helper,
    final_path: PathBuf,
    width: usize,
    height: usize,
    colour: bool,
    frames: usize,
    finished: bool,
}

impl Drop for VideoWriter {
    fn drop(&mut self) {
        if !self.finished {
            // the helper first (it removes its own partial file), then what it left
            self.helper.close_and_wait();
            let _ = std::fs::remove_file(partial_path(&self.final_path, self.helper.child.id()));
        }
    }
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
        Self::create_using(None, path, codec, playback_fps, (width, height), colour)
    }

    /// As [`VideoWriter::create`], with the helper program given (None: found as usual).
    pub fn create_using(
        helper: Option<&Path>,
        path: &Path,
        codec: Codec,
        playback_fps: f64,
        (width, height): (usize, usize),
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
        let mut helper = Helper::start_program(helper, path, args, None)?;
        helper.reply("creating the video")?;
        Ok(VideoWriter {
            helper,
            final_path: path.to_path_buf(),
            width,
            height,
            colour,
            frames: 0,
            finished: false,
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
        self.helper
            .reply(&format!("encoding frame {}", self.frames))?;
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

    /// Closes the container, checks that every frame written reads back, and moves it to its
    /// final name.
    pub fn finish(mut self) -> Result<usize> {
        self.helper.send("finish", &[])?;
        let fields = self.helper.reply("closing the video")?;
        let frames = fields
            .trim()
            .parse()
            .map_err(|_| self.helper.broken(format!("finish {fields:?}")))?;
        self.finished = true;
        Ok(frames)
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
    watch_parent();
    let stdin = std::io::stdin().lock();
    let (mut input, mut output) = (BufReader::new(stdin), BufWriter::new(protocol_output()));
    // The words are matched as text, but the path (the second argument) is used as the
    // OsStr it came as: a lossy conversion would open a different file (the one named with
    // U+FFFD) when a folder's name is not UTF-8.
    let words: Vec<String> = args
        .iter()
        .map(|a| a.to_string_lossy().into_owned())
        .collect();
    let path = Path::new(args.get(1).map_or(Default::default(), OsString::as_os_str));
    let served = match words.iter().map(String::as_str).collect::<Vec<_>>()[..] {
        ["read", _] => opencv::serve_read(path, &mut input, &mut output),
        ["decode-rate", _] => {
            // the benchmark's yardstick: OpenCV alone, a read() loop over the whole file
            return match opencv::decode_rate(path) {
                Ok((frames, seconds)) => {
                    let line = format!("{{\"frames\": {frames}, \"seconds\": {seconds:.4}}}");
                    match writeln!(output, "{line}").and_then(|_| output.flush()) {
                        Ok(()) => std::process::ExitCode::SUCCESS,
                        Err(_) => std::process::ExitCode::FAILURE,
                    }
                }
                Err(e) => {
                    eprintln!("{HELPER}: {e}");
                    std::process::ExitCode::FAILURE
                }
            };
        }
        ["write", _, codec, fps, width, height, colour] => {
            let parsed = (
                Codec::from_name(codec),
                fps.parse::<f64>().ok(),
                width.parse::<usize>().ok(),
                height.parse::<usize>().ok(),
                colour.parse::<u8>().ok(),
            );
            match parsed {
                (Some(codec), Some(fps), Some(w), Some(h), Some(c)) => {
                    opencv::serve_write(path, (codec, fps, w, h, c == 1), &mut input, &mut output)
                }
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

/// The luma helper's side: `beamscope-luma read PATH` (see [`luma_reader`]).
pub fn serve_luma_helper(args: Vec<OsString>) -> std::process::ExitCode {
    watch_parent();
    let stdin = std::io::stdin().lock();
    let (mut input, mut output) = (BufReader::new(stdin), BufWriter::new(protocol_output()));
    match (
        args.first().and_then(|a| a.to_str()),
        args.get(1),
        args.len(),
    ) {
        (Some("read"), Some(path), 2) => {
            match luma_reader::serve_read(Path::new(path), &mut input, &mut output) {
                Ok(()) => std::process::ExitCode::SUCCESS,
                Err(_) => std::process::ExitCode::FAILURE,
            }
        }
        _ => {
            eprintln!(
                "{LUMA_HELPER}: beamscope's reader of a video's luma plane, started by beamscope itself.\nusage: {LUMA_HELPER} read PATH"
            );
            std::process::ExitCode::from(2)
        }
    }
}

/// The stream the protocol's replies go to: the original standard output, with descriptor 1
/// pointed at standard error from then on. OpenCV and FFmpeg print to standard output
/// (`OPENCV_LOG_LEVEL=DEBUG` does), and a line of theirs among the replies made every
/// video fail with "unreadable reply".
fn protocol_output() -> Box<dyn Write + Send> {
    #[cfg(unix)]
    {
        use std::os::fd::FromRawFd;
        // SAFETY: dup and dup2 on the process's own standard descriptors; the duplicate is
        // owned by the File alone.
        let protocol = unsafe { libc::dup(1) };
        if protocol >= 0 && unsafe { libc::dup2(2, 1) } >= 0 {
            return Box::new(unsafe { std::fs::File::from_raw_fd(protocol) });
        }
    }
    Box::new(std::io::stdout())
}

/// The client's process id, given to the helper it starts.
const PARENT_ENV: &str = "BEAMSCOPE_VIDEO_PARENT";

/// Ends the helper within a tenth of a second of its parent's death, whatever it is doing:
/// a decoder busy on a long seek would otherwise read its closed input only when done, and
/// a killed beamscope would leave it running at full CPU. A write abandoned this way leaves
/// only its partial file, which the next write of that name replaces.
fn watch_parent() {
    #[cfg(unix)]
    {
        // The parent as the client named it: a parent killed while the helper was still
        // loading (OpenCV's libraries take a while on a busy machine) has already handed
        // it to another, and that one must not be taken for the parent.
        let parent = std::env::var(PARENT_ENV)
            .ok()
            .and_then(|p| p.parse::<u32>().ok())
            .unwrap_or_else(std::os::unix::process::parent_id);
        let _ = std::thread::Builder::new()
            .name("parent watch".into())
            .spawn(move || loop {
                std::thread::sleep(Duration::from_millis(100));
                if std::os::unix::process::parent_id() != parent {
                    // _exit, not exit: exit runs the C library's and OpenCV's teardown
                    // while the decoder's threads still use what it tears down, which can
                    // hang the process it was meant to end
                    // SAFETY: _exit ends the process at once; nothing after it runs.
                    unsafe { libc::_exit(3) }
                }
            });
    }
}

/// Reads request lines until input ends.
fn next_request(input: &mut impl BufRead) -> std::io::Result<Option<String>> {
    let mut line = String::new();
    Ok((input.read_line(&mut line)? > 0).then_some(line))
}
