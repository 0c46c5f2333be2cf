//! Harmonic balance checked against shooting, the second method: orbits along the 0.5 g
//! curve (both stable branches of the overhang and the unstable one between them), and the
//! two close folds of the 0.2 g curve against the bundled shooting solution.

use beamscope_model::continuation::{
    balanced_orbits_crossing, continue_branch, continue_branch_from, orbits_crossing,
    BifurcationKind, Branch, ContinuationSettings, OrbitMethod, Silent,
};
use beamscope_model::harmonic::HarmonicSettings;
use beamscope_model::orbit::Parameter;
use beamscope_model::orbit::{periodic_orbit, ShootingSettings};
use beamscope_model::quadrature::QuadratureOrder;
use beamscope_model::{BeamGroups, ExactModel, Excitation};
use std::path::Path;

fn harmonic_sweep(settings: &mut ContinuationSettings) {
    settings.method = OrbitMethod::HarmonicBalance(HarmonicSettings::default());
}

/// The 0.5 g branch by harmonic balance over [f0, f1] Hz with N modes.
fn balanced_05g(n: usize, f0: f64, f1: f64) -> (ExactModel, Branch) {
    let g = BeamGroups::reference();
    let model = ExactModel::new(g, n, QuadratureOrder::for_modes(n));
    let (w0, w1) = (g.omega_from_hz(f0), g.omega_from_hz(f1));
    let exc = Excitation {
        a_z: 0.3027,
        eta_d: 0.0037,
        omega: w0,
        drag: 0.0,
    };
    let mut s = ContinuationSettings::frequency_sweep(w0, w1);
    harmonic_sweep(&mut s);
    let branch = continue_branch(&model, &exc, &s, None, &mut Silent).expect("continuation");
    (model, branch)
}

#[test]
fn harmonic_balance_orbits_agree_with_shooting_along_the_05g_curve() {
    let (model, branch) = balanced_05g(6, 8.0, 11.0);
    let folds = branch
        .bifurcations
        .iter()
        .filter(|b| b.kind == BifurcationKind::Fold)
        .count();
    assert_eq!(folds, 2, "{:?}", branch.bifurcations);
    let unstable = branch.points.iter().filter(|p| !p.stable).count();
    assert!(unstable > 3, "the overhang's middle branch is unstable");
    let n = branch.points.len();
    let mut worst = [0.0f64; 4];
    let mut kinds = [0usize; 2];
    for k in 0..=12 {
        let p = &branch.points[k * (n - 1) / 12];
        // shooting from the balance's own state at θ = 0: a second method on the same orbit
        let orbit = periodic_orbit(&model, &p.excitation, &p.x0, &ShootingSettings::default())
            .expect("shooting converges from the balance's state");
        assert!(orbit.iterations <= 3, "{} iterations", orbit.iterations);
        let rel = |a: f64, b: f64| ((a - b) / b).abs();
        worst[0] = worst[0].max(rel(p.peaks.w_d, orbit.peaks.w_d));
        worst[1] = worst[1].max(rel(p.peaks.u_d, orbit.peaks.u_d));
        worst[2] = worst[2].max(rel(p.peaks.rotation_deg, orbit.peaks.rotation_deg));
        let dmu = (p.max_floquet_modulus - orbit.max_floquet_modulus()).abs();
        worst[3] = worst[3].max(dmu);
        if (orbit.max_floquet_modulus() - 1.0).abs() > 1e-3 {
            assert_eq!(
                p.stable,
                orbit.stable(),
                "stability at Ω = {}",
                p.parameter_value
            );
        }
        kinds[orbit.stable() as usize] += 1;
    }
    // measured: 2e-6, 1.1e-6, 1.3e-5, and multipliers 3.7e-5 (on the most curled orbit)
    assert!(
        worst[0] < 2e-5 && worst[1] < 2e-5 && worst[2] < 1e-4,
        "{worst:?}"
    );
    assert!(worst[3] < 5e-4, "multipliers differ by {}", worst[3]);
    assert!(
        kinds[0] > 0 && kinds[1] > 0,
        "both stable and unstable orbits checked"
    );
}

#[test]
fn harmonic_balance_resolves_the_two_close_folds_of_the_02g_curve() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("frf/fig4-exact-n6-az0.1211");
    let record: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("solve.json")).unwrap()).unwrap();
    let groups: BeamGroups = serde_json::from_value(record["beam"].clone()).unwrap();
    let order: QuadratureOrder = serde_json::from_value(record["quadrature"].clone()).unwrap();
    let mut settings: ContinuationSettings =
        serde_json::from_value(record["continuation"].clone()).unwrap();
    assert_eq!(
        settings.method,
        OrbitMethod::Shooting,
        "the bundled curve is shot"
    );
    harmonic_sweep(&mut settings);
    let exc = Excitation {
        a_z: record["a_z"].as_f64().unwrap(),
        eta_d: record["eta_d"].as_f64().unwrap(),
        omega: settings.start,
        drag: 0.0,
    };
    let model = ExactModel::new(groups, record["modes"].as_u64().unwrap() as usize, order);
    let branch = continue_branch(&model, &exc, &settings, None, &mut Silent).expect("continuation");
    let shot: Vec<f64> = record["folds_and_bifurcations"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|b| b["kind"] == "fold")
        .map(|b| b["f_hz"].as_f64().unwrap())
        .collect();
    let balanced: Vec<f64> = branch
        .bifurcations
        .iter()
        .filter(|b| b.kind == BifurcationKind::Fold)
        .map(|b| groups.hz_from_omega(b.parameter_value))
        .collect();
    assert_eq!(shot.len(), 2);
    assert_eq!(balanced.len(), 2, "{:?}", branch.bifurcations);
    // the folds lie 0.4 % apart; measured agreement 3e-7
    assert!((shot[0] - shot[1]).abs() / shot[0] < 5e-3);
    for (a, b) in balanced.iter().zip(&shot) {
        assert!(
            ((a - b) / b).abs() < 1e-5,
            "fold at {a} Hz, shooting {b} Hz"
        );
    }
    let peak = branch
        .points
        .iter()
        .map(|p| p.peaks.w_d)
        .fold(0.0, f64::max);
    let shot_peak = record["peak"]["w_d"].as_f64().unwrap();
    assert!(
        ((peak - shot_peak) / shot_peak).abs() < 1e-4,
        "{peak} vs {shot_peak}"
    );
}

#[test]
fn balanced_crossings_and_eta_continuation_match_shooting_inside_the_overhang() {
    let g = BeamGroups::reference();
    let (model, branch) = balanced_05g(4, 9.0, 9.8);
    let omega = g.omega_from_hz(9.47);
    let balanced = balanced_orbits_crossing(&model, &branch, omega, Parameter::Omega);
    let shot = orbits_crossing(
        &model,
        &branch,
        omega,
        Parameter::Omega,
        &ShootingSettings::default(),
    );
    assert_eq!(
        balanced.len(),
        3,
        "inside the overhang: upper, middle and lower orbits"
    );
    assert_eq!(shot.len(), 3);
    for (b, o) in balanced.iter().zip(&shot) {
        assert!(((b.peaks.w_d - o.peaks.w_d) / o.peaks.w_d).abs() < 2e-5);
        assert!(((b.peaks.u_d - o.peaks.u_d) / o.peaks.u_d).abs() < 2e-5);
        assert_eq!(b.stable(), o.stable());
        assert!(b.coefficients.is_some() && o.coefficients.is_none());
    }
    assert_eq!(
        balanced.iter().map(|o| o.stable()).collect::<Vec<_>>(),
        [true, false, true]
    );
    // continuing the upper orbit in η_d from its own coefficients, and the shot one by
    // shooting, gives the same response to the damping
    let eta = |method: OrbitMethod, orbit| {
        let settings = ContinuationSettings {
            parameter: Parameter::EtaD,
            start: 0.0037,
            end: 0.0030,
            initial_step: 0.03,
            min_step: 1e-6,
            max_step: 0.06,
            max_angle_deg: 10.0,
            max_points: 60,
            max_corrector_iterations: 8,
            shooting: ShootingSettings::default(),
            parameter_scale: 0.0037,
            method,
        };
        continue_branch_from(&model, &settings, orbit, &mut Silent).expect("η continuation")
    };
    let hb = eta(OrbitMethod::harmonic_balance(), &balanced[0]);
    let sh = eta(OrbitMethod::Shooting, &shot[0]);
    assert_eq!(
        hb.points[0].corrector_iterations, 0,
        "started from its own coefficients"
    );
    let last = hb.points.last().unwrap();
    assert!(
        last.parameter_value <= 0.0030,
        "reached η = {}",
        last.parameter_value
    );
    // the shot branch at each balanced point's η, linearly between its points
    let shot_end = sh.points.last().unwrap().parameter_value;
    let mut compared = 0;
    for p in hb.points.iter().filter(|p| p.parameter_value >= shot_end) {
        let v = p.parameter_value;
        let i = sh
            .points
            .iter()
            .position(|q| q.parameter_value <= v)
            .unwrap();
        let shot_w = if i == 0 {
            sh.points[0].peaks.w_d
        } else {
            let (a, b) = (&sh.points[i - 1], &sh.points[i]);
            let t = (v - a.parameter_value) / (b.parameter_value - a.parameter_value);
            a.peaks.w_d + t * (b.peaks.w_d - a.peaks.w_d)
        };
        assert!(
            ((p.peaks.w_d - shot_w) / shot_w).abs() < 1e-3,
            "at η = {v}: {} vs {shot_w}",
            p.peaks.w_d
        );
        compared += 1;
    }
    assert!(compared >= 5, "{compared} points compared");
}
