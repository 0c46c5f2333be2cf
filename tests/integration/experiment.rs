//! The experiment stage and the damping calibration, end to end on an experiment rendered
//! from the exact model with a known η_d (fixtures/experiments/ci.toml), and the
//! manifest's validation on bad input.

use beamscope::calibrate::{
    calibrate, model_response, validate, CalibrationSettings, LevelModel, ModelSpec, Objective,
};
use beamscope::cli::calibrate::{calibrate_manifest, CalibrateArgs, ModelChoice};
use beamscope::experiment::batch::{process, BatchResult, BatchSettings};
use beamscope::experiment::frf::RunStatus;
use beamscope::experiment::manifest::{Manifest, ManifestError};
use beamscope::experiment::steady::SteadySettings;
use beamscope::extract::ExtractOptions;
use beamscope::report::{build_report, ReportOptions};
use beamscope::synth::experiment::{render_experiment, ExperimentSpec};
use beamscope_model::ModelKind;
use std::path::Path;

use crate::report_checks;

const TRUE_ETA: f64 = 0.0037;

#[test]
fn manifest_problems_are_all_reported_with_their_lines() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.toml");
    let text = r#"
[beam]
length_mm = 81.5
thickness_mm = -0.0762
width_mm = 10.0
youngs_modulus_gpa = 201.0
density_kg_m3 = 7850.0
orientation = "sideways"

[camera]
fps = 0

[[levels]]
name = "0.2g"
base_rms_g = 0.2
runs = [ { footage = "a.mraw", f_hz = 9.0 } ]
"#;
    let e = Manifest::parse(text, &path).unwrap_err();
    let ManifestError::Invalid { problems, .. } = &e else {
        panic!("{e}")
    };
    let all = problems.join("\n");
    assert_eq!(problems.len(), 3, "{all}");
    assert!(all.contains("line 4: beam.thickness_mm"), "{all}");
    assert!(all.contains("line 8: beam.orientation"), "{all}");
    assert!(all.contains("line 11: camera.fps"), "{all}");
    assert!(e.to_string().contains("m.toml"));

    // A beam that buckles under its own weight is refused, saying so.
    let long = text
        .replace("-0.0762", "0.0762")
        .replace("\"sideways\"", "\"upright\"")
        .replace("fps = 0", "fps = 1600")
        .replace("length_mm = 81.5", "length_mm = 300");
    let e = Manifest::parse(&long, &path).unwrap_err().to_string();
    assert!(e.contains("buckl"), "{e}");

    // Run-level problems keep the manifest usable: missing footage, a duplicate frequency,
    // a level with too few runs.
    std::fs::write(dir.path().join("b.mraw"), b"").unwrap();
    let ok_beam = text
        .replace("-0.0762", "0.0762")
        .replace("\"sideways\"", "\"upright\"")
        .replace("fps = 0", "fps = 1600");
    let runs = ok_beam.replace(
        r#"runs = [ { footage = "a.mraw", f_hz = 9.0 } ]"#,
        r#"runs = [ { footage = "a.mraw", f_hz = 9.0 }, { footage = "b.mraw", f_hz = 9.0 } ]"#,
    );
    let m = Manifest::parse(&runs, &path).unwrap();
    let listed: Vec<String> = m.problems.iter().map(|p| p.to_string()).collect();
    let all = listed.join("\n");
    assert!(
        all.contains("0.2g/a: footage") && all.contains("does not exist"),
        "{all}"
    );
    assert!(all.contains("duplicate frequency 9 Hz"), "{all}");
    assert!(all.contains("0.2g: runs: level has 2 run(s)"), "{all}");
    assert!(m.problems.iter().all(|p| p.line > 0), "{all}");
}

/// The experiment rendered, processed and calibrated once; each check below takes what it
/// needs of it.
struct Processed {
    _dir: tempfile::TempDir,
    manifest_path: std::path::PathBuf,
    manifest: Manifest,
    out: std::path::PathBuf,
    settings: BatchSettings,
    batch: BatchResult,
}

#[test]
fn rendered_experiment_recovers_its_damping_and_predicts_the_other_level() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut spec = ExperimentSpec::load(&root.join("fixtures/experiments/ci.toml")).unwrap();
    assert_eq!(spec.eta_d, TRUE_ETA);
    // Half the demo's frame rate (44 frames a cycle at 9 Hz): rendering, extraction and the
    // overlays were two thirds of this test's time, and nothing it checks needs more.
    spec.scene.camera.fps = 400.0;
    let dir = tempfile::tempdir().unwrap();
    let manifest_path = render_experiment(&spec, dir.path(), |_| {}).unwrap();
    let manifest = Manifest::load(&manifest_path).unwrap();
    assert!(manifest.problems.is_empty(), "{:?}", manifest.problems);
    let out = dir.path().join("out");
    let settings = BatchSettings {
        extract: ExtractOptions::default(),
        steady: SteadySettings::default(),
        force: false,
    };
    let batch = process(&manifest, &out, &settings, |_, _, _| {}).unwrap();
    assert_eq!(batch.extracted, batch.rows.len());
    let p = Processed {
        _dir: dir,
        manifest_path,
        manifest,
        out,
        settings,
        batch,
    };
    runs_are_checked_and_steady_runs_match_the_rendered_orbits(&p);
    a_second_pass_redoes_nothing(&p);
    the_curve_fit_recovers_eta_and_predicts_the_other_level(&p);
    a_youngs_modulus_three_percent_off_is_fitted_or_given(&p);
    the_ring_down_gives_f1_and_a_second_damping(&p);
    the_calibrate_stage_chooses_its_model_and_the_report_shows_it(&p);
    a_full_disk_during_the_overlays_leaves_no_broken_video(&p);
    let reloaded = a_run_whose_footage_disappears_fails_alone(&p);
    a_renamed_calibration_field_is_a_named_problem(&p, &reloaded);
}

/// The `<stem>.scene.json` the renderer wrote beside a run's footage (its orbit's peaks).
fn rendered_scene(r: &beamscope::experiment::frf::FrfRow) -> serde_json::Value {
    let stem = Path::new(&r.footage).file_stem().unwrap().to_string_lossy();
    let path = Path::new(&r.footage).with_file_name(format!("{stem}.scene.json"));
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// The run from rest is flagged, not averaged; the mislabelled run is reported with both
/// frequencies; every other run is steady and its peaks agree with the rendered orbit's.
fn runs_are_checked_and_steady_runs_match_the_rendered_orbits(p: &Processed) {
    let batch = &p.batch;
    let row = |id: &str| batch.rows.iter().find(|r| r.run == id).unwrap();
    let transient = row("0.2g/f09150mHz_up_from_rest");
    assert_eq!(transient.status, RunStatus::Transient, "{}", transient.note);
    assert!(transient.w_d_peak.is_none());
    let wrong = row("0.2g/f08650mHz_up");
    assert_eq!(wrong.status, RunStatus::FrequencyMismatch);
    let measured = wrong.f_measured_hz.unwrap();
    assert!((measured - 8.65).abs() < 0.005, "{measured}");
    assert!(
        wrong.note.contains(&format!("{measured:.4}")) && wrong.note.contains("8.82"),
        "{}",
        wrong.note
    );

    // Every other run is steady and its peaks agree with the rendered orbit's.
    for r in batch.rows.iter().filter(|r| r.status == RunStatus::Ok) {
        let scene = rendered_scene(r);
        let truth_w = scene["model_peak_w_d"].as_f64().unwrap();
        let truth_rot = scene["model_peak_rotation_deg"].as_f64().unwrap();
        let w = r.w_d_peak.unwrap();
        assert!(
            ((w - truth_w) / truth_w).abs() < 1.5e-3,
            "{}: w_d {w} vs {truth_w}",
            r.run
        );
        assert!(
            (r.rot_peak_deg.unwrap() - truth_rot).abs() < 0.6,
            "{}: rotation {} vs {truth_rot}",
            r.run,
            r.rot_peak_deg.unwrap()
        );
    }
    assert_eq!(
        batch
            .rows
            .iter()
            .filter(|r| r.status == RunStatus::Ok)
            .count(),
        26
    );
}

fn a_second_pass_redoes_nothing(p: &Processed) {
    let (manifest, out, settings, batch) = (&p.manifest, &p.out, &p.settings, &p.batch);
    let again = process(manifest, out, settings, |_, _, _| {}).unwrap();
    assert_eq!((again.extracted, again.reused), (0, batch.rows.len()));
}

/// Calibration at 0.2 g with the `curve` objective, validated at 0.5 g.
fn the_curve_fit_recovers_eta_and_predicts_the_other_level(p: &Processed) {
    let (manifest, batch) = (&p.manifest, &p.batch);
    let groups = manifest.groups();
    let level_rows = |name: &str| -> Vec<_> {
        batch
            .rows
            .iter()
            .filter(|r| r.level == name)
            .cloned()
            .collect()
    };
    // N = 4: what `--model auto` chooses for this experiment (checked below); the footage
    // was rendered with N = 6.
    let model = ModelSpec {
        kind: ModelKind::Exact,
        n_modes: 4,
    };
    let a_z_02 = groups.a_z_from_rms_g(0.2);
    let settings_curve = CalibrationSettings {
        objective: Objective::Curve,
        model,
        ..Default::default()
    };
    let (cal, _) = calibrate(groups, a_z_02, &level_rows("0.2g"), &settings_curve, |_| {}).unwrap();
    let err = (cal.eta_d - TRUE_ETA) / TRUE_ETA;
    assert!(err.abs() < 0.03, "curve: eta_d {} ({err:+.4})", cal.eta_d);
    assert!(cal.eta_d_sigma.is_finite() && cal.eta_d_sigma > 0.0);
    let branch = |id: &str| {
        cal.assignments
            .iter()
            .find(|a| a.run == id)
            .map(|a| a.branch.clone())
            .unwrap()
    };
    assert_eq!(branch("0.2g/f09320mHz_up"), "upper");
    assert_eq!(branch("0.2g/f09310mHz_down"), "lower");
    // The prediction at 0.5 g with this η, without refitting.
    let a_z_05 = groups.a_z_from_rms_g(0.5);
    let at_05 = LevelModel {
        groups,
        a_z: a_z_05,
        eta_d: cal.eta_d,
        drag: 0.0,
        model,
    };
    let resp = model_response(&at_05, 7.85, 11.15).unwrap();
    let v = validate("0.5g", &resp, &level_rows("0.5g")).unwrap();
    assert!(
        v.peak_amplitude_error.abs() < 0.02,
        "0.5 g peak: measured {} model {}",
        v.measured_peak_w_d,
        v.model_w_d_at_peak_run
    );
}

/// The manifest's E 3 % low (f₁ 1.5 % low), as a beam's thickness 1 % off gives: f₁ fitted
/// with η_d, or given as measured, recovers both.
fn a_youngs_modulus_three_percent_off_is_fitted_or_given(p: &Processed) {
    use beamscope::calibrate::time_scale::{
        calibrate_with_time_scale, first_frequency_hz, with_youngs_factor,
    };
    let rows: Vec<_> = p
        .batch
        .rows
        .iter()
        .filter(|r| r.level == "0.2g")
        .cloned()
        .collect();
    let settings = CalibrationSettings {
        objective: Objective::Curve,
        model: ModelSpec {
            kind: ModelKind::Exact,
            n_modes: 4,
        },
        ..Default::default()
    };
    let truth = p.manifest.groups();
    let true_f1 = first_frequency_hz(truth, &settings);
    let off = with_youngs_factor(truth, 1.0 / 1.03).unwrap();
    let (cal, _, _, fit) =
        calibrate_with_time_scale(off, "0.2g", 0.2, &rows, &settings, None, |_| {}).unwrap();
    let (eta_err, f1_err) = (cal.eta_d / TRUE_ETA - 1.0, fit.f1_hz / true_f1 - 1.0);
    eprintln!(
        "E / 1.03, fitted: eta_d {:.6} ± {:.6} ({eta_err:+.4}), f1 {:.5} ± {:.5} Hz ({f1_err:+.6}) in {:.1} s",
        cal.eta_d, cal.eta_d_sigma, fit.f1_hz, fit.f1_sigma_hz, fit.seconds
    );
    assert!(eta_err.abs() < 0.03, "fitted: eta_d {}", cal.eta_d);
    assert!(f1_err.abs() < 0.001, "fitted: f1 {}", fit.f1_hz);
    // given: the measured f₁ sets E back (to the N = 6 model's f₁, as the manifest does)
    let mut beam = p.manifest.beam;
    let f1_n6 = beamscope_model::linear::first_frequency_hz(&beam, 6).unwrap();
    beam.youngs_modulus_pa /= 1.03;
    let given = beamscope_model::linear::beam_with_first_frequency(&beam, f1_n6, 6)
        .unwrap()
        .dimensionless()
        .unwrap();
    let a_z = given.a_z_from_rms_g(0.2);
    let (cal, _) = calibrate(given, a_z, &rows, &settings, |_| {}).unwrap();
    let eta_err = cal.eta_d / TRUE_ETA - 1.0;
    assert!(eta_err.abs() < 0.03, "given: eta_d {}", cal.eta_d);
    let f1_err = first_frequency_hz(given, &settings) / true_f1 - 1.0;
    assert!(f1_err.abs() < 0.001, "given: f1 {f1_err:+.6}");
}

/// The ring-down recording (20 cycles released from a tip deflection of 0.06 L) gives the
/// rendered beam's f₁ and first-mode damping; with the manifest's E 3 % low, the calibration
/// takes its f₁ as the time scale and recovers η_d, and the decay's own η_d agrees.
fn the_ring_down_gives_f1_and_a_second_damping(p: &Processed) {
    use beamscope::calibrate::experiment::{calibrate_experiment, CalibrationRequest};
    use beamscope::calibrate::experiment::{AcrossLevelsChoice, TimeScaleChoice};
    let ring = p.batch.ring_down.clone().unwrap().unwrap();
    let beam = p.manifest.beam;
    let true_f1 = beamscope_model::linear::first_frequency_hz(&beam, 6).unwrap();
    let groups = p.manifest.groups();
    let model = beamscope_model::ExactModel::new(
        groups,
        6,
        beamscope_model::quadrature::QuadratureOrder::for_modes(6),
    );
    let true_zeta = beamscope_model::linear::kelvin_voigt_damping_ratio(&model, TRUE_ETA, 0);
    eprintln!(
        "ring-down: f1 {:.5} ± {:.5} Hz (truth {true_f1:.5}, {:+.2e}), zeta {:.5} ± {:.5} (truth {true_zeta:.5}, {:+.4}), {} windows, {:?}",
        ring.f1_hz,
        ring.f1_sigma_hz,
        ring.f1_hz / true_f1 - 1.0,
        ring.damping_ratio,
        ring.damping_ratio_sigma,
        ring.damping_ratio / true_zeta - 1.0,
        ring.windows.len(),
        ring.frequency_trend
    );
    assert!((ring.f1_hz / true_f1 - 1.0).abs() < 2e-4, "{ring:?}");
    assert!(
        (ring.f1_hz - true_f1).abs() < 4.0 * ring.f1_sigma_hz + 1e-5,
        "{ring:?}"
    );
    assert!(
        (ring.damping_ratio / true_zeta - 1.0).abs() < 0.05,
        "{ring:?}"
    );
    assert!(ring.warnings.is_empty(), "{:?}", ring.warnings);
    // E 3 % low in the manifest: the ring-down's f₁ puts the time scale back
    let mut manifest = p.manifest.clone();
    manifest.beam.youngs_modulus_pa /= 1.03;
    let results = tempfile::tempdir().unwrap();
    let results = beamscope::results::ResultsDir::new(results.path());
    std::fs::create_dir_all(&results.root).unwrap();
    std::fs::copy(p.out.join("ring_down.json"), results.ring_down_json()).unwrap();
    let req = CalibrationRequest {
        level: Some("0.2g".into()),
        objective: Objective::Curve,
        model: beamscope::calibrate::experiment::ModelChoice::Exact,
        modes: 4,
        time_scale: TimeScaleChoice::Auto,
        across_levels: AcrossLevelsChoice::Validate,
        // in vacuo, and about the ring-down: `auto` would fit the other level for nothing
        drag: beamscope::calibrate::drag::DragChoice::None,
        ..Default::default()
    };
    let file =
        calibrate_experiment(&manifest, &results, &req, p.batch.rows.clone(), |_| {}).unwrap();
    let check = file.ring_down.as_ref().unwrap();
    eprintln!(
        "E / 1.03, ring-down's f1: eta_d {:.6} ± {:.6} ({:+.4}), model f1 {:.5} Hz ({:+.2e}); the decay's eta_d {:.6} ± {:.6} ({:+.4}, {:+.1} sigma)",
        file.eta_d,
        file.eta_d_sigma,
        file.eta_d / TRUE_ETA - 1.0,
        file.first_mode.f_hz,
        file.first_mode.f_hz / true_f1 - 1.0,
        check.eta_d,
        check.eta_d_sigma,
        check.eta_d / TRUE_ETA - 1.0,
        check.eta_d_difference_sigma
    );
    assert!(check.used_for_time_scale, "{check:?}");
    assert!(file.time_scale_fit.is_none());
    assert!(
        file.time_scale_from.contains("ring-down"),
        "{}",
        file.time_scale_from
    );
    assert!(
        (file.first_mode.f_hz / true_f1 - 1.0).abs() < 1e-3,
        "{}",
        file.first_mode.f_hz
    );
    assert!(
        (file.eta_d / TRUE_ETA - 1.0).abs() < 0.03,
        "eta_d {}",
        file.eta_d
    );
    assert!((check.eta_d / TRUE_ETA - 1.0).abs() < 0.05, "{check:?}");
    assert!(check.eta_d_difference_sigma.abs() < 3.0, "{check:?}");
}

/// The calibrate stage as `beamscope run` does it (the model chosen, the `peak` objective,
/// validation at every level, the model orbits at the peak runs), then the report.
fn the_calibrate_stage_chooses_its_model_and_the_report_shows_it(p: &Processed) {
    let (manifest, manifest_path, out, batch) = (&p.manifest, &p.manifest_path, &p.out, &p.batch);
    let ca = CalibrateArgs {
        manifest: manifest_path.clone(),
        out: out.clone(),
        level: None,
        objective: Objective::Peak,
        model: ModelChoice::Auto,
        modes: 6,
        model_tolerance: 0.005,
        // the manifest's E is the renderer's: `auto` would fit f₁ (with `curve`, for this
        // `peak` calibration too) and find it unchanged, for some 50 s of CI; the fit has
        // its own check above (`a_youngs_modulus_three_percent_off_is_fitted_or_given`)
        time_scale: beamscope::cli::calibrate::TimeScaleChoice::Given,
        // `each`, not `joint`: the orbit drawn at the 0.2 g peak run, next to the fold, is
        // checked against the measured one and moves with η_d
        across_levels: beamscope::cli::calibrate::AcrossLevelsChoice::Each,
        drag: beamscope::cli::calibrate::DragChoice::Auto,
        amplitudes_only: false,
    };
    calibrate_manifest(manifest, out, &ca, batch.rows.clone()).unwrap();
    let written: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("calibration.json")).unwrap())
            .unwrap();
    // rendered in vacuo, its manifest silent about the air: `--drag auto` finds the levels
    // agree and the 0.2 g calibration meets 0.5 g's peak, and keeps Kelvin–Voigt alone
    let drag = &written["drag"];
    assert_eq!(drag["used"], false, "{drag}");
    let reason = drag["reason"].as_str().unwrap();
    assert!(
        reason.contains("agree") && reason.contains("meets every other level"),
        "{drag}"
    );
    // `--model auto`: an exact model (the third-order one disagrees at these amplitudes),
    // chosen with its evidence.
    let choice = &written["model_choice"];
    assert_eq!(choice["chosen"]["kind"], "exact", "{choice}");
    assert!(
        choice["chosen"]["n_modes"].as_u64().unwrap() >= 2,
        "{choice}"
    );
    let comparisons = choice["comparisons"].as_array().unwrap();
    assert!(comparisons
        .iter()
        .any(|c| c["candidate"].as_str().unwrap().starts_with("third") && c["passes"] == false));
    assert!(comparisons.iter().any(|c| c["passes"] == true));
    let eta = written["eta_d"].as_f64().unwrap();
    assert!(
        ((eta - TRUE_ETA) / TRUE_ETA).abs() < 0.03,
        "peak: eta_d {eta}"
    );
    assert!(written["eta_d_sigma"].as_f64().unwrap() > 0.0);
    // `peak` at a run beside the fold: the lag leaves the measurement's σ at some 0.04 %,
    // below the N = 4 model's own error here (the footage is N = 6), and the model's share
    // (one more mode's predicted shift) keeps the truth within the interval's 3σ
    let sigma_model = written["eta_d_sigma_model"].as_f64().unwrap();
    let sigma = written["eta_d_sigma"].as_f64().unwrap();
    eprintln!("peak: eta_d {eta:.6} ± {sigma:.7} (model's share {sigma_model:.7})");
    assert!(sigma >= sigma_model && sigma_model > 0.0);
    assert!((eta - TRUE_ETA).abs() < 3.0 * sigma, "{eta} ± {sigma}");
    // rendered in vacuo: every level's own η_d agrees with the other and holds the truth
    // within its σ (`peak` at 0.5 g is flat, and says so)
    let across = &written["across_levels"];
    assert_eq!(across["agree"], true, "{across}");
    for f in across["fits"].as_array().unwrap() {
        let (e, sigma) = (
            f["eta_d"].as_f64().unwrap(),
            f["eta_d_sigma"].as_f64().unwrap(),
        );
        assert!((e - TRUE_ETA).abs() < 3.0 * sigma + 0.03 * TRUE_ETA, "{f}");
    }
    assert!(across["joint"].is_null());
    let v05 = written["validation"]
        .as_array()
        .unwrap()
        .iter()
        .find(|v| v["level"] == "0.5g")
        .unwrap();
    assert!(
        v05["peak_amplitude_error"].as_f64().unwrap().abs() < 0.02,
        "{v05}"
    );
    let report = build_report(manifest, out, &[], &ReportOptions::default(), |_| {}).unwrap();
    report_checks::check_report(out, manifest, &report);
    let html = std::fs::read_to_string(&report.html).unwrap();
    assert!(
        html.contains("Each level fitted on its own") && html.contains("agree within"),
        "the levels side by side are not on the report"
    );
    // the ring-down: its f₁ and damping beside the calibration, and its files
    assert!(
        html.contains("The ring-down <code>") && html.contains("href=\"ring_down.json\""),
        "the ring-down is not on the report"
    );
    assert!(report
        .figures
        .iter()
        .any(|f| f.name == "ring_down" && f.png.exists()));
    assert!(
        report
            .figures
            .iter()
            .any(|f| f.name == "calibration_profile" && f.png.exists()),
        "no profile figure"
    );
    assert_eq!(report.overlays.len(), 4);
    for v in &report.overlays {
        // <level>_<stem>.overlay.mp4: every recorded frame, in order
        let name = v.file_name().unwrap().to_string_lossy().to_string();
        let run = manifest
            .levels
            .iter()
            .flat_map(|l| &l.runs)
            .find(|r| {
                let stem = r.footage.file_stem().unwrap().to_string_lossy().to_string();
                name.starts_with(&format!("{}_{stem}.", r.id.split('/').next().unwrap()))
            })
            .unwrap_or_else(|| panic!("no run for overlay {name}"));
        let recorded = beamscope::footage::open(&run.footage)
            .unwrap()
            .info()
            .frames;
        let video = beamscope::footage::open(v).unwrap();
        assert_eq!(video.info().frames, recorded, "{name}");
    }
    let page = std::fs::read_to_string(&report.html).unwrap();
    for bad in ["0.2g/f09150mHz_up_from_rest", "0.2g/f08650mHz_up"] {
        let problems =
            &page[page.find("id=\"problems\"").unwrap()..page.find("id=\"calibration\"").unwrap()];
        assert!(
            problems.contains(bad),
            "{bad} not listed among the problems"
        );
    }
}

/// The overlays written by a helper whose files cannot grow past 96 KiB (a full disk, as
/// the helper sees it: every write past it fails): the report is still written, each
/// overlay that did not fit is a named problem, and nothing is left under an overlay's name
/// that does not play to its last frame.
fn a_full_disk_during_the_overlays_leaves_no_broken_video(p: &Processed) {
    use std::os::unix::fs::PermissionsExt;
    let overlays = p.out.join("overlays");
    let _ = std::fs::remove_dir_all(&overlays);
    let wrapper = p.out.join("full-disk-helper");
    std::fs::write(
        &wrapper,
        format!(
            "#!/bin/sh\ntrap '' XFSZ\nulimit -f 192\nexec {:?} \"$@\"\n",
            env!("CARGO_BIN_EXE_beamscope-video")
        ),
    )
    .unwrap();
    std::fs::set_permissions(&wrapper, std::fs::Permissions::from_mode(0o755)).unwrap();
    let opts = ReportOptions {
        video_helper: Some(wrapper),
        ..Default::default()
    };
    let report = build_report(&p.manifest, &p.out, &[], &opts, |_| {}).unwrap();
    assert!(report.html.exists());
    let failed = report
        .problems
        .iter()
        .filter(|m| m.contains("overlay video") && m.contains("does not read back"))
        .count();
    assert!(
        failed > 0,
        "no overlay hit the limit: {:?}",
        report.problems
    );
    for entry in std::fs::read_dir(&overlays).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        assert!(!name.starts_with('.'), "a partial file is left: {name}");
        let mut video = beamscope::footage::open(&path).unwrap();
        let announced = video.info().frames;
        let last = video.read_frame(announced - 1);
        assert!(
            last.is_ok(),
            "{name}: its last frame does not decode: {last:?}"
        );
        assert!(std::fs::metadata(&path).unwrap().len() <= 192 * 512);
    }
}

/// A run whose footage disappears fails alone; the others keep their results, and the
/// report is still written with the failure on the page.
fn a_run_whose_footage_disappears_fails_alone(p: &Processed) -> Manifest {
    let (manifest, manifest_path, out, settings) =
        (&p.manifest, &p.manifest_path, &p.out, &p.settings);
    let victim = manifest.levels[1].runs[0].footage.clone();
    std::fs::remove_file(&victim).unwrap();
    let reloaded = Manifest::load(manifest_path).unwrap();
    let third = process(&reloaded, out, settings, |_, _, _| {}).unwrap();
    let missing = third
        .rows
        .iter()
        .find(|r| Path::new(&r.footage) == victim)
        .unwrap();
    assert_eq!(missing.status, RunStatus::Skipped);
    assert!(missing.note.contains("does not exist"), "{}", missing.note);
    assert_eq!(
        third
            .rows
            .iter()
            .filter(|r| r.status == RunStatus::Ok)
            .count(),
        25
    );
    // ... and the report is still written, with the failure on the page.
    let report = build_report(
        &reloaded,
        out,
        &[],
        &ReportOptions {
            overlays: false,
            ..Default::default()
        },
        |_| {},
    )
    .unwrap();
    let page = std::fs::read_to_string(&report.html).unwrap();
    let problems =
        &page[page.find("id=\"problems\"").unwrap()..page.find("id=\"calibration\"").unwrap()];
    assert!(
        problems.contains(&missing.run) && problems.contains("skipped"),
        "{problems}"
    );
    report_checks::check_links(&report.html);

    reloaded
}

/// calibration.json is one typed document: a field renamed by its writer is a problem the
/// report names, never a "?" on the page.
fn a_renamed_calibration_field_is_a_named_problem(p: &Processed, reloaded: &Manifest) {
    let out = &p.out;
    let cal_path = out.join("calibration.json");
    let text = std::fs::read_to_string(&cal_path).unwrap();
    std::fs::write(
        &cal_path,
        text.replacen("\"eta_d_sigma\"", "\"eta_sigma\"", 1),
    )
    .unwrap();
    let quiet = ReportOptions {
        overlays: false,
        ..Default::default()
    };
    let report = build_report(reloaded, out, &[], &quiet, |_| {}).unwrap();
    assert!(
        report
            .problems
            .iter()
            .any(|p| p.contains("calibration.json") && p.contains("eta_d_sigma")),
        "{:?}",
        report.problems
    );
    let page = std::fs::read_to_string(&report.html).unwrap();
    assert!(page.contains("Not calibrated") && !page.contains(">?<"));
}

/// An unreadable run (its MRAW cut short mid-frame) fails alone with an error naming the
/// file; the other runs keep their results, and once the file is whole again a rerun
/// extracts that run only.
#[test]
fn a_corrupt_run_fails_alone_and_a_rerun_finishes_only_it() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut spec = ExperimentSpec::load(&root.join("fixtures/experiments/ci.toml")).unwrap();
    spec.levels.truncate(1);
    spec.levels[0]
        .runs
        .retain(|r| [8.0, 8.5, 10.3, 11.0].contains(&r.f_hz));
    spec.cycles = 2.5;
    let dir = tempfile::tempdir().unwrap();
    let manifest_path = render_experiment(&spec, dir.path(), |_| {}).unwrap();
    let manifest = Manifest::load(&manifest_path).unwrap();
    assert_eq!(manifest.levels[0].runs.len(), 4);
    let victim = manifest.levels[0].runs[1].footage.clone();
    let whole = std::fs::read(&victim).unwrap();
    std::fs::write(&victim, &whole[..whole.len() / 2 + 17]).unwrap();
    let settings = BatchSettings {
        extract: ExtractOptions::default(),
        steady: SteadySettings {
            min_cycles: 1,
            ..Default::default()
        },
        force: false,
    };
    let out = dir.path().join("out");
    let first = process(&manifest, &out, &settings, |_, _, _| {}).unwrap();
    let bad = first
        .rows
        .iter()
        .find(|r| Path::new(&r.footage) == victim)
        .unwrap();
    assert_eq!(bad.status, RunStatus::Failed, "{}", bad.note);
    let name = victim.file_name().unwrap().to_string_lossy().to_string();
    // The reader keeps the whole frames of a cut-short recording and says so; too few
    // cycles remain for a steady state, and the note says both, naming the run and file.
    assert!(
        bad.note.contains(&name) && bad.note.contains("truncated") && bad.note.contains(&bad.run),
        "the error names the run and the file: {}",
        bad.note
    );
    let good: Vec<_> = first.rows.iter().filter(|r| r.w_d_peak.is_some()).collect();
    assert_eq!(good.len(), 3, "{:?}", first.rows);
    std::fs::write(&victim, &whole).unwrap();
    let second = process(&manifest, &out, &settings, |_, _, _| {}).unwrap();
    assert_eq!((second.extracted, second.reused), (1, 3));
    assert!(
        second.rows.iter().all(|r| r.w_d_peak.is_some()),
        "{:?}",
        second.rows
    );
}

/// A sweep as a lab records it (`fixtures/experiments/miss_peak.toml`, 480×320): 8 runs a
/// level, none within 0.05 Hz of the resonance peak, 4 cycles each. Every run's peak is
/// measured within 0.15 % of its rendered orbit's and its lag behind the base within 0.1°,
/// and both objectives with the N = 4 that `--model auto` chooses recover η_d within 2 % at
/// 0.2 g and 3 % at 0.5 g. Matching the amplitudes alone (the paper's `peak`), the 0.5 g
/// run beside the fold moves 0.004 % for 1 % of η_d: the calibration says its profile is
/// flat, with an interval that holds the truth. Its lag moves some 10° for 3 % of η_d.
#[test]
fn a_sweep_that_misses_the_peak_recovers_its_damping_at_both_levels() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let spec = ExperimentSpec::load(&root.join("fixtures/experiments/miss_peak.toml")).unwrap();
    assert_eq!(spec.eta_d, TRUE_ETA);
    let dir = tempfile::tempdir().unwrap();
    let manifest = Manifest::load(&render_experiment(&spec, dir.path(), |_| {}).unwrap()).unwrap();
    let settings = BatchSettings {
        extract: ExtractOptions::default(),
        steady: SteadySettings::default(),
        force: false,
    };
    let batch = process(&manifest, &dir.path().join("out"), &settings, |_, _, _| {}).unwrap();
    for r in &batch.rows {
        assert_eq!(r.status, RunStatus::Ok, "{}: {}", r.run, r.note);
        let scene = rendered_scene(r);
        let truth = scene["model_peak_w_d"].as_f64().unwrap();
        let err = r.w_d_peak.unwrap() / truth - 1.0;
        assert!(err.abs() < 1.5e-3, "{}: w_d {err:+.5}", r.run);
        let lag_truth = scene["model_w_lag_deg"].as_f64().unwrap();
        let lag = r.w_lag_deg.unwrap();
        eprintln!(
            "{}: lag {lag:.3} deg (rendered {lag_truth:.3}, spread {:.3})",
            r.run,
            r.w_lag_spread_deg.unwrap()
        );
        assert!(
            (lag - lag_truth).abs() < 0.1,
            "{}: lag {lag} against {lag_truth}",
            r.run
        );
    }
    let groups = manifest.groups();
    let model = ModelSpec {
        kind: ModelKind::Exact,
        n_modes: 4,
    };
    for (level, rms_g, tolerance) in [("0.2g", 0.2, 0.02), ("0.5g", 0.5, 0.03)] {
        let rows: Vec<_> = batch
            .rows
            .iter()
            .filter(|r| r.level == level)
            .cloned()
            .collect();
        let a_z = groups.a_z_from_rms_g(rms_g);
        let at = |objective, use_lag| CalibrationSettings {
            objective,
            model,
            use_lag,
            ..Default::default()
        };
        let err = |c: &beamscope::calibrate::Calibration| c.eta_d / TRUE_ETA - 1.0;
        for objective in [Objective::Curve, Objective::Peak] {
            let (c, _) = calibrate(groups, a_z, &rows, &at(objective, true), |_| {}).unwrap();
            eprintln!(
                "{level} {objective:?}: {:.6} ± {:.6} ({:+.4}) {:?}",
                c.eta_d,
                c.eta_d_sigma,
                err(&c),
                c.warnings
            );
            assert!(
                err(&c).abs() < tolerance,
                "{level} {objective:?}: {}",
                c.eta_d
            );
            assert!(c.warnings.is_empty(), "{:?}", c.warnings);
        }
        if level == "0.5g" {
            let (amplitude, _) =
                calibrate(groups, a_z, &rows, &at(Objective::Peak, false), |_| {}).unwrap();
            assert!(
                amplitude
                    .warnings
                    .iter()
                    .any(|w| w.contains("profile is flat")),
                "{:?}",
                amplitude.warnings
            );
            assert!((amplitude.eta_d - TRUE_ETA).abs() < 2.0 * amplitude.eta_d_sigma);
        }
    }
}
