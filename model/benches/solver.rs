//! Solver benchmark (`cargo bench -p beamscope-model`): the whole 8–11 Hz curve at
//! a_z = 0.3027 with N = 6 and stability by continuation, the same curve by brute force
//! (time integration to steady state, sweeping up and down), and time against accuracy
//! over the number of modes, the quadrature order and the integration tolerance.
//! Writes bench/solver.json at the workspace root.

use beamscope_model::continuation::{
    continue_branch, BifurcationKind, Branch, ContinuationSettings, OrbitMethod, Silent,
};
use beamscope_model::harmonic::{harmonic_orbit, HarmonicBalance, HarmonicSettings};
use beamscope_model::integrate::Tolerances;
use beamscope_model::orbit::{peaks_of, periodic_orbit, simulate, tip_history, ShootingSettings};
use beamscope_model::quadrature::QuadratureOrder;
use beamscope_model::{BeamGroups, ExactModel, Excitation};
use std::time::Instant;

/// The benchmarked case: the reference beam, N = 6, a_z = 0.3027, 8–11 Hz.
struct Case {
    g: BeamGroups,
    model: ExactModel,
    exc: Excitation,
    w0: f64,
    w1: f64,
    quick: bool,
}

/// The curve by shooting (the reference) and by harmonic balance at several H.
struct Curves {
    shooting_s: f64,
    branch: Branch,
    peak: f64,
    shot_folds: Vec<f64>,
    rows: Vec<String>,
    /// (seconds, points, peak w_d, H) of the default harmonic balance.
    default_run: (f64, usize, f64, usize),
    harmonics: Vec<usize>,
}

fn main() {
    let quick = std::env::var_os("BEAMSCOPE_BENCH_QUICK").is_some();
    let g = BeamGroups::reference();
    let (w0, w1) = (g.omega_from_hz(8.0), g.omega_from_hz(11.0));
    let case = Case {
        g,
        model: ExactModel::new(g, 6, QuadratureOrder::for_modes(6)),
        exc: Excitation {
            a_z: 0.3027,
            eta_d: 0.0037,
            omega: w0,
            drag: 0.0,
        },
        w0,
        w1,
        quick,
    };
    let curves = curve_methods(&case);
    let drag_rows = drag_curves(&case, curves.default_run.0);
    let (brute_s, n_freq, brute) = brute_force(&case);
    let (n_ref, rows) = time_vs_accuracy(&case, &curves);
    let (continuation_s, default_points, default_peak, default_h) = curves.default_run;
    let brute_json: Vec<String> = brute
        .iter()
        .map(|(o, d, w)| format!("[{o:.6},{d},{w:.8}]"))
        .collect();
    let json = format!(
        "{{\n\"machine_cores\": {},\n\"continuation_n6_az0.3027_8_11hz\": {{\"method\": \"harmonic_balance\", \"harmonics\": {default_h}, \"seconds\": {continuation_s:.3}, \"points\": {default_points}, \"peak_w_d\": {default_peak:.6}, \"target_seconds\": 2.0}},\n\"continuation_shooting\": {{\"seconds\": {:.3}, \"points\": {}, \"peak_w_d\": {:.7}, \"folds_hz\": {:?}}},\n\"curve_methods\": [\n{}\n],\n\"drag_curves\": [\n{}\n],\n\"brute_force_sweeps\": {{\"seconds\": {brute_s:.3}, \"frequencies_each_way\": {n_freq}, \"points\": [{}]}},\n\"reference\": \"N={n_ref}, 12x8 quadrature, rtol 1e-10, orbit at 9.45 Hz on the upper branch\",\n\"time_vs_accuracy\": [\n{}\n]\n}}\n",
        std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
        curves.shooting_s,
        curves.branch.points.len(),
        curves.peak,
        curves.shot_folds,
        curves.rows.join(",\n"),
        drag_rows.join(",\n"),
        brute_json.join(","),
        rows.join(",\n")
    );
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../bench");
    std::fs::create_dir_all(&root).unwrap();
    std::fs::write(root.join("solver.json"), json).unwrap();
    println!("wrote bench/solver.json");
}

/// The whole curve, both orbit methods: shooting, then harmonic balance (the default) at
/// several harmonic counts, each compared with shooting's peak and folds.
fn curve_methods(c: &Case) -> Curves {
    let sweep = |method: OrbitMethod| {
        let mut settings = ContinuationSettings::frequency_sweep(c.w0, c.w1);
        settings.method = method;
        let t = Instant::now();
        let branch = continue_branch(&c.model, &c.exc, &settings, None, &mut Silent).unwrap();
        (t.elapsed().as_secs_f64(), branch)
    };
    let summary = |b: &Branch| {
        let peak = b.points.iter().map(|p| p.peaks.w_d).fold(0.0, f64::max);
        let folds: Vec<f64> = b
            .bifurcations
            .iter()
            .filter(|x| x.kind == BifurcationKind::Fold)
            .map(|x| c.g.hz_from_omega(x.parameter_value))
            .collect();
        (peak, folds)
    };
    let (shooting_s, branch) = sweep(OrbitMethod::Shooting);
    let (peak, shot_folds) = summary(&branch);
    println!(
        "shooting continuation, N=6, a_z=0.3027, 8-11 Hz: {shooting_s:.2} s, {} points, peak w_d {peak:.6}, folds {shot_folds:.5?} Hz",
        branch.points.len()
    );
    let harmonics: Vec<usize> = if c.quick {
        vec![12, 20]
    } else {
        vec![8, 12, 16, 20, 24]
    };
    let mut rows = Vec::new();
    let mut default_run = None;
    for &h in &harmonics {
        let set = HarmonicSettings::with_harmonics(h);
        let (secs, b) = sweep(OrbitMethod::HarmonicBalance(set));
        let (p, folds) = summary(&b);
        let fold_err = folds
            .iter()
            .zip(&shot_folds)
            .map(|(a, b)| ((a - b) / b).abs())
            .fold(0.0, f64::max);
        let rel = ((p - peak) / peak).abs();
        println!(
            "harmonic balance H={h}: {secs:.2} s, {} points, peak w_d {p:.6} ({rel:.1e} from shooting), folds {folds:.5?} Hz ({fold_err:.1e})",
            b.points.len()
        );
        rows.push(format!("{{\"method\":\"harmonic_balance\",\"harmonics\":{h},\"time_samples\":{},\"seconds\":{secs:.3},\"points\":{},\"peak_w_d\":{p:.7},\"peak_w_d_rel_to_shooting\":{rel:.3e},\"fold_hz_rel_to_shooting\":{fold_err:.3e},\"folds\":{}}}", set.time_samples, b.points.len(), folds.len()));
        if set == HarmonicSettings::default() {
            default_run = Some((secs, b.points.len(), p, h));
        }
    }
    Curves {
        shooting_s,
        branch,
        peak,
        shot_folds,
        rows,
        default_run: default_run.expect("the default harmonics are in the sweep"),
        harmonics,
    }
}

/// The same curve in air by the default harmonic balance: a drag group small enough to
/// keep the overhang (D = 0.01, a strip about twelve times as thick as the reference, or a
/// low C_d) and the reference strip's with C_d = 1.5 (D = 0.123, overhang gone). Target:
/// at most 3× the drag-free curve's time, folds and stability included.
fn drag_curves(c: &Case, vacuum_s: f64) -> Vec<String> {
    let mut rows = Vec::new();
    for drag in [0.01, 0.123] {
        let mut settings = ContinuationSettings::frequency_sweep(c.w0, c.w1);
        settings.method = OrbitMethod::harmonic_balance();
        let exc = Excitation { drag, ..c.exc };
        let t = Instant::now();
        let b = continue_branch(&c.model, &exc, &settings, None, &mut Silent).unwrap();
        let secs = t.elapsed().as_secs_f64();
        let peak = b.points.iter().map(|p| p.peaks.w_d).fold(0.0, f64::max);
        let folds = b
            .bifurcations
            .iter()
            .filter(|x| x.kind == BifurcationKind::Fold)
            .count();
        let ratio = secs / vacuum_s;
        println!(
            "in air, D = {drag}: {secs:.2} s ({ratio:.2}x the drag-free curve; target 3x), {} points, {folds} folds, peak w_d {peak:.4}",
            b.points.len()
        );
        rows.push(format!("{{\"drag_group\":{drag},\"seconds\":{secs:.3},\"ratio_to_drag_free\":{ratio:.3},\"target_ratio\":3.0,\"points\":{},\"folds\":{folds},\"peak_w_d\":{peak:.6}}}", b.points.len()));
    }
    rows
}

/// Up and down sweeps, each frequency integrated until the peaks settle: (seconds,
/// frequencies each way, (ω, direction, w_d) per point).
fn brute_force(c: &Case) -> (f64, usize, Vec<(f64, f64, f64)>) {
    let n_freq = if c.quick { 8 } else { 31 };
    let tol = Tolerances::default();
    let t = Instant::now();
    let mut brute = Vec::new();
    for dir in [1.0, -1.0] {
        let mut x = vec![0.0; 12];
        for i in 0..n_freq {
            let f = if dir > 0.0 { i } else { n_freq - 1 - i } as f64;
            let omega = c.w0 + (c.w1 - c.w0) * f / (n_freq - 1) as f64;
            let e = Excitation { omega, ..c.exc };
            let mut last = f64::NAN;
            for _ in 0..60 {
                let sim = simulate(&c.model, &e, &x, 10, 256, &tol).unwrap();
                let p = peaks_of(&tip_history(&c.model, sim.periods.last().unwrap()));
                x = sim.end;
                if ((p.w_d - last) / p.w_d).abs() < 1e-6 {
                    break;
                }
                last = p.w_d;
            }
            brute.push((omega, dir, last));
        }
    }
    let brute_s = t.elapsed().as_secs_f64();
    println!("brute force, {n_freq} frequencies up and down: {brute_s:.2} s");
    (brute_s, n_freq, brute)
}

/// Time against accuracy of one orbit at 9.45 Hz on the upper branch over the modes, the
/// quadrature, the tolerance and the harmonics (reference: N = 12, fine rule, rtol 1e-10).
fn time_vs_accuracy(c: &Case, curves: &Curves) -> (usize, Vec<String>) {
    let omega = c.g.omega_from_hz(9.45);
    let exc = Excitation { omega, ..c.exc };
    let near = curves
        .branch
        .points
        .iter()
        .min_by(|a, b| {
            (a.parameter_value - omega)
                .abs()
                .total_cmp(&(b.parameter_value - omega).abs())
        })
        .unwrap();
    let orbit_for = |n: usize, order: QuadratureOrder, rtol: f64| {
        let m = ExactModel::new(c.g, n, order);
        let mut guess = vec![0.0; 2 * n];
        let k = n.min(6);
        guess[..k].copy_from_slice(&near.x0[..k]);
        guess[n..n + k].copy_from_slice(&near.x0[6..6 + k]);
        let s = ShootingSettings {
            tolerances: Tolerances {
                rtol,
                atol: rtol,
                max_steps: 2_000_000,
            },
            ..Default::default()
        };
        let t = Instant::now();
        let o = periodic_orbit(&m, &exc, &guess, &s).unwrap();
        (t.elapsed().as_secs_f64(), o.peaks)
    };
    let n_ref = if c.quick { 8 } else { 12 };
    let fine = QuadratureOrder {
        panels: 12,
        points_per_panel: 8,
    };
    let (_, reference) = orbit_for(n_ref, fine, 1e-10);
    let row = |setting: &str, value: String, s: f64, p: &beamscope_model::orbit::Peaks| {
        format!("{{\"setting\":\"{setting}\",\"value\":{value},\"seconds\":{s:.4},\"w_d_rel_error\":{:.3e},\"rot_rel_error\":{:.3e}}}", (p.w_d / reference.w_d - 1.0).abs(), (p.rotation_deg / reference.rotation_deg - 1.0).abs())
    };
    let mut rows = Vec::new();
    let modes: &[usize] = if c.quick {
        &[2, 4, 6]
    } else {
        &[2, 4, 6, 8, 10]
    };
    for &n in modes {
        let (s, p) = orbit_for(n, QuadratureOrder::for_modes(n), 1e-8);
        rows.push(row("modes", n.to_string(), s, &p));
        println!(
            "N={n}: {s:.3} s per orbit, w_d error {:.2e}",
            (p.w_d / reference.w_d - 1.0).abs()
        );
    }
    for panels in [2, 3, 4, 6] {
        let order = QuadratureOrder {
            panels,
            points_per_panel: 8,
        };
        let (s, p) = orbit_for(6, order, 1e-8);
        rows.push(row("quadrature_panels_x8", panels.to_string(), s, &p));
    }
    for rtol in [1e-6, 1e-7, 1e-8, 1e-9] {
        let (s, p) = orbit_for(6, QuadratureOrder::for_modes(6), rtol);
        rows.push(row("rtol", format!("{rtol:e}"), s, &p));
    }
    // harmonic balance per orbit, N = 6, started from the shot orbit's own samples
    let shot = periodic_orbit(&c.model, &exc, &near.x0, &ShootingSettings::default()).unwrap();
    for &h in &curves.harmonics {
        let mut hb = HarmonicBalance::new(&c.model, HarmonicSettings::with_harmonics(h)).unwrap();
        let guess = hb.from_states(&shot.samples);
        let t = Instant::now();
        let o = harmonic_orbit(&mut hb, &exc, Some(&guess)).unwrap();
        let s = t.elapsed().as_secs_f64();
        rows.push(row("harmonics (balance, N=6)", h.to_string(), s, &o.peaks));
    }
    (n_ref, rows)
}
