//! Defective pixels of the camera's sensor: hot pixels (stuck bright) and dead ones (stuck
//! dark), found in the setup frames and read, wherever the tracker measures, as the median
//! of their good neighbours (a camera's own defect correction does the same).
//!
//! A stuck pixel is where it is in every frame, so the beam passes over it at the same
//! phase of every cycle, and its error does not average out: on the rendered
//! `miss_peak.toml` at 480×320 (four hot pixels, as every rendered scene has) one sat on the
//! tip's path at the turning point and put the tip 1.4 px off there, once a cycle, in
//! frames marked `ok`; the run's w_d came out 2.6 % high.
//!
//! Data flow: [`find`] scans the setup frames (one pass over the first for candidates, the
//! others confirm them); the setup carries the pixels; the tracker hands a [`DefectMap`] to
//! every frame's [`Image`](super::image::Image), whose reads replace them.

use super::image::Image;

/// A pixel departing from all eight of its neighbours, the same way, by more than this
/// (full scale 1) in every setup frame is stuck. A thin line's pixel has neighbours along
/// the line as bright (or dark) as itself, so no line is taken for one; read noise is
/// 0.01–0.04 of full scale.
pub const DEPARTURE: f32 = 0.12;

/// The eight neighbours' offsets (dx, dy), row by row.
pub const NEIGHBOURS: [(i64, i64); 8] = [
    (-1, -1),
    (0, -1),
    (1, -1),
    (-1, 0),
    (1, 0),
    (-1, 1),
    (0, 1),
    (1, 1),
];

/// More candidates than this share of the frame is a texture (a speckled backdrop), not a
/// sensor's defects: nothing is corrected.
const MOST_DEFECTS_SHARE: f64 = 1e-3;

/// The defective pixels of a frame, sorted for the reads that ask about them.
#[derive(Debug, Clone, Default)]
pub struct DefectMap {
    /// (y, x) of each defect, sorted.
    pixels: Vec<(u32, u32)>,
    /// Bit y: row y holds a defect (most rows hold none, and a read asks this first).
    rows: Vec<u64>,
}

impl DefectMap {
    /// The map of the pixels `[x, y]`.
    pub fn new(pixels: &[[u32; 2]]) -> DefectMap {
        let mut px: Vec<(u32, u32)> = pixels.iter().map(|p| (p[1], p[0])).collect();
        px.sort_unstable();
        px.dedup();
        let mut rows = vec![0u64; px.last().map_or(0, |p| p.0 as usize / 64 + 1)];
        for &(y, _) in &px {
            rows[y as usize / 64] |= 1 << (y % 64);
        }
        DefectMap { pixels: px, rows }
    }

    pub fn is_empty(&self) -> bool {
        self.pixels.is_empty()
    }

    #[inline]
    fn row_has(&self, y: usize) -> bool {
        self.rows
            .get(y / 64)
            .is_some_and(|bits| bits & (1 << (y % 64)) != 0)
    }

    #[inline]
    pub fn is_defect(&self, x: usize, y: usize) -> bool {
        self.row_has(y) && self.pixels.binary_search(&(y as u32, x as u32)).is_ok()
    }

    /// The defects `[x, y]` inside `x0..=x1` × `y0..=y1`.
    pub fn in_window(
        &self,
        x0: usize,
        y0: usize,
        x1: usize,
        y1: usize,
    ) -> impl Iterator<Item = [usize; 2]> + '_ {
        let start = self.pixels.partition_point(|p| (p.0 as usize) < y0);
        self.pixels[start..]
            .iter()
            .take_while(move |p| p.0 as usize <= y1)
            .filter(move |p| (x0..=x1).contains(&(p.1 as usize)))
            .map(|p| [p.1 as usize, p.0 as usize])
    }

    /// The x of each defect in row `y`.
    pub fn in_row(&self, y: usize) -> impl Iterator<Item = usize> + '_ {
        let y = y as u32;
        let start = self.pixels.partition_point(|p| p.0 < y);
        self.pixels[start..]
            .iter()
            .take_while(move |p| p.0 == y)
            .map(|p| p.1 as usize)
    }
}

/// The stuck pixels of `frames` (the setup's, at least one), as `[x, y]`: those departing
/// from all eight neighbours the same way by more than [`DEPARTURE`] in every frame. The
/// frame's outermost pixels, which lack a neighbour, are left as they are.
pub fn find(frames: &[Image]) -> Vec<[u32; 2]> {
    let Some(first) = frames.first() else {
        return Vec::new();
    };
    let (w, h) = (first.width, first.height);
    if w < 3 || h < 3 || !first.is_whole() {
        return Vec::new();
    }
    let most = ((w * h) as f64 * MOST_DEFECTS_SHARE).ceil() as usize;
    let mut rows = [vec![0.0f32; w], vec![0.0f32; w], vec![0.0f32; w]];
    first.row_f32(0, &mut rows[1]);
    first.row_f32(1, &mut rows[2]);
    let mut candidates = Vec::new();
    for y in 1..h - 1 {
        rows.rotate_left(1);
        first.row_f32(y + 1, &mut rows[2]);
        for x in 1..w - 1 {
            let v = rows[1][x];
            // quick reject: a pixel within the departure of its row neighbours is no defect
            if (v - rows[1][x - 1]).abs() <= DEPARTURE || (v - rows[1][x + 1]).abs() <= DEPARTURE {
                continue;
            }
            let n = NEIGHBOURS.map(|(dx, dy)| rows[(1 + dy) as usize][(x as i64 + dx) as usize]);
            if departs(v, n) {
                candidates.push([x as u32, y as u32]);
                if candidates.len() > most {
                    return Vec::new();
                }
            }
        }
    }
    candidates.retain(|&[x, y]| {
        frames[1..].iter().all(|img| {
            let (x, y) = (x as i64, y as i64);
            let n = NEIGHBOURS.map(|(dx, dy)| img.raw_at(x + dx, y + dy));
            departs(img.raw_at(x, y), n)
        })
    });
    candidates
}

/// Whether `v` lies beyond every neighbour by more than [`DEPARTURE`], on one side.
fn departs(v: f32, n: [f32; 8]) -> bool {
    let (lo, hi) = n
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    v - hi > DEPARTURE || lo - v > DEPARTURE
}

/// The median of `v` (the mean of the middle two of an even count); None where empty.
pub fn median(v: &mut [f32]) -> Option<f32> {
    let n = v.len();
    if n == 0 {
        return None;
    }
    v.sort_unstable_by(f32::total_cmp);
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::extract::image::{Jet, Kernels};
    use std::sync::Arc;

    const W: usize = 96;
    const H: usize = 64;

    /// A bright background with read noise, a dark line 2 px wide (x = 30, 31), a bright
    /// line 1 px wide on a dark band (x = 60), and the pixels `stuck` set to their values.
    fn frame(seed: u64, stuck: &[([usize; 2], f32)]) -> Image<'static> {
        // uniform in ±0.02
        let mut rng = crate::synth::raster::Rng::new(seed);
        let mut noise = || (rng.uniform() as f32 - 0.5) * 0.04;
        let mut v = vec![0.0f32; W * H];
        for y in 0..H {
            for x in 0..W {
                let base = match x {
                    30 | 31 => 0.25,
                    60 => 0.9,
                    56..=64 => 0.2,
                    _ => 0.75,
                };
                v[y * W + x] = base + noise();
            }
        }
        for &([x, y], value) in stuck {
            v[y * W + x] = value;
        }
        Image::new(W, H, v)
    }

    const STUCK: [([usize; 2], f32); 3] = [([10, 12], 1.0), ([31, 40], 1.0), ([80, 50], 0.0)];

    #[test]
    fn stuck_pixels_are_found_and_lines_are_not() {
        let frames: Vec<Image> = (0..5).map(|i| frame(i + 1, &STUCK)).collect();
        let mut found = find(&frames);
        found.sort_by_key(|p| (p[1], p[0]));
        assert_eq!(found, vec![[10, 12], [31, 40], [80, 50]], "{found:?}");

        // a bright speck in one frame only (a glint) is not stuck
        let mut glint = frames.clone();
        glint[2] = frame(3, &[([10, 12], 1.0), ([31, 40], 1.0)]);
        assert_eq!(find(&glint).len(), 2);

        // a speckled backdrop is a texture, not a sensor's defects
        let speckles: Vec<([usize; 2], f32)> = (0..40)
            .map(|i| ([3 + (i * 7) % 90, 3 + (i * 11) % 58], 1.0))
            .collect();
        let speckled: Vec<Image> = (0..3).map(|i| frame(i + 1, &speckles)).collect();
        assert!(find(&speckled).is_empty());
    }

    #[test]
    fn a_stuck_pixel_is_read_as_its_neighbours_by_every_measurement() {
        let clean = frame(7, &[]);
        let map = Arc::new(DefectMap::new(&[[31, 40], [80, 50]]));
        let stuck = frame(7, &STUCK[1..]).with_defects(&map);
        let raw = frame(7, &STUCK[1..]);
        let k = Kernels::new(1.0);
        // the jet on the dark line beside the hot pixel, as the tracker takes it
        let (a, b, c) = (
            Jet::at(&clean, &k, 31, 40),
            Jet::at(&stuck, &k, 31, 40),
            Jet::at(&raw, &k, 31, 40),
        );
        assert!(
            (a.v - b.v).abs() < 0.02 && (a.rx - b.rx).abs() < 0.02,
            "{a:?} {b:?}"
        );
        assert!(
            (a.v - c.v).abs() > 0.05,
            "the hot pixel must matter: {a:?} {c:?}"
        );
        assert!((stuck.at(80, 50) - clean.at(80, 50)).abs() < 0.05);
        assert!((stuck.bilinear(80.3, 49.6) - clean.bilinear(80.3, 49.6)).abs() < 0.05);
        let mut row = vec![0.0f32; W];
        stuck.row_f32(50, &mut row);
        assert!((row[80] - clean.at(80, 50)).abs() < 0.05);
        let crop = stuck.crop(70, 45, 90, 55);
        assert!((crop.at(10, 5) - clean.at(80, 50)).abs() < 0.05);
    }
}
