//! The benchmark charts, drawn from `bench/*.json` by the developers' `beamscope
//! bench-charts` (never in a user's report): [`bench_calibration`] (η_d and f₁ errors
//! against runs per level and cycles, beside the calibration time), [`bench_extract`]
//! (extraction speed against accuracy), [`bench_axis`] (the rest axis against roll) and
//! [`bench_solver`] (the model solver's time against its accuracy).

use super::plot::{palette, Figure, Mark, Panel, Series, BLUE, GREEN, GREY, ORANGE, PURPLE, RED};
use anyhow::{bail, Context};
use plotters::style::RGBColor;
use std::path::Path;

/// The calibration's speed against accuracy from `bench/calibration.json`: η_d's error
/// (with its σ) against the runs per level and against the cycles recorded, and the time
/// each calibration took.
pub fn bench_calibration(path: &Path) -> anyhow::Result<Figure> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{}: invalid JSON", path.display()))?;
    let Some(variants) = v["variants"].as_array() else {
        bail!("{}: no variants", path.display());
    };
    let full_runs = variants
        .iter()
        .filter_map(|x| x["runs"].as_f64())
        .fold(0.0, f64::max);
    let full_cycles = variants
        .iter()
        .filter_map(|x| x["cycles"].as_f64())
        .fold(0.0, f64::max);
    // the runs series at the longest recording, the cycles series at 8 runs
    let along = |x: &str, fixed: &str, at: f64| -> Vec<&serde_json::Value> {
        let mut pts: Vec<&serde_json::Value> = variants
            .iter()
            .filter(|e| e[fixed].as_f64() == Some(at) && e["eta_d_error"].is_number())
            .collect();
        pts.sort_by(|a, b| {
            let key = |e: &serde_json::Value| e[x].as_f64().unwrap_or(f64::NAN);
            key(a).total_cmp(&key(b))
        });
        pts
    };
    let error_panel = |x: &str, fixed: &str, at: f64, label: &str, title: String| {
        let pts = along(x, fixed, at);
        let xy = |e: &serde_json::Value| {
            (
                e[x].as_f64().unwrap_or(f64::NAN),
                100.0 * e["eta_d_error"].as_f64().unwrap_or(f64::NAN),
            )
        };
        let mut errors = Series::new("η_d error", Mark::Circle, BLUE)
            .with_points(pts.iter().map(|e| xy(e)).collect());
        errors.size = 5;
        let mut bars = Series::new("±σ", Mark::ErrorBar, BLUE);
        for e in &pts {
            let (px, py) = xy(e);
            let sigma = 100.0 * e["eta_d_sigma"].as_f64().unwrap_or(0.0) / 0.0037;
            bars.polylines
                .push(vec![(px, py - sigma), (px, py + sigma)]);
        }
        let fixed_f1: Vec<(f64, f64)> = pts
            .iter()
            .filter(|e| e["f1_fitted"] == true)
            .filter_map(|e| Some((e[x].as_f64()?, 100.0 * e["f1_error"].as_f64()?)))
            .collect();
        let f1 = Series::new("f₁ error (fitted)", Mark::Circle, RED).with_points(fixed_f1);
        let target = Series::new("η_d target ±2 %", Mark::Dashed, GREY).with_points(
            pts.iter()
                .map(|e| (e[x].as_f64().unwrap_or(0.0), 2.0))
                .collect(),
        );
        Panel {
            title,
            x_label: label.into(),
            y_label: "error (%)".into(),
            series: vec![errors, bars, f1, target],
            ..Default::default()
        }
    };
    let mut time = Vec::new();
    for (x, fixed, at, name, colour) in [
        ("runs", "cycles", full_cycles, "against runs", BLUE),
        ("cycles", "runs", 8.0, "against cycles", ORANGE),
    ] {
        let pts: Vec<(f64, f64)> = along(x, fixed, at)
            .iter()
            .filter_map(|e| Some((e[x].as_f64()?, e["calibration_seconds"].as_f64()?)))
            .collect();
        time.push(Series::new(name, Mark::Circle, colour).with_points(pts));
    }
    Ok(Figure {
        name: "bench_calibration".into(),
        caption: "Calibration: η_d and f₁ errors against runs per level and cycles recorded, and the time (0.2 g, rendered, η_d = 0.0037)".into(),
        columns: 3,
        size: (1800, 560),
        panels: vec![
            error_panel("runs", "cycles", full_cycles, "runs per level", format!("{full_cycles} cycles a run")),
            error_panel("cycles", "runs", 8.0, "cycles recorded a run", "8 runs".into()),
            Panel {
                title: format!("calibration time (up to {full_runs} runs)"),
                x_label: "runs per level, or cycles a run".into(),
                y_label: "seconds".into(),
                series: time,
                legend_lower_right: true,
                ..Default::default()
            },
        ],
    })
}

/// Extraction speed against accuracy from `bench/extract.json`: one point per method and
/// setting, as ms per frame against the centreline and the tip-rotation error.
pub fn bench_extract(path: &Path) -> anyhow::Result<Figure> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{}: invalid JSON", path.display()))?;
    let entries: Vec<&serde_json::Value> = match v.as_array() {
        Some(a) => a.iter().collect(),
        None => vec![&v],
    };
    // a colour per setting, blues and greens for ridge, oranges and reds for canny, the
    // same in both panels
    const RIDGE: [RGBColor; 8] = [
        BLUE,
        RGBColor(23, 190, 207),
        GREEN,
        PURPLE,
        RGBColor(140, 86, 75),
        RGBColor(0, 60, 130),
        RGBColor(120, 160, 40),
        GREY,
    ];
    const CANNY: [RGBColor; 3] = [ORANGE, RED, RGBColor(190, 150, 0)];
    let mut panels = Vec::new();
    for (key, title, y_label) in [
        (
            "centreline_rms_px",
            "centreline",
            "centreline RMS error (px)",
        ),
        (
            "tip_rotation_rms_deg",
            "tip rotation",
            "tip rotation RMS error (deg)",
        ),
    ] {
        let mut series = Vec::new();
        let mut target = None;
        let mut ys = Vec::new();
        for e in &entries {
            let ms = e["ms_per_frame"]
                .as_f64()
                .or_else(|| e["frames_per_second_end_to_end"].as_f64().map(|f| 1e3 / f));
            let err = e["accuracy"][key].as_f64();
            let (Some(ms), Some(err)) = (ms, err) else {
                continue;
            };
            let method = e["method"].as_str().unwrap_or("?");
            let same_method = series
                .iter()
                .filter(|s: &&Series| s.name.starts_with(method))
                .count();
            let colour = if method == "canny" {
                CANNY[same_method % CANNY.len()]
            } else {
                RIDGE[same_method % RIDGE.len()]
            };
            let name = format!("{method} {}", e["setting"].as_str().unwrap_or("defaults"));
            let mut s =
                Series::new(name, Mark::Circle, colour).with_points(vec![(ms, err.max(1e-6))]);
            s.legend = panels.is_empty();
            series.push(s);
            ys.push(err.max(1e-6));
            target = target.or(e["target_frames_per_second"].as_f64());
        }
        if series.is_empty() {
            bail!("{}: no entries with ms_per_frame and {key}", path.display());
        }
        if let Some(t) = target {
            let (lo, hi) = ys
                .iter()
                .fold((f64::INFINITY, 0.0f64), |(a, b), &y| (a.min(y), b.max(y)));
            let mut s = Series::new(format!("target: {t} frames/s"), Mark::Dashed, GREY)
                .with_points(vec![(1e3 / t, 0.7 * lo), (1e3 / t, 1.4 * hi)]);
            s.legend = panels.is_empty();
            series.push(s);
        }
        panels.push(Panel {
            title: title.into(),
            x_label: "ms per frame, end to end (2 cores)".into(),
            y_label: y_label.into(),
            x_log: true,
            y_log: true,
            series,
            legend_lower_right: true,
            ..Default::default()
        });
    }
    let footage = entries
        .first()
        .and_then(|e| e["footage"].as_str())
        .unwrap_or("");
    Ok(Figure {
        name: "bench_extract".into(),
        caption: format!(
            "Extraction: speed against accuracy, every method and setting ({footage})"
        ),
        columns: 2,
        size: (1500, 640),
        panels,
    })
}

/// The rest axis's benchmark from `bench/axis.json` (scripts/bench/axis.sh): the tip's
/// transverse error against the roll error, for the beam's axis and the block's on every
/// scene; and the roll error and the tip's error against the frames the beam's axis was
/// taken from.
pub fn bench_axis(path: &Path) -> anyhow::Result<Figure> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{}: invalid JSON", path.display()))?;
    let (Some(scenes), Some(cuts)) = (v["scenes"].as_array(), v["frames_for_the_axis"].as_array())
    else {
        bail!("{}: no scenes or frames_for_the_axis", path.display());
    };
    // log axes: an exact roll is drawn at the floor
    let floor = 1e-5;
    let point = |e: &serde_json::Value, x: &str, y: &str| -> Option<(f64, f64)> {
        Some((e[x].as_f64()?.abs().max(floor), e[y].as_f64()?.max(1e-4)))
    };
    let mut errors = Vec::new();
    for (key, name, colour) in [
        ("beam_axis", "the beam's axis (steady motion)", BLUE),
        ("block_axis", "the block's axis", ORANGE),
        ("true_axis", "the true axis, given (drawn at 1e-5°)", GREY),
    ] {
        let pts: Vec<_> = scenes
            .iter()
            .filter_map(|s| point(&s[key], "roll_error_deg", "tip_w_rms_px"))
            .collect();
        errors.push(Series::new(name, Mark::Circle, colour).with_points(pts));
    }
    let tip_target = v["targets"]["tip_w_u_px"].as_f64().unwrap_or(0.05);
    let roll_target = v["targets"]["roll_error_deg"].as_f64().unwrap_or(0.005);
    errors.push(
        Series::new(
            format!("targets: {roll_target}°, {tip_target} px"),
            Mark::Dashed,
            GREY,
        )
        .with_points(vec![(roll_target, 1e-2), (roll_target, 10.0)]),
    );
    errors.push({
        let mut s = Series::new("", Mark::Dashed, GREY)
            .with_points(vec![(floor, tip_target), (1.0, tip_target)]);
        s.legend = false;
        s
    });
    // one series per source of the axis, of `field` (floored for the log axis) against
    // the frames used
    let against_frames = |field: &str, floor: f64| -> Vec<Series> {
        [
            ("steady_motion", "the beam's axis", BLUE),
            ("block", "too few cycles: the block's", ORANGE),
        ]
        .into_iter()
        .map(|(source, name, colour)| {
            let pts: Vec<_> = cuts
                .iter()
                .filter(|c| c["source"] == source)
                .filter_map(|c| Some((c["frames"].as_f64()?, c[field].as_f64()?.abs().max(floor))))
                .collect();
            Series::new(name, Mark::Circle, colour).with_points(pts)
        })
        .collect()
    };
    let mut by_frames = against_frames("roll_error_deg", floor);
    let frames: Vec<f64> = cuts.iter().filter_map(|c| c["frames"].as_f64()).collect();
    let (f0, f1) = frames
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), &f| (a.min(f), b.max(f)));
    by_frames.push(
        Series::new(format!("target {roll_target}°"), Mark::Dashed, GREY)
            .with_points(vec![(f0, roll_target), (f1, roll_target)]),
    );
    // what the axis's frames cost at the tip: the measure, beside the roll's
    let mut tip_by_frames = against_frames("tip_w_rms_px", 1e-4);
    tip_by_frames.push(
        Series::new(format!("target {tip_target} px"), Mark::Dashed, GREY)
            .with_points(vec![(f0, tip_target), (f1, tip_target)]),
    );
    Ok(Figure {
        name: "bench_axis".into(),
        caption: "The rest axis on rendered 1024² scenes, the scale given (bench/axis.json)".into(),
        columns: 3,
        size: (2100, 640),
        panels: vec![
            Panel {
                title: "tip error against roll error, every scene".into(),
                x_label: "|roll error| (deg)".into(),
                y_label: "tip w RMS error (px)".into(),
                x_log: true,
                y_log: true,
                series: errors,
                legend_lower_right: true,
                ..Default::default()
            },
            Panel {
                title: "roll error against frames for the axis (askew scene)".into(),
                x_label: "frames (400 frames/s, 43.5 a cycle)".into(),
                y_label: "|roll error| (deg)".into(),
                y_log: true,
                series: by_frames,
                ..Default::default()
            },
            Panel {
                title: "tip error against frames for the axis (askew scene)".into(),
                x_label: "frames (400 frames/s, 43.5 a cycle)".into(),
                y_label: "tip w RMS error (px)".into(),
                y_log: true,
                series: tip_by_frames,
                ..Default::default()
            },
        ],
    })
}

/// Solver time against accuracy from `bench/solver.json` (`time_vs_accuracy`), one series
/// per setting that was varied.
pub fn bench_solver(path: &Path) -> anyhow::Result<Figure> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{}: invalid JSON", path.display()))?;
    let Some(points) = v["time_vs_accuracy"].as_array() else {
        bail!("{}: no time_vs_accuracy", path.display());
    };
    let mut settings: Vec<String> = Vec::new();
    for p in points {
        let s = p["setting"].as_str().unwrap_or("?").to_string();
        if !settings.contains(&s) {
            settings.push(s);
        }
    }
    let series = settings
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let pts = points
                .iter()
                .filter(|p| p["setting"].as_str() == Some(s))
                .filter_map(|p| {
                    Some((
                        p["seconds"].as_f64()?,
                        p["w_d_rel_error"].as_f64()?.max(1e-12),
                    ))
                })
                .collect();
            Series::new(format!("varying {s}"), Mark::Circle, palette(i)).with_points(pts)
        })
        .collect();
    let mut panels = vec![Panel {
        title: format!(
            "one orbit; reference: {}",
            v["reference"].as_str().unwrap_or("?")
        ),
        x_label: "seconds per orbit".into(),
        y_label: "relative error of peak w_d".into(),
        x_log: true,
        y_log: true,
        series,
        ..Default::default()
    }];
    // the whole curve by harmonic balance, against the same curve by shooting
    if let Some(curves) = v["curve_methods"].as_array() {
        let pick = |key: &str| -> Vec<(f64, f64)> {
            curves
                .iter()
                .filter_map(|c| Some((c["seconds"].as_f64()?, c[key].as_f64()?.max(1e-12))))
                .collect()
        };
        let h: Vec<String> = curves
            .iter()
            .filter_map(|c| c["harmonics"].as_u64().map(|h| h.to_string()))
            .collect();
        panels.push(Panel {
            title: format!(
                "whole 8-11 Hz curve, a_z = 0.3027, N = 6: shooting {:.1} s, brute force {:.0} s, target {:.0} s",
                v["continuation_shooting"]["seconds"].as_f64().unwrap_or(f64::NAN),
                v["brute_force_sweeps"]["seconds"].as_f64().unwrap_or(f64::NAN),
                v["continuation_n6_az0.3027_8_11hz"]["target_seconds"]
                    .as_f64()
                    .unwrap_or(f64::NAN),
            ),
            x_label: "seconds for the curve (harmonic balance)".into(),
            y_label: "relative difference from the shot curve".into(),
            x_log: true,
            y_log: true,
            series: vec![
                Series::new(
                    format!("peak w_d, H = {}", h.join(", ")),
                    Mark::Circle,
                    palette(0),
                )
                .with_points(pick("peak_w_d_rel_to_shooting")),
                Series::new("fold frequencies".to_string(), Mark::Circle, palette(1))
                    .with_points(pick("fold_hz_rel_to_shooting")),
            ],
            ..Default::default()
        });
    }
    Ok(Figure {
        name: "bench_solver".into(),
        caption: "Solver: time against accuracy, per orbit and per curve".into(),
        columns: panels.len(),
        size: (900 * panels.len() as u32, 600),
        panels,
    })
}
