//! One footage file in, its three files out: `<stem>.frames.csv`, `<stem>.shapes.csv` and
//! `<stem>.summary.json` of docs/design.md, written atomically into a folder. Shared by
//! `beamscope extract` and the experiment stage, which also records in the summary what
//! the outputs were computed from, so a batch can skip files that are up to date.

use super::{extract_into, ExtractOptions, FrameSink};
use crate::footage;
use crate::io::{write_atomic, AtomicWriter};
use crate::records::{
    frame_row, write_shape_rows, FrameRecord, ShapeRecord, FRAMES_HEADER, SHAPES_HEADER,
};
use anyhow::Context;
use serde::{Deserialize, Serialize};
use serde_json::json;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The output name of a footage path: its file stem, or the folder/glob with wildcards
/// replaced.
pub fn stem_of(p: &Path) -> String {
    let name = p
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "footage".into());
    match p.extension() {
        Some(_) if !p.is_dir() => p
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or(name),
        _ => name.replace(['*', '?'], "_"),
    }
}

/// What an extraction's outputs were computed from: the footage's size and modification
/// time, and the options. Equal fingerprints mean the outputs are up to date.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fingerprint {
    #[serde(with = "crate::io::lossless_path")]
    pub footage: PathBuf,
    pub bytes: u64,
    /// FNV-1a of a Photron header beside the footage (the .cihx or .cih).
    #[serde(default)]
    pub header_digest: Option<String>,
    pub modified_ns: u128,
    pub options: serde_json::Value,
}

impl Fingerprint {
    pub fn of(path: &Path, opts: &ExtractOptions) -> Option<Fingerprint> {
        let glob = crate::footage::sequence::is_glob(path);
        let meta = std::fs::metadata(if glob {
            // the folder's time changes as images come and go
            path.parent()
                .filter(|p| !p.as_os_str().is_empty())
                .unwrap_or(Path::new("."))
        } else {
            path
        })
        .ok()?;
        // A glob of images (which names no file, and had no fingerprint: it was extracted
        // anew every time): its images' total size and latest change, and its folder's.
        let (bytes, modified) = if glob {
            let mut b = 0;
            let mut m = meta.modified().ok()?;
            for f in crate::footage::sequence::list_images(path).ok()? {
                let md = std::fs::metadata(&f).ok()?;
                b += md.len();
                m = m.max(md.modified().ok()?);
            }
            (b, m)
        } else if meta.is_dir() {
            // A folder of images: its listing's total size and latest change.
            let mut b = 0;
            let mut m = meta.modified().ok()?;
            for e in std::fs::read_dir(path).ok()?.flatten() {
                if let Ok(md) = e.metadata() {
                    b += md.len();
                    if let Ok(t) = md.modified() {
                        m = m.max(t);
                    }
                }
            }
            (b, m)
        } else {
            (meta.len(), meta.modified().ok()?)
        };
        // A Photron recording is two files, and either may be the one named: the raw
        // frames count by size and time, the header by its content (an edited shutter or
        // rate need not change its size, and an editor may keep its time).
        let (mut bytes, mut modified) = (bytes, modified);
        let mut header_digest = None;
        let is_photron = |p: &Path| {
            p.extension()
                .and_then(|e| e.to_str())
                .is_some_and(|e| ["mraw", "cihx", "cih"].contains(&e.to_ascii_lowercase().as_str()))
        };
        if is_photron(path) {
            for ext in ["mraw", "cihx", "cih"] {
                let file = path.with_extension(ext);
                if ext == "mraw" {
                    if let Some(m) = std::fs::metadata(&file).ok().filter(|_| file != path) {
                        bytes = bytes.wrapping_add(m.len());
                        modified = modified.max(m.modified().ok()?);
                    }
                } else if let Ok(text) = std::fs::read(&file) {
                    header_digest.get_or_insert(format!("{:016x}", fnv1a(&text)));
                }
            }
        }
        Some(Fingerprint {
            footage: path.to_path_buf(),
            bytes,
            header_digest,
            modified_ns: modified
                .duration_since(std::time::UNIX_EPOCH)
                .ok()?
                .as_nanos(),
            options: serde_json::to_value(opts).ok()?,
        })
    }
}

/// The 64-bit FNV-1a hash: a fixed function (unlike the standard library's hasher), so a
/// fingerprint written by one build compares with one written by the next.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// Where one file's outputs are.
#[derive(Debug, Clone)]
pub struct Outputs {
    pub frames_csv: PathBuf,
    pub shapes_csv: PathBuf,
    pub summary_json: PathBuf,
    /// `frame,root_x_px,root_y_px`: where the shapes are anchored in the image.
    pub root_px_csv: PathBuf,
    /// The folder joined with the stem, which every file's name extends.
    base: PathBuf,
}

impl Outputs {
    pub fn in_dir(out: &Path, stem: &str) -> Outputs {
        let base = out.join(stem);
        Outputs {
            frames_csv: with_ext(&base, "frames.csv"),
            shapes_csv: with_ext(&base, "shapes.csv"),
            summary_json: with_ext(&base, "summary.json"),
            root_px_csv: with_ext(&base, "root_px.csv"),
            base,
        }
    }

    /// The run's file with extension `ext` beside these (`<stem>.period.csv`).
    pub fn sibling(&self, ext: &str) -> PathBuf {
        with_ext(&self.base, ext)
    }

    /// True when all three exist and the summary's fingerprint equals `fp`.
    pub fn up_to_date(&self, fp: &Fingerprint) -> bool {
        if !(self.frames_csv.exists() && self.shapes_csv.exists() && self.root_px_csv.exists()) {
            return false;
        }
        let Ok(text) = std::fs::read_to_string(&self.summary_json) else {
            return false;
        };
        let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) else {
            return false;
        };
        serde_json::from_value::<Fingerprint>(v["fingerprint"].clone()).ok() == Some(fp.clone())
    }
}

/// `base` with `.ext` appended (not replacing an extension: stems may hold dots).
fn with_ext(base: &Path, ext: &str) -> PathBuf {
    let mut p = base.as_os_str().to_owned();
    p.push(".");
    p.push(ext);
    PathBuf::from(p)
}

/// The run's three per-frame files, written as frames are measured (nothing of a long
/// recording's text is held), each under a temporary name until all are whole.
struct CsvSink {
    frames: AtomicWriter,
    shapes: AtomicWriter,
    roots: AtomicWriter,
    /// Shapes formatted a block at a time, in parallel.
    pending: Vec<ShapeRecord>,
    line: String,
}

impl CsvSink {
    fn create(o: &Outputs) -> anyhow::Result<CsvSink> {
        let open = |p: &Path, header: &str| -> anyhow::Result<AtomicWriter> {
            let mut w = AtomicWriter::create(p)?;
            writeln!(w.writer(), "{header}")?;
            Ok(w)
        };
        let context = |p: &Path| format!("writing {}", p.display());
        Ok(CsvSink {
            frames: open(&o.frames_csv, FRAMES_HEADER).with_context(|| context(&o.frames_csv))?,
            shapes: open(&o.shapes_csv, SHAPES_HEADER).with_context(|| context(&o.shapes_csv))?,
            roots: open(&o.root_px_csv, "frame,root_x_px,root_y_px")
                .with_context(|| context(&o.root_px_csv))?,
            pending: Vec::new(),
            line: String::new(),
        })
    }

    fn flush_shapes(&mut self) -> std::io::Result<()> {
        write_shape_rows(self.shapes.writer(), &self.pending)?;
        self.pending.clear();
        Ok(())
    }

    fn commit(mut self) -> anyhow::Result<()> {
        self.flush_shapes()
            .with_context(|| format!("writing {}", self.shapes.path().display()))?;
        for w in [self.frames, self.shapes, self.roots] {
            let name = w.path().to_path_buf();
            w.commit()
                .with_context(|| format!("writing {}", name.display()))?;
        }
        Ok(())
    }
}

impl FrameSink for CsvSink {
    fn put(
        &mut self,
        record: FrameRecord,
        shape: Option<ShapeRecord>,
        root_px: Option<[f64; 2]>,
    ) -> std::io::Result<()> {
        self.line.clear();
        frame_row(&mut self.line, &record);
        self.frames.writer().write_all(self.line.as_bytes())?;
        match root_px {
            Some([x, y]) => writeln!(self.roots.writer(), "{},{x:.4},{y:.4}", record.frame)?,
            None => writeln!(self.roots.writer(), "{},,", record.frame)?,
        }
        self.pending.extend(shape);
        if self.pending.len() >= 4096 {
            self.flush_shapes()?;
        }
        Ok(())
    }
}

/// A one-line account of a finished extraction.
#[derive(Debug, Clone)]
pub struct Report {
    pub frames: usize,
    pub ok: usize,
    pub low_quality: usize,
    pub lost: usize,
    pub frames_per_second: f64,
    pub mm_per_px: f64,
    pub scale_source: String,
    pub outputs: Outputs,
    /// The footage's warnings (what its header held that was not used, what reading it
    /// found that the header did not say: a recording cut short), and a rest axis the
    /// beam's root marks wrong.
    pub footage_notes: Vec<String>,
}

/// Extracts `path` into `out`, its files named by the footage's stem; `length_note` says
/// where the beam length came from.
pub fn extract_to_dir(
    path: &Path,
    opts: &ExtractOptions,
    out: &Path,
    length_note: &str,
    progress: impl FnMut(usize, usize) + Send,
) -> anyhow::Result<Report> {
    let outputs = Outputs::in_dir(out, &stem_of(path));
    extract_to(path, opts, outputs, length_note, progress)
}

/// Extracts `path` into the files `outputs` names.
pub fn extract_to(
    path: &Path,
    opts: &ExtractOptions,
    outputs: Outputs,
    length_note: &str,
    progress: impl FnMut(usize, usize) + Send,
) -> anyhow::Result<Report> {
    let fingerprint = Fingerprint::of(path, opts);
    let src = footage::open(path)?;
    let info = src.info().clone();
    let mut sink = CsvSink::create(&outputs)?;
    let ex = extract_into(src, opts, &mut sink, progress)
        .with_context(|| format!("extracting {}", path.display()))?;
    sink.commit()?;
    let totals = ex.totals;
    let median_end = totals.median_end_minus_length_px;
    let frames = totals.frames;
    let fps = frames as f64 / ex.seconds.max(1e-9);
    let footage_warnings: Vec<String> = info
        .warnings
        .iter()
        .chain(&ex.footage_notes)
        .cloned()
        .collect();
    let axis_tip_sigma_px = ex.axis.tip_sigma_px(opts.length_mm / ex.scale.mm_per_px);
    let axis_warning = if ex.axis.axis_doubtful() {
        Some(format!("rest axis: {}", ex.axis.note))
    } else if axis_tip_sigma_px > super::quality::AXIS_TIP_SIGMA_WARN_PX {
        // the block's edges, not a fixed root's backdrop (which gives the axis no σ)
        let uneven = ex
            .setup
            .clamp
            .block
            .as_ref()
            .is_some_and(|b| b.uneven_backdrop);
        Some(format!(
            "rest axis: its σ of {:.2}° puts the tip {axis_tip_sigma_px:.1} px out{}; every frame is flagged `rest_axis`: give --axis, or --rest-frames",
            ex.axis.sigma_deg.unwrap_or(0.0),
            if uneven { " (the uneven backdrop behind the clamp block moves its edges)" } else { "" }
        ))
    } else {
        None
    };
    let summary = json!({
        "footage": crate::io::lossless_path::value(path),
        "format": info.format,
        "frames": frames,
        "width": info.width,
        "height": info.height,
        "footage_warnings": footage_warnings,
        "method": opts.method,
        "method_note": ex.method_note,
        "method_used": ex.method_used,
        "sigma_px_used": ex.sigma_px,
        "reacquired_frames": ex.reacquired_frames,
        "options": opts,
        "beam_length_mm": opts.length_mm,
        "beam_length_source": length_note,
        "recording_rate_hz": ex.fps,
        "recording_rate_source": ex.fps_source,
        "scale": ex.scale,
        "setup": ex.setup,
        "mount": ex.setup.mount_description(),
        "orientation": ex.setup.orientation(opts.hints.gravity),
        "rest_axis": ex.axis,
        "free_end": ex.free_end,
        "end_shear": totals.end_shear,
        "tail_span": totals.tail_span,
        "hints_used": opts.hints.describe(),
        "setup_preview": ex.preview,
        "status_counts": { "ok": totals.ok, "low_quality": totals.low_quality, "lost": totals.lost },
        "detected_end_minus_length_px": { "median": median_end },
        "seconds": ex.seconds,
        "frames_per_second": fps,
        "steady_state": serde_json::Value::Null,
        "fingerprint": fingerprint,
    });
    write_atomic(
        &outputs.summary_json,
        serde_json::to_string_pretty(&summary)?.as_bytes(),
    )
    .with_context(|| format!("writing {}", outputs.summary_json.display()))?;
    Ok(Report {
        frames,
        ok: totals.ok,
        low_quality: totals.low_quality,
        lost: totals.lost,
        frames_per_second: fps,
        mm_per_px: ex.scale.mm_per_px,
        scale_source: ex.scale.source.clone(),
        outputs,
        footage_notes: footage_warnings.into_iter().chain(axis_warning).collect(),
    })
}
