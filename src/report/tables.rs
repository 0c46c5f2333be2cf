//! Reading back the result files the report draws from: a small column table over any of
//! beamscope's CSV files, and the run and model files of one level laid out by name.

use anyhow::{bail, Context};
use std::path::{Path, PathBuf};

/// A CSV file as named columns of text.
#[derive(Debug, Clone)]
pub struct Table {
    pub path: PathBuf,
    pub header: Vec<String>,
    pub rows: Vec<Vec<String>>,
}

impl Table {
    pub fn read(path: &Path) -> anyhow::Result<Table> {
        let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
        Table::parse(&bytes, path)
    }

    /// A table from CSV text; `path` names it in errors.
    pub fn parse(csv_text: &[u8], path: &Path) -> anyhow::Result<Table> {
        let mut rdr = csv::ReaderBuilder::new()
            .flexible(true)
            .from_reader(csv_text);
        let header: Vec<String> = rdr
            .headers()
            .with_context(|| format!("{}: no header", path.display()))?
            .iter()
            .map(str::to_string)
            .collect();
        let mut rows = Vec::new();
        for (i, rec) in rdr.records().enumerate() {
            let rec = rec.with_context(|| format!("{}: line {}", path.display(), i + 2))?;
            rows.push(rec.iter().map(str::to_string).collect());
        }
        Ok(Table {
            path: path.to_path_buf(),
            header,
            rows,
        })
    }

    fn index(&self, name: &str) -> anyhow::Result<usize> {
        match self.header.iter().position(|h| h == name) {
            Some(i) => Ok(i),
            None => bail!("{}: no column {name:?}", self.path.display()),
        }
    }

    /// A numeric column; empty or unparsable cells are NaN, `true`/`false` are 1/0.
    pub fn column(&self, name: &str) -> anyhow::Result<Vec<f64>> {
        let i = self.index(name)?;
        Ok(self
            .rows
            .iter()
            .map(|r| match r.get(i).map(String::as_str) {
                Some("true") => 1.0,
                Some("false") => 0.0,
                Some(s) => s.parse().unwrap_or(f64::NAN),
                None => f64::NAN,
            })
            .collect())
    }

    pub fn text_column(&self, name: &str) -> anyhow::Result<Vec<String>> {
        let i = self.index(name)?;
        Ok(self
            .rows
            .iter()
            .map(|r| r.get(i).cloned().unwrap_or_default())
            .collect())
    }
}

/// One period as written per run (`<stem>.period.csv`) or per model orbit
/// (`model/<level>.peak.tip.csv`), tip values dimensionless.
#[derive(Debug, Clone)]
pub struct TipPeriod {
    /// Fraction of the period from the base's upward zero crossing.
    pub phase: Vec<f64>,
    pub w_d: Vec<f64>,
    pub u_d: Vec<f64>,
    pub rot_deg: Vec<f64>,
}

impl TipPeriod {
    pub fn measured(path: &Path, length_mm: f64) -> anyhow::Result<TipPeriod> {
        let t = Table::read(path)?;
        let d = |v: Vec<f64>| v.into_iter().map(|x| x / length_mm).collect();
        Ok(TipPeriod {
            phase: t.column("phase_d")?,
            w_d: d(t.column("tip_w_mm")?),
            u_d: d(t.column("tip_u_mm")?),
            rot_deg: t.column("tip_rot_deg")?,
        })
    }

    pub fn model(path: &Path) -> anyhow::Result<TipPeriod> {
        let t = Table::read(path)?;
        Ok(TipPeriod {
            phase: t.column("t_n")?,
            w_d: t.column("tip_w_d")?,
            u_d: t.column("tip_u_d")?,
            rot_deg: t.column("tip_rot_deg")?,
        })
    }
}

/// Shapes over one period: per phase the 51 stations' (w_d, u_d).
#[derive(Debug, Clone)]
pub struct ShapePeriod {
    pub phase: Vec<f64>,
    pub shapes: Vec<Vec<[f64; 2]>>,
}

impl ShapePeriod {
    /// Reads `phase_d,k,…` (measured) or `t_n,k,…` (model) shape tables.
    pub fn read(path: &Path) -> anyhow::Result<ShapePeriod> {
        let t = Table::read(path)?;
        let phase = t
            .column("phase_d")
            .or_else(|_| t.column("t_n"))
            .with_context(|| format!("{}: no phase column", path.display()))?;
        let k = t.column("k")?;
        let w = t.column("w_d")?;
        let u = t.column("u_d")?;
        let mut out = ShapePeriod {
            phase: Vec::new(),
            shapes: Vec::new(),
        };
        for i in 0..phase.len() {
            if k[i] == 0.0 || out.phase.is_empty() {
                out.phase.push(phase[i]);
                out.shapes.push(Vec::new());
            }
            if let Some(s) = out.shapes.last_mut() {
                s.push([w[i], u[i]]);
            }
        }
        Ok(out)
    }

    /// The shape at a phase (fraction of the period), interpolated linearly between the two
    /// tabulated phases around it, periodically.
    pub fn at(&self, phase: f64) -> Option<Vec<[f64; 2]>> {
        let n = self.phase.len();
        if n == 0 {
            return None;
        }
        let p = phase.rem_euclid(1.0);
        // first tabulated phase after p (wrapping)
        let j = self.phase.iter().position(|&q| q > p).unwrap_or(n);
        let (a, b) = ((j + n - 1) % n, j % n);
        let (pa, mut pb) = (self.phase[a], self.phase[b]);
        let mut pp = p;
        if pb <= pa {
            pb += 1.0;
            if pp < pa {
                pp += 1.0;
            }
        }
        let t = if pb > pa {
            ((pp - pa) / (pb - pa)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let (sa, sb) = (&self.shapes[a], &self.shapes[b]);
        Some(
            sa.iter()
                .zip(sb)
                .map(|(x, y)| [x[0] + t * (y[0] - x[0]), x[1] + t * (y[1] - x[1])])
                .collect(),
        )
    }
}

pub type Polyline = Vec<(f64, f64)>;

/// A model frequency response as written to `model/<level>.response.csv` or bundled
/// `model/frf/*/branch.csv`: (f_hz, w_d, u_d, stable).
#[derive(Debug, Clone)]
pub struct ResponseCurve {
    pub f_hz: Vec<f64>,
    pub w_d: Vec<f64>,
    pub u_d: Vec<f64>,
    /// The tip's lag behind the base, degrees (absent from responses written before it).
    pub w_lag_deg: Option<Vec<f64>>,
    pub stable: Vec<bool>,
}

impl ResponseCurve {
    pub fn read(path: &Path) -> anyhow::Result<ResponseCurve> {
        ResponseCurve::from_table(&Table::read(path)?)
    }

    pub fn from_table(t: &Table) -> anyhow::Result<ResponseCurve> {
        Ok(ResponseCurve {
            f_hz: t.column("f_hz")?,
            w_d: t.column("w_d_peak")?,
            u_d: t.column("u_d_peak")?,
            w_lag_deg: t.column("w_lag_deg").ok(),
            stable: t.column("stable")?.iter().map(|&s| s == 1.0).collect(),
        })
    }

    /// Polylines of constant stability; neighbouring pieces share their end point so the
    /// curve is drawn without gaps.
    /// (stable pieces, unstable pieces).
    pub fn pieces(&self, y: &[f64]) -> (Vec<Polyline>, Vec<Polyline>) {
        let (mut stable, mut unstable) = (Vec::new(), Vec::new());
        let mut current: Vec<(f64, f64)> = Vec::new();
        for i in 0..self.f_hz.len() {
            let p = (self.f_hz[i], y[i]);
            if i > 0 && self.stable[i] != self.stable[i - 1] {
                current.push(p);
                let done = std::mem::take(&mut current);
                if self.stable[i - 1] {
                    stable.push(done);
                } else {
                    unstable.push(done);
                }
            }
            current.push(p);
        }
        if let Some(&last) = self.stable.last() {
            if last {
                stable.push(current);
            } else {
                unstable.push(current);
            }
        }
        (stable, unstable)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shape_interpolation_wraps_around_the_period() {
        let sp = ShapePeriod {
            phase: vec![0.0, 0.25, 0.5, 0.75],
            shapes: vec![
                vec![[0.0, 0.0]],
                vec![[1.0, 0.0]],
                vec![[0.0, 0.0]],
                vec![[-1.0, 0.0]],
            ],
        };
        assert!((sp.at(0.125).unwrap()[0][0] - 0.5).abs() < 1e-12);
        assert!((sp.at(0.875).unwrap()[0][0] + 0.5).abs() < 1e-12);
        assert!((sp.at(1.25).unwrap()[0][0] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn stability_pieces_cover_every_point_and_join() {
        let c = ResponseCurve {
            f_hz: vec![1.0, 2.0, 3.0, 4.0, 5.0],
            w_d: vec![0.0; 5],
            u_d: vec![0.0; 5],
            w_lag_deg: None,
            stable: vec![true, true, false, false, true],
        };
        let (s, u) = c.pieces(&[1.0, 2.0, 3.0, 4.0, 5.0]);
        assert_eq!(s.len(), 2);
        assert_eq!(u.len(), 1);
        assert_eq!(s[0], vec![(1.0, 1.0), (2.0, 2.0), (3.0, 3.0)]);
        assert_eq!(u[0], vec![(3.0, 3.0), (4.0, 4.0), (5.0, 5.0)]);
        assert_eq!(s[1], vec![(5.0, 5.0)]);
    }
}
