//! Tracking driven over the recording: the frames cut into chunks tracked in parallel
//! (a video as one chunk, read once in order), each chunk's rows read from one shared
//! decoder or in place from mapped windows, and the tracks gathered into one log in frame
//! order, with where the stream ended. The step for one frame is the parent's `Tracker`.

use super::{reach_px, Tracker, MAPPED_WINDOW_BYTES};
use crate::extract::image::{Image, Kernels};
use crate::extract::spill::{Segment, Spill, TrackLog, ROW_BLOCK};
use crate::extract::{ExtractError, ExtractOptions, Setup, Tracked};
use crate::footage::{FootageError, Frame, FrameSource, MappedFrames, Pixels};
use rayon::prelude::*;
use std::ops::Range;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// Every frame's track, and where the stream ended if not where its header said.
pub struct Tracking {
    /// Every frame tracked, in order, held in memory or parked.
    pub log: TrackLog,
    /// Decoding stopped before (or after) the container's estimate: a note saying where.
    pub stream_end_note: Option<String>,
    /// The footage, being closed beside the work that follows tracking.
    pub closing: Closing,
}

/// A source closed on a thread of its own, waited for when this is dropped. A video's
/// helper takes 15–30 ms to exit (its decoder threads, its libraries' exit handlers);
/// measuring the frames needs no footage, so that time now overlaps it instead of
/// following it, and the helper has still exited (its files written) by the time the
/// extraction returns.
pub struct Closing(Option<std::thread::JoinHandle<()>>);

impl Closing {
    fn start(src: Box<dyn FrameSource>) -> Closing {
        let closing = std::thread::Builder::new()
            .name("footage closing".into())
            .spawn(move || drop(src));
        // without a thread the source was dropped with the closure: closed, here
        Closing(closing.ok())
    }
}

impl Drop for Closing {
    fn drop(&mut self) {
        if let Some(t) = self.0.take() {
            let _ = t.join();
        }
    }
}

/// Frames a chunk of a recording tracked in parallel holds: long enough that acquiring
/// each chunk's first frame costs little, short enough that two cores share an
/// 800-frame recording.
const CHUNK_FRAMES: usize = 400;

/// Tracks every frame of `src` with the setup's polarity, clamp and axis. `progress` is
/// called with (frames done, frames) every 64 frames.
pub fn track_all(
    src: Box<dyn FrameSource>,
    su: &Setup,
    opts: &ExtractOptions,
    k: &Kernels,
    mut progress: impl FnMut(usize, usize) + Send,
) -> Result<Tracking, ExtractError> {
    let (width, height, frames) = (src.info().width, src.info().height, src.info().frames);
    let (sequential, open_ended) = (src.sequential(), src.frame_count_is_estimate());
    let reach_px = reach_px(opts, width, height);
    // the frames hint: the rest are never read
    let (first, end) = match opts.hints.frames {
        Some([a, b]) => (a.min(frames), b.min(frames)),
        None => (0, frames),
    };
    // an estimated count does not bound the last chunk (decoding does), unless the
    // user's range ends before it
    let open_ended = open_ended && opts.hints.frames.is_none_or(|f| f[1] == usize::MAX);
    let span = end - first;
    // Chunks are fixed by the recording, never by the machine: each chunk's first frame
    // is acquired afresh and its tracker's history starts there, so a boundary placed by
    // the thread count made every row depend on it (tip rotation by 0.1° for 30 frames).
    let chunks = if sequential {
        1
    } else if opts.chunks > 0 {
        opts.chunks
    } else {
        span.div_ceil(CHUNK_FRAMES).max(1)
    };
    let per = span.div_ceil(chunks).max(1);
    let shared = Mutex::new(src);
    // without a temporary folder to write to, every row and curve stays in memory
    let spill = Spill::new().ok();
    let done = AtomicUsize::new(0);
    let progress = Mutex::new(&mut progress);
    let report_done = || {
        let d = done.fetch_add(1, Ordering::Relaxed) + 1;
        if d.is_multiple_of(64) || d == span {
            (progress.lock().unwrap())(d, span);
        }
    };
    let results: Vec<Result<Chunk, ExtractError>> = (0..chunks)
        .into_par_iter()
        .map(|c| {
            let mut tr = Tracker::new(su, opts, k.clone(), reach_px);
            let stop = if open_ended && c == chunks - 1 {
                usize::MAX
            } else {
                (first + (c + 1) * per).min(end)
            };
            track_chunk(
                &mut tr,
                (first + c * per).min(end)..stop,
                &shared,
                spill.as_ref(),
                &report_done,
            )
        })
        .collect();
    let mut segments = Vec::new();
    let mut stream_ended = false;
    for r in results {
        let chunk = r?;
        segments.extend(chunk.segments);
        if chunk.stream_ended {
            stream_ended = true;
            break;
        }
    }
    let log = TrackLog::new(segments, spill);
    if log.is_empty() {
        return Err(ExtractError::Invalid(
            shared.lock().unwrap().info().path.display().to_string(),
            "not one frame could be read".into(),
        ));
    }
    // an open-ended chunk stops only where the stream ends
    let decoded = first + log.len();
    let stream_end_note = (stream_ended && decoded != frames).then(|| {
        format!(
            "the container announced {frames} frames; decoding ended after {decoded}, and all {} measured are kept",
            log.len()
        )
    });
    let src = shared.into_inner().unwrap_or_else(|e| e.into_inner());
    Ok(Tracking {
        log,
        stream_end_note,
        closing: Closing::start(src),
    })
}

/// One chunk's frames, and whether the stream ended inside it.
struct Chunk {
    segments: Vec<Segment>,
    stream_ended: bool,
}

/// A chunk's rows as they are tracked, handed to the spill [`ROW_BLOCK`] at a time.
struct ChunkRows<'s> {
    spill: Option<&'s Spill>,
    pending: Vec<Tracked>,
    segments: Vec<Segment>,
}

impl ChunkRows<'_> {
    fn push(&mut self, t: Tracked) -> std::io::Result<()> {
        self.pending.push(t);
        if self.pending.len() >= ROW_BLOCK {
            self.flush()?;
        }
        Ok(())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        if self.pending.is_empty() {
            return Ok(());
        }
        let rows = std::mem::take(&mut self.pending);
        self.segments.push(match self.spill {
            Some(spill) => spill.put_rows(rows)?,
            None => Segment::Memory(rows),
        });
        Ok(())
    }

    fn done(mut self, stream_ended: bool) -> std::io::Result<Chunk> {
        self.flush()?;
        Ok(Chunk {
            segments: self.segments,
            stream_ended,
        })
    }
}

/// Reads rows `rows` of frame `i` into `frame`: false where the stream (whose length was
/// an estimate) ended before it; any other error is the recording's.
fn read_rows(
    shared: &Mutex<Box<dyn FrameSource>>,
    i: usize,
    rows: Range<usize>,
    frame: &mut Frame,
) -> Result<bool, ExtractError> {
    match shared.lock().unwrap().read_rows_into(i, rows, frame) {
        Ok(()) => Ok(true),
        Err(FootageError::EndOfStream { .. }) => Ok(false),
        Err(e) => Err(e.into()),
    }
}

/// Tracks the frames `own` in order. One frame buffer per chunk, reused: only the region
/// the prediction needs is read.
fn track_chunk(
    tr: &mut Tracker,
    own: Range<usize>,
    shared: &Mutex<Box<dyn FrameSource>>,
    spill: Option<&Spill>,
    report_done: &(dyn Fn() + Sync),
) -> Result<Chunk, ExtractError> {
    let parking = |e: std::io::Error| {
        ExtractError::Invalid(
            shared.lock().unwrap().info().path.display().to_string(),
            format!("parking tracked frames in a temporary file: {e}"),
        )
    };
    let (width, height, storage_bits, sequential) = {
        let src = shared.lock().unwrap();
        let info = src.info();
        (
            info.width,
            info.height,
            info.storage_bits as usize,
            src.sequential(),
        )
    };
    let window_frames = (MAPPED_WINDOW_BYTES / (width * height * storage_bits / 8).max(1)).max(1);
    let mut out = ChunkRows {
        spill,
        pending: Vec::with_capacity(own.len().min(ROW_BLOCK)),
        segments: Vec::new(),
    };
    let mut frame = Frame {
        index: 0,
        time_s: None,
        width: 0,
        height: 0,
        bit_depth: 8,
        pixels: Pixels::U8(Vec::new()),
    };
    // formats whose frames are 8-bit pixels on disk are read in place from a mapped
    // window of frames, with nothing copied
    let mut window: Option<MappedFrames> = None;
    for i in own.clone() {
        let plan = tr.plan(width, height);
        if !window.as_ref().is_some_and(|w| w.frames().contains(&i)) {
            // the old window goes before the next is mapped
            drop(window.take());
            let next = i..(i + window_frames).min(own.end);
            // (formats that map have exact counts: own.end is finite for them)
            window = shared.lock().unwrap().map_frames(next).transpose()?;
        }
        if let Some(img) = window
            .as_ref()
            .and_then(|w| Image::from_mapped(w, i))
            .map(|img| img.with_defects(&tr.defects))
        {
            let tracked = tr
                .frame(i, &img, &plan)
                .expect("a whole frame is always tracked");
            out.push(tracked).map_err(parking)?;
            report_done();
            continue;
        }
        let mut tracked = None;
        // A video decodes whole frames whatever is asked: the region would save nothing, and
        // a frame it did not settle would be read a second time.
        if let Some(r) = plan.region.filter(|_| !sequential) {
            if !read_rows(shared, i, r.y0..r.y1, &mut frame)? {
                return out.done(true).map_err(parking);
            }
            let img = Image::view(&frame, r).with_defects(&tr.defects);
            tracked = tr.frame(i, &img, &plan);
        }
        let tracked = match tracked {
            Some(t) => t,
            None => {
                if !read_rows(shared, i, 0..height, &mut frame)? {
                    return out.done(true).map_err(parking);
                }
                let img = Image::from_frame(&frame).with_defects(&tr.defects);
                tr.frame(i, &img, &plan)
                    .expect("a whole frame is always tracked")
            }
        };
        out.push(tracked).map_err(parking)?;
        report_done();
    }
    out.done(false).map_err(parking)
}
