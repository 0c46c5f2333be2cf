//! How much of the beam the free end's shape is fitted to: the last 20 % (decision 0020)
//! or, where the recording shows that the longer span costs less than it saves, the last
//! 30 % (decision 0021).
//!
//! The longer span averages more points, so its tip and 5 % line are less noisy, but the
//! free end's shape (`a + b t + c₄t⁴ + c₅t⁵`) holds less well over it: a shape that
//! reaches further along the beam (a higher mode, a load at the end) biases it. Which
//! costs more depends on the footage. On compressed video the points scatter by tenths
//! of a pixel and the 20 % fit's rotation is off by 0.46° RMS (H.264 at 640²), on clean
//! 1024² footage by 0.03°.
//!
//! Each frame gives d, the 30 % fit less the 20 % fit, for the tip rotation (degrees) and
//! the tip's w (px). Where the shape holds over 30 %, d is noise, and its variance is
//! what the longer span saves (for nested least squares, var(d) = var(20 %) − var(30 %),
//! as in Hausman's test, Econometrica 46, 1978). Where it does not, d carries the longer
//! span's bias, which follows the beam's shape and so varies smoothly from frame to
//! frame. The two are told apart in time: a 5-frame moving average of d keeps the bias
//! and a fifth of white noise. The longer span is taken where, for both quantities, the
//! noise it removes exceeds the square of the bias it brings.
//!
//! The split needs the motion sampled finely: the moving average must not blur the
//! shape's own change. The tip's w must change by under 1 % of its RMS within 5 frames
//! (a period of about 90 frames or more); otherwise the 20 % span stays. So does a
//! recording too short to judge, and one whose end carries a shear (its fit has a c₃t³
//! term, and the shear test already chose the more cautious shape).
//!
//! Flow: [`super::tip::LabFrame::tail_probe`] per frame in the first pass over the track
//! → [`SpanProbes::push`] in frame order (constant memory) → [`SpanTest::decide`] → the
//! chosen share in the `LabFrame` that measures every frame.

use std::collections::VecDeque;

/// The share of the length the free end's shape is fitted to by default (decision 0020).
pub const SHORT_SHARE: f64 = 0.2;
/// The longer share, taken where the recording shows it costs less (decision 0021).
pub const LONG_SHARE: f64 = 0.3;

/// Frames averaged to keep the bias of d: white noise keeps 1/`WINDOW` of its variance.
const WINDOW: usize = 5;
/// Window centres needed before the test is made.
const MIN_CENTRES: usize = 40;
/// The tip's w may change within a window by at most this share of its RMS.
const SMOOTH_MOTION: f64 = 0.01;

/// The running sums of one quantity over the windows of consecutive frames.
#[derive(Debug, Clone, Copy, Default)]
struct Sums {
    /// Σ d² at the windows' centres.
    d2: f64,
    /// Σ (the window's mean of d)².
    mean2: f64,
}

/// Per-frame differences of the 30 % fit less the 20 % fit, in frame order; what the test
/// needs of them, in constant memory.
#[derive(Debug, Clone, Default)]
pub struct SpanProbes {
    /// The last frames: (frame, [d rotation °, d w px], tip w px).
    window: VecDeque<(usize, [f64; 2], f64)>,
    sums: [Sums; 2],
    /// Σ w² and Σ (w − its window's mean)² at the centres.
    w2: f64,
    w_rough2: f64,
    centres: usize,
}

impl SpanProbes {
    /// One frame's differences (rotation °, w px) and its tip's w (px). A frame that does
    /// not follow the last one starts a new window.
    pub fn push(&mut self, frame: usize, d: [f64; 2], tip_w_px: f64) {
        if !(d.iter().all(|v| v.is_finite()) && tip_w_px.is_finite()) {
            self.window.clear();
            return;
        }
        if self.window.back().is_some_and(|&(f, _, _)| f + 1 != frame) {
            self.window.clear();
        }
        self.window.push_back((frame, d, tip_w_px));
        if self.window.len() > WINDOW {
            self.window.pop_front();
        }
        if self.window.len() < WINDOW {
            return;
        }
        let (_, centre, w_centre) = self.window[WINDOW / 2];
        let n = WINDOW as f64;
        for (q, sums) in self.sums.iter_mut().enumerate() {
            let mean = self.window.iter().map(|(_, d, _)| d[q]).sum::<f64>() / n;
            sums.d2 += centre[q] * centre[q];
            sums.mean2 += mean * mean;
        }
        let w_mean = self.window.iter().map(|(_, _, w)| w).sum::<f64>() / n;
        self.w2 += w_centre * w_centre;
        self.w_rough2 += (w_centre - w_mean).powi(2);
        self.centres += 1;
    }
}

/// What the recording showed of the two spans, and the share chosen.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct SpanTest {
    /// Frames at the centre of a full window.
    pub frames: usize,
    /// The noise the longer span removes, RMS: rotation °, w px.
    pub noise_removed_rms: Option<[f64; 2]>,
    /// The bias the longer span brings, RMS: rotation °, w px.
    pub bias_rms: Option<[f64; 2]>,
    /// The share of the length the free end's shape is fitted to.
    pub share: f64,
    /// Why this share.
    pub note: &'static str,
}

impl SpanTest {
    /// The 20 % span, for `note`'s reason.
    fn short(frames: usize, note: &'static str) -> SpanTest {
        SpanTest {
            frames,
            noise_removed_rms: None,
            bias_rms: None,
            share: SHORT_SHARE,
            note,
        }
    }

    /// The test over the frames pushed; `sheared`: the end carries a shear.
    pub fn decide(p: &SpanProbes, sheared: bool) -> SpanTest {
        if sheared {
            return SpanTest::short(p.centres, "the end carries a shear: the 20 % span");
        }
        if p.centres < MIN_CENTRES {
            return SpanTest::short(p.centres, "too few consecutive frames to judge: 20 %");
        }
        if p.w_rough2 > SMOOTH_MOTION * SMOOTH_MOTION * p.w2 {
            return SpanTest::short(
                p.centres,
                "the motion is too fast for the frame rate to tell noise from bias: 20 %",
            );
        }
        let n = p.centres as f64;
        let k = WINDOW as f64;
        let mut noise = [0.0; 2];
        let mut bias = [0.0; 2];
        for q in 0..2 {
            let (m2, s2) = (p.sums[q].d2 / n, p.sums[q].mean2 / n);
            // m2 = bias² + noise², s2 = bias² + noise²/k
            let noise2 = ((m2 - s2) * k / (k - 1.0)).max(0.0);
            noise[q] = noise2.sqrt();
            bias[q] = (s2 - noise2 / k).max(0.0).sqrt();
        }
        let longer = (0..2).all(|q| noise[q] > bias[q]);
        SpanTest {
            frames: p.centres,
            noise_removed_rms: Some(noise),
            bias_rms: Some(bias),
            share: if longer { LONG_SHARE } else { SHORT_SHARE },
            note: if longer {
                "the 30 % span removes more noise than the bias it brings"
            } else {
                "the 30 % span brings more bias than the noise it removes: 20 %"
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::raster::Rng;

    /// A slow tip motion (period 200 frames) and d = bias + white noise.
    fn probes(bias: [f64; 2], noise: [f64; 2], frames: usize) -> SpanProbes {
        let mut rng = Rng::new(7);
        let mut p = SpanProbes::default();
        for f in 0..frames {
            let phase = std::f64::consts::TAU * f as f64 / 200.0;
            let w = 100.0 * phase.sin();
            let d = [0, 1].map(|q| bias[q] * phase.sin() + noise[q] * rng.normal());
            p.push(f, d, w);
        }
        p
    }

    #[test]
    fn noise_and_bias_are_told_apart_and_the_cheaper_span_is_chosen() {
        // bias RMS is amplitude/√2
        let p = probes([0.0, 0.0], [0.3, 0.1], 2000);
        let t = SpanTest::decide(&p, false);
        let [nr, nw] = t.noise_removed_rms.unwrap();
        assert!((nr - 0.3).abs() < 0.02 && (nw - 0.1).abs() < 0.007, "{t:?}");
        assert!(t.bias_rms.unwrap()[0] < 0.05, "{t:?}");
        assert_eq!(t.share, LONG_SHARE);

        let p = probes([0.5, 0.0], [0.1, 0.1], 2000);
        let t = SpanTest::decide(&p, false);
        let br = t.bias_rms.unwrap()[0];
        assert!((br - 0.5 / 2f64.sqrt()).abs() < 0.02, "{t:?}");
        assert_eq!(t.share, SHORT_SHARE, "{t:?}");
        // the shape's bias in w alone keeps the short span too
        let p = probes([0.0, 0.3], [0.2, 0.05], 2000);
        assert_eq!(SpanTest::decide(&p, false).share, SHORT_SHARE);
    }

    #[test]
    fn fast_motion_a_shear_or_a_short_recording_keeps_the_20_percent_span() {
        let mut p = SpanProbes::default();
        let mut rng = Rng::new(3);
        for f in 0..2000 {
            // 32 frames a period: the window blurs the shape's own change
            let w = 100.0 * (std::f64::consts::TAU * f as f64 / 32.0).sin();
            p.push(f, [0.3 * rng.normal(), 0.1 * rng.normal()], w);
        }
        assert_eq!(SpanTest::decide(&p, false).share, SHORT_SHARE);
        let p = probes([0.0, 0.0], [0.3, 0.1], 2000);
        assert_eq!(SpanTest::decide(&p, true).share, SHORT_SHARE);
        let p = probes([0.0, 0.0], [0.3, 0.1], 30);
        assert_eq!(SpanTest::decide(&p, false).share, SHORT_SHARE);
    }

    #[test]
    fn a_gap_in_the_frames_starts_a_new_window() {
        let mut p = SpanProbes::default();
        for f in (0..4).chain(10..14) {
            p.push(f, [1.0, 1.0], 1.0);
        }
        assert_eq!(p.centres, 0);
        p.push(14, [1.0, 1.0], 1.0);
        assert_eq!(p.centres, 1);
    }
}
