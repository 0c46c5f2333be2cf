//! `calibration.json`: one typed document, written by the calibration and read by the
//! report, so a field renamed on one side fails on the other instead of showing as "?".

use super::choice::ModelChoiceReport;
use super::drag::DragReport;
use super::levels::AcrossLevels;
use super::time_scale::TimeScaleFit;
use super::{Calibration, CalibrationSettings, ModelSpec, Objective, Validation};
use crate::io::write_atomic;
use anyhow::Context;
use beamscope_model::BeamGroups;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The whole of `calibration.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationFile {
    /// The level η_d was fitted at.
    pub level: String,
    pub base_rms_g: f64,
    pub eta_d: f64,
    /// NaN where the objective's profile gave no interval. Where `--model auto` chose the
    /// model, it includes `eta_d_sigma_model`.
    #[serde(deserialize_with = "crate::io::f64_or_nan")]
    pub eta_d_sigma: f64,
    /// The model's truncation share of σ: the shift of η_d that one more mode would bring,
    /// as the model choice predicted it. Beside a fold the lag makes the measurement's own
    /// σ a few hundredths of a per cent, below what the truncation moves η_d.
    #[serde(default)]
    pub eta_d_sigma_model: Option<f64>,
    pub objective: Objective,
    #[serde(deserialize_with = "crate::io::f64_or_nan")]
    pub objective_value: f64,
    pub reduced_chi2: Option<f64>,
    pub model: ModelSpec,
    /// The evidence for the model, where `--model auto` chose it.
    pub model_choice: Option<ModelChoiceReport>,
    pub settings: CalibrationSettings,
    /// Every detail of the fit: assignments to branches, the objective's profile, the
    /// η tables of every run.
    pub calibration: Calibration,
    /// The model at the calibrated η_d against every level, the fitted one included.
    pub validation: Vec<Validation>,
    pub model_responses: Vec<LevelResponse>,
    pub beam_groups: BeamGroups,
    /// Where the time scale T (and γ) came from: the beam's properties, or its measured
    /// first natural frequency (`[beam] natural_frequency_hz`).
    #[serde(default)]
    pub time_scale_from: String,
    /// The fit of f₁ with η_d, where the time scale was fitted.
    #[serde(default)]
    pub time_scale_fit: Option<TimeScaleFit>,
    /// Every level's own η_d side by side and the joint fit (`--across-levels`); with a
    /// joint fit, `eta_d` is the joint one.
    #[serde(default)]
    pub across_levels: Option<AcrossLevels>,
    /// Whether the model has air drag, and why (`--drag`).
    #[serde(default)]
    pub drag: Option<DragReport>,
    /// What η_d means for the first linear mode of the model used.
    pub first_mode: FirstMode,
    /// The ring-down's f₁ and damping beside the calibration's, where there is one.
    #[serde(default)]
    pub ring_down: Option<RingDownCheck>,
}

/// A ring-down recording against the calibration: its f₁ (the time scale, where used) and
/// the η_d its first-mode damping ratio implies, a second measurement of the damping from
/// a free decay rather than the forced response.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RingDownCheck {
    #[serde(with = "crate::io::lossless_path")]
    pub footage: PathBuf,
    pub f1_hz: f64,
    pub f1_sigma_hz: f64,
    /// Whether the model's time scale is the ring-down's f₁ (not where the manifest gives
    /// f₁, nor with `--time-scale fit`).
    pub used_for_time_scale: bool,
    /// The model's f₁ at the calibration's time scale, Hz.
    pub model_f1_hz: f64,
    pub damping_ratio: f64,
    pub damping_ratio_sigma: f64,
    /// η_d = ζ₁ / (ζ₁ per unit η_d) of the model used, and its σ (NaN where the model's
    /// first mode has no damping ratio).
    #[serde(deserialize_with = "crate::io::f64_or_nan")]
    pub eta_d: f64,
    #[serde(deserialize_with = "crate::io::f64_or_nan")]
    pub eta_d_sigma: f64,
    /// (calibrated η_d − ring-down η_d) / their combined σ.
    #[serde(deserialize_with = "crate::io::f64_or_nan")]
    pub eta_d_difference_sigma: f64,
}

/// The model's first linear mode (with gravity) and its damping ratio at the calibrated
/// η_d: ζ₁ = η_d v₁ᵀK_el v₁ / 2Ω₁, the number a reader compares with other damping data.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FirstMode {
    pub f_hz: f64,
    #[serde(deserialize_with = "crate::io::f64_or_nan")]
    pub damping_ratio: f64,
}

/// The model's response at one level, as solved for the calibration.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LevelResponse {
    pub level: String,
    pub a_z: f64,
    /// Solved live, or which bundled curve.
    pub source: String,
    pub seconds: f64,
    pub folds_hz: Vec<f64>,
    /// `model/<level>.response.csv`.
    #[serde(with = "crate::io::lossless_path")]
    pub file: PathBuf,
    pub peak_orbit: PeakOrbitEntry,
}

/// The model's orbit at a level's peak run, or why there is none.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(untagged)]
pub enum PeakOrbitEntry {
    Orbit(PeakOrbit),
    Failed { error: String },
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PeakOrbit {
    /// The run the orbit was solved for: the level's largest measured w_d.
    pub run: String,
    pub f_hz: f64,
    pub w_d_peak: f64,
    pub u_d_peak: f64,
    pub rot_peak_deg: f64,
    pub stable: bool,
    #[serde(with = "crate::io::lossless_path")]
    pub tip_file: PathBuf,
    #[serde(with = "crate::io::lossless_path")]
    pub shapes_file: PathBuf,
}

impl CalibrationFile {
    pub fn read(path: &Path) -> anyhow::Result<CalibrationFile> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        serde_json::from_str(&text)
            .with_context(|| format!("{}: not a calibration", path.display()))
    }

    pub fn write(&self, path: &Path) -> anyhow::Result<()> {
        write_atomic(path, serde_json::to_string_pretty(self)?.as_bytes())
            .with_context(|| format!("writing {}", path.display()))
    }

    /// The run whose model orbit was solved at `level`.
    pub fn peak_orbit_run(&self, level: &str) -> Option<&str> {
        match &self
            .model_responses
            .iter()
            .find(|r| r.level == level)?
            .peak_orbit
        {
            PeakOrbitEntry::Orbit(o) => Some(&o.run),
            PeakOrbitEntry::Failed { .. } => None,
        }
    }
}
