//! `beamscope solve`: a frequency response of the exact or third-order model by
//! continuation, written as `branch.csv` plus `solve.json` (every parameter, every solver
//! setting, the folds and the command that regenerates it). On request, one period of the
//! tip histories and of the shape at 51 stations for chosen frequencies.

use crate::cli::progress::ContinuationProgress;
use crate::io::write_atomic;
use anyhow::{bail, Context};
use beamscope_model::continuation::{
    continue_branch, Bifurcation, Branch, ContinuationSettings, OrbitMethod,
};
use beamscope_model::frf;
use beamscope_model::harmonic::HarmonicSettings;
use beamscope_model::orbit::{periodic_orbit, Parameter, PeriodicOrbit};
use beamscope_model::quadrature::QuadratureOrder;
use beamscope_model::{
    with_model, AnyModel, Beam, BeamGroups, BeamModel, Excitation, ModelKind, Orientation,
};
use clap::{Args, ValueEnum};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum ModelChoice {
    /// The geometrically exact model (centreline rotation, inextensible).
    Exact,
    /// The classic third-order model (the reference paper's Eq. 15).
    ThirdOrder,
}

impl From<ModelChoice> for ModelKind {
    fn from(m: ModelChoice) -> Self {
        match m {
            ModelChoice::Exact => ModelKind::Exact,
            ModelChoice::ThirdOrder => ModelKind::ThirdOrder,
        }
    }
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum OrbitChoice {
    /// Fourier series in the forcing phase (fast; truncated at --harmonics).
    HarmonicBalance,
    /// Newton on the time integrator's period map (exact to --rtol; about 15× slower).
    Shooting,
}

#[derive(Args, Debug, Clone)]
pub struct SolveArgs {
    /// Base excitation as RMS acceleration in g (converted with the beam's own T and L).
    #[arg(long, conflicts_with = "az")]
    pub base_rms_g: Option<f64>,
    /// Base excitation as the dimensionless a_z.
    #[arg(long)]
    pub az: Option<f64>,
    /// Kelvin–Voigt damping η_d.
    #[arg(long, default_value_t = 0.0037)]
    pub eta_d: f64,
    /// Air drag: the strip's drag coefficient C_d (a flat strip moving broadside, about
    /// 1.2–2). With the beam's length, thickness and density (the reference beam's where
    /// not given) and --air-density-kg-m3 it sets the drag group ρ_air C_d L/(2ρh).
    /// Default: none (in vacuo).
    #[arg(long, conflicts_with = "drag_group")]
    pub drag_cd: Option<f64>,
    /// Air density for --drag-cd, kg/m³ (dry air at 20 °C and 1 atm: 1.204).
    #[arg(long, default_value_t = beamscope_model::params::AIR_DENSITY_KG_M3)]
    pub air_density_kg_m3: f64,
    /// Air drag as the dimensionless group D itself, for dimensionless studies.
    #[arg(long)]
    pub drag_group: Option<f64>,
    /// Override the beam's γ = mgL³/EI.
    #[arg(long)]
    pub gamma: Option<f64>,
    /// Override the beam's χ = J/(mL²).
    #[arg(long)]
    pub chi: Option<f64>,
    /// Beam from properties instead of the paper's groups: length in mm.
    #[arg(long)]
    pub length_mm: Option<f64>,
    /// Beam thickness in mm (with the other properties at the reference beam's values).
    #[arg(long)]
    pub thickness_mm: Option<f64>,
    /// Young's modulus in GPa.
    #[arg(long)]
    pub modulus_gpa: Option<f64>,
    /// Density in kg/m³.
    #[arg(long)]
    pub density_kg_m3: Option<f64>,
    /// The clamp is at the top (gravity stiffens the beam).
    #[arg(long)]
    pub hanging: bool,
    /// Lowest excitation frequency, Hz.
    #[arg(long, default_value_t = 8.0, conflicts_with = "omega_min")]
    pub f_min: f64,
    /// Highest excitation frequency, Hz.
    #[arg(long, default_value_t = 11.0, conflicts_with = "omega_max")]
    pub f_max: f64,
    /// Lowest excitation frequency as the dimensionless Ω = ωT.
    #[arg(long)]
    pub omega_min: Option<f64>,
    /// Highest excitation frequency as the dimensionless Ω = ωT.
    #[arg(long)]
    pub omega_max: Option<f64>,
    /// The model solved.
    #[arg(short, long, value_enum, default_value_t = ModelChoice::Exact)]
    pub model: ModelChoice,
    /// Galerkin modes N.
    #[arg(long, default_value_t = 6)]
    pub modes: usize,
    /// Quadrature panels (8 Gauss points each); default grows with the number of modes.
    #[arg(long)]
    pub quad_panels: Option<usize>,
    /// Relative (and absolute) integration tolerance.
    #[arg(long, default_value_t = 1e-7)]
    pub rtol: f64,
    /// How each periodic orbit is computed.
    #[arg(long, value_enum, default_value_t = OrbitChoice::HarmonicBalance)]
    pub orbits: OrbitChoice,
    /// Harmonics kept by harmonic balance (20 matches shooting to 2e-6 in peak w_d on
    /// the reference curves).
    #[arg(long, default_value_t = 20)]
    pub harmonics: usize,
    /// Largest turn of the branch tangent per continuation step, degrees.
    #[arg(long, default_value_t = 8.0)]
    pub max_angle_deg: f64,
    /// Write one period of tip histories and shapes at these frequencies (Hz), on every
    /// branch that passes through them.
    #[arg(long, value_delimiter = ',')]
    pub orbits_at_hz: Vec<f64>,
    /// Also write the orbit at the peak of the response.
    #[arg(long)]
    pub orbit_at_peak: bool,
    /// Folder for branch.csv, solve.json and any orbit files.
    #[arg(short, long, default_value = "out/solve")]
    pub out: PathBuf,
}

#[derive(Serialize)]
struct SolveRecord<'a> {
    regenerate: String,
    model: ModelKind,
    modes: usize,
    quadrature: QuadratureOrder,
    beam: BeamGroups,
    beam_properties: Option<Beam>,
    a_z: f64,
    base_rms_g: f64,
    eta_d: f64,
    /// The drag group D (0 in vacuo) and, where it came from C_d, the values that set it.
    drag_group: f64,
    drag_cd: Option<f64>,
    air_density_kg_m3: Option<f64>,
    omega_range: [f64; 2],
    f_range_hz: [f64; 2],
    continuation: &'a ContinuationSettings,
    points: usize,
    rejected_steps: usize,
    rhs_evaluations: usize,
    elapsed_s: f64,
    folds_and_bifurcations: Vec<BifurcationRecord>,
    peak: Option<PeakRecord>,
    orbit_files: Vec<String>,
    error: Option<String>,
}

#[derive(Serialize)]
struct BifurcationRecord {
    kind: &'static str,
    omega: f64,
    f_hz: f64,
    w_d_peak: f64,
}

#[derive(Serialize)]
struct PeakRecord {
    f_hz: f64,
    w_d: f64,
    u_d: f64,
    rot_deg: f64,
}

fn quoted_command_line() -> String {
    let mut s = String::from("beamscope");
    for a in std::env::args().skip(1) {
        if a.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./=,:".contains(c))
        {
            let _ = write!(s, " {a}");
        } else {
            let _ = write!(s, " '{}'", a.replace('\'', "'\\''"));
        }
    }
    s
}

fn beam_groups(a: &SolveArgs) -> anyhow::Result<(BeamGroups, Option<Beam>)> {
    let dimensional = a.length_mm.is_some()
        || a.thickness_mm.is_some()
        || a.modulus_gpa.is_some()
        || a.density_kg_m3.is_some()
        || a.hanging;
    let (mut g, beam) = if dimensional {
        let d = Beam::default();
        let beam = Beam {
            length_m: a.length_mm.map(|v| v * 1e-3).unwrap_or(d.length_m),
            thickness_m: a.thickness_mm.map(|v| v * 1e-3).unwrap_or(d.thickness_m),
            youngs_modulus_pa: a
                .modulus_gpa
                .map(|v| v * 1e9)
                .unwrap_or(d.youngs_modulus_pa),
            density_kg_m3: a.density_kg_m3.unwrap_or(d.density_kg_m3),
            orientation: if a.hanging {
                Orientation::Hanging
            } else {
                Orientation::Upright
            },
            ..d
        };
        (beam.dimensionless()?, Some(beam))
    } else {
        (BeamGroups::reference(), None)
    };
    if a.gamma.is_some() || a.chi.is_some() {
        g = BeamGroups::new(
            a.gamma.unwrap_or(g.gamma),
            a.chi.unwrap_or(g.chi),
            g.orientation,
            g.time_scale_s,
            g.length_m,
        )?;
    }
    Ok((g, beam))
}

/// The drag group from --drag-group, or from --drag-cd with the air density and the beam
/// (the reference beam's properties where only dimensionless groups were given).
fn drag_group(a: &SolveArgs, beam: Option<Beam>) -> f64 {
    match (a.drag_group, a.drag_cd) {
        (Some(d), _) => d,
        (None, Some(cd)) => beam.unwrap_or_default().drag_group(a.air_density_kg_m3, cd),
        (None, None) => 0.0,
    }
}

fn bifurcations(b: &Branch, g: &BeamGroups) -> Vec<BifurcationRecord> {
    b.bifurcations
        .iter()
        .map(|x: &Bifurcation| BifurcationRecord {
            kind: x.kind.name(),
            omega: x.parameter_value,
            f_hz: g.hz_from_omega(x.parameter_value),
            w_d_peak: x.w_d_peak,
        })
        .collect()
}

/// One period of an orbit: tip histories at every sample, shapes at 32 phases.
fn write_orbit<M: BeamModel>(model: &M, orbit: &PeriodicOrbit, path: &Path) -> anyhow::Result<()> {
    use beamscope_model::frf::{orbit_shapes_csv, orbit_tip_csv};
    write_atomic(
        &path.with_extension("tip.csv"),
        orbit_tip_csv(model, orbit).as_bytes(),
    )?;
    write_atomic(
        &path.with_extension("shapes.csv"),
        orbit_shapes_csv(model, orbit, 32).as_bytes(),
    )?;
    Ok(())
}

/// Orbits at Ω on every segment of the branch that crosses it.
fn orbits_crossing<M: BeamModel>(model: &M, branch: &Branch, omega: f64) -> Vec<PeriodicOrbit> {
    beamscope_model::continuation::orbits_crossing(
        model,
        branch,
        omega,
        Parameter::Omega,
        &Default::default(),
    )
}

pub fn run(a: SolveArgs) -> anyhow::Result<ExitCode> {
    let (groups, beam) = beam_groups(&a)?;
    let a_z = match (a.az, a.base_rms_g) {
        (Some(v), _) => v,
        (None, Some(g)) => groups.a_z_from_rms_g(g),
        (None, None) => bail!("give the excitation level with --base-rms-g or --az"),
    };
    let given = [
        ("--az", Some(a_z)),
        ("--eta-d", Some(a.eta_d)),
        ("--drag-cd", a.drag_cd),
        ("--drag-group", a.drag_group),
        (
            "--air-density-kg-m3",
            a.drag_cd.map(|_| a.air_density_kg_m3),
        ),
    ];
    for (name, v) in given.iter().filter_map(|&(n, v)| Some((n, v?))) {
        if !(v.is_finite() && v >= 0.0) {
            bail!("{name} must be a finite non-negative number, got {v}");
        }
    }
    let drag = drag_group(&a, beam);
    if a.modes == 0 || a.modes > beamscope_model::orbit::MAX_MODES {
        bail!(
            "--modes must be between 1 and {}, got {}",
            beamscope_model::orbit::MAX_MODES,
            a.modes
        );
    }
    let (w0, w1) = match (a.omega_min, a.omega_max) {
        (Some(x), Some(y)) => (x, y),
        (None, None) => (groups.omega_from_hz(a.f_min), groups.omega_from_hz(a.f_max)),
        _ => bail!("give both --omega-min and --omega-max, or neither"),
    };
    if !(w0.is_finite() && w1.is_finite() && w0 > 0.0 && w1 > w0) {
        bail!("empty or invalid frequency range: Omega from {w0} to {w1}");
    }
    let order = QuadratureOrder {
        panels: a
            .quad_panels
            .unwrap_or(QuadratureOrder::for_modes(a.modes).panels),
        points_per_panel: 8,
    };
    let kind: ModelKind = a.model.into();
    let model = AnyModel::new(kind, groups, a.modes, order);
    let mut settings = ContinuationSettings::frequency_sweep(w0, w1);
    settings.max_angle_deg = a.max_angle_deg;
    settings.shooting.tolerances.rtol = a.rtol;
    settings.shooting.tolerances.atol = a.rtol;
    if let OrbitChoice::HarmonicBalance = a.orbits {
        if !(1..=200).contains(&a.harmonics) {
            bail!("--harmonics must be between 1 and 200, got {}", a.harmonics);
        }
        settings.method =
            OrbitMethod::HarmonicBalance(HarmonicSettings::with_harmonics(a.harmonics));
    }
    let exc = Excitation {
        a_z,
        eta_d: a.eta_d,
        omega: w0,
        drag,
    };
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;

    let started = Instant::now();
    let mut progress = ContinuationProgress::new(&format!("{kind} N={} a_z={a_z:.4}", a.modes));
    let result = with_model!(&model, m => continue_branch(m, &exc, &settings, None, &mut progress));
    progress.finish();
    let elapsed_s = started.elapsed().as_secs_f64();
    let (branch, error) = match result {
        Ok(b) => (b, None),
        Err(e) => (e.branch, Some(e.error.to_string())),
    };
    let rows = frf::rows(&branch, &groups);
    let frf_path = a.out.join("branch.csv");
    write_atomic(&frf_path, frf::to_csv(&rows).as_bytes())
        .with_context(|| format!("writing {}", frf_path.display()))?;

    let peak_point = branch
        .points
        .iter()
        .max_by(|x, y| x.peaks.w_d.total_cmp(&y.peaks.w_d));
    let mut orbit_files = Vec::new();
    let mut requests: Vec<(String, f64)> = a
        .orbits_at_hz
        .iter()
        .map(|&f| (format!("orbit_{f:.4}hz"), groups.omega_from_hz(f)))
        .collect();
    if a.orbit_at_peak {
        if let Some(p) = peak_point {
            requests.push(("orbit_peak".into(), p.excitation.omega));
        }
    }
    for (stem, omega) in requests {
        let orbits = if stem == "orbit_peak" {
            let p = peak_point.expect("peak exists");
            with_model!(&model, m => periodic_orbit(m, &p.excitation, &p.x0, &Default::default()))
                .map(|o| vec![o])
                .unwrap_or_default()
        } else {
            with_model!(&model, m => orbits_crossing(m, &branch, omega))
        };
        for (k, o) in orbits.iter().enumerate() {
            let path = a.out.join(format!("{stem}_{k}"));
            with_model!(&model, m => write_orbit(m, o, &path))?;
            orbit_files.push(format!("{stem}_{k}.tip.csv"));
            orbit_files.push(format!("{stem}_{k}.shapes.csv"));
        }
    }

    let record = SolveRecord {
        regenerate: quoted_command_line(),
        model: kind,
        modes: a.modes,
        quadrature: order,
        beam: groups,
        beam_properties: beam,
        a_z,
        base_rms_g: groups.rms_g_from_a_z(a_z),
        eta_d: a.eta_d,
        drag_group: drag,
        drag_cd: a.drag_cd,
        air_density_kg_m3: a.drag_cd.map(|_| a.air_density_kg_m3),
        omega_range: [w0, w1],
        f_range_hz: [groups.hz_from_omega(w0), groups.hz_from_omega(w1)],
        continuation: &settings,
        points: branch.points.len(),
        rejected_steps: branch.rejected_steps,
        rhs_evaluations: branch.rhs_evaluations,
        elapsed_s,
        folds_and_bifurcations: bifurcations(&branch, &groups),
        peak: peak_point.map(|p| PeakRecord {
            f_hz: groups.hz_from_omega(p.excitation.omega),
            w_d: p.peaks.w_d,
            u_d: p.peaks.u_d,
            rot_deg: p.peaks.rotation_deg,
        }),
        orbit_files,
        error: error.clone(),
    };
    let json_path = a.out.join("solve.json");
    write_atomic(
        &json_path,
        serde_json::to_string_pretty(&record)?.as_bytes(),
    )
    .with_context(|| format!("writing {}", json_path.display()))?;
    eprintln!(
        "beamscope solve: {} points ({} folds/bifurcations) in {elapsed_s:.2} s -> {}",
        branch.points.len(),
        branch.bifurcations.len(),
        frf_path.display()
    );
    if let Some(e) = error {
        eprintln!(
            "beamscope solve: error: {e}; the {} points before it are in {}",
            branch.points.len(),
            frf_path.display()
        );
        return Ok(ExitCode::FAILURE);
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        solve: SolveArgs,
    }

    fn args(extra: &[&str], out: &Path) -> SolveArgs {
        let mut v = vec!["beamscope", "--out", out.to_str().unwrap()];
        v.extend_from_slice(extra);
        Cli::try_parse_from(v).unwrap().solve
    }

    #[test]
    fn the_default_solve_finds_the_bundled_shooting_folds_by_harmonic_balance() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("solve");
        let code = run(args(&["--az", "0.3027"], &out)).unwrap();
        assert_eq!(code, ExitCode::SUCCESS);
        let read = |p: &Path| -> serde_json::Value {
            serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
        };
        let ours = read(&out.join("solve.json"));
        let bundled = read(
            &Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("model/frf/fig7-exact-n6-az0.3027/solve.json"),
        );
        assert_eq!(ours["continuation"]["method"]["kind"], "harmonic_balance");
        assert_eq!(bundled["continuation"]["method"]["kind"], "shooting");
        let folds = |v: &serde_json::Value| -> Vec<f64> {
            v["folds_and_bifurcations"]
                .as_array()
                .unwrap()
                .iter()
                .map(|b| b["f_hz"].as_f64().unwrap())
                .collect()
        };
        let (a, b) = (folds(&ours), folds(&bundled));
        assert_eq!(a.len(), 2, "{a:?}");
        for (x, y) in a.iter().zip(&b) {
            assert!(((x - y) / y).abs() < 1e-5, "{x} vs {y}");
        }
    }

    #[test]
    fn a_drag_coefficient_sets_the_drag_group_from_the_beam_and_lowers_the_peak() {
        let dir = tempfile::tempdir().unwrap();
        let peak = |extra: &[&str], name: &str| -> serde_json::Value {
            let out = dir.path().join(name);
            let mut v = vec!["--az", "0.1211", "--modes", "3"];
            v.extend_from_slice(extra);
            assert_eq!(run(args(&v, &out)).unwrap(), ExitCode::SUCCESS);
            serde_json::from_str(&std::fs::read_to_string(out.join("solve.json")).unwrap()).unwrap()
        };
        let vacuum = peak(&["--f-min", "8.5", "--f-max", "10"], "vacuum");
        // a 60 mm strip (resonance near 17 Hz): D = ρ_air C_d L / (2 ρ h) from its own length
        let air = peak(
            &[
                "--drag-cd",
                "1.5",
                "--length-mm",
                "60",
                "--f-min",
                "15",
                "--f-max",
                "19",
            ],
            "air",
        );
        let expected = 1.204 * 1.5 * 0.060 / (2.0 * 7850.0 * 0.0762e-3);
        let d = air["drag_group"].as_f64().unwrap();
        assert!((d - expected).abs() < 1e-12, "{d} vs {expected}");
        assert_eq!(vacuum["drag_group"].as_f64(), Some(0.0));
        assert_eq!(air["air_density_kg_m3"].as_f64(), Some(1.204));
        // the same strip in vacuo, to compare like with like
        let same_in_vacuo = peak(
            &["--length-mm", "60", "--f-min", "15", "--f-max", "19"],
            "vacuum60",
        );
        let w = |v: &serde_json::Value| v["peak"]["w_d"].as_f64().unwrap();
        assert!(
            w(&air) < 0.95 * w(&same_in_vacuo),
            "{} vs {}",
            w(&air),
            w(&same_in_vacuo)
        );
        assert!(
            w(&vacuum) > 0.5,
            "the reference curve bends far: {}",
            w(&vacuum)
        );
        let out = dir.path().join("refused");
        let e = run(args(&["--az", "0.1", "--drag-cd=-1"], &out)).unwrap_err();
        assert!(e.to_string().contains("--drag-cd"), "{e}");
    }

    #[test]
    fn a_harmonic_count_of_zero_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("refused");
        let e = run(args(&["--az", "0.1", "--harmonics", "0"], &out)).unwrap_err();
        assert!(e.to_string().contains("--harmonics"), "{e}");
    }
}
