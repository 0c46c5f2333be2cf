//! Frequency-response tables: one row per branch point, in the columns every other stage
//! of beamscope reads (`f_hz, omega, w_d_peak, u_d_peak, rot_peak_deg, stable,
//! max_floquet_modulus, bifurcation`), with a plain CSV writer and reader so this crate
//! needs no file-format dependency.

use crate::continuation::Branch;
use crate::params::BeamGroups;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrfRow {
    pub f_hz: f64,
    pub omega: f64,
    pub w_d_peak: f64,
    pub u_d_peak: f64,
    pub rot_peak_deg: f64,
    pub stable: bool,
    pub max_floquet_modulus: f64,
    pub bifurcation: String,
}

pub const FRF_HEADER: &str =
    "f_hz,omega,w_d_peak,u_d_peak,rot_peak_deg,stable,max_floquet_modulus,bifurcation";

pub fn rows(branch: &Branch, groups: &BeamGroups) -> Vec<FrfRow> {
    branch
        .points
        .iter()
        .map(|p| FrfRow {
            f_hz: groups.hz_from_omega(p.excitation.omega),
            omega: p.excitation.omega,
            w_d_peak: p.peaks.w_d,
            u_d_peak: p.peaks.u_d,
            rot_peak_deg: p.peaks.rotation_deg,
            stable: p.stable,
            max_floquet_modulus: p.max_floquet_modulus,
            bifurcation: p
                .bifurcation
                .map(|b| b.name().to_string())
                .unwrap_or_default(),
        })
        .collect()
}

pub fn to_csv(rows: &[FrfRow]) -> String {
    let mut s = String::from(FRF_HEADER);
    s.push('\n');
    for r in rows {
        s.push_str(&format!(
            "{:.10},{:.12},{:.12e},{:.12e},{:.10},{},{:.12},{}\n",
            r.f_hz,
            r.omega,
            r.w_d_peak,
            r.u_d_peak,
            r.rot_peak_deg,
            r.stable,
            r.max_floquet_modulus,
            r.bifurcation
        ));
    }
    s
}

/// Parses what [`to_csv`] writes. Errors name the line.
pub fn from_csv(text: &str) -> Result<Vec<FrfRow>, String> {
    let mut lines = text.lines();
    let header = lines.next().ok_or("empty file")?;
    if header.trim() != FRF_HEADER {
        return Err(format!("unexpected header {header:?}"));
    }
    let mut out = Vec::new();
    for (i, line) in lines.enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != 8 {
            return Err(format!(
                "line {}: expected 8 fields, found {}",
                i + 2,
                f.len()
            ));
        }
        let num = |k: usize| -> Result<f64, String> {
            f[k].trim()
                .parse::<f64>()
                .map_err(|e| format!("line {}: field {}: {e}", i + 2, k + 1))
        };
        out.push(FrfRow {
            f_hz: num(0)?,
            omega: num(1)?,
            w_d_peak: num(2)?,
            u_d_peak: num(3)?,
            rot_peak_deg: num(4)?,
            stable: f[5].trim() == "true",
            max_floquet_modulus: num(6)?,
            bifurcation: f[7].trim().to_string(),
        });
    }
    Ok(out)
}

/// One period of an orbit's tip histories, `t_n,tip_w_d,tip_u_d,tip_rot_deg,base_d`, with
/// t_n = t/T_period in [0, 1) and the base displacement z0·sin(2π t_n) of the same phase.
pub fn orbit_tip_csv<M: crate::system::BeamModel>(
    model: &M,
    orbit: &crate::orbit::PeriodicOrbit,
) -> String {
    let tips = crate::orbit::tip_history(model, &orbit.samples);
    let mut tip = String::from("t_n,tip_w_d,tip_u_d,tip_rot_deg,base_d\n");
    let ns = orbit.samples.len();
    let z0 = orbit.excitation.a_z / orbit.excitation.omega.powi(2);
    for (i, t) in tips.iter().enumerate() {
        let tn = i as f64 / ns as f64;
        tip.push_str(&format!(
            "{tn:.6},{:.10e},{:.10e},{:.8},{:.10e}\n",
            t.w_d,
            t.u_d,
            t.rotation_rad.to_degrees(),
            z0 * (2.0 * std::f64::consts::PI * tn).sin()
        ));
    }
    tip
}

/// Shapes at 51 arc-length stations for `phases` equally spaced instants of one period,
/// `t_n,k,s_d,w_d,u_d`.
pub fn orbit_shapes_csv<M: crate::system::BeamModel>(
    model: &M,
    orbit: &crate::orbit::PeriodicOrbit,
    phases: usize,
) -> String {
    let n = model.n_modes();
    let ns = orbit.samples.len();
    let mut shapes = String::from("t_n,k,s_d,w_d,u_d\n");
    let every = (ns / phases.max(1)).max(1);
    for i in (0..ns).step_by(every) {
        let tn = i as f64 / ns as f64;
        for (k, [w, u]) in model.shape(&orbit.samples[i][..n], 51).iter().enumerate() {
            shapes.push_str(&format!(
                "{tn:.6},{k},{:.4},{w:.10e},{u:.10e}\n",
                k as f64 / 50.0
            ));
        }
    }
    shapes
}
