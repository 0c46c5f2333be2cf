//! Every run of a manifest through extraction and steady-state analysis, in parallel,
//! skipping runs whose outputs are up to date for the same footage and settings.
//!
//! Layout under the output folder: `runs/<level>/<stem>.{frames,shapes}.csv`,
//! `<stem>.summary.json` (with the steady-state result filled in), `<stem>.period.csv` and
//! `<stem>.period_shapes.csv` (the steady cycle averaged in base-phase bins), then
//! `frf.csv` with one row per run; the ring-down recording, where the manifest names one,
//! beside them in `ring_down/` and `ring_down.json`. A run that fails keeps its row (status and note) and
//! never stops the others; rerunning the batch redoes only what is missing or stale.

use super::frf::{write_frf_csv, FrfRow, RunStatus};
use super::manifest::{Level, Manifest, RingDownRun, Run, SweepDirection};
use super::ring_down::{RingDown, RingDownSettings};
use super::steady::{analyse, PeriodAverage, SteadySettings, SteadyState};
use crate::extract::files::{extract_to, Fingerprint, Outputs};
use crate::extract::ExtractOptions;
use crate::io::write_atomic;
use crate::records::{read_frames_csv, shapes_in, FrameStatus, SHAPE_STATIONS};
use crate::results::ResultsDir;
use anyhow::Context;
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

#[derive(Debug, Clone)]
pub struct BatchSettings {
    /// Options for every run; fps, scale and length come from the manifest.
    pub extract: ExtractOptions,
    pub steady: SteadySettings,
    /// Re-extract even where outputs are up to date.
    pub force: bool,
}

#[derive(Debug, Clone)]
pub struct BatchResult {
    pub rows: Vec<FrfRow>,
    pub extracted: usize,
    pub reused: usize,
    pub frf_csv: PathBuf,
    /// The ring-down's analysis (written to `ring_down.json`), or why there is none,
    /// where the manifest names a ring-down recording.
    pub ring_down: Option<Result<RingDown, String>>,
}

pub fn run_dir(out: &Path, level: &Level) -> PathBuf {
    ResultsDir::new(out).run_dir(&level.name)
}

/// The extract options a run uses.
pub fn run_options(manifest: &Manifest, template: &ExtractOptions) -> ExtractOptions {
    ExtractOptions {
        fps: manifest.camera.fps.or(template.fps),
        mm_per_px: manifest.camera.mm_per_px.or(template.mm_per_px),
        length_mm: manifest.beam.length_m * 1e3,
        ..template.clone()
    }
}

fn base_row(level: &Level, run: &Run) -> FrfRow {
    FrfRow {
        level: level.name.clone(),
        base_rms_g: level.base_rms_g,
        run: run.id.clone(),
        footage: run.footage.display().to_string(),
        f_hz: run.f_hz,
        f_measured_hz: None,
        sweep: run.sweep.map(|s| match s {
            SweepDirection::Up => "up".to_string(),
            SweepDirection::Down => "down".to_string(),
        }),
        status: RunStatus::Failed,
        note: String::new(),
        cycles_steady: None,
        frames_ok: None,
        frames_low_quality: None,
        frames_lost: None,
        mm_per_px: None,
        w_d_peak: None,
        w_d_spread: None,
        u_d_peak: None,
        u_d_spread: None,
        rot_peak_deg: None,
        rot_spread_deg: None,
        w_lag_deg: None,
        w_lag_spread_deg: None,
        branch: None,
        w_d_model: None,
        u_d_model: None,
        rot_model_deg: None,
        w_lag_model_deg: None,
    }
}

fn period_csv(p: &PeriodAverage) -> String {
    let mut s = String::from("phase_d,tip_w_mm,tip_u_mm,tip_rot_deg,base_mm\n");
    for i in 0..p.phase.len() {
        s.push_str(&format!(
            "{:.6},{:.6},{:.6},{:.5},{:.6}\n",
            p.phase[i], p.tip_w_mm[i], p.tip_u_mm[i], p.tip_rot_deg[i], p.base_mm[i]
        ));
    }
    s
}

fn period_shapes_csv(p: &PeriodAverage) -> String {
    let mut s = String::from("phase_d,k,s_d,w_d,u_d\n");
    for (i, shape) in p.shapes.iter().enumerate() {
        let n = shape.len();
        for (k, st) in shape.iter().enumerate() {
            s.push_str(&format!(
                "{:.6},{k},{:.6},{:.7},{:.7}\n",
                p.phase[i],
                k as f64 / (n.max(2) - 1) as f64,
                st[0],
                st[1]
            ));
        }
    }
    s
}

/// Analyses an extracted run and writes its period files and steady state.
pub fn analyse_run(
    level: &Level,
    run: &Run,
    outputs: &Outputs,
    length_mm: f64,
    steady: &SteadySettings,
) -> anyhow::Result<(FrfRow, SteadyState)> {
    let mut row = base_row(level, run);
    let frames = read_frames_csv(&outputs.frames_csv)?;
    let mut shapes = shapes_in(&outputs.shapes_csv)?;
    let summary_text = std::fs::read_to_string(&outputs.summary_json)
        .with_context(|| format!("reading {}", outputs.summary_json.display()))?;
    let mut summary: serde_json::Value = serde_json::from_str(&summary_text)
        .with_context(|| format!("{}: invalid JSON", outputs.summary_json.display()))?;
    let mm_per_px = summary["scale"]["mm_per_px"].as_f64().unwrap_or(0.14);
    let count = |s: FrameStatus| frames.iter().filter(|r| r.status == s).count();
    row.frames_ok = Some(count(FrameStatus::Ok));
    row.frames_low_quality = Some(count(FrameStatus::LowQuality));
    row.frames_lost = Some(count(FrameStatus::Lost));
    row.mm_per_px = Some(mm_per_px);
    // The extraction's tip noise is about 0.1 px; three times it bounds a peak's jitter.
    let st = analyse(
        &frames,
        Some(&mut shapes),
        run.f_hz,
        0.3 * mm_per_px,
        steady,
    )
    .with_context(|| format!("{}: steady state", run.id))?;
    row.f_measured_hz = Some(st.f_measured_hz);
    row.cycles_steady = Some(st.cycles_steady);
    row.note = st.reason.clone().unwrap_or_default();
    row.status = if st.frequency_mismatch {
        RunStatus::FrequencyMismatch
    } else if !st.steady {
        RunStatus::Transient
    } else {
        RunStatus::Ok
    };
    if st.steady {
        row.w_d_peak = Some(st.w_peak_mm / length_mm);
        row.w_d_spread = Some(st.w_spread_mm / length_mm);
        row.u_d_peak = Some(st.u_peak_mm / length_mm);
        row.u_d_spread = Some(st.u_spread_mm / length_mm);
        row.rot_peak_deg = Some(st.rot_peak_deg);
        row.rot_spread_deg = Some(st.rot_spread_deg);
        if st.w_lag_deg.is_finite() {
            row.w_lag_deg = Some(st.w_lag_deg);
            row.w_lag_spread_deg = Some(st.w_lag_spread_deg);
        }
    }
    if let Some(p) = &st.period {
        write_atomic(&outputs.sibling("period.csv"), period_csv(p).as_bytes())?;
        if p.shapes.iter().all(|s| s.len() == SHAPE_STATIONS) && !p.shapes.is_empty() {
            write_atomic(
                &outputs.sibling("period_shapes.csv"),
                period_shapes_csv(p).as_bytes(),
            )?;
        }
    }
    summary["steady_state"] = serde_json::to_value(&st)?;
    write_atomic(
        &outputs.summary_json,
        serde_json::to_string_pretty(&summary)?.as_bytes(),
    )?;
    Ok((row, st))
}

/// The footage reader's warnings recorded in a run's summary.
fn footage_warnings(outputs: &Outputs) -> Vec<String> {
    std::fs::read_to_string(&outputs.summary_json)
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| {
            v["footage_warnings"].as_array().map(|a| {
                a.iter()
                    .filter_map(|w| w.as_str().map(str::to_string))
                    .collect()
            })
        })
        .unwrap_or_default()
}

/// Extracts (where needed) and analyses every run. `progress(done, total, run_id)` is
/// called as runs finish.
pub fn process(
    manifest: &Manifest,
    out: &Path,
    settings: &BatchSettings,
    progress: impl Fn(usize, usize, &str) + Sync,
) -> anyhow::Result<BatchResult> {
    let _held = ResultsDir::new(out).lock()?;
    let opts = run_options(manifest, &settings.extract);
    let length_mm = manifest.beam.length_m * 1e3;
    let jobs: Vec<(&Level, &Run)> = manifest
        .levels
        .iter()
        .flat_map(|l| l.runs.iter().map(move |r| (l, r)))
        .collect();
    let total = jobs.len();
    let done = AtomicUsize::new(0);
    let extracted = AtomicUsize::new(0);
    let reused = AtomicUsize::new(0);
    let length_note = if manifest.beam_is_default {
        "reference beam (the manifest gives no [beam])"
    } else {
        "manifest [beam]"
    };
    let runs = || -> Vec<FrfRow> {
        jobs.par_iter()
            .map(|&(level, run)| {
                let mut row = base_row(level, run);
                let problems = manifest.run_problems(run);
                let result = if !problems.is_empty() {
                    row.status = RunStatus::Skipped;
                    row.note = problems
                        .iter()
                        .map(|p| p.to_string())
                        .collect::<Vec<_>>()
                        .join("; ");
                    row
                } else {
                    let outputs = Outputs::in_dir(&run_dir(out, level), &run.name);
                    let opts = ExtractOptions {
                        hints: run.hints.clone(),
                        ..opts.clone()
                    };
                    let extraction = extract_if_stale(
                        &run.footage,
                        &opts,
                        &outputs,
                        settings.force,
                        length_note,
                    )
                    .map(|did| {
                        let count = if did { &extracted } else { &reused };
                        count.fetch_add(1, Ordering::Relaxed);
                    });
                    let mut r = match extraction.and_then(|_| {
                        analyse_run(level, run, &outputs, length_mm, &settings.steady)
                    }) {
                        Ok((r, _)) => r,
                        Err(e) => {
                            row.status = RunStatus::Failed;
                            row.note = format!("{e:#}");
                            row
                        }
                    };
                    // What the reader noticed (a recording cut short, say) explains a failure
                    // and qualifies a success: it goes into the note either way.
                    let warnings = footage_warnings(&outputs);
                    if !warnings.is_empty() {
                        let sep = if r.note.is_empty() { "" } else { "; " };
                        r.note = format!("{}{sep}footage: {}", r.note, warnings.join("; "));
                    }
                    r
                };
                let d = done.fetch_add(1, Ordering::Relaxed) + 1;
                progress(d, total, &run.id);
                result
            })
            .collect()
    };
    let ring_down = || {
        manifest.ring_down.as_ref().map(|r| {
            ring_down_of(manifest, r, out, &opts, settings, length_note)
                .map_err(|e| format!("{e:#}"))
        })
    };
    let (rows, ring_down) = rayon::join(runs, ring_down);
    let ring_json = ResultsDir::new(out).ring_down_json();
    match &ring_down {
        Some(Ok(r)) => write_atomic(&ring_json, serde_json::to_string_pretty(r)?.as_bytes())
            .with_context(|| format!("writing {}", ring_json.display()))?,
        // a result of other footage, or of footage that no longer gives one, misleads
        _ => {
            let _ = std::fs::remove_file(&ring_json);
        }
    }
    let frf_csv = ResultsDir::new(out).frf_csv();
    write_atomic(&frf_csv, write_frf_csv(&rows)?.as_bytes())
        .with_context(|| format!("writing {}", frf_csv.display()))?;
    Ok(BatchResult {
        rows,
        extracted: extracted.into_inner(),
        reused: reused.into_inner(),
        frf_csv,
        ring_down,
    })
}

/// Extracts `footage` into `outputs` unless they are up to date for the same footage and
/// options (or `force`); true where it extracted.
fn extract_if_stale(
    footage: &Path,
    opts: &ExtractOptions,
    outputs: &Outputs,
    force: bool,
    length_note: &str,
) -> anyhow::Result<bool> {
    let fresh = Fingerprint::of(footage, opts).is_some_and(|fp| outputs.up_to_date(&fp));
    if fresh && !force {
        return Ok(false);
    }
    extract_to(footage, opts, outputs.clone(), length_note, |_, _| {})?;
    Ok(true)
}

/// The ring-down recording extracted (where its outputs are not up to date) and its free
/// decay analysed.
fn ring_down_of(
    manifest: &Manifest,
    r: &RingDownRun,
    out: &Path,
    opts: &ExtractOptions,
    settings: &BatchSettings,
    length_note: &str,
) -> anyhow::Result<RingDown> {
    if let Some(p) = manifest.ring_down_problems().first() {
        anyhow::bail!("{p}");
    }
    let outputs = Outputs::in_dir(&ResultsDir::new(out).ring_down_dir(), &r.name);
    let opts = ExtractOptions {
        hints: r.hints.clone(),
        ..opts.clone()
    };
    extract_if_stale(&r.footage, &opts, &outputs, settings.force, length_note)
        .with_context(|| format!("ring-down {}", r.footage.display()))?;
    let frames = read_frames_csv(&outputs.frames_csv)?;
    super::ring_down::analyse(&r.footage, &frames, &RingDownSettings::default())
        .with_context(|| format!("ring-down {}", r.footage.display()))
}
