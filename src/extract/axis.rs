//! The rest axis: the direction of the undeformed beam in the image, and +w across it.
//!
//! Three estimates, in the order extraction makes them:
//! 1. before tracking, the clamp block's midline over a sample of frames spread over the
//!    recording (a video's first frames), so that every frame is tracked in nearly the
//!    right frame ([`axis_from_block_sample`]);
//! 2. after tracking, the block's midline over every frame ([`axis_from_all_midlines`]);
//! 3. the beam's own axis ([`axis_from_beam`]): from its rest frames where they are named,
//!    else from whole cycles of its steady motion. A block's side edges gave the roll
//!    0.006–0.019° off on independently rendered scenes, and a strip clamped askew in its
//!    block is common; the beam itself gave it to 0.004° (docs/decisions/0010).
//!
//! [`choose_axis`] weighs 2 and 3, reports an askew clamp where they disagree, and sets the
//! axis the shapes are measured in; the camera may be rolled, so the image's vertical is
//! never assumed.

use super::centreline::Curve;
use super::clamp::{roll_of_axis, ClampGeometry};
use super::image::{Image, Rect};
use super::{ExtractError, Setup, Tracked};
use crate::footage::FrameSource;
use crate::special::wrap_deg;
use serde::Serialize;

/// Frames of the recording the first estimate of the axis is taken from.
const BLOCK_SAMPLE_FRAMES: usize = 64;

/// Frames of a video's first estimate: its first frames, read in order (a spread sample
/// would cost a seek a frame).
const BLOCK_PREFIX_FRAMES: usize = 16;

/// How the first estimate of the axis was made: the frames whose block midline was
/// measured, and the spread of their directions (degrees, robust σ).
#[derive(Debug, Clone, Copy, Default)]
pub struct BlockSample {
    pub frames: usize,
    pub spread_deg: f64,
}

/// Sets the setup's axis from the clamp's midline in up to 64 frames spread over the
/// recording, or a video's first 16. The block is followed from frame to frame, so each
/// frame's window is right. Without a block (a root given as a hint) nothing is sampled.
pub fn axis_from_block_sample(
    src: &mut dyn FrameSource,
    su: &mut Setup,
) -> Result<BlockSample, ExtractError> {
    let Some(block_half_width_px) = su.clamp.block.as_ref().map(|b| b.half_width_px) else {
        return Ok(BlockSample::default());
    };
    let (width, height, frames) = (src.info().width, src.info().height, src.info().frames);
    let reference_frame = src.read_frame(su.frame)?;
    let reference = Image::from_frame(&reference_frame);
    let mut frame = reference_frame.clone();
    let sample: Vec<usize> = if src.sequential() {
        (0..frames.min(BLOCK_PREFIX_FRAMES)).collect()
    } else {
        let step = (frames / BLOCK_SAMPLE_FRAMES).max(1);
        (0..frames)
            .step_by(step)
            .take(BLOCK_SAMPLE_FRAMES)
            .collect()
    };
    let mut dirs = Vec::new();
    let mut delta = 0.0;
    for i in sample {
        // only the block is looked at: its window, grown by what the three steps below
        // can follow it (each reaches at most the window's own half width further)
        let travel = 3.0 * (block_half_width_px + 12.0);
        let mut b = su.clamp.window(delta);
        b = [b[0] - travel, b[1] - travel, b[2] + travel, b[3] + travel];
        let r = Rect::around(b, 4.0, width, height);
        let r = if r.x1 > r.x0 && r.y1 > r.y0 {
            r
        } else {
            Rect::full(width, height)
        };
        match src.read_rows_into(i, r.y0..r.y1, &mut frame) {
            // a stream shorter than its estimate: the sample is what there is
            Err(crate::footage::FootageError::EndOfStream { .. }) => break,
            read => read?,
        }
        let img = Image::view(&frame, r);
        // follow the block in small steps: frames may be far apart in time
        for _ in 0..3 {
            if let Some(d) = su.clamp.base_displacement(&img, delta) {
                delta = d;
            }
        }
        if let Some(d) = su.clamp.midline_direction(&img, delta) {
            dirs.push(d);
        }
    }
    su.clamp.set_axis(&dirs, &reference);
    Ok(BlockSample {
        frames: dirs.len(),
        spread_deg: spread_deg(&dirs, su.clamp.axis),
    })
}

/// The robust spread (1.4826 × the median absolute angle, degrees) of directions about
/// `axis`; NaN for none.
fn spread_deg(dirs: &[[f64; 2]], axis: [f64; 2]) -> f64 {
    let mut off: Vec<f64> = dirs
        .iter()
        .map(|d| (d[0] * axis[1] - d[1] * axis[0]).asin().to_degrees().abs())
        .collect();
    if off.is_empty() {
        f64::NAN
    } else {
        1.4826 * super::median(&mut off)
    }
}

/// The clamp block's midline over every tracked frame: their sum and count, and an evenly
/// spaced sample of them for their spread.
#[derive(Debug, Clone, Default)]
pub struct Midlines {
    sum: [f64; 2],
    sample: super::spill::Decimated<[f64; 2]>,
}

impl Midlines {
    pub fn of(log: &super::spill::TrackLog) -> Midlines {
        let mut m = Midlines::default();
        for d in log.iter().filter_map(|t| t.midline) {
            m.sum = [m.sum[0] + d[0], m.sum[1] + d[1]];
            m.sample.push(d);
        }
        m
    }

    fn count(&self) -> usize {
        self.sample.seen()
    }
}

/// The rest axis from every tracked frame's clamp midline: the axis does not move, and a
/// sample of 64 frames left it 0.01° off (0.1 px at the tip). Kept as it is where fewer
/// than eight frames measured the midline.
pub fn axis_from_all_midlines(midlines: &Midlines, clamp: &mut ClampGeometry) {
    if midlines.count() < 8 {
        return;
    }
    let [sx, sy] = midlines.sum;
    let n = (sx * sx + sy * sy).sqrt();
    clamp.set_direction([sx / n, sy / n]);
}

/// Where the rest axis the shapes are measured in came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum AxisSource {
    /// `--axis`, as given.
    Hint,
    /// The beam's mean shape over the rest frames (`--rest-frames`).
    RestFrames,
    /// The beam's mean shape over whole cycles of its steady motion.
    SteadyMotion,
    /// The clamp block's midline over every tracked frame.
    Block,
    /// Neither the beam nor a block measured it: the setup's direction of the line.
    Line,
}

/// The rest axis used and the evidence for it, as the summary reports it. Rolls are in
/// degrees as [`ClampGeometry::roll_deg`] (0 when the beam stands upright in the image).
#[derive(Debug, Clone, Serialize)]
pub struct AxisReport {
    pub source: AxisSource,
    pub roll_deg: f64,
    /// 1σ, degrees: None for a hint.
    pub sigma_deg: Option<f64>,
    /// Frames the beam's estimate averaged.
    pub frames_used: usize,
    /// Whole cycles of the motion the steady estimate spanned.
    pub cycles: Option<f64>,
    /// Even-harmonic content of the tip's transverse motion against its fundamental, once
    /// the axis is corrected: 0 for the symmetric motion the steady estimate assumes.
    pub asymmetry: Option<f64>,
    pub block_roll_deg: Option<f64>,
    pub block_sigma_deg: Option<f64>,
    /// The beam's axis minus the block's, degrees, where both were measured.
    pub beam_minus_block_deg: Option<f64>,
    /// The two differ beyond three times their joint uncertainty: a beam clamped askew or
    /// off-centre in its block.
    pub askew: bool,
    pub note: String,
    /// The beam's tangent where it leaves the clamp against the axis used, degrees
    /// towards +w, the median over the frames, and its robust σ ([`root_departure`]):
    /// zero for a right axis. None without a clamp block (a fork's base is no clamp).
    pub root_departure_deg: Option<f64>,
    pub root_departure_sigma_deg: Option<f64>,
}

impl AxisReport {
    /// The departure beyond twice its σ, degrees: what the `rest_axis` quality factor
    /// judges; 0 where it was not measured.
    pub fn root_departure_excess_deg(&self) -> f64 {
        match (self.root_departure_deg, self.root_departure_sigma_deg) {
            (Some(d), Some(s)) => (d.abs() - 2.0 * s).max(0.0),
            _ => 0.0,
        }
    }

    /// The axis's 1σ as a transverse error at `l_px` from the root, px (0 for a hint).
    pub fn tip_sigma_px(&self, l_px: f64) -> f64 {
        self.sigma_deg.unwrap_or(0.0).to_radians() * l_px
    }

    /// True where the root's departure marks the axis wrong.
    pub fn axis_doubtful(&self) -> bool {
        self.root_departure_excess_deg() >= ROOT_DEPARTURE_WARN_DEG
    }

    /// Measures the root departure against `clamp`'s final axis, and says so in the note
    /// where it marks the axis wrong.
    pub fn check_root(&mut self, log: &super::spill::TrackLog, clamp: &ClampGeometry, l_px: f64) {
        if clamp.block.is_none() {
            return;
        }
        let Some((d, sigma, frames)) = root_departure(log, clamp, l_px) else {
            return;
        };
        self.root_departure_deg = Some(d);
        self.root_departure_sigma_deg = Some(sigma);
        if self.axis_doubtful() {
            let what = if self.source == AxisSource::Hint {
                "the axis given is wrong"
            } else {
                "the axis is wrong (a backdrop folded or graded behind the clamp tilts the block's; give --axis, or --rest-frames)"
            };
            self.note = format!(
                "{}; but the beam leaves its clamp {d:+.2}° (σ {sigma:.2}°, {frames} frames) off it, where a clamped beam leaves along its axis: {what}, and every frame is flagged `rest_axis`",
                self.note
            );
        }
    }
}

/// The departure beyond 2σ, degrees, past which the axis is said to be wrong: where the
/// `rest_axis` factor falls below `ok` (quality.rs).
pub const ROOT_DEPARTURE_WARN_DEG: f64 = 0.5;

/// The block's systematic uncertainty, degrees: its side edges gave rolls 0.006–0.019°
/// off on independently rendered scenes, whatever the number of frames.
const BLOCK_FLOOR_DEG: f64 = 0.02;

/// Stations along the beam the axis is fitted on: the outer 90 %, where the lever is.
const AXIS_STATIONS: usize = 18;

/// Harmonics of the drive frequency the steady fit models, at most: a tip curling past
/// horizontal at 0.5 g puts a tenth of a pixel into the twelfth, and an unmodelled harmonic
/// leaks into the mean of a record of a fractional number of cycles.
const AXIS_HARMONICS: usize = 12;

/// The first harmonics, which also get a linearly changing amplitude over the record: that
/// absorbs a slightly wrong frequency or a slow drift.
const AXIS_DRIFTING_HARMONICS: usize = 3;

/// Largest even-harmonic content (against the fundamental) at which the motion counts as
/// symmetric about its axis.
const MAX_ASYMMETRY: f64 = 0.02;

/// Each curve's stations relative to its first point, (x along `clamp.axis`, w along
/// `clamp.w_dir`), px, at arc lengths spread over the outer 90 % of `l_px`.
fn stations_of(curve: &Curve, clamp: &ClampGeometry, l_px: f64) -> Vec<[f64; 2]> {
    (0..AXIS_STATIONS)
        .map(|k| {
            let s = l_px * (0.1 + 0.9 * (k + 1) as f64 / AXIS_STATIONS as f64);
            in_axis_frame(curve, clamp, s)
        })
        .collect()
}

/// The curve's point at arc length `s` relative to its first point, (x along
/// `clamp.axis`, w along `clamp.w_dir`), px.
fn in_axis_frame(curve: &Curve, clamp: &ClampGeometry, s: f64) -> [f64; 2] {
    let (r, p) = (curve.points[0], curve.at(s));
    let d = [p[0] - r[0], p[1] - r[1]];
    [
        d[0] * clamp.axis[0] + d[1] * clamp.axis[1],
        d[0] * clamp.w_dir[0] + d[1] * clamp.w_dir[1],
    ]
}

/// The roll correction δ (radians, towards +w) that makes the mean shape straight along
/// the axis: the mean points (x̄, w̄) of a straight rest shape seen δ off satisfy
/// w̄ = ε − x̄ tan δ (ε a transverse offset of the root, fitted and left). `sigma_w` is each
/// station's 1σ; the stations' errors are taken as fully correlated, which bounds σ_δ.
fn roll_from_mean_shape(mean: &[[f64; 2]], sigma_w: &[f64]) -> Option<(f64, f64)> {
    let n = mean.len() as f64;
    if mean.len() < 3 {
        return None;
    }
    let xbar = mean.iter().map(|p| p[0]).sum::<f64>() / n;
    let wbar = mean.iter().map(|p| p[1]).sum::<f64>() / n;
    let sxx: f64 = mean.iter().map(|p| (p[0] - xbar).powi(2)).sum();
    let sxw: f64 = mean.iter().map(|p| (p[0] - xbar) * (p[1] - wbar)).sum();
    if sxx <= 0.0 {
        return None;
    }
    let delta = (-sxw / sxx).atan();
    let sigma = mean
        .iter()
        .zip(sigma_w)
        .map(|(p, s)| (p[0] - xbar).abs() * s)
        .sum::<f64>()
        / sxx;
    Some((delta, sigma))
}

/// The mean shape over the rest frames, and each station's standard error.
fn rest_mean(shapes: &[Vec<[f64; 2]>]) -> (Vec<[f64; 2]>, Vec<f64>) {
    let n = shapes.len() as f64;
    let k = shapes[0].len();
    let mut mean = vec![[0.0; 2]; k];
    for sh in shapes {
        for (m, p) in mean.iter_mut().zip(sh) {
            m[0] += p[0] / n;
            m[1] += p[1] / n;
        }
    }
    let sigma = (0..k)
        .map(|j| {
            let var = shapes
                .iter()
                .map(|sh| (sh[j][1] - mean[j][1]).powi(2))
                .sum::<f64>()
                / (n - 1.0).max(1.0);
            (var / n).sqrt()
        })
        .collect();
    (mean, sigma)
}

/// The fundamental period of a periodic signal (s), from its upward crossings of its
/// mean with hysteresis (a quarter of the half-range), or None for fewer than two cycles.
fn fundamental_period(t: &[f64], v: &[f64]) -> Option<f64> {
    let mut sorted: Vec<f64> = v.to_vec();
    sorted.sort_by(|a, b| a.total_cmp(b));
    let pct = |q: f64| sorted[((sorted.len() - 1) as f64 * q) as usize];
    let (lo, hi) = (pct(0.02), pct(0.98));
    let (mid, half) = (0.5 * (lo + hi), 0.5 * (hi - lo));
    if half <= 0.0 {
        return None;
    }
    let mut armed = false;
    let mut crossings = Vec::new();
    for i in 1..v.len() {
        if v[i - 1] < mid - 0.25 * half {
            armed = true;
        }
        if armed && v[i - 1] < mid && v[i] >= mid {
            let f = (mid - v[i - 1]) / (v[i] - v[i - 1]);
            crossings.push(t[i - 1] + f * (t[i] - t[i - 1]));
            armed = false;
        }
    }
    (crossings.len() >= 3)
        .then(|| (crossings[crossings.len() - 1] - crossings[0]) / (crossings.len() - 1) as f64)
}

/// Least-squares fit of every column of `series` (one row a frame) to a constant plus
/// up to [`AXIS_HARMONICS`] harmonics of ω, the first [`AXIS_DRIFTING_HARMONICS`] also with
/// a linearly changing amplitude. Returns per
/// column its constant, the constant's standard error, and the cos/sin coefficients of the
/// first and second harmonics.
struct HarmonicMeans {
    mean: Vec<f64>,
    sigma: Vec<f64>,
    first: Vec<[f64; 2]>,
    second: Vec<[f64; 2]>,
}

fn harmonic_means(t: &[f64], series: &[Vec<f64>], omega: f64) -> Option<HarmonicMeans> {
    use nalgebra::{DMatrix, DVector};
    let n = t.len();
    let cols = series.first()?.len();
    // as many harmonics as the sampling resolves and the frames determine twice over
    let per_cycle = std::f64::consts::TAU / (omega * (t[n - 1] - t[0]) / (n - 1) as f64);
    let drifting = AXIS_DRIFTING_HARMONICS;
    let harmonics = AXIS_HARMONICS
        .min((0.5 * per_cycle) as usize - 1)
        .min((n / 2).saturating_sub(1 + 2 * drifting) / 2);
    if harmonics < 2 {
        return None;
    }
    let drifting = drifting.min(harmonics);
    let p = 1 + 2 * harmonics + 2 * drifting;
    let (t0, t1) = (t[0], t[n - 1]);
    let (tm, th) = (0.5 * (t0 + t1), 0.5 * (t1 - t0).max(1e-12));
    // columns: 1, (cos, sin) of every harmonic, then τ·(cos, sin) of the drifting ones
    let row = |ti: f64| -> Vec<f64> {
        let tau = (ti - tm) / th;
        let mut r = Vec::with_capacity(p);
        r.push(1.0);
        for h in 1..=harmonics {
            let (sn, cs) = (h as f64 * omega * (ti - tm)).sin_cos();
            r.extend([cs, sn]);
        }
        for h in 1..=drifting {
            let (sn, cs) = (h as f64 * omega * (ti - tm)).sin_cos();
            r.extend([tau * cs, tau * sn]);
        }
        r
    };
    let mut ata = DMatrix::<f64>::zeros(p, p);
    let mut aty = DMatrix::<f64>::zeros(p, cols);
    let mut yty = DVector::<f64>::zeros(cols);
    for (i, &ti) in t.iter().enumerate() {
        let r = row(ti);
        for a in 0..p {
            for b in 0..p {
                ata[(a, b)] += r[a] * r[b];
            }
            for c in 0..cols {
                aty[(a, c)] += r[a] * series[i][c];
            }
        }
        for c in 0..cols {
            yty[c] += series[i][c] * series[i][c];
        }
    }
    let chol = ata.clone().cholesky()?;
    let coef = chol.solve(&aty);
    let inv00 = chol.inverse()[(0, 0)];
    let mut out = HarmonicMeans {
        mean: Vec::with_capacity(cols),
        sigma: Vec::with_capacity(cols),
        first: Vec::with_capacity(cols),
        second: Vec::with_capacity(cols),
    };
    for c in 0..cols {
        let b = coef.column(c);
        // RSS = yᵀy − bᵀAᵀy for the least-squares b
        let rss = (yty[c] - b.dot(&aty.column(c))).max(0.0);
        let var = rss / (n - p) as f64;
        out.mean.push(b[0]);
        out.sigma.push((var * inv00).sqrt());
        out.first.push([b[1], b[2]]);
        out.second.push([b[3], b[4]]);
    }
    Some(out)
}

/// The most frames the beam's axis is fitted over.
pub const AXIS_MAX_FRAMES: usize = 8192;

/// The rest axis from the beam itself, unless `su`'s orientation is horizontal (gravity
/// bends such a beam and breaks the symmetry both estimates rest on). From the rest frames
/// where given; otherwise from the steady motion: a base-excited upright or hanging beam
/// moves symmetrically about its rest axis (w(s, t + T/2) = −w(s, t)), so over whole cycles
/// its mean shape is the rest axis, and the block's roll error shows as a mean w
/// growing along the beam. The whole-cycle mean comes from a harmonic fit, not a window,
/// so a record of a fractional number of cycles leaks nothing into it.
pub fn axis_from_beam(
    log: &super::spill::TrackLog,
    clamp: &ClampGeometry,
    l_px: f64,
    clock: &super::Clock,
    rest_frames: Option<[usize; 2]>,
) -> Result<BeamAxis, String> {
    let fps = clock.fps;
    // a line cut by the region of interest still gives its stations, where it is long
    // enough; the last 10 % may be extrapolated along its end
    let usable = |t: &Tracked| {
        t.end.is_some_and(|(end_s, _)| end_s >= 0.9 * l_px)
            && rest_frames.is_none_or(|[a, b]| (a..b).contains(&t.frame))
    };
    // The fit's memory grows with its frames: a long recording's axis comes from its middle
    // AXIS_MAX_FRAMES (dozens of cycles at any rate that resolves the motion), contiguous
    // so that no harmonic aliases as a stride would make it.
    let skip = log
        .iter()
        .filter(|t| usable(t))
        .count()
        .saturating_sub(AXIS_MAX_FRAMES)
        / 2;
    // each frame's number and stations, taken as its curve is read (a parked curve is
    // read once)
    let rows = log
        .iter()
        .filter(move |t| usable(t))
        .skip(skip)
        .take(AXIS_MAX_FRAMES);
    let frames: Vec<(usize, Vec<[f64; 2]>)> = log
        .par_map(rows, |t, c| Some((t.frame, stations_of(&*c?, clamp, l_px))))
        .flatten()
        .collect();
    if let Some([a, b]) = rest_frames {
        let shapes: Vec<Vec<[f64; 2]>> = frames.into_iter().map(|(_, s)| s).collect();
        if shapes.len() < 2 {
            return Err(format!(
                "fewer than two of the rest frames {a}..{b} were tracked to 90 % of the length"
            ));
        }
        let (mean, sigma) = rest_mean(&shapes);
        let (delta_rad, sigma_rad) = roll_from_mean_shape(&mean, &sigma)
            .ok_or("the rest frames' mean shape gave no line")?;
        return Ok(BeamAxis {
            source: AxisSource::RestFrames,
            delta_rad,
            sigma_rad,
            frames: shapes.len(),
            cycles: None,
            asymmetry: None,
        });
    }
    let t: Vec<f64> = frames.iter().map(|(f, _)| clock.t_s(*f)).collect();
    let shapes: Vec<Vec<[f64; 2]>> = frames.into_iter().map(|(_, s)| s).collect();
    let tip_w: Vec<f64> = shapes.iter().map(|s| s[AXIS_STATIONS - 1][1]).collect();
    if t.len() < 8 {
        return Err(format!(
            "{} frames tracked to 90 % of the length: too few for the beam's mean shape",
            t.len()
        ));
    }
    let mut sorted = tip_w.clone();
    sorted.sort_by(|a, b| a.total_cmp(b));
    let range = sorted[sorted.len() * 98 / 100] - sorted[sorted.len() * 2 / 100];
    if range < 0.4 {
        return Err(format!(
            "the tip is still (its 2-98 % range is {range:.2} px): no cycles to average"
        ));
    }
    let period = fundamental_period(&t, &tip_w).ok_or(
        "the tip crosses its mean upwards fewer than three times (under about 2.5 cycles)",
    )?;
    if period * fps < 4.0 {
        return Err(format!(
            "no motion resolved: the tip's crossings come every {:.1} frames (noise, or a motion faster than the frame rate)",
            period * fps
        ));
    }
    let cycles = (t[t.len() - 1] - t[0]) / period;
    if cycles < 2.0 {
        return Err(format!(
            "the record spans {cycles:.2} cycles, fewer than two"
        ));
    }
    // columns: x then w of every station
    let series: Vec<Vec<f64>> = shapes
        .iter()
        .map(|sh| {
            sh.iter()
                .map(|p| p[0])
                .chain(sh.iter().map(|p| p[1]))
                .collect()
        })
        .collect();
    let fit = harmonic_means(&t, &series, std::f64::consts::TAU / period)
        .ok_or("too few frames a cycle for the harmonic fit")?;
    let k = AXIS_STATIONS;
    let mean: Vec<[f64; 2]> = (0..k).map(|j| [fit.mean[j], fit.mean[k + j]]).collect();
    let (delta_rad, sigma_rad) =
        roll_from_mean_shape(&mean, &fit.sigma[k..]).ok_or("the mean shape gave no line")?;
    // the tip's second harmonic in w once the roll's share of x's is taken out
    let tan = delta_rad.tan();
    let (x2, w2, w1) = (
        fit.second[k - 1],
        fit.second[2 * k - 1],
        fit.first[2 * k - 1],
    );
    let residual = [w2[0] + tan * x2[0], w2[1] + tan * x2[1]];
    Ok(BeamAxis {
        source: AxisSource::SteadyMotion,
        delta_rad,
        sigma_rad,
        frames: shapes.len(),
        cycles: Some(cycles),
        asymmetry: Some(residual[0].hypot(residual[1]) / w1[0].hypot(w1[1]).max(1e-12)),
    })
}

/// The beam's own estimate of the rest axis: the correction to the block's axis it was
/// measured in (radians, towards +w) and its evidence.
#[derive(Debug, Clone, Copy)]
pub struct BeamAxis {
    pub source: AxisSource,
    pub delta_rad: f64,
    pub sigma_rad: f64,
    pub frames: usize,
    pub cycles: Option<f64>,
    pub asymmetry: Option<f64>,
}

/// The block's roll over every tracked frame's midline and its 1σ (degrees): the spread
/// of the frames' directions over √n, with [`BLOCK_FLOOR_DEG`] added in quadrature. In
/// front of an uneven backdrop the spread itself: there a frame's error is mostly the
/// backdrop under the block's edges, which moves with the block rather than averaging
/// out (the folded scene's 40 frames: spread 0.18°, over √n 0.03°, error 0.12°).
pub fn block_roll(midlines: &Midlines, clamp: &ClampGeometry) -> Option<(f64, f64)> {
    let block = clamp.block.as_ref()?;
    if midlines.count() < 8 {
        return None;
    }
    let per_frame = spread_deg(midlines.sample.items(), clamp.axis);
    let spread = if block.uneven_backdrop {
        per_frame
    } else {
        per_frame / (midlines.count() as f64).sqrt()
    };
    Some((clamp.roll_deg, spread.hypot(BLOCK_FLOOR_DEG)))
}

impl AxisReport {
    /// The report of an axis given as a hint: used as it is, nothing estimated.
    pub fn hinted(clamp: &ClampGeometry) -> AxisReport {
        AxisReport {
            source: AxisSource::Hint,
            roll_deg: clamp.roll_deg,
            sigma_deg: None,
            frames_used: 0,
            cycles: None,
            asymmetry: None,
            block_roll_deg: None,
            block_sigma_deg: None,
            beam_minus_block_deg: None,
            askew: false,
            note: "the axis given (--axis)".into(),
            root_departure_deg: None,
            root_departure_sigma_deg: None,
        }
    }
}

/// Sets `clamp`'s axis from the evidence and says which was used and why (a hinted axis
/// is not chosen: [`AxisReport::hinted`]). The beam's estimate (`beam`, measured in the block's axis) is used where it is
/// sound: a steady estimate only for a motion symmetric to [`MAX_ASYMMETRY`]; with the
/// block it is averaged by inverse variance where the two agree, and used alone where
/// they differ by more than 3σ (an askew clamp).
pub fn choose_axis(
    clamp: &mut ClampGeometry,
    horizontal: bool,
    block: Option<(f64, f64)>,
    beam: Result<BeamAxis, String>,
) -> AxisReport {
    let mut report = AxisReport {
        source: if block.is_some() {
            AxisSource::Block
        } else {
            AxisSource::Line
        },
        roll_deg: clamp.roll_deg,
        sigma_deg: block.map(|b| b.1),
        frames_used: 0,
        cycles: beam.as_ref().ok().and_then(|b| b.cycles),
        asymmetry: beam.as_ref().ok().and_then(|b| b.asymmetry),
        block_roll_deg: block.map(|b| b.0),
        block_sigma_deg: block.map(|b| b.1),
        beam_minus_block_deg: None,
        askew: false,
        note: String::new(),
        root_departure_deg: None,
        root_departure_sigma_deg: None,
    };
    let beam = match beam {
        Ok(b) => b,
        Err(why) => {
            report.note = if horizontal {
                "a horizontal beam: gravity bends it, so its own shape does not give the axis"
                    .into()
            } else {
                format!("the beam gave no axis: {why}")
            };
            return report;
        }
    };
    if horizontal && beam.source == AxisSource::SteadyMotion {
        report.note = "a horizontal beam: gravity breaks the symmetry of its motion".into();
        return report;
    }
    // a NaN asymmetry is no evidence of symmetry
    if let Some(a) = beam.asymmetry.filter(|a| a.is_nan() || *a > MAX_ASYMMETRY) {
        report.note = format!(
            "the motion is not symmetric about an axis (even harmonics {:.1} % of the fundamental at the tip): {} is kept",
            100.0 * a,
            if block.is_some() {
                "the block's axis"
            } else {
                "the line's direction at setup"
            }
        );
        return report;
    }
    // the axis the block gave, turned back by δ: a = a′ cos δ − n′ sin δ
    let (a, n, (sn, cs)) = (clamp.axis, clamp.w_dir, beam.delta_rad.sin_cos());
    let corrected = [a[0] * cs - n[0] * sn, a[1] * cs - n[1] * sn];
    let (beam_roll, beam_sigma) = (
        clamp.roll_deg + wrap_deg(roll_of_axis(corrected) - clamp.roll_deg),
        beam.sigma_rad.to_degrees(),
    );
    let roll = match block {
        Some((block_roll, block_sigma)) => {
            let diff = beam_roll - block_roll;
            report.beam_minus_block_deg = Some(diff);
            let joint = beam_sigma.hypot(block_sigma);
            if diff.abs() > 3.0 * joint {
                report.askew = true;
                report.sigma_deg = Some(beam_sigma);
                report.note = format!(
                    "the beam's axis differs from the block's by {diff:+.3}° (3σ = {:.3}°): the beam is clamped askew, and its own axis is used",
                    3.0 * joint
                );
                beam_roll
            } else {
                let (wb, wk) = (beam_sigma.powi(-2), block_sigma.powi(-2));
                report.sigma_deg = Some((wb + wk).sqrt().recip());
                report.note = format!(
                    "the beam's axis and the block's agree ({diff:+.3}°, 3σ = {:.3}°)",
                    3.0 * joint
                );
                (wb * beam_roll + wk * block_roll) / (wb + wk)
            }
        }
        None => {
            report.sigma_deg = Some(beam_sigma);
            report.note = "no block: the beam's own axis".into();
            beam_roll
        }
    };
    report.source = beam.source;
    report.frames_used = beam.frames;
    report.roll_deg = roll;
    clamp.set_direction(axis_of_roll(roll));
    report
}

/// Where the beam leaves its clamp, its tangent is the clamp's axis whatever its load: a
/// cantilever's slope at a rigid root is zero. Each frame's tangent there, against the
/// axis the shapes are measured in, is extrapolated to the root from the centreline over
/// [`ROOT_WINDOW`] of the length (x and w each a quadratic in arc length, which takes out
/// the curvature the load puts there); the frames' median, degrees, positive towards +w,
/// its σ (the median's robust σ with [`ROOT_BIAS_PX`] in quadrature), and the frames.
/// None with fewer than 8 frames tracked past the window.
pub fn root_departure(
    log: &super::spill::TrackLog,
    clamp: &ClampGeometry,
    l_px: f64,
) -> Option<(f64, f64, usize)> {
    let (a, b) = (ROOT_WINDOW[0] * l_px, ROOT_WINDOW[1] * l_px);
    // an even sample of the frames' angles, so that memory does not grow with the
    // recording; the median's σ is over every frame measured
    let mut sample = super::spill::Decimated::default();
    let angles = log.par_map(log.iter(), |_, c| {
        let c = c?;
        (c.end_s >= b)
            .then(|| root_tangent_deg(&c, clamp, a, b))
            .flatten()
    });
    for angle in angles.flatten() {
        sample.push(angle);
    }
    let frames = sample.seen();
    if frames < 8 {
        return None;
    }
    let angles = sample.into_items();
    let mut sorted = angles.clone();
    let med = super::median(&mut sorted);
    let mut dev: Vec<f64> = angles.iter().map(|v| (v - med).abs()).collect();
    let mad = super::median(&mut dev);
    let statistical = 1.4826 * mad / (frames as f64).sqrt();
    // A bias no number of frames averages away: a tenth of a pixel across the window
    // (the block face's blur, the bend the quadratic misses). On rendered scenes the right
    // axis departed 0.53° at 192² (a 14 px window) and 0.02–0.40° at 640² and 1024².
    let systematic = (ROOT_BIAS_PX / (b - a)).atan().to_degrees();
    Some((med, statistical.hypot(systematic), frames))
}

/// The systematic error of a root tangent, px across its window ([`root_departure`]).
const ROOT_BIAS_PX: f64 = 0.1;

/// The arc lengths the root tangent is extrapolated from, as fractions of the length:
/// beyond the block face's blur, and short enough that a quadratic holds the bend.
const ROOT_WINDOW: [f64; 2] = [0.02, 0.12];

fn root_tangent_deg(c: &Curve, clamp: &ClampGeometry, a: f64, b: f64) -> Option<f64> {
    const N: usize = 24;
    // least squares of x(s) and w(s) on 1, s, s²: the normal equations once, both sides
    let (mut m, mut rx, mut rw) = ([[0.0f64; 3]; 3], [0.0f64; 3], [0.0f64; 3]);
    for k in 0..N {
        let s = a + (b - a) * k as f64 / (N - 1) as f64;
        let [x, w] = in_axis_frame(c, clamp, s);
        let basis = [1.0, s / b, (s / b) * (s / b)];
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] += basis[i] * basis[j];
            }
            rx[i] += basis[i] * x;
            rw[i] += basis[i] * w;
        }
    }
    let m = nalgebra::Matrix3::from_fn(|i, j| m[i][j]);
    let lu = m.lu();
    let cx = lu.solve(&nalgebra::Vector3::from(rx))?;
    let cw = lu.solve(&nalgebra::Vector3::from(rw))?;
    // the tangent at s = 0 is the linear coefficients' direction
    Some(cw[1].atan2(cx[1]).to_degrees())
}

/// The unit axis of a roll (degrees, as [`ClampGeometry::roll_deg`]).
fn axis_of_roll(roll_deg: f64) -> [f64; 2] {
    let r = roll_deg.to_radians();
    [-r.sin(), -r.cos()]
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::TAU;

    /// A beam swinging symmetrically about an axis δ off the one it is measured in: station
    /// k at x = s_k + u(t), w = A_k sin ωt + its third harmonic, then turned by δ.
    fn swinging(delta: f64, frames: usize, fps: f64, f: f64) -> (Vec<f64>, Vec<Vec<f64>>) {
        let k = 6;
        let (sn, cs) = delta.sin_cos();
        let t: Vec<f64> = (0..frames).map(|i| i as f64 / fps).collect();
        let rows = t
            .iter()
            .map(|&ti| {
                let ph = TAU * f * ti;
                let pts: Vec<[f64; 2]> = (1..=k)
                    .map(|j| {
                        let s = 100.0 * j as f64;
                        let w = 0.4 * s * ph.sin() + 0.02 * s * (3.0 * ph).sin();
                        let x = s - 0.05 * s * (1.0 - (2.0 * ph).cos());
                        // measured in a frame turned by δ towards +w
                        [x * cs + w * sn, w * cs - x * sn]
                    })
                    .collect();
                pts.iter()
                    .map(|p| p[0])
                    .chain(pts.iter().map(|p| p[1]))
                    .collect()
            })
            .collect();
        (t, rows)
    }

    #[test]
    fn the_mean_shape_over_a_fractional_number_of_cycles_gives_the_roll() {
        // 3.37 cycles: a plain mean would leak a large share of the swing into w
        let delta = 0.3f64.to_radians();
        let (t, rows) = swinging(delta, 146, 400.0, 9.2);
        let w_tip: Vec<f64> = rows.iter().map(|r| r[11]).collect();
        let period = fundamental_period(&t, &w_tip).unwrap();
        assert!((period * 9.2 - 1.0).abs() < 2e-3, "period {period}");
        let fit = harmonic_means(&t, &rows, TAU / period).unwrap();
        let mean: Vec<[f64; 2]> = (0..6).map(|j| [fit.mean[j], fit.mean[6 + j]]).collect();
        let (d, sigma) = roll_from_mean_shape(&mean, &fit.sigma[6..]).unwrap();
        assert!(
            (d - delta).abs() < 1e-4_f64.to_radians(),
            "δ {}°",
            d.to_degrees()
        );
        assert!(sigma.is_finite());
        let plain: f64 = rows.iter().map(|r| r[11]).sum::<f64>() / rows.len() as f64;
        assert!(
            (plain + 600.0 * delta.sin()).abs() > 5.0,
            "the plain mean leaks: {plain}"
        );
    }

    #[test]
    fn a_straight_mean_shape_with_a_root_offset_has_no_roll_and_a_turned_one_has() {
        let straight: Vec<[f64; 2]> = (1..=10).map(|k| [30.0 * k as f64, 0.4]).collect();
        let (d, _) = roll_from_mean_shape(&straight, &[0.01; 10]).unwrap();
        assert!(d.abs() < 1e-12, "{d}");
        let turned: Vec<[f64; 2]> = (1..=10)
            .map(|k| [30.0 * k as f64, 0.4 - 30.0 * k as f64 * 0.001])
            .collect();
        let (d, s) = roll_from_mean_shape(&turned, &[0.01; 10]).unwrap();
        assert!((d - 0.001f64.atan()).abs() < 1e-12, "{d}");
        // fully correlated errors: σ_δ = Σ|x − x̄|σ / Σ(x − x̄)²
        assert!(s > 0.0 && s < 0.01 / 30.0, "{s}");
    }

    #[test]
    fn fewer_than_two_cycles_give_no_period_and_a_still_signal_none() {
        let t: Vec<f64> = (0..60).map(|i| i as f64 / 400.0).collect();
        let v: Vec<f64> = t.iter().map(|&t| (TAU * 9.2 * t).sin()).collect();
        assert!(fundamental_period(&t, &v).is_none());
        assert!(fundamental_period(&t, &vec![1.0; 60]).is_none());
    }

    #[test]
    fn the_roll_of_an_axis_round_trips_and_wraps() {
        for r in [-179.0, -3.0, 0.0, 1.2, 90.0, 180.0] {
            assert!(
                (wrap_deg(roll_of_axis(axis_of_roll(r)) - r)).abs() < 1e-9,
                "{r}"
            );
        }
        assert_eq!(wrap_deg(181.0), -179.0);
        assert_eq!(wrap_deg(-181.0), 179.0);
    }
}
