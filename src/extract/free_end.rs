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
//! Flow: [`blur_along`] per frame while tracking → [`FreeEnd::assess`] once the frames are
//! tracked → its `correction_px` is taken off every detected end (the scale from the
//! length, each frame's length check) and the summary reports it.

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
    /// Taken off every detected end, px.
    pub correction_px: f64,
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
        let mut by_speed = blurs.to_vec();
        by_speed.sort_by(|a, b| a.1.total_cmp(&b.1));
        let n = (by_speed.len() / 4).max(8).min(by_speed.len());
        let mut slow: Vec<f64> = by_speed[..n].iter().map(|b| b.0).collect();
        slow.sort_by(f64::total_cmp);
        let blur_px = (!slow.is_empty()).then(|| slow[slow.len() / 2]);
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
            frames_fitted: n.min(blurs.len()),
            line_width_px,
            ink_width_px,
            round_end_offset_px,
            correction_px,
            note,
        }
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

/// The line's depth at `c` across the normal `n` for the end-profile fit (see
/// [`super::centreline`]'s depth): a thin wrapper so the fit sees only a function of τ.
pub fn depth_along<'a>(
    img: &'a Image,
    pol: Polarity,
    last: [f64; 2],
    t: [f64; 2],
) -> impl Fn(f64) -> f64 + 'a {
    let n = [-t[1], t[0]];
    move |tau: f64| {
        let c = [last[0] + tau * t[0], last[1] + tau * t[1]];
        if !img.inside(c[0], c[1], 5.0) {
            return f64::NAN;
        }
        super::centreline::depth_at(img, pol, c, n)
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
}
