//! Periodic orbits and branches checked against second methods: plain time integration to
//! steady state, perturbation growth for stability, linear modal theory at small a_z, and
//! the paper's Section 5 statements about the third-order model.

use beamscope_model::continuation::{
    continue_branch, BifurcationKind, Branch, ContinuationSettings, OrbitMethod, Silent,
};
use beamscope_model::integrate::Tolerances;
use beamscope_model::orbit::{
    peaks_of, periodic_orbit, simulate, tip_history, Peaks, ShootingSettings,
};
use beamscope_model::params::{BeamGroups, Excitation};
use beamscope_model::quadrature::QuadratureOrder;
use beamscope_model::system::{BeamModel, ExactModel, ThirdOrderModel};
use beamscope_model::ModelError;
use nalgebra::{Complex, DMatrix, DVector};

const ETA: f64 = 0.0037;

fn exact(n: usize) -> ExactModel {
    ExactModel::new(BeamGroups::reference(), n, QuadratureOrder::for_modes(n))
}

/// A frequency sweep from f0 to f1 Hz by shooting, the method these tests check.
fn sweep<M: BeamModel>(model: &M, a_z: f64, f0: f64, f1: f64) -> Branch {
    sweep_by(model, a_z, f0, f1, OrbitMethod::Shooting)
}

/// The same sweep by harmonic balance, where a test needs only a branch's peaks or seeds:
/// about ten times faster, and checked against shooting in `harmonic.rs`.
fn balanced_sweep<M: BeamModel>(model: &M, a_z: f64, f0: f64, f1: f64) -> Branch {
    sweep_by(model, a_z, f0, f1, OrbitMethod::harmonic_balance())
}

fn sweep_by<M: BeamModel>(model: &M, a_z: f64, f0: f64, f1: f64, method: OrbitMethod) -> Branch {
    let g = model.groups();
    let exc = Excitation {
        a_z,
        eta_d: ETA,
        omega: g.omega_from_hz(f0),
        drag: 0.0,
    };
    let mut s = ContinuationSettings::frequency_sweep(g.omega_from_hz(f0), g.omega_from_hz(f1));
    s.method = method;
    continue_branch(model, &exc, &s, None, &mut Silent).expect("continuation")
}

/// Integrates until the peaks change by less than `tol` (relative) between periods.
///
/// At the integrator's tolerance of 1e-8 the steady peaks came within 1e-8 of the shot
/// orbits' (measured), two orders inside the comparisons' 1e-6; 1e-10 cost 2.5 times the
/// steps for nothing.
fn steady_state_peaks<M: BeamModel>(
    model: &M,
    exc: &Excitation,
    x0: &[f64],
    tol: f64,
) -> (Peaks, Vec<f64>) {
    let tight = Tolerances {
        rtol: 1e-8,
        atol: 1e-8,
        max_steps: 1_000_000,
    };
    let mut x = x0.to_vec();
    let mut last: Option<Peaks> = None;
    for _ in 0..300 {
        let sim = simulate(model, exc, &x, 10, 512, &tight).unwrap();
        let p = peaks_of(&tip_history(model, sim.periods.last().unwrap()));
        x = sim.end;
        if let Some(l) = last {
            if ((p.w_d - l.w_d) / p.w_d).abs() < tol && ((p.u_d - l.u_d) / p.u_d).abs() < tol {
                return (p, x);
            }
        }
        last = Some(p);
    }
    panic!("no steady state at Omega = {}", exc.omega);
}

fn rel(a: f64, b: f64) -> f64 {
    ((a - b) / b).abs()
}

fn nearest(branch: &Branch, omega: f64, pred: impl Fn(usize) -> bool) -> usize {
    (0..branch.points.len())
        .filter(|&i| pred(i))
        .min_by(|&a, &b| {
            (branch.points[a].parameter_value - omega)
                .abs()
                .total_cmp(&(branch.points[b].parameter_value - omega).abs())
        })
        .unwrap()
}

#[test]
fn orbits_close_and_match_time_integration_on_both_stable_branches_at_half_g() {
    let model = exact(6);
    let g = *model.groups();
    let a_z = g.a_z_from_rms_g(0.5);
    let branch = sweep(&model, a_z, 8.8, 10.0);
    let folds: Vec<_> = branch
        .bifurcations
        .iter()
        .filter(|b| b.kind == BifurcationKind::Fold)
        .collect();
    assert_eq!(
        folds.len(),
        2,
        "0.5 g curve has two folds: {:?}",
        branch.bifurcations
    );
    let (lo, hi) = (
        folds[1].parameter_value.min(folds[0].parameter_value),
        folds[0].parameter_value.max(folds[1].parameter_value),
    );
    let i1 = folds[0].after_point;
    let i2 = folds[1].after_point;
    let mid = 0.5 * (lo + hi);
    // upper stable branch (before the first fold), unstable middle, lower stable branch
    let upper = nearest(&branch, mid, |i| i < i1);
    let middle = nearest(&branch, mid, |i| i >= i1 && i < i2);
    let lower = nearest(&branch, mid, |i| i >= i2);
    assert!(branch.points[upper].stable && branch.points[lower].stable);
    assert!(!branch.points[middle].stable);
    assert!(branch.points[upper].peaks.w_d > branch.points[lower].peaks.w_d);
    let mut checked = 0;
    for idx in [upper, lower] {
        let p = &branch.points[idx];
        let x: Vec<f64> = p.x0.iter().map(|v| v * 1.01).collect();
        let (ts, _) = steady_state_peaks(&model, &p.excitation, &x, 1e-9);
        assert!(
            rel(ts.w_d, p.peaks.w_d) < 1e-6,
            "w at {}: {} vs {}",
            p.parameter_value,
            ts.w_d,
            p.peaks.w_d
        );
        assert!(rel(ts.u_d, p.peaks.u_d) < 1e-6);
        assert!(rel(ts.rotation_deg, p.peaks.rotation_deg) < 1e-6);
        checked += 1;
    }
    // the unstable orbit: a small perturbation leaves it for another orbit
    let p = &branch.points[middle];
    let x: Vec<f64> = p.x0.iter().map(|v| v * (1.0 + 1e-4)).collect();
    let (ts, _) = steady_state_peaks(&model, &p.excitation, &x, 1e-7);
    assert!(
        rel(ts.w_d, p.peaks.w_d) > 1e-2,
        "the unstable orbit was not left: {} vs {}",
        ts.w_d,
        p.peaks.w_d
    );
    assert_eq!(checked, 2);
}

/// Away from the overhang, at three frequencies, the orbit reached from rest is the one
/// shot from the branch's seed. The seeds come from a harmonic-balance sweep, so this test
/// runs beside the one above instead of after it.
#[test]
fn away_from_the_overhang_the_orbit_reached_from_rest_is_the_shot_one_at_half_g() {
    let model = exact(6);
    let g = *model.groups();
    let a_z = g.a_z_from_rms_g(0.5);
    let branch = balanced_sweep(&model, a_z, 8.8, 10.0);
    let mut checked = 0;
    for f in [8.8, 9.2, 9.9] {
        let omega = g.omega_from_hz(f);
        let exc = Excitation {
            a_z,
            eta_d: ETA,
            omega,
            drag: 0.0,
        };
        let orbit = periodic_orbit(
            &model,
            &exc,
            &branch.points[nearest(&branch, omega, |_| true)].x0,
            &ShootingSettings::default(),
        )
        .unwrap();
        assert!(orbit.closure < 1e-9, "closure {}", orbit.closure);
        assert!(orbit.stable());
        let (ts, _) = steady_state_peaks(&model, &exc, &[0.0; 12], 1e-9);
        assert!(
            rel(ts.w_d, orbit.peaks.w_d) < 1e-6,
            "w at {f} Hz: {} vs {}",
            ts.w_d,
            orbit.peaks.w_d
        );
        assert!(rel(ts.rotation_deg, orbit.peaks.rotation_deg) < 1e-6);
        checked += 1;
    }
    assert_eq!(checked, 3);
}

#[test]
fn both_folds_at_a_fifth_of_g_are_resolved_less_than_half_a_percent_apart() {
    let model = exact(6);
    let g = *model.groups();
    let a_z = g.a_z_from_rms_g(0.2);
    let branch = sweep(&model, a_z, 8.8, 9.8);
    let folds: Vec<f64> = branch
        .bifurcations
        .iter()
        .filter(|b| b.kind == BifurcationKind::Fold)
        .map(|b| g.hz_from_omega(b.parameter_value))
        .collect();
    assert_eq!(folds.len(), 2, "{:?}", branch.bifurcations);
    let gap = (folds[0] - folds[1]).abs() / folds[0];
    assert!(gap > 0.0 && gap < 5e-3, "folds at {folds:?}");
    // several points on the unstable branch between them, all unstable
    let (a, b) = (
        branch.bifurcations[0].after_point,
        branch.bifurcations[1].after_point,
    );
    assert!(b - a >= 3, "unstable branch resolved by {} points", b - a);
    assert!(branch.points[a..b].iter().all(|p| !p.stable));
    assert!(branch.points[..a]
        .iter()
        .chain(&branch.points[b..])
        .all(|p| p.stable));
    // every orbit closes
    for p in &branch.points {
        assert!(p.max_floquet_modulus.is_finite());
    }
    let orbit = periodic_orbit(
        &model,
        &branch.points[a].excitation,
        &branch.points[a].x0,
        &ShootingSettings::default(),
    )
    .unwrap();
    assert!(orbit.closure < 1e-9);
}

/// Linear modal response of the straight beam: |w_tip| of the harmonic solution.
fn linear_tip_amplitude<M: BeamModel>(
    model: &M,
    a_z: f64,
    omega: f64,
    tip_of_q: &[f64],
    load: &[f64],
) -> f64 {
    let n = model.n_modes();
    let parts = model.linear_parts();
    let sg = model.groups().orientation.gravity_sign() * model.groups().gamma;
    let mut a = DMatrix::<Complex<f64>>::zeros(n, n);
    for j in 0..n {
        for k in 0..n {
            let kk = parts.elastic[j * n + k] - sg * parts.gravity[j * n + k];
            a[(j, k)] = Complex::new(
                kk - omega * omega * parts.mass[j * n + k],
                omega * ETA * parts.elastic[j * n + k],
            );
        }
    }
    let b = DVector::from_iterator(n, load.iter().map(|&c| Complex::new(a_z * c, 0.0)));
    let q = a.lu().solve(&b).unwrap();
    q.iter()
        .zip(tip_of_q)
        .map(|(qk, &t)| qk * t)
        .sum::<Complex<f64>>()
        .norm()
}

#[test]
fn at_tiny_excitation_both_models_agree_and_match_linear_modal_theory() {
    let g = BeamGroups::reference();
    let ex = exact(6);
    let th = ThirdOrderModel::new(g, 6, QuadratureOrder::for_modes(6));
    let a_z = 0.001;
    let modes = beamscope_model::basis::modes(6);
    let fine = beamscope_model::quadrature::Quadrature::new(QuadratureOrder {
        panels: 16,
        points_per_panel: 12,
    });
    let int_phi: Vec<f64> = modes
        .iter()
        .map(|m| {
            fine.nodes
                .iter()
                .zip(&fine.weights)
                .map(|(&x, &w)| w * m.phi(x))
                .sum()
        })
        .collect();
    let tip_exact: Vec<f64> = modes.iter().map(|m| m.phi(1.0) / m.beta).collect();
    let load_exact: Vec<f64> = int_phi
        .iter()
        .zip(&modes)
        .map(|(i, m)| i / m.beta)
        .collect();
    let tip_third: Vec<f64> = modes.iter().map(|m| m.phi(1.0)).collect();
    for f in [8.0, 8.8, 9.1, 9.13, 9.2, 9.6, 10.5] {
        let omega = g.omega_from_hz(f);
        let exc = Excitation {
            a_z,
            eta_d: ETA,
            omega,
            drag: 0.0,
        };
        let oe = periodic_orbit(&ex, &exc, &[0.0; 12], &ShootingSettings::default()).unwrap();
        let ot = periodic_orbit(&th, &exc, &[0.0; 12], &ShootingSettings::default()).unwrap();
        let le = linear_tip_amplitude(&ex, a_z, omega, &tip_exact, &load_exact);
        let lt = linear_tip_amplitude(&th, a_z, omega, &tip_third, &int_phi);
        assert!(
            rel(oe.peaks.w_d, ot.peaks.w_d) < 5e-3,
            "{f} Hz: exact {} third {}",
            oe.peaks.w_d,
            ot.peaks.w_d
        );
        assert!(
            rel(oe.peaks.w_d, le) < 5e-3,
            "{f} Hz: exact {} linear {le}",
            oe.peaks.w_d
        );
        assert!(
            rel(ot.peaks.w_d, lt) < 5e-3,
            "{f} Hz: third {} linear {lt}",
            ot.peaks.w_d
        );
        assert!(
            rel(le, lt) < 1e-3,
            "the two linearisations differ: {le} vs {lt}"
        );
    }
}

fn peak_of(b: &Branch) -> Peaks {
    let p = b
        .points
        .iter()
        .max_by(|x, y| x.peaks.w_d.total_cmp(&y.peaks.w_d))
        .unwrap();
    p.peaks
}

#[test]
fn third_order_model_agrees_at_small_amplitude_and_overshoots_one_at_a_z_0_2() {
    let g = BeamGroups::reference();
    let ex = exact(6);
    let th = ThirdOrderModel::new(g, 6, QuadratureOrder::for_modes(6));
    let (pe, pt) = (
        peak_of(&balanced_sweep(&ex, 0.025, 8.8, 9.6)),
        peak_of(&balanced_sweep(&th, 0.025, 8.8, 9.6)),
    );
    assert!(
        rel(pt.w_d, pe.w_d) < 0.02,
        "a_z = 0.025: exact {} third {}",
        pe.w_d,
        pt.w_d
    );
    let (pe, pt) = (
        peak_of(&balanced_sweep(&ex, 0.20, 8.8, 10.0)),
        peak_of(&balanced_sweep(&th, 0.20, 8.8, 10.0)),
    );
    assert!(pe.w_d < 1.0, "exact peak w_d {}", pe.w_d);
    assert!(pt.w_d > 1.0, "third-order peak w_d {}", pt.w_d);
}

#[test]
fn six_modes_are_converged_against_ten_at_half_g() {
    let six = exact(6);
    let ten = exact(10);
    let g = *six.groups();
    let a_z = g.a_z_from_rms_g(0.5);
    // Seeds only: the orbits compared are shot.
    let branch = balanced_sweep(&six, a_z, 9.0, 9.5);
    for f in [9.2, 9.45] {
        let omega = g.omega_from_hz(f);
        let p = &branch.points[nearest(&branch, omega, |_| true)];
        let exc = Excitation {
            a_z,
            eta_d: ETA,
            omega,
            drag: 0.0,
        };
        let o6 = periodic_orbit(&six, &exc, &p.x0, &ShootingSettings::default()).unwrap();
        let mut guess = vec![0.0; 20];
        guess[..6].copy_from_slice(&o6.x0[..6]);
        guess[10..16].copy_from_slice(&o6.x0[6..]);
        let o10 = periodic_orbit(&ten, &exc, &guess, &ShootingSettings::default()).unwrap();
        assert!(
            o6.peaks.rotation_deg > 60.0,
            "a large-amplitude orbit: {:?}",
            o6.peaks
        );
        assert!(
            rel(o6.peaks.w_d, o10.peaks.w_d) < 5e-3,
            "{f} Hz w: {} vs {}",
            o6.peaks.w_d,
            o10.peaks.w_d
        );
        assert!(
            rel(o6.peaks.u_d, o10.peaks.u_d) < 5e-3,
            "{f} Hz u: {} vs {}",
            o6.peaks.u_d,
            o10.peaks.u_d
        );
        assert!(rel(o6.peaks.rotation_deg, o10.peaks.rotation_deg) < 5e-3);
    }
}

#[test]
fn bad_input_is_refused_and_a_stalled_continuation_keeps_its_points() {
    let model = exact(2);
    let exc = Excitation {
        a_z: f64::NAN,
        eta_d: ETA,
        omega: 3.0,
        drag: 0.0,
    };
    assert!(matches!(
        periodic_orbit(&model, &exc, &[0.0; 4], &ShootingSettings::default()),
        Err(ModelError::InvalidParameter { name: "a_z", .. })
    ));
    let exc = Excitation {
        a_z: 0.1,
        eta_d: ETA,
        omega: -1.0,
        drag: 0.0,
    };
    assert!(periodic_orbit(&model, &exc, &[0.0; 4], &ShootingSettings::default()).is_err());
    let exc = Excitation {
        a_z: 0.1,
        eta_d: ETA,
        omega: 3.0,
        drag: 0.0,
    };
    let empty = ContinuationSettings::frequency_sweep(3.2, 3.2);
    let e = continue_branch(&model, &exc, &empty, None, &mut Silent).unwrap_err();
    assert!(
        matches!(e.error, ModelError::EmptyRange { .. }),
        "{}",
        e.error
    );
    // a corrector allowed no iterations cannot converge: the step shrinks below its minimum
    let mut stuck = ContinuationSettings::frequency_sweep(3.0, 4.0);
    stuck.max_corrector_iterations = 0;
    stuck.initial_step = 0.1;
    stuck.min_step = 0.02;
    let e = match continue_branch(&model, &exc, &stuck, None, &mut Silent) {
        Ok(b) => panic!("continuation should stall, got {} points", b.points.len()),
        Err(e) => e,
    };
    match &e.error {
        ModelError::ContinuationStalled {
            parameter,
            value,
            points_kept,
            ..
        } => {
            assert_eq!(*parameter, "omega");
            assert!((value - 3.0).abs() < 1e-12);
            assert_eq!(*points_kept, e.branch.points.len());
            assert!(*points_kept >= 1);
        }
        other => panic!("unexpected error {other}"),
    }
    assert!(e.to_string().contains("omega = 3.0"), "{e}");
}

#[test]
fn continuation_in_excitation_level_and_damping_meets_fixed_parameter_orbits() {
    let model = exact(4);
    let g = *model.groups();
    let omega = g.omega_from_hz(8.6);
    // a_z from 0.05 to 0.15 at fixed Ω, then an independent Newton solve at the end value
    let base = Excitation {
        a_z: 0.05,
        eta_d: ETA,
        omega,
        drag: 0.0,
    };
    let mut s = ContinuationSettings::frequency_sweep(0.05, 0.15);
    s.parameter = beamscope_model::orbit::Parameter::AZ;
    let branch = continue_branch(&model, &base, &s, None, &mut Silent).expect("a_z continuation");
    let last = branch.points.last().unwrap();
    assert!(last.parameter_value >= 0.15);
    let direct = periodic_orbit(
        &model,
        &Excitation {
            a_z: last.parameter_value,
            ..base
        },
        &[0.0; 8],
        &ShootingSettings::default(),
    )
    .unwrap();
    assert!(
        rel(direct.peaks.w_d, last.peaks.w_d) < 1e-6,
        "{} vs {}",
        direct.peaks.w_d,
        last.peaks.w_d
    );
    // the response grows monotonically with the level below resonance
    assert!(branch
        .points
        .windows(2)
        .all(|w| w[1].peaks.w_d > w[0].peaks.w_d));
    // η_d from 0.002 to 0.008: more damping, less response
    let base = Excitation {
        a_z: 0.1,
        eta_d: 0.002,
        omega,
        drag: 0.0,
    };
    let mut s = ContinuationSettings::frequency_sweep(0.002, 0.008);
    s.parameter = beamscope_model::orbit::Parameter::EtaD;
    s.initial_step = 0.001;
    s.max_step = 0.002;
    s.min_step = 1e-7;
    let branch = continue_branch(&model, &base, &s, None, &mut Silent).expect("eta_d continuation");
    let last = branch.points.last().unwrap();
    let direct = periodic_orbit(
        &model,
        &Excitation {
            eta_d: last.parameter_value,
            ..base
        },
        &[0.0; 8],
        &ShootingSettings::default(),
    )
    .unwrap();
    assert!(rel(direct.peaks.w_d, last.peaks.w_d) < 1e-6);
    assert!(branch.points.first().unwrap().peaks.w_d > last.peaks.w_d);
}
