//! The layout of a results folder, in one place: the experiment stage writes the runs and
//! `frf.csv`, the calibration writes `calibration.json` and `model/`, and the report reads
//! them all and adds `figures/`, `overlays/` and `report.html`. Every stage names its files
//! through [`ResultsDir`], so a file is never looked for where another stage did not put it.
//!
//! ```text
//! <results>/
//!   frf.csv                       measured response, one row a run (experiment::frf::FrfRow)
//!   calibration.json              calibrate::document::CalibrationFile
//!   model/<level>.response.csv    the model's response at the calibrated η_d
//!   model/<level>.peak.tip.csv    the model's orbit at the level's peak run: tip over a period
//!   model/<level>.peak.shapes.csv ... and shapes over a period
//!   runs/<level>/<stem>.*         each run's extraction and cycle average
//!   ring_down/<stem>.*            the ring-down recording's extraction
//!   ring_down.json                its f₁ and damping (experiment::ring_down::RingDown)
//!   figures/  overlays/  report.html
//! ```

use std::path::{Path, PathBuf};

/// The default results folder shared by `frf`, `calibrate`, `run` and `report`.
pub const DEFAULT_RESULTS_DIR: &str = "out/run";

/// A results folder.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ResultsDir {
    pub root: PathBuf,
}

impl ResultsDir {
    pub fn new(root: impl Into<PathBuf>) -> ResultsDir {
        ResultsDir { root: root.into() }
    }

    pub fn frf_csv(&self) -> PathBuf {
        self.root.join("frf.csv")
    }

    pub fn calibration_json(&self) -> PathBuf {
        self.root.join("calibration.json")
    }

    pub fn model_dir(&self) -> PathBuf {
        self.root.join("model")
    }

    /// The model's frequency response at one level (`f_hz,w_d_peak,u_d_peak,...`).
    pub fn model_response_csv(&self, level: &str) -> PathBuf {
        self.model_dir().join(format!("{level}.response.csv"))
    }

    /// The model with Kelvin–Voigt damping alone at one level, where the calibration's
    /// model has air drag: what the drag-free calibration would have predicted.
    pub fn kelvin_voigt_alone_csv(&self, level: &str) -> PathBuf {
        self.model_dir()
            .join(format!("{level}.kelvin-voigt-alone.response.csv"))
    }

    pub fn peak_tip_csv(&self, level: &str) -> PathBuf {
        self.model_dir().join(format!("{level}.peak.tip.csv"))
    }

    pub fn peak_shapes_csv(&self, level: &str) -> PathBuf {
        self.model_dir().join(format!("{level}.peak.shapes.csv"))
    }

    /// Where one level's runs keep their files.
    pub fn run_dir(&self, level: &str) -> PathBuf {
        self.root.join("runs").join(level)
    }

    /// Where the ring-down recording keeps its extraction.
    pub fn ring_down_dir(&self) -> PathBuf {
        self.root.join(crate::experiment::manifest::RING_DOWN)
    }

    /// The ring-down's analysis (`experiment::ring_down::RingDown`).
    pub fn ring_down_json(&self) -> PathBuf {
        self.root.join("ring_down.json")
    }

    pub fn figures_dir(&self) -> PathBuf {
        self.root.join("figures")
    }

    pub fn overlays_dir(&self) -> PathBuf {
        self.root.join("overlays")
    }

    pub fn report_html(&self) -> PathBuf {
        self.root.join("report.html")
    }
}

/// Why a results folder could not be taken.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    #[error("{0}: another beamscope is writing these results (it holds {1}); wait for it to finish, or give another results folder")]
    Busy(PathBuf, PathBuf),
    #[error("{0}: cannot lock the results folder: {1}")]
    Io(PathBuf, std::io::Error),
}

/// A results folder held by one process: an advisory lock (`flock`) on
/// `<root>/.beamscope.lock`, which the system releases when the holder exits, however it
/// exits, so a killed run never leaves the folder locked.
#[derive(Debug)]
pub struct ResultsLock {
    _file: std::fs::File,
}

impl ResultsDir {
    /// Takes the folder for this process's stage, creating it, or refuses at once where
    /// another process holds it: two runs writing one folder would share its files.
    pub fn lock(&self) -> Result<ResultsLock, LockError> {
        let io = |e| LockError::Io(self.root.clone(), e);
        std::fs::create_dir_all(&self.root).map_err(io)?;
        let path = self.root.join(".beamscope.lock");
        let file = std::fs::File::options()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .map_err(io)?;
        match file.try_lock() {
            Ok(()) => Ok(ResultsLock { _file: file }),
            Err(std::fs::TryLockError::WouldBlock) => Err(LockError::Busy(self.root.clone(), path)),
            Err(std::fs::TryLockError::Error(e)) => Err(io(e)),
        }
    }
}

impl AsRef<Path> for ResultsDir {
    fn as_ref(&self) -> &Path {
        &self.root
    }
}
