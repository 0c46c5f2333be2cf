//! Calibration against runs computed from the model itself, so the truth is exact and the
//! objective alone is tested: a sweep none of whose runs sits on the resonance peak, as in
//! every real sweep. Matching the model's peak to the largest measured run put η_d 12 %
//! high on independently rendered sweeps; each run compared at its own frequency does not.

use beamscope::calibrate::{calibrate, CalibrationSettings, ModelSpec, Objective};
use beamscope::experiment::frf::{FrfRow, RunStatus};
use beamscope_model::continuation::{
    balanced_orbits_crossing, continue_branch, ContinuationSettings, OrbitMethod, Silent,
};
use beamscope_model::orbit::Parameter;
use beamscope_model::quadrature::QuadratureOrder;
use beamscope_model::{BeamGroups, ExactModel, Excitation, ModelKind};

const TRUE_ETA: f64 = 0.0037;

/// The 0.2 g up-sweep at `freqs` (Hz), each run's peaks the model's with 0.1 % spreads.
fn model_sweep(freqs: &[f64]) -> (BeamGroups, f64, Vec<FrfRow>) {
    model_sweep_at("0.2g", 0.2, TRUE_ETA, freqs)
}

/// The up-sweep of level `name` (base RMS `rms_g`) with damping `eta_d` at `freqs`.
fn model_sweep_at(
    name: &str,
    rms_g: f64,
    eta_d: f64,
    freqs: &[f64],
) -> (BeamGroups, f64, Vec<FrfRow>) {
    model_sweep_with(name, rms_g, eta_d, freqs, 4, 0.0)
}

/// As [`model_sweep_at`], from the exact model with `modes` modes and drag group `drag`.
fn model_sweep_with(
    name: &str,
    rms_g: f64,
    eta_d: f64,
    freqs: &[f64],
    modes: usize,
    drag: f64,
) -> (BeamGroups, f64, Vec<FrfRow>) {
    let g = BeamGroups::reference();
    let model = ExactModel::new(g, modes, QuadratureOrder::for_modes(modes));
    let a_z = g.a_z_from_rms_g(rms_g);
    let top = freqs.iter().fold(10.1f64, |a, &f| a.max(f));
    let (w0, w1) = (g.omega_from_hz(8.4), g.omega_from_hz(top + 0.3));
    let exc = Excitation {
        a_z,
        eta_d,
        omega: w0,
        drag,
    };
    let mut s = ContinuationSettings::frequency_sweep(w0, w1);
    s.method = OrbitMethod::harmonic_balance();
    let branch = continue_branch(&model, &exc, &s, None, &mut Silent).unwrap();
    let rows = freqs
        .iter()
        .map(|&f| {
            let orbits =
                balanced_orbits_crossing(&model, &branch, g.omega_from_hz(f), Parameter::Omega);
            // the up-sweep's branch: the first stable orbit met from below
            let o = orbits.iter().find(|o| o.stable()).expect("a stable orbit");
            FrfRow {
                level: name.into(),
                base_rms_g: rms_g,
                run: format!("{name}/f{:05.0}mHz_up", f * 1e3),
                footage: String::new(),
                f_hz: f,
                f_measured_hz: Some(f),
                sweep: Some("up".into()),
                status: RunStatus::Ok,
                note: String::new(),
                cycles_steady: Some(8),
                frames_ok: None,
                frames_low_quality: None,
                frames_lost: None,
                mm_per_px: None,
                w_d_peak: Some(o.peaks.w_d),
                w_d_spread: Some(1e-3 * o.peaks.w_d),
                u_d_peak: Some(o.peaks.u_d),
                u_d_spread: Some(1e-3 * o.peaks.u_d.abs()),
                rot_peak_deg: Some(o.peaks.rotation_deg),
                rot_spread_deg: None,
                w_lag_deg: Some(o.peaks.w_lag_deg),
                w_lag_spread_deg: Some(0.0),
                branch: None,
                w_d_model: None,
                u_d_model: None,
                rot_model_deg: None,
                w_lag_model_deg: None,
            }
        })
        .collect();
    (g, a_z, rows)
}

/// The `curve` objective with the exact model, N = 4 (what `--model auto` takes here).
fn curve_n4() -> CalibrationSettings {
    CalibrationSettings {
        objective: Objective::Curve,
        model: ModelSpec {
            kind: ModelKind::Exact,
            n_modes: 4,
        },
        ..Default::default()
    }
}

#[test]
fn a_sweep_that_misses_the_peak_calibrates_without_bias() {
    // the resonance peak lies near 9.33 Hz; the nearest run is 9.24 Hz
    let freqs = [8.6, 8.9, 9.05, 9.15, 9.24, 9.6, 10.0];
    let (g, a_z, rows) = model_sweep(&freqs);
    let settings = |objective| CalibrationSettings {
        objective,
        model: ModelSpec {
            kind: ModelKind::Exact,
            n_modes: 4,
        },
        ..Default::default()
    };
    let (peak, _) = calibrate(g, a_z, &rows, &settings(Objective::Peak), |_| {}).unwrap();
    let (curve, _) = calibrate(g, a_z, &rows, &settings(Objective::Curve), |_| {}).unwrap();
    eprintln!(
        "first estimate {:.6}, peak {:.6} ± {:.6}, curve {:.6} ± {:.6}",
        peak.eta_first_estimate, peak.eta_d, peak.eta_d_sigma, curve.eta_d, curve.eta_d_sigma
    );
    // the model's peak matched to the largest run: biased high, the old `peak` result
    assert!(
        peak.eta_first_estimate > 1.05 * TRUE_ETA,
        "the case no longer shows the bias: {}",
        peak.eta_first_estimate
    );
    for (name, c) in [("peak", &peak), ("curve", &curve)] {
        let err = c.eta_d / TRUE_ETA - 1.0;
        assert!(err.abs() < 0.005, "{name}: eta_d {} ({err:+.4})", c.eta_d);
        assert!(
            c.eta_d_sigma > 0.0 && c.eta_d_sigma < 0.05 * TRUE_ETA,
            "{name}: σ {}",
            c.eta_d_sigma
        );
    }
    assert_eq!(peak.peak_run, "0.2g/f09240mHz_up");
}

/// The case that once failed: the 0.5 g runs measured from `miss_peak.toml`'s footage
/// (480×320, rendered with N = 6), calibrated with the N = 4 that `--model auto` chooses.
/// The peak's first estimate (0.0055) lies high, far enough at 0.5 g to move the fold below
/// the 9.45 Hz run, which was then assigned to the lower branch, and every bracket ended at
/// the physical bound ("the best eta_d (0.00020) lies at the physical bound").
#[test]
fn a_run_beside_the_fold_keeps_its_upper_branch_when_the_first_estimate_is_high() {
    // (f stated, f measured, w_d, its spread, u_d, its spread), as frf.csv gave them
    let measured = [
        (8.6, 8.600104, 0.325344, 0.000305, 0.063882, 0.000141),
        (9.0, 8.999734, 0.613971, 0.000238, 0.259499, 0.000289),
        (9.2, 9.200440, 0.777588, 0.000178, 0.508668, 0.000609),
        (9.35, 9.349832, 0.835837, 0.000125, 0.763349, 0.000472),
        (9.45, 9.450163, 0.850377, 0.000541, 0.959803, 0.000977),
        (9.7, 9.699638, 0.300288, 0.000023, 0.054390, 0.000003),
        (10.0, 9.999562, 0.197569, 0.000066, 0.023134, 0.000019),
        (10.5, 10.499651, 0.124198, 0.000031, 0.009125, 0.000012),
    ];
    let (_, _, template) = model_sweep_at("0.5g", 0.5, TRUE_ETA, &[9.0]);
    let rows: Vec<FrfRow> = measured
        .iter()
        .map(|&(f, fm, w, ws, u, us)| FrfRow {
            run: format!("0.5g/f{:05.0}mHz_up", f * 1e3),
            f_hz: f,
            f_measured_hz: Some(fm),
            w_d_peak: Some(w),
            w_d_spread: Some(ws),
            u_d_peak: Some(u),
            u_d_spread: Some(us),
            cycles_steady: Some(2),
            // measured before the lag was: the amplitudes alone, as they failed
            w_lag_deg: None,
            ..template[0].clone()
        })
        .collect();
    // the manifest's beam (docs/design.md's reference), as `calibrate` builds it
    let g = beamscope_model::Beam::default().dimensionless().unwrap();
    let a_z = g.a_z_from_rms_g(0.5);
    let (cal, _) = calibrate(g, a_z, &rows, &curve_n4(), |_| {}).unwrap();
    let err = cal.eta_d / TRUE_ETA - 1.0;
    eprintln!(
        "0.5 g: eta_d {:.6} ± {:.6} ({err:+.4}), first estimate {:.6}",
        cal.eta_d, cal.eta_d_sigma, cal.eta_first_estimate
    );
    assert!(err.abs() < 0.03, "eta_d {} ({err:+.4})", cal.eta_d);
    let beside_the_fold = cal
        .assignments
        .iter()
        .find(|a| a.run == "0.5g/f09450mHz_up")
        .unwrap();
    assert_eq!(beside_the_fold.branch, "upper", "{beside_the_fold:?}");
}

#[test]
fn a_narrow_first_bracket_grows_until_the_minimum_is_inside() {
    // a first estimate far off (a prior of 0.05 and a bracket of ±2 %): the bracket must
    // grow on a log scale to reach the truth
    let (g, a_z, rows) = model_sweep(&[8.9, 9.1, 9.24, 9.6, 10.0]);
    let settings = CalibrationSettings {
        objective: Objective::Curve,
        model: ModelSpec {
            kind: ModelKind::Exact,
            n_modes: 4,
        },
        bracket_factor: 1.02,
        peak_tolerance: 0.5,
        eta_prior: 0.005,
        ..Default::default()
    };
    let (cal, _) = calibrate(g, a_z, &rows, &settings, |_| {}).unwrap();
    let err = cal.eta_d / TRUE_ETA - 1.0;
    assert!(err.abs() < 0.005, "eta_d {} ({err:+.4})", cal.eta_d);
    let continued = cal
        .stages
        .iter()
        .filter(|(s, _)| s.starts_with("eta continuation"))
        .count();
    assert!(continued >= 2, "the bracket never grew: {:?}", cal.stages);
}

#[test]
fn runs_all_below_the_resonance_are_warned_of() {
    let (g, a_z, rows) = model_sweep(&[8.6, 8.9, 9.05, 9.15]);
    let settings = curve_n4();
    let (cal, _) = calibrate(g, a_z, &rows, &settings, |_| {}).unwrap();
    assert!(
        cal.warnings
            .iter()
            .any(|w| w.contains("below the model's resonance peak")),
        "{:?}",
        cal.warnings
    );
    // the sweep that straddles the peak has no such warning
    let (g, a_z, rows) = model_sweep(&[8.9, 9.15, 9.24, 9.6, 10.0]);
    let (cal, _) = calibrate(g, a_z, &rows, &settings, |_| {}).unwrap();
    assert!(cal.warnings.is_empty(), "{:?}", cal.warnings);
}

#[test]
fn a_youngs_modulus_three_percent_off_is_fitted_with_the_damping() {
    use beamscope::calibrate::time_scale::{
        calibrate_with_time_scale, first_frequency_hz, with_youngs_factor,
    };
    // the sweep that misses the peak, computed with the true beam; the manifest's E 3 %
    // high (f₁ about 1.5 % high): η_d alone then fails at the physical bound
    let freqs = [8.6, 8.9, 9.05, 9.15, 9.24, 9.6, 10.0];
    let (g, _, rows) = model_sweep(&freqs);
    let settings = curve_n4();
    let true_f1 = first_frequency_hz(g, &settings);
    // the other direction (E low) is the rendered experiment's case (tests/integration/experiment.rs)
    let factor = 1.03;
    let off = with_youngs_factor(g, factor).unwrap();
    let (cal, _, fitted, fit) =
        calibrate_with_time_scale(off, "0.2g", 0.2, &rows, &settings, None, |_| {}).unwrap();
    let (eta_err, f1_err) = (cal.eta_d / TRUE_ETA - 1.0, fit.f1_hz / true_f1 - 1.0);
    eprintln!(
        "E x {factor:.4}: eta_d {:.6} ± {:.6} ({eta_err:+.5}), f1 {:.5} ± {:.5} Hz ({f1_err:+.6}), corr {:.2}, {} calibrations, {:.1} s",
        cal.eta_d, cal.eta_d_sigma, fit.f1_hz, fit.f1_sigma_hz, fit.correlation, fit.calibrations, fit.seconds
    );
    assert!(eta_err.abs() < 0.03, "eta_d {}", cal.eta_d);
    assert!(f1_err.abs() < 0.001, "f1 {}", fit.f1_hz);
    assert!((fitted.time_scale_s / g.time_scale_s - 1.0).abs() < 0.002);
    // an honest interval: the truth inside 3σ, σ not absurdly wide
    assert!(fit.f1_sigma_hz > 0.0 && fit.f1_sigma_hz < 0.005 * true_f1);
    assert!((fit.f1_hz - true_f1).abs() < 3.0 * fit.f1_sigma_hz + 1e-4 * true_f1);
    assert!(cal.eta_d_sigma >= fit.eta_d_sigma_at_fixed_f1);
    assert!(fit.warnings.is_empty(), "{:?}", fit.warnings);
}

/// A level's rows for [`across_levels`](beamscope::calibrate::levels::across_levels).
fn level(
    name: &str,
    base_rms_g: f64,
    rows: Vec<FrfRow>,
) -> beamscope::calibrate::levels::LevelRows<'_> {
    beamscope::calibrate::levels::LevelRows {
        name,
        base_rms_g,
        rows,
    }
}

#[test]
fn levels_whose_damping_differs_are_told_apart() {
    use beamscope::calibrate::levels::across_levels;
    // 0.5 g with 20 % more dissipation than 0.2 g, as air drag gives a beam shaken in air
    let (g, a_z, low) = model_sweep(&[8.6, 8.9, 9.05, 9.15, 9.24, 9.6, 10.0]);
    let high_eta = 1.2 * TRUE_ETA;
    let (_, _, high) = model_sweep_at("0.5g", 0.5, high_eta, &[8.6, 9.0, 9.2, 9.35, 9.6, 10.0]);
    let settings = curve_n4();
    let (at_low, _) = calibrate(g, a_z, &low, &settings, |_| {}).unwrap();
    let levels = [level("0.2g", 0.2, low), level("0.5g", 0.5, high)];
    let a = across_levels(g, &levels, &settings, ("0.2g", &at_low), true, |_| {});
    eprintln!("{}", a.verdict);
    let eta = |name: &str| a.fits.iter().find(|f| f.level == name).unwrap().eta_d;
    assert!(
        (eta("0.2g") / TRUE_ETA - 1.0).abs() < 0.005,
        "{}",
        eta("0.2g")
    );
    assert!(
        (eta("0.5g") / high_eta - 1.0).abs() < 0.02,
        "{}",
        eta("0.5g")
    );
    assert!(!a.agree && a.largest_difference_sigma > 3.0, "{a:?}");
    assert!(a.verdict.contains("disagree") && a.verdict.contains("air drag"));
    // the joint η_d is a compromise between the two
    let j = a.joint.as_ref().unwrap();
    assert!(j.eta_d > eta("0.2g") && j.eta_d < eta("0.5g"), "{j:?}");
    assert_eq!(j.runs, 13);
    // the same η_d at both levels agrees
    let (_, _, same) = model_sweep_at("0.5g", 0.5, TRUE_ETA, &[8.6, 9.0, 9.2, 9.35, 9.6, 10.0]);
    let levels = [
        level("0.2g", 0.2, levels[0].rows.clone()),
        level("0.5g", 0.5, same),
    ];
    let a = across_levels(g, &levels, &settings, ("0.2g", &at_low), false, |_| {});
    assert!(a.agree, "{}", a.verdict);
    assert!(a.joint.is_none());
    // a level with one usable run is listed with its reason; the others are kept
    let (_, _, single) = model_sweep_at("0.35g", 0.35, TRUE_ETA, &[9.0]);
    let levels = [
        level("0.2g", 0.2, levels[0].rows.clone()),
        level("0.35g", 0.35, single),
    ];
    let a = across_levels(g, &levels, &settings, ("0.2g", &at_low), true, |_| {});
    let lone = a.fits.iter().find(|f| f.level == "0.35g").unwrap();
    let e = lone.error.as_deref().unwrap_or("");
    assert!(e.contains("only 1 usable run;"), "{e}");
    assert!(a.fits[0].eta_d.is_finite());
    assert!(a.verdict.contains("fewer than two levels"), "{}", a.verdict);
}

/// At 0.5 g the tip bends back and w_d hardly depends on η_d: a model difference well
/// inside the 0.5 % amplitude tolerance still moves the fitted η_d by per cents. The choice
/// predicts, to first order, the shift each step of N brings into a fit of every run; here
/// the prediction is checked against the shift itself (the N = 3 and N = 4 fits of an
/// N = 6 sweep at the `miss_peak` frequencies), and the chosen model's is within 1 %.
#[test]
fn the_model_choice_predicts_what_a_difference_does_to_the_damping() {
    use beamscope::calibrate::choice::{choose_model, ChoiceSettings, LevelRuns};
    let freqs = [8.6, 9.0, 9.2, 9.35, 9.45, 9.7, 10.0, 10.5];
    let (g, a_z, rows) = model_sweep_with("0.5g", 0.5, TRUE_ETA, &freqs, 6, 0.0);
    // the damping the models are compared at comes from the least excited level
    let low = [8.6, 8.9, 9.1, 9.2, 9.26, 9.5, 9.8, 10.3];
    let (_, a_z_low, rows_low) = model_sweep_with("0.2g", 0.2, TRUE_ETA, &low, 6, 0.0);
    let levels = [
        LevelRuns {
            name: "0.2g".into(),
            a_z: a_z_low,
            rows: rows_low,
        },
        LevelRuns {
            name: "0.5g".into(),
            a_z,
            rows: rows.clone(),
        },
    ];
    let report = choose_model(g, &levels, 1, &ChoiceSettings::default(), |_| {}).unwrap();
    assert!(
        (report.eta_d_used / TRUE_ETA - 1.0).abs() < 0.05,
        "{}",
        report.eta_d_used
    );
    let step = |n: usize| {
        report
            .comparisons
            .iter()
            .find(|c| c.candidate == format!("exact N={n}"))
            .unwrap()
    };
    let fit = |n: usize| {
        let settings = CalibrationSettings {
            objective: Objective::Curve,
            model: ModelSpec {
                kind: ModelKind::Exact,
                n_modes: n,
            },
            ..Default::default()
        };
        calibrate(g, a_z, &rows, &settings, |_| {}).unwrap().0.eta_d
    };
    let actual = (fit(3) / fit(4)).ln().abs();
    let predicted = step(3).eta_d_shift;
    eprintln!(
        "{}; N = 3 against N = 4: eta_d shift predicted {predicted:.4}, fitted {actual:.4} (amplitudes within {:.4})",
        report.reason,
        step(3).max_w_d_difference.max(step(3).max_u_d_difference)
    );
    assert!(
        predicted > 0.5 * actual && predicted < 2.0 * actual,
        "predicted {predicted}, actual {actual}"
    );
    // N = 3's w_d is within the amplitude tolerance, and its η_d 5–7 % off
    assert!(step(3).max_w_d_difference < 0.005, "{:?}", step(3));
    assert!(!step(3).passes);
    let chosen = step(report.chosen.n_modes);
    assert!(chosen.passes && chosen.eta_d_shift <= 0.01, "{chosen:?}");
}

/// A manifest (in a temporary folder, with empty footage files) for rows made by
/// [`model_sweep_with`], its environment section `environment`.
fn manifest_for(
    dir: &std::path::Path,
    levels: &[(&str, f64, &[FrfRow])],
    environment: &str,
    youngs_modulus_factor: f64,
) -> beamscope::experiment::manifest::Manifest {
    let mut text = String::new();
    for (name, g, rows) in levels {
        text.push_str(&format!(
            "[[levels]]\nname = \"{name}\"\nbase_rms_g = {g}\nruns = [\n"
        ));
        for r in rows.iter() {
            let file = format!("{}.mraw", r.run);
            std::fs::create_dir_all(dir.join(name)).unwrap();
            std::fs::write(dir.join(&file), b"").unwrap();
            text.push_str(&format!(
                "  {{ footage = \"{file}\", f_hz = {}, sweep = \"up\" }},\n",
                r.f_hz
            ));
        }
        text.push_str("]\n");
    }
    // the reference beam with E set to give the paper's γ = 0.4280 exactly, the groups
    // the rows were computed with
    let b = beamscope_model::Beam::default();
    let e_gpa = b.youngs_modulus_pa * b.gamma() / BeamGroups::reference().gamma
        * 1e-9
        * youngs_modulus_factor;
    text.push_str(&format!(
        "[beam]\nlength_mm = 81.5\nthickness_mm = 0.0762\nwidth_mm = 10\nyoungs_modulus_gpa = {e_gpa}\ndensity_kg_m3 = 7850\n"
    ));
    text.push_str(environment);
    let path = dir.join("manifest.toml");
    std::fs::write(&path, &text).unwrap();
    beamscope::experiment::manifest::Manifest::load(&path).unwrap()
}

/// A strip shaken in air: the reference beam with C_d = 1.5 (drag group 0.123), which at
/// 0.5 g takes most of the dissipation. Each level alone fits any drag with some η_d, and
/// fitted in vacuo the two levels disagree; `--drag auto` sees that and fits both, from a
/// manifest that says nothing of the air.
#[test]
fn damping_and_air_drag_are_recovered_together_where_the_levels_call_for_it() {
    use beamscope::calibrate::air::kelvin_voigt_miss;
    use beamscope::calibrate::drag::{fit_damping_and_drag, DragChoice, DragStart};
    use beamscope::calibrate::experiment::{calibrate_experiment, CalibrationRequest};
    use beamscope::calibrate::experiment::{ModelChoice, TimeScaleChoice};
    use beamscope::calibrate::time_scale::first_frequency_hz;
    use beamscope_model::params::{Beam, AIR_DENSITY_KG_M3};
    let cd = 1.5;
    let drag = Beam::default().drag_group(AIR_DENSITY_KG_M3, cd);
    let low_f = [8.6, 8.9, 9.05, 9.15, 9.24, 9.6, 10.0];
    let high_f = [8.6, 9.0, 9.2, 9.35, 9.6, 10.0];
    let (g, _, low) = model_sweep_with("0.2g", 0.2, TRUE_ETA, &low_f, 4, drag);
    let (_, _, high) = model_sweep_with("0.5g", 0.5, TRUE_ETA, &high_f, 4, drag);
    let dir = tempfile::tempdir().unwrap();
    // E 2 % off, as a thickness 0.7 % off would make it: f₁ is fitted with the damping
    let manifest = manifest_for(
        dir.path(),
        &[("0.2g", 0.2, &low), ("0.5g", 0.5, &high)],
        "",
        1.02,
    );
    let results = beamscope::results::ResultsDir::new(dir.path().join("out"));
    let req = CalibrationRequest {
        objective: Objective::Curve,
        model: ModelChoice::Exact,
        modes: 4,
        time_scale: TimeScaleChoice::Auto,
        drag: DragChoice::Auto,
        ..Default::default()
    };
    let rows: Vec<FrfRow> = low.iter().chain(&high).cloned().collect();
    let file = calibrate_experiment(&manifest, &results, &req, rows, |_| {}).unwrap();
    let d = file.drag.as_ref().unwrap();
    let fit = d.fit.as_ref().expect("drag fitted");
    // measured (E 2 % off): f₁ with Kelvin–Voigt alone 9.1220 Hz, with drag 9.12550 (true
    // 9.12555, σ 0.0006); then η_d +0.03 %, C_d −0.01 % (σ 2.1 % and 0.8 %, correlation
    // −0.97). Without the passes (f₁ as fitted with Kelvin–Voigt alone, σ 0.005 Hz there)
    // η_d came out +2.4 %, C_d −1.0 %.
    let f1_true = first_frequency_hz(g, &file.settings);
    let ts = file.time_scale_fit.as_ref().unwrap();
    let f1_kv = d.f1_kelvin_voigt_alone_hz.unwrap();
    assert!((ts.f1_hz - f1_true).abs() < 2.0 * ts.f1_sigma_hz, "{ts:?}");
    assert!(
        (f1_kv - f1_true).abs() > 3.0 * ts.f1_sigma_hz,
        "{f1_kv} {ts:?}"
    );
    assert!(!d.f1_with_drag_hz.is_empty());
    assert!(d.used && d.reason.contains("disagree"), "{d:?}");
    assert!((file.eta_d / TRUE_ETA - 1.0).abs() < 0.005, "{d:?}");
    assert!((d.drag_cd.unwrap() / cd - 1.0).abs() < 0.005, "{d:?}");
    assert!(fit.correlation < 0.0, "{fit:?}");
    // the evidence: in vacuo each level calls for its own, larger η_d, 0.5 g's the larger
    let across = file.across_levels.as_ref().unwrap();
    assert!(!across.agree, "{}", across.verdict);
    let vacuum: Vec<f64> = across.fits.iter().map(|f| f.eta_d).collect();
    assert!(
        vacuum[1] > vacuum[0] && vacuum[0] > 1.2 * TRUE_ETA,
        "{vacuum:?}"
    );
    // Kelvin–Voigt with drag predicts both levels; fitted at 0.2 g without drag, the
    // model over-predicts 0.5 g, where the drag dissipates most
    for v in &file.validation {
        assert!(v.peak_amplitude_error.abs() < 0.005, "{v:?}");
    }
    let kv = &d.kelvin_voigt_alone;
    assert_eq!(kv.len(), 2, "{kv:?}");
    assert!(
        kv[1].level == "0.5g" && kv[1].peak_amplitude_error > 0.02,
        "{kv:?}"
    );
    // that miss alone is evidence for `auto` where the levels' η_d are too uncertain to
    // disagree. Measured: +23 % at 0.5 g.
    let both = [
        level("0.2g", 0.2, low.clone()),
        level("0.5g", 0.5, high.clone()),
    ];
    let kv_at = (file.beam_groups, file.model, d.eta_d_kelvin_voigt_alone);
    let miss = kelvin_voigt_miss(kv_at, &both, "0.2g", &mut |_| {}).unwrap();
    assert!(
        miss.as_ref()
            .is_some_and(|m| m.level == "0.5g" && m.peak_amplitude_error > 0.1),
        "{miss:?}"
    );
    // and the report draws both models over the measured peaks
    let out = results.calibration_json().parent().unwrap().to_path_buf();
    use beamscope::report::figures;
    let figure = figures::frequency_response(
        "0.5g",
        0.5,
        81.5,
        &high,
        figures::model_curve(&out, "0.5g").as_ref(),
        figures::kelvin_voigt_alone_curve(&out, "0.5g").as_ref(),
    );
    let names: Vec<&str> = figure.panels[0]
        .series
        .iter()
        .filter(|s| !s.polylines.is_empty())
        .map(|s| s.name.as_str())
        .collect();
    assert!(
        names.contains(&"model with air drag stable")
            && names.contains(&"Kelvin–Voigt alone stable"),
        "{names:?}"
    );
    // what the file says reads back
    let again =
        beamscope::calibrate::document::CalibrationFile::read(&results.calibration_json()).unwrap();
    let read_back = again.drag.unwrap().drag_cd.unwrap();
    assert!((read_back / d.drag_cd.unwrap() - 1.0).abs() < 1e-12);
    // one level cannot separate them
    let one = [level("0.2g", 0.2, low)];
    let start = DragStart::InVacuo(None);
    let e = fit_damping_and_drag(g, &one, &curve_n4(), start, |_| {}).unwrap_err();
    assert!(e.to_string().contains("two or more levels"), "{e}");
}
