//! `frf.csv`: one row per run, measured and model columns side by side.
//!
//! Measured peaks are dimensionless (÷ L) like the model's; `*_spread` is the standard
//! deviation of the per-cycle peaks over the steady cycles. Model columns are empty until
//! a calibration (or a comparison) fills them, with the branch the run was assigned to.

use serde::{Deserialize, Serialize};
use std::path::Path;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RunStatus {
    /// Steady, frequency confirmed: a point of the frequency response.
    Ok,
    /// Not in steady state: flagged, not averaged.
    Transient,
    /// The base moves at another frequency than the manifest says.
    FrequencyMismatch,
    /// Extraction or analysis failed.
    Failed,
    /// Not processed: a problem in the manifest.
    Skipped,
}

impl RunStatus {
    pub fn name(self) -> &'static str {
        match self {
            RunStatus::Ok => "ok",
            RunStatus::Transient => "transient",
            RunStatus::FrequencyMismatch => "frequency_mismatch",
            RunStatus::Failed => "failed",
            RunStatus::Skipped => "skipped",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrfRow {
    pub level: String,
    pub base_rms_g: f64,
    pub run: String,
    pub footage: String,
    pub f_hz: f64,
    pub f_measured_hz: Option<f64>,
    pub sweep: Option<String>,
    pub status: RunStatus,
    pub note: String,
    pub cycles_steady: Option<usize>,
    pub frames_ok: Option<usize>,
    pub frames_low_quality: Option<usize>,
    pub frames_lost: Option<usize>,
    pub mm_per_px: Option<f64>,
    pub w_d_peak: Option<f64>,
    pub w_d_spread: Option<f64>,
    pub u_d_peak: Option<f64>,
    pub u_d_spread: Option<f64>,
    pub rot_peak_deg: Option<f64>,
    pub rot_spread_deg: Option<f64>,
    /// How far tip w's fundamental lags the base displacement, degrees, with its
    /// cycle-to-cycle spread (absent from tables written before it was measured).
    #[serde(default)]
    pub w_lag_deg: Option<f64>,
    #[serde(default)]
    pub w_lag_spread_deg: Option<f64>,
    /// Model branch the run lies on: `upper`/`lower` inside an overhang, `single` outside.
    pub branch: Option<String>,
    pub w_d_model: Option<f64>,
    pub u_d_model: Option<f64>,
    pub rot_model_deg: Option<f64>,
    #[serde(default)]
    pub w_lag_model_deg: Option<f64>,
}

impl FrfRow {
    pub fn usable(&self) -> bool {
        self.status == RunStatus::Ok && self.w_d_peak.is_some()
    }
}

pub fn write_frf_csv(rows: &[FrfRow]) -> anyhow::Result<String> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r)?;
    }
    Ok(String::from_utf8(w.into_inner()?)?)
}

pub fn read_frf_csv(path: &Path) -> anyhow::Result<Vec<FrfRow>> {
    let mut r =
        csv::Reader::from_path(path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let mut rows = Vec::new();
    for (i, row) in r.deserialize().enumerate() {
        rows.push(row.map_err(|e| anyhow::anyhow!("{}: row {}: {e}", path.display(), i + 2))?);
    }
    Ok(rows)
}
