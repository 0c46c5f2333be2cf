//! Each frame's quality: eight factors in [0, 1], each a ramp between where the method is
//! known to measure well and where it is known not to (thresholds measured on rendered
//! truth, `bench/boundaries.json`). A frame's quality is the lowest factor, and the factor
//! that set it is kept, so a flagged frame says why (`frames.csv`'s `flag` column).
//!
//! Inputs come from tracking (stations found, line strength), the centreline (smoothing
//! residual, detected length, last detected point) and the neighbouring frames (the tip's
//! speed, for its smear over the exposure); nothing here looks at pixels.

use super::Method;
use crate::records::{FrameStatus, QualityFactor};

/// Frames at or above this quality are `ok`; below it `low_quality`.
pub const OK_QUALITY: f64 = 0.5;

/// The factors of one frame's quality, each in [0, 1] (1: nothing wrong).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameQuality {
    pub stations_found: f64,
    pub line_width: f64,
    pub smoothing_residual: f64,
    pub length: f64,
    pub line_snr: f64,
    pub tip_extrapolated: f64,
    pub tip_smear: f64,
    pub rest_axis: f64,
    pub tip_jump: f64,
}

/// What one frame's quality is judged from.
#[derive(Debug, Clone, Copy)]
pub struct QualityInputs {
    pub method: Method,
    /// Fraction of the predicted stations where the line was found.
    pub found_fraction: f64,
    /// RMS distance of the detected points from the smoothed centreline, px.
    pub residual_px: f64,
    /// Detected free-end arc length minus the beam's length, px.
    pub end_minus_length_px: f64,
    /// Median line strength over the noise floor's robust σ.
    pub line_snr: f64,
    /// Arc length from the last detected point to the tip at L, px.
    pub tip_extrapolated_px: f64,
    /// The tip's motion over the exposure, px (None where the shutter is unknown).
    pub tip_smear_px: Option<f64>,
    /// The line's imaged width over the widest bar the detector sees as one line, 2√3·σ
    /// (NaN where the width could not be measured).
    pub width_ratio: f64,
    /// The detector's scale, px.
    pub sigma_px: f64,
    /// How far the beam's tangent at the clamp departs from the rest axis beyond twice
    /// its σ, degrees (0 where there is no clamp to depart from): the same for every
    /// frame of a recording ([`super::axis::root_departure`]).
    pub root_departure_excess_deg: f64,
    /// The rest axis's 1σ as a transverse error at the tip, px (σ in radians × L in px):
    /// an axis that uncertain moves every frame's tip that far, whatever the frame.
    pub axis_tip_sigma_px: f64,
    /// The largest norm of the tip's second difference over the three triples of
    /// consecutive frames this frame is in, px (None where it is in none), and the most
    /// the recording's scatter allows ([`TipJumps::limit_px`]). A jump cannot say which of
    /// its three frames moved, so it marks all three; one spoiled frame is in three
    /// triples, and the two frames either side of it lose `ok` with it.
    pub tip_jump_px: Option<f64>,
    pub tip_jump_limit_px: f64,
}

/// The rest axis's σ at the tip, px, from which no frame is `ok` (a frame `ok` is within
/// 1 px) and extraction warns.
pub const AXIS_TIP_SIGMA_WARN_PX: f64 = 0.75;

/// The tip's second differences over the recording so far, for the largest one a frame
/// may have and stay `ok` ([`TipJumps::limit_px`]).
#[derive(Debug, Default)]
pub struct TipJumps {
    recent: std::collections::VecDeque<f64>,
}

/// Second differences [`TipJumps`] judges by: the last 255, so a limit follows the
/// recording's scatter where it changes (a zoom, a light) and memory does not grow.
const TIP_JUMP_WINDOW: usize = 255;
/// Second differences a limit needs before it judges.
const TIP_JUMPS_TO_JUDGE: usize = 20;

impl TipJumps {
    /// The norm of the tip's second difference (px, the tip from the root in the image)
    /// over three consecutive frames.
    pub fn push(&mut self, second_difference_px: f64) {
        if self.recent.len() == TIP_JUMP_WINDOW {
            self.recent.pop_front();
        }
        self.recent.push_back(second_difference_px);
    }

    /// Whether enough second differences are known for [`TipJumps::limit_px`] to judge.
    pub fn judges(&self) -> bool {
        self.recent.len() >= TIP_JUMPS_TO_JUDGE
    }

    /// 6σ of the recent second differences, and not under half a pixel. The norm of a
    /// second difference with Gaussian scatter σ in each direction is Rayleigh, with
    /// median 1.1774 σ. At 1600 frames/s the true motion's second difference is
    /// hundredths of a pixel and the scatter is the measurement's; at a low frame rate the
    /// motion's own sets the limit high, so no frame is flagged for moving. Infinite until
    /// 20 are known.
    pub fn limit_px(&self) -> f64 {
        if !self.judges() {
            return f64::INFINITY;
        }
        let mut d: Vec<f64> = self.recent.iter().copied().collect();
        let mid = d.len() / 2;
        let (_, median, _) = d.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
        (6.0 * *median / 1.1774).max(0.5)
    }
}

fn ramp_down(v: f64, good_below: f64, span: f64) -> f64 {
    (1.0 - (v - good_below) / span).clamp(0.0, 1.0)
}

fn ramp_up(v: f64, bad_below: f64, span: f64) -> f64 {
    ((v - bad_below) / span).clamp(0.0, 1.0)
}

impl FrameQuality {
    pub fn assess(q: &QualityInputs) -> FrameQuality {
        FrameQuality {
            stations_found: ramp_up(q.found_fraction, 0.85, 0.1),
            // A line wider than the detector sees as one (Steger: a bar of width W is one
            // line for σ ≥ W/(2√3)) is found with a bias that grows with its width:
            // measured, W = 0.75 of the limit keeps 0.024 px, 0.98 of it gives 0.071 px.
            // `auto` widens σ instead. An unmeasured width says nothing either way.
            line_width: if q.method == Method::Canny || q.width_ratio.is_nan() {
                1.0
            } else {
                ramp_down(q.width_ratio, 0.8, 0.2)
            },
            smoothing_residual: ramp_down(q.residual_px, 0.15, 0.35),
            length: ramp_down(q.end_minus_length_px.abs(), 1.5, 2.0),
            // each method's own accuracy degrades at its own noise level: ridge past its
            // 0.05 px below SNR 9, canny past its 0.25 px below SNR 4
            line_snr: match q.method {
                Method::Canny => ramp_up(q.line_snr, 2.5, 2.0),
                _ => ramp_up(q.line_snr, 4.0, 6.0),
            },
            // normally the end trim (3.5 px) plus a station; long where motion blur hid
            // the tip
            tip_extrapolated: ramp_down(q.tip_extrapolated_px, 6.0, 8.0),
            // A smear past about 5.4 σ is wider than the detector sees as one line
            // (Steger's limit for a bar is 2√3 σ ≈ 3.5 σ; the smear's profile is
            // soft-edged): measured, tips smeared 5.9 px at σ = 1.2 px stay within 0.7 px,
            // 6.9 px ones miss by 1.5 px.
            tip_smear: q
                .tip_smear_px
                .map(|m| ramp_down(m / q.sigma_px, 4.6, 1.6))
                .unwrap_or(1.0),
            // Rendered scenes with the right axis depart 0.02–0.40° (the tangent's
            // extrapolation through a tight bend, the block face's blur), at most 0.12°
            // beyond 2σ; an axis 0.5° off puts a point 400 px out 3.5 px off. Not `ok`
            // from axis::ROOT_DEPARTURE_WARN_DEG beyond 2σ, where the note says so.
            // And not `ok` where the axis's own σ puts the tip AXIS_TIP_SIGMA_WARN_PX out.
            rest_axis: ramp_down(
                q.root_departure_excess_deg,
                super::axis::ROOT_DEPARTURE_WARN_DEG - 0.2,
                0.4,
            )
            .min(ramp_down(
                q.axis_tip_sigma_px,
                AXIS_TIP_SIGMA_WARN_PX - 0.25,
                0.5,
            )),
            // Beyond the limit by a quarter, the frame is not `ok`: the measured 640×420
            // H.264 frames whose tip jumped 2.6–7.6 px off were all `ok` before.
            tip_jump: q
                .tip_jump_px
                .map(|j| ramp_down(j / q.tip_jump_limit_px, 1.0, 0.5))
                .unwrap_or(1.0),
        }
    }

    pub fn factors(&self) -> [(QualityFactor, f64); 9] {
        [
            (QualityFactor::StationsFound, self.stations_found),
            (QualityFactor::LineWidth, self.line_width),
            (QualityFactor::SmoothingResidual, self.smoothing_residual),
            (QualityFactor::Length, self.length),
            (QualityFactor::LineSnr, self.line_snr),
            (QualityFactor::TipExtrapolated, self.tip_extrapolated),
            (QualityFactor::TipSmear, self.tip_smear),
            (QualityFactor::RestAxis, self.rest_axis),
            (QualityFactor::TipJump, self.tip_jump),
        ]
    }

    /// The lowest factor, and which it is (the first of equals).
    pub fn limiting(&self) -> (QualityFactor, f64) {
        self.factors()
            .into_iter()
            .fold((QualityFactor::StationsFound, f64::INFINITY), |best, f| {
                if f.1 < best.1 {
                    f
                } else {
                    best
                }
            })
    }

    pub fn value(&self) -> f64 {
        self.limiting().1
    }

    pub fn status(&self) -> FrameStatus {
        if self.value() >= OK_QUALITY {
            FrameStatus::Ok
        } else {
            FrameStatus::LowQuality
        }
    }

    /// The factor that flagged the frame, where it is not `ok`.
    pub fn flag(&self) -> Option<QualityFactor> {
        let (factor, value) = self.limiting();
        (value < OK_QUALITY).then_some(factor)
    }
}

/// Motion smear at each frame's tip, px: the tip's image speed (central difference over
/// the neighbouring frames) times the exposure. A tip smeared over many pixels images as a
/// faint band whose centre the detector finds only roughly, though it is still seen whole;
/// unknown where the footage does not record its shutter.
pub fn tip_smear_px(
    tips: &[Option<[f64; 2]>],
    i: usize,
    fps: f64,
    shutter_s: Option<f64>,
) -> Option<f64> {
    let shutter = shutter_s?;
    let at = |j: usize| tips.get(j).copied().flatten();
    let (a, b, span) = match (i.checked_sub(1).and_then(at), at(i), at(i + 1)) {
        (Some(a), _, Some(b)) => (a, b, 2.0),
        (Some(a), Some(b), None) | (None, Some(a), Some(b)) => (a, b, 1.0),
        _ => return None,
    };
    let per_frame = (b[0] - a[0]).hypot(b[1] - a[1]) / span;
    Some(per_frame * fps * shutter)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn clean() -> QualityInputs {
        QualityInputs {
            method: Method::Ridge,
            found_fraction: 1.0,
            residual_px: 0.05,
            end_minus_length_px: 0.3,
            line_snr: 40.0,
            tip_extrapolated_px: 4.5,
            tip_smear_px: Some(0.5),
            width_ratio: 0.4,
            sigma_px: 1.2,
            root_departure_excess_deg: 0.0,
            axis_tip_sigma_px: 0.0,
            tip_jump_px: Some(0.05),
            tip_jump_limit_px: 0.5,
        }
    }

    #[test]
    fn a_clean_frame_is_ok_and_unflagged() {
        let q = FrameQuality::assess(&clean());
        assert_eq!(q.value(), 1.0);
        assert_eq!(q.status(), FrameStatus::Ok);
        assert_eq!(q.flag(), None);
    }

    /// Rayleigh-distributed second differences (σ 0.2 px in each direction): the limit is
    /// 6σ within 10 %, half a pixel where the scatter is tiny, and none before 20 are known.
    #[test]
    fn the_tip_jump_limit_is_six_sigma_of_the_recent_scatter() {
        let mut jumps = TipJumps::default();
        for i in 0..19 {
            jumps.push(0.1 + i as f64 * 1e-3);
        }
        assert_eq!(jumps.limit_px(), f64::INFINITY);
        // quantiles of a Rayleigh of σ 0.2, σ √(−2 ln(1 − p)), in a scrambled order (the
        // window keeps the last 255)
        for i in 0..1000 {
            let p = ((i * 769) % 1000) as f64 / 1000.0 + 0.0005;
            jumps.push(0.2 * (-2.0 * (1.0 - p).ln()).sqrt());
        }
        let limit = jumps.limit_px();
        assert!((limit - 1.2).abs() < 0.12, "limit {limit} px");
        let mut still = TipJumps::default();
        for _ in 0..100 {
            still.push(0.01);
        }
        assert_eq!(still.limit_px(), 0.5);
    }

    #[test]
    fn an_axis_too_uncertain_for_the_tip_flags_the_frame() {
        let mut q = clean();
        q.axis_tip_sigma_px = 0.4;
        assert_eq!(FrameQuality::assess(&q).flag(), None);
        q.axis_tip_sigma_px = 1.0;
        assert_eq!(
            FrameQuality::assess(&q).flag(),
            Some(QualityFactor::RestAxis)
        );
    }

    #[test]
    fn each_factor_flags_the_frame_it_spoils_and_is_named() {
        type Spoil = fn(&mut QualityInputs);
        let cases: [(QualityFactor, Spoil); 9] = [
            (QualityFactor::StationsFound, |q| q.found_fraction = 0.8),
            (QualityFactor::LineWidth, |q| q.width_ratio = 1.0),
            (QualityFactor::SmoothingResidual, |q| q.residual_px = 0.6),
            (QualityFactor::Length, |q| q.end_minus_length_px = -4.0),
            (QualityFactor::LineSnr, |q| q.line_snr = 5.0),
            (QualityFactor::TipExtrapolated, |q| {
                q.tip_extrapolated_px = 14.0
            }),
            (QualityFactor::TipSmear, |q| q.tip_smear_px = Some(7.0)),
            (QualityFactor::RestAxis, |q| {
                q.root_departure_excess_deg = 0.8
            }),
            (QualityFactor::TipJump, |q| q.tip_jump_px = Some(0.8)),
        ];
        for (factor, spoil) in cases {
            let mut inputs = clean();
            spoil(&mut inputs);
            let q = FrameQuality::assess(&inputs);
            assert_eq!(q.status(), FrameStatus::LowQuality, "{factor:?}: {q:?}");
            assert_eq!(q.flag(), Some(factor), "{q:?}");
            // every other factor is untouched
            let others = q
                .factors()
                .iter()
                .filter(|f| f.0 != factor && f.1 < 1.0)
                .count();
            assert_eq!(others, 0, "{factor:?}: {q:?}");
        }
    }

    #[test]
    fn canny_is_judged_at_its_own_noise_level_and_not_by_the_ridge_width_limit() {
        let mut inputs = clean();
        inputs.method = Method::Canny;
        inputs.line_snr = 5.0;
        inputs.width_ratio = 1.5;
        assert_eq!(FrameQuality::assess(&inputs).flag(), None);
        inputs.line_snr = 3.0;
        assert_eq!(
            FrameQuality::assess(&inputs).flag(),
            Some(QualityFactor::LineSnr)
        );
    }

    #[test]
    fn the_tip_smear_is_the_speed_over_the_neighbours_times_the_exposure() {
        // 1 px a frame at 1600 frames/s under 1/8000 s: 0.2 px
        let tips: Vec<Option<[f64; 2]>> = (0..5).map(|i| Some([i as f64, 0.0])).collect();
        let m = tip_smear_px(&tips, 2, 1600.0, Some(1.0 / 8000.0)).unwrap();
        assert!((m - 0.2).abs() < 1e-12, "{m}");
        // at the ends a one-sided difference; with no shutter, unknown
        assert!((tip_smear_px(&tips, 0, 1600.0, Some(1.0 / 8000.0)).unwrap() - 0.2).abs() < 1e-12);
        assert_eq!(tip_smear_px(&tips, 2, 1600.0, None), None);
        let lonely = [None, Some([0.0, 0.0]), None];
        assert_eq!(tip_smear_px(&lonely, 1, 1600.0, Some(1e-4)), None);
    }
}
