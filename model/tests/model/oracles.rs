//! Analytic limits and second methods the model must reproduce: linear frequencies without
//! gravity, the heavy-column buckling value, the paper's own Eq. (14) form, linearisations
//! against forward-mode Jacobians, and quadrature convergence at the largest amplitude.

use beamscope_model::basis::cantilever_root;
use beamscope_model::harmonic::{harmonic_orbit, HarmonicBalance, HarmonicSettings};
use beamscope_model::linear::{
    kelvin_voigt_damping_ratio, natural_modes, self_weight_buckling_gamma,
};
use beamscope_model::params::{BeamGroups, Orientation, UPRIGHT_BUCKLING_GAMMA};
use beamscope_model::quadrature::QuadratureOrder;
use beamscope_model::scalar::{solve_in_place, Dual, Scalar};
use beamscope_model::system::{BeamModel, ExactModel, Load, ThirdOrderModel};
use beamscope_model::Excitation;

fn groups(gamma: f64, chi: f64) -> BeamGroups {
    BeamGroups {
        gamma,
        chi,
        ..BeamGroups::reference()
    }
}

/// Deterministic pseudo-random numbers in [-1, 1].
fn lcg(seed: &mut u64) -> f64 {
    *seed = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
}

#[test]
fn without_gravity_and_rotary_inertia_frequencies_are_beta_squared() {
    let n = 12;
    let order = QuadratureOrder {
        panels: 8,
        points_per_panel: 8,
    };
    let exact = natural_modes(&ExactModel::new(groups(0.0, 0.0), n, order));
    let third = natural_modes(&ThirdOrderModel::new(groups(0.0, 0.0), n, order));
    for k in 0..n {
        let b2 = cantilever_root(k + 1).powi(2);
        assert!(
            (exact.omega[k] / b2 - 1.0).abs() < 1e-6,
            "exact k={} {} vs {b2}",
            k + 1,
            exact.omega[k]
        );
        assert!(
            (third.omega[k] / b2 - 1.0).abs() < 1e-6,
            "third k={} {} vs {b2}",
            k + 1,
            third.omega[k]
        );
    }
    assert!((exact.omega[2] - 61.6972).abs() < 1e-4);
}

#[test]
fn fundamental_frequency_falls_to_zero_at_self_weight_buckling() {
    let order = QuadratureOrder::default();
    let model = ExactModel::new(groups(0.0, 0.0), 6, order);
    let gamma_cr = self_weight_buckling_gamma(&model);
    assert!(
        (gamma_cr / UPRIGHT_BUCKLING_GAMMA - 1.0).abs() < 1e-3,
        "gamma_cr = {gamma_cr}"
    );
    let third = self_weight_buckling_gamma(&ThirdOrderModel::new(groups(0.0, 0.0), 6, order));
    assert!(
        (third / UPRIGHT_BUCKLING_GAMMA - 1.0).abs() < 1e-3,
        "third-order gamma_cr = {third}"
    );
    let mut last = f64::INFINITY;
    for frac in [0.0, 0.5, 0.9, 0.99, 0.999] {
        let g = BeamGroups {
            gamma: frac * gamma_cr,
            ..groups(0.0, 0.0)
        };
        let w = natural_modes(&ExactModel::new(g, 6, order)).omega[0];
        assert!(w < last, "frequency must fall as gamma grows");
        last = w;
    }
    assert!(
        last < 0.05 * cantilever_root(1).powi(2),
        "Omega_1 at 0.999 gamma_cr = {last}"
    );
    // Hanging, the weight stiffens the beam.
    let hanging = BeamGroups {
        orientation: Orientation::Hanging,
        ..groups(0.4280, 0.0)
    };
    assert!(
        natural_modes(&ExactModel::new(hanging, 6, order)).omega[0] > cantilever_root(1).powi(2)
    );
}

#[test]
fn virtual_work_form_equals_the_papers_galerkin_equations() {
    let model = ExactModel::new(BeamGroups::reference(), 6, QuadratureOrder::default());
    let mut seed = 7;
    let mut ws = model.workspace::<f64>();
    for _ in 0..5 {
        let q: Vec<f64> = (0..6)
            .map(|k| 1.5 * lcg(&mut seed) / (k + 1) as f64)
            .collect();
        let qd: Vec<f64> = (0..6).map(|_| 3.0 * lcg(&mut seed)).collect();
        let qdd: Vec<f64> = (0..6).map(|_| 10.0 * lcg(&mut seed)).collect();
        let base = 0.3 * lcg(&mut seed);
        let mut mass = vec![0.0; 36];
        let mut force = vec![0.0; 6];
        let load = Load {
            base_acceleration: base,
            base_velocity: 0.0,
            eta_d: 0.0037,
            drag: 0.0,
        };
        model.mass_and_force(&q, &qd, &load, &mut ws, &mut mass, &mut force);
        let paper = model.paper_residual(&q, &qd, &qdd, base, 0.0037);
        for j in 0..6 {
            let ours: f64 = (0..6).map(|k| mass[j * 6 + k] * qdd[k]).sum::<f64>() - force[j];
            let scale = paper[j].abs().max(1.0);
            assert!(
                (ours - paper[j]).abs() < 1e-11 * scale,
                "j={j}: {ours} vs {}",
                paper[j]
            );
        }
        // the mass matrix of the exact model is symmetric
        for j in 0..6 {
            for k in 0..6 {
                assert_eq!(mass[j * 6 + k], mass[k * 6 + j]);
            }
        }
    }
}

/// ∂(M⁻¹f)/∂q at the straight beam, by dual numbers, equals −M0⁻¹ K0 of the linear analysis.
fn check_linearisation<M: BeamModel>(model: &M) {
    let n = model.n_modes();
    let mut ws = model.workspace::<Dual<6>>();
    let q: Vec<Dual<6>> = (0..n)
        .map(|k| {
            let mut d = [0.0; 6];
            d[k] = 1.0;
            Dual::new(0.0, d)
        })
        .collect();
    let qd = vec![Dual::<6>::constant(0.0); n];
    let mut mass = vec![Dual::<6>::constant(0.0); n * n];
    let mut force = vec![Dual::<6>::constant(0.0); n];
    let still = Load {
        base_acceleration: Dual::constant(0.0),
        base_velocity: Dual::constant(0.0),
        eta_d: Dual::constant(0.0),
        drag: Dual::constant(0.0),
    };
    model.mass_and_force(&q, &qd, &still, &mut ws, &mut mass, &mut force);
    let parts = model.linear_parts();
    let sg = model.groups().orientation.gravity_sign() * model.groups().gamma;
    for j in 0..n {
        for k in 0..n {
            assert!(
                (mass[j * n + k].v - parts.mass[j * n + k]).abs() < 1e-10,
                "M0[{j},{k}]"
            );
            let k0 = parts.elastic[j * n + k] - sg * parts.gravity[j * n + k];
            let df = -force[j].d[k];
            assert!(
                (df - k0).abs() < 1e-8 * k0.abs().max(1.0),
                "K0[{j},{k}] {df} vs {k0}"
            );
        }
    }
    let mut a = mass.iter().map(|v| v.v).collect::<Vec<_>>();
    let mut b = force.iter().map(|v| v.v).collect::<Vec<_>>();
    assert!(solve_in_place(&mut a, &mut b, n));
    assert!(
        b.iter().all(|v| v.abs() < 1e-14),
        "the straight beam is an equilibrium"
    );
}

#[test]
fn linearisations_agree_with_forward_mode_jacobians() {
    // a fine rule: this checks the equations' linear part, not the quadrature
    let g = BeamGroups::reference();
    let fine = QuadratureOrder {
        panels: 16,
        points_per_panel: 12,
    };
    check_linearisation(&ExactModel::new(g, 6, fine));
    check_linearisation(&ThirdOrderModel::new(g, 6, fine));
}

#[test]
fn exact_model_linear_frequency_of_the_reference_beam_is_about_9_13_hz() {
    let g = BeamGroups::reference();
    let f =
        g.hz_from_omega(natural_modes(&ExactModel::new(g, 6, QuadratureOrder::default())).omega[0]);
    assert!((f - 9.13).abs() < 0.01, "f1 = {f} Hz");
}

#[test]
fn default_quadrature_error_is_below_1e6_at_the_largest_amplitude() {
    // tip rotation about 150°: beyond anything the 0.5 g experiment reaches
    let g = BeamGroups::reference();
    for n in [2, 6, 8, 10, 12] {
        let coarse = ExactModel::new(g, n, QuadratureOrder::for_modes(n));
        let fine = ExactModel::new(
            g,
            n,
            QuadratureOrder {
                panels: 24,
                points_per_panel: 12,
            },
        );
        let mut q = vec![0.0; n];
        q[0] = 2.2;
        q[1] = -0.4;
        for (k, qk) in q.iter_mut().enumerate().skip(2) {
            *qk = 0.1 / (k * k) as f64;
        }
        let tip = fine.tip(&q).rotation_rad.to_degrees();
        assert!(
            tip > 140.0,
            "test state should bend past 140 degrees, got {tip}"
        );
        let qd: Vec<f64> = (0..n).map(|k| 4.0 / (k + 1) as f64).collect();
        let acc = |m: &ExactModel| {
            let mut ws = m.workspace::<f64>();
            let mut mass = vec![0.0; n * n];
            let mut f = vec![0.0; n];
            // drag in air, the clamp moving: |v_n| v_n has a kink where v_n changes sign
            let load = Load {
                base_acceleration: 0.3,
                base_velocity: 0.4,
                eta_d: 0.0037,
                drag: 0.12,
            };
            m.mass_and_force(&q, &qd, &load, &mut ws, &mut mass, &mut f);
            assert!(solve_in_place(&mut mass, &mut f, n));
            f
        };
        let (a, b) = (acc(&coarse), acc(&fine));
        let scale = b.iter().fold(0.0f64, |s, v| s.max(v.abs()));
        for k in 0..n {
            assert!(
                (a[k] - b[k]).abs() < 1e-6 * scale,
                "N={n} mode {k}: {} vs {}",
                a[k],
                b[k]
            );
        }
        let (ta, tb) = (coarse.tip(&q), fine.tip(&q));
        assert!((ta.w_d - tb.w_d).abs() < 1e-6 && (ta.u_d - tb.u_d).abs() < 1e-6);
    }
}

#[test]
fn the_kelvin_voigt_damping_ratio_is_eta_omega_over_two_without_gravity_and_rises_with_it() {
    let order = QuadratureOrder::default();
    let eta = 0.0037;
    let free = ExactModel::new(groups(0.0, 0.0), 6, order);
    let omega = natural_modes(&free).omega;
    for (k, omega_k) in omega.iter().enumerate().take(3) {
        let zeta = kelvin_voigt_damping_ratio(&free, eta, k);
        assert!(
            (zeta / (0.5 * eta * omega_k) - 1.0).abs() < 1e-9,
            "mode {k}: {zeta}"
        );
    }
    // Upright, gravity softens the stiffness the damping does not act on: the same η_d
    // damps the first mode more (ζ₁ = η_d β₁⁴ / 2Ω₁ with Ω₁ < β₁²).
    let heavy = ExactModel::new(groups(0.428, 0.0), 6, order);
    let (zeta, omega1) = (
        kelvin_voigt_damping_ratio(&heavy, eta, 0),
        natural_modes(&heavy).omega[0],
    );
    assert!(omega1 < omega[0]);
    assert!(zeta > 0.5 * eta * omega[0], "{zeta}");
    let b4 = cantilever_root(1).powi(4);
    assert!(
        (zeta / (eta * b4 / (2.0 * omega1)) - 1.0).abs() < 0.02,
        "{zeta}"
    );
}

/// The tip's lag behind the base at small amplitude is the single-mode oscillator's,
/// tan φ = 2ζr / (1 − r²) with r = Ω/Ω₁ and ζ the first mode's Kelvin–Voigt ratio: 90°
/// at resonance and moving by some 2/ζ degrees per unit r there, which is what lets a run
/// beside the peak tell η_d where its amplitude cannot. Upright with gravity, both from
/// the harmonic balance's orbit; the higher modes' in-phase share is below 0.05°.
#[test]
fn the_tips_lag_behind_the_base_is_the_linear_oscillators_at_small_amplitude() {
    let g = groups(0.428, 0.0);
    let model = ExactModel::new(g, 4, QuadratureOrder::for_modes(4));
    let eta_d = 0.0037;
    let omega1 = natural_modes(&model).omega[0];
    let zeta = kelvin_voigt_damping_ratio(&model, eta_d, 0);
    for r in [0.97, 0.995, 1.0, 1.005, 1.03] {
        let exc = Excitation {
            a_z: 1e-4,
            eta_d,
            omega: r * omega1,
            drag: 0.0,
        };
        let mut hb = HarmonicBalance::new(&model, HarmonicSettings::default()).unwrap();
        let orbit = harmonic_orbit(&mut hb, &exc, None).expect("balance");
        let expected = (2.0 * zeta * r).atan2(1.0 - r * r).to_degrees();
        assert!(
            (orbit.peaks.w_lag_deg - expected).abs() < 0.05,
            "r = {r}: lag {:.3} deg, single-mode {expected:.3}",
            orbit.peaks.w_lag_deg
        );
    }
}

/// A measured first natural frequency fixes the Young's modulus: a manifest whose E is 3 %
/// off (a thickness 1 % off does the same) gets back the true beam's γ and T, upright and
/// hanging, from the true beam's f₁; and an f₁ no upright beam can have is refused.
#[test]
fn a_given_first_frequency_recovers_the_beams_young_modulus() {
    use beamscope_model::linear::{beam_with_first_frequency, first_frequency_hz};
    use beamscope_model::params::Beam;
    for orientation in [Orientation::Upright, Orientation::Hanging] {
        let truth = Beam {
            orientation,
            ..Beam::default()
        };
        let f1 = first_frequency_hz(&truth, 6).unwrap();
        let off = Beam {
            youngs_modulus_pa: truth.youngs_modulus_pa * 1.03,
            ..truth
        };
        assert!((first_frequency_hz(&off, 6).unwrap() / f1 - 1.0).abs() > 0.01);
        let fixed = beam_with_first_frequency(&off, f1, 6).unwrap();
        assert!((fixed.youngs_modulus_pa / truth.youngs_modulus_pa - 1.0).abs() < 1e-10);
        let (a, b) = (
            truth.dimensionless().unwrap(),
            fixed.dimensionless().unwrap(),
        );
        assert!((a.gamma / b.gamma - 1.0).abs() < 1e-10);
        assert!((a.time_scale_s / b.time_scale_s - 1.0).abs() < 1e-10);
    }
    // so low that the modulus it needs makes γ pass the buckling value
    let e = beam_with_first_frequency(&Beam::default(), 0.01, 6).unwrap_err();
    assert!(
        matches!(
            e,
            beamscope_model::ModelError::BucklesUnderOwnWeight { .. }
                | beamscope_model::ModelError::InvalidParameter { .. }
        ),
        "{e:?}"
    );
}
