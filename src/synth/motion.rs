//! What moves in a rendered scene: the beam's centreline and the base, as functions of
//! time. Either the model's periodic orbit at a level and frequency (with the base motion
//! z0·sin(ωt) that forces it), or prescribed shapes ψ(ς, t) with known geometry.
//!
//! Shapes are evaluated exactly (no interpolation between frames): ψ from the modal
//! coordinates, positions by 8-point Gauss integration of cos ψ and sin ψ per interval.

use beamscope_model::basis::modes;
use beamscope_model::continuation::{
    continue_branch, orbits_crossing, ContinuationSettings, OrbitMethod, Silent,
};
use beamscope_model::integrate::Tolerances;
use beamscope_model::orbit::{
    peaks_of, simulate, tip_history, Parameter, PeriodicOrbit, ShootingSettings,
};
use beamscope_model::quadrature::{gauss_legendre, QuadratureOrder};
use beamscope_model::{BeamGroups, ExactModel, Excitation};
use serde::{Deserialize, Serialize};

/// The centreline at one instant, relative to the clamp, dimensionless (÷ L), at
/// `n` equally spaced arc-length stations: (u_d, w_d) with x_d = ς + u_d along the axis.
#[derive(Debug, Clone, PartialEq)]
pub struct Centreline {
    pub w_d: Vec<f64>,
    pub u_d: Vec<f64>,
    /// Tangent angle at the tip, rad.
    pub tip_rotation_rad: f64,
}

/// ψ(ς) → centreline at `n` stations.
pub fn integrate_centreline(mut psi: impl FnMut(f64) -> f64, n: usize) -> Centreline {
    let (gx, gw) = gauss_legendre(8);
    let h = 1.0 / (n - 1) as f64;
    let mut w = vec![0.0; n];
    let mut u = vec![0.0; n];
    for k in 1..n {
        let (mut sw, mut su) = (0.0, 0.0);
        for i in 0..8 {
            let s = h * ((k - 1) as f64 + 0.5 * (gx[i] + 1.0));
            let (sn, cs) = psi(s).sin_cos();
            sw += 0.5 * h * gw[i] * sn;
            su += 0.5 * h * gw[i] * (cs - 1.0);
        }
        w[k] = w[k - 1] + sw;
        u[k] = u[k - 1] + su;
    }
    Centreline {
        w_d: w,
        u_d: u,
        tip_rotation_rad: psi(1.0),
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Sweep {
    /// Reached by sweeping up in frequency: the upper branch inside an overhang.
    #[default]
    Up,
    /// Reached by sweeping down: the lower branch.
    Down,
}

/// Prescribed shape families with closed-form geometry.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "shape", rename_all = "snake_case")]
pub enum Prescribed {
    /// Straight, tilted by `angle_deg`.
    Straight { angle_deg: f64 },
    /// Constant curvature: ψ = Θ ς, a circular arc with tip angle Θ.
    Arc { tip_rotation_deg: f64 },
    /// A free-end bend ψ = Θ(t)(2ς − ς²) (zero moment at the tip), Θ(t) = Θ_max sin(2π f t):
    /// bends past horizontal to Θ_max and back.
    Bend {
        max_tip_rotation_deg: f64,
        frequency_hz: f64,
    },
}

impl Prescribed {
    pub fn psi_at(&self, s: f64, t: f64) -> f64 {
        match *self {
            Prescribed::Straight { angle_deg } => angle_deg.to_radians(),
            Prescribed::Arc { tip_rotation_deg } => tip_rotation_deg.to_radians() * s,
            Prescribed::Bend {
                max_tip_rotation_deg,
                frequency_hz,
            } => {
                let theta = max_tip_rotation_deg.to_radians()
                    * (2.0 * std::f64::consts::PI * frequency_hz * t).sin();
                theta * (2.0 * s - s * s)
            }
        }
    }
}

/// What takes energy out of the rendered beam: Kelvin–Voigt damping and the air's drag
/// group (0 in vacuo).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Damping {
    pub eta_d: f64,
    pub drag: f64,
}

/// The model's motion at one level and frequency: its periodic orbit, or the transient
/// from rest when the base starts moving at t = 0.
pub struct ModelMotion {
    xi: Vec<beamscope_model::basis::CantileverMode>,
    /// Ξ_k at the Gauss points of `integrate_centreline` per station count, computed on
    /// first use: evaluating the mode shapes costs exponentials and sines at every point.
    tables: std::sync::Mutex<std::collections::HashMap<usize, std::sync::Arc<Vec<f64>>>>,
    /// q at phases 2π i/`samples_per_period`, over one period (periodic) or over the
    /// whole transient.
    q: Vec<Vec<f64>>,
    samples_per_period: usize,
    periodic: bool,
    pub omega_rad_s: f64,
    pub base_amplitude_m: f64,
    pub groups: BeamGroups,
    pub excitation: Excitation,
    pub peak_w_d: f64,
    pub peak_rotation_deg: f64,
    /// The lag of the tip's w behind the base over the orbit, degrees (NaN for a
    /// transient, which has no one phase).
    pub w_lag_deg: f64,
}

impl ModelMotion {
    /// Solves the orbit: continuation from 8 Hz up (or 11 Hz down) to `f_hz`, then Newton
    /// at exactly `f_hz`, so the branch is the one a sweep reaches.
    pub fn solve(
        groups: BeamGroups,
        a_z: f64,
        damping: Damping,
        f_hz: f64,
        sweep: Sweep,
        n_modes: usize,
    ) -> anyhow::Result<Self> {
        let model = ExactModel::new(groups, n_modes, QuadratureOrder::for_modes(n_modes));
        let target = groups.omega_from_hz(f_hz);
        let start = match sweep {
            Sweep::Up => groups.omega_from_hz(f_hz.min(8.0) - 0.3),
            Sweep::Down => groups.omega_from_hz(f_hz.max(11.0) + 0.3),
        };
        let exc = Excitation {
            a_z,
            eta_d: damping.eta_d,
            omega: start,
            drag: damping.drag,
        };
        let mut settings = ContinuationSettings::frequency_sweep(start, target);
        // the branch only guides the shooting Newton at the target frequency
        settings.method = OrbitMethod::harmonic_balance();
        let branch = continue_branch(&model, &exc, &settings, None, &mut Silent)
            .map_err(|e| anyhow::anyhow!("{}", e.error))?;
        let shooting = ShootingSettings {
            samples: 2048,
            ..Default::default()
        };
        // The sweep ends at the target, so the last crossing is the one it reached.
        let orbit = orbits_crossing(&model, &branch, target, Parameter::Omega, &shooting)
            .pop()
            .ok_or_else(|| anyhow::anyhow!("no orbit found at {f_hz} Hz"))?;
        Ok(Self::from_orbit(groups, &orbit, n_modes))
    }

    /// The motion on a solved orbit (sampled densely: 2048 samples keep the cubic
    /// interpolation well below the extraction's errors).
    pub fn from_orbit(groups: BeamGroups, orbit: &PeriodicOrbit, n_modes: usize) -> Self {
        let exc = orbit.excitation;
        ModelMotion {
            xi: modes(n_modes),
            tables: Default::default(),
            q: orbit
                .samples
                .iter()
                .map(|s| s[..n_modes].to_vec())
                .collect(),
            samples_per_period: orbit.samples.len(),
            periodic: true,
            omega_rad_s: exc.omega / groups.time_scale_s,
            base_amplitude_m: groups.base_amplitude_m(exc.a_z, exc.omega),
            groups,
            excitation: exc,
            peak_w_d: orbit.peaks.w_d,
            peak_rotation_deg: orbit.peaks.rotation_deg,
            w_lag_deg: orbit.peaks.w_lag_deg,
        }
    }

    /// The transient from rest: the base starts moving as z0·sin(ωt) at t = 0 with the
    /// beam straight and still; integrated over `periods` forcing periods.
    pub fn from_rest(
        groups: BeamGroups,
        exc: Excitation,
        n_modes: usize,
        periods: usize,
    ) -> anyhow::Result<Self> {
        Self::from_state(groups, exc, n_modes, periods, &vec![0.0; 2 * n_modes])
    }

    /// A ring-down: the base still, the beam released at rest from its first mode's shape
    /// with the tip at `tip_w_d` (÷ L), decaying freely for at least `seconds`, sampled in
    /// periods of the linear first mode (the clock the samples follow).
    pub fn ring_down(
        groups: BeamGroups,
        damping: Damping,
        n_modes: usize,
        seconds: f64,
        tip_w_d: f64,
    ) -> anyhow::Result<Self> {
        let model = ExactModel::new(groups, n_modes, QuadratureOrder::for_modes(n_modes));
        let linear = beamscope_model::linear::natural_modes(&model);
        let periods = (seconds * groups.hz_from_omega(linear.omega[0])).ceil() as usize + 1;
        let xi = modes(n_modes);
        let v = linear.vectors.column(0);
        // the linear mode's tip deflection per unit coordinate, scaled (ψ is not small at
        // every amplitude, so twice) until the released tip sits at tip_w_d
        let tip = |c: f64| {
            integrate_centreline(
                |s| {
                    c * xi
                        .iter()
                        .zip(v.iter())
                        .map(|(m, vk)| m.xi_derivative(0, s) * vk)
                        .sum::<f64>()
                },
                51,
            )
            .w_d[50]
        };
        let mut c = tip_w_d / tip(1e-6) * 1e-6;
        for _ in 0..3 {
            c *= tip_w_d / tip(c);
        }
        let mut x0 = vec![0.0; 2 * n_modes];
        for (k, vk) in v.iter().enumerate() {
            x0[k] = c * vk;
        }
        let exc = Excitation {
            a_z: 0.0,
            eta_d: damping.eta_d,
            omega: linear.omega[0],
            drag: damping.drag,
        };
        Self::from_state(groups, exc, n_modes, periods, &x0)
    }

    /// The motion integrated from state `x0` (modal coordinates, then their rates per
    /// forcing phase) over `periods` forcing periods.
    fn from_state(
        groups: BeamGroups,
        exc: Excitation,
        n_modes: usize,
        periods: usize,
        x0: &[f64],
    ) -> anyhow::Result<Self> {
        let model = ExactModel::new(groups, n_modes, QuadratureOrder::for_modes(n_modes));
        let samples = 512;
        let sim = simulate(
            &model,
            &exc,
            x0,
            periods.max(1),
            samples,
            &Tolerances::default(),
        )?;
        let q: Vec<Vec<f64>> = sim
            .periods
            .iter()
            .flatten()
            .map(|s| s[..n_modes].to_vec())
            .collect();
        let tips = tip_history(&model, &sim.periods.concat());
        let peaks = peaks_of(&tips);
        Ok(ModelMotion {
            xi: modes(n_modes),
            tables: Default::default(),
            q,
            samples_per_period: samples,
            periodic: false,
            omega_rad_s: exc.omega / groups.time_scale_s,
            base_amplitude_m: groups.base_amplitude_m(exc.a_z, exc.omega),
            groups,
            excitation: exc,
            peak_w_d: peaks.w_d,
            peak_rotation_deg: peaks.rotation_deg,
            w_lag_deg: f64::NAN,
        })
    }

    /// Modal coordinates at forcing phase θ, by cubic (Catmull–Rom) interpolation,
    /// periodic over one period or along the transient (held at its ends).
    fn q_at(&self, theta: f64) -> Vec<f64> {
        let n = self.q.len();
        let two_pi = 2.0 * std::f64::consts::PI;
        let x = if self.periodic {
            theta.rem_euclid(two_pi) / two_pi * n as f64
        } else {
            (theta / two_pi * self.samples_per_period as f64).clamp(0.0, (n - 1) as f64)
        };
        let i = x.floor() as isize;
        let f = x - x.floor();
        let p = |k: isize| {
            let j = if self.periodic {
                (i + k).rem_euclid(n as isize)
            } else {
                (i + k).clamp(0, n as isize - 1)
            };
            &self.q[j as usize]
        };
        let (p0, p1, p2, p3) = (p(-1), p(0), p(1), p(2));
        (0..p1.len())
            .map(|m| {
                let (a, b, c, d) = (p0[m], p1[m], p2[m], p3[m]);
                b + 0.5
                    * f
                    * (c - a + f * (2.0 * a - 5.0 * b + 4.0 * c - d + f * (3.0 * (b - c) + d - a)))
            })
            .collect()
    }

    /// Phase θ = ωt of the forcing at time t (s).
    pub fn phase(&self, t_s: f64) -> f64 {
        self.omega_rad_s * t_s
    }

    pub fn psi_at(&self, s: f64, t_s: f64) -> f64 {
        let q = self.q_at(self.phase(t_s));
        self.xi
            .iter()
            .zip(&q)
            .map(|(m, qk)| m.xi_derivative(0, s) * qk)
            .sum()
    }

    pub fn centreline(&self, t_s: f64, n: usize) -> Centreline {
        let q = self.q_at(self.phase(t_s));
        let table = self.table(n);
        let nm = self.xi.len();
        let rows = table.len() / nm;
        let mut idx = 0;
        // integrate_centreline asks for ψ at its Gauss points in order, then at the tip
        integrate_centreline(
            |s| {
                if idx < rows {
                    let row = &table[idx * nm..(idx + 1) * nm];
                    idx += 1;
                    row.iter().zip(&q).map(|(x, qk)| x * qk).sum()
                } else {
                    self.xi
                        .iter()
                        .zip(&q)
                        .map(|(m, qk)| m.xi_derivative(0, s) * qk)
                        .sum()
                }
            },
            n,
        )
    }

    fn table(&self, n: usize) -> std::sync::Arc<Vec<f64>> {
        let mut tables = self.tables.lock().unwrap();
        tables
            .entry(n)
            .or_insert_with(|| {
                let (gx, _) = gauss_legendre(8);
                let h = 1.0 / (n - 1) as f64;
                let mut t = Vec::with_capacity((n - 1) * 8 * self.xi.len());
                for k in 1..n {
                    for g in &gx {
                        let s = h * ((k - 1) as f64 + 0.5 * (g + 1.0));
                        t.extend(self.xi.iter().map(|m| m.xi_derivative(0, s)));
                    }
                }
                std::sync::Arc::new(t)
            })
            .clone()
    }

    /// Base displacement along +w, m: z0 sin(ωt).
    pub fn base_m(&self, t_s: f64) -> f64 {
        self.base_amplitude_m * self.phase(t_s).sin()
    }
}

/// The first linear mode's frequency of the exact model with `n_modes` modes, Hz.
pub fn first_mode_hz(groups: BeamGroups, n_modes: usize) -> f64 {
    let model = ExactModel::new(groups, n_modes, QuadratureOrder::for_modes(n_modes));
    groups.hz_from_omega(beamscope_model::linear::natural_modes(&model).omega[0])
}

/// Either source of motion.
pub enum Motion {
    Model(Box<ModelMotion>),
    Prescribed {
        shape: Prescribed,
        base_amplitude_m: f64,
        base_frequency_hz: f64,
    },
}

impl Motion {
    pub fn centreline(&self, t_s: f64, n: usize) -> Centreline {
        match self {
            Motion::Model(m) => m.centreline(t_s, n),
            Motion::Prescribed { shape, .. } => integrate_centreline(|s| shape.psi_at(s, t_s), n),
        }
    }

    pub fn base_m(&self, t_s: f64) -> f64 {
        match self {
            Motion::Model(m) => m.base_m(t_s),
            Motion::Prescribed {
                base_amplitude_m,
                base_frequency_hz,
                ..
            } => base_amplitude_m * (2.0 * std::f64::consts::PI * base_frequency_hz * t_s).sin(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arc_centreline_matches_the_circle() {
        let theta: f64 = 1.2;
        let c = integrate_centreline(|s| theta * s, 51);
        for k in 0..51 {
            let s = k as f64 / 50.0;
            let r = 1.0 / theta;
            let w = r * (1.0 - (theta * s).cos());
            let x = r * (theta * s).sin();
            assert!((c.w_d[k] - w).abs() < 1e-13);
            assert!((c.u_d[k] - (x - s)).abs() < 1e-13);
        }
    }

    /// The rendered motion in air is the model's orbit with drag: its tip reaches the
    /// peak harmonic balance gives with the same drag group, not the vacuum one.
    #[test]
    fn a_scene_in_air_moves_as_the_model_with_drag() {
        use beamscope_model::harmonic::{harmonic_orbit, HarmonicBalance, HarmonicSettings};
        let scene = crate::synth::Scene {
            motion: crate::synth::MotionSpec::Model {
                base_rms_g: 0.5,
                f_hz: 9.0,
                eta_d: 0.0037,
                sweep: Sweep::Up,
                modes: 3,
                drag_cd: 1.5,
            },
            ..Default::default()
        };
        let drag = crate::synth::scene_drag_group(&scene, 1.5);
        let Motion::Model(m) = crate::synth::build_motion(&scene).unwrap() else {
            panic!("a model scene")
        };
        let period = 1.0 / 9.0;
        let rendered = (0..400)
            .map(|i| m.centreline(i as f64 * period / 400.0, 51).w_d[50].abs())
            .fold(0.0, f64::max);
        let groups = crate::synth::scene_groups(&scene);
        let model = ExactModel::new(groups, 3, QuadratureOrder::for_modes(3));
        let mut hb = HarmonicBalance::new(&model, HarmonicSettings::default()).unwrap();
        let mut peak = |drag: f64| {
            let exc = Excitation {
                a_z: groups.a_z_from_rms_g(0.5),
                eta_d: 0.0037,
                omega: groups.omega_from_hz(9.0),
                drag,
            };
            harmonic_orbit(&mut hb, &exc, None).unwrap().peaks.w_d
        };
        let (in_air, in_vacuo) = (peak(drag), peak(0.0));
        assert!(
            (rendered / in_air - 1.0).abs() < 1e-3,
            "{rendered} vs {in_air}"
        );
        assert!(in_vacuo > 1.05 * in_air, "{in_vacuo} vs {in_air}");
    }
}
