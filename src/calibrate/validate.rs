//! The model against a level's measured runs: the peak run's amplitude and frequency, and
//! the RMS of w_d and u_d over every run compared.

use super::response::{model_at_runs, ModelResponse, ResponsePoint};
use crate::experiment::frf::FrfRow;
use serde::{Deserialize, Serialize};

/// Peak, peak-frequency and RMS comparison of a level's runs with a model response.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Validation {
    pub level: String,
    pub runs_compared: usize,
    pub peak_run: String,
    pub measured_peak_w_d: f64,
    pub model_w_d_at_peak_run: f64,
    /// (model − measured) / measured at the measured peak run.
    #[serde(deserialize_with = "crate::io::f64_or_nan")]
    pub peak_amplitude_error: f64,
    pub measured_peak_f_hz: f64,
    pub model_peak_f_hz: f64,
    pub model_peak_w_d: f64,
    /// Model peak frequency − measured peak run frequency, relative.
    #[serde(deserialize_with = "crate::io::f64_or_nan")]
    pub peak_frequency_error: f64,
    #[serde(deserialize_with = "crate::io::f64_or_nan")]
    pub rms_w_d: f64,
    #[serde(deserialize_with = "crate::io::f64_or_nan")]
    pub rms_u_d: f64,
    pub model_source: String,
}

pub fn validate(level: &str, response: &ModelResponse, rows: &[FrfRow]) -> Option<Validation> {
    validate_at(level, response, rows, &model_at_runs(response, rows))
}

/// [`validate`] with the model's values at the runs already found (indices into `rows`).
pub fn validate_at(
    level: &str,
    response: &ModelResponse,
    rows: &[FrfRow],
    at: &[(usize, String, ResponsePoint)],
) -> Option<Validation> {
    let usable = rows;
    let at: Vec<(usize, String, ResponsePoint)> = at
        .iter()
        .filter(|(i, _, _)| rows[*i].usable())
        .cloned()
        .collect();
    if at.is_empty() {
        return None;
    }
    let (pi, _, pm) = at
        .iter()
        .max_by(|a, b| {
            usable[a.0]
                .w_d_peak
                .unwrap()
                .total_cmp(&usable[b.0].w_d_peak.unwrap())
        })?
        .clone();
    let meas = usable[pi].w_d_peak?;
    let mp = response.peak()?;
    let n = at.len() as f64;
    let rms = |g: &dyn Fn(&FrfRow, &ResponsePoint) -> f64| {
        (at.iter()
            .map(|(i, _, p)| g(&usable[*i], p).powi(2))
            .sum::<f64>()
            / n)
            .sqrt()
    };
    Some(Validation {
        level: level.to_string(),
        runs_compared: at.len(),
        peak_run: usable[pi].run.clone(),
        measured_peak_w_d: meas,
        model_w_d_at_peak_run: pm.w_d,
        peak_amplitude_error: (pm.w_d - meas) / meas,
        measured_peak_f_hz: usable[pi].f_hz,
        model_peak_f_hz: mp.f_hz,
        model_peak_w_d: mp.w_d,
        peak_frequency_error: (mp.f_hz - usable[pi].f_hz) / usable[pi].f_hz,
        rms_w_d: rms(&|r, p| r.w_d_peak.unwrap() - p.w_d),
        rms_u_d: rms(&|r, p| r.u_d_peak.unwrap_or(0.0) - p.u_d),
        model_source: response.source.clone(),
    })
}
