//! From a tracked centreline in image pixels to the lab-frame quantities of docs/design.md: the
//! shape at 51 stations relative to the moving clamp, the tip's transverse and
//! longitudinal displacement at arc length L, and the tip rotation.
//!
//! The root is each frame's first centreline point, moved across the axis by the offset
//! the clamp condition implies (the median over frames of `Curve::root_offset`). The tip
//! rotation is the direction of a straight line fitted to the last 5 % of the length, as
//! in the reference paper, measured from the rest axis towards +w and unwrapped along the
//! beam ([`tangent_turn`]). Both the tip and that line
//! come from the free end's shape fitted to the last 20 % (`Curve::free_end_fit`,
//! docs/decisions/0020), or 30 % where the recording allows it ([`super::tail_span`],
//! decision 0021); where it cannot be fitted (a block at the end, a tail not
//! detected), the line is fitted to the last 5 %'s points and the tip is the point at arc
//! length L on it (`Curve::on_tail_line`, docs/decisions/0019).

use super::centreline::{Curve, EndLoad, TailMoments};
use super::clamp::ClampGeometry;
use crate::records::SHAPE_STATIONS;
use std::f64::consts::TAU;

/// The share of the length at the free end that the tip rotation's line is fitted to (the
/// paper's 5 %).
const TIP_FIT_SHARE: f64 = 0.05;
// The share of the length the free end's shape is fitted to (`Curve::free_end_fit`), from
// which the tip and the 5 % line follow, is 20 % (decision 0020: on the 1024² scenes of
// `bench/axis.json` at 0.5 g the tip rotation's error was 0.15–0.17° RMS from the 5 %'s
// points alone, 0.057° from 20 %), or 30 % where the recording shows that the longer span
// costs less than it saves (`super::tail_span`, decision 0021).
use super::tail_span::{LONG_SHARE, SHORT_SHARE};

/// Frames a recording needs before its end is judged to carry a shear ([`EndShearTest`]).
const SHEAR_TEST_MIN_FRAMES: usize = 20;

/// Whether a recording's free end carries a shear, and so which shape the tip's fit takes
/// (decision 0020).
///
/// A bare beam's end has no shear: its tail is fitted as a + b t + c₄t⁴ + c₅t⁵, the
/// efficient estimate. A small tip mass or marker that no block was found for, or a bend
/// imposed from outside, leaves a c₃t³ term that this shape has no place for; the 5 % line
/// is then off by up to 0.07 % of the tip's angle. Fitted with the term, the line is
/// unbiased either way, but noisier.
///
/// The test compares the two, as Hausman's specification test does (J. A. Hausman,
/// "Specification tests in econometrics", Econometrica 46, 1251–1271, 1978). On every frame
/// whose tail reaches the last 5 %, d is the sheared fit's 5 % line less the free one's.
/// Without a shear, d is noise whose variance is what the sheared fit costs in variance
/// (for nested least squares, var(d) = var(sheared) − var(free)). A shear's bias follows the
/// load, which follows the tip's deflection, so d = k w + noise. The sheared shape is
/// taken where the bias it removes, k² mean(w²), exceeds the variance it adds, the
/// variance of d about k w: the smaller expected error. The noise is so taken from the
/// frames themselves, whatever its correlation along the line.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct EndShearTest {
    /// Frames whose tail was tested.
    pub frames: usize,
    /// RMS over those frames of the free shape's bias, the part of d that follows the
    /// tip's deflection, degrees.
    pub free_bias_rms_deg: Option<f64>,
    /// The noise the sheared shape adds to a frame's tip rotation, RMS, degrees.
    pub sheared_noise_rms_deg: Option<f64>,
    /// What the tip's fit then assumed.
    pub end_load: EndLoad,
}

impl EndShearTest {
    /// The test over frames' (tip w px, d degrees) pairs ([`LabFrame::tail_probe`]).
    pub fn decide(pairs: &[(f64, f64)]) -> EndShearTest {
        let pairs: Vec<(f64, f64)> = pairs
            .iter()
            .copied()
            .filter(|(w, d)| w.is_finite() && d.is_finite())
            .collect();
        let n = pairs.len();
        let sww: f64 = pairs.iter().map(|(w, _)| w * w).sum();
        let mut test = EndShearTest {
            frames: n,
            free_bias_rms_deg: None,
            sheared_noise_rms_deg: None,
            end_load: EndLoad::Free,
        };
        if n < SHEAR_TEST_MIN_FRAMES || sww <= 0.0 {
            return test;
        }
        let k = pairs.iter().map(|(w, d)| w * d).sum::<f64>() / sww;
        let residual2 =
            pairs.iter().map(|(w, d)| (d - k * w).powi(2)).sum::<f64>() / (n - 1) as f64;
        let bias2 = k * k * sww / n as f64;
        test.free_bias_rms_deg = Some(bias2.sqrt());
        test.sheared_noise_rms_deg = Some(residual2.sqrt());
        if bias2 > residual2 {
            test.end_load = EndLoad::Sheared;
        }
        test
    }
}

/// One frame's tail as the end's two tests take it ([`LabFrame::tail_probe`]).
#[derive(Debug, Clone, Copy)]
pub struct TailProbe {
    /// The tip's w by the free shape over 20 %, px from the curve's first point.
    pub tip_w_px: f64,
    /// The sheared shape's 5 % line less the free one's, degrees, for [`EndShearTest`].
    pub sheared_less_free_deg: Option<f64>,
    /// The free shape over 30 % less over 20 %: the 5 % line (degrees) and the tip's w
    /// (px), for [`super::tail_span::SpanTest`].
    pub longer_less_shorter: Option<[f64; 2]>,
}

/// One frame's shape and tip, in the clamp's frame.
#[derive(Debug, Clone)]
pub struct TipMeasurement {
    /// The root in image pixels (after the clamp-condition offset).
    pub root_px: [f64; 2],
    /// (w, u) / L at the 51 stations, root first.
    pub stations: Vec<[f64; 2]>,
    /// Tip rotation from the rest axis towards +w, radians, unwrapped along the beam.
    pub tip_rotation_rad: f64,
}

/// The frame a shape is measured in: the rest axis and +w directions in the image, the
/// beam's length in pixels and the root's transverse correction.
#[derive(Debug, Clone, Copy)]
pub struct LabFrame {
    pub axis: [f64; 2],
    pub w_dir: [f64; 2],
    pub length_px: f64,
    /// Transverse offset of the root that the clamp condition implies, px along `w_dir`.
    pub root_offset_px: f64,
    /// What the free end carries, which sets the tail's shape ([`EndShearTest`]).
    pub end_load: EndLoad,
    /// The share of the length the free end's shape is fitted to
    /// ([`super::tail_span::SpanTest`]).
    pub free_end_share: f64,
}

impl LabFrame {
    pub fn new(clamp: &ClampGeometry, length_px: f64, root_offset_px: f64) -> LabFrame {
        LabFrame {
            axis: clamp.axis,
            w_dir: clamp.w_dir,
            length_px,
            root_offset_px,
            end_load: EndLoad::Free,
            free_end_share: SHORT_SHARE,
        }
    }

    /// The free end's shape over the last `share` of the length, where the detected points
    /// reach into the last 5 % and the end carries no block (a tip mass's face has a
    /// moment and a shear of its own).
    fn tail_moments(&self, c: &Curve, share: f64) -> Option<TailMoments> {
        let l_px = self.length_px;
        let reaches_the_tail =
            c.s.last()
                .is_some_and(|&s| s >= (1.0 - TIP_FIT_SHARE) * l_px);
        (reaches_the_tail && !c.end_on_block)
            .then(|| c.tail_moments((1.0 - share) * l_px, l_px))
            .flatten()
    }

    /// What the first pass over the track takes of one frame's tail, for the end's two
    /// tests: the free shape over 20 % is fitted once and compared with the sheared shape
    /// ([`EndShearTest`]) and with the free shape over 30 % ([`super::tail_span::SpanTest`]).
    pub fn tail_probe(&self, curve: &Curve) -> Option<TailProbe> {
        let moments = self.tail_moments(curve, SHORT_SHARE)?;
        let free = moments.fit(EndLoad::Free)?;
        let span = TIP_FIT_SHARE * self.length_px;
        let line = free.direction_over(span);
        let root = curve.points[0];
        let w_of =
            |p: [f64; 2]| (p[0] - root[0]) * self.w_dir[0] + (p[1] - root[1]) * self.w_dir[1];
        let tip_w_px = w_of(free.end());
        let sheared_less_free_deg = moments
            .fit(EndLoad::Sheared)
            .map(|sheared| signed_angle(line, sheared.direction_over(span)).to_degrees());
        let longer_less_shorter = self
            .tail_moments(curve, LONG_SHARE)
            .and_then(|m| m.fit(EndLoad::Free))
            .map(|long| {
                [
                    signed_angle(line, long.direction_over(span)).to_degrees(),
                    w_of(long.end()) - tip_w_px,
                ]
            });
        Some(TailProbe {
            tip_w_px,
            sheared_less_free_deg,
            longer_less_shorter,
        })
    }

    /// The shape and tip of one frame's centreline.
    pub fn measure(&self, curve: &Curve) -> TipMeasurement {
        let l_px = self.length_px;
        let root = [
            curve.points[0][0] + self.root_offset_px * self.w_dir[0],
            curve.points[0][1] + self.root_offset_px * self.w_dir[1],
        ];
        let mut c = curve.clone();
        c.points[0] = root;
        let lab = |p: [f64; 2]| {
            let d = [p[0] - root[0], p[1] - root[1]];
            (
                d[0] * self.axis[0] + d[1] * self.axis[1],
                d[0] * self.w_dir[0] + d[1] * self.w_dir[1],
            )
        };
        let tail_from = (1.0 - TIP_FIT_SHARE) * l_px;
        let free_end = self
            .tail_moments(&c, self.free_end_share)
            .and_then(|m| m.fit(self.end_load));
        let stations: Vec<[f64; 2]> = (0..SHAPE_STATIONS)
            .map(|k| {
                let s = k as f64 / (SHAPE_STATIONS - 1) as f64 * l_px;
                let p = match (k == SHAPE_STATIONS - 1, free_end) {
                    (true, Some(f)) => f.end(),
                    (true, None) => c.on_tail_line(tail_from, l_px).unwrap_or_else(|| c.at(s)),
                    (false, _) => c.at(s),
                };
                let (x, w) = lab(p);
                [w / l_px, (x - s) / l_px]
            })
            .collect();
        let dir = match free_end {
            Some(f) => f.direction_over(TIP_FIT_SHARE * l_px),
            None => c.direction_between(tail_from, l_px),
        };
        let fitted = (dir[0] * self.w_dir[0] + dir[1] * self.w_dir[1])
            .atan2(dir[0] * self.axis[0] + dir[1] * self.axis[1]);
        // The turn is counted along the beam, not in time: the tangent is 0 at the clamp
        // and turns by far less than half a turn between stations, so following it
        // station by station gives the tip's rotation past ±180° in every frame, also in
        // a recording that starts curled.
        let along = tangent_turn(&stations);
        TipMeasurement {
            root_px: root,
            tip_rotation_rad: fitted + TAU * ((along - fitted) / TAU).round(),
            stations,
        }
    }
}

/// The angle that turns direction `a` onto `b`, radians, in (−π, π].
fn signed_angle(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] * b[1] - a[1] * b[0]).atan2(a[0] * b[0] + a[1] * b[1])
}

/// The root's transverse correction: the median over frames of the offset each curve's
/// clamp condition implies ([`Curve::root_offset`]; 0 where fewer than three frames give
/// one).
pub fn root_offset_px(mut offsets: Vec<f64>) -> f64 {
    if offsets.len() >= 3 {
        super::median(&mut offsets)
    } else {
        0.0
    }
}

/// The tangent's angle at the last station from the rest axis towards +w, radians,
/// followed continuously from the clamp; stations as in the shapes file ([w, u] / L).
pub fn tangent_turn(stations: &[[f64; 2]]) -> f64 {
    let n = stations.len();
    let mut angle = 0.0;
    for k in 1..n {
        let s = |j: usize| j as f64 / (n - 1) as f64;
        let (a, b) = (stations[k - 1], stations[k]);
        // x = s + u along the axis, w across it
        let dx = (s(k) + b[1]) - (s(k - 1) + a[1]);
        let dw = b[0] - a[0];
        if dx == 0.0 && dw == 0.0 {
            continue;
        }
        let seg = dw.atan2(dx);
        angle = seg + TAU * ((angle - seg) / TAU).round();
    }
    angle
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Stations ([w, u] / L) of a free-end bend ψ(ς) = Θ(2ς − ς²), by quadrature.
    fn bend(theta: f64) -> Vec<[f64; 2]> {
        let n = SHAPE_STATIONS;
        let mut out = vec![[0.0, 0.0]];
        let (mut x, mut w) = (0.0, 0.0);
        let sub = 200;
        for k in 1..n {
            for j in 0..sub {
                let s = ((k - 1) as f64 + (j as f64 + 0.5) / sub as f64) / (n - 1) as f64;
                let psi = theta * (2.0 * s - s * s);
                x += psi.cos() / ((n - 1) * sub) as f64;
                w += psi.sin() / ((n - 1) * sub) as f64;
            }
            let s = k as f64 / (n - 1) as f64;
            out.push([w, x - s]);
        }
        out
    }

    #[test]
    fn the_tip_rotation_is_followed_along_the_beam_past_half_a_turn() {
        for deg in [-250.0, -120.0, 0.0, 45.0, 150.0, 179.0, 181.0, 200.0, 300.0] {
            let theta = f64::to_radians(deg);
            let got = tangent_turn(&bend(theta)).to_degrees();
            // the last chord points along the mean tangent of the last station interval,
            // Θ(1 − h²/3) for ψ = Θ(2ς − ς²); a wrong turn count is off by 360°
            let h = 1.0 / (SHAPE_STATIONS - 1) as f64;
            let last_chord = deg * (1.0 - h * h / 3.0);
            assert!(
                (got - last_chord).abs() < 0.01,
                "{deg}: {got} vs {last_chord}"
            );
        }
    }

    /// Pairs (w, d) as a recording gives them: w a sine of 80 px amplitude, d noise of
    /// 0.05° plus k w.
    fn probes(k_deg_per_px: f64) -> Vec<(f64, f64)> {
        let mut rng = crate::synth::raster::Rng::new(3);
        (0..400)
            .map(|i| {
                let w = 80.0 * (i as f64 * 0.15).sin();
                (w, k_deg_per_px * w + 0.05 * rng.normal())
            })
            .collect()
    }

    #[test]
    fn the_sheared_shape_is_taken_only_where_its_bias_outweighs_its_noise() {
        // no shear: the free shape, and the noise the sheared one would add is read back
        let free = EndShearTest::decide(&probes(0.0));
        assert_eq!(free.end_load, EndLoad::Free, "{free:?}");
        let noise = free.sheared_noise_rms_deg.unwrap();
        assert!((noise - 0.05).abs() < 0.006, "{free:?}");
        assert!(free.free_bias_rms_deg.unwrap() < 0.01, "{free:?}");
        // a bias of 0.0566° RMS (80 px / √2 × 0.001°/px) against 0.05° of noise: sheared
        let sheared = EndShearTest::decide(&probes(0.001));
        assert_eq!(sheared.end_load, EndLoad::Sheared, "{sheared:?}");
        assert!((sheared.free_bias_rms_deg.unwrap() - 0.0566).abs() < 0.005);
        // a real but smaller bias (0.028°) is cheaper kept than fitted
        let small = EndShearTest::decide(&probes(0.0005));
        assert_eq!(small.end_load, EndLoad::Free, "{small:?}");
        // too few frames to judge
        let few = EndShearTest::decide(&probes(0.01)[..SHEAR_TEST_MIN_FRAMES - 1]);
        assert_eq!(few.end_load, EndLoad::Free);
        assert_eq!(few.free_bias_rms_deg, None);
    }
}
