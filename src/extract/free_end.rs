//! The beam's free end: how far the detected end (where the line's depth along its last
//! tangent falls to half, [`super::centreline`]) lies from the end of the centreline, for
//! the shape the end has.
//!
//! A strip's cut end is flat. Seen through a Gaussian point-spread function of width σ,
//! a flat-ended line's depth along its centre falls as Φ((e − τ)/σ) (the blur of a
//! rectangle is separable), so the half-depth point is the end itself whatever the line's
//! width and σ: no correction. A line drawn with round caps (a half-disc as wide as the
//! line, as many renderers stroke one) reads long by 0.8–0.97 of its half-width, and its
//! profile along the line is that of a flat end moved out (within 1.3 % of the depth for
//! a line 2 px wide under σ = 0.7 px), so the image cannot tell the two shapes apart. The
//! shape is therefore the user's to state (`--free-end round`); the shift is then
//! computed from what the image does tell: the line's width at half depth across it and
//! the end's own blur σ along it (each frame's end profile fitted by Φ, the median over
//! the frames where the tip is nearly still).
//!
//! A block the beam carries at its end (a tip mass, a magnet, a marker) ends the free
//! length at its near face: [`block_start`] finds it among the line's points, or
//! [`block_ahead`] along the tangent past them, from the line's centre and side levels,
//! and [`block_face`] places the face at the midpoint of the step onto it. No shape
//! correction applies to a face (decision 0015).
//!
//! Flow: [`blur_along`] (or a block's face) per frame while tracking →
//! [`FreeEnd::assess`] once the frames are tracked → its `correction_px` is taken off
//! every detected end that is not a block's face (the scale from the length, each frame's
//! length check) and the summary reports it with the frames that showed a block.

use super::image::Image;
use super::ridge::Polarity;
use crate::special::{erf, normal_cdf, normal_quantile};
use serde::{Deserialize, Serialize};

/// The shape of the beam's free end in the image.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum EndShape {
    /// A cut strip seen edge-on: the half-depth point is the end.
    #[default]
    Flat,
    /// A half-disc cap as wide as the line (a stroked drawing, a rod's rounded tip).
    Round,
}

/// The free end's shape and the correction taken off every detected end.
#[derive(Debug, Clone, Serialize)]
pub struct FreeEnd {
    pub shape: EndShape,
    /// Where the shape came from: the hint, or the default (a cut strip).
    pub source: String,
    /// The end's blur along the line, σ px (median over the frames it was fitted in).
    pub blur_px: Option<f64>,
    pub frames_fitted: usize,
    /// The line's full width at half depth across it, px.
    pub line_width_px: f64,
    /// The line's width before the blur, from the two above, px.
    pub ink_width_px: Option<f64>,
    /// How far a round end's half-depth point lies beyond the centreline's end, px.
    pub round_end_offset_px: Option<f64>,
    /// Taken off every detected end, px, except a block's face.
    pub correction_px: f64,
    /// Frames whose line ended at a block it carries (a tip mass, a marker): their end is
    /// the block's near face ([`block_start`]).
    pub block_frames: usize,
    pub note: String,
}

impl FreeEnd {
    /// The correction for `shape` from the line's width and each frame's end blur with the
    /// tip's speed there (σ px, px/frame); `hinted` says whether the shape was given.
    pub fn assess(
        shape: EndShape,
        hinted: bool,
        line_width_px: f64,
        blurs: &[(f64, f64)],
    ) -> FreeEnd {
        let mut slow: Vec<f64> = super::scale::slowest_quarter(blurs)
            .iter()
            .map(|b| b.0)
            .collect();
        let frames_fitted = slow.len();
        let blur_px = (!slow.is_empty()).then(|| super::median(&mut slow));
        let ink_width_px = blur_px.and_then(|s| ink_width(line_width_px, s));
        let round_end_offset_px = ink_width_px
            .zip(blur_px)
            .map(|(w, s)| round_end_offset(w, s));
        let source = if hinted {
            "given (--free-end)".to_string()
        } else {
            "default: a cut strip's flat end".to_string()
        };
        let (correction_px, note) = match (shape, round_end_offset_px) {
            (EndShape::Flat, Some(o)) => (
                0.0,
                format!("a flat end's half depth is the end itself; a round end would have read {o:.2} px long"),
            ),
            (EndShape::Flat, None) => (0.0, "a flat end's half depth is the end itself".into()),
            (EndShape::Round, Some(o)) => (
                o,
                format!("a round end {:.2} px wide under blur σ {:.2} px reads {o:.2} px long: taken off every detected end", ink_width_px.unwrap_or(0.0), blur_px.unwrap_or(0.0)),
            ),
            (EndShape::Round, None) => (
                0.0,
                "the end's blur could not be measured (or the line is narrower than its blur): no correction made".into(),
            ),
        };
        FreeEnd {
            shape,
            source,
            blur_px,
            frames_fitted,
            line_width_px,
            ink_width_px,
            round_end_offset_px,
            correction_px,
            block_frames: 0,
            note,
        }
    }

    /// A frame's detected end (px along the line) less the correction, which a block's
    /// face does not take.
    pub fn corrected_end_px(&self, end_s: f64, on_block: bool) -> f64 {
        if on_block {
            end_s
        } else {
            end_s - self.correction_px
        }
    }

    /// Records that `block_frames` of `frames` tracked ended at a block's face.
    pub fn with_blocks(mut self, block_frames: usize, frames: usize) -> FreeEnd {
        self.block_frames = block_frames;
        if block_frames > 0 {
            self.note = format!(
                "{}; in {block_frames} of {frames} frames a block was seen at the line's end (a tip mass or marker): there the free end is its near face, uncorrected (a block wider than the depth's side samples reads as a flat end at its face anyway)",
                self.note
            );
        }
        self
    }
}

/// The end's blur along the line, σ px: the depth profile along the last tangent `t` from
/// the last point `last` (`depth` gives the line's depth at a point across the normal),
/// divided by the line's depth inside it, turned by Φ⁻¹ into a straight line in τ whose
/// slope is −1/σ, fitted where the depth lies between 10 % and 90 % of the inside's
/// around the detected end `end_tau` (px along `t`). None where fewer than four samples
/// fall there or the fit is not a falling edge.
pub fn blur_along(depth: impl Fn(f64) -> f64, reference: f64, end_tau: f64) -> Option<f64> {
    if reference <= 0.0 || !end_tau.is_finite() {
        return None;
    }
    const STEP: f64 = 0.25;
    let inside = |f: f64| (0.1..=0.9).contains(&f);
    let probit = |tau: f64| {
        let f = depth(tau) / reference;
        inside(f).then(|| (tau, normal_quantile(f)))
    };
    // from the end outwards both ways while the depth stays between 10 % and 90 %
    let mut pts: Vec<(f64, f64)> = probit(end_tau).into_iter().collect();
    for dir in [-1.0, 1.0] {
        let mut tau = end_tau;
        for _ in 0..24 {
            tau += dir * STEP;
            match probit(tau) {
                Some(p) => pts.push(p),
                None => break,
            }
        }
    }
    if pts.len() < 4 {
        return None;
    }
    let n = pts.len() as f64;
    let (mt, mz) = pts
        .iter()
        .fold((0.0, 0.0), |a, p| (a.0 + p.0 / n, a.1 + p.1 / n));
    let (stz, stt) = pts.iter().fold((0.0, 0.0), |a, p| {
        (a.0 + (p.0 - mt) * (p.1 - mz), a.1 + (p.0 - mt).powi(2))
    });
    let slope = stz / stt.max(1e-12);
    let sigma = -1.0 / slope;
    (slope < 0.0 && (0.2..=6.0).contains(&sigma)).then_some(sigma)
}

/// Depth across a bar of width `w` blurred by σ at distance `x` from its centre, as a
/// fraction of the bar's full contrast.
fn bar_profile(w: f64, sigma: f64, x: f64) -> f64 {
    let k = 1.0 / (sigma * std::f64::consts::SQRT_2);
    0.5 * (erf((0.5 * w - x) * k) + erf((0.5 * w + x) * k))
}

/// Full width at half depth of a bar of width `w` blurred by σ.
fn bar_fwhm(w: f64, sigma: f64) -> f64 {
    let half = 0.5 * bar_profile(w, sigma, 0.0);
    let (mut lo, mut hi) = (0.0, 0.5 * w + 6.0 * sigma);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if bar_profile(w, sigma, mid) > half {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo + hi
}

/// The width before the blur of a bar whose blurred image is `fwhm` wide at half depth;
/// None where `fwhm` is narrower than the blur's own (2.355 σ: no width is left).
pub fn ink_width(fwhm: f64, sigma: f64) -> Option<f64> {
    let blur_alone = 2.0 * (2.0 * 2f64.ln()).sqrt() * sigma;
    if !(fwhm.is_finite() && sigma > 0.0) || fwhm <= blur_alone {
        return None;
    }
    let (mut lo, mut hi) = (0.0, fwhm.max(1e-3));
    while bar_fwhm(hi, sigma) < fwhm {
        hi *= 2.0;
    }
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if bar_fwhm(mid, sigma) < fwhm {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(0.5 * (lo + hi))
}

/// Where the depth along the centre of a line of width `w` ending in a half-disc of
/// radius w/2, blurred by σ, falls to half of its depth inside the line: px beyond the
/// end of its centreline (where the cap begins). The depth at τ along the centre is
/// ∫ G_σ(y) Φ((x_cap(y) − τ)/σ) dy over the line's width, x_cap(y) = √(r² − y²), by the
/// midpoint rule on 400 strips.
pub fn round_end_offset(w: f64, sigma: f64) -> f64 {
    let r = 0.5 * w;
    const STRIPS: usize = 400;
    let dy = w / STRIPS as f64;
    let depth = |tau: f64, cap: bool| -> f64 {
        (0..STRIPS)
            .map(|i| {
                let y = -r + (i as f64 + 0.5) * dy;
                let g = (-0.5 * (y / sigma).powi(2)).exp();
                let x_end = if cap {
                    (r * r - y * y).max(0.0).sqrt()
                } else {
                    0.0
                };
                g * normal_cdf((x_end - tau) / sigma)
            })
            .sum::<f64>()
    };
    let inside = depth(-10.0 * sigma - w, true);
    let (mut lo, mut hi) = (-3.0 * sigma, r + 3.0 * sigma);
    for _ in 0..50 {
        let mid = 0.5 * (lo + hi);
        if depth(mid, true) > 0.5 * inside {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Where a block carried at the free end (a tip mass, a magnet, a marker) begins among the
/// line's ordered points, from each point's centre level and side level (signed so that
/// the line is low, [`super::centreline`]): the first of a run of points that reaches the
/// last one and whose centre lies further below the line's own side level than 1.4× the
/// line's depth just before it (both the medians over the 6 points ending 2 before). A
/// block is far darker at its centre than a thin line, whether narrower than the side
/// samples' offset (the detector then follows it as a line) or wider (it follows its
/// faces); a crossing line or a dark patch is passed and the line goes on, so only a run
/// that ends the chain counts. Only the outer half of the chain is searched, away from
/// the clamp.
pub fn block_start(centre: &[f64], side: &[f64]) -> Option<EndBlock> {
    let n = centre.len();
    if n < 16 || side.len() != n {
        return None;
    }
    let block_from = |i: usize| {
        let window: Vec<(f64, f64)> = (i - 8..i - 2).map(|j| (centre[j], side[j])).collect();
        let (side_level, line) = line_levels(&window);
        (line > 0.0
            && centre[i..]
                .iter()
                .all(|&c| side_level - c > BLOCK_DEPTH_RATIO * line))
        .then(|| EndBlock {
            start: i,
            block_centre: centre[i..].iter().copied().fold(f64::INFINITY, f64::min),
        })
    };
    let mut found = None;
    for i in (n / 2..n - 1).rev() {
        match block_from(i) {
            Some(b) => found = Some(b),
            None if found.is_some() => break,
            None => {}
        }
    }
    found
}

/// The line's side level and its depth below it over a window of points' (centre, side)
/// levels: their medians.
fn line_levels(window: &[(f64, f64)]) -> (f64, f64) {
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        0.5 * (v[(v.len() - 1) / 2] + v[v.len() / 2])
    };
    (
        median(window.iter().map(|w| w.1).collect()),
        median(window.iter().map(|w| w.1 - w.0).collect()),
    )
}

/// Whether a point's `centre` level lies below the side level of the line over `window`
/// (points' centre and side levels) by more than 1.4× the line's depth there: the quick
/// test of a block at the end before [`block_start`] looks for where it begins.
pub fn darker_than_the_line(centre: f64, window: &[(f64, f64)]) -> bool {
    let (side_level, line) = line_levels(window);
    line > 0.0 && side_level - centre > BLOCK_DEPTH_RATIO * line
}

/// A block found at the end of the line's points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EndBlock {
    /// The first point on the block.
    pub start: usize,
    /// The block's centre level (its extreme over its points: a short block's plateau is
    /// reached only at its middle).
    pub block_centre: f64,
}

/// A block ahead of the line's last point, which the points stopped short of: where the
/// line's centre lies below the line's `side` level by more than 1.4× the line's `depth`
/// for 2 px on end before `end_tau` (where the depth along the line fell to half: a block
/// narrower than the side samples' offset keeps the depth up to its far end). Returns the
/// block's centre level (its extreme up to 8 px on); None where nothing darkens.
pub fn block_ahead(
    levels: impl Fn(f64) -> (f64, f64),
    side: f64,
    depth: f64,
    end_tau: f64,
) -> Option<f64> {
    const STEP: f64 = 0.5;
    if depth <= 0.0 {
        return None;
    }
    let mut run = 0;
    let mut tau = -2.0;
    while tau <= end_tau {
        let centre = levels(tau).0;
        run = if side - centre > BLOCK_DEPTH_RATIO * depth {
            run + 1
        } else {
            0
        };
        if run >= 4 {
            let on = (0..=16).map(|k| levels(tau + k as f64 * STEP).0);
            return Some(on.filter(|c| c.is_finite()).fold(centre, f64::min));
        }
        tau += STEP;
    }
    None
}

/// How much deeper than the line the points on a block read, at the least.
const BLOCK_DEPTH_RATIO: f64 = 1.4;

/// The near face of a block at the free end, px along the last tangent from the line's
/// last point: where the depth below the line's side level (`depth`), rising from the
/// line's `line_depth` to the block's `block_depth`, crosses their midpoint (a blurred step between two levels crosses its
/// midpoint at the step, as a flat end crosses half depth). Searched forward from 2 px
/// behind the last point; None where it does not cross within 12 px.
pub fn block_face(depth: impl Fn(f64) -> f64, line_depth: f64, block_depth: f64) -> Option<f64> {
    let mid = 0.5 * (line_depth + block_depth);
    const STEP: f64 = 0.25;
    let mut prev = (-2.0, depth(-2.0));
    if !prev.1.is_finite() || prev.1 >= mid {
        return None;
    }
    while prev.0 < 12.0 {
        let tau = prev.0 + STEP;
        let d = depth(tau);
        if !d.is_finite() {
            return None;
        }
        if d >= mid {
            return Some(prev.0 + STEP * ((mid - prev.1) / (d - prev.1)).clamp(0.0, 1.0));
        }
        prev = (tau, d);
    }
    None
}

/// The line's depth at `c` across the normal `n` for the end-profile fit (see
/// [`super::centreline`]'s depth): a thin wrapper so the fit sees only a function of τ.
pub fn depth_along<'a>(
    img: &'a Image,
    pol: Polarity,
    last: [f64; 2],
    t: [f64; 2],
) -> impl Fn(f64) -> f64 + 'a {
    let levels = levels_along(img, pol, last, t);
    move |tau: f64| {
        let (centre, side) = levels(tau);
        side - centre
    }
}

/// The line's centre and side levels along the tangent `t` from `last`
/// ([`super::centreline`]'s levels); NaN within 5 px of the image's edge.
pub fn levels_along<'a>(
    img: &'a Image,
    pol: Polarity,
    last: [f64; 2],
    t: [f64; 2],
) -> impl Fn(f64) -> (f64, f64) + 'a {
    let n = [-t[1], t[0]];
    move |tau: f64| {
        let c = [last[0] + tau * t[0], last[1] + tau * t[1]];
        if !img.inside(c[0], c[1], 5.0) {
            return (f64::NAN, f64::NAN);
        }
        super::centreline::levels_at(img, pol, c, n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bars_width_is_recovered_from_its_blurred_width() {
        for (w, s) in [(2.0, 0.7), (1.5, 1.0), (4.0, 0.5)] {
            let got = ink_width(bar_fwhm(w, s), s).unwrap();
            assert!((got - w).abs() < 1e-6, "{w} {s}: {got}");
        }
        // narrower than the blur itself: nothing left
        assert!(ink_width(2.0, 1.0).is_none());
    }

    #[test]
    fn a_round_end_reads_long_by_most_of_its_radius_and_a_blurred_flat_step_is_fitted() {
        // wide bars: the cap's half depth tends to its radius; thin ones fall short of it
        let wide = round_end_offset(8.0, 0.5);
        assert!((wide / 4.0 - 1.0).abs() < 0.03, "{wide}");
        let thin = round_end_offset(2.0, 0.7);
        assert!((0.80..0.90).contains(&thin), "{thin}");
        // the fit of a flat end's profile gives back its σ
        for s in [0.6, 1.0, 1.6] {
            let depth = |tau: f64| 120.0 * normal_cdf((0.3 - tau) / s);
            let got = blur_along(depth, 120.0, 0.3).unwrap();
            assert!((got - s).abs() < 1e-6, "σ {s}: {got}");
        }
        // no edge, no σ
        assert!(blur_along(|_| 120.0, 120.0, 0.0).is_none());
    }

    #[test]
    fn a_block_that_ends_the_line_is_found_and_its_face_is_the_steps_midpoint() {
        // a line 30 below a background of 200 at its centre, slowly shallower (smear grows
        // towards the tip), then 5 points on a block 150 deep whose sides are as dark
        // (wider than the side samples' offset)
        let mut centre: Vec<f64> = (0..60).map(|i| 170.0 + 0.1 * i as f64).collect();
        let mut side = vec![200.0; 60];
        centre.extend([50.0; 5]);
        side.extend([60.0; 5]);
        let b = block_start(&centre, &side).unwrap();
        assert_eq!((b.start, b.block_centre), (60, 50.0));
        // a crossing line deepens two points mid-chain and the line goes on: no block
        let mut crossed = vec![170.0; 60];
        crossed[50] = 110.0;
        crossed[51] = 110.0;
        let side = vec![200.0; 60];
        assert_eq!(block_start(&crossed, &side), None);
        // a plain end: no block
        assert_eq!(block_start(&crossed[..45], &side[..45]), None);
        // the step 30 → 150 blurred by σ 0.8 at τ = 1.3
        let step = |tau: f64| 30.0 + 120.0 * normal_cdf((tau - 1.3) / 0.8);
        let face = block_face(step, 30.0, 150.0).unwrap();
        assert!((face - 1.3).abs() < 1e-3, "{face}");
        // already deeper behind the last point: not a face ahead
        assert!(block_face(|_| 150.0, 30.0, 150.0).is_none());
        // ahead of the last point, the centre darkening from 170 to 50 at τ = 1.3, before
        // the depth along the line fell to half at τ = 6 (the block's far end)
        let levels = |tau: f64| (170.0 - 120.0 * normal_cdf((tau - 1.3) / 0.8), 200.0);
        let centre = block_ahead(levels, 200.0, 30.0, 6.0).unwrap();
        assert!((centre - 50.0).abs() < 0.01, "{centre}");
        // a line that only fades has nothing ahead
        let fading = |tau: f64| (170.0 + 30.0 * normal_cdf(tau / 0.8), 200.0);
        assert!(block_ahead(fading, 200.0, 30.0, 0.0).is_none());
    }
}
