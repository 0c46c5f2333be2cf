//! The `beamscope-luma` helper's side: a video whose stream has an 8-bit luma plane
//! (H.264, HEVC, VP9, MJPEG, 8-bit grey FFV1), read in order as FFmpeg decodes that plane
//! ([`super::luma`]), over the same protocol as `beamscope-video` ([`super::wire`]).
//!
//! Why a second helper: `beamscope-video` links OpenCV's video I/O, whose 240 shared
//! libraries take 0.14–0.17 s to load at every start; this one links only FFmpeg's three
//! (0.03 s). On a 2400-frame H.264 clip at 640×420 that start was a seventh of the whole
//! extraction. It serves only what decoding forward can: frames at or a few ahead of the
//! decoder, and the stream's first frames again by reopening. The client
//! ([`super::VideoFile`]) knows that reach ([`super::luma_reaches`]) and moves to
//! `beamscope-video` for any other frame; a request out of reach that comes all the same is
//! answered with an error, never a wrong frame.

use super::luma::LumaDecoder;
use super::ring::HelperRing;
use super::serve::{self, DecoderStats, GreyView};
use super::wire;
use super::{luma_reaches, FootageError, FootageInfo, Result};
use std::collections::BTreeMap;
use std::io::{BufReader, Read, Write};
use std::path::Path;
use std::sync::mpsc;

/// A stream decoded forward by FFmpeg, its grey the luma plane.
struct LumaReader {
    info: FootageInfo,
    decoder: LumaDecoder,
    /// Frame 0, decoded at opening (to refuse a stream whose first frame will not decode
    /// before the client settles on this helper), until it is asked for.
    first: Option<Vec<u8>>,
    /// The first index that did not decode, once decoding has stopped.
    end: Option<usize>,
    stats: DecoderStats,
}

impl LumaReader {
    fn open(path: &Path) -> Result<(Self, Option<f64>)> {
        let refused = |reason: String| FootageError::Unsupported {
            path: path.to_path_buf(),
            reason,
        };
        let mut decoder = LumaDecoder::open(path).map_err(refused)?;
        let stream = decoder.stream_info();
        if stream.width == 0 || stream.height == 0 {
            return Err(FootageError::header(
                path,
                "frame size",
                "the container reports no frame size",
            ));
        }
        crate::footage::check_frame_size(path, "frame size", stream.width, stream.height)?;
        let mut first = Vec::new();
        match decoder.next_into((stream.width, stream.height), &mut first) {
            Ok(true) => {}
            Ok(false) => return Err(refused("not one frame of the video decodes".into())),
            Err(reason) => return Err(refused(reason)),
        }
        let mut sources = BTreeMap::new();
        sources.insert("width".into(), "container (FFmpeg)".into());
        sources.insert("height".into(), "container (FFmpeg)".into());
        sources.insert(
            "grey".into(),
            "the luma plane as FFmpeg decodes it, spread to 0-255".into(),
        );
        let frames = match stream.frames_estimate {
            Some(n) => {
                sources.insert(
                    "frames".into(),
                    "the container's estimate (FFmpeg); the stream ends where decoding stops"
                        .into(),
                );
                usize::try_from(n).unwrap_or(usize::MAX)
            }
            None => {
                sources.insert(
                    "frames".into(),
                    "unknown: the container gives no count; the stream ends where decoding stops"
                        .into(),
                );
                1
            }
        };
        if let Some(r) = stream.container_rate_hz {
            sources.insert(
                "recording_rate_hz".into(),
                format!(
                    "unknown: the container plays at {r} fps, which is not the recording rate; \
                     give --fps or the manifest's camera.fps"
                ),
            );
        }
        let info = FootageInfo {
            format: "video".into(),
            path: path.to_path_buf(),
            width: stream.width,
            height: stream.height,
            frames,
            storage_bits: 8,
            effective_bits: 8,
            recording_rate_hz: None,
            shutter_s: None,
            sources,
            warnings: Vec::new(),
        };
        let stats = DecoderStats {
            decoded: 1,
            ..Default::default()
        };
        let reader = LumaReader {
            info,
            decoder,
            first: Some(first),
            end: None,
            stats,
        };
        Ok((reader, stream.container_rate_hz))
    }

    /// Frame `index`'s grey into `grey`: decoded forward to it, or from a reopened stream
    /// for one of the first frames.
    fn decode(&mut self, index: usize, grey: &mut Vec<u8>) -> Result<()> {
        let path = &self.info.path;
        let end_of_stream = |end| FootageError::EndOfStream {
            path: path.clone(),
            index: end,
            announced: self.info.frames,
        };
        if let Some(end) = self.end.filter(|&e| index >= e) {
            return Err(end_of_stream(end));
        }
        if !luma_reaches(self.decoder.next_index, index) {
            return Err(FootageError::Unsupported {
                path: path.clone(),
                reason: format!(
                    "frame {index} is out of the luma reader's reach (its decoder is at frame {}); it is read by {}",
                    self.decoder.next_index,
                    super::HELPER
                ),
            });
        }
        if index < self.decoder.next_index {
            self.decoder = LumaDecoder::open(path).map_err(|reason| FootageError::BadFrame {
                path: path.clone(),
                index,
                reason: format!("reopening the stream: {reason}"),
            })?;
            self.stats.reopens += 1;
        }
        let size = (self.info.width, self.info.height);
        while self.decoder.next_index <= index {
            let at = self.decoder.next_index;
            match self.decoder.next_into(size, grey) {
                Ok(true) => self.stats.decoded += 1,
                Ok(false) => {
                    self.end = Some(at);
                    return Err(end_of_stream(at));
                }
                Err(reason) => {
                    return Err(FootageError::BadFrame {
                        path: path.clone(),
                        index: at,
                        reason,
                    })
                }
            }
        }
        Ok(())
    }
}

/// Answers a reader's requests: the video's metadata (or why this helper cannot read it,
/// for the client to start `beamscope-video`), then frames by index.
pub(super) fn serve_read<R: Read>(
    path: &Path,
    input: &mut BufReader<R>,
    out: &mut (impl Write + Send),
) -> std::io::Result<()> {
    let (mut reader, container_rate_hz) = match LumaReader::open(path) {
        Ok(r) => r,
        Err(e) => {
            wire::send_err(out, &e)?;
            return out.flush();
        }
    };
    let opened = wire::Opened {
        info: reader.info.clone(),
        container_rate_hz,
    };
    let json = serde_json::to_string(&opened).map_err(std::io::Error::other)?;
    wire::send_ok(out, &json)?;
    out.flush()?;
    let size = (reader.info.width, reader.info.height);
    // greys handed back by the replying thread, to be decoded into again
    let (recycle, recycled) = mpsc::channel::<Vec<u8>>();
    let decode = |index: usize| {
        if index == 0 {
            if let Some(first) = reader.first.take() {
                return Ok(first);
            }
        }
        // frame 0 kept from the opening is no use once the decoder has moved on
        reader.first = None;
        let mut grey = recycled.try_recv().unwrap_or_default();
        reader.decode(index, &mut grey).map(|()| grey)
    };
    let send = move |grey: Vec<u8>, out: &mut _, ring: Option<&mut HelperRing>| {
        serve::send_frame(out, size, 8, GreyView::U8(&grey), ring)?;
        let _ = recycle.send(grey);
        Ok(())
    };
    let (served, ring_frames) = serve::answer_reads(path, input, out, decode, send);
    reader.stats.ring_frames = ring_frames;
    reader.stats.luma_frames = reader.stats.decoded;
    serve::write_stats(path, reader.stats);
    served
}
