//! The manifest's reading, checks and writing back, on small manifests written here.

use super::*;

const RUNS: &str = r#"
runs = [
  { footage = "a.mraw", f_hz = 9.0, hints = { roi_px = [0, 0, 400, 300] } },
  { footage = "b.mraw", f_hz = 9.5 },
  { footage = "c.mraw", f_hz = 10.0, hints = { root_px = [7, 8] } },
]"#;

#[test]
fn hints_given_for_the_camera_a_level_or_a_run_reach_each_run_field_by_field() {
    let text = format!(
        "[camera.hints]\nroot_px = [100, 200]\naxis = \"up\"\n\n[[levels]]\nname = \"0.2g\"\nbase_rms_g = 0.2\nhints = {{ polarity = \"bright\" }}\n{RUNS}\n"
    );
    let m = Manifest::parse(&text, Path::new("/tmp/m.toml")).unwrap();
    let runs = &m.levels[0].runs;
    let a = &runs[0].hints;
    assert_eq!(a.roi_px, Some([0.0, 0.0, 400.0, 300.0]));
    assert_eq!(a.root_px, Some([100.0, 200.0]), "the camera's root");
    assert_eq!(a.polarity, Some(crate::extract::ridge::Polarity::Bright));
    assert_eq!(runs[1].hints.roi_px, None);
    assert_eq!(
        runs[2].hints.root_px,
        Some([7.0, 8.0]),
        "the run's own wins"
    );
    assert!(runs[2].hints.axis_unit().is_some());
}

#[test]
fn a_ring_down_is_read_its_missing_file_stops_it_alone_and_it_is_written_back() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.toml");
    let text = format!(
        "[camera.hints]\naxis = \"up\"\n\n[[levels]]\nname = \"0.2g\"\nbase_rms_g = 0.2\n{RUNS}\n\n[ring_down]\nfootage = \"free/decay.mraw\"\nhints = {{ polarity = \"bright\" }}\n"
    );
    let m = Manifest::parse(&text, &path).unwrap();
    let r = m.ring_down.as_ref().unwrap();
    assert_eq!(r.name, "decay");
    assert_eq!(r.footage, dir.path().join("free/decay.mraw"));
    assert!(r.hints.axis_unit().is_some(), "the camera's hints reach it");
    assert_eq!(
        r.hints.polarity,
        Some(crate::extract::ridge::Polarity::Bright)
    );
    let stops = m.ring_down_problems();
    assert_eq!(stops.len(), 1, "{stops:?}");
    assert!(
        stops[0].to_string().contains("decay.mraw does not exist"),
        "{}",
        stops[0]
    );
    assert_eq!(stops[0].line, 15, "{}", stops[0]);
    let again = Manifest::parse(&m.to_toml(), &path).unwrap();
    assert_eq!(again.ring_down.unwrap().footage, r.footage);
    let bad = text.replace("footage = \"free", "file = \"free");
    let e = Manifest::parse(&bad, &path).unwrap_err().to_string();
    assert!(
        e.contains("line 15: [ring_down]: unknown key `file`") && e.contains("lacks footage"),
        "{e}"
    );
}

#[test]
fn a_misspelt_hint_is_refused_with_its_line() {
    let text = "[camera.hints]\nroot = [1, 2]\n\n[[levels]]\nname = \"x\"\nbase_rms_g = 0.2\n";
    let e = Manifest::parse(text, Path::new("/tmp/m.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("line 2") && e.contains("root"), "{e}");
}

/// A beam 3 % stiffer in the manifest than the one filmed, with the filmed beam's
/// measured f₁: the model's γ and T are the filmed beam's, the manifest's E is kept as
/// written (and rewritten), and where the f₁ came from is said.
#[test]
fn the_environment_is_read_checked_and_written_back() {
    let with = |env: &str| {
        let text = format!("[[levels]]\nname = \"0.2g\"\nbase_rms_g = 0.2\n{RUNS}\n{env}");
        Manifest::parse(&text, Path::new("/tmp/m.toml"))
    };
    assert_eq!(with("").unwrap().environment, Environment::Unstated);
    assert_eq!(
        with("[environment]\nvacuum = true\n").unwrap().environment,
        Environment::Vacuum
    );
    let air = with("[environment]\nair_density_kg_m3 = 1.1\ndrag_cd = 1.8\n").unwrap();
    assert_eq!(
        air.environment,
        Environment::Air {
            density_kg_m3: 1.1,
            drag_cd: Some(1.8)
        }
    );
    // the reference beam's drag group at that C_d and air
    let d = crate::calibrate::air::known_drag_group(&air, crate::calibrate::drag::DragChoice::Auto)
        .unwrap();
    assert!((d - 1.1 * 1.8 * 0.0815 / (2.0 * 7850.0 * 0.0762e-3)).abs() < 1e-12);
    let again = Manifest::parse(&air.to_toml(), Path::new("/tmp/m.toml")).unwrap();
    assert_eq!(again.environment, air.environment);
    // air of standard density where only `vacuum = false` is said
    let plain = with("[environment]\nvacuum = false\n").unwrap();
    assert_eq!(
        plain.environment.air_density_kg_m3(),
        Some(AIR_DENSITY_KG_M3)
    );
    // contradictions and implausible values, each with its line
    let e = with("[environment]\nvacuum = true\ndrag_cd = 1.5\n")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("line 10: [environment]: vacuum = true contradicts"),
        "{e}"
    );
    let e = with("[environment]\nair_density_kg_m3 = 12\n")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("line 11") && e.contains("environment.air_density_kg_m3"),
        "{e}"
    );
    let e = with("[environment]\nair = 1.2\n").unwrap_err().to_string();
    assert!(e.contains("unknown key `air`"), "{e}");
}

#[test]
fn a_measured_natural_frequency_sets_the_models_time_scale() {
    let truth = Beam::default();
    let f1 = beamscope_model::linear::first_frequency_hz(&truth, F1_MODES).unwrap();
    let beam = |extra: &str| {
        format!(
            "[beam]\nlength_mm = 81.5\nthickness_mm = 0.0762\nwidth_mm = 10\nyoungs_modulus_gpa = {}\ndensity_kg_m3 = 7850\n{extra}\n[[levels]]\nname = \"0.2g\"\nbase_rms_g = 0.2\n{RUNS}\n",
            truth.youngs_modulus_pa * 1.03e-9
        )
    };
    let off = Manifest::parse(&beam(""), Path::new("/tmp/m.toml")).unwrap();
    let given = Manifest::parse(
        &beam(&format!("natural_frequency_hz = {f1}")),
        Path::new("/tmp/m.toml"),
    )
    .unwrap();
    let want = truth.dimensionless().unwrap();
    let gap = |g: BeamGroups| (g.time_scale_s / want.time_scale_s - 1.0).abs();
    assert!(gap(off.groups()) > 0.01);
    assert!(gap(given.groups()) < 1e-9);
    assert!((given.groups().gamma / want.gamma - 1.0).abs() < 1e-9);
    assert_eq!(given.beam.youngs_modulus_pa, off.beam.youngs_modulus_pa);
    assert!(given.time_scale_source().contains("natural frequency"));
    let again = Manifest::parse(&given.to_toml(), Path::new("/tmp/m.toml")).unwrap();
    assert_eq!(again.natural_frequency_hz, Some(f1));
    // an f₁ no upright beam of these dimensions can have, refused with its line
    let e = Manifest::parse(
        &beam("natural_frequency_hz = 0.05"),
        Path::new("/tmp/m.toml"),
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("line 7") && e.contains("natural_frequency_hz"),
        "{e}"
    );
}
