//! The measurement core: footage in, per-frame centrelines and tip quantities out.
//!
//! Data flow for one file, one module a step:
//! 1. [`setup`]: a setup frame gives the polarity, the beam, the clamp block ([`clamp`])
//!    and the root, or takes them from the user's [`hints`] (a root with no block is a
//!    fixed mount); `auto` settles the method and the detector scale ([`preview`] shows
//!    what it found, for `beamscope setup`);
//! 2. [`axis`]: the rest axis from the clamp block's midline over a sample of frames;
//! 3. [`tracking`]: every frame's line, followed along the normals of the centreline
//!    predicted from its previous frames ([`ridge`], Steger's detector; or [`canny`], the
//!    reference paper's edges), and built into a centreline ([`centreline`]);
//! 4. [`scale`]: mm/px, given or inferred from the beam's known length;
//! 5. [`base`] and [`tip`]: the base motion about its centre, and each frame's shape and
//!    tip in the clamp's frame, the tip rotation from a line fitted to the last 5 %;
//! 6. [`quality`]: each frame's quality factors, its status and what flagged it.
//!
//! Out: the records of `docs/design.md` ([`crate::records`]), written by [`files`].

pub mod axis;
pub mod base;
pub mod canny;
pub mod centreline;
pub mod clamp;
pub mod defects;
pub mod files;
pub mod free_end;
pub mod hints;
pub mod image;
pub mod preview;
pub mod quality;
pub mod ridge;
pub mod scale;
pub mod setup;
pub mod spill;
pub mod tail_span;
pub mod tip;
pub mod tracking;

use crate::footage::FrameSource;
use crate::records::{FrameRecord, FrameStatus, QualityFactor, ShapeRecord, SHAPE_STATIONS};
use centreline::Curve;
use clamp::{ClampError, ClampGeometry};
use quality::{FrameQuality, QualityInputs};
use ridge::Polarity;
pub use scale::ScaleReport;
use serde::Serialize;
use setup::Chosen;
use tip::LabFrame;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Steger's line detector, tracked along the normals of the predicted centreline.
    Ridge,
    /// The reference paper's approach: Canny edges paired into a line, every frame anew.
    Canny,
    /// `ridge` at a scale fitted to the beam's imaged width, or `canny` where the line is
    /// too faint for the ridge tracker (docs/decisions/0004).
    Auto,
}

#[derive(Debug, Clone, Serialize)]
pub struct ExtractOptions {
    pub method: Method,
    /// Recording rate where the footage has none (or to override it).
    pub fps: Option<f64>,
    pub mm_per_px: Option<f64>,
    /// Known beam length, for the tip at arc length L and for inferring the scale.
    pub length_mm: f64,
    /// Gaussian smoothing scale of the line detector, px.
    pub sigma_px: f64,
    /// Half-width of the search band around the prediction, px (grows with the motion).
    pub band_px: f64,
    /// Spacing of the search stations along the beam, px.
    pub station_px: f64,
    /// Chunks tracked in parallel (0: one per 400 frames, whatever the thread count).
    pub chunks: usize,
    /// What the user knows about the scene (region, root, axis, polarity, frames).
    pub hints: hints::Hints,
}

impl Default for ExtractOptions {
    fn default() -> Self {
        ExtractOptions {
            method: Method::Auto,
            fps: None,
            mm_per_px: None,
            length_mm: 81.5,
            sigma_px: 1.2,
            band_px: 4.0,
            station_px: 1.5,
            chunks: 0,
            hints: hints::Hints::default(),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ExtractError {
    #[error(transparent)]
    Footage(#[from] crate::footage::FootageError),
    #[error("{path}: {0}", path = .1)]
    Clamp(ClampError, String),
    /// The footage, and what was looked for and found instead.
    #[error("{0}: no beam found {1}")]
    NoBeam(String, String),
    #[error(
        "{0}: the beam was found in the setup frame, but no frame's centreline could be followed from the root ({1} frames tracked, every one lost)"
    )]
    NoCentreline(String, usize),
    #[error("{0}: the footage has no recording rate; give it with --fps (or in the manifest)")]
    NoRate(String),
    #[error("{0}: {1}")]
    Invalid(String, String),
}

/// What setup learned from the first frames.
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct Setup {
    pub frame: usize,
    pub polarity: Polarity,
    pub clamp: ClampGeometry,
    /// Noise floor of the line strength (robust σ), for quality.
    pub strength_noise: f64,
    /// The line's strength along the setup frame's line (median).
    pub beam_strength: f64,
    /// Its 10th percentile: a highlight on a front-lit strip (or a strong smear) can make
    /// most of a line several times stronger than its faintest part, which a search from
    /// the root must still find.
    #[serde(default)]
    pub beam_strength_faint: f64,
    /// Full width at half depth of the beam's image across it, px (median along the beam).
    pub line_width_px: f64,
    /// The sensor's stuck pixels `[x, y]` (hot or dead in every setup frame), each read as
    /// the median of its good neighbours while tracking.
    #[serde(default)]
    pub defective_pixels: Vec<[u32; 2]>,
}

impl Setup {
    /// Where the root and the base motion come from, for the summary.
    pub fn mount_description(&self) -> String {
        match &self.clamp.block {
            Some(_) => "clamp block: the root at its face, the base motion from its rows".into(),
            None => format!(
                "root given at ({:.1}, {:.1}) px with no clamp block there: the root is fixed and no base motion is measured",
                self.clamp.root[0], self.clamp.root[1]
            ),
        }
    }

    /// Upright, hanging or horizontal: the rest axis against gravity (image down unless
    /// given).
    pub fn orientation(&self, gravity: Option<hints::Direction>) -> &'static str {
        hints::orientation_of(
            self.clamp.axis,
            gravity.unwrap_or(hints::Direction { degrees: 270.0 }),
        )
    }
}

/// Each frame's time: its number in the recording over the recording rate. The number is
/// the frame's index except where the footage lacks frames ([`FrameSource::recorded_numbers`]).
#[derive(Debug, Clone)]
pub struct Clock {
    pub fps: f64,
    numbers: Option<Vec<u64>>,
}

impl Clock {
    pub fn new(fps: f64, numbers: Option<Vec<u64>>) -> Clock {
        Clock { fps, numbers }
    }

    /// Frame `index`'s time, s.
    pub fn t_s(&self, index: usize) -> f64 {
        let n = match &self.numbers {
            Some(n) => n.get(index).map_or(index as f64, |&v| v as f64),
            None => index as f64,
        };
        n / self.fps
    }
}

/// One tracked frame before the scale is known.
#[derive(Debug, Clone)]
pub struct Tracked {
    pub frame: usize,
    pub base_px: Option<f64>,
    /// Direction of the clamp block's midline in this frame.
    pub midline: Option<[f64; 2]>,
    /// The centreline, while it is held in memory (see [`spill`]).
    pub curve: Option<Curve>,
    /// Where the centreline was parked instead.
    pub parked: Option<spill::Parked>,
    /// The detected free end: its arc length and point, px, kept whichever way the curve is.
    pub end: Option<(f64, [f64; 2])>,
    pub found_fraction: f64,
    pub median_strength: f64,
    pub acquired: bool,
    /// The line ran to the edge of the region of interest: its end there is not the free
    /// end, so the detected length says nothing of the scale or the length.
    pub end_cut: bool,
    /// The end's blur along the line, σ px (see [`free_end`]).
    pub end_blur_px: Option<f64>,
    /// The detected end is the near face of a block the beam carries (see [`free_end`]):
    /// no end-shape correction applies to it.
    pub end_on_block: bool,
}

#[derive(Debug, Clone)]
pub struct Extraction {
    pub setup: Setup,
    /// The rest axis used and where it came from.
    pub axis: axis::AxisReport,
    /// The free end's shape and the correction taken off each detected end.
    pub free_end: free_end::FreeEnd,
    pub scale: ScaleReport,
    pub fps: f64,
    pub fps_source: String,
    pub frames: Vec<FrameRecord>,
    pub shapes: Vec<ShapeRecord>,
    /// Counts and the median end over every frame measured, whichever sink took them.
    pub totals: Totals,
    /// The beam's root in image pixels per frame (None where lost): with the clamp's axis
    /// and w directions and the scale, it maps a shape back onto the frame.
    pub root_px: Vec<(usize, Option<[f64; 2]>)>,
    pub seconds: f64,
    pub method_note: String,
    /// The detector scale used (auto may widen the one given).
    pub sigma_px: f64,
    /// The method that measured the frames (`auto` resolved).
    pub method_used: Method,
    /// Frames searched whole (the first of each decoder's run and every frame the track
    /// was lost on) rather than along the predicted line.
    pub reacquired_frames: usize,
    /// What reading the footage found that its header did not say (a stream that ended
    /// before its announced length).
    pub footage_notes: Vec<String>,
    /// What setup found, with a confidence for each part, and the setup frame's line.
    pub preview: preview::Preview,
}

/// Where each measured frame goes as it is measured: its record, its shape and root where
/// it was tracked. [`extract`] keeps them all; a sink that writes them out
/// ([`files::extract_to`]) keeps a long recording's memory flat.
pub trait FrameSink {
    fn put(
        &mut self,
        record: FrameRecord,
        shape: Option<ShapeRecord>,
        root_px: Option<[f64; 2]>,
    ) -> std::io::Result<()>;
}

/// Every frame kept in memory.
#[derive(Default)]
struct Kept {
    records: Vec<FrameRecord>,
    shapes: Vec<ShapeRecord>,
    root_px: Vec<(usize, Option<[f64; 2]>)>,
}

impl FrameSink for Kept {
    fn put(
        &mut self,
        record: FrameRecord,
        shape: Option<ShapeRecord>,
        root_px: Option<[f64; 2]>,
    ) -> std::io::Result<()> {
        self.root_px.push((record.frame, root_px));
        self.records.push(record);
        self.shapes.extend(shape);
        Ok(())
    }
}

/// What the summary says of all the frames measured.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Totals {
    pub frames: usize,
    pub ok: usize,
    pub low_quality: usize,
    pub lost: usize,
    /// The median over tracked frames of the detected end's arc length minus L, px.
    pub median_end_minus_length_px: Option<f64>,
    /// Frames searched whole rather than along the predicted line.
    pub reacquired: usize,
    /// Whether the free end carries a shear, which sets the tip's fit.
    pub end_shear: Option<tip::EndShearTest>,
    /// How much of the length the tip's fit spans.
    pub tail_span: Option<tail_span::SpanTest>,
}

impl Totals {
    fn add(&mut self, status: FrameStatus) {
        self.frames += 1;
        match status {
            FrameStatus::Ok => self.ok += 1,
            FrameStatus::LowQuality => self.low_quality += 1,
            FrameStatus::Lost => self.lost += 1,
        }
    }
}

pub(crate) fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    if v.is_empty() {
        f64::NAN
    } else {
        v[v.len() / 2]
    }
}

/// The recording rate and where it came from: `--fps` over the header.
fn recording_rate(
    src: &mut dyn FrameSource,
    opts: &ExtractOptions,
    path: &str,
) -> Result<(f64, String), ExtractError> {
    match (opts.fps, src.info().recording_rate_hz) {
        (Some(f), _) => {
            src.set_recording_rate(f);
            Ok((f, "given (--fps)".to_string()))
        }
        (None, Some(r)) => Ok((
            r,
            src.info()
                .sources
                .get("recording_rate_hz")
                .cloned()
                .unwrap_or_else(|| "header".into()),
        )),
        (None, None) => Err(ExtractError::NoRate(path.into())),
    }
}

/// Options a user can get wrong, each refused with its name and range.
fn check_options(opts: &ExtractOptions, path: &str) -> Result<(), ExtractError> {
    use crate::footage::plausible;
    let invalid = |why: String| ExtractError::Invalid(path.into(), why);
    let given = [
        (
            "beam length",
            "mm",
            Some(opts.length_mm),
            plausible::LENGTH_MM,
        ),
        (
            "recording rate --fps",
            "frames/s",
            opts.fps,
            plausible::RATE_HZ,
        ),
        (
            "scale --mm-per-px",
            "mm/px",
            opts.mm_per_px,
            plausible::MM_PER_PX,
        ),
    ];
    for (name, unit, v, range) in given {
        if let Some(v) = v {
            plausible::check(name, unit, v, range).map_err(invalid)?;
        }
    }
    for (name, v, lo, hi) in [
        (
            "detector scale --sigma-px",
            opts.sigma_px,
            0.3,
            image::MAX_SIGMA_PX,
        ),
        ("search band --band-px", opts.band_px, 0.5, 50.0),
        ("station spacing --station-px", opts.station_px, 0.25, 20.0),
    ] {
        if !(lo..=hi).contains(&v) {
            return Err(invalid(format!(
                "{name} {v} px must lie in [{lo}, {hi}] px"
            )));
        }
    }
    Ok(())
}

/// The steps extraction and the setup preview share: the options and hints checked, the
/// setup and the method, and the rest axis from the block's sample (the hint's where one
/// is given).
pub(crate) fn set_up(
    src: &mut dyn FrameSource,
    opts: &ExtractOptions,
    path: &str,
) -> Result<(Chosen, axis::BlockSample), ExtractError> {
    check_options(opts, path)?;
    let info = src.info();
    opts.hints
        .check(info.width, info.height, info.frames)
        .map_err(|e| ExtractError::Invalid(path.into(), format!("hint: {e}")))?;
    let mut chosen = setup::choose_method(src, opts, path)?;
    let sample = axis::axis_from_block_sample(src, &mut chosen.setup)?;
    if let Some(a) = opts.hints.axis_unit() {
        chosen.setup.clamp.set_direction(a);
    }
    Ok((chosen, sample))
}

/// Runs the whole extraction on one source, every frame's record and shape kept in the
/// result.
pub fn extract(
    src: Box<dyn FrameSource>,
    opts: &ExtractOptions,
    progress: impl FnMut(usize, usize) + Send,
) -> Result<Extraction, ExtractError> {
    let mut kept = Kept::default();
    let mut ex = extract_into(src, opts, &mut kept, progress)?;
    (ex.frames, ex.shapes, ex.root_px) = (kept.records, kept.shapes, kept.root_px);
    Ok(ex)
}

/// Runs the whole extraction on one source, each frame handed to `sink` as it is
/// measured: the result's `frames`, `shapes` and `root_px` are left empty.
pub fn extract_into(
    src: Box<dyn FrameSource>,
    opts: &ExtractOptions,
    sink: &mut dyn FrameSink,
    progress: impl FnMut(usize, usize) + Send,
) -> Result<Extraction, ExtractError> {
    let started = std::time::Instant::now();
    let path = src.info().path.display().to_string();
    let mut src = src;
    check_options(opts, &path)?;
    let (fps, fps_source) = recording_rate(&mut *src, opts, &path)?;
    let clock = Clock::new(fps, src.recorded_numbers());
    let shutter_s = src.info().shutter_s;
    let (
        Chosen {
            setup: mut su,
            kernels,
            method_used,
            method_note,
        },
        block_sample,
    ) = set_up(&mut *src, opts, &path)?;
    let hinted_axis = opts.hints.axis_unit();
    let opts = &ExtractOptions {
        method: method_used,
        ..opts.clone()
    };
    let tracking::Tracking {
        mut log,
        stream_end_note,
        closing,
    } = tracking::track_all(src, &su, opts, &kernels, progress)?;
    let free_end = free_end::FreeEnd::assess(
        opts.hints.free_end.unwrap_or_default(),
        opts.hints.free_end.is_some(),
        su.line_width_px,
        &scale::with_tip_speed(&log, |t| t.end_blur_px),
    )
    .with_blocks(log.iter().filter(|t| t.end_on_block).count(), log.len());
    let scale = match opts.mm_per_px {
        Some(s) => ScaleReport::given(s),
        None => ScaleReport::from_length(opts.length_mm, &scale::slow_ends(&log, &free_end), &path)
            .map_err(|e| match e {
                ExtractError::NoCentreline(p, _) => ExtractError::NoCentreline(p, log.len()),
                e => e,
            })?,
    };
    let tracked_in = su.clamp.clone();
    let mut axis = if hinted_axis.is_some() {
        axis::AxisReport::hinted(&su.clamp)
    } else {
        let midlines = axis::Midlines::of(&log);
        axis::axis_from_all_midlines(&midlines, &mut su.clamp);
        let block = axis::block_roll(&midlines, &su.clamp);
        let l_px = opts.length_mm / scale.mm_per_px;
        let beam = axis::axis_from_beam(&log, &su.clamp, l_px, &clock, opts.hints.rest_frames);
        let horizontal = su.orientation(opts.hints.gravity) == "horizontal";
        axis::choose_axis(&mut su.clamp, horizontal, block, beam)
    };
    axis.check_root(&log, &su.clamp, opts.length_mm / scale.mm_per_px);
    log.reroot_all(rerooted(tracked_in, su.clamp.clone()));
    let measured = measure_frames(
        &log,
        &su,
        &scale,
        opts,
        (&clock, shutter_s, &free_end),
        (
            kernels.sigma,
            axis.root_departure_excess_deg(),
            axis.tip_sigma_px(opts.length_mm / scale.mm_per_px),
        ),
        sink,
    )
    .map_err(|e| {
        ExtractError::Invalid(path.clone(), format!("writing the measured frames: {e}"))
    })?;
    let setup_frame = log.iter().find(|t| t.frame == su.frame).map(|t| Tracked {
        curve: log.curve(&t).map(std::borrow::Cow::into_owned),
        ..t.into_owned()
    });
    let preview = preview::Preview::assemble(
        su.clone(),
        &block_sample,
        opts,
        (method_used, method_note.clone(), kernels.sigma),
        setup_frame.as_ref(),
    );
    drop(closing);
    if let Some(e) = log.failure() {
        return Err(ExtractError::Invalid(path, e));
    }
    Ok(Extraction {
        preview,
        axis,
        free_end,
        setup: su,
        scale,
        fps,
        fps_source,
        frames: Vec::new(),
        shapes: Vec::new(),
        root_px: Vec::new(),
        totals: measured,
        seconds: started.elapsed().as_secs_f64(),
        method_note,
        method_used,
        sigma_px: kernels.sigma,
        reacquired_frames: measured.reacquired,
        footage_notes: stream_end_note.into_iter().collect(),
    })
}

/// The curves re-rooted for the final axis: each was tracked from the setup root moved by
/// the base along the tracking axis's +w, and the base moves along the final one's. With a
/// block 0.5° askew this moved the root 0.13 px along the beam at 15 px of base motion.
fn rerooted(tracked_in: ClampGeometry, clamp: ClampGeometry) -> Option<spill::Reroot> {
    if clamp.block.is_none() || tracked_in.w_dir == clamp.w_dir {
        return None;
    }
    Some(Box::new(move |c: &Curve| {
        let p = c.points[0];
        let d = [p[0] - tracked_in.root[0], p[1] - tracked_in.root[1]];
        let delta = d[0] * tracked_in.w_dir[0] + d[1] * tracked_in.w_dir[1];
        c.rerooted(clamp.root_at(delta))
    }))
}

/// What the records take of one frame's curve, measured apart from its neighbours.
struct CurveMeasures {
    tip: tip::TipMeasurement,
    /// The curve's point at the beam's length, px.
    tip_px: [f64; 2],
    /// It less the root, px.
    tip_from_root_px: [f64; 2],
    residual_px: f64,
    end_s: f64,
    last_s: f64,
}

/// Frames waiting for the tip jumps that judge them: the next frame's
/// ([`QualityInputs::tip_jump_px`]), and, at the start, the 20 a limit needs
/// ([`quality::TipJumps::limit_px`]), so that the first frames are judged too. At most
/// [`MAX_WAITING_FRAMES`] wait; past that (a recording with few consecutive frames
/// measured) they go on judged by what is known.
#[derive(Default)]
struct Waiting {
    /// In frame order: measured, or lost (its record alone).
    frames: std::collections::VecDeque<Result<Pending, FrameRecord>>,
}

const MAX_WAITING_FRAMES: usize = 64;

impl Waiting {
    fn push(&mut self, frame: Result<Pending, FrameRecord>) {
        self.frames.push_back(frame);
    }

    /// The next frame's jump, for the frame before it.
    fn next_jump(&mut self, jump: Option<f64>) {
        if let Some(Ok(p)) = self.frames.back_mut() {
            p.inputs.tip_jump_px = max_of(p.inputs.tip_jump_px, jump);
        }
    }

    /// Hands on every waiting frame, judged against the limit of `jumps`, once that limit
    /// can judge (or with `force`, at the end, or where too many wait).
    fn release(
        &mut self,
        jumps: &quality::TipJumps,
        force: bool,
        totals: &mut Totals,
        ends: &mut spill::Decimated<f64>,
        sink: &mut dyn FrameSink,
    ) -> std::io::Result<()> {
        if !(force || jumps.judges() || self.frames.len() > MAX_WAITING_FRAMES) {
            return Ok(());
        }
        let limit_px = jumps.limit_px();
        while let Some(frame) = self.frames.pop_front() {
            match frame {
                Ok(p) => p.finish(limit_px, totals, ends, sink)?,
                Err(lost) => {
                    totals.add(lost.status);
                    sink.put(lost, None, None)?;
                }
            }
        }
        Ok(())
    }
}

/// A measured frame, its quality not yet judged.
struct Pending {
    record: FrameRecord,
    inputs: QualityInputs,
    shape: ShapeRecord,
    root_px: [f64; 2],
    end_minus_length_px: f64,
}

impl Pending {
    /// Judges the frame's quality, its jumps known, and hands it on.
    fn finish(
        mut self,
        jump_limit_px: f64,
        totals: &mut Totals,
        ends: &mut spill::Decimated<f64>,
        sink: &mut dyn FrameSink,
    ) -> std::io::Result<()> {
        self.inputs.tip_jump_limit_px = jump_limit_px;
        let q = FrameQuality::assess(&self.inputs);
        self.record.quality = q.value();
        self.record.status = q.status();
        self.record.flag = q.flag();
        totals.add(self.record.status);
        sink.put(self.record, Some(self.shape), Some(self.root_px))?;
        ends.push(self.end_minus_length_px);
        Ok(())
    }
}

fn max_of(a: Option<f64>, b: Option<f64>) -> Option<f64> {
    match (a, b) {
        (Some(a), Some(b)) => Some(a.max(b)),
        (a, b) => a.or(b),
    }
}

/// Tracked frames to records: the base about its centre, the shape and tip in the
/// clamp's frame at the known scale, and each frame's quality. Two passes over the log:
/// the base's centre and the root's offset need every frame before the first is measured.
fn measure_frames(
    log: &spill::TrackLog,
    su: &Setup,
    scale: &ScaleReport,
    opts: &ExtractOptions,
    (clock, shutter_s, free_end): (&Clock, Option<f64>, &free_end::FreeEnd),
    (sigma_px, root_departure_excess_deg, axis_tip_sigma_px): (f64, f64, f64),
    sink: &mut dyn FrameSink,
) -> std::io::Result<Totals> {
    let fps = clock.fps;
    let (l_mm, s_mm) = (opts.length_mm, scale.mm_per_px);
    let l_px = l_mm / s_mm;
    let mut base = spill::Decimated::default();
    let mut offsets = spill::Decimated::default();
    let mut shear_probes = spill::Decimated::default();
    // the end's shear is judged before any frame is measured; the root's offset does not
    // move the tail
    let probe = LabFrame::new(&su.clamp, l_px, 0.0);
    let mut reacquired = 0;
    let firsts = log.par_map(log.iter(), |t, curve| {
        let (offset, tail) = curve.map_or((None, None), |c| {
            (
                c.root_offset(su.clamp.axis, su.clamp.w_dir),
                probe.tail_probe(&c),
            )
        });
        (t.acquired, t.frame, t.base_px, offset, tail)
    });
    let mut span_probes = tail_span::SpanProbes::default();
    for (acquired, frame, base_px, offset, tail) in firsts {
        let w = tail.map(|p| p.tip_w_px);
        if let (Some(w), Some(d)) = (w, tail.and_then(|p| p.longer_less_shorter)) {
            span_probes.push(frame, d, w);
        }
        reacquired += usize::from(acquired);
        if let Some(b) = base_px {
            base.push((clock.t_s(frame), b));
        }
        if let Some(o) = offset {
            offsets.push(o);
        }
        if let (Some(w), Some(d)) = (w, tail.and_then(|p| p.sheared_less_free_deg)) {
            shear_probes.push((w, d));
        }
    }
    let (tt, bb): (Vec<f64>, Vec<f64>) = base.into_items().into_iter().unzip();
    let centre = base::base_centre(&tt, &bb);
    let end_shear = tip::EndShearTest::decide(&shear_probes.into_items());
    let span = tail_span::SpanTest::decide(
        &span_probes,
        end_shear.end_load == centreline::EndLoad::Sheared,
    );
    let lab = LabFrame {
        end_load: end_shear.end_load,
        free_end_share: span.share,
        ..LabFrame::new(&su.clamp, l_px, tip::root_offset_px(offsets.into_items()))
    };
    let width_ratio = su.line_width_px / (2.0 * 3f64.sqrt() * sigma_px);
    let mut totals = Totals {
        reacquired,
        end_shear: Some(end_shear),
        tail_span: Some(span),
        ..Totals::default()
    };
    let mut ends = spill::Decimated::default();
    // each frame's curve measured on every core; its smear then needs its neighbours' tips
    let measured = log.par_map(log.iter(), |t, c| {
        let c = c.map(|c| {
            let (tip, root) = (c.at(l_px), c.points[0]);
            CurveMeasures {
                tip: lab.measure(&c),
                tip_px: tip,
                tip_from_root_px: [tip[0] - root[0], tip[1] - root[1]],
                residual_px: c.residual_px,
                end_s: c.end_s,
                last_s: c.s.last().copied().unwrap_or(0.0),
            }
        });
        (t, c)
    });
    // the tip in the image (its smear), and from the root (its jump)
    let tip_of = |(t, c): &(std::borrow::Cow<Tracked>, Option<CurveMeasures>)| {
        c.as_ref().map(|c| (t.frame, c.tip_px, c.tip_from_root_px))
    };
    let mut jumps = quality::TipJumps::default();
    let mut waiting = Waiting::default();
    let mut last_jump: Option<f64> = None;
    for (before, (t, c), after) in spill::with_neighbours(measured, tip_of) {
        let (before, after) = (before.flatten(), after.flatten());
        let jump = c.as_ref().and_then(|c| match (before, after) {
            (Some((fb, _, b)), Some((fa, _, a))) if fb + 1 == t.frame && t.frame + 1 == fa => {
                let m = c.tip_from_root_px;
                Some((b[0] - 2.0 * m[0] + a[0]).hypot(b[1] - 2.0 * m[1] + a[1]))
            }
            _ => None,
        });
        if let Some(j) = jump {
            jumps.push(j);
        }
        waiting.next_jump(jump);
        waiting.release(&jumps, false, &mut totals, &mut ends, sink)?;
        let mut record = FrameRecord {
            frame: t.frame,
            t_s: clock.t_s(t.frame),
            base_mm: t.base_px.map(|b| (b - centre) * s_mm),
            tip_w_mm: None,
            tip_u_mm: None,
            tip_rot_deg: None,
            length_mm: None,
            quality: 0.0,
            status: FrameStatus::Lost,
            flag: Some(QualityFactor::NoLine),
        };
        let Some(c) = c else {
            waiting.push(Err(record));
            last_jump = None;
            continue;
        };
        let m = c.tip;
        let end_s = free_end.corrected_end_px(c.end_s, t.end_on_block);
        let dev = end_s - l_px;
        let tips = [before.map(|b| b.1), Some(c.tip_px), after.map(|a| a.1)];
        let inputs = QualityInputs {
            method: opts.method,
            found_fraction: t.found_fraction,
            residual_px: c.residual_px,
            end_minus_length_px: if t.end_cut { 0.0 } else { dev },
            line_snr: t.median_strength / su.strength_noise,
            tip_extrapolated_px: l_px - c.last_s,
            tip_smear_px: quality::tip_smear_px(&tips, 1, fps, shutter_s),
            width_ratio,
            sigma_px,
            root_departure_excess_deg,
            axis_tip_sigma_px,
            tip_jump_px: max_of(last_jump, jump),
            tip_jump_limit_px: f64::INFINITY,
        };
        let tip = m.stations[SHAPE_STATIONS - 1];
        record.tip_w_mm = Some(tip[0] * l_mm);
        record.tip_u_mm = Some(tip[1] * l_mm);
        record.tip_rot_deg = Some(m.tip_rotation_rad.to_degrees());
        record.length_mm = Some(end_s * s_mm);
        waiting.push(Ok(Pending {
            record,
            inputs,
            shape: ShapeRecord {
                frame: t.frame,
                stations: m.stations,
            },
            root_px: m.root_px,
            end_minus_length_px: dev,
        }));
        last_jump = jump;
    }
    waiting.release(&jumps, true, &mut totals, &mut ends, sink)?;
    let mut ends = ends.into_items();
    if !ends.is_empty() {
        ends.sort_by(|a, b| a.total_cmp(b));
        totals.median_end_minus_length_px = Some(ends[ends.len() / 2]);
    }
    Ok(totals)
}
