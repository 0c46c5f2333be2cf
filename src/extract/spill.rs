//! Tracked centrelines parked on disk, so that a long recording's curves do not all sit in
//! memory between tracking and measurement (the scale and the rest axis need every frame
//! before any frame can be measured).
//!
//! Tracking keeps curves in memory up to [`IN_MEMORY_BYTES`] and parks the rest in one
//! temporary file, unlinked as soon as it is made (nothing is left behind however the
//! process ends); [`Curves`] hands each frame's curve back, rerooted once the final axis is
//! known. The numbers round-trip exactly (f64 bytes), so parking never changes a result.

use super::centreline::Curve;
use super::Tracked;
use std::borrow::Cow;
use std::io::Write;
use std::os::unix::fs::FileExt;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// Curve bytes kept in memory before tracking starts parking them: a few thousand frames
/// at 1024², every benchmark and test recording.
pub const IN_MEMORY_BYTES: usize = 64 << 20;

/// Where one parked curve lies in the file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Parked {
    at: u64,
    points: u32,
}

/// The temporary file of parked curves, and the in-memory budget.
pub struct CurveSpill {
    file: Mutex<(std::fs::File, u64)>,
    reader: std::fs::File,
    in_memory: AtomicUsize,
}

fn curve_bytes(c: &Curve) -> usize {
    c.points.len() * 24
}

impl CurveSpill {
    /// A new, already unlinked, file in the system's temporary folder.
    pub fn new() -> std::io::Result<CurveSpill> {
        static COUNT: AtomicUsize = AtomicUsize::new(0);
        let path = std::env::temp_dir().join(format!(
            ".beamscope-curves-{}-{}",
            std::process::id(),
            COUNT.fetch_add(1, Ordering::Relaxed)
        ));
        let file = std::fs::File::options()
            .read(true)
            .write(true)
            .create_new(true)
            .open(&path)?;
        let _ = std::fs::remove_file(&path);
        let reader = file.try_clone()?;
        Ok(CurveSpill {
            file: Mutex::new((file, 0)),
            reader,
            in_memory: AtomicUsize::new(0),
        })
    }

    /// Keeps `t`'s curve in memory while the budget lasts, else parks it.
    pub fn keep(&self, t: &mut Tracked) -> std::io::Result<()> {
        let Some(c) = &t.curve else {
            return Ok(());
        };
        let bytes = curve_bytes(c);
        if self.in_memory.fetch_add(bytes, Ordering::Relaxed) + bytes <= IN_MEMORY_BYTES {
            return Ok(());
        }
        self.in_memory.fetch_sub(bytes, Ordering::Relaxed);
        let c = t.curve.take().expect("checked above");
        t.parked = Some(self.park(&c)?);
        Ok(())
    }

    fn park(&self, c: &Curve) -> std::io::Result<Parked> {
        let mut buf = Vec::with_capacity(16 + curve_bytes(c));
        buf.extend(c.end_s.to_le_bytes());
        buf.extend(c.residual_px.to_le_bytes());
        for (p, s) in c.points.iter().zip(&c.s) {
            buf.extend(p[0].to_le_bytes());
            buf.extend(p[1].to_le_bytes());
            buf.extend(s.to_le_bytes());
        }
        let mut file = self.file.lock().unwrap_or_else(|e| e.into_inner());
        let at = file.1;
        file.0.write_all(&buf)?;
        file.1 += buf.len() as u64;
        Ok(Parked {
            at,
            points: c.points.len() as u32,
        })
    }

    fn fetch(&self, p: Parked) -> std::io::Result<Curve> {
        let n = p.points as usize;
        let mut buf = vec![0u8; 16 + 24 * n];
        self.reader.read_exact_at(&mut buf, p.at)?;
        let f = |i: usize| f64::from_le_bytes(buf[8 * i..8 * i + 8].try_into().unwrap());
        let (mut points, mut s) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for k in 0..n {
            points.push([f(2 + 3 * k), f(3 + 3 * k)]);
            s.push(f(4 + 3 * k));
        }
        Ok(Curve {
            points,
            s,
            end_s: f(0),
            residual_px: f(1),
        })
    }
}

/// Moves a curve tracked on the setup's axis onto the final one.
pub type Reroot<'a> = Box<dyn Fn(&Curve) -> Curve + 'a>;

/// Each tracked frame's curve, from memory or the spill, on the final rest axis once
/// [`Curves::reroot_all`] has set it. A curve that cannot be read back is taken as lost and remembered:
/// [`Curves::failure`] says so, and extraction then stops with the error.
pub struct Curves<'a> {
    pub spill: Option<&'a CurveSpill>,
    reroot: Option<Reroot<'a>>,
    failed: Mutex<Option<String>>,
}

impl<'a> Curves<'a> {
    pub fn new(spill: Option<&'a CurveSpill>) -> Curves<'a> {
        Curves {
            spill,
            reroot: None,
            failed: Mutex::new(None),
        }
    }

    /// Frame `t`'s curve, or None where none was tracked.
    pub fn of<'t>(&self, t: &'t Tracked) -> Option<Cow<'t, Curve>> {
        match (&t.curve, t.parked, self.spill) {
            // a curve held in memory was moved onto the final axis where it lies
            (Some(c), _, _) => Some(Cow::Borrowed(c)),
            (None, Some(p), Some(spill)) => match spill.fetch(p) {
                Ok(c) => Some(Cow::Owned(match &self.reroot {
                    Some(f) => f(&c),
                    None => c,
                })),
                Err(e) => {
                    let mut failed = self.failed.lock().unwrap_or_else(|e| e.into_inner());
                    failed.get_or_insert(format!(
                        "frame {}: its curve, parked in a temporary file, could not be read back: {e}",
                        t.frame
                    ));
                    None
                }
            },
            _ => None,
        }
    }

    /// Moves every curve onto the final axis: those in memory now, once; parked ones as
    /// they are read back.
    pub fn reroot_all(&mut self, tracked: &mut [Tracked], reroot: Option<Reroot<'a>>) {
        if let Some(f) = &reroot {
            for c in tracked.iter_mut().filter_map(|t| t.curve.as_mut()) {
                *c = f(c);
            }
        }
        self.reroot = reroot;
    }

    /// The first curve that could not be read back, if any.
    pub fn failure(&self) -> Option<String> {
        self.failed
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_parked_curve_comes_back_bit_for_bit() {
        let spill = CurveSpill::new().unwrap();
        let curve = Curve {
            points: (0..50)
                .map(|i| [i as f64 * 1.5 + 0.1, (i as f64).sin() * 3.7])
                .collect(),
            s: (0..50).map(|i| i as f64 * 1.5001).collect(),
            end_s: 73.25,
            residual_px: 0.031,
        };
        let first = spill.park(&curve).unwrap();
        let second = spill.park(&curve).unwrap();
        assert_ne!(first, second);
        for p in [second, first] {
            let back = spill.fetch(p).unwrap();
            assert_eq!(back.points, curve.points);
            assert_eq!(back.s, curve.s);
            assert_eq!(
                (back.end_s, back.residual_px),
                (curve.end_s, curve.residual_px)
            );
        }
    }
}
