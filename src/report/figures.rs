//! The paper's figures for any experiment, each built from result files only (never from
//! in-memory state of an earlier stage), so a report can be redrawn from a results folder:
//! - [`frequency_response`]: measured peaks as circles, the model as lines (stable solid,
//!   unstable dashed), w_d and u_d (Figs. 4 and 7);
//! - [`shapes_over_period`]: superposed shapes over one period at the peak run (Figs. 5, 8);
//! - [`tip_histories`]: tip w, u and rotation over one period (Figs. 6 and 10);
//! - [`frame_with_centreline`]: a recorded frame with the extracted centreline as red
//!   circles beside the model's shape at the same base phase (Figs. 3 and 9);
//! - [`exact_vs_third_order`] and [`convergence_in_modes`] from the bundled model output
//!   (Figs. 11 and 12), embedded in the binary ([`crate::bundled`]);
//! - [`calibration_profile`]: the calibration's objective against η_d (each level's and
//!   the joint one where fitted) and against f₁ where fitted, with the chosen values and
//!   their intervals;
//! - [`ring_down`]: the ring-down's tip against time with the fitted envelope, and its
//!   damped frequency against the amplitude squared, carried to zero amplitude;
//!
//! The benchmark charts (`bench/*.json`, for the developers' `beamscope bench-charts`) are
//! in [`super::bench_charts`].

use super::plot::{palette, Figure, Mark, Panel, Picture, Series, BLUE, GREY, ORANGE, PURPLE, RED};
use super::tables::{ResponseCurve, ShapePeriod, Table, TipPeriod};
use crate::experiment::frf::FrfRow;
use anyhow::bail;
use plotters::style::RGBColor;
use std::path::Path;

/// Phases drawn in the shapes figure.
pub const SHAPE_PHASES: usize = 8;

fn model_series(curve: &ResponseCurve, y: &[f64], name: &str, colour: RGBColor) -> Vec<Series> {
    let (stable, unstable) = curve.pieces(y);
    let mut s = Series::new(format!("{name} stable"), Mark::Line, colour);
    s.polylines = stable;
    let mut u = Series::new(format!("{name} unstable"), Mark::Dashed, colour);
    u.polylines = unstable;
    vec![s, u]
}

/// Measured w_d and u_d peaks and the tip's lag behind the base of one level's usable runs
/// against the model response, and, where the model has air drag, against the model with
/// Kelvin–Voigt damping alone.
pub fn frequency_response(
    level: &str,
    base_rms_g: f64,
    length_mm: f64,
    rows: &[FrfRow],
    model: Option<&ResponseCurve>,
    kelvin_voigt_alone: Option<&ResponseCurve>,
) -> Figure {
    let usable: Vec<&FrfRow> = rows.iter().filter(|r| r.usable()).collect();
    let measured = |down: bool, pick: fn(&FrfRow) -> Option<f64>| -> Vec<(f64, f64)> {
        usable
            .iter()
            .filter(|r| (r.sweep.as_deref() == Some("down")) == down)
            .filter_map(|r| Some((r.f_hz, pick(r)?)))
            .collect()
    };
    // ±1 cycle-to-cycle standard deviation of each run's peak, where it was measured
    let bars = |spread: fn(&FrfRow) -> Option<f64>, pick: fn(&FrfRow) -> Option<f64>| {
        let mut s = Series::new("±1 s.d. over the steady cycles", Mark::ErrorBar, GREY);
        s.polylines = usable
            .iter()
            .filter_map(|r| {
                let (y, sd) = (pick(r)?, spread(r)?);
                (sd > 0.0).then(|| vec![(r.f_hz, y - sd), (r.f_hz, y + sd)])
            })
            .collect();
        s
    };
    type Pick = fn(&FrfRow) -> Option<f64>;
    let mut panels = Vec::new();
    type Curve = fn(&ResponseCurve) -> Option<Vec<f64>>;
    let amplitude_label = |q: &str| format!("{q} = {}/L  (L = {length_mm:.1} mm)", &q[..1]);
    for (quantity, title, y_label, pick, spread, model_y) in [
        (
            "w_d",
            "peak tip w_d".to_string(),
            amplitude_label("w_d"),
            (|r: &FrfRow| r.w_d_peak) as Pick,
            (|r: &FrfRow| r.w_d_spread) as Pick,
            (|m: &ResponseCurve| Some(m.w_d.clone())) as Curve,
        ),
        (
            "u_d",
            "peak tip u_d".to_string(),
            amplitude_label("u_d"),
            |r: &FrfRow| r.u_d_peak,
            |r: &FrfRow| r.u_d_spread,
            |m: &ResponseCurve| Some(m.u_d.clone()),
        ),
        (
            "lag",
            "tip w behind the base".to_string(),
            "lag of w's fundamental (deg)".to_string(),
            |r: &FrfRow| r.w_lag_deg,
            |r: &FrfRow| r.w_lag_spread_deg,
            |m: &ResponseCurve| m.w_lag_deg.clone(),
        ),
    ] {
        let mut series = vec![
            bars(spread, pick),
            Series::new("measured, sweep up", Mark::Circle, BLUE)
                .with_points(measured(false, pick)),
            Series::new("measured, sweep down", Mark::Circle, RED)
                .with_points(measured(true, pick)),
        ];
        series.retain(|s| !s.polylines.is_empty());
        if quantity == "lag" && series.is_empty() {
            continue; // runs measured before the lag was
        }
        if let Some((m, y)) = model.and_then(|m| Some((m, model_y(m)?))) {
            let name = if kelvin_voigt_alone.is_some() {
                "model with air drag"
            } else {
                "model"
            };
            series.extend(model_series(m, &y, name, ORANGE));
        }
        if let Some((kv, y)) = kelvin_voigt_alone.and_then(|kv| Some((kv, model_y(kv)?))) {
            series.extend(model_series(kv, &y, "Kelvin–Voigt alone", PURPLE));
        }
        panels.push(Panel {
            title,
            x_label: "excitation frequency (Hz)".into(),
            // amplitudes dimensionless as the paper plots them, with L to read them in mm
            y_label,
            series,
            ..Default::default()
        });
    }
    Figure {
        name: format!("frf_{}", file_safe(level)),
        caption: format!("Frequency response at {level} ({base_rms_g} g RMS)"),
        columns: panels.len(),
        size: (700 * panels.len() as u32, 560),
        panels,
    }
}

/// The measured phase bins nearest j/`n` of the period, j = 0..n.
fn chosen_phases(phases: &[f64], n: usize) -> Vec<usize> {
    (0..n)
        .filter_map(|j| {
            let target = j as f64 / n as f64;
            phases
                .iter()
                .enumerate()
                .min_by(|a, b| {
                    let d = |p: f64| ((p - target + 0.5).rem_euclid(1.0) - 0.5).abs();
                    d(*a.1).total_cmp(&d(*b.1))
                })
                .map(|(i, _)| i)
        })
        .collect()
}

/// Lab-frame shape points: (w_d, x_d) with x_d = s_d + u_d along the undeformed axis.
fn lab_points(shape: &[[f64; 2]], every: usize) -> Vec<(f64, f64)> {
    let n = shape.len();
    shape
        .iter()
        .enumerate()
        .filter(|(k, _)| k % every == 0 || *k == n - 1)
        .map(|(k, p)| (p[0], k as f64 / (n.max(2) - 1) as f64 + p[1]))
        .collect()
}

/// Superposed shapes at `SHAPE_PHASES` phases of the period: measured circles, model lines
/// at the same phases.
pub fn shapes_over_period(
    level: &str,
    run: &str,
    length_mm: f64,
    measured: &ShapePeriod,
    model: Option<&ShapePeriod>,
) -> Figure {
    let mut series = Vec::new();
    for (j, &i) in chosen_phases(&measured.phase, SHAPE_PHASES)
        .iter()
        .enumerate()
    {
        let colour = palette(j);
        let phase = measured.phase[i];
        // the colour key: one legend entry per instant
        let m = Series::new(format!("t/T = {phase:.2}"), Mark::Circle, colour)
            .with_points(lab_points(&measured.shapes[i], 2));
        series.push(m);
        if let Some(shape) = model.and_then(|mp| mp.at(phase)) {
            let mut s = Series::new(format!("model, t/T = {phase:.2}"), Mark::Line, colour)
                .with_points(lab_points(&shape, 1));
            s.legend = false;
            series.push(s);
        }
    }
    // legend entries for the two marks, in grey
    let mut key = vec![Series::new("measured (circles)", Mark::Circle, GREY)];
    if model.is_some() {
        key.push(Series::new("model (lines)", Mark::Line, GREY));
    }
    for k in &mut key {
        k.polylines.push(Vec::new());
    }
    series.extend(key);
    Figure {
        name: format!("shapes_{}", file_safe(level)),
        caption: format!("Shapes over one period at {level}, run {run}"),
        columns: 1,
        size: (760, 760),
        panels: vec![Panel {
            title: format!("{SHAPE_PHASES} instants of the period, relative to the clamp"),
            x_label: format!("w/L  (L = {length_mm:.1} mm)"),
            y_label: "x/L along the undeformed axis".into(),
            series,
            equal_aspect: true,
            ..Default::default()
        }],
    }
}

/// Tip w, u and rotation over one period, measured against model.
pub fn tip_histories(
    level: &str,
    run: &str,
    length_mm: f64,
    measured: &TipPeriod,
    model: Option<&TipPeriod>,
) -> Figure {
    let pair = |a: &[f64], b: &[f64]| -> Vec<(f64, f64)> {
        a.iter().zip(b).map(|(&x, &y)| (x, y)).collect()
    };
    let mut panels = Vec::new();
    let (w_label, u_label) = (
        format!("w/L  (L = {length_mm:.1} mm)"),
        format!("u/L  (L = {length_mm:.1} mm)"),
    );
    for (title, y_label, m, md) in [
        (
            "tip transverse displacement",
            w_label.as_str(),
            &measured.w_d,
            model.map(|p| &p.w_d),
        ),
        (
            "tip longitudinal displacement",
            u_label.as_str(),
            &measured.u_d,
            model.map(|p| &p.u_d),
        ),
        (
            "tip rotation",
            "rotation (deg)",
            &measured.rot_deg,
            model.map(|p| &p.rot_deg),
        ),
    ] {
        let mut series =
            vec![Series::new("measured", Mark::Circle, BLUE).with_points(pair(&measured.phase, m))];
        if let (Some(p), Some(y)) = (model, md) {
            series.push(Series::new("model", Mark::Line, ORANGE).with_points(pair(&p.phase, y)));
        }
        panels.push(Panel {
            title: title.into(),
            x_label: "t/T (from the base's upward zero crossing)".into(),
            y_label: y_label.into(),
            x_range: Some((0.0, 1.0)),
            series,
            ..Default::default()
        });
    }
    Figure {
        name: format!("tip_{}", file_safe(level)),
        caption: format!("Tip motion over one period at {level}, run {run}"),
        columns: 3,
        size: (1500, 500),
        panels,
    }
}

/// Where a lab-frame shape lies in the image.
#[derive(Debug, Clone, Copy)]
pub struct ImageFrame {
    pub root_px: [f64; 2],
    pub axis: [f64; 2],
    pub w_dir: [f64; 2],
    pub length_px: f64,
}

impl ImageFrame {
    /// Image point (x, y) of station k of n with (w_d, u_d).
    pub fn to_image(&self, k: usize, n: usize, p: [f64; 2]) -> [f64; 2] {
        let x = (k as f64 / (n.max(2) - 1) as f64 + p[1]) * self.length_px;
        let w = p[0] * self.length_px;
        [
            self.root_px[0] + x * self.axis[0] + w * self.w_dir[0],
            self.root_px[1] + x * self.axis[1] + w * self.w_dir[1],
        ]
    }
}

/// A grey frame crop with the extracted centreline as red circles, beside the measured and
/// the model shape at the frame's base phase.
pub struct FrameFigure<'a> {
    pub level: &'a str,
    pub run: &'a str,
    pub frame: usize,
    pub phase: f64,
    /// Grey values in [0, 1], row-major.
    pub grey: &'a [f32],
    pub width: usize,
    pub height: usize,
    pub image_frame: ImageFrame,
    pub measured: &'a [[f64; 2]],
    pub model: Option<Vec<[f64; 2]>>,
}

pub fn frame_with_centreline(f: &FrameFigure) -> Figure {
    let n = f.measured.len();
    let pts: Vec<[f64; 2]> = (0..n)
        .map(|k| f.image_frame.to_image(k, n, f.measured[k]))
        .collect();
    // crop around the beam and the clamp, with a margin
    let margin = 0.12 * f.image_frame.length_px;
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for p in &pts {
        x0 = x0.min(p[0]);
        x1 = x1.max(p[0]);
        y0 = y0.min(p[1]);
        y1 = y1.max(p[1]);
    }
    let clamp_side = [
        f.image_frame.root_px[0] - 0.15 * f.image_frame.length_px * f.image_frame.axis[0],
        f.image_frame.root_px[1] - 0.15 * f.image_frame.length_px * f.image_frame.axis[1],
    ];
    x0 = x0.min(clamp_side[0]);
    x1 = x1.max(clamp_side[0]);
    y0 = y0.min(clamp_side[1]);
    y1 = y1.max(clamp_side[1]);
    let c0 = ((x0 - margin).floor().max(0.0) as usize).min(f.width - 1);
    let c1 = ((x1 + margin).ceil().max(0.0) as usize).min(f.width - 1);
    let r0 = ((y0 - margin).floor().max(0.0) as usize).min(f.height - 1);
    let r1 = ((y1 + margin).ceil().max(0.0) as usize).min(f.height - 1);
    let (cw, ch) = (c1 - c0 + 1, r1 - r0 + 1);
    // contrast stretch between the 1st and 99th percentiles of the crop
    let mut vals: Vec<f32> = (r0..=r1)
        .flat_map(|r| f.grey[r * f.width + c0..=r * f.width + c1].iter().copied())
        .collect();
    vals.sort_by(|a, b| a.total_cmp(b));
    let lo = vals[vals.len() / 100];
    let hi = vals[vals.len() * 99 / 100].max(lo + 1e-6);
    let mut rgb = Vec::with_capacity(cw * ch * 3);
    for r in r0..=r1 {
        for c in c0..=c1 {
            let v = ((f.grey[r * f.width + c] - lo) / (hi - lo)).clamp(0.0, 1.0);
            let b = (v * 255.0) as u8;
            rgb.extend_from_slice(&[b, b, b]);
        }
    }
    // Pixel centres are at integer coordinates; a pixel spans ±0.5 around its centre.
    let picture = Picture {
        width: cw as u32,
        height: ch as u32,
        rgb,
        x_range: (c0 as f64 - 0.5, c1 as f64 + 0.5),
        y_range: (-(r1 as f64 + 0.5), -(r0 as f64 - 0.5)),
    };
    let image_pts: Vec<(f64, f64)> = pts.iter().map(|p| (p[0], -p[1])).collect();
    let left = Panel {
        title: format!("frame {} (t/T = {:.3})", f.frame, f.phase),
        x_label: "image x (px)".into(),
        y_label: "image y (px)".into(),
        series: vec![Series {
            size: 3,
            ..Series::new(
                format!("extracted centreline, frame {}", f.frame),
                Mark::Circle,
                RED,
            )
            .with_points(image_pts)
        }],
        equal_aspect: true,
        y_negated: true,
        picture: Some(picture),
        ..Default::default()
    };
    let mut right_series =
        vec![Series::new("measured", Mark::Circle, BLUE).with_points(lab_points(f.measured, 2))];
    if let Some(m) = &f.model {
        right_series.push(
            Series::new("model, same phase", Mark::Line, ORANGE).with_points(lab_points(m, 1)),
        );
    }
    let right = Panel {
        title: "shape relative to the clamp".into(),
        x_label: "w/L".into(),
        y_label: "x/L".into(),
        series: right_series,
        equal_aspect: true,
        x_range: Some((-1.05, 1.05)),
        y_range: Some((-0.3, 1.05)),
        ..Default::default()
    };
    Figure {
        name: format!("frame_{}", file_safe(f.level)),
        caption: format!(
            "Recorded frame with the extracted centreline, {}, run {}",
            f.level, f.run
        ),
        columns: 2,
        size: (1400, 680),
        panels: vec![left, right],
    }
}

/// The bundled model output's curves for one figure, as (folder name, response).
fn bundled(prefix: &str) -> anyhow::Result<Vec<(String, ResponseCurve)>> {
    let mut out = Vec::new();
    for c in crate::bundled::curves_named(prefix) {
        let path = Path::new("model/frf").join(c.name).join("branch.csv");
        let table = Table::parse(c.branch_csv.as_bytes(), &path)?;
        out.push((c.name.to_string(), ResponseCurve::from_table(&table)?));
    }
    if out.is_empty() {
        bail!("no bundled output {prefix}*");
    }
    Ok(out)
}

/// Fig. 11: exact and third-order responses at each bundled a_z.
pub fn exact_vs_third_order() -> anyhow::Result<Figure> {
    let all = bundled("fig11-")?;
    let mut levels: Vec<String> = all
        .iter()
        .filter_map(|(n, _)| n.rsplit("-az").next().map(str::to_string))
        .collect();
    levels.sort_by(|a, b| {
        a.parse::<f64>()
            .unwrap_or(0.0)
            .total_cmp(&b.parse::<f64>().unwrap_or(0.0))
    });
    levels.dedup();
    let mut panels = Vec::new();
    for az in &levels {
        let mut series = Vec::new();
        for (name, curve) in all.iter().filter(|(n, _)| n.ends_with(&format!("-az{az}"))) {
            let (label, colour) = if name.contains("third-order") {
                ("third order", ORANGE)
            } else {
                ("exact", BLUE)
            };
            let (st, un) = curve.pieces(&curve.w_d);
            let mut s = Series::new(format!("{label} stable"), Mark::Line, colour);
            s.polylines = st;
            let mut u = Series::new(format!("{label} unstable"), Mark::Dashed, colour);
            u.polylines = un;
            series.push(s);
            series.push(u);
        }
        panels.push(Panel {
            title: format!("a_z = {az}"),
            x_label: "excitation frequency (Hz)".into(),
            y_label: "peak w/L".into(),
            series,
            ..Default::default()
        });
    }
    Ok(Figure {
        name: "fig11_exact_vs_third_order".into(),
        caption: "Exact against third-order model, N = 6 (bundled solver output)".into(),
        columns: 2,
        size: (1400, 1000),
        panels,
    })
}

/// Fig. 12: the exact model's response for N = 1…8 modes at the largest bundled a_z.
pub fn convergence_in_modes() -> anyhow::Result<Figure> {
    let all = bundled("fig12-")?;
    let mut all: Vec<(usize, ResponseCurve)> = all
        .into_iter()
        .filter_map(|(n, c)| {
            let modes = n.split("-n").nth(1)?.split('-').next()?.parse().ok()?;
            Some((modes, c))
        })
        .collect();
    all.sort_by_key(|(n, _)| *n);
    let mut series = Vec::new();
    for (i, (n, curve)) in all.iter().enumerate() {
        let (st, un) = curve.pieces(&curve.w_d);
        let mut s = Series::new(format!("N = {n}"), Mark::Line, palette(i));
        s.polylines = st;
        let mut u = Series::new(format!("N = {n} unstable"), Mark::Dashed, palette(i));
        u.polylines = un;
        u.legend = false;
        series.push(s);
        series.push(u);
    }
    Ok(Figure {
        name: "fig12_convergence_in_modes".into(),
        caption: "Convergence in the number of modes N, exact model, a_z = 0.40 (bundled)".into(),
        columns: 1,
        size: (1000, 650),
        panels: vec![Panel {
            title: "stable solid, unstable dashed".into(),
            x_label: "excitation frequency (Hz)".into(),
            y_label: "peak w/L".into(),
            series,
            ..Default::default()
        }],
    })
}

/// A profile drawn as Δχ² over the interval's criterion, so it crosses 1 at ±σ: its points
/// within 6σ of the chosen x (and below 40), the chosen x and its interval.
fn profile_series(
    name: &str,
    colour: RGBColor,
    points: impl Iterator<Item = (f64, f64)>,
    criterion: f64,
    chosen: (f64, f64),
) -> Vec<Series> {
    let pts: Vec<(f64, f64)> = points
        .filter(|p| p.0.is_finite() && p.1.is_finite())
        .collect();
    let lowest = pts.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
    let (x, sigma) = chosen;
    let window = if sigma.is_finite() && sigma > 0.0 {
        6.0 * sigma
    } else {
        f64::INFINITY
    };
    let curve: Vec<(f64, f64)> = pts
        .iter()
        .filter(|p| (p.0 - x).abs() <= window)
        .map(|p| (p.0, (p.1 - lowest) / criterion))
        .filter(|p| p.1 <= 40.0)
        .collect();
    let mut out = vec![Series::new(name, Mark::Line, colour).with_points(curve)];
    let mut at =
        Series::new(format!("{name}: chosen"), Mark::Circle, colour).with_points(vec![(x, 0.0)]);
    at.legend = false;
    at.size = 5;
    out.push(at);
    if sigma.is_finite() {
        let mut bar = Series::new(format!("{name}: ±σ"), Mark::ErrorBar, colour)
            .with_points(vec![(x - sigma, 1.0), (x + sigma, 1.0)]);
        bar.legend = false;
        out.push(bar);
    }
    out
}

/// The calibration's objective against η_d (the fitted level's, each level's on its own
/// and the joint one where fitted) and against f₁ where it was fitted. Each curve is Δχ²
/// over its interval's criterion (the reduced χ² where above 1), so each crosses 1 at ±σ.
pub fn calibration_profile(
    c: &crate::calibrate::document::CalibrationFile,
) -> anyhow::Result<Figure> {
    let criterion = |reduced: Option<f64>| reduced.unwrap_or(1.0).max(1.0);
    let cal = &c.calibration;
    let mut series = Vec::new();
    let main_sigma = c
        .time_scale_fit
        .as_ref()
        .map_or(cal.eta_d_sigma, |f| f.eta_d_sigma_at_fixed_f1);
    series.extend(profile_series(
        &format!("{} (the fit)", c.level),
        BLUE,
        cal.profile.iter().map(|p| (p.eta_d, p.value)),
        criterion(cal.reduced_chi2),
        (cal.eta_d, main_sigma),
    ));
    if let Some(a) = &c.across_levels {
        for (i, f) in a.fits.iter().filter(|f| f.level != c.level).enumerate() {
            series.extend(profile_series(
                &f.level,
                palette(i + 1),
                f.profile.iter().map(|p| (p.eta_d, p.value)),
                criterion(f.reduced_chi2),
                (f.eta_d, f.eta_d_sigma),
            ));
        }
        if let Some(j) = &a.joint {
            series.extend(profile_series(
                "every level at once",
                GREY,
                j.profile.iter().map(|p| (p.eta_d, p.value)),
                criterion(Some(j.reduced_chi2)),
                (j.eta_d, j.eta_d_sigma),
            ));
        }
    }
    if series.iter().all(|s| s.polylines.is_empty()) {
        bail!("the calibration has no profile");
    }
    let mut panels = vec![Panel {
        title: "objective against the damping (at the time scale used)".into(),
        x_label: "η_d".into(),
        y_label: "Δχ² / criterion (1 at ±σ)".into(),
        series,
        y_range: Some((0.0, 12.0)),
        ..Default::default()
    }];
    if let Some(f) = &c.time_scale_fit {
        let best = f
            .profile
            .iter()
            .map(|p| p.objective)
            .fold(f64::INFINITY, f64::min);
        let dof = (2 * cal.tables.len()).saturating_sub(2).max(1) as f64;
        panels.push(Panel {
            title: format!(
                "f₁ fitted with η_d at level {} (each point a calibration)",
                f.level
            ),
            x_label: "first natural frequency f₁ (Hz)".into(),
            y_label: "Δχ² / criterion (1 at ±σ)".into(),
            series: profile_series(
                "profile over E",
                RED,
                f.profile.iter().map(|p| (p.f1_hz, p.objective)),
                (best / dof).max(1.0),
                (f.f1_hz, f.f1_sigma_hz),
            ),
            y_range: Some((0.0, 12.0)),
            ..Default::default()
        });
    }
    Ok(Figure {
        name: "calibration_profile".into(),
        caption: format!(
            "The calibration's profile: η_d = {} at level {}{}",
            crate::calibrate::levels::with_sigma(c.eta_d, c.eta_d_sigma),
            c.level,
            c.time_scale_fit.as_ref().map_or(String::new(), |f| format!(
                ", f₁ = {}",
                crate::calibrate::levels::with_sigma(f.f1_hz, f.f1_sigma_hz)
            ))
        ),
        columns: panels.len(),
        size: (600 * panels.len() as u32 + 200, 560),
        panels,
    })
}

/// The ring-down: its tip's transverse displacement against time (every `ok` frame) within
/// the fitted envelope, and each window's damped frequency against A² with the value at
/// zero amplitude the calibration uses.
pub fn ring_down(
    ring: &crate::experiment::ring_down::RingDown,
    frames: &[crate::records::FrameRecord],
) -> anyhow::Result<Figure> {
    use crate::experiment::ring_down::AmplitudeTrend;
    if ring.windows.is_empty() {
        bail!("the ring-down has no fitted window");
    }
    let tip: Vec<(f64, f64)> = frames
        .iter()
        .filter(|r| r.status == crate::records::FrameStatus::Ok)
        .filter_map(|r| r.tip_w_mm.map(|w| (r.t_s, w)))
        .collect();
    let mean = tip.iter().map(|p| p.1).sum::<f64>() / tip.len().max(1) as f64;
    let envelope = |sign: f64| -> Vec<(f64, f64)> {
        ring.windows
            .iter()
            .map(|w| (w.t_s, mean + sign * w.amplitude_mm))
            .collect()
    };
    let mut dots = Series::new("tip w (ok frames)", Mark::Line, GREY).with_points(tip);
    dots.size = 1;
    let mut lower = Series::new("envelope", Mark::Dashed, RED).with_points(envelope(-1.0));
    lower.legend = false;
    let decay = Panel {
        title: format!(
            "free decay: ζ₁ = {} ({} windows)",
            crate::calibrate::levels::with_sigma(ring.damping_ratio, ring.damping_ratio_sigma),
            ring.windows.len()
        ),
        x_label: "time (s)".into(),
        y_label: "tip w (mm)".into(),
        series: vec![
            dots,
            Series::new("fitted envelope", Mark::Dashed, RED).with_points(envelope(1.0)),
            lower,
        ],
        ..Default::default()
    };
    let a2 = |w: &crate::experiment::ring_down::RingDownWindow| w.amplitude_mm.powi(2);
    let mut series = vec![Series::new("windows", Mark::Circle, BLUE).with_points(
        ring.windows
            .iter()
            .map(|w| (a2(w), w.f_damped_hz))
            .collect(),
    )];
    for w in &ring.windows {
        let mut bar = Series::new("±σ", Mark::ErrorBar, BLUE).with_points(vec![
            (a2(w), w.f_damped_hz - w.f_damped_sigma_hz),
            (a2(w), w.f_damped_hz + w.f_damped_sigma_hz),
        ]);
        bar.legend = false;
        series.push(bar);
    }
    let top = ring.windows.iter().map(a2).fold(0.0, f64::max);
    let slope = ring.frequency_slope_hz_per_mm2.unwrap_or(0.0);
    series.push(
        Series::new(
            match ring.frequency_trend {
                AmplitudeTrend::Extrapolated => "straight line to A = 0",
                AmplitudeTrend::Mean => "weighted mean (no slope resolved)",
            },
            Mark::Dashed,
            RED,
        )
        .with_points(vec![
            (0.0, ring.f_damped_hz),
            (top, ring.f_damped_hz + slope * top),
        ]),
    );
    let mut at = Series::new("at zero amplitude", Mark::Circle, RED)
        .with_points(vec![(0.0, ring.f_damped_hz)]);
    at.size = 5;
    series.push(at);
    let mut bar = Series::new("at zero amplitude: ±σ", Mark::ErrorBar, RED).with_points(vec![
        (0.0, ring.f_damped_hz - ring.f1_sigma_hz),
        (0.0, ring.f_damped_hz + ring.f1_sigma_hz),
    ]);
    bar.legend = false;
    series.push(bar);
    let backbone = Panel {
        title: format!(
            "damped frequency against amplitude²: f₁ = {} Hz",
            crate::calibrate::levels::with_sigma(ring.f1_hz, ring.f1_sigma_hz)
        ),
        x_label: "tip amplitude² (mm²)".into(),
        y_label: "damped frequency (Hz)".into(),
        series,
        ..Default::default()
    };
    Ok(Figure {
        name: "ring_down".into(),
        caption: format!(
            "The ring-down {}: f₁ = {} Hz, ζ₁ = {}",
            ring.footage.display(),
            crate::calibrate::levels::with_sigma(ring.f1_hz, ring.f1_sigma_hz),
            crate::calibrate::levels::with_sigma(ring.damping_ratio, ring.damping_ratio_sigma)
        ),
        columns: 2,
        size: (1400, 560),
        panels: vec![decay, backbone],
    })
}

/// A name usable in a file name (levels are named like "0.2g").
pub fn file_safe(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '.' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// Reads one level's model response (if calibration wrote it).
pub fn model_curve(out: &Path, level: &str) -> Option<ResponseCurve> {
    ResponseCurve::read(&crate::results::ResultsDir::new(out).model_response_csv(level)).ok()
}

/// The model with Kelvin–Voigt damping alone at `level`, where the calibration's model has
/// air drag.
pub fn kelvin_voigt_alone_curve(out: &Path, level: &str) -> Option<ResponseCurve> {
    ResponseCurve::read(&crate::results::ResultsDir::new(out).kelvin_voigt_alone_csv(level)).ok()
}

#[cfg(test)]
mod profile_tests {
    use super::*;

    #[test]
    fn a_profile_is_drawn_so_that_it_crosses_one_at_its_sigma() {
        // χ² = 7 + criterion·((η − η₀)/σ)²: drawn, it is 1 at η₀ ± σ and 0 at η₀
        let (eta0, sigma, criterion) = (0.0037, 0.00004, 2.5);
        let pts = (0..=200).map(|i| {
            let eta = eta0 + (i as f64 - 100.0) * sigma / 20.0;
            (eta, 7.0 + criterion * ((eta - eta0) / sigma).powi(2))
        });
        let s = profile_series("t", BLUE, pts, criterion, (eta0, sigma));
        let curve = &s[0].polylines[0];
        let at = |x: f64| {
            curve
                .iter()
                .min_by(|a, b| (a.0 - x).abs().total_cmp(&(b.0 - x).abs()))
                .unwrap()
                .1
        };
        assert!(at(eta0).abs() < 1e-9);
        assert!(
            (at(eta0 + sigma) - 1.0).abs() < 1e-6,
            "{}",
            at(eta0 + sigma)
        );
        assert!((at(eta0 - sigma) - 1.0).abs() < 1e-6);
        // within 6σ only
        assert!(curve
            .iter()
            .all(|p| (p.0 - eta0).abs() <= 6.0 * sigma + 1e-12));
        assert_eq!(
            s[2].polylines[0],
            vec![(eta0 - sigma, 1.0), (eta0 + sigma, 1.0)]
        );
    }
}
