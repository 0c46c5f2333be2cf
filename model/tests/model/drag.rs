//! Quadratic air drag checked against the physics it must obey: over a period, what the
//! clamp puts in is what Kelvin–Voigt damping and the air take out; harmonic balance
//! agrees with shooting on the drag-damped curve; a vanishing drag group leaves today's
//! model; and drag takes a larger share of the dissipation the faster the beam moves.

use beamscope_model::continuation::{continue_branch, Branch, ContinuationSettings, Silent};
use beamscope_model::harmonic::{harmonic_orbit, HarmonicBalance, HarmonicSettings};
use beamscope_model::integrate::Tolerances;
use beamscope_model::orbit::{periodic_orbit, PeriodicOrbit, ShootingSettings};
use beamscope_model::params::{Beam, BeamGroups, Excitation, AIR_DENSITY_KG_M3};
use beamscope_model::quadrature::QuadratureOrder;
use beamscope_model::system::{BeamModel, ExactModel, Load, Power, ThirdOrderModel};

const ETA: f64 = 0.0037;
/// a_z of 0.2 g and 0.5 g RMS on the reference beam
const A_02G: f64 = 0.1211;
const A_05G: f64 = 0.3027;

/// The reference strip in air with C_d = 1.5, a flat plate's order of magnitude.
fn reference_drag() -> f64 {
    Beam::default().drag_group(AIR_DENSITY_KG_M3, 1.5)
}

fn excitation(a_z: f64, f_hz: f64, drag: f64) -> Excitation {
    Excitation {
        a_z,
        eta_d: ETA,
        omega: BeamGroups::reference().omega_from_hz(f_hz),
        drag,
    }
}

/// A harmonic-balance frequency sweep over [f0, f1] Hz.
fn balanced_sweep<M: BeamModel>(model: &M, a_z: f64, drag: f64, f0: f64, f1: f64) -> Branch {
    let g = model.groups();
    let mut s = ContinuationSettings::frequency_sweep(g.omega_from_hz(f0), g.omega_from_hz(f1));
    s.method = beamscope_model::continuation::OrbitMethod::harmonic_balance();
    continue_branch(model, &excitation(a_z, f0, drag), &s, None, &mut Silent).expect("sweep")
}

/// The orbit at the branch's largest tip deflection, shot again to closure 1e-12 with the
/// integrator at 1e-12 and 4096 phase samples, so that the period's quadrature of the
/// power is not what limits the balance.
fn tight_orbit_at_peak<M: BeamModel>(model: &M, branch: &Branch) -> PeriodicOrbit {
    let p = branch
        .points
        .iter()
        .max_by(|a, b| a.peaks.w_d.total_cmp(&b.peaks.w_d))
        .unwrap();
    let settings = ShootingSettings {
        tolerances: Tolerances {
            rtol: 1e-12,
            atol: 1e-12,
            max_steps: 2_000_000,
        },
        closure_tol: 1e-11,
        max_iterations: 20,
        samples: 4096,
    };
    periodic_orbit(model, &p.excitation, &p.x0, &settings).expect("tight shooting converges")
}

/// The period-mean of each power term along a sampled orbit (the trapezoid rule, spectrally
/// accurate on a periodic integrand).
fn mean_power<M: BeamModel>(model: &M, orbit: &PeriodicOrbit) -> Power {
    let n = model.n_modes();
    let k = orbit.samples.len();
    let mut mean = Power::default();
    for (i, x) in orbit.samples.iter().enumerate() {
        let theta = 2.0 * std::f64::consts::PI * i as f64 / k as f64;
        let p = model.power(
            &x[..n],
            &x[n..2 * n],
            &Load::at_phase(&orbit.excitation, theta),
        );
        mean.base_input += p.base_input / k as f64;
        mean.material += p.material / k as f64;
        mean.drag += p.drag / k as f64;
    }
    mean
}

fn assert_balance_closes<M: BeamModel>(model: &M, orbit: &PeriodicOrbit, what: &str) -> Power {
    let p = mean_power(model, orbit);
    let imbalance = (p.base_input - p.material - p.drag).abs() / p.base_input;
    assert!(
        imbalance < 1e-8,
        "{what}: input {:.10e} vs material {:.10e} + drag {:.10e}: {imbalance:.2e} relative",
        p.base_input,
        p.material,
        p.drag
    );
    p
}

#[test]
fn the_clamp_s_power_is_what_material_damping_and_the_air_take_over_a_period() {
    let d = reference_drag();
    let exact = ExactModel::new(BeamGroups::reference(), 4, QuadratureOrder::for_modes(4));
    let third = ThirdOrderModel::new(BeamGroups::reference(), 4, QuadratureOrder::for_modes(4));
    for drag in [0.0, d] {
        let orbit = tight_orbit_at_peak(&exact, &balanced_sweep(&exact, A_05G, drag, 8.5, 9.8));
        let p = assert_balance_closes(&exact, &orbit, &format!("exact, D = {drag}"));
        if drag == 0.0 {
            assert_eq!(p.drag, 0.0, "no drag in vacuo");
        } else {
            // the air's share must be large enough that a wrong drag term could not hide
            assert!(p.drag > 0.2 * p.material, "{p:?}");
        }
        // the third-order model at 0.2 g, where its branch has no overhang to miss
        let orbit = tight_orbit_at_peak(&third, &balanced_sweep(&third, A_02G, drag, 8.5, 9.8));
        assert_balance_closes(&third, &orbit, &format!("third-order, D = {drag}"));
    }
}

#[test]
fn harmonic_balance_agrees_with_shooting_along_the_drag_damped_05g_curve() {
    let model = ExactModel::new(BeamGroups::reference(), 4, QuadratureOrder::for_modes(4));
    let branch = balanced_sweep(&model, A_05G, reference_drag(), 8.0, 11.0);
    let n = branch.points.len();
    let mut worst = [0.0f64; 3];
    for k in 0..=10 {
        let p = &branch.points[k * (n - 1) / 10];
        let orbit = periodic_orbit(&model, &p.excitation, &p.x0, &ShootingSettings::default())
            .expect("shooting converges from the balance's state");
        let rel = |a: f64, b: f64| ((a - b) / b).abs();
        worst[0] = worst[0].max(rel(p.peaks.w_d, orbit.peaks.w_d));
        worst[1] = worst[1].max(rel(p.peaks.u_d, orbit.peaks.u_d));
        worst[2] = worst[2].max((p.max_floquet_modulus - orbit.max_floquet_modulus()).abs());
    }
    // measured: 4.9e-6, 1.1e-5, multipliers 1.7e-4
    assert!(worst[0] < 1e-4 && worst[1] < 1e-4, "{worst:?}");
    assert!(worst[2] < 1e-3, "multipliers differ by {}", worst[2]);
}

/// How many harmonics |v| v needs, where it matters most: a_z = 1.0 (1.65 g RMS) in air,
/// the tip turned past 90°. Measured peak w_d errors against shooting at H = 5, 10, 15,
/// 20, 30: 1.2e-3, 2.4e-6, 4.4e-7, 1.5e-7, 2.5e-8; in vacuo at 0.2 g (81°) 4.4e-4, 1.7e-7,
/// 1.0e-8, 3.6e-9: drag's kink in |v| costs about one decade at H = 10, and the default
/// H = 20 stays well inside 1e-4.
#[test]
fn the_default_harmonics_resolve_drag_past_horizontal() {
    let model = ExactModel::new(BeamGroups::reference(), 4, QuadratureOrder::for_modes(4));
    let branch = balanced_sweep(&model, 1.0, reference_drag(), 8.0, 11.0);
    let reference = tight_orbit_at_peak(&model, &branch);
    assert!(reference.peaks.rotation_deg > 90.0, "{:?}", reference.peaks);
    let error = |h: usize| {
        let mut hb = HarmonicBalance::new(&model, HarmonicSettings::with_harmonics(h)).unwrap();
        let guess = hb.from_states(&reference.samples);
        let orbit = harmonic_orbit(&mut hb, &reference.excitation, Some(&guess)).expect("balance");
        (orbit.peaks.w_d - reference.peaks.w_d).abs() / reference.peaks.w_d
    };
    let (e5, e10, e20) = (
        error(5),
        error(10),
        error(HarmonicSettings::default().harmonics),
    );
    assert!(e20 < 1e-6, "H = 20: {e20:.2e}");
    assert!(e10 < 2e-5, "H = 10: {e10:.2e}");
    assert!(
        e5 > 10.0 * e10,
        "five harmonics are visibly short: {e5:.2e} vs {e10:.2e}"
    );
}

/// The balance's orbit at one frequency by Newton from the straight beam.
fn balanced_orbit(model: &ExactModel, exc: &Excitation) -> PeriodicOrbit {
    let mut hb = HarmonicBalance::new(model, HarmonicSettings::default()).unwrap();
    harmonic_orbit(&mut hb, exc, None)
        .expect("balance")
        .into_periodic(&hb)
}

#[test]
fn a_vanishing_drag_group_leaves_the_vacuum_model_smoothly() {
    let model = ExactModel::new(BeamGroups::reference(), 3, QuadratureOrder::for_modes(3));
    let peak = |drag: f64| {
        balanced_orbit(&model, &excitation(0.02, 9.0, drag))
            .peaks
            .w_d
    };
    let (vacuum, d1, d2) = (peak(0.0), peak(1e-6), peak(2e-6));
    // drag only takes energy out, and its first effect is linear in D
    assert!(d1 < vacuum && d2 < d1, "{vacuum} {d1} {d2}");
    let ratio = (vacuum - d2) / (vacuum - d1);
    assert!(
        (ratio - 2.0).abs() < 0.01,
        "the change is not linear in D: {ratio}"
    );
    assert!((vacuum - d1) / vacuum < 1e-4, "{vacuum} vs {d1}");
}

#[test]
fn the_air_s_share_of_the_dissipation_grows_in_proportion_to_the_amplitude() {
    // Kelvin–Voigt dissipation goes as the velocity squared, drag as its cube: in the
    // linear range their ratio doubles when the base amplitude does.
    let model = ExactModel::new(BeamGroups::reference(), 3, QuadratureOrder::for_modes(3));
    let share = |a_z: f64| {
        let orbit = balanced_orbit(&model, &excitation(a_z, 9.0, reference_drag()));
        let p = mean_power(&model, &orbit);
        p.drag / p.material
    };
    let (small, double) = (share(0.001), share(0.002));
    assert!(
        (double / small - 2.0).abs() < 0.01,
        "drag/material {small:.4e} then {double:.4e}"
    );
    // and at the reference strip's 0.5 g peak the air takes most of it (checked above)
    assert!(small > 0.0 && small < 0.1, "{small}");
}
