//! The clamp block, the undeformed axis and the base motion.
//!
//! In a setup frame the block is found beyond the root end of the beam; its face (where
//! the beam leaves it) and its two side edges are located to sub-pixel by mid-level
//! crossings, and the side edges, parallel to the beam's rest axis, give the axis even when
//! the camera is rolled. The root is where the beam meets the face.
//!
//! Per frame the base displacement comes from row centroids of the block's contrast: along
//! any image row the section of a rectangle whose sides are parallel to the axis is
//! centred on its midline, and the centroid integrates the block's blurred edges whole, so
//! it is free of edge-interpolation bias. The row shifts, projected on +w, average to the
//! base displacement.

use super::image::Image;
use serde::{Deserialize, Serialize};

mod backdrop;
use backdrop::{
    background_beside, block_contrast_floor, edge_centre, pixel_noise_beside, uneven_backdrop,
};

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ClampGeometry {
    /// Unit vector of the rest axis in the image, clamp → tip.
    pub axis: [f64; 2],
    /// Unit vector of +w: the axis turned so that +w points to image +x when upright.
    pub w_dir: [f64; 2],
    /// The root (beam at the clamp face) in the setup frame.
    pub root: [f64; 2],
    /// Camera roll measured from the axis, degrees (0 when the beam stands upright).
    pub roll_deg: f64,
    /// The block the beam leaves, where one is in view: it gives the base motion and a
    /// measure of the axis. None for a root given as a hint with no block there (a clamp
    /// out of view, or a fixture such as a fork's base): the root is then fixed.
    pub block: Option<Block>,
    /// With no block (a fixed root), whether the backdrop beside the beam's first pixels
    /// is uneven, judged as a block's is ([`ClampGeometry::judge_backdrop_at_root`]).
    #[serde(default)]
    pub uneven_backdrop_at_root: bool,
}

/// A clamp block seen in the setup frame.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Block {
    pub half_width_px: f64,
    /// Depth of block below the face used for tracking, px.
    pub depth_px: f64,
    pub level: f32,
    pub background_level: f32,
    /// The image lines its centroids are taken along.
    pub scan: Scan,
    /// The backdrop beside the root spreads well beyond its pixel noise (folds, a
    /// gradient): each scan line's centre is then the midpoint of the block's two edges,
    /// each against a quadratic through the backdrop just outside it ([`edge_centre`]), not
    /// the contrast centroid against one line across the whole block.
    #[serde(default)]
    pub uneven_backdrop: bool,
    /// Reference midline position on each scan line (setup frame), keyed by line.
    #[serde(skip)]
    reference_rows: Vec<(i64, f64)>,
}

/// The image lines the block's centroids are taken along: rows where the rest axis is
/// nearer the image's vertical, columns where it is nearer its horizontal (a beam clamped
/// at the side of the frame). In scan coordinates (u along a scan line, v the line's
/// index) one body of code serves both: for columns, x and y swap, and a swap is its own
/// inverse.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Scan {
    Rows,
    Columns,
}

impl Scan {
    fn of_axis(axis: [f64; 2]) -> Scan {
        if axis[0].abs() > axis[1].abs() {
            Scan::Columns
        } else {
            Scan::Rows
        }
    }

    /// Image coordinates to scan coordinates, and back.
    fn to(self, p: [f64; 2]) -> [f64; 2] {
        match self {
            Scan::Rows => p,
            Scan::Columns => [p[1], p[0]],
        }
    }

    /// Scan line `v` from `u0` on, `out.len()` pixels, into `out`.
    fn line_into(self, img: &Image, u0: i64, v: i64, out: &mut [f32]) {
        match self {
            Scan::Rows => img.line_into((u0, v), (1, 0), out),
            Scan::Columns => img.line_into((v, u0), (0, 1), out),
        }
    }

    /// (extent along a scan line, number of scan lines)
    fn extent(self, img: &Image) -> (i64, i64) {
        match self {
            Scan::Rows => (img.width as i64, img.height as i64),
            Scan::Columns => (img.height as i64, img.width as i64),
        }
    }
}

/// The camera roll of a unit rest axis, degrees (0 when the beam stands upright).
pub fn roll_of_axis(a: [f64; 2]) -> f64 {
    (-a[0]).atan2(-a[1]).to_degrees()
}

/// The image's +w for a given axis: the axis turned a quarter turn so that an upright
/// beam (axis towards −y) has +w towards +x.
pub fn w_of_axis(a: [f64; 2]) -> [f64; 2] {
    [-a[1], a[0]]
}

fn normalize(v: [f64; 2]) -> [f64; 2] {
    let n = (v[0] * v[0] + v[1] * v[1]).sqrt();
    [v[0] / n, v[1] / n]
}

/// First crossing of `level` walking from `from` along `dir` in steps of 0.25 px, up to
/// `max` px: linear interpolation between the two samples around it.
fn crossing(img: &Image, from: [f64; 2], dir: [f64; 2], max: f64, level: f32) -> Option<f64> {
    let step = 0.25;
    let mut prev = img.bilinear(from[0], from[1]) - level;
    let mut t = 0.0;
    while t < max {
        let t1 = t + step;
        let (x, y) = (from[0] + t1 * dir[0], from[1] + t1 * dir[1]);
        if !img.inside(x, y, 1.0) {
            return None;
        }
        let v = img.bilinear(x, y) - level;
        if (prev <= 0.0) != (v <= 0.0) {
            return Some(t + step * (prev / (prev - v)) as f64);
        }
        prev = v;
        t = t1;
    }
    None
}

/// Total-least-squares line through points: (centroid, unit direction).
pub(crate) fn fit_line(pts: &[[f64; 2]]) -> Option<([f64; 2], [f64; 2])> {
    if pts.len() < 3 {
        return None;
    }
    let n = pts.len() as f64;
    let cx = pts.iter().map(|p| p[0]).sum::<f64>() / n;
    let cy = pts.iter().map(|p| p[1]).sum::<f64>() / n;
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in pts {
        let (dx, dy) = (p[0] - cx, p[1] - cy);
        sxx += dx * dx;
        sxy += dx * dy;
        syy += dy * dy;
    }
    let theta = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    Some(([cx, cy], [theta.cos(), theta.sin()]))
}

pub fn line_direction(pts: &[[f64; 2]]) -> Option<[f64; 2]> {
    fit_line(pts).map(|(_, d)| d)
}

/// Blocks shallower than this (px) are bars: their face gives the axis (the midline needs
/// 8 rows between 3 px below the face and 3 px above the far side).
const THIN_BAR_DEPTH_PX: f64 = 14.0;

#[derive(Debug, Clone, thiserror::Error)]
pub enum ClampError {
    #[error("no clamp found: {0}")]
    NotFound(String),
}

/// How far past the detected root end the block starts, px: the detected beam may stop
/// short of the face, so the walk goes on along `d` until the level leaves the background.
fn gap_to_block(img: &Image, root_end: [f64; 2], d: [f64; 2], bg: f32, contrast_floor: f32) -> f64 {
    let side = [-d[1], d[0]];
    let probe = |t: f64| -> f32 {
        let mut v: Vec<f32> = [-2.0, 0.0, 2.0]
            .iter()
            .map(|o| {
                img.bilinear(
                    root_end[0] + t * d[0] + o * side[0],
                    root_end[1] + t * d[1] + o * side[1],
                )
            })
            .collect();
        v.sort_by(|a, b| a.total_cmp(b));
        v[1]
    };
    let mut t = 2.0;
    while t < 100.0 {
        let (x, y) = (root_end[0] + t * d[0], root_end[1] + t * d[1]);
        if !img.inside(x, y, 3.0) {
            break;
        }
        if (probe(t) - bg).abs() > contrast_floor {
            return (t - 3.0).max(0.0);
        }
        t += 1.0;
    }
    0.0
}

/// Where the beam meets the face: near the clamp the beam leaves along the axis, so its
/// transverse offset is a + c h² (no linear term) in the height h above the face, fitted
/// over 2.5–16 px; the root is that offset on the face line (`centre_off` where the fit
/// has too few points).
fn root_on_face(
    beam: &[[f64; 2]],
    face_mid: [f64; 2],
    (face_c, face_dir): ([f64; 2], [f64; 2]),
    axis: [f64; 2],
    centre_off: f64,
) -> [f64; 2] {
    let w_dir = w_of_axis(axis);
    let mut m = nalgebra::Matrix2::<f64>::zeros();
    let mut v = nalgebra::Vector2::<f64>::zeros();
    for p in beam {
        let (dx, dy) = (p[0] - face_mid[0], p[1] - face_mid[1]);
        let h = dx * axis[0] + dy * axis[1];
        if (2.5..16.0).contains(&h) {
            let w = dx * w_dir[0] + dy * w_dir[1];
            let b = nalgebra::Vector2::new(1.0, h * h);
            m += b * b.transpose();
            v += b * w;
        }
    }
    let offset = m
        .try_inverse()
        .map(|inv| (inv * v)[0])
        .unwrap_or(centre_off);
    // the root on the face line at that transverse offset
    {
        let q = [
            face_mid[0] + offset * w_dir[0],
            face_mid[1] + offset * w_dir[1],
        ];
        // slide along the axis back onto the face line (q − face_c)·n = 0, n ⟂ face
        let n = [-face_dir[1], face_dir[0]];
        let dist = (q[0] - face_c[0]) * n[0] + (q[1] - face_c[1]) * n[1];
        let denom = axis[0] * n[0] + axis[1] * n[1];
        [q[0] - dist / denom * axis[0], q[1] - dist / denom * axis[1]]
    }
}

/// The block's half width and its centre's offset along `side` from `root_end`, from
/// mid-level crossings either side of a point inside it: 15 px in, so a tilted scan cannot
/// leave a deep block through its face before reaching a side; halfway through a thin bar
/// or plate, clear of its far edge, which the camera's roll tilts across the scan.
fn coarse_width(
    img: &Image,
    root_end: [f64; 2],
    d: [f64; 2],
    (block, bg): (f32, f32),
) -> Result<(f64, f64), ClampError> {
    let side = [-d[1], d[0]];
    let level = |t: f64| img.bilinear(root_end[0] + t * d[0], root_end[1] + t * d[1]);
    let in_block = |t: f64| (level(t) - block).abs() < (level(t) - bg).abs();
    let enter = (0..120).map(|i| i as f64 * 0.5).find(|&t| in_block(t));
    let leave = enter.and_then(|t0| {
        (0..120)
            .map(|i| t0 + i as f64 * 0.5)
            .find(|&t| !in_block(t))
    });
    let depth0 = match (enter, leave) {
        (Some(a), Some(b)) if b - a < 30.0 => 0.5 * (a + b),
        _ => 15.0,
    };
    let mid = 0.5 * (block + bg);
    let c0 = [root_end[0] + depth0 * d[0], root_end[1] + depth0 * d[1]];
    let left = crossing(img, c0, [-side[0], -side[1]], 250.0, mid);
    let right = crossing(img, c0, side, 250.0, mid);
    let (Some(l0), Some(r0)) = (left, right) else {
        return Err(ClampError::NotFound(
            "the block beyond the root has no side edges in view".into(),
        ));
    };
    let hw0 = 0.5 * (l0 + r0);
    if hw0 < 3.0 {
        return Err(ClampError::NotFound(format!(
            "the dark region beyond the root is only {:.1} px wide",
            2.0 * hw0
        )));
    }
    Ok((hw0, 0.5 * (r0 - l0)))
}

impl ClampGeometry {
    /// Finds the block beyond `root_end` (the beam's end point nearest the clamp), with
    /// `into_clamp` the beam's direction there pointing into the clamp, and `beam` the
    /// beam's points ordered from the root end.
    pub fn find(
        img: &Image,
        root_end: [f64; 2],
        into_clamp: [f64; 2],
        beam: &[[f64; 2]],
    ) -> Result<Self, ClampError> {
        let d = normalize(into_clamp);
        let side = [-d[1], d[0]];
        let (bg, spread) = background_beside(img, root_end, d);
        let noise = pixel_noise_beside(img, root_end, d);
        let contrast_floor = block_contrast_floor(noise, spread);
        let gap = gap_to_block(img, root_end, d, bg, contrast_floor);
        let root_end = [root_end[0] + gap * d[0], root_end[1] + gap * d[1]];
        let probe = |t: f64, o: f64| {
            img.bilinear(
                root_end[0] + t * d[0] + o * side[0],
                root_end[1] + t * d[1] + o * side[1],
            )
        };
        let mut inside: Vec<f32> = Vec::new();
        for t in [6.0, 8.0, 10.0] {
            for o in [-3.0, 0.0, 3.0] {
                inside.push(probe(t, o));
            }
        }
        inside.sort_by(|a, b| a.total_cmp(b));
        let block = inside[inside.len() / 2];
        if (block - bg).abs() < contrast_floor {
            // a floor set by the backdrop's spread (a folded or graded one) or by the
            // noise is not the block's fault: say which it was
            let contrast = (block - bg).abs();
            let why = if contrast_floor > 0.04 && contrast >= 0.04 {
                let asked = if contrast_floor <= 2.0 * spread {
                    format!("twice the background's spread beside the root (σ {spread:.3}, a folded or uneven backdrop?)")
                } else {
                    format!("8 times the pixel noise (σ {:.3})", noise.unwrap_or(spread))
                };
                format!(
                    "a contrast of {contrast:.2} against the background {bg:.2}, under the {contrast_floor:.2} that {asked} asks of a block"
                )
            } else {
                format!("level {block:.2}, too close to the background {bg:.2}")
            };
            return Err(ClampError::NotFound(format!(
                "the region beyond the beam's root end at ({:.0}, {:.0}) has {why}",
                root_end[0], root_end[1]
            )));
        }
        let mid = 0.5 * (block + bg);
        let (hw0, centre_off) = coarse_width(img, root_end, d, (block, bg))?;
        // the face: crossings walking from the beam's side into the block, off the beam
        let mut face_pts = Vec::new();
        for frac in [-0.75, -0.6, -0.45, -0.3, 0.3, 0.45, 0.6, 0.75] {
            let o = centre_off + frac * hw0;
            let start = [
                root_end[0] - 8.0 * d[0] + o * side[0],
                root_end[1] - 8.0 * d[1] + o * side[1],
            ];
            if let Some(t) = crossing(img, start, d, 40.0, mid) {
                face_pts.push([start[0] + t * d[0], start[1] + t * d[1]]);
            }
        }
        let Some((face_c, face_dir)) = fit_line(&face_pts) else {
            return Err(ClampError::NotFound(
                "no clamp face found at the beam's root".into(),
            ));
        };
        // the face is perpendicular to the rest axis: a first axis from the face itself
        let mut axis0 = [-face_dir[1], face_dir[0]];
        if axis0[0] * -d[0] + axis0[1] * -d[1] < 0.0 {
            axis0 = [-axis0[0], -axis0[1]];
        }
        // the face point under the block's centre
        let centre_pt = [
            root_end[0] + centre_off * side[0],
            root_end[1] + centre_off * side[1],
        ];
        let along_face =
            (centre_pt[0] - face_c[0]) * face_dir[0] + (centre_pt[1] - face_c[1]) * face_dir[1];
        let face_mid = [
            face_c[0] + along_face * face_dir[0],
            face_c[1] + along_face * face_dir[1],
        ];
        // block depth along the axis
        let depth_end = crossing(
            img,
            [face_mid[0] - 3.0 * axis0[0], face_mid[1] - 3.0 * axis0[1]],
            [-axis0[0], -axis0[1]],
            400.0,
            mid,
        )
        .map(|t| t + 3.0);
        let depth = depth_end.unwrap_or(60.0).clamp(6.0, 60.0);
        // side edges over the block's depth, scanned along the face
        let (mut lp, mut rp) = (Vec::new(), Vec::new());
        let mut t = 3.0;
        while t < depth - 3.0 {
            let c = [face_mid[0] - t * axis0[0], face_mid[1] - t * axis0[1]];
            if !img.inside(c[0], c[1], 2.0) {
                break;
            }
            if let Some(a) = crossing(img, c, [-face_dir[0], -face_dir[1]], hw0 + 12.0, mid) {
                lp.push([c[0] - a * face_dir[0], c[1] - a * face_dir[1]]);
            }
            if let Some(b) = crossing(img, c, face_dir, hw0 + 12.0, mid) {
                rp.push([c[0] + b * face_dir[0], c[1] + b * face_dir[1]]);
            }
            t += 1.0;
        }
        let (Some((lc, ld)), Some((rc, rd))) = (fit_line(&lp), fit_line(&rp)) else {
            return Err(ClampError::NotFound(
                "the clamp block's side edges could not be traced".into(),
            ));
        };
        // axis: mean of both edge directions, pointing away from the clamp
        let orient = |v: [f64; 2]| {
            if v[0] * axis0[0] + v[1] * axis0[1] < 0.0 {
                [-v[0], -v[1]]
            } else {
                v
            }
        };
        let (ld, rd) = (orient(ld), orient(rd));
        // A thin bar or plate has side edges only a few pixels long and too few rows for
        // its midline: its face, which spans its whole width, gives the axis instead.
        let axis = if depth < THIN_BAR_DEPTH_PX {
            axis0
        } else {
            normalize([ld[0] + rd[0], ld[1] + rd[1]])
        };
        let w_dir = w_of_axis(axis);
        let half_width = 0.5 * ((rc[0] - lc[0]) * w_dir[0] + (rc[1] - lc[1]) * w_dir[1]).abs();
        let root = root_on_face(beam, face_mid, (face_c, face_dir), axis, centre_off);
        let mut g = ClampGeometry {
            axis,
            w_dir,
            root,
            roll_deg: 0.0,
            block: Some(Block {
                half_width_px: half_width,
                depth_px: depth,
                level: block,
                background_level: bg,
                scan: Scan::of_axis(axis),
                uneven_backdrop: uneven_backdrop(noise, spread, (block - bg).abs()),
                reference_rows: Vec::new(),
            }),
            uneven_backdrop_at_root: false,
        };
        g.set_direction(axis);
        g.refine_axis_from_midline(img);
        let rows = g.row_centroids(img, 0.0);
        if rows.len() < 3 {
            return Err(ClampError::NotFound(
                "fewer than 3 image rows cross the clamp block".into(),
            ));
        }
        if let Some(b) = g.block.as_mut() {
            b.reference_rows = rows;
        }
        Ok(g)
    }

    /// A root with no block: given as a hint where the clamp is out of view or is not a
    /// block.
    pub fn fixed(root: [f64; 2], axis: [f64; 2]) -> Self {
        let mut g = ClampGeometry {
            axis,
            w_dir: w_of_axis(axis),
            root,
            roll_deg: 0.0,
            block: None,
            uneven_backdrop_at_root: false,
        };
        g.set_direction(normalize(axis));
        g
    }

    /// For a fixed root, judges the backdrop beside the beam's first pixels as a block's
    /// is judged beside its root (spread over pixel noise, and over a share of
    /// `line_contrast`, the beam's depth below the backdrop): behind a root given with no
    /// block in view (a clamp out of frame on a folded cloth), the line's centre is then
    /// taken against the backdrop's slope too. A block's own judgement is left as it is.
    pub fn judge_backdrop_at_root(&mut self, img: &Image, line_contrast: f32) {
        if self.block.is_some() {
            return;
        }
        let into_clamp = [-self.axis[0], -self.axis[1]];
        let noise = pixel_noise_beside(img, self.root, into_clamp);
        let (_, spread) = background_beside(img, self.root, into_clamp);
        self.uneven_backdrop_at_root = uneven_backdrop(noise, spread, line_contrast);
    }

    /// Refines the axis from the block's midline: row centroids lie on it exactly for any
    /// block symmetric about its midline, and they use the whole block area rather than
    /// two edges, so sampling and aliasing of the edges do not tilt it.
    fn refine_axis_from_midline(&mut self, img: &Image) {
        for _ in 0..2 {
            let rows = self.row_centroids(img, 0.0);
            if rows.len() < 8 {
                break;
            }
            let scan = self.scan();
            let pts: Vec<[f64; 2]> = rows.iter().map(|&(v, u)| scan.to([u, v as f64])).collect();
            if let Some(dir) = line_direction(&pts) {
                let dir = if dir[0] * self.axis[0] + dir[1] * self.axis[1] < 0.0 {
                    [-dir[0], -dir[1]]
                } else {
                    dir
                };
                self.set_direction(dir);
            }
        }
    }

    /// Whether the backdrop at the root is uneven: beside the block ([`Block::uneven_backdrop`]),
    /// or with no block, beside the beam's first pixels.
    pub fn uneven_backdrop(&self) -> bool {
        match &self.block {
            Some(b) => b.uneven_backdrop,
            None => self.uneven_backdrop_at_root,
        }
    }

    /// Takes `axis` (unit, clamp → tip) as the rest axis: +w and the roll follow from it.
    pub fn set_direction(&mut self, axis: [f64; 2]) {
        self.axis = axis;
        self.w_dir = w_of_axis(axis);
        self.roll_deg = roll_of_axis(axis);
    }

    /// Bounding box [xmin, ymin, xmax, ymax] of the pixels [`Self::row_centroids`] reads
    /// with the block displaced by `delta_px`.
    /// Without a block, the root alone.
    pub fn window(&self, delta_px: f64) -> [f64; 4] {
        let a = self.axis;
        let root = self.root_at(delta_px);
        let Some(block) = &self.block else {
            return [root[0], root[1], root[0], root[1]];
        };
        let scan = block.scan;
        let (a, w, root) = (scan.to(a), scan.to(self.w_dir), scan.to(root));
        let half = block.half_width_px / w[0].abs().max(0.2) + 12.0;
        let (t0, t1) = (3.0, (block.depth_px - 3.0).max(4.0));
        let (ya, yb) = (root[1] - t0 * a[1], root[1] - t1 * a[1]);
        let xm = |y: f64| root[0] - (root[1] - y) / a[1] * a[0];
        let (xa, xb) = (xm(ya), xm(yb));
        let lo = scan.to([xa.min(xb) - half, ya.min(yb)]);
        let hi = scan.to([xa.max(xb) + half, ya.max(yb)]);
        [lo[0], lo[1], hi[0], hi[1]]
    }

    fn scan(&self) -> Scan {
        self.block.as_ref().map_or(Scan::Rows, |b| b.scan)
    }

    /// Per scan line (image row, or column for a beam clamped at the side) through the
    /// block, the position of the contrast centroid along it, with the block predicted
    /// `delta_px` along +w from the setup frame; in scan coordinates.
    fn row_centroids(&self, img: &Image, delta_px: f64) -> Vec<(i64, f64)> {
        let Some(block) = &self.block else {
            return Vec::new();
        };
        let scan = block.scan;
        let a = scan.to(self.axis);
        let w = scan.to(self.w_dir);
        let root = scan.to([
            self.root[0] + delta_px * self.w_dir[0],
            self.root[1] + delta_px * self.w_dir[1],
        ]);
        let (extent_u, lines) = scan.extent(img);
        let sign = if block.level < block.background_level {
            1.0f64
        } else {
            -1.0
        };
        let cos = w[0].abs().max(0.2);
        let half = block.half_width_px / cos;
        let margin = 12.0;
        let mut out = Vec::new();
        let mut line = Vec::new();
        // rows whose midline point lies 3 px below the face to the tracked depth
        let (t0, t1) = (3.0, (block.depth_px - 3.0).max(4.0));
        let ya = root[1] - t0 * a[1];
        let yb = root[1] - t1 * a[1];
        let (ylo, yhi) = (ya.min(yb).ceil() as i64, ya.max(yb).floor() as i64);
        for y in ylo..=yhi {
            if y < 1 || y >= lines - 1 {
                continue;
            }
            // midline x at this row: root − λ a with root_y − λ a_y = y
            let lam = (root[1] - y as f64) / a[1];
            let xm = root[0] - lam * a[0];
            let (x0, x1) = (
                (xm - half - margin).floor() as i64,
                (xm + half + margin).ceil() as i64,
            );
            if x0 < 0 || x1 >= extent_u {
                continue;
            }
            line.resize((x1 - x0 + 1) as usize, 0.0);
            scan.line_into(img, x0, y, &mut line);
            if block.uneven_backdrop {
                if let Some(u) = edge_centre(&line, x0, (xm, half), block.level) {
                    out.push((y, u));
                }
                continue;
            }
            // background from the outer 6 px of each margin, as a straight line across
            // medians: a hot pixel in a margin must not tilt the row's background
            let med6 = |six: &[f32]| -> f64 {
                let mut v = [0.0f32; 6];
                v.copy_from_slice(six);
                v.sort_unstable_by(|a, b| a.total_cmp(b));
                0.5 * (v[2] + v[3]) as f64
            };
            let bl = med6(&line[..6]);
            let br = med6(&line[line.len() - 6..]);
            let (xl, xr) = (x0 as f64 + 2.5, x1 as f64 - 2.5);
            let (mut sw, mut swx) = (0.0, 0.0);
            for (x, &value) in (x0..=x1).zip(&line) {
                let bgx = bl + (br - bl) * (x as f64 - xl) / (xr - xl);
                let v = sign * (bgx - value as f64);
                sw += v;
                swx += v * x as f64;
            }
            if sw > 0.0 {
                out.push((y, swx / sw));
            }
        }
        out
    }

    /// The block midline's direction in one frame (block near `predicted_px`), from a line
    /// through its row centroids.
    pub fn midline_direction(&self, img: &Image, predicted_px: f64) -> Option<[f64; 2]> {
        self.midline_from_rows(&self.row_centroids(img, predicted_px))
    }

    /// The base displacement and the midline's direction in one frame from one pass over
    /// the block's rows (the tracker needs both for every frame).
    pub fn measure(&self, img: &Image, predicted_px: f64) -> (Option<f64>, Option<[f64; 2]>) {
        let rows = self.row_centroids(img, predicted_px);
        (self.base_from_rows(&rows), self.midline_from_rows(&rows))
    }

    fn midline_from_rows(&self, rows: &[(i64, f64)]) -> Option<[f64; 2]> {
        if rows.len() < 8 {
            return None;
        }
        let scan = self.scan();
        let pts: Vec<[f64; 2]> = rows.iter().map(|&(v, u)| scan.to([u, v as f64])).collect();
        let (c, dir) = fit_line(&pts)?;
        // refit without rows a hot pixel or dirt pulled off the line
        let resid: Vec<f64> = pts
            .iter()
            .map(|p| ((p[0] - c[0]) * -dir[1] + (p[1] - c[1]) * dir[0]).abs())
            .collect();
        let mut sorted = resid.clone();
        sorted.sort_by(|a, b| a.total_cmp(b));
        let cut = (4.0 * sorted[sorted.len() / 2]).max(0.05);
        let kept: Vec<[f64; 2]> = pts
            .iter()
            .zip(&resid)
            .filter(|(_, r)| **r <= cut)
            .map(|(p, _)| *p)
            .collect();
        let dir = line_direction(&kept).unwrap_or(dir);
        Some(if dir[0] * self.axis[0] + dir[1] * self.axis[1] < 0.0 {
            [-dir[0], -dir[1]]
        } else {
            dir
        })
    }

    /// Sets the axis to the mean of per-frame midline directions (the axis does not move,
    /// so averaging frames beats down each frame's noise) and re-references the rows on the
    /// setup frame `reference`.
    pub fn set_axis(&mut self, directions: &[[f64; 2]], reference: &Image) {
        if directions.is_empty() {
            return;
        }
        let (sx, sy) = directions
            .iter()
            .fold((0.0, 0.0), |a, d| (a.0 + d[0], a.1 + d[1]));
        let axis = normalize([sx, sy]);
        self.set_direction(axis);
        let rows = self.row_centroids(reference, 0.0);
        if let Some(b) = self.block.as_mut() {
            b.reference_rows = rows;
        }
    }

    /// Base displacement along +w (px) from the setup frame, measured in `img`, with the
    /// block expected near `predicted_px`.
    pub fn base_displacement(&self, img: &Image, predicted_px: f64) -> Option<f64> {
        self.base_from_rows(&self.row_centroids(img, predicted_px))
    }

    fn base_from_rows(&self, rows: &[(i64, f64)]) -> Option<f64> {
        let scan = self.scan();
        let (root, axis) = (scan.to(self.root), scan.to(self.axis));
        let mut shifts: Vec<f64> = Vec::with_capacity(rows.len());
        for &(y, x) in rows {
            // the midline's x at row y moves by Δ/cos(roll) when the block moves Δ along +w
            let lam = (root[1] - y as f64) / axis[1];
            let x_ref = root[0] - lam * axis[0];
            shifts.push(x - x_ref);
        }
        if shifts.len() < 3 {
            return None;
        }
        // the reference rows' own centroid offsets from the geometric midline
        let ref_offset = self.reference_offset();
        let mut v: Vec<f64> = shifts.iter().map(|s| s - ref_offset).collect();
        v.sort_by(|a, b| a.total_cmp(b));
        let med = v[v.len() / 2];
        let kept: Vec<f64> = v
            .iter()
            .copied()
            .filter(|s| (s - med).abs() < 1.0)
            .collect();
        let mean = kept.iter().sum::<f64>() / kept.len().max(1) as f64;
        // horizontal shift at fixed row → displacement along +w: Δ = Δx · (a_y … ) (= Δx cos roll)
        Some(mean * self.horizontal_to_w())
    }

    fn reference_offset(&self) -> f64 {
        let Some(block) = &self.block else {
            return 0.0;
        };
        let (root, axis) = (block.scan.to(self.root), block.scan.to(self.axis));
        let n = block.reference_rows.len().max(1) as f64;
        block
            .reference_rows
            .iter()
            .map(|(y, x)| {
                let lam = (root[1] - *y as f64) / axis[1];
                x - (root[0] - lam * axis[0])
            })
            .sum::<f64>()
            / n
    }

    /// A shift Δ along +w moves the midline's x at a fixed row by Δ/(w_x − w_y a_x/a_y).
    fn horizontal_to_w(&self) -> f64 {
        let scan = self.scan();
        let (a, w) = (scan.to(self.axis), scan.to(self.w_dir));
        w[0] - w[1] * a[0] / a[1]
    }

    /// Root at base displacement Δ (px along +w).
    pub fn root_at(&self, delta_px: f64) -> [f64; 2] {
        [
            self.root[0] + delta_px * self.w_dir[0],
            self.root[1] + delta_px * self.w_dir[1],
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn splitmix(i: u64) -> u64 {
        let mut z = i.wrapping_add(0x9e37_79b9_7f4a_7c15);
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// A camera rolled by `roll_deg`: a dark clamp block 60 px wide and 80 px deep below the
    /// root at (128, 280) (a 12 mm block at 0.15 mm/px), and a dark beam (Gaussian profile,
    /// σ 1 px) standing 240 px along the rolled axis, area-sampled 8 × 8 per pixel, with
    /// ±0.5 % of noise.
    fn rolled_scene(roll_deg: f64) -> Image<'static> {
        let (w, h) = (256, 380);
        let r = roll_deg.to_radians();
        let axis = [-r.sin(), -r.cos()];
        let wd = w_of_axis(axis);
        let root = [128.0, 280.0];
        let mut data = vec![0f32; w * h];
        for y in 0..h {
            for x in 0..w {
                let mut v = 0.0;
                for sy in 0..8 {
                    for sx in 0..8 {
                        let p = [
                            x as f64 + (sx as f64 + 0.5) / 8.0 - 0.5,
                            y as f64 + (sy as f64 + 0.5) / 8.0 - 0.5,
                        ];
                        let d = [p[0] - root[0], p[1] - root[1]];
                        let along = d[0] * axis[0] + d[1] * axis[1];
                        let across = d[0] * wd[0] + d[1] * wd[1];
                        v += if (-80.0..=0.0).contains(&along) && across.abs() <= 30.0 {
                            0.15
                        } else if (0.0..=240.0).contains(&along) {
                            0.8 - 0.5 * (-across * across / 2.0).exp()
                        } else {
                            0.8
                        };
                    }
                }
                // a little read noise: the detector's thresholds are set from it
                let noise = (splitmix((y * w + x) as u64) >> 40) as f64 / (1u64 << 24) as f64;
                let noise = (noise - 0.5) * 0.01;
                data[y * w + x] = (v / 64.0 + noise) as f32;
            }
        }
        Image::new(w, h, data)
    }

    /// One frame's block edges give the roll to about 0.01° (measured 0.0103°, 0.0012° and
    /// 0.0006° at 0°, 1.2° and −2.5°: edges along the pixel grid are the worst); averaging
    /// frames and the beam's own axis are what take it further.
    #[test]
    fn the_roll_of_the_block_is_measured_from_one_frame_to_two_hundredths_of_a_degree() {
        for roll in [0.0, 1.2, -2.5] {
            let img = rolled_scene(roll);
            // what setup hands over: the beam's end nearest the block, the direction into
            // the block, and the beam's points from that end
            let r = roll.to_radians();
            let axis = [-r.sin(), -r.cos()];
            let root = [128.0, 280.0];
            let beam: Vec<[f64; 2]> = (1..60)
                .map(|i| {
                    let s = 2.0 + 1.5 * i as f64;
                    [root[0] + s * axis[0], root[1] + s * axis[1]]
                })
                .collect();
            let end = [root[0] + 3.0 * axis[0], root[1] + 3.0 * axis[1]];
            let g = ClampGeometry::find(&img, end, [-axis[0], -axis[1]], &beam)
                .unwrap_or_else(|e| panic!("roll {roll}°: {e}"));
            assert!(
                (g.roll_deg - roll).abs() < 0.02,
                "roll {roll}°: measured {}°",
                g.roll_deg
            );
            // +w is the axis turned a quarter turn, towards image +x when upright
            assert!((g.w_dir[0] * g.axis[0] + g.w_dir[1] * g.axis[1]).abs() < 1e-12);
            assert!(g.w_dir[0] > 0.99);
            // the root at the block's face, on the beam
            let off = [g.root[0] - 128.0, g.root[1] - 280.0];
            let across = off[0] * r.cos() - off[1] * r.sin();
            assert!(across.abs() < 0.1, "roll {roll}°: root {:?}", g.root);
            // the midline measured in the frame agrees with the axis
            let m = g.midline_direction(&img, 0.0).expect("the block's midline");
            let diff = (m[0] * g.axis[1] - m[1] * g.axis[0]).asin().to_degrees();
            assert!(diff.abs() < 0.01, "midline {diff}° off the axis");
        }
    }
}
