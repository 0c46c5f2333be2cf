//! The experiment manifest (TOML): the beam, the camera, and the excitation levels with
//! their runs (one footage file per excitation frequency).
//!
//! ```toml
//! [beam]                 # the reference beam when omitted
//! length_mm = 81.5
//! thickness_mm = 0.0762
//! width_mm = 10.0
//! youngs_modulus_gpa = 201.0
//! density_kg_m3 = 7850.0
//! orientation = "upright"
//! natural_frequency_hz = 9.12  # optional: f₁ as measured; sets the model's E to give it
//!
//! [camera]
//! fps = 1600.0           # recording rate; overrides the footage's header
//! mm_per_px = 0.14       # optional: otherwise inferred from the beam length
//!
//! [[levels]]
//! name = "0.2g"
//! base_rms_g = 0.2
//! runs = [
//!   { footage = "runs/0.2g_9.20Hz.mraw", f_hz = 9.20, sweep = "up", order = 7 },
//! ]
//!
//! [ring_down]            # optional: the beam left to vibrate freely, for f₁ and ζ₁
//! footage = "runs/ring_down.mraw"
//!
//! [environment]          # optional: where the beam was shaken
//! air_density_kg_m3 = 1.204  # in air (or `vacuum = true`); unstated: air at 1.204 may be
//! drag_cd = 1.5          # assumed where the levels call for drag; optional: a known C_d
//!
//! [camera.hints]         # optional, for where detection is unsure (also per level, and
//! root_px = [512, 940]   # per run as `hints = { ... }`); see `beamscope extract --help`
//! axis = "up"
//! ```
//!
//! Paths are relative to the manifest. [`Manifest::load`] reports every problem at once,
//! each with its line and field; problems that concern one run (a missing footage file, a
//! duplicate frequency) or one level (fewer than three runs) are kept with the manifest as
//! [`RunProblem`]s, so the other runs can still be processed.

use crate::extract::hints::Hints;
use beamscope_model::params::AIR_DENSITY_KG_M3;
use beamscope_model::{Beam, BeamGroups, Orientation};
use serde::{Deserialize, Serialize};
use std::ops::Range;
use std::path::{Path, PathBuf};
use toml::Spanned;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawManifest {
    #[serde(default)]
    beam: Option<Spanned<RawBeam>>,
    #[serde(default)]
    camera: RawCamera,
    #[serde(default)]
    levels: Vec<Spanned<RawLevel>>,
    #[serde(default)]
    ring_down: Option<Spanned<RawRingDown>>,
    #[serde(default)]
    environment: Option<Spanned<RawEnvironment>>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEnvironment {
    #[serde(default)]
    vacuum: Option<Spanned<bool>>,
    #[serde(default)]
    air_density_kg_m3: Option<Spanned<f64>>,
    #[serde(default)]
    drag_cd: Option<Spanned<f64>>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRingDown {
    footage: Spanned<String>,
    #[serde(default)]
    hints: Hints,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawBeam {
    length_mm: Spanned<f64>,
    thickness_mm: Spanned<f64>,
    width_mm: Spanned<f64>,
    youngs_modulus_gpa: Spanned<f64>,
    density_kg_m3: Spanned<f64>,
    #[serde(default)]
    orientation: Option<Spanned<String>>,
    /// The first natural frequency measured on the beam (a vibrometer, a ring-down), Hz.
    #[serde(default)]
    natural_frequency_hz: Option<Spanned<f64>>,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCamera {
    fps: Option<Spanned<f64>>,
    mm_per_px: Option<Spanned<f64>>,
    #[serde(default)]
    hints: Hints,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLevel {
    name: Spanned<String>,
    base_rms_g: Spanned<f64>,
    #[serde(default)]
    hints: Hints,
    #[serde(default)]
    runs: Vec<Spanned<RawRun>>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRun {
    #[serde(default)]
    id: Option<Spanned<String>>,
    footage: Spanned<String>,
    f_hz: Spanned<f64>,
    #[serde(default)]
    sweep: Option<Spanned<String>>,
    #[serde(default)]
    order: Option<usize>,
    #[serde(default)]
    hints: Hints,
}

/// Sweep direction of a run: which branch it reaches inside an overhang.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SweepDirection {
    Up,
    Down,
}

#[derive(Debug, Clone, Serialize)]
pub struct Run {
    /// `<level>/<name>`: unique within the manifest.
    pub id: String,
    /// The run's name within its level, and its files' (`runs/<level>/<name>.*`): the
    /// manifest's `id` where it gives one, else the footage's stem, or where two runs of a
    /// level share a stem (camera software names recordings `C001H001S0001` in every
    /// session's folder) the footage's path from the manifest's folder without its
    /// extension, `day1/C001H001S0001`.
    pub name: String,
    pub footage: PathBuf,
    pub f_hz: f64,
    pub sweep: Option<SweepDirection>,
    pub order: Option<usize>,
    /// Detection hints for this run: its own over its level's over the camera's.
    pub hints: Hints,
    /// Line of the run in the manifest.
    pub line: usize,
}

/// A recording of the beam vibrating freely (released, or the shaker stopped), from which
/// its first natural frequency and damping are measured (`[ring_down]`).
#[derive(Debug, Clone, Serialize)]
pub struct RingDownRun {
    pub footage: PathBuf,
    /// Its files' name (`ring_down/<name>.*`): the footage's stem.
    pub name: String,
    /// Detection hints: its own over the camera's.
    pub hints: Hints,
    pub line: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct Level {
    pub name: String,
    pub base_rms_g: f64,
    pub runs: Vec<Run>,
    pub line: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct Camera {
    pub fps: Option<f64>,
    pub mm_per_px: Option<f64>,
    /// Detection hints for every run (a level's or a run's own win, field by field).
    pub hints: Hints,
}

/// A problem that stops one run or one level, not the whole manifest.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct RunProblem {
    /// The run's id, or the level's name for a level problem.
    pub subject: String,
    pub line: usize,
    pub field: String,
    pub message: String,
}

impl std::fmt::Display for RunProblem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "line {}: {}: {}: {}",
            self.line, self.subject, self.field, self.message
        )
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct Manifest {
    pub path: PathBuf,
    pub beam: Beam,
    /// True where the manifest gave no beam and the reference beam is assumed.
    pub beam_is_default: bool,
    /// The beam's first natural frequency as measured, Hz (`[beam] natural_frequency_hz`):
    /// the model's Young's modulus is set to give it ([`Manifest::model_beam`]).
    pub natural_frequency_hz: Option<f64>,
    pub camera: Camera,
    pub levels: Vec<Level>,
    /// The ring-down recording, where there is one.
    pub ring_down: Option<RingDownRun>,
    /// Where the beam was shaken (`[environment]`).
    pub environment: Environment,
    /// Runs and levels that cannot be processed, with why.
    pub problems: Vec<RunProblem>,
}

/// The medium around the beam, which decides whether air drag may be fitted.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "medium")]
pub enum Environment {
    /// Not stated: air at [`AIR_DENSITY_KG_M3`] may be assumed where the levels call for
    /// drag.
    Unstated,
    /// In a vacuum chamber: no drag, ever.
    Vacuum,
    /// In air of this density, with a known drag coefficient where the lab has one.
    Air {
        density_kg_m3: f64,
        drag_cd: Option<f64>,
    },
}

impl Environment {
    /// The air density drag is computed with, None in vacuo.
    pub fn air_density_kg_m3(&self) -> Option<f64> {
        match *self {
            Environment::Unstated => Some(AIR_DENSITY_KG_M3),
            Environment::Vacuum => None,
            Environment::Air { density_kg_m3, .. } => Some(density_kg_m3),
        }
    }

    /// The known drag coefficient, where the manifest gives one.
    pub fn drag_cd(&self) -> Option<f64> {
        match *self {
            Environment::Air { drag_cd, .. } => drag_cd,
            _ => None,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ManifestError {
    #[error("{path}: {}", crate::io::plain(error))]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    /// Every problem found, one per line of the message.
    #[error("{path}: {} problem(s):\n{}", .problems.len(), .problems.join("\n"))]
    Invalid {
        path: PathBuf,
        problems: Vec<String>,
    },
}

/// The subject of the ring-down's problems, and its folder in the results.
pub const RING_DOWN: &str = "ring_down";

/// Modes of the exact model's linearisation the measured f₁ is matched with.
const F1_MODES: usize = 6;

fn model_beam(beam: &Beam, f1_hz: Option<f64>) -> Result<Beam, beamscope_model::ModelError> {
    match f1_hz {
        Some(f) => beamscope_model::linear::beam_with_first_frequency(beam, f, F1_MODES),
        None => Ok(*beam),
    }
}

pub(super) fn line_of(text: &str, span: Range<usize>) -> usize {
    text[..span.start.min(text.len())]
        .bytes()
        .filter(|&b| b == b'\n')
        .count()
        + 1
}

/// What [`Manifest::parse`] gathers while it reads: problems that stop the manifest
/// (`fatal`) and problems that stop one run or level, each with its line.
struct Checker<'a> {
    text: &'a str,
    base_dir: &'a Path,
    fatal: Vec<String>,
    problems: Vec<RunProblem>,
}

impl Checker<'_> {
    fn at(&self, s: &Range<usize>) -> usize {
        line_of(self.text, s.clone())
    }

    /// A value that must lie in a plausible range (`footage::plausible`).
    fn within(&mut self, field: &str, unit: &str, v: &Spanned<f64>, range: (f64, f64)) -> f64 {
        let x = *v.get_ref();
        if let Err(e) = crate::footage::plausible::check(field, unit, x, range) {
            let line = self.at(&v.span());
            self.fatal.push(format!("line {line}: {e}"));
        }
        x
    }

    fn positive(&mut self, field: &str, v: &Spanned<f64>) -> f64 {
        let x = *v.get_ref();
        if !(x.is_finite() && x > 0.0) {
            let line = self.at(&v.span());
            self.fatal.push(format!(
                "line {line}: {field} = {x}: must be a positive number"
            ));
        }
        x
    }

    /// The `[beam]` section, or the reference beam where there is none, and its measured
    /// first natural frequency where given.
    fn beam(&mut self, raw: Option<&Spanned<RawBeam>>) -> (Beam, bool, Option<f64>) {
        let Some(b) = raw else {
            return (Beam::default(), true, None);
        };
        let line = self.at(&b.span());
        let b = b.get_ref();
        let orientation = match b.orientation.as_ref().map(|o| o.get_ref().as_str()) {
            None | Some("upright") => Orientation::Upright,
            Some("hanging") => Orientation::Hanging,
            Some(other) => {
                let at = self.at(&b.orientation.as_ref().unwrap().span());
                self.fatal.push(format!(
                    "line {at}: beam.orientation = {other:?}: must be \"upright\" or \"hanging\""
                ));
                Orientation::Upright
            }
        };
        let beam = Beam {
            length_m: self.positive("beam.length_mm", &b.length_mm) * 1e-3,
            thickness_m: self.positive("beam.thickness_mm", &b.thickness_mm) * 1e-3,
            width_m: self.positive("beam.width_mm", &b.width_mm) * 1e-3,
            youngs_modulus_pa: self.positive("beam.youngs_modulus_gpa", &b.youngs_modulus_gpa)
                * 1e9,
            density_kg_m3: self.positive("beam.density_kg_m3", &b.density_kg_m3),
            orientation,
        };
        let f1 = b.natural_frequency_hz.as_ref().map(|v| {
            self.within(
                "beam.natural_frequency_hz",
                "Hz",
                v,
                crate::footage::plausible::RATE_HZ,
            )
        });
        if self.fatal.is_empty() {
            if let Err(e) = beam.dimensionless() {
                self.fatal.push(format!("line {line}: beam: {e}"));
            } else if let Some(Err(e)) = f1.map(|f| model_beam(&beam, Some(f))) {
                let at = self.at(&b.natural_frequency_hz.as_ref().unwrap().span());
                self.fatal
                    .push(format!("line {at}: beam.natural_frequency_hz: {e}"));
            }
        }
        (beam, false, f1)
    }

    /// The `[environment]` section: vacuum, or air of a plausible density (0.5–1.5 kg/m³
    /// spans the labs from 3000 m up to cold air at sea level), with an optional C_d.
    fn environment(&mut self, raw: Option<&Spanned<RawEnvironment>>) -> Environment {
        let Some(e) = raw else {
            return Environment::Unstated;
        };
        let line = self.at(&e.span());
        let e = e.get_ref();
        let vacuum = e.vacuum.as_ref().is_some_and(|v| *v.get_ref());
        let density = e
            .air_density_kg_m3
            .as_ref()
            .map(|v| self.within("environment.air_density_kg_m3", "kg/m³", v, (0.5, 1.5)));
        let drag_cd = e
            .drag_cd
            .as_ref()
            .map(|v| self.within("environment.drag_cd", "", v, (0.05, 10.0)));
        if vacuum && (density.is_some() || drag_cd.is_some()) {
            self.fatal.push(format!(
                "line {line}: [environment]: vacuum = true contradicts an air density or drag_cd"
            ));
        }
        if vacuum {
            Environment::Vacuum
        } else {
            Environment::Air {
                density_kg_m3: density.unwrap_or(AIR_DENSITY_KG_M3),
                drag_cd,
            }
        }
    }

    /// One `[[levels]]` entry and its runs; `names` holds the levels seen so far.
    fn level(
        &mut self,
        lv: &Spanned<RawLevel>,
        names: &mut std::collections::HashMap<String, usize>,
        camera_hints: &Hints,
    ) -> Level {
        let line = self.at(&lv.span());
        let lv = lv.get_ref();
        let name = lv.name.get_ref().trim().to_string();
        if let Err(why) = safe_component(&name) {
            let at = self.at(&lv.name.span());
            self.fatal.push(format!(
                "line {at}: levels.name = {name:?}: {why} (it names the level's folder)"
            ));
        }
        if let Some(prev) = names.insert(name.clone(), line) {
            self.fatal.push(format!(
                "line {line}: level {name:?} is listed twice (first at line {prev})"
            ));
        }
        let g = *lv.base_rms_g.get_ref();
        if !(g.is_finite() && g > 0.0) {
            let at = self.at(&lv.base_rms_g.span());
            self.fatal.push(format!(
                "line {at}: level {name:?}: base_rms_g = {g}: must be a positive number"
            ));
        }
        let mut runs: Vec<Run> = Vec::new();
        let mut ids = std::collections::HashMap::new();
        let level_hints = lv.hints.over(camera_hints);
        let mut stems = std::collections::HashMap::<String, usize>::new();
        for r in &lv.runs {
            let footage = Path::new(r.get_ref().footage.get_ref());
            *stems
                .entry(crate::extract::files::stem_of(footage))
                .or_default() += 1;
        }
        let shared: std::collections::HashSet<String> = stems
            .into_iter()
            .filter_map(|(stem, n)| (n > 1).then_some(stem))
            .collect();
        for r in &lv.runs {
            if let Some(run) = self.run(r, &name, &runs, (&mut ids, &shared), &level_hints) {
                runs.push(run);
            }
        }
        if runs.len() < 3 {
            self.problems.push(RunProblem {
                subject: name.clone(),
                line,
                field: "runs".into(),
                message: format!(
                    "level has {} run(s); a frequency response needs at least three",
                    runs.len()
                ),
            });
        }
        Level {
            name,
            base_rms_g: g,
            runs,
            line,
        }
    }

    /// A footage path as the manifest gives it, from the manifest's folder.
    fn footage_path(&self, rel: &Path) -> PathBuf {
        if rel.is_absolute() {
            rel.to_path_buf()
        } else {
            self.base_dir.join(rel)
        }
    }

    /// The ring-down recording; a missing file stops it alone (its subject `ring_down`).
    fn ring_down(&mut self, r: &Spanned<RawRingDown>, camera_hints: &Hints) -> RingDownRun {
        let line = self.at(&r.span());
        let r = r.get_ref();
        let footage = self.footage_path(Path::new(r.footage.get_ref()));
        if is_missing(&footage) {
            self.problems.push(RunProblem {
                subject: RING_DOWN.into(),
                line: self.at(&r.footage.span()),
                field: "footage".into(),
                message: format!("{} does not exist", footage.display()),
            });
        }
        RingDownRun {
            name: crate::extract::files::stem_of(&footage),
            footage,
            hints: r.hints.over(camera_hints),
            line,
        }
    }

    /// One run of level `name`, or None where it cannot be kept; `runs` are the level's
    /// runs so far, `ids` their ids and `shared` the footage stems more than one of the
    /// level's runs has.
    fn run(
        &mut self,
        r: &Spanned<RawRun>,
        name: &str,
        runs: &[Run],
        (ids, shared): (
            &mut std::collections::HashMap<String, usize>,
            &std::collections::HashSet<String>,
        ),
        level_hints: &Hints,
    ) -> Option<Run> {
        let rline = self.at(&r.span());
        let r = r.get_ref();
        let rel = PathBuf::from(r.footage.get_ref());
        let footage = self.footage_path(&rel);
        let run_name = match &r.id {
            Some(given) => {
                let given = given.get_ref().trim().to_string();
                if let Err(why) = safe_relative(&given) {
                    self.fatal.push(format!(
                        "line {rline}: run id {given:?}: {why} (it names the run's files)"
                    ));
                    return None;
                }
                given
            }
            None => derived_name(&rel, shared),
        };
        let id = format!("{name}/{run_name}");
        let f = *r.f_hz.get_ref();
        if !(f.is_finite() && f > 0.0) {
            let at = self.at(&r.f_hz.span());
            self.fatal.push(format!(
                "line {at}: run {id}: f_hz = {f}: must be a positive number"
            ));
            return None;
        }
        let sweep = match r.sweep.as_ref().map(|s| s.get_ref().as_str()) {
            None => None,
            Some("up") => Some(SweepDirection::Up),
            Some("down") => Some(SweepDirection::Down),
            Some(other) => {
                let at = self.at(&r.sweep.as_ref().unwrap().span());
                self.fatal.push(format!(
                    "line {at}: run {id}: sweep = {other:?}: must be \"up\" or \"down\""
                ));
                None
            }
        };
        if let Some(prev) = ids.insert(id.clone(), rline) {
            self.fatal.push(format!(
                "line {rline}: run {id}: listed twice in level {name:?} (first at line {prev}); where two recordings share a name, give each run an id"
            ));
            return None;
        }
        if is_missing(&footage) {
            self.problems.push(RunProblem {
                subject: id.clone(),
                line: self.at(&r.footage.span()),
                field: "footage".into(),
                message: format!("{} does not exist", footage.display()),
            });
        }
        // A duplicate frequency (same direction) is two measurements of one point: both
        // are kept out until the manifest says which one is meant.
        if let Some(other) = runs
            .iter()
            .find(|o| (o.f_hz - f).abs() < 1e-9 && o.sweep == sweep)
        {
            for (subject, l) in [(other.id.clone(), other.line), (id.clone(), rline)] {
                self.problems.push(RunProblem {
                    subject,
                    line: l,
                    field: "f_hz".into(),
                    message: format!(
                        "duplicate frequency {f} Hz in level {name:?} (runs {} and {id})",
                        other.id
                    ),
                });
            }
        }
        Some(Run {
            id,
            name: run_name,
            footage,
            f_hz: f,
            sweep,
            order: r.order,
            hints: r.hints.over(level_hints),
            line: rline,
        })
    }
}

impl Manifest {
    pub fn load(path: &Path) -> Result<Manifest, ManifestError> {
        let text = std::fs::read_to_string(path).map_err(|source| ManifestError::Io {
            path: path.to_path_buf(),
            error: source,
        })?;
        Self::parse(&text, path)
    }

    /// Parses and validates; `path` names the file in messages and anchors relative paths.
    pub fn parse(text: &str, path: &Path) -> Result<Manifest, ManifestError> {
        let invalid = |problems: Vec<String>| ManifestError::Invalid {
            path: path.to_path_buf(),
            problems,
        };
        let shape = super::manifest_schema::problems(text);
        if !shape.is_empty() {
            return Err(invalid(shape));
        }
        let raw: RawManifest = toml::from_str(text).map_err(|e| {
            let line = e.span().map(|s| line_of(text, s)).unwrap_or(0);
            invalid(vec![format!("line {line}: {}", e.message())])
        })?;
        let mut check = Checker {
            text,
            base_dir: path.parent().unwrap_or(Path::new(".")),
            fatal: Vec::new(),
            problems: Vec::new(),
        };
        use crate::footage::plausible;
        let (beam, beam_is_default, natural_frequency_hz) = check.beam(raw.beam.as_ref());
        let environment = check.environment(raw.environment.as_ref());
        let camera = Camera {
            fps: raw
                .camera
                .fps
                .as_ref()
                .map(|v| check.within("camera.fps", "frames/s", v, plausible::RATE_HZ)),
            mm_per_px: raw
                .camera
                .mm_per_px
                .as_ref()
                .map(|v| check.within("camera.mm_per_px", "mm/px", v, plausible::MM_PER_PX)),
            hints: raw.camera.hints.clone(),
        };
        if raw.levels.is_empty() {
            check
                .fatal
                .push("no [[levels]]: the manifest lists no excitation level".into());
        }
        let mut names = std::collections::HashMap::new();
        let levels: Vec<Level> = raw
            .levels
            .iter()
            .map(|lv| check.level(lv, &mut names, &camera.hints))
            .collect();
        let ring_down = raw
            .ring_down
            .as_ref()
            .map(|r| check.ring_down(r, &camera.hints));
        if !check.fatal.is_empty() {
            return Err(invalid(check.fatal));
        }
        Ok(Manifest {
            path: path.to_path_buf(),
            beam,
            beam_is_default,
            natural_frequency_hz,
            camera,
            levels,
            ring_down,
            environment,
            problems: check.problems,
        })
    }

    /// The beam in the model's groups (validated at load), its time scale from the
    /// measured first natural frequency where one is given.
    pub fn groups(&self) -> BeamGroups {
        self.model_beam()
            .dimensionless()
            .expect("validated when the manifest was loaded")
    }

    /// The beam the model is solved for: the manifest's, with its Young's modulus set to
    /// give the measured first natural frequency where one is given.
    pub fn model_beam(&self) -> Beam {
        model_beam(&self.beam, self.natural_frequency_hz)
            .expect("validated when the manifest was loaded")
    }

    /// This manifest with a measured first natural frequency (a ring-down's), or why no
    /// Young's modulus gives the beam that frequency.
    pub fn with_natural_frequency(
        &self,
        f1_hz: f64,
    ) -> Result<Manifest, beamscope_model::ModelError> {
        model_beam(&self.beam, Some(f1_hz))?;
        Ok(Manifest {
            natural_frequency_hz: Some(f1_hz),
            ..self.clone()
        })
    }

    /// Where the model's time scale comes from, in words, for `calibration.json`.
    pub fn time_scale_source(&self) -> String {
        match self.natural_frequency_hz {
            None => "the beam's dimensions and Young's modulus".into(),
            Some(f) => format!(
                "the measured first natural frequency {f} Hz: Young's modulus {:.3} GPa (the manifest's {:.3} GPa)",
                self.model_beam().youngs_modulus_pa * 1e-9,
                self.beam.youngs_modulus_pa * 1e-9
            ),
        }
    }

    /// Problems that stop the ring-down recording.
    pub fn ring_down_problems(&self) -> Vec<&RunProblem> {
        self.problems
            .iter()
            .filter(|p| p.subject == RING_DOWN)
            .collect()
    }

    /// Problems that stop this run.
    pub fn run_problems(&self, run: &Run) -> Vec<&RunProblem> {
        self.problems
            .iter()
            .filter(|p| p.subject == run.id)
            .collect()
    }

    /// Problems of the level itself (too few runs).
    pub fn level_problems(&self, level: &Level) -> Vec<&RunProblem> {
        self.problems
            .iter()
            .filter(|p| p.subject == level.name)
            .collect()
    }

    /// Writes a manifest in this format (paths relative to the manifest's folder where
    /// they lie below it).
    pub fn to_toml(&self) -> String {
        let base = self.path.parent().unwrap_or(Path::new("."));
        let b = &self.beam;
        let mut s = String::new();
        s.push_str("[beam]\n");
        s.push_str(&format!("length_mm = {}\n", b.length_m * 1e3));
        s.push_str(&format!("thickness_mm = {}\n", b.thickness_m * 1e3));
        s.push_str(&format!("width_mm = {}\n", b.width_m * 1e3));
        s.push_str(&format!(
            "youngs_modulus_gpa = {}\n",
            b.youngs_modulus_pa * 1e-9
        ));
        s.push_str(&format!("density_kg_m3 = {}\n", b.density_kg_m3));
        if let Some(f) = self.natural_frequency_hz {
            s.push_str(&format!("natural_frequency_hz = {f}\n"));
        }
        s.push_str(&format!(
            "orientation = \"{}\"\n\n[camera]\n",
            match b.orientation {
                Orientation::Upright => "upright",
                Orientation::Hanging => "hanging",
            }
        ));
        if let Some(f) = self.camera.fps {
            s.push_str(&format!("fps = {f}\n"));
        }
        if let Some(m) = self.camera.mm_per_px {
            s.push_str(&format!("mm_per_px = {m}\n"));
        }
        for lv in &self.levels {
            s.push_str(&format!(
                "\n[[levels]]\nname = {}\nbase_rms_g = {}\nruns = [\n",
                toml_string(&lv.name),
                lv.base_rms_g
            ));
            for r in &lv.runs {
                let p = r.footage.strip_prefix(base).unwrap_or(&r.footage);
                s.push_str("  { ");
                if r.name != crate::extract::files::stem_of(&r.footage) {
                    s.push_str(&format!("id = {}, ", toml_string(&r.name)));
                }
                s.push_str(&format!(
                    "footage = {}, f_hz = {}",
                    toml_string(&p.to_string_lossy()),
                    r.f_hz
                ));
                if let Some(sw) = r.sweep {
                    s.push_str(match sw {
                        SweepDirection::Up => ", sweep = \"up\"",
                        SweepDirection::Down => ", sweep = \"down\"",
                    });
                }
                if let Some(o) = r.order {
                    s.push_str(&format!(", order = {o}"));
                }
                s.push_str(" },\n");
            }
            s.push_str("]\n");
        }
        if let Some(r) = &self.ring_down {
            let p = r.footage.strip_prefix(base).unwrap_or(&r.footage);
            s.push_str(&format!(
                "\n[ring_down]\nfootage = {}\n",
                toml_string(&p.to_string_lossy())
            ));
        }
        match self.environment {
            Environment::Unstated => {}
            Environment::Vacuum => s.push_str("\n[environment]\nvacuum = true\n"),
            Environment::Air {
                density_kg_m3,
                drag_cd,
            } => {
                s.push_str(&format!(
                    "\n[environment]\nair_density_kg_m3 = {density_kg_m3}\n"
                ));
                if let Some(c) = drag_cd {
                    s.push_str(&format!("drag_cd = {c}\n"));
                }
            }
        }
        s
    }
}

/// Whether footage the manifest names is absent (a glob, `frames/*.png`, is checked when
/// it is read).
fn is_missing(footage: &Path) -> bool {
    let s = footage.to_string_lossy();
    !(s.contains('*') || s.contains('?') || footage.exists())
}

/// Why `name` cannot be one component of a path (a level's folder), if it cannot: empty,
/// `.` or `..`, or holding a slash or a NUL.
fn safe_component(name: &str) -> Result<(), &'static str> {
    match name {
        "" => Err("must not be empty"),
        "." | ".." => Err("must not be . or .."),
        n if n.contains(['/', '\\', '\0']) => Err("must contain no slash or NUL"),
        _ => Ok(()),
    }
}

/// Why `name` cannot be a path below a folder (a run's files), if it cannot: components
/// separated by `/`, each a [`safe_component`].
fn safe_relative(name: &str) -> Result<(), &'static str> {
    name.split('/').try_for_each(safe_component)
}

/// A run's name from its footage path as the manifest gives it: the stem, unless the
/// level has another run with that stem; then the path from the manifest's folder without
/// its extension, or, for footage outside that folder, its folder's name and stem.
fn derived_name(rel: &Path, shared: &std::collections::HashSet<String>) -> String {
    let stem = crate::extract::files::stem_of(rel);
    if !shared.contains(&stem) {
        return stem;
    }
    let parts: Vec<String> = rel
        .parent()
        .into_iter()
        .flat_map(|p| p.components())
        .filter_map(|c| match c {
            std::path::Component::Normal(p) => Some(p.to_string_lossy().into_owned()),
            _ => None,
        })
        .collect();
    let below = rel.is_relative()
        && rel.components().all(|c| {
            matches!(
                c,
                std::path::Component::Normal(_) | std::path::Component::CurDir
            )
        });
    let folders = if below {
        &parts[..]
    } else {
        &parts[parts.len().saturating_sub(1)..]
    };
    folders
        .iter()
        .map(String::as_str)
        .chain([stem.as_str()])
        .collect::<Vec<_>>()
        .join("/")
}

/// A TOML basic string holding `s` exactly: quotes, backslashes and control characters
/// escaped.
fn toml_string(s: &str) -> String {
    toml::Value::String(s.to_string()).to_string()
}

#[cfg(test)]
#[path = "manifest_tests.rs"]
mod tests;
