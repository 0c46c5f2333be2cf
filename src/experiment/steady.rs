//! One run's per-frame records → one frequency-response point.
//!
//! 1. The excitation frequency is measured from the base motion by a least-squares sinusoid
//!    fit (frequency, amplitude, phase) and compared with the manifest's.
//! 2. The recording is cut into complete cycles of the base phase θ = 2πft + φ, with
//!    θ = 0 where the base passes its mean position moving towards +w (the model's
//!    z0·sin θ), so measured cycles line up with the model's orbit.
//! 3. The steady state is the longest run of final cycles whose peak tip amplitudes change
//!    from cycle to cycle by less than the tolerance (and drift over the run by less than
//!    twice it); a run with fewer than `min_cycles` steady cycles is flagged, not averaged.
//! 4. Steady cycles are averaged in phase bins locked to the base; the peaks (maxima of |·|
//!    over the averaged cycle) come with the cycle-to-cycle spread of the per-cycle peaks.

use crate::minimise::golden_section_min;
use crate::records::{FrameRecord, FrameStatus, RecordError, ShapeRecord};
use crate::special::wrap_deg;
use serde::Serialize;
use std::f64::consts::PI;

#[derive(Debug, Clone, Copy, Serialize)]
pub struct SteadySettings {
    /// Largest cycle-to-cycle change of the peak amplitudes, relative.
    pub tolerance: f64,
    /// Fewest steady cycles to average.
    pub min_cycles: usize,
    /// Largest relative difference between measured and stated excitation frequency.
    pub frequency_tolerance: f64,
    /// Smallest fraction of a cycle's frames that must be measured (`ok`).
    pub min_cycle_coverage: f64,
}

impl Default for SteadySettings {
    fn default() -> Self {
        SteadySettings {
            tolerance: 0.01,
            min_cycles: 2,
            frequency_tolerance: 0.01,
            min_cycle_coverage: 0.8,
        }
    }
}

#[derive(Debug, Clone, Copy, Serialize)]
pub struct CyclePeaks {
    pub cycle: i64,
    pub w_mm: f64,
    pub u_mm: f64,
    pub rot_deg: f64,
    /// The lag of tip w's fundamental behind the base over this cycle, degrees (a single
    /// sinusoid fitted to its ok frames; NaN where there are too few).
    pub w_lag_deg: f64,
    /// Fraction of the cycle's frames measured `ok`.
    pub coverage: f64,
}

/// One period averaged over the steady cycles, in bins of base phase.
#[derive(Debug, Clone, Serialize)]
pub struct PeriodAverage {
    /// Bin centres, fraction of the period (θ/2π).
    pub phase: Vec<f64>,
    pub tip_w_mm: Vec<f64>,
    pub tip_u_mm: Vec<f64>,
    pub tip_rot_deg: Vec<f64>,
    pub base_mm: Vec<f64>,
    /// Per bin, (w_d, u_d) at each shape station; empty where no shapes were given.
    #[serde(skip)]
    pub shapes: Vec<Vec<[f64; 2]>>,
}

#[derive(Debug, Clone, Serialize)]
pub struct SteadyState {
    pub f_stated_hz: f64,
    pub f_measured_hz: f64,
    pub frequency_mismatch: bool,
    pub base_amplitude_mm: f64,
    /// φ of θ = 2πft + φ at t = 0, rad.
    pub base_phase_rad: f64,
    pub cycles_complete: usize,
    pub cycles_steady: usize,
    pub first_steady_cycle: Option<i64>,
    pub steady: bool,
    /// Why the run is not usable, where it is not.
    pub reason: Option<String>,
    pub cycle_peaks: Vec<CyclePeaks>,
    pub w_peak_mm: f64,
    pub w_spread_mm: f64,
    pub u_peak_mm: f64,
    pub u_spread_mm: f64,
    pub rot_peak_deg: f64,
    pub rot_spread_deg: f64,
    /// How far the fundamental of tip w lags the base displacement, degrees (the model's
    /// `w_lag_deg`), from the series fitted over the steady cycles, and its cycle-to-cycle
    /// spread.
    pub w_lag_deg: f64,
    pub w_lag_spread_deg: f64,
    pub settings: SteadySettings,
    /// The most harmonics any of the three peaks' series took (each chosen by its own data).
    pub harmonics: usize,
    #[serde(skip)]
    pub period: Option<PeriodAverage>,
}

#[derive(Debug, thiserror::Error)]
pub enum SteadyError {
    #[error("only {frames} frames carry a base position; the base motion cannot be measured")]
    NoBase { frames: usize },
    #[error("the recording spans {cycles:.2} base cycles; at least {needed} are needed")]
    TooShort { cycles: f64, needed: usize },
    #[error(transparent)]
    Shapes(#[from] RecordError),
}

/// Each frame's shape, in frame order, as a run's `shapes.csv` is read.
pub type Shapes<'a> = &'a mut dyn Iterator<Item = Result<ShapeRecord, RecordError>>;

/// Least-squares fit b ≈ a·sin ωt + c·cos ωt + d at one ω: (residual, a, c).
fn sine_fit(t: &[f64], b: &[f64], omega: f64) -> (f64, f64, f64) {
    let mut m = [[0.0f64; 3]; 3];
    let mut r = [0.0f64; 3];
    for (&ti, &bi) in t.iter().zip(b) {
        let (s, c) = (omega * ti).sin_cos();
        let v = [s, c, 1.0];
        for i in 0..3 {
            r[i] += v[i] * bi;
            for j in 0..3 {
                m[i][j] += v[i] * v[j];
            }
        }
    }
    let x = solve3(m, r).unwrap_or([0.0; 3]);
    let res: f64 = t
        .iter()
        .zip(b)
        .map(|(&ti, &bi)| {
            let (s, c) = (omega * ti).sin_cos();
            (bi - x[0] * s - x[1] * c - x[2]).powi(2)
        })
        .sum();
    (res, x[0], x[1])
}

fn solve3(mut m: [[f64; 3]; 3], mut r: [f64; 3]) -> Option<[f64; 3]> {
    for k in 0..3 {
        let p = (k..3).max_by(|&a, &b| m[a][k].abs().total_cmp(&m[b][k].abs()))?;
        if m[p][k].abs() < 1e-300 {
            return None;
        }
        m.swap(k, p);
        r.swap(k, p);
        for i in k + 1..3 {
            let f = m[i][k] / m[k][k];
            for j in k..3 {
                m[i][j] -= f * m[k][j];
            }
            r[i] -= f * r[k];
        }
    }
    let mut x = [0.0; 3];
    for k in (0..3).rev() {
        x[k] = (r[k] - (k + 1..3).map(|j| m[k][j] * x[j]).sum::<f64>()) / m[k][k];
    }
    Some(x)
}

/// The base motion's frequency (Hz), amplitude (mm) and phase φ (rad): b = A sin(2πft + φ).
pub fn base_frequency(t: &[f64], b: &[f64], f_guess_hz: f64) -> (f64, f64, f64) {
    let res = |f: f64| sine_fit(t, b, 2.0 * PI * f).0;
    // Coarse scan over ±20 %, then golden-section refinement of the best cell.
    let (lo, hi) = (0.8 * f_guess_hz, 1.2 * f_guess_hz);
    let n = 400;
    let step = (hi - lo) / n as f64;
    let best = (0..=n)
        .map(|i| lo + i as f64 * step)
        .min_by(|a, b| res(*a).total_cmp(&res(*b)))
        .unwrap_or(f_guess_hz);
    let f = golden_section_min(res, best - step, best + step, 60);
    let (_, s, co) = sine_fit(t, b, 2.0 * PI * f);
    // a sin + c cos = A sin(ωt + φ) with A cos φ = a, A sin φ = c.
    (f, s.hypot(co), co.atan2(s))
}

/// The peak of a periodic signal sampled at phases θ: max |y(θ)| of the least-squares
/// series c₀ + Σₕ aₕ cos hθ + bₕ sin hθ, h ≤ H, with H chosen among 1..=`max_harmonics` by
/// the Bayesian information criterion (G. Schwarz, "Estimating the dimension of a model",
/// Ann. Statist. 6 (1978) 461–464).
///
/// A fixed H does not serve both ends: a strongly nonlinear orbit needs many harmonics (the
/// rendered 0.5 g peak, 42 frames a cycle: H = 7 put w_d 0.13 % above the orbit's, which is
/// 34 % of η_d there; H ≥ 14 is within 0.003 %), while noisy samples fitted with many
/// harmonics carry their noise into the peak. The criterion adds a harmonic only where the
/// residual falls by more than its cost, ln n per coefficient.
pub fn harmonic_peak(theta: &[f64], y: &[f64], max_harmonics: usize) -> FittedSeries {
    let sampled_max = || FittedSeries {
        peak: y.iter().fold(0.0f64, |p, v| p.max(v.abs())),
        harmonics: 0,
        lag_deg: f64::NAN,
    };
    let n = theta.len().min(y.len());
    let hmax = max_harmonics.min(n.saturating_sub(1) / 2);
    if hmax == 0 {
        return sampled_max();
    }
    let m = 2 * hmax + 1;
    let basis = |t: f64, out: &mut [f64]| {
        out[0] = 1.0;
        for h in 1..=hmax {
            let (sn, cs) = (h as f64 * t).sin_cos();
            out[2 * h - 1] = cs;
            out[2 * h] = sn;
        }
    };
    // One design matrix at hmax: a series with H harmonics uses its first 2H + 1 columns.
    let mut design = nalgebra::DMatrix::<f64>::zeros(n, m);
    let mut row = vec![0.0; m];
    for (i, &t) in theta.iter().take(n).enumerate() {
        basis(t, &mut row);
        for (j, &b) in row.iter().enumerate() {
            design[(i, j)] = b;
        }
    }
    let y = nalgebra::DVector::from_column_slice(&y[..n]);
    let scale = y.norm_squared().max(f64::MIN_POSITIVE);
    let mut best: Option<(f64, usize, nalgebra::DVector<f64>)> = None;
    for h in 1..=hmax {
        let k = 2 * h + 1;
        let a = design.columns(0, k);
        let Some(c) = (a.transpose() * a)
            .cholesky()
            .map(|ch| ch.solve(&(a.transpose() * &y)))
        else {
            break; // the phases no longer separate this many harmonics
        };
        // A floor on the residual: samples of an exact series fit to rounding, and every
        // H beyond it would otherwise tie at ln 0.
        let rss = (&y - a * &c).norm_squared().max(scale * 1e-24);
        let bic = n as f64 * (rss / n as f64).ln() + k as f64 * (n as f64).ln();
        if best.as_ref().is_none_or(|(b, _, _)| bic < *b) {
            best = Some((bic, h, c));
        }
    }
    let Some((_, h, c)) = best else {
        return sampled_max();
    };
    let peak = (0..4096)
        .map(|i| {
            basis(2.0 * PI * i as f64 / 4096.0, &mut row);
            row.iter()
                .zip(c.iter())
                .map(|(b, c)| b * c)
                .sum::<f64>()
                .abs()
        })
        .fold(0.0f64, f64::max);
    FittedSeries {
        peak,
        harmonics: h,
        // c₁ cos θ + d₁ sin θ = R sin(θ − φ): R cos φ = d₁, R sin φ = −c₁
        lag_deg: (-c[1]).atan2(c[2]).to_degrees(),
    }
}

/// A harmonic series fitted to one periodic signal: its peak max |y(θ)|, its number of
/// harmonics H, and how far its fundamental lags sin θ (degrees, (−180, 180]).
#[derive(Debug, Clone, Copy)]
pub struct FittedSeries {
    pub peak: f64,
    pub harmonics: usize,
    pub lag_deg: f64,
}

/// The peaks of tip w, u and rotation over the steady cycles `cycles` (from, to) of the base
/// phase `theta`, each from a harmonic series fitted to every `ok` frame there, the lag of
/// w's fundamental, and the most harmonics any of the three took. The maximum of noisy
/// samples is biased upwards by about one noise σ; the fitted curve's is not.
fn series_peaks(
    frames: &[FrameRecord],
    theta: &dyn Fn(f64) -> f64,
    cycles: (f64, f64),
    frames_per_cycle: f64,
) -> ([f64; 3], f64, usize) {
    // Up to the per-cycle Nyquist limit (a rate that is a whole multiple of f samples the
    // same phases every cycle) and no more than a third as many coefficients as frames.
    let max_harmonics = (((frames_per_cycle - 1.0) / 2.0).floor().max(1.0) as usize).min(20);
    let steady_frames: Vec<(f64, &FrameRecord)> = frames
        .iter()
        .filter(|r| r.status == FrameStatus::Ok && r.tip_w_mm.is_some())
        .map(|r| (theta(r.t_s), r))
        .filter(|(th, _)| {
            let c = th / (2.0 * PI);
            c >= cycles.0 && c < cycles.1
        })
        .collect();
    let th: Vec<f64> = steady_frames.iter().map(|(t, _)| *t).collect();
    let peak = |g: fn(&FrameRecord) -> Option<f64>| {
        let y: Vec<f64> = steady_frames
            .iter()
            .map(|(_, r)| g(r).unwrap_or(0.0))
            .collect();
        harmonic_peak(
            &th,
            &y,
            max_harmonics.min((y.len() / 3).saturating_sub(1) / 2),
        )
    };
    let (w, u, rot) = (
        peak(|r| r.tip_w_mm),
        peak(|r| r.tip_u_mm),
        peak(|r| r.tip_rot_deg),
    );
    (
        [w.peak, u.peak, rot.peak],
        w.lag_deg,
        w.harmonics.max(u.harmonics).max(rot.harmonics),
    )
}

fn std_dev(v: &[f64]) -> f64 {
    if v.len() < 2 {
        return 0.0;
    }
    let m = v.iter().sum::<f64>() / v.len() as f64;
    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
}

/// The peak tip amplitudes of each complete base cycle k in `cycles` (θ/2π in [k, k+1)),
/// from its ok frames, with the fraction of the cycle's frames that were ok.
fn cycle_peaks(
    frames: &[FrameRecord],
    theta: &dyn Fn(f64) -> f64,
    cycles: std::ops::Range<i64>,
    frames_per_cycle: f64,
) -> Vec<CyclePeaks> {
    let mut peaks = Vec::new();
    for k in cycles {
        let in_cycle: Vec<&FrameRecord> = frames
            .iter()
            .filter(|r| {
                let c = theta(r.t_s) / (2.0 * PI);
                c >= k as f64 && c < (k + 1) as f64
            })
            .collect();
        let ok: Vec<&&FrameRecord> = in_cycle
            .iter()
            .filter(|r| r.status == FrameStatus::Ok && r.tip_w_mm.is_some())
            .collect();
        let max_abs = |g: &dyn Fn(&FrameRecord) -> Option<f64>| {
            ok.iter()
                .filter_map(|r| g(r).map(f64::abs))
                .fold(0.0, f64::max)
        };
        let th: Vec<f64> = ok.iter().map(|r| theta(r.t_s)).collect();
        let w: Vec<f64> = ok.iter().map(|r| r.tip_w_mm.unwrap_or(0.0)).collect();
        // a sin θ + c cos θ + d over the cycle: a = R cos φ, c = −R sin φ
        let w_lag_deg = if ok.len() >= 6 {
            let (_, a, c) = sine_fit(&th, &w, 1.0);
            (-c).atan2(a).to_degrees()
        } else {
            f64::NAN
        };
        peaks.push(CyclePeaks {
            cycle: k,
            w_mm: max_abs(&|r| r.tip_w_mm),
            u_mm: max_abs(&|r| r.tip_u_mm),
            rot_deg: max_abs(&|r| r.tip_rot_deg),
            w_lag_deg,
            coverage: ok.len() as f64 / frames_per_cycle,
        });
    }
    peaks
}

/// The phase-locked average of the ok frames whose base phase θ/2π lies in the steady
/// cycles [k_first, k_last), in bins of about one frame (16 to 256 a period), with the
/// shapes where they are given (read as they come, matched to the frames in order).
fn period_average(
    frames: &[FrameRecord],
    shapes: Option<Shapes>,
    theta: &dyn Fn(f64) -> f64,
    (kfirst, klast): (f64, f64),
    frames_per_cycle: f64,
) -> Result<PeriodAverage, RecordError> {
    let bins = (frames_per_cycle.round() as usize).clamp(16, 256);
    let bin_of = |r: &FrameRecord| {
        let c = theta(r.t_s) / (2.0 * PI);
        let measured = r.tip_w_mm.is_some() && r.tip_u_mm.is_some() && r.tip_rot_deg.is_some();
        (c >= kfirst && c < klast && r.status == FrameStatus::Ok && measured)
            .then(|| (((c - c.floor()) * bins as f64) as usize).min(bins - 1))
    };
    let mut acc = vec![[0.0f64; 4]; bins];
    let mut count = vec![0usize; bins];
    for r in frames {
        let Some(bin) = bin_of(r) else { continue };
        let a = &mut acc[bin];
        a[0] += r.tip_w_mm.unwrap_or(0.0);
        a[1] += r.tip_u_mm.unwrap_or(0.0);
        a[2] += r.tip_rot_deg.unwrap_or(0.0);
        a[3] += r.base_mm.unwrap_or(0.0);
        count[bin] += 1;
    }
    let mut stations = 0;
    let mut shape_acc: Vec<Vec<[f64; 2]>> = Vec::new();
    let mut shape_count = vec![0usize; bins];
    let mut at = 0;
    for s in shapes.into_iter().flatten() {
        let s = s?;
        if shape_acc.is_empty() {
            stations = s.stations.len();
            shape_acc = vec![vec![[0.0f64; 2]; stations]; bins];
        }
        while at < frames.len() && frames[at].frame < s.frame {
            at += 1;
        }
        let Some(r) = frames.get(at).filter(|r| r.frame == s.frame) else {
            continue;
        };
        if let (Some(bin), true) = (bin_of(r), s.stations.len() == stations) {
            for (k, p) in s.stations.iter().enumerate() {
                shape_acc[bin][k][0] += p[0];
                shape_acc[bin][k][1] += p[1];
            }
            shape_count[bin] += 1;
        }
    }
    let mut period = PeriodAverage {
        phase: Vec::new(),
        tip_w_mm: Vec::new(),
        tip_u_mm: Vec::new(),
        tip_rot_deg: Vec::new(),
        base_mm: Vec::new(),
        shapes: Vec::new(),
    };
    for i in 0..bins {
        if count[i] == 0 {
            continue;
        }
        let n = count[i] as f64;
        period.phase.push((i as f64 + 0.5) / bins as f64);
        period.tip_w_mm.push(acc[i][0] / n);
        period.tip_u_mm.push(acc[i][1] / n);
        period.tip_rot_deg.push(acc[i][2] / n);
        period.base_mm.push(acc[i][3] / n);
        if shape_count[i] > 0 {
            let m = shape_count[i] as f64;
            period
                .shapes
                .push(shape_acc[i].iter().map(|p| [p[0] / m, p[1] / m]).collect());
        } else if stations > 0 {
            period.shapes.push(Vec::new());
        }
    }
    Ok(period)
}

/// Analyses one run. `noise_floor_mm` is the extraction's absolute noise on a tip
/// amplitude (it keeps small-amplitude runs from failing the relative tolerance on noise).
pub fn analyse(
    frames: &[FrameRecord],
    shapes: Option<Shapes>,
    f_stated_hz: f64,
    noise_floor_mm: f64,
    settings: &SteadySettings,
) -> Result<SteadyState, SteadyError> {
    let based: Vec<&FrameRecord> = frames.iter().filter(|r| r.base_mm.is_some()).collect();
    if based.len() < 8 {
        return Err(SteadyError::NoBase {
            frames: based.len(),
        });
    }
    let t: Vec<f64> = based.iter().map(|r| r.t_s).collect();
    let b: Vec<f64> = based.iter().map(|r| r.base_mm.unwrap()).collect();
    let span = frames.last().unwrap().t_s - frames[0].t_s;
    let cycles = span * f_stated_hz;
    let needed = settings.min_cycles + 1;
    if cycles < needed as f64 {
        return Err(SteadyError::TooShort { cycles, needed });
    }
    let (f, amp, phi) = base_frequency(&t, &b, f_stated_hz);
    let mismatch = ((f - f_stated_hz) / f_stated_hz).abs() > settings.frequency_tolerance;
    let theta = |t: f64| 2.0 * PI * f * t + phi;
    // Complete cycles k: θ ∈ [2πk, 2π(k+1)) lies inside the recording.
    let (t0, t1) = (frames[0].t_s, frames.last().unwrap().t_s);
    let k0 = (theta(t0) / (2.0 * PI)).ceil() as i64;
    let k1 = (theta(t1) / (2.0 * PI)).floor() as i64; // exclusive
    let frames_per_cycle = if t.len() > 1 {
        (frames.len() as f64 - 1.0) / span / f
    } else {
        1.0
    };
    let peaks = cycle_peaks(frames, &theta, k0..k1, frames_per_cycle);
    let mut st = SteadyState {
        f_stated_hz,
        f_measured_hz: f,
        frequency_mismatch: mismatch,
        base_amplitude_mm: amp,
        base_phase_rad: phi,
        cycles_complete: peaks.len(),
        cycles_steady: 0,
        first_steady_cycle: None,
        steady: false,
        reason: None,
        cycle_peaks: peaks.clone(),
        w_peak_mm: f64::NAN,
        w_spread_mm: f64::NAN,
        u_peak_mm: f64::NAN,
        u_spread_mm: f64::NAN,
        rot_peak_deg: f64::NAN,
        rot_spread_deg: f64::NAN,
        w_lag_deg: f64::NAN,
        w_lag_spread_deg: f64::NAN,
        settings: *settings,
        harmonics: 0,
        period: None,
    };
    // The steady suffix: walk back from the last cycle while cycles are covered and agree.
    let close =
        |a: f64, b: f64, tol: f64| (a - b).abs() <= tol * a.abs().max(b.abs()) + noise_floor_mm;
    let mut start = peaks.len();
    while start > 0 {
        let c = &peaks[start - 1];
        if c.coverage < settings.min_cycle_coverage {
            break;
        }
        if start < peaks.len() {
            let n = &peaks[start];
            if !(close(c.w_mm, n.w_mm, settings.tolerance)
                && close(c.u_mm, n.u_mm, settings.tolerance))
            {
                break;
            }
        }
        // No slow drift across the whole suffix either.
        let (lo, hi) = peaks[start - 1..]
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(lo, hi), p| {
                (lo.min(p.w_mm), hi.max(p.w_mm))
            });
        if !close(lo, hi, 2.0 * settings.tolerance) {
            break;
        }
        start -= 1;
    }
    let steady = &peaks[start..];
    st.cycles_steady = steady.len();
    if mismatch {
        st.reason = Some(format!(
            "the base moves at {f:.4} Hz; the manifest says {f_stated_hz} Hz ({:+.2} %)",
            100.0 * (f - f_stated_hz) / f_stated_hz
        ));
    }
    if steady.len() < settings.min_cycles {
        let changes: Vec<String> = peaks
            .windows(2)
            .map(|w| {
                format!(
                    "{:+.1} %",
                    100.0 * (w[1].w_mm - w[0].w_mm) / w[0].w_mm.max(1e-12)
                )
            })
            .collect();
        let why = format!(
            "not in steady state: {} of {} complete cycles agree within {:.1} % (cycle-to-cycle change of the peak tip w: {})",
            steady.len(),
            peaks.len(),
            100.0 * settings.tolerance,
            changes.join(", ")
        );
        st.reason = Some(match st.reason.take() {
            Some(r) => format!("{r}; {why}"),
            None => why,
        });
        return Ok(st);
    }
    st.steady = true;
    st.first_steady_cycle = Some(steady[0].cycle);
    let kfirst = steady[0].cycle as f64;
    let klast = steady[steady.len() - 1].cycle as f64 + 1.0;
    let period = period_average(frames, shapes, &theta, (kfirst, klast), frames_per_cycle)?;
    let (peaks, w_lag_deg, harmonics) =
        series_peaks(frames, &theta, (kfirst, klast), frames_per_cycle);
    (st.w_peak_mm, st.u_peak_mm, st.rot_peak_deg) = (peaks[0], peaks[1], peaks[2]);
    st.w_lag_deg = w_lag_deg;
    st.harmonics = harmonics;
    let col = |g: fn(&CyclePeaks) -> f64| steady.iter().map(g).collect::<Vec<_>>();
    st.w_spread_mm = std_dev(&col(|p| p.w_mm));
    st.u_spread_mm = std_dev(&col(|p| p.u_mm));
    st.rot_spread_deg = std_dev(&col(|p| p.rot_deg));
    // the lag's spread about the series' own (the cycles' lags never wrap across ±180°
    // from it: each is within a few degrees of it in a steady run)
    let lags: Vec<f64> = steady
        .iter()
        .map(|p| st.w_lag_deg + wrap_deg(p.w_lag_deg - st.w_lag_deg))
        .filter(|v| v.is_finite())
        .collect();
    st.w_lag_spread_deg = std_dev(&lags);
    st.period = Some(period);
    Ok(st)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(i: usize, fps: f64, f: f64, amp: f64, growth: f64) -> FrameRecord {
        let t = i as f64 / fps;
        let th = 2.0 * PI * f * t;
        let env = 1.0 - growth * (-t * 3.0).exp();
        FrameRecord {
            frame: i,
            t_s: t,
            base_mm: Some(2.0 * th.sin()),
            tip_w_mm: Some(amp * env * (th - 1.2).sin()),
            tip_u_mm: Some(-0.1 * amp * env * (th - 1.2).sin().powi(2)),
            tip_rot_deg: Some(30.0 * env * (th - 1.2).sin()),
            length_mm: Some(81.5),
            quality: 1.0,
            status: FrameStatus::Ok,
            flag: None,
        }
    }

    /// A periodic signal as rich in harmonics as a tip bending past horizontal (flattened
    /// crests), 42.3 frames a cycle over three cycles: the old fixed 7 harmonics put its peak
    /// 0.7 % high.
    fn flattened_crests(t: f64) -> f64 {
        (3.0 * (t - 1.0).sin()).tanh() + 0.1 * (2.0 * t).cos()
    }

    #[test]
    fn the_peak_of_a_harmonic_rich_cycle_takes_the_harmonics_its_samples_call_for() {
        let truth = (0..200_000)
            .map(|i| flattened_crests(2.0 * PI * i as f64 / 200_000.0).abs())
            .fold(0.0f64, f64::max);
        let theta: Vec<f64> = (0..126).map(|i| 2.0 * PI * i as f64 / 42.3 + 0.3).collect();
        let clean: Vec<f64> = theta.iter().map(|&t| flattened_crests(t)).collect();
        let fit = harmonic_peak(&theta, &clean, 20);
        let (peak, h) = (fit.peak, fit.harmonics);
        assert!(
            (peak / truth - 1.0).abs() < 1e-4,
            "{peak} against {truth} (H = {h})"
        );
        let peak7 = harmonic_peak(&theta, &clean, 7).peak;
        assert!((peak7 / truth - 1.0).abs() > 3e-3, "7 harmonics: {peak7}");

        // Noise of 0.1 % of the amplitude: fewer harmonics, and the peak still within 0.25 %.
        let mut rng = crate::synth::raster::Rng::new(0x2545_f491);
        let noisy: Vec<f64> = clean.iter().map(|v| v + 1e-3 * rng.normal()).collect();
        let noisy_fit = harmonic_peak(&theta, &noisy, 20);
        let (peak, hn) = (noisy_fit.peak, noisy_fit.harmonics);
        assert!(
            (peak / truth - 1.0).abs() < 2.5e-3,
            "{peak} against {truth}"
        );
        assert!(
            hn < h,
            "noise must not be fitted: {hn} harmonics against {h} without it"
        );
    }

    #[test]
    fn base_frequency_and_phase_are_recovered_from_a_few_cycles() {
        let fps = 500.0;
        let t: Vec<f64> = (0..300).map(|i| i as f64 / fps).collect();
        let b: Vec<f64> = t
            .iter()
            .map(|&t| 3.0 * (2.0 * PI * 9.37 * t + 0.4).sin() + 0.2)
            .collect();
        let (f, a, phi) = base_frequency(&t, &b, 9.0);
        assert!((f - 9.37).abs() < 1e-6, "{f}");
        assert!(
            (a - 3.0).abs() < 1e-6 && (phi - 0.4).abs() < 1e-6,
            "{a} {phi}"
        );
    }

    #[test]
    fn steady_run_is_averaged_and_a_growing_one_is_flagged() {
        let (fps, f) = (800.0, 9.2);
        let frames: Vec<_> = (0..800).map(|i| record(i, fps, f, 40.0, 0.0)).collect();
        let s = analyse(&frames, None, f, 0.01, &SteadySettings::default()).unwrap();
        assert!(s.steady && !s.frequency_mismatch, "{:?}", s.reason);
        assert!((s.w_peak_mm - 40.0).abs() < 0.05, "{}", s.w_peak_mm);
        assert!((s.rot_peak_deg - 30.0).abs() < 0.05);
        assert!(s.w_spread_mm < 0.05);
        // Phase locking: the tip lags the base by 1.2 rad, so w peaks at θ = π/2 + 1.2.
        let p = s.period.unwrap();
        let imax = (0..p.phase.len())
            .max_by(|&a, &b| p.tip_w_mm[a].total_cmp(&p.tip_w_mm[b]))
            .unwrap();
        assert!((p.phase[imax] * 2.0 * PI - (PI / 2.0 + 1.2)).abs() < 0.05);
        // and the series' fundamental says so, each cycle alike
        assert!(
            (s.w_lag_deg - 1.2f64.to_degrees()).abs() < 1e-6,
            "lag {}",
            s.w_lag_deg
        );
        assert!(s.w_lag_spread_deg < 1e-6, "{}", s.w_lag_spread_deg);

        let growing: Vec<_> = (0..800).map(|i| record(i, fps, f, 40.0, 0.9)).collect();
        let s = analyse(&growing, None, f, 0.01, &SteadySettings::default()).unwrap();
        assert!(!s.steady, "a run still settling must be flagged");
        assert!(s.reason.unwrap().contains("not in steady state"));

        let s = analyse(&frames, None, 9.5, 0.01, &SteadySettings::default()).unwrap();
        assert!(s.frequency_mismatch);
        let why = s.reason.unwrap();
        assert!(why.contains("9.2000") && why.contains("9.5"), "{why}");
    }
}
