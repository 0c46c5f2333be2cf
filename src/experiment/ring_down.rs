//! The first natural frequency and damping measured from a ring-down: the beam released (or
//! the shaker stopped) and left to vibrate freely while the camera records.
//!
//! The tip's transverse displacement is fitted, window by window (a few cycles each), with
//! a damped sinusoid c + e^{−στ}(a cos ωτ + b sin ωτ) by Levenberg–Marquardt. Each window
//! gives the damped frequency ω/2π and the decay rate σ at its amplitude A = √(a² + b²). A
//! cantilever's first mode is mildly nonlinear (its frequency and damping move with A²), so
//! both are taken to zero amplitude by a weighted straight line against A² (the backbone's
//! first order), where the windows span a factor 2 in A²; otherwise their weighted mean
//! stands, and the record says which. The windows overlap, so their σ are widened by the
//! overlap's correlation before they are combined. For a linear mode with modal damping, ω_d = Ω√(1 − ζ²) and σ = ζΩ,
//! so f₁ = √(f_d² + (σ/2π)²) and ζ = σ/(2πf₁): f₁ is the undamped frequency the model's
//! linearisation gives (`beamscope_model::linear::first_frequency_hz`), ζ the ratio that
//! `kelvin_voigt_damping_ratio` relates to η_d.
//!
//! The same measurement in the literature: the logarithmic decrement of free vibration
//! (e.g. Inman, *Engineering Vibration*, §1.6) fitted in the time domain rather than from
//! successive peaks, which are biased by the camera's sampling of each peak.
//!
//! Data flow: the batch extracts the ring-down's footage like any run and hands its frame
//! records to [`analyse`]; the result is `ring_down.json` ([`RingDown`]), which the
//! calibration reads for its time scale.

use crate::records::{FrameRecord, FrameStatus};
use nalgebra::{DMatrix, DVector, Matrix5, Vector5};
use serde::{Deserialize, Serialize};

/// How a ring-down is analysed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RingDownSettings {
    /// Cycles per fitted window.
    pub window_cycles: f64,
    /// Windows advance by this fraction of their length.
    pub hop: f64,
    /// A window is fitted where at least this share of its frames is `ok`.
    pub min_ok_share: f64,
    /// A window counts where its amplitude is at least this many times its residual RMS:
    /// below it the decay has reached the extraction's noise.
    pub min_signal_to_noise: f64,
}

impl Default for RingDownSettings {
    fn default() -> Self {
        RingDownSettings {
            window_cycles: 4.0,
            hop: 0.5,
            min_ok_share: 0.8,
            min_signal_to_noise: 20.0,
        }
    }
}

/// One fitted window of the free decay.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct RingDownWindow {
    /// Time of the window's centre, s.
    pub t_s: f64,
    /// Tip amplitude at the centre, mm.
    pub amplitude_mm: f64,
    /// Damped frequency, Hz, and its σ from the fit.
    pub f_damped_hz: f64,
    pub f_damped_sigma_hz: f64,
    /// Decay rate σ of the envelope e^{−σt}, 1/s, and its σ.
    pub decay_per_s: f64,
    pub decay_sigma_per_s: f64,
    /// RMS of the fit's residuals, mm.
    pub residual_rms_mm: f64,
    pub frames: usize,
}

/// How a quantity was carried to zero amplitude.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum AmplitudeTrend {
    /// A straight line against A², evaluated at A = 0.
    Extrapolated,
    /// The windows' weighted mean: their amplitudes spanned too little to draw a line.
    Mean,
}

/// `ring_down.json`: what a ring-down recording says about the beam's first mode.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct RingDown {
    #[serde(with = "crate::io::lossless_path")]
    pub footage: std::path::PathBuf,
    /// Undamped first natural frequency at zero amplitude, Hz, with its σ.
    pub f1_hz: f64,
    pub f1_sigma_hz: f64,
    /// Damped frequency at zero amplitude, Hz.
    pub f_damped_hz: f64,
    pub frequency_trend: AmplitudeTrend,
    /// d f_d / d(A²), Hz/mm², where extrapolated: the mode's nonlinearity.
    pub frequency_slope_hz_per_mm2: Option<f64>,
    /// First-mode damping ratio at zero amplitude, with its σ.
    pub damping_ratio: f64,
    pub damping_ratio_sigma: f64,
    pub damping_trend: AmplitudeTrend,
    /// The tip amplitudes the fitted windows spanned, mm.
    pub amplitude_range_mm: [f64; 2],
    pub cycles_fitted: f64,
    pub windows: Vec<RingDownWindow>,
    /// What qualifies the result (few windows, a short record, noise).
    pub warnings: Vec<String>,
}

impl RingDown {
    /// `ring_down.json` as the experiment stage wrote it; None where there is none.
    pub fn read(path: &std::path::Path) -> anyhow::Result<Option<RingDown>> {
        use anyhow::Context;
        match std::fs::read_to_string(path) {
            Ok(text) => serde_json::from_str(&text)
                .map(Some)
                .with_context(|| format!("{}: not a ring-down result", path.display())),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(e).with_context(|| format!("reading {}", path.display())),
        }
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum RingDownError {
    #[error("too few usable frames ({0}): a ring-down needs at least {1} frames with a tip")]
    TooFewFrames(usize, usize),
    #[error("no oscillation found in the tip's transverse displacement (fewer than three zero crossings)")]
    NoOscillation,
    #[error("the recording holds {cycles:.1} cycles of free vibration, fewer than the {needed:.1} one fitted window needs")]
    TooShort { cycles: f64, needed: f64 },
    #[error("no window's fit stood above the noise (the largest amplitude {amplitude_mm:.4} mm against a residual of {residual_mm:.4} mm)")]
    BelowNoise { amplitude_mm: f64, residual_mm: f64 },
}

/// The tip's samples a ring-down is fitted to: `ok` frames with a transverse displacement.
fn tip_samples(frames: &[FrameRecord]) -> (Vec<f64>, Vec<f64>) {
    frames
        .iter()
        .filter(|r| r.status == FrameStatus::Ok && r.t_s.is_finite())
        .filter_map(|r| r.tip_w_mm.filter(|w| w.is_finite()).map(|w| (r.t_s, w)))
        .unzip()
}

/// The period from upward zero crossings of the displacement about its median.
fn crossing_period(t: &[f64], y: &[f64]) -> Option<f64> {
    let mut sorted = y.to_vec();
    sorted.sort_by(f64::total_cmp);
    let mid = sorted[sorted.len() / 2];
    let ups: Vec<f64> = t
        .windows(2)
        .zip(y.windows(2))
        .filter(|(_, w)| w[0] - mid < 0.0 && w[1] - mid >= 0.0)
        .map(|(tt, w)| {
            let f = (mid - w[0]) / (w[1] - w[0]);
            tt[0] + f * (tt[1] - tt[0])
        })
        .collect();
    if ups.len() < 3 {
        return None;
    }
    let mut gaps: Vec<f64> = ups.windows(2).map(|g| g[1] - g[0]).collect();
    gaps.sort_by(f64::total_cmp);
    // the median gap is one period wherever noise adds no spurious crossing pairs
    Some(gaps[gaps.len() / 2])
}

/// A damped sinusoid's least-squares fit: parameters [c, a, b, ω, σ] about `t0`.
struct SineFit {
    p: Vector5<f64>,
    covariance: Matrix5<f64>,
    residual_rms: f64,
}

fn model_row(p: &Vector5<f64>, tau: f64) -> (f64, [f64; 5]) {
    let (c, a, b, w, s) = (p[0], p[1], p[2], p[3], p[4]);
    let e = (-s * tau).exp();
    let (sn, cs) = (w * tau).sin_cos();
    let osc = a * cs + b * sn;
    (
        c + e * osc,
        [
            1.0,
            e * cs,
            e * sn,
            e * tau * (b * cs - a * sn),
            -tau * e * osc,
        ],
    )
}

/// (c, a, b) by linear least squares at fixed ω and σ: the start Levenberg–Marquardt
/// needs, since the phase is unknown.
fn linear_start(t: &[f64], y: &[f64], t0: f64, omega: f64, sigma: f64) -> Option<Vector5<f64>> {
    let a = DMatrix::from_fn(t.len(), 3, |i, j| {
        let tau = t[i] - t0;
        let e = (-sigma * tau).exp();
        match j {
            0 => 1.0,
            1 => e * (omega * tau).cos(),
            _ => e * (omega * tau).sin(),
        }
    });
    let x = a
        .clone()
        .svd(true, true)
        .solve(&DVector::from_column_slice(y), 1e-12)
        .ok()?;
    Some(Vector5::new(x[0], x[1], x[2], omega, sigma))
}

fn fit_damped_sine(t: &[f64], y: &[f64], t0: f64, omega: f64, sigma: f64) -> Option<SineFit> {
    let mut p = linear_start(t, y, t0, omega, sigma)?;
    let cost = |p: &Vector5<f64>| -> f64 {
        t.iter()
            .zip(y)
            .map(|(&ti, &yi)| (yi - model_row(p, ti - t0).0).powi(2))
            .sum()
    };
    let mut rss = cost(&p);
    let mut lambda = 1e-3;
    for _ in 0..100 {
        let mut jtj = Matrix5::zeros();
        let mut jtr = Vector5::zeros();
        for (&ti, &yi) in t.iter().zip(y) {
            let (m, row) = model_row(&p, ti - t0);
            let j = Vector5::from_column_slice(&row);
            jtj += j * j.transpose();
            jtr += j * (yi - m);
        }
        let mut improved = false;
        for _ in 0..20 {
            let mut damped = jtj;
            for k in 0..5 {
                damped[(k, k)] *= 1.0 + lambda;
            }
            let Some(step) = damped.cholesky().map(|c| c.solve(&jtr)) else {
                lambda *= 10.0;
                continue;
            };
            let trial = p + step;
            let r = cost(&trial);
            if r.is_finite() && r <= rss {
                let converged = (rss - r) <= 1e-14 * rss.max(f64::MIN_POSITIVE);
                p = trial;
                rss = r;
                lambda = (lambda * 0.3).max(1e-12);
                improved = !converged;
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    let dof = t.len().saturating_sub(5).max(1) as f64;
    let s2 = rss / dof;
    let mut jtj = Matrix5::zeros();
    for &ti in t {
        let j = Vector5::from_column_slice(&model_row(&p, ti - t0).1);
        jtj += j * j.transpose();
    }
    let covariance = jtj.try_inverse()? * s2;
    Some(SineFit {
        p,
        covariance,
        residual_rms: s2.sqrt(),
    })
}

/// A quantity carried to zero amplitude from the windows: (value, σ, trend, slope).
fn to_zero_amplitude(
    x: &[f64],
    value: &[f64],
    sigma: &[f64],
) -> (f64, f64, AmplitudeTrend, Option<f64>) {
    let w: Vec<f64> = sigma.iter().map(|s| 1.0 / (s * s).max(1e-300)).collect();
    let sw: f64 = w.iter().sum();
    let mean = value.iter().zip(&w).map(|(v, w)| v * w).sum::<f64>() / sw;
    // the scatter about the mean beyond the fits' own σ (correlated residuals, harmonics)
    let chi2_mean: f64 = value
        .iter()
        .zip(&w)
        .map(|(v, w)| w * (v - mean).powi(2))
        .sum();
    let n = value.len();
    let inflate = |chi2: f64, dof: usize| (chi2 / dof.max(1) as f64).max(1.0).sqrt();
    let mean_sigma = inflate(chi2_mean, n.saturating_sub(1)) / sw.sqrt();
    if n < 3 {
        return (mean, mean_sigma, AmplitudeTrend::Mean, None);
    }
    let xm = x.iter().zip(&w).map(|(x, w)| x * w).sum::<f64>() / sw;
    let sxx: f64 = x.iter().zip(&w).map(|(x, w)| w * (x - xm).powi(2)).sum();
    if sxx <= 0.0 {
        return (mean, mean_sigma, AmplitudeTrend::Mean, None);
    }
    let slope = x
        .iter()
        .zip(value)
        .zip(&w)
        .map(|((x, v), w)| w * (x - xm) * (v - mean))
        .sum::<f64>()
        / sxx;
    let intercept = mean - slope * xm;
    let chi2: f64 = x
        .iter()
        .zip(value)
        .zip(&w)
        .map(|((x, v), w)| w * (v - intercept - slope * x).powi(2))
        .sum();
    let scale = inflate(chi2, n - 2);
    // The backbone's first order is a straight line in A², and a hardening mode's mean over
    // the windows is high by its slope times their mean A²: on the rendered default (800
    // frames/s) the mean was 3.4 σ from the rendered f₁ with a slope of 2 σ left out.
    // The line is used wherever the windows span a factor 2 in A² (the amplitude decayed
    // by 30 %); below that its intercept is no better than the mean.
    let (lo, hi) = x
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), &v| (a.min(v), b.max(v)));
    if hi < 2.0 * lo || lo.is_nan() {
        return (mean, mean_sigma, AmplitudeTrend::Mean, None);
    }
    let intercept_sigma = scale * (1.0 / sw + xm * xm / sxx).sqrt();
    (
        intercept,
        intercept_sigma,
        AmplitudeTrend::Extrapolated,
        Some(slope),
    )
}

/// The free decay in `frames` (a ring-down's extraction) analysed as the module describes.
pub fn analyse(
    footage: &std::path::Path,
    frames: &[FrameRecord],
    settings: &RingDownSettings,
) -> Result<RingDown, RingDownError> {
    const MIN_FRAMES: usize = 24;
    let (t, y) = tip_samples(frames);
    if t.len() < MIN_FRAMES {
        return Err(RingDownError::TooFewFrames(t.len(), MIN_FRAMES));
    }
    let period = crossing_period(&t, &y).ok_or(RingDownError::NoOscillation)?;
    let cycles = (t[t.len() - 1] - t[0]) / period;
    if cycles < settings.window_cycles {
        return Err(RingDownError::TooShort {
            cycles,
            needed: settings.window_cycles,
        });
    }
    let span = settings.window_cycles * period;
    let step = (settings.hop * span).max(period);
    // a first fit over the whole record sets the frequency and decay the windows start from
    let t_mid = 0.5 * (t[0] + t[t.len() - 1]);
    let omega0 = 2.0 * std::f64::consts::PI / period;
    let whole = fit_damped_sine(&t, &y, t_mid, omega0, 0.0);
    let (omega_start, sigma_start) = whole
        .as_ref()
        .filter(|f| f.p[3].is_finite() && (f.p[3] / omega0 - 1.0).abs() < 0.2)
        .map_or((omega0, 0.0), |f| (f.p[3], f.p[4]));
    let frame_dt = (t[t.len() - 1] - t[0]) / (frames.len().max(2) - 1) as f64;
    let mut windows = Vec::new();
    let mut largest = (0.0f64, 0.0f64);
    let mut start = t[0];
    while start + span <= t[t.len() - 1] + 0.5 * frame_dt {
        let lo = t.partition_point(|&x| x < start);
        let hi = t.partition_point(|&x| x < start + span);
        let expected = (span / frame_dt).round().max(1.0);
        let centre = start + 0.5 * span;
        start += step;
        if ((hi - lo) as f64) < settings.min_ok_share * expected || hi - lo < 12 {
            continue;
        }
        let Some(fit) = fit_damped_sine(&t[lo..hi], &y[lo..hi], centre, omega_start, sigma_start)
        else {
            continue;
        };
        let amplitude = fit.p[1].hypot(fit.p[2]);
        if amplitude > largest.0 {
            largest = (amplitude, fit.residual_rms);
        }
        // NaN fails both: a window whose fit came out NaN is dropped with the noisy ones
        let above_noise = amplitude >= settings.min_signal_to_noise * fit.residual_rms;
        let near_start = (fit.p[3] / omega_start - 1.0).abs() < 0.2;
        if !(above_noise && near_start) {
            continue;
        }
        let two_pi = 2.0 * std::f64::consts::PI;
        windows.push(RingDownWindow {
            t_s: centre,
            amplitude_mm: amplitude,
            f_damped_hz: fit.p[3] / two_pi,
            f_damped_sigma_hz: fit.covariance[(3, 3)].max(0.0).sqrt() / two_pi,
            decay_per_s: fit.p[4],
            decay_sigma_per_s: fit.covariance[(4, 4)].max(0.0).sqrt(),
            residual_rms_mm: fit.residual_rms,
            frames: hi - lo,
        });
    }
    if windows.is_empty() {
        return Err(RingDownError::BelowNoise {
            amplitude_mm: largest.0,
            residual_mm: largest.1,
        });
    }
    Ok(summarise(footage, windows, span / period, settings.hop))
}

/// The windows carried to zero amplitude, with what qualifies them.
fn summarise(
    footage: &std::path::Path,
    windows: Vec<RingDownWindow>,
    window_cycles: f64,
    hop: f64,
) -> RingDown {
    // Windows k hops apart share 1 − k·hop of their frames, and their estimates correlate
    // about as much: combining them as independent would shrink σ by up to √(1 + 2Σ…).
    let overlap: f64 = (1..)
        .map(|k| 1.0 - k as f64 * hop)
        .take_while(|o| *o > 0.0)
        .sum();
    let widen = (1.0 + 2.0 * overlap).sqrt();
    let a2: Vec<f64> = windows.iter().map(|w| w.amplitude_mm.powi(2)).collect();
    let f: Vec<f64> = windows.iter().map(|w| w.f_damped_hz).collect();
    let fs: Vec<f64> = windows
        .iter()
        .map(|w| w.f_damped_sigma_hz * widen)
        .collect();
    let d: Vec<f64> = windows.iter().map(|w| w.decay_per_s).collect();
    let ds: Vec<f64> = windows
        .iter()
        .map(|w| w.decay_sigma_per_s * widen)
        .collect();
    let (f_d, f_d_sigma, frequency_trend, slope) = to_zero_amplitude(&a2, &f, &fs);
    let (decay, decay_sigma, damping_trend, _) = to_zero_amplitude(&a2, &d, &ds);
    let two_pi = 2.0 * std::f64::consts::PI;
    let f1 = f_d.hypot(decay / two_pi);
    let zeta = decay / (two_pi * f1);
    let mut warnings = Vec::new();
    if windows.len() < 3 {
        warnings.push(format!(
            "only {} window(s) of {window_cycles:.0} cycles above the noise: the frequency's dependence on amplitude is not measured",
            windows.len()
        ));
    }
    if decay <= 0.0 {
        warnings.push(format!(
            "the oscillation does not decay (σ = {decay:.3e} 1/s): is the base still moving?"
        ));
    }
    let (lo, hi) = windows.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), w| {
        (lo.min(w.amplitude_mm), hi.max(w.amplitude_mm))
    });
    let cycles_fitted = (windows.last().unwrap().t_s - windows[0].t_s) * f_d + window_cycles;
    RingDown {
        footage: footage.to_path_buf(),
        f1_hz: f1,
        f1_sigma_hz: f_d_sigma,
        f_damped_hz: f_d,
        frequency_trend,
        frequency_slope_hz_per_mm2: slope,
        damping_ratio: zeta,
        damping_ratio_sigma: decay_sigma / (two_pi * f1),
        damping_trend,
        amplitude_range_mm: [lo, hi],
        cycles_fitted,
        windows,
        warnings,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(frame: usize, t_s: f64, w: f64) -> FrameRecord {
        FrameRecord {
            frame,
            t_s,
            base_mm: Some(0.0),
            tip_w_mm: Some(w),
            tip_u_mm: Some(0.0),
            tip_rot_deg: Some(0.0),
            length_mm: Some(80.0),
            quality: 1.0,
            status: FrameStatus::Ok,
            flag: None,
        }
    }

    fn fit(frames: &[FrameRecord]) -> Result<RingDown, RingDownError> {
        analyse(
            std::path::Path::new("x"),
            frames,
            &RingDownSettings::default(),
        )
    }

    /// A tiny deterministic generator for the noise (xorshift, Box–Muller).
    fn gaussian(state: &mut u64) -> f64 {
        let mut next = || {
            *state ^= *state << 13;
            *state ^= *state >> 7;
            *state ^= *state << 17;
            (*state >> 11) as f64 / (1u64 << 53) as f64
        };
        let (u, v) = (next().max(1e-300), next());
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }

    /// A linear free decay: f₁ = 9.1 Hz, ζ = 0.0065, 4 mm, sampled at 400 frames/s with
    /// 0.02 mm of noise (0.15 px at 0.14 mm/px).
    fn linear_decay(frames: usize, noise_mm: f64, f1: f64, zeta: f64) -> Vec<FrameRecord> {
        let omega = 2.0 * std::f64::consts::PI * f1;
        let wd = omega * (1.0 - zeta * zeta).sqrt();
        let mut state = 0x2545_f491_4f6c_dd1d;
        (0..frames)
            .map(|i| {
                let t = i as f64 / 400.0;
                let w = 0.3 + 4.0 * (-zeta * omega * t).exp() * (wd * t + 0.7).cos();
                record(i, t, w + noise_mm * gaussian(&mut state))
            })
            .collect()
    }

    #[test]
    fn a_linear_decay_gives_its_undamped_frequency_and_damping_ratio() {
        let frames = linear_decay(1000, 0.02, 9.1, 0.0065);
        let r = fit(&frames).unwrap();
        assert!((r.f1_hz / 9.1 - 1.0).abs() < 1e-4, "{r:?}");
        assert!((r.f1_hz - 9.1).abs() < 3.0 * r.f1_sigma_hz, "{r:?}");
        assert!((r.damping_ratio / 0.0065 - 1.0).abs() < 0.01, "{r:?}");
        // 2.5 s decay to 0.4 of the start: the line against A² is drawn, and finds none
        assert_eq!(r.frequency_trend, AmplitudeTrend::Extrapolated, "{r:?}");
        let top = r.amplitude_range_mm[1].powi(2);
        let slope = r.frequency_slope_hz_per_mm2.unwrap();
        assert!((slope * top).abs() < 3.0 * r.f1_sigma_hz, "{r:?}");
        assert!(r.warnings.is_empty(), "{:?}", r.warnings);
        // a decay too slight to span a factor 2 in A² keeps the windows' mean
        let slight = linear_decay(1000, 0.02, 9.1, 0.001);
        let r = fit(&slight).unwrap();
        assert_eq!(r.frequency_trend, AmplitudeTrend::Mean, "{r:?}");
        assert!((r.f1_hz - 9.1).abs() < 3.0 * r.f1_sigma_hz, "{r:?}");
    }

    #[test]
    fn a_hardening_decay_is_taken_to_zero_amplitude() {
        // ω(A) = ω₀(1 + κA²), the backbone of a hardening mode: the phase is the integral
        // of the instantaneous frequency over the decaying amplitude
        let (f0, zeta, kappa, a0) = (9.1, 0.0065, 0.001, 6.0);
        let omega0 = 2.0 * std::f64::consts::PI * f0;
        let sigma = zeta * omega0;
        let frames: Vec<FrameRecord> = (0..1600)
            .map(|i| {
                let t = i as f64 / 400.0;
                let env = a0 * (-sigma * t).exp();
                let phase = omega0
                    * (t + kappa * a0 * a0 * (1.0 - (-2.0 * sigma * t).exp()) / (2.0 * sigma));
                record(i, t, env * phase.cos())
            })
            .collect();
        let r = fit(&frames).unwrap();
        assert_eq!(r.frequency_trend, AmplitudeTrend::Extrapolated, "{r:?}");
        let slope = r.frequency_slope_hz_per_mm2.unwrap();
        assert!((slope / (f0 * kappa) - 1.0).abs() < 0.05, "slope {slope}");
        // the undamped frequency of the linear limit (ζ's own shift is in f₁)
        assert!((r.f1_hz - f0).abs() < 5e-4, "{r:?}");
        // a mean over the windows would have been high by κA² at their mean amplitude
        let mean: f64 =
            r.windows.iter().map(|w| w.f_damped_hz).sum::<f64>() / r.windows.len() as f64;
        assert!(mean - f0 > 20.0 * (r.f1_hz - f0).abs());
    }

    #[test]
    fn noise_lost_frames_and_a_short_record_are_reported() {
        let mut frames = linear_decay(1000, 0.02, 9.1, 0.0065);
        for r in frames.iter_mut().skip(3).step_by(7) {
            r.status = FrameStatus::Lost;
            r.tip_w_mm = None;
        }
        let r = fit(&frames).unwrap();
        assert!((r.f1_hz - 9.1).abs() < 3.0 * r.f1_sigma_hz, "{r:?}");
        let short = linear_decay(150, 0.02, 9.1, 0.0065);
        assert!(matches!(fit(&short), Err(RingDownError::TooShort { .. })));
        let still: Vec<FrameRecord> = linear_decay(1000, 0.0, 9.1, 0.0065)
            .into_iter()
            .map(|mut r| {
                r.tip_w_mm = Some(0.3);
                r
            })
            .collect();
        assert_eq!(fit(&still), Err(RingDownError::NoOscillation));
        let noise = linear_decay(1000, 5.0, 9.1, 0.5);
        assert!(fit(&noise).is_err());
    }
}
