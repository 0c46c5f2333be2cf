//! The video helper's protocol, over its standard input and output.
//!
//! Every message is one text line: a keyword, then fields separated by spaces, JSON where a
//! value is structured. A frame's pixels follow their line as raw little-endian bytes.
//!
//! - reading (`beamscope-video read PATH`): the helper answers `ok {info JSON}` or
//!   `err {error JSON}`; then to each `frame INDEX` it answers
//!   `frame WIDTH HEIGHT BIT_DEPTH BYTES_PER_PIXEL` and the pixels, or `err {…}` (an
//!   `EndOfStream` error where decoding stops). Requests are answered in order, so a
//!   client may send several before reading. With `BEAMSCOPE_VIDEO_STATS` naming a folder,
//!   the helper leaves its decoder's counts there when its input ends.
//! - writing (`beamscope-video write PATH CODEC FPS WIDTH HEIGHT COLOUR`): `ok` or
//!   `err {…}`; then `frame BYTES` and the bytes, answered `ok` or `err {…}`; then `finish`,
//!   answered `ok FRAMES` once the file is closed and under its final name. End of input
//!   without `finish` abandons the file (nothing is left under its name).

use crate::footage::{FootageError, FootageInfo};
use serde::{Deserialize, Serialize};
use std::io::{BufRead, Write};
use std::path::PathBuf;

/// A [`FootageError`] as it crosses the pipe.
#[derive(Debug, Serialize, Deserialize)]
pub enum WireError {
    Io {
        #[serde(with = "crate::io::lossless_path")]
        path: PathBuf,
        message: String,
    },
    Header {
        #[serde(with = "crate::io::lossless_path")]
        path: PathBuf,
        field: String,
        reason: String,
    },
    Unsupported {
        #[serde(with = "crate::io::lossless_path")]
        path: PathBuf,
        reason: String,
    },
    OutOfRange {
        #[serde(with = "crate::io::lossless_path")]
        path: PathBuf,
        index: usize,
        frames: usize,
    },
    BadFrame {
        #[serde(with = "crate::io::lossless_path")]
        path: PathBuf,
        index: usize,
        reason: String,
    },
    EndOfStream {
        #[serde(with = "crate::io::lossless_path")]
        path: PathBuf,
        index: usize,
        announced: usize,
    },
}

impl From<&FootageError> for WireError {
    fn from(e: &FootageError) -> Self {
        match e {
            FootageError::Io { path, error } => WireError::Io {
                path: path.clone(),
                // in words: the kind itself does not cross the pipe
                message: crate::io::plain(error),
            },
            FootageError::Header {
                path,
                field,
                reason,
            } => WireError::Header {
                path: path.clone(),
                field: field.clone(),
                reason: reason.clone(),
            },
            FootageError::Unsupported { path, reason } => WireError::Unsupported {
                path: path.clone(),
                reason: reason.clone(),
            },
            FootageError::MissingPartner { path, .. } => WireError::Unsupported {
                path: path.clone(),
                reason: e.to_string(),
            },
            FootageError::OutOfRange {
                path,
                index,
                frames,
            } => WireError::OutOfRange {
                path: path.clone(),
                index: *index,
                frames: *frames,
            },
            FootageError::BadFrame {
                path,
                index,
                reason,
            } => WireError::BadFrame {
                path: path.clone(),
                index: *index,
                reason: reason.clone(),
            },
            FootageError::EndOfStream {
                path,
                index,
                announced,
            } => WireError::EndOfStream {
                path: path.clone(),
                index: *index,
                announced: *announced,
            },
        }
    }
}

impl From<WireError> for FootageError {
    fn from(e: WireError) -> Self {
        match e {
            WireError::Io { path, message } => FootageError::Io {
                path,
                error: std::io::Error::other(message),
            },
            WireError::Header {
                path,
                field,
                reason,
            } => FootageError::Header {
                path,
                field,
                reason,
            },
            WireError::Unsupported { path, reason } => FootageError::Unsupported { path, reason },
            WireError::OutOfRange {
                path,
                index,
                frames,
            } => FootageError::OutOfRange {
                path,
                index,
                frames,
            },
            WireError::BadFrame {
                path,
                index,
                reason,
            } => FootageError::BadFrame {
                path,
                index,
                reason,
            },
            WireError::EndOfStream {
                path,
                index,
                announced,
            } => FootageError::EndOfStream {
                path,
                index,
                announced,
            },
        }
    }
}

/// What the helper says when it has opened a video.
#[derive(Debug, Serialize, Deserialize)]
pub struct Opened {
    pub info: FootageInfo,
    pub container_rate_hz: Option<f64>,
}

/// A request from the client, as the helper reads it.
#[derive(Debug, PartialEq)]
pub enum Request {
    Frame(usize),
    Finish,
    /// Frames go to the shared ring ([`super::ring`]) of this many slots of this many bytes.
    Ring {
        slots: usize,
        slot_bytes: usize,
    },
}

pub fn parse_request(line: &str) -> Option<Request> {
    let mut f = line.split_whitespace();
    let r = match (f.next()?, f.next()) {
        ("frame", Some(n)) => Request::Frame(n.parse().ok()?),
        ("finish", None) => Request::Finish,
        ("ring", Some(n)) => Request::Ring {
            slots: n.parse().ok()?,
            slot_bytes: f.next()?.parse().ok()?,
        },
        _ => return None,
    };
    f.next().is_none().then_some(r)
}

pub fn send_ok(out: &mut impl Write, fields: &str) -> std::io::Result<()> {
    if fields.is_empty() {
        writeln!(out, "ok")
    } else {
        writeln!(out, "ok {fields}")
    }
}

pub fn send_err(out: &mut impl Write, e: &FootageError) -> std::io::Result<()> {
    let json = serde_json::to_string(&WireError::from(e)).map_err(std::io::Error::other)?;
    writeln!(out, "err {json}")
}

/// The header of a decoded frame; its pixels follow it, or are in a slot of the shared ring.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameHeader {
    pub width: usize,
    pub height: usize,
    pub bit_depth: u32,
    pub bytes_per_px: usize,
    /// The ring's slot holding the pixels; `None` where they follow on the pipe.
    pub slot: Option<usize>,
}

impl FrameHeader {
    pub fn payload_len(&self) -> usize {
        self.width * self.height * self.bytes_per_px
    }
}

pub fn send_frame(out: &mut impl Write, h: &FrameHeader) -> std::io::Result<()> {
    write!(
        out,
        "frame {} {} {} {}",
        h.width, h.height, h.bit_depth, h.bytes_per_px
    )?;
    match h.slot {
        Some(s) => writeln!(out, " {s}"),
        None => writeln!(out),
    }
}

/// One reply line as it arrives.
#[derive(Debug, PartialEq)]
pub enum ReplyLine {
    /// `ok` and its fields.
    Ok(String),
    /// A frame header: its pixels follow.
    Frame(FrameHeader),
    /// An error, as JSON (or the unreadable line).
    Err(String),
}

/// One reply line. `None` at end of input.
pub fn read_reply(input: &mut impl BufRead) -> std::io::Result<Option<ReplyLine>> {
    let mut line = String::new();
    if input.read_line(&mut line)? == 0 {
        return Ok(None);
    }
    let line = line.trim_end_matches('\n');
    let frame = |rest: &str| -> Option<FrameHeader> {
        let f: Vec<usize> = rest
            .split_whitespace()
            .map(|v| v.parse().ok())
            .collect::<Option<_>>()?;
        let (dims, slot) = match f.len() {
            4 => (&f[..], None),
            5 => (&f[..4], Some(f[4])),
            _ => return None,
        };
        let [width, height, bit_depth, bytes_per_px] = dims[..] else {
            return None;
        };
        ((1..=2).contains(&bytes_per_px) && bit_depth <= 16).then_some(FrameHeader {
            width,
            height,
            bit_depth: bit_depth as u32,
            bytes_per_px,
            slot,
        })
    };
    Ok(Some(match line.split_once(' ') {
        Some(("ok", rest)) => ReplyLine::Ok(rest.to_string()),
        None if line == "ok" => ReplyLine::Ok(String::new()),
        Some(("frame", rest)) => match frame(rest) {
            Some(h) => ReplyLine::Frame(h),
            None => ReplyLine::Err(format!("unreadable frame header {line:?}")),
        },
        Some(("err", json)) => ReplyLine::Err(json.to_string()),
        _ => ReplyLine::Err(format!("unreadable reply {line:?}")),
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_cross_the_pipe_with_their_file_and_field() {
        let errors = [
            FootageError::header(std::path::Path::new("a.mkv"), "frame size", "none"),
            FootageError::BadFrame {
                path: "b.mkv".into(),
                index: 7,
                reason: "no image".into(),
            },
            FootageError::io(
                std::path::Path::new("c.avi"),
                std::io::Error::from(std::io::ErrorKind::NotFound),
            ),
        ];
        for e in errors {
            let mut buf = Vec::new();
            send_err(&mut buf, &e).unwrap();
            let Some(ReplyLine::Err(reply)) = read_reply(&mut &buf[..]).unwrap() else {
                panic!("not an error reply");
            };
            let back: FootageError = serde_json::from_str::<WireError>(&reply).unwrap().into();
            assert_eq!(back.to_string(), e.to_string());
        }
        assert_eq!(parse_request("frame 12\n"), Some(Request::Frame(12)));
        assert_eq!(parse_request("finish"), Some(Request::Finish));
        assert_eq!(parse_request("stats"), None);
        let mut buf = Vec::new();
        let h = FrameHeader {
            width: 3,
            height: 2,
            bit_depth: 16,
            bytes_per_px: 2,
            slot: None,
        };
        // pixels on the pipe, and in a slot of the ring
        for h in [h, FrameHeader { slot: Some(4), ..h }] {
            buf.clear();
            send_frame(&mut buf, &h).unwrap();
            assert_eq!(
                read_reply(&mut &buf[..]).unwrap(),
                Some(ReplyLine::Frame(h))
            );
        }
        assert_eq!(
            parse_request("ring 11 268800\n"),
            Some(Request::Ring {
                slots: 11,
                slot_bytes: 268800
            })
        );
        assert_eq!(parse_request("ring 11"), None);
        assert!(matches!(
            read_reply(&mut &b"frame 3 2 16 9\n"[..]).unwrap(),
            Some(ReplyLine::Err(_))
        ));
        assert_eq!(parse_request("frame -1"), None);
        assert_eq!(parse_request("frame 1 2"), None);
    }
}
