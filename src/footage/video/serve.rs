//! What both video helpers do alike, whichever decoder serves the frames
//! (`opencv.rs` in `beamscope-video`, `luma_reader.rs` in `beamscope-luma`): the loop
//! that answers a reader's requests on two threads ([`answer_reads`]), a frame's header and
//! pixels onto the pipe or into the shared ring, the decoder's counts for the tests, and
//! the error for a request the helper does not know.

use super::ring::HelperRing;
use super::wire;
use crate::footage::{FootageError, Pixels};
use std::path::Path;

/// Counts of the decoder's work, for checking that a file was read once, in order.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DecoderStats {
    pub seeks: usize,
    pub decoded: usize,
    pub reopens: usize,
    /// Frames handed over in the shared ring rather than on the pipe.
    pub ring_frames: usize,
    /// Frames whose grey was the luma plane FFmpeg decoded, not OpenCV's BGR made grey.
    pub luma_frames: usize,
}

/// A decoded frame's pixels, borrowed.
#[derive(Clone, Copy)]
pub enum GreyView<'a> {
    U8(&'a [u8]),
    U16(&'a [u16]),
}

impl<'a> From<&'a Pixels> for GreyView<'a> {
    fn from(p: &'a Pixels) -> Self {
        match p {
            Pixels::U8(p) => GreyView::U8(p),
            Pixels::U16(p) => GreyView::U16(p),
        }
    }
}

/// A frame's header, and its pixels into the ring where they fit, else after the header.
pub fn send_frame(
    out: &mut impl std::io::Write,
    (width, height): (usize, usize),
    bit_depth: u32,
    pixels: GreyView<'_>,
    ring: Option<&mut HelperRing>,
) -> std::io::Result<()> {
    let fill = |to: &mut [u8]| match pixels {
        GreyView::U8(p) => to.copy_from_slice(p),
        GreyView::U16(p) => {
            for (b, v) in to.chunks_exact_mut(2).zip(p) {
                b.copy_from_slice(&v.to_le_bytes());
            }
        }
    };
    let mut header = wire::FrameHeader {
        width,
        height,
        bit_depth,
        bytes_per_px: pixels.bytes_per_px(),
        slot: None,
    };
    let len = header.payload_len();
    header.slot = ring.and_then(|r| r.put(len, fill));
    wire::send_frame(out, &header)?;
    match (header.slot, pixels) {
        (Some(_), _) => Ok(()),
        (None, GreyView::U8(p)) => out.write_all(p),
        (None, GreyView::U16(_)) => {
            let mut bytes = vec![0u8; len];
            fill(&mut bytes);
            out.write_all(&bytes)
        }
    }
}

impl GreyView<'_> {
    fn bytes_per_px(self) -> usize {
        match self {
            GreyView::U8(_) => 1,
            GreyView::U16(_) => 2,
        }
    }
}

/// With `BEAMSCOPE_VIDEO_STATS` naming a folder, the decoder's counts are left there as
/// `<pid>.json` when the client is done: how tests see that a whole extraction read its
/// video once, in order.
pub fn write_stats(path: &Path, s: DecoderStats) {
    let Some(dir) = std::env::var_os("BEAMSCOPE_VIDEO_STATS") else {
        return;
    };
    let helper = std::env::current_exe()
        .ok()
        .and_then(|e| e.file_stem().map(|n| n.to_string_lossy().into_owned()));
    let json = serde_json::json!({
        "helper": helper,
        "path": path,
        "seeks": s.seeks,
        "decoded": s.decoded,
        "reopens": s.reopens,
        "ring_frames": s.ring_frames,
        "luma_frames": s.luma_frames,
    });
    let file = Path::new(&dir).join(format!("{}.json", std::process::id()));
    if let Err(e) = std::fs::write(&file, json.to_string()) {
        eprintln!("{}: {e}", file.display());
    }
}

pub fn protocol_error(path: &Path, line: &str) -> FootageError {
    FootageError::Unsupported {
        path: path.to_path_buf(),
        reason: format!("the video helper got a request it does not know: {line:?}"),
    }
}

/// What the decoding thread hands the replying thread, in the order of the requests.
enum Answer<F> {
    /// A frame as the helper's decoder gave it, for the helper's `send` to reply with.
    Frame(F),
    Error(FootageError),
    /// The shared ring the client set up, or why it cannot be used.
    Ring(std::io::Result<HelperRing>),
}

/// Answers a reader's frame requests until input ends, on two threads: this one reads
/// requests and decodes (`decode`, frame by index), a second replies (`send`, which puts
/// the frame into the shared ring once the client has set one up, else after its header
/// on the pipe). The decoder is the slow part of reading a video; with the conversions and
/// the copies beside it rather than after it, a helper serves frames at nearly the rate
/// its decoder decodes them. Both helpers' reading loop: what differs is only what a
/// decoded frame is and how it is turned into a reply. Gives, beside how the serving
/// ended, the frames that went through the ring (counted however the client went).
pub fn answer_reads<R, W, F>(
    path: &Path,
    input: &mut std::io::BufReader<R>,
    out: &mut W,
    mut decode: impl FnMut(usize) -> crate::footage::Result<F>,
    send: impl FnMut(F, &mut W, Option<&mut HelperRing>) -> std::io::Result<()> + Send,
) -> (std::io::Result<()>, usize)
where
    R: std::io::Read,
    W: std::io::Write + Send,
    F: Send,
{
    // two frames in flight
    let (answers, replies) = std::sync::mpsc::sync_channel::<Answer<F>>(2);
    let mut ring: Option<HelperRing> = None;
    let served = std::thread::scope(|scope| {
        let ring = &mut ring;
        let replying = scope.spawn(move || reply_all(path, replies, send, out, ring));
        let mut served = Ok(());
        loop {
            let line = match super::next_request(input) {
                Ok(Some(line)) => line,
                Ok(None) => break,
                Err(e) => {
                    served = Err(e);
                    break;
                }
            };
            let answer = match wire::parse_request(&line) {
                Some(wire::Request::Frame(index)) => match decode(index) {
                    Ok(frame) => Answer::Frame(frame),
                    Err(e) => Answer::Error(e),
                },
                Some(wire::Request::Ring { slots, slot_bytes }) => {
                    Answer::Ring(HelperRing::open(slots, slot_bytes))
                }
                _ => Answer::Error(protocol_error(path, &line)),
            };
            // the replying thread has stopped: the client has gone
            if answers.send(answer).is_err() {
                break;
            }
        }
        drop(answers);
        let replied = replying
            .join()
            .unwrap_or_else(|_| Err(std::io::Error::other("the replying thread panicked")));
        served.and(replied)
    });
    (served, ring.map_or(0, |r| r.written()))
}

/// The replying thread of [`answer_reads`]: every answer in order, flushed whenever no
/// other is waiting, so that the pipe carries replies in as few writes as it can.
fn reply_all<W: std::io::Write, F>(
    path: &Path,
    answers: std::sync::mpsc::Receiver<Answer<F>>,
    mut send: impl FnMut(F, &mut W, Option<&mut HelperRing>) -> std::io::Result<()>,
    out: &mut W,
    ring: &mut Option<HelperRing>,
) -> std::io::Result<()> {
    use std::sync::mpsc::TryRecvError;
    let mut next = answers.recv().ok();
    while let Some(answer) = next {
        match answer {
            Answer::Frame(frame) => send(frame, out, ring.as_mut())?,
            Answer::Error(e) => wire::send_err(out, &e)?,
            Answer::Ring(Ok(r)) => {
                *ring = Some(r);
                wire::send_ok(out, "")?
            }
            Answer::Ring(Err(e)) => wire::send_err(
                out,
                &FootageError::Unsupported {
                    path: path.to_path_buf(),
                    reason: format!("no shared ring: {e}"),
                },
            )?,
        }
        next = match answers.try_recv() {
            Ok(a) => Some(a),
            Err(TryRecvError::Empty) => {
                out.flush()?;
                answers.recv().ok()
            }
            Err(TryRecvError::Disconnected) => None,
        };
    }
    out.flush()
}
