//! Beam and excitation parameters: the dimensional description a lab writes down and the
//! dimensionless groups of the reference paper's Eq. (11) that the equations use.
//!
//! γ = mgL³/EI, χ = J/(mL²) = h²/(12L²), T = L²√(m/EI) = √(γL/g), Ω = ωT,
//! η_d = η/(ET), a_z = A·T²/L with A = √2 × RMS base acceleration (so a_z = √2·γ·RMS/g).

use crate::error::ModelError;
use serde::{Deserialize, Serialize};

/// The gravitational acceleration the reference numbers were derived with.
pub const GRAVITY_M_S2: f64 = 9.81;

/// Dry air at 20 °C and 1013 hPa.
pub const AIR_DENSITY_KG_M3: f64 = 1.204;

/// Self-weight buckling value of γ for an upright cantilever (heavy column, Greenhill):
/// the first zero of J_{-1/3}(2/3 √γ), γ_cr ≈ 7.8373.
pub const UPRIGHT_BUCKLING_GAMMA: f64 = 7.837_347;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Orientation {
    /// Clamp at the bottom: gravity compresses the beam and lowers its frequencies.
    #[default]
    Upright,
    /// Clamp at the top: gravity stretches the beam and raises them.
    Hanging,
}

impl Orientation {
    /// +1 where gravity destabilises (upright), −1 where it stiffens (hanging).
    pub fn gravity_sign(self) -> f64 {
        match self {
            Orientation::Upright => 1.0,
            Orientation::Hanging => -1.0,
        }
    }
}

/// A beam as measured in the lab (SI units).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Beam {
    pub length_m: f64,
    pub thickness_m: f64,
    pub width_m: f64,
    pub youngs_modulus_pa: f64,
    pub density_kg_m3: f64,
    pub orientation: Orientation,
}

impl Default for Beam {
    /// The reference spring-steel beam of docs/design.md.
    fn default() -> Self {
        Beam {
            length_m: 0.0815,
            thickness_m: 0.0762e-3,
            width_m: 10e-3,
            youngs_modulus_pa: 201e9,
            density_kg_m3: 7850.0,
            orientation: Orientation::Upright,
        }
    }
}

fn positive(name: &'static str, v: f64) -> Result<(), ModelError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ModelError::InvalidParameter {
            name,
            value: v,
            reason: "must be a finite positive number",
        })
    }
}

impl Beam {
    pub fn validate(&self) -> Result<(), ModelError> {
        positive("length_m", self.length_m)?;
        positive("thickness_m", self.thickness_m)?;
        positive("width_m", self.width_m)?;
        positive("youngs_modulus_pa", self.youngs_modulus_pa)?;
        positive("density_kg_m3", self.density_kg_m3)
    }

    pub fn mass_per_length_kg_m(&self) -> f64 {
        self.density_kg_m3 * self.width_m * self.thickness_m
    }

    pub fn bending_stiffness_n_m2(&self) -> f64 {
        self.youngs_modulus_pa * self.width_m * self.thickness_m.powi(3) / 12.0
    }

    /// γ = mgL³/EI.
    pub fn gamma(&self) -> f64 {
        self.mass_per_length_kg_m() * GRAVITY_M_S2 * self.length_m.powi(3)
            / self.bending_stiffness_n_m2()
    }

    /// χ = J/(mL²) = h²/(12 L²).
    pub fn chi(&self) -> f64 {
        self.thickness_m.powi(2) / (12.0 * self.length_m.powi(2))
    }

    /// T = L² √(m/EI) in seconds.
    pub fn time_scale_s(&self) -> f64 {
        self.length_m.powi(2) * (self.mass_per_length_kg_m() / self.bending_stiffness_n_m2()).sqrt()
    }

    /// The drag group D = ½ ρ_air C_d b L / m = ρ_air C_d L / (2 ρ h): the quadratic
    /// drag per unit length, ½ ρ_air C_d b V², in the scale m L / T² of the model's
    /// forces, with V in L / T. For the reference strip in air (1.204 kg/m³) with
    /// C_d = 1.5, D = 0.123.
    pub fn drag_group(&self, air_density_kg_m3: f64, drag_coefficient: f64) -> f64 {
        air_density_kg_m3 * drag_coefficient * self.length_m
            / (2.0 * self.density_kg_m3 * self.thickness_m)
    }

    /// The dimensionless beam, refused where it buckles under its own weight.
    pub fn dimensionless(&self) -> Result<BeamGroups, ModelError> {
        self.validate()?;
        BeamGroups::new(
            self.gamma(),
            self.chi(),
            self.orientation,
            self.time_scale_s(),
            self.length_m,
        )
    }
}

/// The beam in the paper's groups, with the scales that turn them back into SI units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BeamGroups {
    pub gamma: f64,
    pub chi: f64,
    pub orientation: Orientation,
    /// T in seconds (for Hz ↔ Ω).
    pub time_scale_s: f64,
    /// L in metres (for w_d ↔ mm).
    pub length_m: f64,
}

impl BeamGroups {
    pub fn new(
        gamma: f64,
        chi: f64,
        orientation: Orientation,
        time_scale_s: f64,
        length_m: f64,
    ) -> Result<Self, ModelError> {
        if !(gamma.is_finite() && gamma >= 0.0) {
            return Err(ModelError::InvalidParameter {
                name: "gamma",
                value: gamma,
                reason: "must be finite and non-negative",
            });
        }
        if !(chi.is_finite() && chi >= 0.0) {
            return Err(ModelError::InvalidParameter {
                name: "chi",
                value: chi,
                reason: "must be finite and non-negative",
            });
        }
        positive("time_scale_s", time_scale_s)?;
        positive("length_m", length_m)?;
        if orientation == Orientation::Upright && gamma >= UPRIGHT_BUCKLING_GAMMA {
            return Err(ModelError::BucklesUnderOwnWeight {
                gamma,
                critical: UPRIGHT_BUCKLING_GAMMA,
            });
        }
        Ok(BeamGroups {
            gamma,
            chi,
            orientation,
            time_scale_s,
            length_m,
        })
    }

    /// The paper's own numbers for the reference beam: γ = 0.4280, χ = 7.28e-8,
    /// T = √(γL/g) = 59.63 ms, L = 81.5 mm.
    pub fn reference() -> Self {
        let gamma = 0.4280;
        let length_m = 0.0815;
        BeamGroups {
            gamma,
            chi: 7.28e-8,
            orientation: Orientation::Upright,
            time_scale_s: (gamma * length_m / GRAVITY_M_S2).sqrt(),
            length_m,
        }
    }

    /// Ω = 2π f T.
    pub fn omega_from_hz(&self, f_hz: f64) -> f64 {
        2.0 * std::f64::consts::PI * f_hz * self.time_scale_s
    }

    pub fn hz_from_omega(&self, omega: f64) -> f64 {
        omega / (2.0 * std::f64::consts::PI * self.time_scale_s)
    }

    /// a_z for a base RMS acceleration in g: a_z = √2 · RMS · g · T²/L.
    pub fn a_z_from_rms_g(&self, rms_g: f64) -> f64 {
        std::f64::consts::SQRT_2 * rms_g * GRAVITY_M_S2 * self.time_scale_s.powi(2) / self.length_m
    }

    pub fn rms_g_from_a_z(&self, a_z: f64) -> f64 {
        a_z / self.a_z_from_rms_g(1.0)
    }

    /// Base displacement amplitude z0 (m) at angular frequency Ω for level a_z.
    pub fn base_amplitude_m(&self, a_z: f64, omega: f64) -> f64 {
        a_z * self.length_m / (omega * omega)
    }
}

/// The excitation and damping: what continuation varies.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Excitation {
    /// Dimensionless base acceleration amplitude a_z.
    pub a_z: f64,
    /// Dimensionless Kelvin–Voigt damping η_d.
    pub eta_d: f64,
    /// Dimensionless excitation frequency Ω = ωT.
    pub omega: f64,
    /// Dimensionless quadratic drag D = ρ_air C_d L / (2 ρ h) ([`Beam::drag_group`]);
    /// 0 in vacuo.
    #[serde(default)]
    pub drag: f64,
}

impl Excitation {
    pub fn validate(&self) -> Result<(), ModelError> {
        for (name, v) in [
            ("a_z", self.a_z),
            ("eta_d", self.eta_d),
            ("drag", self.drag),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ModelError::InvalidParameter {
                    name,
                    value: v,
                    reason: "must be finite and non-negative",
                });
            }
        }
        positive("omega", self.omega)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_beam_reproduces_the_papers_groups() {
        let b = Beam::default().dimensionless().unwrap();
        assert!((b.gamma / 0.4280 - 1.0).abs() < 2e-3, "gamma {}", b.gamma);
        assert!((b.chi / 7.28e-8 - 1.0).abs() < 2e-3, "chi {}", b.chi);
        let r = BeamGroups::reference();
        assert!((r.time_scale_s - 0.05963).abs() < 1e-5);
        assert!((r.a_z_from_rms_g(0.2) - 0.1211).abs() < 1e-4);
        assert!((r.a_z_from_rms_g(0.5) - 0.3027).abs() < 1e-4);
        // T from E, ρ, h and T from √(γL/g) are the same quantity.
        let beam = Beam::default();
        let t2 = (beam.gamma() * beam.length_m / GRAVITY_M_S2).sqrt();
        assert!((beam.time_scale_s() / t2 - 1.0).abs() < 1e-12);
    }

    #[test]
    fn bad_beams_are_refused() {
        let b = Beam {
            thickness_m: f64::NAN,
            ..Default::default()
        };
        assert!(b.dimensionless().is_err());
        let b = Beam {
            length_m: -1.0,
            ..Default::default()
        };
        assert!(b.dimensionless().is_err());
        // A long thin upright strip buckles under its own weight.
        let mut b = Beam {
            length_m: 0.3,
            ..Default::default()
        };
        let e = b.dimensionless().unwrap_err();
        assert!(e.to_string().contains("buckles"), "{e}");
        b.orientation = Orientation::Hanging;
        assert!(b.dimensionless().is_ok());
    }
}
