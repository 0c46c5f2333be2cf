//! The per-frame and per-shape records of docs/design.md's file formats, shared by the extract
//! stage (measurements) and the renderer (truth), so both write exactly the same columns.
//!
//! `<stem>.frames.csv`:
//! `frame,t_s,base_mm,tip_w_mm,tip_u_mm,tip_rot_deg,length_mm,quality,status,flag`
//! `<stem>.shapes.csv`: `frame,k,s_d,w_d,u_d` at 51 equally spaced arc-length stations.

use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::Path;

pub const SHAPE_STATIONS: usize = 51;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FrameStatus {
    Ok,
    LowQuality,
    Lost,
}

impl FrameStatus {
    pub fn name(self) -> &'static str {
        match self {
            FrameStatus::Ok => "ok",
            FrameStatus::LowQuality => "low_quality",
            FrameStatus::Lost => "lost",
        }
    }
}

/// What limited a frame's quality: the factor of `extract::quality` with the lowest value,
/// named in the `flag` column of a frame that is not `ok`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QualityFactor {
    /// No line was found from the clamp on (the frame is `lost`).
    NoLine,
    /// Too few search stations along the prediction found the line.
    StationsFound,
    /// The line images wider than the detector's scale sees as one line.
    LineWidth,
    /// The smoothed centreline departs from its points by more than noise allows.
    SmoothingResidual,
    /// The detected free length differs from the beam's.
    Length,
    /// The line's signal-to-noise ratio is below what the method measures at.
    LineSnr,
    /// The tip at arc length L lies far past the last detected point.
    TipExtrapolated,
    /// The tip moved over more pixels during the exposure than the detector resolves.
    TipSmear,
    /// The beam leaves its clamp at an angle to the rest axis the shapes are measured in
    /// (a cantilever's slope at its root is zero): the axis, the block's or the one
    /// given, is wrong, and every frame with it.
    RestAxis,
    /// The tip leaves the path its neighbouring frames draw (a second difference over
    /// three consecutive frames) by more than the recording's own scatter allows: a frame
    /// that compression or a passing shadow spoiled at the free end, or one beside it.
    TipJump,
}

impl QualityFactor {
    pub const ALL: [QualityFactor; 10] = [
        QualityFactor::NoLine,
        QualityFactor::StationsFound,
        QualityFactor::LineWidth,
        QualityFactor::SmoothingResidual,
        QualityFactor::Length,
        QualityFactor::LineSnr,
        QualityFactor::TipExtrapolated,
        QualityFactor::TipSmear,
        QualityFactor::RestAxis,
        QualityFactor::TipJump,
    ];

    pub fn name(self) -> &'static str {
        match self {
            QualityFactor::NoLine => "no_line",
            QualityFactor::StationsFound => "stations_found",
            QualityFactor::LineWidth => "line_width",
            QualityFactor::SmoothingResidual => "smoothing_residual",
            QualityFactor::Length => "length",
            QualityFactor::LineSnr => "line_snr",
            QualityFactor::TipExtrapolated => "tip_extrapolated",
            QualityFactor::TipSmear => "tip_smear",
            QualityFactor::RestAxis => "rest_axis",
            QualityFactor::TipJump => "tip_jump",
        }
    }

    pub fn from_name(name: &str) -> Option<QualityFactor> {
        QualityFactor::ALL.into_iter().find(|f| f.name() == name)
    }
}

/// One row of `<stem>.frames.csv`. Measured values are `None` on a lost frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameRecord {
    pub frame: usize,
    pub t_s: f64,
    pub base_mm: Option<f64>,
    pub tip_w_mm: Option<f64>,
    pub tip_u_mm: Option<f64>,
    pub tip_rot_deg: Option<f64>,
    pub length_mm: Option<f64>,
    pub quality: f64,
    pub status: FrameStatus,
    /// Why a frame is not `ok` (None for `ok` frames and for truth files).
    pub flag: Option<QualityFactor>,
}

/// One shape: (w_d, u_d) at the 51 stations s_d = k/50.
#[derive(Debug, Clone, PartialEq)]
pub struct ShapeRecord {
    pub frame: usize,
    pub stations: Vec<[f64; 2]>,
}

pub const FRAMES_HEADER: &str =
    "frame,t_s,base_mm,tip_w_mm,tip_u_mm,tip_rot_deg,length_mm,quality,status,flag";
pub const SHAPES_HEADER: &str = "frame,k,s_d,w_d,u_d";

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map(|x| format!("{x:.digits$}")).unwrap_or_default()
}

pub fn frames_csv(rows: &[FrameRecord]) -> String {
    let mut s = format!("{FRAMES_HEADER}\n");
    for r in rows {
        frame_row(&mut s, r);
    }
    s
}

/// One row of `frames.csv`, with its newline, appended to `line`.
pub fn frame_row(line: &mut String, r: &FrameRecord) {
    let _ = writeln!(
        line,
        "{},{:.9},{},{},{},{},{},{:.4},{},{}",
        r.frame,
        r.t_s,
        opt(r.base_mm, 6),
        opt(r.tip_w_mm, 6),
        opt(r.tip_u_mm, 6),
        opt(r.tip_rot_deg, 5),
        opt(r.length_mm, 5),
        r.quality,
        r.status.name(),
        r.flag.map(QualityFactor::name).unwrap_or_default()
    );
}

pub fn shapes_csv(rows: &[ShapeRecord]) -> String {
    let mut out = format!("{SHAPES_HEADER}\n").into_bytes();
    let _ = write_shape_rows(&mut out, rows);
    String::from_utf8(out).unwrap_or_default()
}

/// The rows of `shapes.csv` for `block` (no header). Formatting 150 numbers a frame is most
/// of writing the file, so frames are formatted in parallel, through [`push_fixed`]; a
/// writer streaming a long recording hands over a block at a time.
pub fn write_shape_rows(w: &mut impl std::io::Write, block: &[ShapeRecord]) -> std::io::Result<()> {
    use rayon::prelude::*;
    let parts: Vec<String> = block
        .par_chunks(256)
        .map(|chunk| {
            let mut s = String::with_capacity(chunk.len() * 51 * 36);
            for r in chunk {
                let n = r.stations.len().max(2) - 1;
                for (k, &[wd, ud]) in r.stations.iter().enumerate() {
                    push_uint(&mut s, r.frame as u64);
                    s.push(',');
                    push_uint(&mut s, k as u64);
                    s.push(',');
                    push_fixed(&mut s, k as f64 / n as f64, 4);
                    s.push(',');
                    push_fixed(&mut s, wd, 9);
                    s.push(',');
                    push_fixed(&mut s, ud, 9);
                    s.push('\n');
                }
            }
            s
        })
        .collect();
    for p in parts {
        w.write_all(p.as_bytes())?;
    }
    Ok(())
}

#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("{path}: {}", crate::io::plain(error))]
    Io { path: String, error: std::io::Error },
    #[error("{path}: line {line}: {reason}")]
    Parse {
        path: String,
        line: usize,
        reason: String,
    },
}

fn parse_field(path: &Path, line: usize, name: &str, v: &str) -> Result<Option<f64>, RecordError> {
    if v.trim().is_empty() {
        return Ok(None);
    }
    v.trim()
        .parse::<f64>()
        .map(Some)
        .map_err(|_| RecordError::Parse {
            path: path.display().to_string(),
            line,
            reason: format!("{name}: not a number: {v:?}"),
        })
}

/// Reads a `frames.csv` (ours, or a truth file with the first six columns only).
pub fn read_frames_csv(path: &Path) -> Result<Vec<FrameRecord>, RecordError> {
    let mut lines = csv_lines(path)?;
    let header: Vec<String> = lines
        .next()
        .transpose()?
        .unwrap_or_default()
        .split(',')
        .map(|s| s.trim().to_string())
        .collect();
    let col = |name: &str| header.iter().position(|h| h == name);
    let need = |name: &str| {
        col(name).ok_or_else(|| RecordError::Parse {
            path: path.display().to_string(),
            line: 1,
            reason: format!("no column {name}"),
        })
    };
    let (cf, ct) = (need("frame")?, need("t_s")?);
    let (cb, cw, cu, cr) = (
        need("base_mm")?,
        need("tip_w_mm")?,
        need("tip_u_mm")?,
        need("tip_rot_deg")?,
    );
    let (cl, cq, cs, cg) = (col("length_mm"), col("quality"), col("status"), col("flag"));
    let mut out = Vec::new();
    for (i, l) in lines.enumerate() {
        let l = l?;
        if l.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = l.split(',').collect();
        let line = i + 2;
        let get = |c: usize| f.get(c).copied().unwrap_or("");
        let frame = parse_field(path, line, "frame", get(cf))?.unwrap_or(f64::NAN);
        let status = match cs.map(get).unwrap_or("ok").trim() {
            "ok" => FrameStatus::Ok,
            "low_quality" => FrameStatus::LowQuality,
            "lost" => FrameStatus::Lost,
            other => {
                return Err(RecordError::Parse {
                    path: path.display().to_string(),
                    line,
                    reason: format!("unknown status {other:?}"),
                })
            }
        };
        let flag = match cg.map(get).unwrap_or("").trim() {
            "" => None,
            name => Some(
                QualityFactor::from_name(name).ok_or_else(|| RecordError::Parse {
                    path: path.display().to_string(),
                    line,
                    reason: format!("unknown flag {name:?}"),
                })?,
            ),
        };
        out.push(FrameRecord {
            frame: frame as usize,
            t_s: parse_field(path, line, "t_s", get(ct))?.unwrap_or(f64::NAN),
            base_mm: parse_field(path, line, "base_mm", get(cb))?,
            tip_w_mm: parse_field(path, line, "tip_w_mm", get(cw))?,
            tip_u_mm: parse_field(path, line, "tip_u_mm", get(cu))?,
            tip_rot_deg: parse_field(path, line, "tip_rot_deg", get(cr))?,
            length_mm: match cl {
                Some(c) => parse_field(path, line, "length_mm", get(c))?,
                None => None,
            },
            quality: match cq {
                Some(c) => parse_field(path, line, "quality", get(c))?.unwrap_or(1.0),
                None => 1.0,
            },
            status,
            flag,
        });
    }
    Ok(out)
}

/// A text file's lines, read as they are needed (a long recording's CSV is never held
/// whole), each error naming the file.
fn csv_lines(
    path: &Path,
) -> Result<impl Iterator<Item = Result<String, RecordError>> + '_, RecordError> {
    use std::io::BufRead;
    let io = move |e: std::io::Error| RecordError::Io {
        path: path.display().to_string(),
        error: e,
    };
    let file = std::fs::File::open(path).map_err(io)?;
    Ok(std::io::BufReader::new(file)
        .lines()
        .map(move |l| l.map_err(io)))
}

/// Reads a `shapes.csv` into one record per frame.
pub fn read_shapes_csv(path: &Path) -> Result<Vec<ShapeRecord>, RecordError> {
    shapes_in(path)?.collect()
}

/// A `shapes.csv`'s records one frame at a time, read as they are taken.
pub fn shapes_in(
    path: &Path,
) -> Result<impl Iterator<Item = Result<ShapeRecord, RecordError>> + '_, RecordError> {
    let mut lines = csv_lines(path)?.enumerate().skip(1);
    let mut pending: Option<ShapeRecord> = None;
    let mut failed = false;
    Ok(std::iter::from_fn(move || {
        if failed {
            return None;
        }
        loop {
            let Some((i, l)) = lines.next() else {
                return pending.take().map(Ok);
            };
            let station = l.and_then(|l| shape_station(path, i + 1, &l));
            let (frame, wu) = match station {
                Ok(Some(s)) => s,
                Ok(None) => continue,
                Err(e) => {
                    failed = true;
                    return Some(Err(e));
                }
            };
            match &mut pending {
                Some(r) if r.frame == frame => r.stations.push(wu),
                _ => {
                    let done = pending.replace(ShapeRecord {
                        frame,
                        stations: vec![wu],
                    });
                    if done.is_some() {
                        return done.map(Ok);
                    }
                }
            }
        }
    }))
}

/// One line of a `shapes.csv`: its frame and (w_d, u_d); None for a blank line.
fn shape_station(
    path: &Path,
    line: usize,
    l: &str,
) -> Result<Option<(usize, [f64; 2])>, RecordError> {
    if l.trim().is_empty() {
        return Ok(None);
    }
    let f: Vec<&str> = l.split(',').collect();
    if f.len() < 5 {
        return Err(RecordError::Parse {
            path: path.display().to_string(),
            line,
            reason: "expected frame,k,s_d,w_d,u_d".into(),
        });
    }
    let num =
        |k: usize, name: &str| parse_field(path, line, name, f[k]).map(|v| v.unwrap_or(f64::NAN));
    let frame = num(0, "frame")? as usize;
    Ok(Some((frame, [num(3, "w_d")?, num(4, "u_d")?])))
}

/// Appends `v` with `decimals` (at most 9) digits after the point, the same characters as
/// `format!("{v:.decimals$}")`. Formatting is most of writing `shapes.csv` (150 numbers a
/// frame), and the standard library's exact fixed-point path runs a general bignum
/// algorithm: here `v = m·2^e` with `m` below 2^53 is scaled by 10^decimals in a `u128`,
/// which is exact, and rounded half to even on the exact remainder, as the standard
/// library rounds. Values it cannot hold that way (|v| ≥ 2^52, below 2^-70, not finite)
/// go to the standard library.
pub fn push_fixed(out: &mut String, v: f64, decimals: u32) {
    debug_assert!(decimals <= 9);
    let bits = v.to_bits();
    let biased = ((bits >> 52) & 0x7ff) as i32;
    let fraction = bits & ((1u64 << 52) - 1);
    let (m, e) = if biased == 0 {
        (fraction, -1074)
    } else {
        (fraction | (1u64 << 52), biased - 1075)
    };
    if biased == 0x7ff || !(-70..0).contains(&e) || decimals > 9 {
        let _ = write!(out, "{v:.*}", decimals as usize);
        return;
    }
    let scale = 10u64.pow(decimals);
    let scaled = m as u128 * scale as u128;
    let shift = (-e) as u32;
    let mut q = scaled >> shift;
    let remainder = scaled & ((1u128 << shift) - 1);
    let half = 1u128 << (shift - 1);
    if remainder > half || (remainder == half && q & 1 == 1) {
        q += 1;
    }
    if bits >> 63 == 1 {
        out.push('-');
    }
    // q < 2^53 · 10^9 / 2 fits a u64 after the division by scale; the fraction below 10^9
    let (int, frac) = ((q / scale as u128) as u64, (q % scale as u128) as u64);
    push_uint(out, int);
    if decimals > 0 {
        out.push('.');
        let mut digits = [b'0'; 9];
        let mut f = frac;
        for d in digits[..decimals as usize].iter_mut().rev() {
            *d = b'0' + (f % 10) as u8;
            f /= 10;
        }
        // ASCII digits
        out.push_str(std::str::from_utf8(&digits[..decimals as usize]).unwrap_or_default());
    }
}

/// Appends `n` in decimal.
pub fn push_uint(out: &mut String, mut n: u64) {
    let mut digits = [0u8; 20];
    let mut at = digits.len();
    loop {
        at -= 1;
        digits[at] = b'0' + (n % 10) as u8;
        n /= 10;
        if n == 0 {
            break;
        }
    }
    out.push_str(std::str::from_utf8(&digits[at..]).unwrap_or_default());
}

#[cfg(test)]
mod tests {
    use super::*;

    fn same_as_std(v: f64, decimals: u32) {
        let mut ours = String::new();
        push_fixed(&mut ours, v, decimals);
        let theirs = format!("{v:.*}", decimals as usize);
        assert_eq!(
            ours,
            theirs,
            "{v:e} ({:#x}) to {decimals} decimals",
            v.to_bits()
        );
    }

    /// The standard library is the truth: values a shape takes, ties at every digit, the
    /// edges of the exact range, and a million bit patterns spread over magnitudes.
    #[test]
    fn fixed_point_matches_the_standard_library() {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        for decimals in [0, 1, 4, 6, 9] {
            for v in [
                0.0,
                -0.0,
                1.0,
                -1.0,
                0.5,
                1.5,
                2.5,
                -2.5,
                0.125,
                0.375,
                1e-9,
                5e-10,
                -5e-10,
                4.5e-10,
                0.999_999_999_5,
                9.999_999_999_5,
                123.456_789_012_5,
                f64::MIN_POSITIVE,
                5e-324,
                2f64.powi(-70),
                2f64.powi(-71),
                2f64.powi(52),
                2f64.powi(52) - 0.5,
                4503599627370495.5,
                1e300,
                f64::NAN,
                f64::INFINITY,
                f64::NEG_INFINITY,
            ] {
                same_as_std(v, decimals);
            }
            // exact ties: k/2^j is a tie at some digit for small j
            for k in 0..2000u32 {
                for j in 1..12 {
                    let v = f64::from(k) / f64::from(1u32 << j);
                    same_as_std(v, decimals);
                    same_as_std(-v, decimals);
                }
            }
        }
        for _ in 0..1_000_000 {
            let r = next();
            // exponents spanning 2^-80 .. 2^60, both signs
            let biased = 1023 - 80 + (r >> 52) % 141;
            let v = f64::from_bits((r & (1u64 << 63)) | (biased << 52) | (r & ((1u64 << 52) - 1)));
            same_as_std(v, (next() % 10) as u32);
        }
    }

    #[test]
    fn unsigned_integers_match_the_standard_library() {
        for n in [0u64, 1, 9, 10, 99, 100, 12_345, u64::MAX] {
            let mut s = String::new();
            push_uint(&mut s, n);
            assert_eq!(s, n.to_string());
        }
    }
}
