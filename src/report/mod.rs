//! The report stage: experiment against theory, drawn from the result files of a results
//! folder (`frf.csv`, `calibration.json`, `model/`, `runs/`), so it can be rebuilt at any
//! time without extracting or solving again.
//!
//! [`build_report`] draws every figure of [`figures`] that the folder has data for (PNG, SVG
//! and the plotted numbers as CSV in `figures/`), writes the overlay videos of [`overlay`]
//! for each level's peak run into `overlays/`, and writes `report.html`: one offline page
//! with the figures, the calibration and its validation, the model used, a table of every
//! run with links to its files, and every problem met on the way. A figure that cannot be
//! drawn is listed as a problem; it never stops the others.

pub mod bench_charts;
pub mod figures;
pub mod overlay;
pub mod plot;
pub mod setup_image;
pub mod tables;

use crate::calibrate::document::CalibrationFile;
use crate::experiment::batch::run_dir;
use crate::experiment::frf::{read_frf_csv, FrfRow};
use crate::experiment::manifest::{Level, Manifest, Run};
use crate::extract::files::Outputs;
use crate::footage::video::Codec;
use crate::io::write_atomic;
use crate::records::{read_frames_csv, shapes_in, FrameStatus};
use crate::results::ResultsDir;
use anyhow::Context;
use figures::{file_safe, FrameFigure, ImageFrame};
use plot::{write_figure, Figure, WrittenFigure};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use tables::{ShapePeriod, TipPeriod};

#[derive(Debug, Clone)]
pub struct ReportOptions {
    /// Write the overlay videos (the slowest part of the report).
    pub overlays: bool,
    /// Playback rate of the overlay videos, frames per second.
    pub overlay_playback_fps: f64,
    /// The video helper that writes the overlays (None: found as usual).
    pub video_helper: Option<PathBuf>,
}

impl Default for ReportOptions {
    fn default() -> Self {
        ReportOptions {
            overlays: true,
            overlay_playback_fps: 30.0,
            video_helper: None,
        }
    }
}

#[derive(Debug, Clone)]
pub struct ReportResult {
    pub html: PathBuf,
    pub figures: Vec<WrittenFigure>,
    pub overlays: Vec<PathBuf>,
    /// Problems other than failed runs (those are in `failed_runs` and on the page).
    pub problems: Vec<String>,
    pub failed_runs: usize,
}

/// Everything the report knows of one level's peak run.
struct PeakRun<'a> {
    level: &'a Level,
    run: &'a Run,
    outputs: Outputs,
    model_tip: PathBuf,
    model_shapes: PathBuf,
}

fn peak_run<'a>(out: &Path, level: &'a Level, rows: &[FrfRow]) -> Option<PeakRun<'a>> {
    let row = rows
        .iter()
        .filter(|r| r.level == level.name && r.usable())
        .max_by(|a, b| {
            a.w_d_peak
                .unwrap_or(0.0)
                .total_cmp(&b.w_d_peak.unwrap_or(0.0))
        })?;
    let run = level.runs.iter().find(|r| r.id == row.run)?;
    Some(PeakRun {
        level,
        run,
        outputs: Outputs::in_dir(&run_dir(out, level), &run.name),
        model_tip: ResultsDir::new(out).peak_tip_csv(&level.name),
        model_shapes: ResultsDir::new(out).peak_shapes_csv(&level.name),
    })
}

/// Steady-state phase of a run's frames: θ/2π = f·t + φ/2π, from the summary.
fn base_phase(summary: &serde_json::Value) -> Option<(f64, f64)> {
    let s = &summary["steady_state"];
    Some((s["f_measured_hz"].as_f64()?, s["base_phase_rad"].as_f64()?))
}

fn read_json(path: &Path) -> anyhow::Result<serde_json::Value> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}: invalid JSON", path.display()))
}

fn image_frame(summary: &serde_json::Value, root: [f64; 2]) -> Option<ImageFrame> {
    let c = &summary["setup"]["clamp"];
    let v2 = |v: &serde_json::Value| Some([v[0].as_f64()?, v[1].as_f64()?]);
    let mm_per_px = summary["scale"]["mm_per_px"].as_f64()?;
    let length_mm = summary["beam_length_mm"].as_f64()?;
    Some(ImageFrame {
        root_px: root,
        axis: v2(&c["axis"])?,
        w_dir: v2(&c["w_dir"])?,
        length_px: length_mm / mm_per_px,
    })
}

/// Per-frame roots from `<stem>.root_px.csv`.
pub fn read_roots(path: &Path) -> anyhow::Result<Vec<(usize, Option<[f64; 2]>)>> {
    let t = tables::Table::read(path)?;
    let f = t.column("frame")?;
    let x = t.column("root_x_px")?;
    let y = t.column("root_y_px")?;
    Ok((0..f.len())
        .map(|i| {
            let p = (x[i].is_finite() && y[i].is_finite()).then_some([x[i], y[i]]);
            (f[i] as usize, p)
        })
        .collect())
}

fn frame_figure(p: &PeakRun, model_shapes: Option<&ShapePeriod>) -> anyhow::Result<Figure> {
    let summary = read_json(&p.outputs.summary_json)?;
    let (f_hz, phi) = base_phase(&summary).context("the run has no steady state")?;
    let frames = read_frames_csv(&p.outputs.frames_csv)?;
    let last_t = frames.last().map(|r| r.t_s).unwrap_or(0.0);
    // the frame of the last full cycle where the tip is furthest out: the most telling shape
    let pick = frames
        .iter()
        .filter(|r| r.status == FrameStatus::Ok && r.t_s >= last_t - 1.0 / f_hz)
        .max_by(|a, b| {
            a.tip_w_mm
                .unwrap_or(0.0)
                .abs()
                .total_cmp(&b.tip_w_mm.unwrap_or(0.0).abs())
        })
        .context("no good frame in the last cycle")?;
    let shape = shapes_in(&p.outputs.shapes_csv)?
        .find(|s| s.as_ref().map_or(true, |s| s.frame == pick.frame))
        .transpose()?
        .context("the chosen frame has no shape")?;
    let roots = read_roots(&p.outputs.root_px_csv)?;
    let root = roots
        .iter()
        .find(|(f, _)| *f == pick.frame)
        .and_then(|(_, r)| *r)
        .context("the chosen frame has no root position")?;
    let ifr = image_frame(&summary, root).context("the summary lacks the clamp geometry")?;
    let mut src = crate::footage::open(&p.run.footage)?;
    let frame = src.read_frame(pick.frame)?;
    let grey = frame.to_unit_f32();
    let phase = (f_hz * pick.t_s + phi / std::f64::consts::TAU).rem_euclid(1.0);
    Ok(figures::frame_with_centreline(&FrameFigure {
        level: &p.level.name,
        run: &p.run.id,
        frame: pick.frame,
        phase,
        grey: &grey,
        width: frame.width,
        height: frame.height,
        image_frame: ifr,
        measured: &shape.stations,
        model: model_shapes.and_then(|m| m.at(phase)),
    }))
}

/// The measured responses and the calibration a report draws, each missing or unreadable
/// one a problem on the page rather than an error.
fn read_results(out: &Path, problems: &mut Vec<String>) -> (Vec<FrfRow>, Option<CalibrationFile>) {
    let rows = match read_frf_csv(&out.join("frf.csv")) {
        Ok(r) => r,
        Err(e) => {
            problems.push(format!("{e:#}"));
            Vec::new()
        }
    };
    let cal_path = ResultsDir::new(out).calibration_json();
    let calibration = if cal_path.exists() {
        match CalibrationFile::read(&cal_path) {
            Ok(v) => Some(v),
            Err(e) => {
                problems.push(format!("{e:#}"));
                None
            }
        }
    } else {
        problems.push("no calibration.json: the damping was not calibrated".into());
        None
    };
    (rows, calibration)
}

/// Draws every figure the results folder has data for and writes `report.html`.
/// `notes` are problems met before the report (a failed calibration, say), shown on the
/// page.
///
/// Each run's setup image (`<run dir>/<stem>.setup.png`) is drawn first, from its summary's
/// `setup_preview` on the footage's setup frame, and linked from the runs table.
pub fn build_report(
    manifest: &Manifest,
    out: &Path,
    notes: &[String],
    opts: &ReportOptions,
    mut progress: impl FnMut(&str),
) -> anyhow::Result<ReportResult> {
    let _held = ResultsDir::new(out).lock()?;
    let fig_dir = out.join("figures");
    std::fs::create_dir_all(&fig_dir).with_context(|| format!("creating {}", fig_dir.display()))?;
    let mut problems: Vec<String> = notes.to_vec();
    let (rows, calibration) = read_results(out, &mut problems);
    let mut written = Vec::new();
    let mut draw = |fig: anyhow::Result<Figure>, what: &str, problems: &mut Vec<String>| match fig
        .and_then(|f| write_figure(&f, &fig_dir))
    {
        Ok(w) => written.push(w),
        Err(e) => problems.push(format!("figure {what} not drawn: {e:#}")),
    };
    progress("setup images");
    problems.extend(setup_images(manifest, out));
    let mut overlays = Vec::new();
    for level in &manifest.levels {
        progress(&format!("figures for {}", level.name));
        let level_rows: Vec<FrfRow> = rows
            .iter()
            .filter(|r| r.level == level.name)
            .cloned()
            .collect();
        let curve = figures::model_curve(out, &level.name);
        // only a calibration that chose drag wrote these; an older file must not show
        let with_drag = calibration
            .as_ref()
            .and_then(|c| c.drag.as_ref())
            .is_some_and(|d| !d.kelvin_voigt_alone.is_empty());
        let kelvin_voigt_alone = with_drag
            .then(|| figures::kelvin_voigt_alone_curve(out, &level.name))
            .flatten();
        draw(
            Ok(figures::frequency_response(
                &level.name,
                level.base_rms_g,
                manifest.beam.length_m * 1e3,
                &level_rows,
                curve.as_ref(),
                kelvin_voigt_alone.as_ref(),
            )),
            &format!("frequency response {}", level.name),
            &mut problems,
        );
        let Some(p) = peak_run(out, level, &rows) else {
            problems.push(format!(
                "level {}: no usable run, so no shapes, tip or frame figures",
                level.name
            ));
            continue;
        };
        // the model orbit files belong to the run the calibration solved them for
        let with_model = calibration
            .as_ref()
            .and_then(|c| c.peak_orbit_run(&level.name))
            == Some(p.run.id.as_str());
        let model_tip = with_model
            .then(|| TipPeriod::model(&p.model_tip).ok())
            .flatten();
        let model_shapes = with_model
            .then(|| ShapePeriod::read(&p.model_shapes).ok())
            .flatten();
        if !with_model {
            problems.push(format!(
                "level {}: no model orbit for the peak run {}; shapes and tip figures show the measurement only",
                level.name, p.run.id
            ));
        }
        let period = p.outputs.sibling("period.csv");
        let length_mm = manifest.beam.length_m * 1e3;
        draw(
            TipPeriod::measured(&period, length_mm).map(|m| {
                figures::tip_histories(&level.name, &p.run.id, length_mm, &m, model_tip.as_ref())
            }),
            &format!("tip histories {}", level.name),
            &mut problems,
        );
        let period_shapes = p.outputs.sibling("period_shapes.csv");
        draw(
            ShapePeriod::read(&period_shapes).map(|m| {
                figures::shapes_over_period(
                    &level.name,
                    &p.run.id,
                    length_mm,
                    &m,
                    model_shapes.as_ref(),
                )
            }),
            &format!("shapes {}", level.name),
            &mut problems,
        );
        draw(
            frame_figure(&p, model_shapes.as_ref()),
            &format!("frame {}", level.name),
            &mut problems,
        );
        if opts.overlays {
            progress(&format!("overlay videos for {}", p.run.id));
            let dir = out.join("overlays");
            let settings = overlay::OverlaySettings {
                playback_fps: opts.overlay_playback_fps,
                helper: opts.video_helper.as_deref(),
            };
            match overlay::write_overlays(
                &p.run.footage,
                &p.outputs,
                model_shapes.as_ref(),
                &dir,
                &format!("{}_{}", file_safe(&level.name), file_safe(&p.run.name)),
                &settings,
            ) {
                Ok(v) => overlays.extend(v),
                Err(e) => problems.push(format!("overlay video for {}: {e:#}", p.run.id)),
            }
        }
    }
    if let Some(c) = &calibration {
        draw(
            figures::calibration_profile(c),
            "calibration profile",
            &mut problems,
        );
    }
    if let Some(r) = &manifest.ring_down {
        draw(ring_down_figure(out, r), "ring-down", &mut problems);
    }
    progress("figures from the bundled model output");
    draw(figures::exact_vs_third_order(), "Fig. 11", &mut problems);
    draw(figures::convergence_in_modes(), "Fig. 12", &mut problems);
    progress("report.html");
    let html = out.join("report.html");
    let page = html_page(
        manifest,
        out,
        &rows,
        calibration.as_ref(),
        &written,
        &overlays,
        &problems,
    );
    write_atomic(&html, page.as_bytes())?;
    Ok(ReportResult {
        html,
        figures: written,
        overlays,
        failed_runs: rows.iter().filter(|r| !r.usable()).count(),
        problems,
    })
}

/// Text made safe for HTML content and for attribute values in either kind of quotes.
fn esc(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// A link relative to the report: every byte of the path but the unreserved characters of
/// RFC 3986 and `/` percent-encoded, so the result is one URL path whatever the names hold
/// (quotes, tabs, `#`, bytes that are not UTF-8) and is safe inside any attribute value.
fn rel(out: &Path, p: &Path) -> String {
    let r = p.strip_prefix(out).unwrap_or(p);
    let mut url = String::new();
    for part in r.components() {
        if !url.is_empty() && !url.ends_with('/') {
            url.push('/');
        }
        if part == std::path::Component::RootDir {
            url.push('/');
            continue;
        }
        for &b in part.as_os_str().as_encoded_bytes() {
            if b.is_ascii_alphanumeric() || b"-._~".contains(&b) {
                url.push(b as char);
            } else {
                url.push_str(&format!("%{b:02X}"));
            }
        }
    }
    url
}

fn num(v: Option<f64>, digits: usize) -> String {
    v.map(|x| format!("{x:.digits$}")).unwrap_or_default()
}

/// Every level's own η_d, whether they agree, and the joint fit.
fn levels_side_by_side(h: &mut String, a: &crate::calibrate::levels::AcrossLevels) {
    use crate::calibrate::levels::with_sigma;
    let _ = writeln!(
        h,
        "<p>Each level fitted on its own:</p>\n<table><tr><th class=\"l\">level</th>\
<th>g RMS</th><th>η<sub>d</sub></th><th>runs</th><th class=\"l\">objective</th>\
<th class=\"l\">note</th></tr>"
    );
    for f in &a.fits {
        let note = f
            .error
            .iter()
            .chain(&f.warnings)
            .cloned()
            .collect::<Vec<_>>()
            .join("; ");
        let _ = writeln!(
            h,
            "<tr><td class=\"l\">{}</td><td>{}</td><td>{}</td><td>{}</td><td class=\"l\">{}</td><td class=\"l\">{}</td></tr>",
            esc(&f.level),
            f.base_rms_g,
            if f.eta_d.is_finite() {
                esc(&with_sigma(f.eta_d, f.eta_d_sigma))
            } else {
                "—".into()
            },
            f.runs,
            esc(&format!("{:?}", f.objective).to_lowercase()),
            esc(&note),
        );
    }
    if let Some(j) = &a.joint {
        let _ = writeln!(
            h,
            "<tr><td class=\"l\"><b>all, jointly</b></td><td></td><td><b>{}</b></td><td>{}</td><td class=\"l\">curve</td><td class=\"l\">{}</td></tr>",
            esc(&with_sigma(j.eta_d, j.eta_d_sigma)),
            j.runs,
            esc(&j.warnings.join("; ")),
        );
    }
    let _ = writeln!(h, "</table>");
    let class = if a.agree { "" } else { " class=\"warn\"" };
    let _ = writeln!(h, "<p{class}>{}.</p>", esc(&a.verdict));
}

/// The ring-down beside the forced-response calibration: its f₁, and the η_d its decay
/// implies against the fitted one.
fn ring_down_paragraph(h: &mut String, r: &crate::calibrate::document::RingDownCheck, sigma: f64) {
    let agree = r.eta_d_difference_sigma.abs() <= 3.0;
    let _ = writeln!(
        h,
        "<p{}>The ring-down <code>{}</code> gives f<sub>1</sub> = {:.4} ± {:.4} Hz ({}; the model's {:.4} Hz) and a first-mode damping ratio ζ<sub>1</sub> = {:.5} ± {:.5}, which is η<sub>d</sub> = {:.5} ± {:.5} by the model: {:+.1} σ from the calibrated {} (σ {:.5}).</p>",
        if agree { "" } else { " class=\"warn\"" },
        esc(&r.footage.display().to_string()),
        r.f1_hz,
        r.f1_sigma_hz,
        if r.used_for_time_scale {
            "the model's time scale"
        } else {
            "not used for the time scale"
        },
        r.model_f1_hz,
        r.damping_ratio,
        r.damping_ratio_sigma,
        r.eta_d,
        r.eta_d_sigma,
        r.eta_d_difference_sigma,
        if agree { "value, within 3 σ" } else { "value: the free decay and the forced response disagree" },
        sigma
    );
}

/// Air drag: whether the model has it and why, the joint fit with its trials, and the
/// drag-free calibration's prediction beside the model's at every level.
fn drag_paragraph(h: &mut String, d: &crate::calibrate::drag::DragReport, c: &CalibrationFile) {
    let Some(f) = &d.fit else {
        let _ = writeln!(h, "<p>Air drag: {}.</p>", esc(&d.reason));
        return;
    };
    let cd = match (d.drag_cd, d.drag_cd_sigma, d.air_density_kg_m3) {
        (Some(cd), Some(s), Some(rho)) => {
            format!(
                "drag coefficient C<sub>d</sub> = <b>{cd:.3} ± {s:.3}</b> in air of {rho} kg/m³, "
            )
        }
        _ => String::new(),
    };
    let _ = writeln!(
        h,
        "<p>Air drag: {}. η<sub>d</sub> = <b>{:.5} ± {:.5}</b> with {cd}drag group D = {:.4} ± {:.4}, correlation {:.2}; the levels' agreement χ² {:.2}. Kelvin–Voigt damping alone at level {} gave η<sub>d</sub> = {:.5}.</p>",
        esc(&d.reason),
        f.eta_d,
        f.eta_d_sigma,
        f.drag_group,
        f.drag_group_sigma,
        f.correlation,
        f.disagreement_chi2,
        esc(&c.level),
        d.eta_d_kelvin_voigt_alone,
    );
    for w in &f.warnings {
        let _ = writeln!(h, "<p class=\"warn\"><b>Warning:</b> {}</p>", esc(w));
    }
    if d.kelvin_voigt_alone.is_empty() {
        return;
    }
    h.push_str(
        "<table><tr><th>level</th><th>peak run</th><th>measured peak w_d</th>\
<th>Kelvin–Voigt alone there</th><th>error</th><th>with air drag</th><th>error</th>\
<th>RMS w_d, Kelvin–Voigt alone</th><th>RMS w_d, with drag</th></tr>\n",
    );
    for kv in &d.kelvin_voigt_alone {
        let Some(v) = c.validation.iter().find(|v| v.level == kv.level) else {
            continue;
        };
        let _ = writeln!(
            h,
            "<tr><td class=\"l\">{}</td><td class=\"l\">{}</td><td>{:.4}</td><td>{:.4}</td>\
<td>{:+.2} %</td><td>{:.4}</td><td>{:+.2} %</td><td>{:.4}</td><td>{:.4}</td></tr>",
            esc(&kv.level),
            esc(&kv.peak_run),
            kv.measured_peak_w_d,
            kv.model_w_d_at_peak_run,
            100.0 * kv.peak_amplitude_error,
            v.model_w_d_at_peak_run,
            100.0 * v.peak_amplitude_error,
            kv.rms_w_d,
            v.rms_w_d,
        );
    }
    h.push_str("</table>\n");
}

/// The calibration, the model choice's evidence and the validation at every level.
fn calibration_section(h: &mut String, c: &CalibrationFile) {
    let _ = writeln!(
        h,
        "<p>η<sub>d</sub> = <b>{:.5} ± {:.5}</b> (a damping ratio ζ<sub>1</sub> = {:.5} \
of the model's first mode, f<sub>1</sub> = {:.3} Hz) at level <b>{}</b> ({} g RMS), objective \
<code>{}</code>, value {:.4e}; model <code>{}</code> with N = {}.</p>",
        c.eta_d,
        c.eta_d_sigma,
        c.first_mode.damping_ratio,
        c.first_mode.f_hz,
        esc(&c.level),
        c.base_rms_g,
        esc(&format!("{:?}", c.objective).to_lowercase()),
        c.objective_value,
        esc(&c.model.kind.to_string()),
        c.model.n_modes,
    );
    if !c.time_scale_from.is_empty() {
        let _ = writeln!(
            h,
            "<p>The model's time scale comes from {}.</p>",
            esc(&c.time_scale_from)
        );
    }
    if let Some(r) = &c.ring_down {
        ring_down_paragraph(h, r, c.eta_d_sigma);
    }
    for w in &c.calibration.warnings {
        let _ = writeln!(h, "<p class=\"warn\"><b>Warning:</b> {}</p>", esc(w));
    }
    if let Some(a) = &c.across_levels {
        levels_side_by_side(h, a);
    }
    if let Some(d) = &c.drag {
        drag_paragraph(h, d, c);
    }
    match &c.model_choice {
        Some(choice) => {
            let _ = writeln!(
                h,
                "<p>Model chosen by <code>--model auto</code> ({:.0} s, at η<sub>d</sub> \
≈ {:.5}, tolerance {:.2} %): {}.</p>\n<table><tr><th class=\"l\">candidate</th>\
<th class=\"l\">compared with</th><th>largest Δw_d</th><th>largest Δu_d</th>\
<th class=\"l\">at run</th><th>runs</th><th class=\"l\">verdict</th></tr>",
                choice.seconds,
                choice.eta_d_used,
                100.0 * choice.settings.tolerance,
                esc(&choice.reason),
            );
            for k in &choice.comparisons {
                let pct = |v: f64| {
                    if v.is_finite() {
                        format!("{:.3} %", 100.0 * v)
                    } else {
                        "no stable orbit".into()
                    }
                };
                let _ = writeln!(
                    h,
                    "<tr><td class=\"l\">{}</td><td class=\"l\">{}</td><td>{}</td><td>{}</td>\
<td class=\"l\">{}</td><td>{}</td><td class=\"l\">{}</td></tr>",
                    esc(&k.candidate),
                    esc(&k.reference),
                    pct(k.max_w_d_difference),
                    pct(k.max_u_d_difference),
                    esc(&k.worst_run),
                    k.runs_compared,
                    if k.passes { "matches" } else { "differs" },
                );
            }
            h.push_str("</table>\n");
            if let Some(k) = &choice.with_drag {
                let _ = writeln!(
                    h,
                    "<p{}>Checked again with air drag at the fitted η<sub>d</sub> and drag group: \
{} against {}, largest Δw_d {:.3} %, Δu_d {:.3} % (at {}): {}.</p>",
                    if k.passes { "" } else { " class=\"warn\"" },
                    esc(&k.candidate),
                    esc(&k.reference),
                    100.0 * k.max_w_d_difference,
                    100.0 * k.max_u_d_difference,
                    esc(&k.worst_run),
                    if k.passes {
                        "the choice holds"
                    } else {
                        "the choice made without drag may be too small"
                    },
                );
            }
        }
        None => h.push_str("<p>Model given on the command line (no automatic choice).</p>\n"),
    }
    h.push_str(
        "<table><tr><th>level</th><th>runs compared</th><th>peak run</th>\
<th>measured peak w_d</th><th>model w_d there</th><th>peak amplitude error</th>\
<th>model peak f (Hz)</th><th>peak frequency error</th><th>RMS w_d</th><th>RMS u_d</th>\
<th class=\"l\">model source</th></tr>\n",
    );
    for v in &c.validation {
        let _ = writeln!(
            h,
            "<tr><td class=\"l\">{}</td><td>{}</td><td class=\"l\">{}</td><td>{:.4}</td><td>{:.4}</td>\
<td>{:+.2} %</td><td>{:.3}</td><td>{:+.2} %</td><td>{:.4}</td><td>{:.4}</td><td class=\"l\">{}</td></tr>",
            esc(&v.level),
            v.runs_compared,
            esc(&v.peak_run),
            v.measured_peak_w_d,
            v.model_w_d_at_peak_run,
            100.0 * v.peak_amplitude_error,
            v.model_peak_f_hz,
            100.0 * v.peak_frequency_error,
            v.rms_w_d,
            v.rms_u_d,
            esc(&v.model_source),
        );
    }
    h.push_str("</table>\n");
}

/// The page's head, style and what was measured with what.
fn page_header(h: &mut String, manifest: &Manifest) {
    let b = &manifest.beam;
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
<title>beamscope report: {title}</title>\n<style>\
body{{font-family:sans-serif;max-width:1500px;margin:1em auto;padding:0 1em;color:#222}}\
table{{border-collapse:collapse;font-size:13px}}td,th{{border:1px solid #ccc;padding:2px 6px;text-align:right}}\
th{{background:#f2f2f2}}td.l{{text-align:left}}tr.bad td{{background:#fff0f0}}\
figure{{margin:1em 0}}figure img{{max-width:100%;border:1px solid #ddd}}\
.problems li{{color:#a00}}code{{background:#f5f5f5;padding:0 3px}}</style></head><body>\n\
<h1>beamscope report</h1>\n<p>Manifest <code>{manifest_path}</code>. Beam: length {len:.1} mm, \
thickness {th:.4} mm, width {wd:.2} mm, E = {e:.0} GPa, ρ = {rho:.0} kg/m³, {orient}. \
Camera: {fps}.</p>\n",
        title = esc(&manifest.path.display().to_string()),
        manifest_path = esc(&manifest.path.display().to_string()),
        len = b.length_m * 1e3,
        th = b.thickness_m * 1e3,
        wd = b.width_m * 1e3,
        e = b.youngs_modulus_pa / 1e9,
        rho = b.density_kg_m3,
        orient = esc(&format!("{:?}", b.orientation).to_lowercase()),
        fps = manifest
            .camera
            .fps
            .map(|f| format!("{f} frames/s recording rate"))
            .unwrap_or_else(|| "recording rate from each file's header".into()),
    );
}

/// Problems first: failed runs with their reason, then every other problem; a reader must not miss them.
fn problems_section(h: &mut String, rows: &[FrfRow], problems: &[String]) {
    // problems first: a reader must not miss them
    h.push_str("<h2 id=\"problems\">Problems</h2>\n");
    let bad: Vec<&FrfRow> = rows.iter().filter(|r| !r.usable()).collect();
    if problems.is_empty() && bad.is_empty() {
        h.push_str("<p>None: every run was measured and the calibration succeeded.</p>\n");
    } else {
        h.push_str("<ul class=\"problems\">\n");
        for r in &bad {
            let _ = writeln!(
                h,
                "<li>run <code>{}</code> ({} Hz): {}{}</li>",
                esc(&r.run),
                r.f_hz,
                esc(r.status.name()),
                if r.note.is_empty() {
                    String::new()
                } else {
                    format!(": {}", esc(&r.note))
                }
            );
        }
        for p in problems {
            let _ = writeln!(h, "<li>{}</li>", esc(p));
        }
        h.push_str("</ul>\n");
    }
}

/// Every figure with links to its SVG and plotted data, then the overlay videos.
fn figures_section(h: &mut String, out: &Path, figures: &[WrittenFigure], overlays: &[PathBuf]) {
    h.push_str("<h2 id=\"figures\">Figures</h2>\n");
    for f in figures {
        let _ = writeln!(
            h,
            "<figure id=\"{id}\"><img src=\"{png}\" alt=\"{cap}\"><figcaption>{cap} — \
<a href=\"{svg}\">SVG</a>, <a href=\"{data}\">plotted data (CSV)</a></figcaption></figure>",
            id = esc(&f.name),
            png = rel(out, &f.png),
            svg = rel(out, &f.svg),
            data = rel(out, &f.data),
            cap = esc(&f.caption),
        );
    }
    if !overlays.is_empty() {
        h.push_str("<h2 id=\"overlays\">Overlay videos</h2>\n");
        for o in overlays {
            let name = o.file_name().unwrap_or_default().to_string_lossy();
            let mime = match o.extension().and_then(|e| e.to_str()) {
                Some("webm") => Codec::Vp9.mime(),
                _ => Codec::H264.mime(),
            };
            let _ = writeln!(
                h,
                "<figure class=\"video\"><video controls loop muted playsinline preload=\"metadata\">\
<source src=\"{src}\" type='{mime}'></video><figcaption>{name}: measured centreline (red) and \
model (green) — <a href=\"{src}\">file</a></figcaption></figure>",
                src = rel(out, o),
                name = esc(&name),
            );
        }
    }
}

/// The table of runs, with links to each run's files.
/// Draws every extracted run's setup image where it is missing or older than the run's
/// summary; what could not be drawn, one problem a run.
fn setup_images(manifest: &Manifest, out: &Path) -> Vec<String> {
    use rayon::prelude::*;
    let runs: Vec<(&Level, &crate::experiment::manifest::Run)> = manifest
        .levels
        .iter()
        .flat_map(|l| l.runs.iter().map(move |r| (l, r)))
        .collect();
    runs.par_iter()
        .filter_map(|(level, run)| {
            let dir = run_dir(out, level);
            let files = Outputs::in_dir(&dir, &run.name);
            let (summary, png) = (files.summary_json.clone(), files.sibling("setup.png"));
            let modified = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
            match (modified(&summary), modified(&png)) {
                (None, _) => return None,
                (Some(s), Some(i)) if i >= s => return None,
                _ => {}
            }
            draw_setup(&summary, &run.footage, &png)
                .err()
                .map(|e| format!("run {}: setup image not drawn: {e:#}", run.id))
        })
        .collect()
}

/// The ring-down's figure from `ring_down.json` and its extraction's frames.
fn ring_down_figure(
    out: &Path,
    run: &crate::experiment::manifest::RingDownRun,
) -> anyhow::Result<Figure> {
    let results = ResultsDir::new(out);
    let json = results.ring_down_json();
    let ring = crate::experiment::ring_down::RingDown::read(&json)?.with_context(|| {
        format!(
            "{} (the ring-down was not analysed: see `beamscope frf`)",
            json.display()
        )
    })?;
    let outputs = crate::extract::files::Outputs::in_dir(&results.ring_down_dir(), &run.name);
    let frames = crate::records::read_frames_csv(&outputs.frames_csv)?;
    figures::ring_down(&ring, &frames)
}

fn draw_setup(summary: &Path, footage: &Path, png: &Path) -> anyhow::Result<()> {
    let v = read_json(summary)?;
    let p: crate::extract::preview::Preview = serde_json::from_value(v["setup_preview"].clone())
        .with_context(|| {
            format!(
                "{}: no setup preview (extracted by an older beamscope?)",
                summary.display()
            )
        })?;
    let mut src = crate::footage::open(footage)?;
    let frame = src.read_frame(p.setup.frame)?;
    setup_image::write(&frame, &p, png)
}

fn runs_section(h: &mut String, manifest: &Manifest, out: &Path, rows: &[FrfRow]) {
    h.push_str("<h2 id=\"runs\">Runs</h2>\n<table><tr><th class=\"l\">run</th><th>f (Hz)</th>\
<th>f measured (Hz)</th><th>sweep</th><th class=\"l\">status</th><th>frames ok / low / lost</th>\
<th>mm/px</th><th>w_d peak</th><th>u_d peak</th><th>rotation peak (°)</th><th class=\"l\">branch</th>\
<th>model w_d</th><th class=\"l\">files</th></tr>\n");
    for r in rows {
        let files = manifest
            .levels
            .iter()
            .find(|l| l.name == r.level)
            .and_then(|l| Some((l, l.runs.iter().find(|x| x.id == r.run)?)))
            .map(|(l, run)| {
                let files = Outputs::in_dir(&run_dir(out, l), &run.name);
                [
                    "setup.png",
                    "frames.csv",
                    "shapes.csv",
                    "summary.json",
                    "period.csv",
                    "period_shapes.csv",
                ]
                .iter()
                .map(|ext| (ext, files.sibling(ext)))
                .filter(|(_, p)| p.exists())
                .map(|(ext, p)| format!("<a href=\"{}\">{ext}</a>", rel(out, &p)))
                .collect::<Vec<_>>()
                .join(" ")
            })
            .unwrap_or_default();
        let _ = writeln!(
            h,
            "<tr{cls}><td class=\"l\">{run}</td><td>{f}</td><td>{fm}</td><td>{sw}</td><td class=\"l\">{st}</td>\
<td>{ok} / {lq} / {lost}</td><td>{mm}</td><td>{w}</td><td>{u}</td><td>{rot}</td><td class=\"l\">{br}</td>\
<td>{wm}</td><td class=\"l\">{files}</td></tr>",
            cls = if r.usable() { "" } else { " class=\"bad\"" },
            run = esc(&r.run),
            f = r.f_hz,
            fm = num(r.f_measured_hz, 4),
            sw = esc(r.sweep.as_deref().unwrap_or("")),
            st = esc(r.status.name()),
            ok = r.frames_ok.map(|v| v.to_string()).unwrap_or_default(),
            lq = r.frames_low_quality.map(|v| v.to_string()).unwrap_or_default(),
            lost = r.frames_lost.map(|v| v.to_string()).unwrap_or_default(),
            mm = num(r.mm_per_px, 4),
            w = num(r.w_d_peak, 4),
            u = num(r.u_d_peak, 4),
            rot = num(r.rot_peak_deg, 2),
            br = esc(r.branch.as_deref().unwrap_or("")),
            wm = num(r.w_d_model, 4),
        );
    }
    h.push_str("</table>\n");
    if let Some(r) = &manifest.ring_down {
        ring_down_files(h, out, r);
    }
}

/// The ring-down's extraction and analysis files, below the runs.
fn ring_down_files(h: &mut String, out: &Path, r: &crate::experiment::manifest::RingDownRun) {
    let results = ResultsDir::new(out);
    let files = Outputs::in_dir(&results.ring_down_dir(), &r.name);
    let links: Vec<String> = ["frames.csv", "shapes.csv", "summary.json"]
        .iter()
        .map(|ext| (ext.to_string(), files.sibling(ext)))
        .chain([("ring_down.json".to_string(), results.ring_down_json())])
        .filter(|(_, p)| p.exists())
        .map(|(name, p)| format!("<a href=\"{}\">{name}</a>", rel(out, &p)))
        .collect();
    let _ = writeln!(
        h,
        "<p>The ring-down <code>{}</code>: {}.</p>",
        esc(&r.footage.display().to_string()),
        if links.is_empty() {
            "not extracted".to_string()
        } else {
            links.join(" ")
        }
    );
}

/// Links to every result file, and the version that wrote them.
fn files_section(h: &mut String, out: &Path) {
    h.push_str("<h2 id=\"files\">Files</h2>\n<ul>\n");
    let mut files: Vec<PathBuf> = vec![out.join("frf.csv"), out.join("calibration.json")];
    if let Ok(rd) = std::fs::read_dir(out.join("model")) {
        let mut m: Vec<PathBuf> = rd.flatten().map(|e| e.path()).collect();
        m.sort();
        files.extend(m);
    }
    for p in files.iter().filter(|p| p.exists()) {
        let _ = writeln!(
            h,
            "<li><a href=\"{}\">{}</a></li>",
            rel(out, p),
            esc(&p.strip_prefix(out).unwrap_or(p).to_string_lossy())
        );
    }
    h.push_str("</ul>\n<p>Written by beamscope ");
    h.push_str(env!("CARGO_PKG_VERSION"));
    h.push_str(".</p>\n</body></html>\n");
}

fn html_page(
    manifest: &Manifest,
    out: &Path,
    rows: &[FrfRow],
    calibration: Option<&CalibrationFile>,
    figures: &[WrittenFigure],
    overlays: &[PathBuf],
    problems: &[String],
) -> String {
    let mut h = String::new();
    page_header(&mut h, manifest);
    problems_section(&mut h, rows, problems);
    h.push_str("<h2 id=\"calibration\">Calibration</h2>\n");
    match calibration {
        Some(c) => calibration_section(&mut h, c),
        None => h.push_str("<p>Not calibrated (see the problems above).</p>\n"),
    }
    figures_section(&mut h, out, figures, overlays);
    runs_section(&mut h, manifest, out, rows);
    files_section(&mut h, out);
    h
}
