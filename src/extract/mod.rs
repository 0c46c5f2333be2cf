//! The measurement core: footage in, per-frame centrelines and tip quantities out.
//!
//! Data flow for one file: a setup frame gives the polarity, the beam, the clamp block, the
//! rest axis and the root ([`clamp`]); frames are then tracked in a few contiguous chunks in
//! parallel (one decoder shared behind a lock, each chunk acquiring once by full-frame
//! detection and then searching only along the normals of the centreline predicted from
//! its previous frames, [`ridge`]); each frame's points become a centreline ([`centreline`]);
//! finally the scale (given, or inferred from the known length over all frames), the lab
//! frame relative to the moving clamp, the unwrapped tip rotation, quality and status turn
//! them into the records of DESIGN.md ([`crate::records`]).

pub mod canny;
pub mod centreline;
pub mod clamp;
pub mod files;
pub mod image;
pub mod ridge;

use crate::footage::{Frame, FrameSource};
use crate::records::{FrameRecord, FrameStatus, ShapeRecord, SHAPE_STATIONS};
use centreline::Curve;
use clamp::{ClampError, ClampGeometry};
use image::{Image, Kernels, Rect};
use rayon::prelude::*;
use ridge::{detect_all, Polarity};
use serde::Serialize;
use std::collections::VecDeque;
use std::f64::consts::TAU;
use std::sync::Mutex;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    Ridge,
    /// The reference paper's approach: Canny edges paired into a line, every frame anew.
    Canny,
    Auto,
}

#[derive(Debug, Clone, Serialize)]
pub struct ExtractOptions {
    pub method: Method,
    /// Recording rate where the footage has none (or to override it).
    pub fps: Option<f64>,
    pub mm_per_px: Option<f64>,
    /// Known beam length, for the tip at arc length L and for inferring the scale.
    pub length_mm: f64,
    /// Gaussian smoothing scale of the line detector, px.
    pub sigma_px: f64,
    /// Half-width of the search band around the prediction, px (grows with the motion).
    pub band_px: f64,
    /// Spacing of the search stations along the beam, px.
    pub station_px: f64,
    /// Chunks tracked in parallel (0: one per thread).
    pub chunks: usize,
}

impl Default for ExtractOptions {
    fn default() -> Self {
        ExtractOptions {
            method: Method::Ridge,
            fps: None,
            mm_per_px: None,
            length_mm: 81.5,
            sigma_px: 1.2,
            band_px: 4.0,
            station_px: 1.5,
            chunks: 0,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ExtractError {
    #[error(transparent)]
    Footage(#[from] crate::footage::FootageError),
    #[error("{path}: {0}", path = .1)]
    Clamp(ClampError, String),
    #[error(
        "{0}: no beam found in the first frames (no line longer than 40 px of either polarity)"
    )]
    NoBeam(String),
    #[error("{0}: the footage has no recording rate; give it with --fps (or in the manifest)")]
    NoRate(String),
    #[error("{0}: {1}")]
    Invalid(String, String),
}

/// What setup learned from the first frames.
#[derive(Debug, Clone, Serialize)]
pub struct Setup {
    pub frame: usize,
    pub polarity: Polarity,
    pub clamp: ClampGeometry,
    /// Noise floor of the line strength (robust σ), for quality.
    pub strength_noise: f64,
    pub beam_strength: f64,
    /// Full width at half depth of the beam's image across it, px (median along the beam).
    pub line_width_px: f64,
}

/// One tracked frame before the scale is known.
#[derive(Debug, Clone)]
pub struct Tracked {
    pub frame: usize,
    pub base_px: Option<f64>,
    /// Direction of the clamp block's midline in this frame.
    pub midline: Option<[f64; 2]>,
    pub curve: Option<Curve>,
    pub found_fraction: f64,
    pub median_strength: f64,
    pub acquired: bool,
}

#[derive(Debug, Clone, Serialize)]
pub struct ScaleReport {
    pub mm_per_px: f64,
    pub source: String,
    /// Relative spread (MAD / median) of the per-frame lengths it was inferred from.
    pub spread: Option<f64>,
    pub frames_used: usize,
}

#[derive(Debug, Clone)]
pub struct Extraction {
    pub setup: Setup,
    pub scale: ScaleReport,
    pub fps: f64,
    pub fps_source: String,
    pub frames: Vec<FrameRecord>,
    pub shapes: Vec<ShapeRecord>,
    /// Detected free-end arc length minus L, px, per frame (None where lost).
    pub end_minus_length_px: Vec<Option<f64>>,
    /// The beam's root in image pixels per frame (None where lost): with the clamp's axis
    /// and w directions and the scale, it maps a shape back onto the frame.
    pub root_px: Vec<(usize, Option<[f64; 2]>)>,
    pub seconds: f64,
    pub method_note: String,
    /// The detector scale used (auto may widen the one given).
    pub sigma_px: f64,
    /// The method that measured the frames (`auto` resolved).
    pub method_used: Method,
    /// Frames searched whole (the first of each decoder's run and every frame the track
    /// was lost on) rather than along the predicted line.
    pub reacquired_frames: usize,
}

fn union_find_components(map: &ridge::PointMap) -> Vec<Vec<usize>> {
    let n = map.points.len();
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    // Points within LINK_PX are linked, not only pixel neighbours: a thin, faint line
    // leaves gaps of a pixel or two where it crosses pixel boundaries.
    for i in 0..n {
        for j in map.near(map.points[i].p, LINK_PX) {
            let (ra, rb) = (find(&mut parent, i), find(&mut parent, j));
            if ra != rb {
                parent[ra] = rb;
            }
        }
    }
    let mut groups: std::collections::HashMap<usize, Vec<usize>> = std::collections::HashMap::new();
    for i in 0..n {
        let r = find(&mut parent, i);
        groups.entry(r).or_default().push(i);
    }
    groups.into_values().collect()
}

/// Frames mapped at a time by each decoder thread where the format allows it: enough to
/// make the mapping's cost vanish per frame, few enough that the resident set stays small.
const MAPPED_WINDOW_FRAMES: usize = 32;

/// Largest gap bridged between detected points of one line, px.
const LINK_PX: f64 = 3.5;

/// Geodesic end points of a component: farthest from an arbitrary point, then farthest
/// from that, along links between points within `LINK_PX`.
fn component_ends(map: &ridge::PointMap, comp: &[usize]) -> ([f64; 2], [f64; 2]) {
    let set: std::collections::HashSet<usize> = comp.iter().copied().collect();
    let bfs = |start: usize| -> usize {
        let mut seen = std::collections::HashSet::new();
        let mut q = VecDeque::new();
        q.push_back(start);
        seen.insert(start);
        let mut last = start;
        while let Some(i) = q.pop_front() {
            last = i;
            for j in map.near(map.points[i].p, LINK_PX) {
                if set.contains(&j) && seen.insert(j) {
                    q.push_back(j);
                }
            }
        }
        last
    };
    let a = bfs(comp[0]);
    let b = bfs(a);
    (map.points[a].p, map.points[b].p)
}

/// Finds the beam, its polarity and the clamp in one frame.
pub fn setup(img: &Image, k: &Kernels, frame: usize, path: &str) -> Result<Setup, ExtractError> {
    // a strict noise threshold first; dim, noisy footage needs a lower one
    let mut last = ExtractError::NoBeam(path.into());
    for k_mad in [10.0, 7.0, 5.0] {
        match setup_at(img, k, frame, path, k_mad) {
            Ok(s) => return Ok(s),
            Err(e) => {
                if !matches!(last, ExtractError::Clamp(..)) {
                    last = e
                }
            }
        }
    }
    Err(last)
}

fn setup_at(
    img: &Image,
    k: &Kernels,
    frame: usize,
    path: &str,
    k_mad: f64,
) -> Result<Setup, ExtractError> {
    // backlit (dark) beams are the common case: a long dark line with a clamp at one end
    // settles it without running the detector for the other polarity
    let mut best: Option<(usize, Setup)> = None;
    let mut last_err = ExtractError::NoBeam(path.into());
    for pol in [Polarity::Dark, Polarity::Bright] {
        match setup_polarity(img, k, frame, path, k_mad, pol) {
            Ok((len, s)) if len >= 150 => return Ok(s),
            Ok((len, s)) => {
                if best.as_ref().map(|b| len > b.0).unwrap_or(true) {
                    best = Some((len, s));
                }
            }
            // a clamp problem says more than "no line" from the other polarity
            Err(e) => {
                if !matches!(last_err, ExtractError::Clamp(..)) {
                    last_err = e
                }
            }
        }
    }
    best.map(|b| b.1).ok_or(last_err)
}

fn setup_polarity(
    img: &Image,
    k: &Kernels,
    frame: usize,
    path: &str,
    k_mad: f64,
    pol: Polarity,
) -> Result<(usize, Setup), ExtractError> {
    let map = ridge::detect_all_mad(img, k, pol, None, k_mad, |_, _| true);
    let Some(comp) = union_find_components(&map)
        .into_iter()
        .max_by_key(|c| c.len())
    else {
        return Err(ExtractError::NoBeam(path.into()));
    };
    let len = comp.len();
    if len < 40 {
        return Err(ExtractError::NoBeam(path.into()));
    }
    let (e1, e2) = component_ends(&map, &comp);
    let mut errors = Vec::new();
    let mut found: Option<(f32, ClampGeometry)> = None;
    for (end, other) in [(e1, e2), (e2, e1)] {
        // the beam's local direction at this end, from the points within 6 px of it (the
        // direction to the other end can be far off on a strongly bent beam)
        let near = map.near(end, 6.0);
        let (cx, cy) = near.iter().fold((0.0, 0.0), |a, &i| {
            (a.0 + map.points[i].p[0], a.1 + map.points[i].p[1])
        });
        let cnt = near.len().max(1) as f64;
        let mut dir0 = [cx / cnt - end[0], cy / cnt - end[1]];
        if dir0[0].hypot(dir0[1]) < 0.5 {
            dir0 = [other[0] - end[0], other[1] - end[1]];
        }
        let l = (dir0[0] * dir0[0] + dir0[1] * dir0[1]).sqrt();
        let chain = map.walk(end, [dir0[0] / l, dir0[1] / l], 4.0, 60.0);
        if chain.len() < 8 {
            continue;
        }
        let inner = chain[chain.len().min(12) - 1];
        let into = [end[0] - inner[0], end[1] - inner[1]];
        let il = (into[0] * into[0] + into[1] * into[1]).sqrt();
        match ClampGeometry::find(img, end, [into[0] / il, into[1] / il], &chain) {
            Ok(g) => {
                let contrast = (g.block_level - g.background_level).abs();
                if found.as_ref().map(|f| contrast > f.0).unwrap_or(true) {
                    found = Some((contrast, g));
                }
            }
            Err(e) => errors.push(e),
        }
    }
    let Some((_, clamp)) = found else {
        let e = errors.into_iter().next().unwrap_or(ClampError::NotFound(
            "no clamp at either end of the beam".into(),
        ));
        return Err(ExtractError::Clamp(e, path.into()));
    };
    let mut strengths: Vec<f64> = comp.iter().map(|&i| map.points[i].strength).collect();
    let beam_strength = median(&mut strengths).max(1e-6);
    let line_width_px = line_width(img, pol, &map, &comp, clamp.root);
    Ok((
        len,
        Setup {
            frame,
            polarity: pol,
            clamp,
            strength_noise: strength_noise(img, k, pol),
            beam_strength,
            line_width_px,
        },
    ))
}

/// Full width at half depth of the line across it (median over points spread along the
/// component, away from the clamp): what sets the detector's scale.
fn line_width(
    img: &Image,
    pol: Polarity,
    map: &ridge::PointMap,
    comp: &[usize],
    root: [f64; 2],
) -> f64 {
    let mut widths = Vec::new();
    let step = (comp.len() / 24).max(1);
    for &i in comp.iter().step_by(step) {
        let lp = map.points[i];
        if (lp.p[0] - root[0]).hypot(lp.p[1] - root[1]) < 40.0
            || !img.inside(lp.p[0], lp.p[1], 14.0)
        {
            continue;
        }
        let at =
            |d: f64| pol.sign() * img.bilinear(lp.p[0] + d * lp.n[0], lp.p[1] + d * lp.n[1]) as f64;
        let ds: Vec<f64> = (-48..=48).map(|j| j as f64 * 0.25).collect();
        let mut outer: Vec<f64> = ds
            .iter()
            .filter(|d| d.abs() >= 9.0)
            .map(|&d| at(d))
            .collect();
        let bg = median(&mut outer);
        let depth: Vec<f64> = ds.iter().map(|&d| bg - at(d)).collect();
        // the deepest point within 8 px (a wide bar's ridge points may sit at an edge)
        let (jm, &peak) = depth
            .iter()
            .enumerate()
            .filter(|(j, _)| ds[*j].abs() <= 8.0)
            .max_by(|a, b| a.1.total_cmp(b.1))
            .unwrap();
        if peak <= 0.0 {
            continue;
        }
        let half = 0.5 * peak;
        let cross = |range: &mut dyn Iterator<Item = usize>| -> Option<f64> {
            let mut prev = jm;
            for j in range {
                if depth[j] < half {
                    let f = (depth[prev] - half) / (depth[prev] - depth[j]).max(1e-12);
                    return Some(ds[prev] + f * (ds[j] - ds[prev]));
                }
                prev = j;
            }
            None
        };
        if let (Some(a), Some(b)) = (cross(&mut (0..jm).rev()), cross(&mut (jm + 1..ds.len()))) {
            widths.push(b - a);
        }
    }
    if widths.is_empty() {
        f64::NAN
    } else {
        median(&mut widths)
    }
}

/// Robust σ of the line strength over background pixels (a grid of samples).
fn strength_noise(img: &Image, k: &Kernels, pol: Polarity) -> f64 {
    let mut v = Vec::new();
    let step = (img.width.max(img.height) / 48).max(4);
    for y in (k.radius as usize..img.height - k.radius as usize).step_by(step) {
        for x in (k.radius as usize..img.width - k.radius as usize).step_by(step) {
            let j = image::Jet::at(img, k, x as i64, y as i64);
            let (l, _) = j.principal();
            v.push((l * pol.sign()).abs() * k.sigma * k.sigma);
        }
    }
    v.sort_by(|a, b| a.total_cmp(b));
    (v[v.len() / 2] * 1.4826).max(1e-6)
}

struct Tracker<'a> {
    setup: &'a Setup,
    opts: &'a ExtractOptions,
    k: Kernels,
    reach_px: f64,
    /// The beam's length in px where the scale is known; otherwise learnt as the longest
    /// recent detection. Predictions reach it: the beam is inextensible, and a tip that a
    /// frame's motion blur hid must still be searched for in the next.
    length_px: Option<f64>,
    recent_lengths: VecDeque<f64>,
    history: VecDeque<Vec<[f64; 2]>>,
    base: VecDeque<f64>,
}

fn extrapolate(h: &VecDeque<f64>) -> Option<f64> {
    match h.len() {
        0 => None,
        1 => Some(h[0]),
        2 => Some(2.0 * h[1] - h[0]),
        _ => {
            let n = h.len();
            Some(3.0 * h[n - 1] - 3.0 * h[n - 2] + h[n - 3])
        }
    }
}

impl<'a> Tracker<'a> {
    /// The centreline predicted for the next frame, relative to the root. Each frame's
    /// tangent angles at the stations are extrapolated in time (quadratically from three
    /// frames) and integrated from the root: length is kept and the shape cannot fold,
    /// which point-wise extrapolation of positions does at low frame rates.
    fn predicted(&self) -> Option<Prediction> {
        let n = self.history.len();
        if n == 0 {
            return None;
        }
        // Tangents as unit complex numbers: the quadratic extrapolation of the angles,
        // 3a − 3b + c, is the product t_a³ · conj(t_b)³ · t_c, which needs no angle, no
        // unwrapping and no trigonometry.
        let tangent = |c: &Vec<[f64; 2]>, i: usize| -> [f64; 2] {
            let d = [c[i + 1][0] - c[i][0], c[i + 1][1] - c[i][1]];
            let l = d[0].hypot(d[1]);
            if l > 0.0 {
                [d[0] / l, d[1] / l]
            } else {
                [1.0, 0.0]
            }
        };
        let mul = |a: [f64; 2], b: [f64; 2]| [a[0] * b[0] - a[1] * b[1], a[0] * b[1] + a[1] * b[0]];
        let conj = |a: [f64; 2]| [a[0], -a[1]];
        let cur = &self.history[n - 1];
        let segments = cur.len().saturating_sub(1);
        let m = self
            .history
            .iter()
            .map(|h| h.len().saturating_sub(1))
            .min()
            .unwrap();
        let step = self.opts.station_px;
        let mut pred = vec![[0.0, 0.0]];
        let mut motion = vec![0.0];
        let mut acceleration = vec![0.0];
        let mut p = [0.0, 0.0];
        for i in 0..segments {
            let a = tangent(cur, i);
            let dir = if i < m && n >= 3 {
                let (b, c) = (
                    conj(tangent(&self.history[n - 2], i)),
                    tangent(&self.history[n - 3], i),
                );
                let (a2, b2) = (mul(a, a), mul(b, b));
                mul(mul(mul(a2, a), mul(b2, b)), c)
            } else if i < m && n == 2 {
                mul(mul(a, a), conj(tangent(&self.history[0], i)))
            } else {
                a
            };
            p = [p[0] + step * dir[0], p[1] + step * dir[1]];
            pred.push(p);
            let prev = if n >= 2 && i + 1 < self.history[n - 2].len() {
                self.history[n - 2][i + 1]
            } else {
                self.history[n - 1][i + 1]
            };
            let now = self.history[n - 1][i + 1];
            motion.push(if n >= 2 {
                ((now[0] - prev[0]).powi(2) + (now[1] - prev[1]).powi(2)).sqrt()
            } else {
                3.0
            });
            // the station's acceleration per frame² : what a straight-line extrapolation
            // would miss by, and a bound on what the quadratic one misses
            let before =
                (n >= 3 && i + 1 < self.history[n - 3].len()).then(|| self.history[n - 3][i + 1]);
            acceleration.push(match before {
                Some(b) if i + 1 < self.history[n - 2].len() => ((now[0] - 2.0 * prev[0] + b[0])
                    .powi(2)
                    + (now[1] - 2.0 * prev[1] + b[1]).powi(2))
                .sqrt(),
                _ => f64::INFINITY,
            });
        }
        // reach the beam's length along the last predicted direction
        let target = self
            .length_px
            .or_else(|| self.recent_lengths.iter().copied().reduce(f64::max))
            .unwrap_or(0.0);
        let have = step * (pred.len() - 1) as f64;
        if pred.len() >= 3 && target > have {
            let k = pred.len();
            let (a, b) = (pred[k - 3], pred[k - 1]);
            let d = [(b[0] - a[0]) / (2.0 * step), (b[1] - a[1]) / (2.0 * step)];
            let extra = ((target - have) / step).ceil() as usize;
            let last_motion = *motion.last().unwrap();
            for j in 1..=extra {
                pred.push([b[0] + d[0] * step * j as f64, b[1] + d[1] * step * j as f64]);
                motion.push(last_motion + 0.5 * step * j as f64);
                acceleration.push(f64::INFINITY);
            }
        }
        Some(Prediction {
            points: pred,
            motion,
            acceleration,
        })
    }

    fn acquire(&self, img: &Image, root: [f64; 2]) -> Vec<[f64; 2]> {
        let axis = self.setup.clamp.axis;
        let r = self.reach_px;
        let (x0, y0) = (
            ((root[0] - r).floor().max(0.0)) as usize,
            ((root[1] - r).floor().max(0.0)) as usize,
        );
        let (x1, y1) = (
            ((root[0] + r).ceil() as usize).min(img.width - 1),
            ((root[1] + r).ceil() as usize).min(img.height - 1),
        );
        let crop = img.crop(x0, y0, x1 + 1, y1 + 1);
        let croot = [root[0] - x0 as f64, root[1] - y0 as f64];
        // the clamp is removed: only what lies beyond the root's face is searched
        let keep = |x: usize, y: usize| {
            let (dx, dy) = (x as f64 - croot[0], y as f64 - croot[1]);
            dx * axis[0] + dy * axis[1] > 1.5 && dx * dx + dy * dy < r * r
        };
        let map = if self.opts.method == Method::Canny {
            let empty = || ridge::PointMap {
                width: crop.width,
                height: crop.height,
                points: Vec::new(),
                at: vec![0; crop.width * crop.height],
            };
            canny::detect(
                &crop,
                &self.k,
                self.setup.polarity,
                &canny::EdgeSettings::default(),
                keep,
            )
            .unwrap_or_else(|_| empty())
        } else {
            detect_all(
                &crop,
                &self.k,
                self.setup.polarity,
                Some(0.35 * self.setup.beam_strength),
                keep,
            )
        };
        let start = [croot[0] + 1.0 * axis[0], croot[1] + 1.0 * axis[1]];
        let chain = map.walk(start, axis, 7.0, 2.0 * r);
        let chain: Vec<[f64; 2]> = if self.opts.method == Method::Canny {
            // Edge midpoints sit on a half-pixel grid and zigzag from one to the next; the
            // zigzag would lengthen the curve. Averaged over arc-length bins of a station.
            canny::bin_along(&chain[1..], 2.0 * self.opts.station_px.max(1.0))
        } else {
            chain[1..].to_vec()
        };
        chain
            .iter()
            .map(|p| [p[0] + x0 as f64, p[1] + y0 as f64])
            .collect()
    }

    fn track(
        &self,
        img: &Image,
        root: [f64; 2],
        prediction: &Prediction,
    ) -> (Vec<[f64; 2]>, f64, f64) {
        let (pred_rel, motion) = (&prediction.points[..], &prediction.motion[..]);
        img.prefetch_along(
            pred_rel.iter().map(|p| [p[0] + root[0], p[1] + root[1]]),
            self.k.radius + 2,
        );
        let step = self.opts.station_px;
        let pol = self.setup.polarity;
        let mut pts = Vec::new();
        let mut strengths = Vec::new();
        let (mut searched, mut found) = (0usize, 0usize);
        let n = pred_rel.len();
        if n < 3 {
            return (pts, 0.0, 0.0);
        }
        let abs = |p: [f64; 2]| [p[0] + root[0], p[1] + root[1]];
        let skip = (4.0 / step).ceil() as usize;
        let mut misses = 0;
        let mut i = skip;
        let mut last_dir = [0.0, 0.0];
        let mut extra: Vec<[f64; 2]> = Vec::new();
        loop {
            let (c, t) = if i < n {
                let a = pred_rel[i.saturating_sub(1)];
                let b = pred_rel[(i + 1).min(n - 1)];
                (abs(pred_rel[i]), [b[0] - a[0], b[1] - a[1]])
            } else {
                // beyond the prediction: continue along the last direction from the last point
                let Some(&lp) = pts.last() else { break };
                let j = extra.len() + 1;
                (
                    [
                        lp[0] + last_dir[0] * step * j as f64,
                        lp[1] + last_dir[1] * step * j as f64,
                    ],
                    last_dir,
                )
            };
            let tl = (t[0] * t[0] + t[1] * t[1]).sqrt();
            if tl < 1e-9 {
                break;
            }
            let nrm = [-t[1] / tl, t[0] / tl];
            let band = (self.opts.band_px + 0.6 * motion.get(i).copied().unwrap_or(3.0)).min(20.0);
            if i < n {
                searched += 1;
            }
            let band = if i < n { band } else { 2.0 };
            // a good prediction needs no coarse search: refine from it directly (Steger's
            // step moves up to two pixels), and search only where that fails
            let steady = prediction
                .acceleration
                .get(i)
                .copied()
                .unwrap_or(f64::INFINITY);
            let direct = if i < n && steady < 1.5 {
                ridge::refine(img, &self.k, pol, c).filter(|lp| {
                    let off = (lp.p[0] - c[0]) * nrm[0] + (lp.p[1] - c[1]) * nrm[1];
                    off.abs() <= 1.5
                })
            } else {
                None
            };
            let hit = direct
                .or_else(|| ridge::search_normal(img, &self.k, pol, c, nrm, band))
                .filter(|lp| {
                    if lp.strength
                        <= (0.12 * self.setup.beam_strength).max(3.0 * self.setup.strength_noise)
                    {
                        return false;
                    }
                    // every point must advance from the last one along the chain, or the
                    // search would turn round at the tip and run back along the beam
                    let Some(&prev) = pts.last() else { return true };
                    let (dx, dy) = (lp.p[0] - prev[0], lp.p[1] - prev[1]);
                    if last_dir == [0.0, 0.0] {
                        return true;
                    }
                    let ahead = dx * last_dir[0] + dy * last_dir[1];
                    let gap = if i >= n { extra.len() + 1 } else { misses + 1 };
                    ahead > 0.3 * step && (dx * dx + dy * dy).sqrt() < 2.5 * step * gap as f64
                });
            match hit {
                Some(lp) => {
                    if let Some(&prev) = pts.last() {
                        let (dx, dy) = (lp.p[0] - prev[0], lp.p[1] - prev[1]);
                        let d = (dx * dx + dy * dy).sqrt();
                        if d > 0.3 {
                            last_dir = [dx / d, dy / d];
                        }
                    }
                    pts.push(lp.p);
                    strengths.push(lp.strength);
                    if i < n {
                        found += 1;
                    } else {
                        extra.clear();
                    }
                    misses = 0;
                }
                _ => {
                    misses += 1;
                    if i >= n {
                        extra.push(c);
                        if misses >= 3 {
                            break;
                        }
                    }
                }
            }
            i += 1;
            if i > n + 40 {
                break;
            }
        }
        // drop points that jump against their neighbours (a station caught on another
        // part of the beam)
        let mut clean = Vec::with_capacity(pts.len());
        for j in 0..pts.len() {
            let ok = if j > 0 && j + 1 < pts.len() {
                let (a, b, c) = (pts[j - 1], pts[j], pts[j + 1]);
                let mx = [0.5 * (a[0] + c[0]), 0.5 * (a[1] + c[1])];
                ((b[0] - mx[0]).powi(2) + (b[1] - mx[1]).powi(2)).sqrt() < 1.5
            } else {
                true
            };
            if ok {
                clean.push(pts[j]);
            }
        }
        strengths.sort_by(|a, b| a.total_cmp(b));
        let med = strengths.get(strengths.len() / 2).copied().unwrap_or(0.0);
        (clean, found as f64 / searched.max(1) as f64, med)
    }

    /// What the next frame needs: the predicted centreline and the region of the frame
    /// that tracking it can touch (None: the whole frame, to search it afresh).
    fn plan(&self, width: usize, height: usize) -> Plan {
        let prediction = match self.opts.method {
            Method::Canny => None,
            _ => self.predicted(),
        };
        let region = prediction
            .as_ref()
            .and_then(|Prediction { points: pred, .. }| {
                let delta = extrapolate(&self.base).unwrap_or(0.0);
                let root = self.setup.clamp.root_at(delta);
                let mut b = [
                    f64::INFINITY,
                    f64::INFINITY,
                    f64::NEG_INFINITY,
                    f64::NEG_INFINITY,
                ];
                for p in pred {
                    let q = [root[0] + p[0], root[1] + p[1]];
                    b = [
                        b[0].min(q[0]),
                        b[1].min(q[1]),
                        b[2].max(q[0]),
                        b[3].max(q[1]),
                    ];
                }
                let tip = pred.last().map(|p| [root[0] + p[0], root[1] + p[1]])?;
                // the widest normal search (20 px), the detector's kernel, Steger's step and the
                // intensity profile across the line all fit in the margin; past the predicted tip
                // the search may run on for 40 stations
                let margin = 20.0 + self.k.radius as f64 + 12.0;
                let past_tip = 40.0 * self.opts.station_px + margin;
                let beam = Rect::around(b, margin, width, height).union(Rect::around(
                    [tip[0], tip[1], tip[0], tip[1]],
                    past_tip,
                    width,
                    height,
                ));
                let clamp = Rect::around(self.setup.clamp.window(delta), 16.0, width, height);
                let r = beam.union(clamp);
                (r.x1 > r.x0 && r.y1 > r.y0).then_some(r)
            });
        Plan { prediction, region }
    }

    /// Tracks one frame. With a partial image it returns None instead of a result where it
    /// needs the whole frame: to search the frame afresh, or because the line reached the
    /// edge of the decoded region.
    fn frame(&mut self, index: usize, img: &Image, plan: &Plan) -> Option<Tracked> {
        let clamp = &self.setup.clamp;
        let pred_base = extrapolate(&self.base).unwrap_or(0.0);
        let (base, midline) = clamp.measure(img, pred_base);
        let delta = base.unwrap_or(pred_base);
        let root = clamp.root_at(delta);
        let mut acquired = false;
        let (mut raw, mut frac, mut med) = (Vec::new(), 0.0, 0.0);
        if self.opts.method == Method::Canny {
            // Frame by frame, as the paper does: no prediction, no ridge refinement.
            raw = self.acquire(img, root);
            acquired = true;
            frac = if raw.len() > 8 { 1.0 } else { 0.0 };
            med = self.setup.beam_strength;
        } else if let Some(prediction) = &plan.prediction {
            (raw, frac, med) = self.track(img, root, prediction);
        }
        if frac < 0.7 && self.opts.method != Method::Canny && !img.is_whole() {
            return None;
        }
        if frac < 0.7 && self.opts.method != Method::Canny {
            raw = self.acquire(img, root);
            acquired = true;
            frac = if raw.len() > 8 { 1.0 } else { 0.0 };
            med = self.setup.beam_strength;
            // one tracking pass on the same frame with the acquired curve as prediction,
            // so acquired frames get the same station-wise refinement as tracked ones
            if let Some(c) = centreline::build(img, self.setup.polarity, root, &raw) {
                let rel: Vec<[f64; 2]> = c
                    .stations(self.opts.station_px)
                    .iter()
                    .map(|p| [p[0] - root[0], p[1] - root[1]])
                    .collect();
                // the same frame's detection: no motion to allow for
                let still = Prediction {
                    motion: vec![0.0; rel.len()],
                    acceleration: vec![0.0; rel.len()],
                    points: rel,
                };
                let (r2, f2, m2) = self.track(img, root, &still);
                if f2 >= 0.7 {
                    (raw, frac, med) = (r2, f2, m2);
                }
            }
        }
        let curve = centreline::build(img, self.setup.polarity, root, &raw);
        if !img.is_whole() {
            let margin = self.k.radius as f64 + 6.0;
            let cut = |p: &[f64; 2]| !img.clear_of_cut(p[0], p[1], margin);
            if raw.iter().any(cut) || curve.as_ref().is_some_and(|c| c.points.iter().any(cut)) {
                return None;
            }
        }
        if let Some(b) = base {
            self.base.push_back(b);
            if self.base.len() > 3 {
                self.base.pop_front();
            }
        }
        if let Some(c) = &curve {
            self.recent_lengths.push_back(c.end_s);
            if self.recent_lengths.len() > 30 {
                self.recent_lengths.pop_front();
            }
        }
        match &curve {
            Some(c) => {
                let rel: Vec<[f64; 2]> = c
                    .stations(self.opts.station_px)
                    .iter()
                    .map(|p| [p[0] - root[0], p[1] - root[1]])
                    .collect();
                self.history.push_back(rel);
                if self.history.len() > 3 {
                    self.history.pop_front();
                }
            }
            None => self.history.clear(),
        }
        Some(Tracked {
            frame: index,
            base_px: base,
            midline,
            curve,
            found_fraction: frac,
            median_strength: med,
            acquired,
        })
    }
}

/// The centreline expected in the next frame, relative to the root, with each station's
/// motion over the last frame and its acceleration (second difference over the last
/// three), px.
struct Prediction {
    points: Vec<[f64; 2]>,
    motion: Vec<f64>,
    acceleration: Vec<f64>,
}

struct Plan {
    prediction: Option<Prediction>,
    region: Option<Rect>,
}

/// The tangent's angle at the last station from the rest axis towards +w, radians,
/// followed continuously from the clamp; stations as in the shapes file ([w, u] / L).
fn tangent_turn(stations: &[[f64; 2]]) -> f64 {
    let n = stations.len();
    let mut angle = 0.0;
    for k in 1..n {
        let s = |j: usize| j as f64 / (n - 1) as f64;
        let (a, b) = (stations[k - 1], stations[k]);
        // x = s + u along the axis, w across it
        let dx = (s(k) + b[1]) - (s(k - 1) + a[1]);
        let dw = b[0] - a[0];
        if dx == 0.0 && dw == 0.0 {
            continue;
        }
        let seg = dw.atan2(dx);
        angle = seg + TAU * ((angle - seg) / TAU).round();
    }
    angle
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    if v.is_empty() {
        f64::NAN
    } else {
        v[v.len() / 2]
    }
}

/// Centre of the base oscillation: the offset of a least-squares sinusoid at the dominant
/// frequency (a plain mean is biased by a fraction of a cycle), or the mean when the
/// motion is not periodic enough to fit.
fn base_centre(t: &[f64], b: &[f64]) -> f64 {
    let n = b.len();
    let mean = b.iter().sum::<f64>() / n.max(1) as f64;
    if n < 8 {
        return mean;
    }
    let span = t[n - 1] - t[0];
    // Frequencies from half a cycle over the record to 40 Hz, 0.3 % apart, scanned on at
    // most ~800 of the samples (enough to tell the dominant one); the best few are then
    // fitted on all of them.
    let ratio = 1.003f64;
    let f_lo = 0.5 / span.max(1e-9);
    let steps = ((40.0 / f_lo).ln() / ratio.ln()).ceil().max(0.0) as i64;
    let stride = n.div_ceil(800).max(1);
    let (ts, bs): (Vec<f64>, Vec<f64>) = t
        .iter()
        .zip(b)
        .step_by(stride)
        .map(|(a, b)| (*a, *b))
        .unzip();
    let scan = |k: i64, t: &[f64], b: &[f64]| sinusoid_fit(f_lo * ratio.powi(k as i32), t, b);
    let coarse = (0..steps)
        .filter_map(|k| scan(k, &ts, &bs).map(|fit| (fit.0, k)))
        .min_by(|a, b| a.0.total_cmp(&b.0));
    let Some((_, k_best)) = coarse else {
        return mean;
    };
    let best = (k_best - 3..=k_best + 3)
        .filter(|k| (0..steps).contains(k))
        .filter_map(|k| scan(k, t, b))
        .min_by(|a, b| a.0.total_cmp(&b.0));
    let var: f64 = b.iter().map(|v| (v - mean).powi(2)).sum();
    match best {
        Some((res, offset)) if res < 0.05 * var => offset,
        _ => mean,
    }
}

/// Least-squares b ≈ p sin ωt + q cos ωt + offset at frequency `f_hz`: (residual sum of
/// squares, offset). The sines come from a rotation where samples are evenly spaced (to
/// within rounding of the times), taken afresh every 256 samples and after every gap.
fn sinusoid_fit(f_hz: f64, t: &[f64], b: &[f64]) -> Option<(f64, f64)> {
    let w = 2.0 * std::f64::consts::PI * f_hz;
    let mut m = nalgebra::Matrix3::zeros();
    let mut r = nalgebra::Vector3::zeros();
    let mut sc: Vec<(f64, f64)> = Vec::with_capacity(t.len());
    let (mut s, mut c) = (w * t[0]).sin_cos();
    let mut rot = (0.0, 1.0, f64::NAN); // (sin, cos) of the step, and the step
    for (i, (ti, bi)) in t.iter().zip(b).enumerate() {
        if i > 0 {
            let dt = ti - t[i - 1];
            if i % 256 != 0 && (dt - rot.2).abs() <= 1e-9 * dt.abs() {
                (s, c) = (s * rot.1 + c * rot.0, c * rot.1 - s * rot.0);
            } else {
                (s, c) = (w * ti).sin_cos();
                let (rs, rc) = (w * dt).sin_cos();
                rot = (rs, rc, dt);
            }
        }
        sc.push((s, c));
        let v = nalgebra::Vector3::new(s, c, 1.0);
        m += v * v.transpose();
        r += v * *bi;
    }
    let coef = m.try_inverse()? * r;
    let res = sc
        .iter()
        .zip(b)
        .map(|((s, c), bi)| (bi - coef[0] * s - coef[1] * c - coef[2]).powi(2))
        .sum();
    Some((res, coef[2]))
}

/// Runs the whole extraction on one source.
pub fn extract(
    src: Box<dyn FrameSource>,
    opts: &ExtractOptions,
    mut progress: impl FnMut(usize, usize) + Send,
) -> Result<Extraction, ExtractError> {
    let started = std::time::Instant::now();
    let path = src.info().path.display().to_string();
    let mut src = src;
    let (fps, fps_source) = match (opts.fps, src.info().recording_rate_hz) {
        (Some(f), _) => {
            src.set_recording_rate(f);
            (f, "given (--fps)".to_string())
        }
        (None, Some(r)) => (
            r,
            src.info()
                .sources
                .get("recording_rate_hz")
                .cloned()
                .unwrap_or_else(|| "header".into()),
        ),
        (None, None) => return Err(ExtractError::NoRate(path)),
    };
    if !(opts.length_mm > 0.0 && opts.length_mm.is_finite()) {
        return Err(ExtractError::Invalid(
            path,
            format!("beam length {} mm must be positive", opts.length_mm),
        ));
    }
    let bounded = |name: &str, v: f64, lo: f64, hi: f64| {
        if (lo..=hi).contains(&v) {
            Ok(())
        } else {
            Err(ExtractError::Invalid(
                path.clone(),
                format!("{name} {v} px must lie in [{lo}, {hi}] px"),
            ))
        }
    };
    bounded(
        "detector scale --sigma-px",
        opts.sigma_px,
        0.3,
        image::MAX_SIGMA_PX,
    )?;
    bounded("search band --band-px", opts.band_px, 0.5, 50.0)?;
    bounded("station spacing --station-px", opts.station_px, 0.25, 20.0)?;
    if let Some(s) = opts.mm_per_px {
        if !(s > 0.0 && s.is_finite()) {
            return Err(ExtractError::Invalid(
                path,
                format!("scale {s} mm/px must be positive"),
            ));
        }
    }
    let frames = src.info().frames;
    let shutter_s = src.info().shutter_s;
    // setup on the first frame with a beam and a clamp; `auto` tries larger scales where
    // the default finds none (a beam imaged as a wide band shows the default two edges)
    let scales: Vec<f64> = if opts.method == Method::Auto {
        [opts.sigma_px, 2.5 * opts.sigma_px, 4.0 * opts.sigma_px]
            .into_iter()
            .map(|s| s.min(image::MAX_SIGMA_PX))
            .collect()
    } else {
        vec![opts.sigma_px]
    };
    let mut setup_result = None;
    let mut last_err = None;
    let mut k = Kernels::new(opts.sigma_px);
    'scales: for &sigma in &scales {
        k = Kernels::new(sigma);
        for i in 0..frames.min(5) {
            let frame = src.read_frame(i)?;
            let img = Image::from_frame(&frame);
            match setup(&img, &k, i, &path) {
                Ok(s) => {
                    setup_result = Some(s);
                    break 'scales;
                }
                // the first scale's error is the one worth reporting
                Err(e) => {
                    if last_err.is_none() {
                        last_err = Some(e)
                    }
                }
            }
        }
    }
    let Some(mut su) = setup_result else {
        return Err(last_err.unwrap_or(ExtractError::NoBeam(path)));
    };
    // `auto`: the ridge detector sees a bar of width W as one line only when σ ≥ W/(2√3);
    // a beam imaged wider than the default scale allows gets a larger σ (and the setup is
    // redone with it). Canny is chosen only for a line too faint for the ridge tracker:
    // everywhere else it is several times less exact and slower (bench/extract.json).
    let mut sigma_px = k.sigma;
    let needed = 1.15 * su.line_width_px / (2.0 * 3f64.sqrt());
    // Below this line SNR the ridge tracker loses the line (moderate scene, 10 DN of read
    // noise: 28 px off), while canny's whole-frame edges still measure it to 0.2 px
    // (bench/boundaries.json); above it ridge is the more exact by several times.
    const AUTO_CANNY_BELOW_SNR: f64 = 5.0;
    let line_snr = su.beam_strength / su.strength_noise;
    let mut method_used = match opts.method {
        Method::Canny => Method::Canny,
        _ => Method::Ridge,
    };
    let method_note = match opts.method {
        Method::Auto if line_snr < AUTO_CANNY_BELOW_SNR => {
            method_used = Method::Canny;
            format!(
                "auto chose canny: the line's signal-to-noise ratio is {line_snr:.1}, below {AUTO_CANNY_BELOW_SNR}, where the ridge tracker loses the line and canny still measures it to about 0.2 px"
            )
        }
        Method::Ridge => "ridge: Steger line detector tracked along predicted normals".to_string(),
        Method::Canny => "canny: OpenCV Canny edges (Gaussian-derivative gradients), the line's two edges paired into midpoints, every frame anew".to_string(),
        Method::Auto if needed > sigma_px => {
            sigma_px = needed.min(image::MAX_SIGMA_PX);
            k = Kernels::new(sigma_px);
            let frame = src.read_frame(su.frame)?;
            su = setup(&Image::from_frame(&frame), &k, su.frame, &path)?;
            format!(
                "auto chose ridge at sigma = {sigma_px:.2} px: the beam images as a band {:.1} px wide (full width at half depth), too wide for the default sigma = {:.2} px to see as one line",
                su.line_width_px, opts.sigma_px
            )
        }
        Method::Auto if sigma_px > opts.sigma_px => format!(
            "auto chose ridge at sigma = {sigma_px:.2} px: no beam with a clamp was found at the default sigma = {:.2} px, and the beam images as a band {:.1} px wide (full width at half depth), which this scale sees as one line",
            opts.sigma_px, su.line_width_px
        ),
        Method::Auto => format!(
            "auto chose ridge at sigma = {sigma_px:.2} px: the beam images as a line {:.1} px wide (full width at half depth), which the ridge detector is built for; canny measured several times less exact on such lines",
            su.line_width_px
        ),
    };
    // The rest axis from the clamp's midline, averaged over up to 64 frames spread over the
    // recording; the block is followed from frame to frame so each frame's window is right.
    let (width, height) = (src.info().width, src.info().height);
    {
        let reference_frame = src.read_frame(su.frame)?;
        let reference = Image::from_frame(&reference_frame);
        let mut frame = reference_frame.clone();
        let step = (frames / 64).max(1);
        let mut dirs = Vec::new();
        let mut delta = 0.0;
        for i in (0..frames).step_by(step).take(64) {
            // only the block is looked at: its window, grown by what the three steps below
            // can follow it (each reaches at most the window's own half width further)
            let travel = 3.0 * (su.clamp.block_half_width_px + 12.0);
            let mut b = su.clamp.window(delta);
            b = [b[0] - travel, b[1] - travel, b[2] + travel, b[3] + travel];
            let r = Rect::around(b, 4.0, width, height);
            let r = if r.x1 > r.x0 && r.y1 > r.y0 {
                r
            } else {
                Rect::full(width, height)
            };
            src.read_rows_into(i, r.y0..r.y1, &mut frame)?;
            let img = Image::view(&frame, r);
            // follow the block in small steps: frames may be far apart in time
            for _ in 0..3 {
                if let Some(d) = su.clamp.base_displacement(&img, delta) {
                    delta = d;
                }
            }
            if let Some(d) = su.clamp.midline_direction(&img, delta) {
                dirs.push(d);
            }
        }
        su.clamp.set_axis(&dirs, &reference);
    }
    let (w, h) = (width as f64, height as f64);
    let reach_px = match opts.mm_per_px {
        Some(s) => 1.15 * opts.length_mm / s,
        None => (w * w + h * h).sqrt(),
    };
    let used_opts = ExtractOptions {
        method: method_used,
        ..opts.clone()
    };
    let opts = &used_opts;
    let threads = rayon::current_num_threads().max(1);
    let chunks = if opts.chunks > 0 {
        opts.chunks
    } else {
        threads.min((frames / 150).max(1))
    };
    let per = frames.div_ceil(chunks);
    let shared = Mutex::new(src);
    let done = std::sync::atomic::AtomicUsize::new(0);
    let progress = Mutex::new(&mut progress);
    let results: Vec<Result<Vec<Tracked>, ExtractError>> = (0..chunks)
        .into_par_iter()
        .map(|c| {
            let mut tr = Tracker {
                setup: &su,
                opts,
                k: k.clone(),
                reach_px,
                length_px: opts.mm_per_px.map(|s| opts.length_mm / s),
                recent_lengths: VecDeque::new(),
                history: VecDeque::new(),
                base: VecDeque::new(),
            };
            let mut out = Vec::new();
            // one frame and one image buffer per decoder thread, reused: only the region
            // the prediction needs is read and converted
            let report_done = || {
                let d = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                if d.is_multiple_of(64) || d == frames {
                    (progress.lock().unwrap())(d, frames);
                }
            };
            let mut frame = Frame {
                index: 0,
                time_s: None,
                width: 0,
                height: 0,
                bit_depth: 8,
                pixels: crate::footage::Pixels::U8(Vec::new()),
            };
            let own = c * per..((c + 1) * per).min(frames);
            // formats whose frames are 8-bit pixels on disk are read in place from a
            // mapped window of frames, with nothing copied
            let mut window: Option<crate::footage::MappedFrames> = None;
            for i in own.clone() {
                let plan = tr.plan(width, height);
                if !window.as_ref().is_some_and(|w| w.frames().contains(&i)) {
                    // the old window goes before the next is mapped
                    drop(window.take());
                    let next = i..(i + MAPPED_WINDOW_FRAMES).min(own.end);
                    window = shared.lock().unwrap().map_frames(next).transpose()?;
                }
                if let Some((w, px)) = window.as_ref().and_then(|w| Some((w, w.pixels(i)?))) {
                    let img = Image::from_u8(w.width, w.height, w.bit_depth, px);
                    let tracked = tr
                        .frame(i, &img, &plan)
                        .expect("a whole frame is always tracked");
                    out.push(tracked);
                    report_done();
                    continue;
                }
                let mut tracked = None;
                if let Some(r) = plan.region {
                    shared
                        .lock()
                        .unwrap()
                        .read_rows_into(i, r.y0..r.y1, &mut frame)?;
                    tracked = tr.frame(i, &Image::view(&frame, r), &plan);
                }
                let tracked = match tracked {
                    Some(t) => t,
                    None => {
                        shared
                            .lock()
                            .unwrap()
                            .read_rows_into(i, 0..height, &mut frame)?;
                        tr.frame(i, &Image::from_frame(&frame), &plan)
                            .expect("a whole frame is always tracked")
                    }
                };
                out.push(tracked);
                report_done();
            }
            Ok(out)
        })
        .collect();
    let mut tracked = Vec::with_capacity(frames);
    for r in results {
        tracked.extend(r?);
    }
    let reacquired_frames = tracked.iter().filter(|t| t.acquired).count();
    // scale
    let l_mm = opts.length_mm;
    let scale = match opts.mm_per_px {
        Some(s) => ScaleReport {
            mm_per_px: s,
            source: "given (--mm-per-px)".into(),
            spread: None,
            frames_used: 0,
        },
        None => {
            let mut lens: Vec<f64> = tracked
                .iter()
                .filter_map(|t| t.curve.as_ref().map(|c| c.end_s))
                .collect();
            if lens.is_empty() {
                return Err(ExtractError::NoBeam(path));
            }
            // the upper quartile: motion blur hides a moving tip and shortens detections,
            // while frames near the turning points, where the tip is nearly still, are right
            lens.sort_by(|a, b| a.total_cmp(b));
            let med = lens[(3 * lens.len()) / 4];
            let mut dev: Vec<f64> = lens.iter().map(|l| (l - med).abs()).collect();
            let mad = median(&mut dev);
            ScaleReport {
                mm_per_px: l_mm / med,
                source: format!("inferred from the beam length {l_mm} mm and the upper-quartile detected length {med:.2} px"),
                spread: Some(1.4826 * mad / med),
                frames_used: lens.len(),
            }
        }
    };
    let s_mm = scale.mm_per_px;
    let l_px = l_mm / s_mm;
    // the rest axis from every frame's clamp midline: the axis does not move, and a
    // sample of 64 frames left it 0.01° off (0.1 px at the tip)
    let dirs: Vec<[f64; 2]> = tracked.iter().filter_map(|t| t.midline).collect();
    if dirs.len() >= 8 {
        let (sx, sy) = dirs
            .iter()
            .fold((0.0, 0.0), |a, d| (a.0 + d[0], a.1 + d[1]));
        let n = (sx * sx + sy * sy).sqrt();
        let axis = [sx / n, sy / n];
        su.clamp.axis = axis;
        su.clamp.w_dir = clamp::w_of_axis(axis);
        su.clamp.roll_deg = (-axis[0]).atan2(-axis[1]).to_degrees();
    }
    let clamp = &su.clamp;
    // base centre
    let tb: Vec<(f64, f64)> = tracked
        .iter()
        .filter_map(|t| t.base_px.map(|b| (t.frame as f64 / fps, b)))
        .collect();
    let (tt, bb): (Vec<f64>, Vec<f64>) = tb.iter().copied().unzip();
    let centre = base_centre(&tt, &bb);
    // the root's transverse position, corrected by the clamp condition (median over frames)
    let mut offsets: Vec<f64> = tracked
        .iter()
        .filter_map(|t| t.curve.as_ref()?.root_offset(clamp.axis, clamp.w_dir))
        .collect();
    let root_offset = if offsets.len() >= 3 {
        median(&mut offsets)
    } else {
        0.0
    };
    let mut records = Vec::with_capacity(frames);
    let mut shapes = Vec::with_capacity(frames);
    let mut end_minus = Vec::with_capacity(frames);
    let mut root_px = Vec::with_capacity(frames);
    // Motion smear at the tip, px: the tip's image speed (central difference over the
    // neighbouring frames) times the exposure. A tip smeared over many pixels images as a
    // faint band whose centre the detector finds only roughly, though it is still seen
    // whole; unknown where the footage does not record its shutter.
    let tips: Vec<Option<[f64; 2]>> = tracked
        .iter()
        .map(|t| t.curve.as_ref().map(|c| c.at(l_px)))
        .collect();
    let smear_px = |i: usize| -> Option<f64> {
        let shutter = shutter_s?;
        let at = |j: usize| tips.get(j).copied().flatten();
        let (a, b, span) = match (i.checked_sub(1).and_then(at), at(i), at(i + 1)) {
            (Some(a), _, Some(b)) => (a, b, 2.0),
            (Some(a), Some(b), None) | (None, Some(a), Some(b)) => (a, b, 1.0),
            _ => return None,
        };
        let per_frame = (b[0] - a[0]).hypot(b[1] - a[1]) / span;
        Some(per_frame * fps * shutter)
    };
    // A line wider than the detector sees as one (Steger: a bar of width W is one line
    // for σ ≥ W/(2√3)) is found with a bias that grows with its width: measured, W = 0.75
    // of the limit keeps 0.024 px, 0.98 of it gives 0.071 px. Every frame says so; `auto`
    // widens σ instead.
    let width_ratio = su.line_width_px / (2.0 * 3f64.sqrt() * k.sigma);
    let q_width = if opts.method == Method::Canny {
        1.0
    } else {
        (1.0 - (width_ratio - 0.8) / 0.2).clamp(0.0, 1.0)
    };
    for (ti, t) in tracked.iter().enumerate() {
        let time = t.frame as f64 / fps;
        let base_mm = t.base_px.map(|b| (b - centre) * s_mm);
        let Some(c) = &t.curve else {
            records.push(FrameRecord {
                frame: t.frame,
                t_s: time,
                base_mm,
                tip_w_mm: None,
                tip_u_mm: None,
                tip_rot_deg: None,
                length_mm: None,
                quality: 0.0,
                status: FrameStatus::Lost,
            });
            end_minus.push(None);
            root_px.push((t.frame, None));
            continue;
        };
        let root = [
            c.points[0][0] + root_offset * clamp.w_dir[0],
            c.points[0][1] + root_offset * clamp.w_dir[1],
        ];
        root_px.push((t.frame, Some(root)));
        let mut c = c.clone();
        c.points[0] = root;
        let c = &c;
        let lab = |p: [f64; 2]| {
            let d = [p[0] - root[0], p[1] - root[1]];
            (
                d[0] * clamp.axis[0] + d[1] * clamp.axis[1],
                d[0] * clamp.w_dir[0] + d[1] * clamp.w_dir[1],
            )
        };
        let mut st = Vec::with_capacity(SHAPE_STATIONS);
        for kk in 0..SHAPE_STATIONS {
            let s = kk as f64 / (SHAPE_STATIONS - 1) as f64 * l_px;
            let (x, wv) = lab(c.at(s));
            st.push([wv / l_px, (x - s) / l_px]);
        }
        let dir = c.direction_between(0.95 * l_px, l_px);
        let mut rot = (dir[0] * clamp.w_dir[0] + dir[1] * clamp.w_dir[1])
            .atan2(dir[0] * clamp.axis[0] + dir[1] * clamp.axis[1]);
        // The turn is counted along the beam, not in time: the tangent is 0 at the clamp
        // and turns by far less than half a turn between stations, so following it
        // station by station gives the tip's rotation past ±180° in every frame, also in
        // a recording that starts curled.
        let along = tangent_turn(&st);
        rot += TAU * ((along - rot) / TAU).round();
        let dev = c.end_s - l_px;
        let snr = t.median_strength / su.strength_noise;
        let q_found = ((t.found_fraction - 0.85) / 0.1).clamp(0.0, 1.0);
        let q_res = (1.0 - (c.residual_px - 0.15) / 0.35).clamp(0.0, 1.0);
        let q_len = (1.0 - (dev.abs() - 1.5) / 2.0).clamp(0.0, 1.0);
        // each method's own accuracy degrades at its own noise level (bench/boundaries.json):
        // ridge past its 0.05 px below SNR 9, canny past its 0.25 px below SNR 4
        let q_snr = match opts.method {
            Method::Canny => ((snr - 2.5) / 2.0).clamp(0.0, 1.0),
            _ => ((snr - 4.0) / 6.0).clamp(0.0, 1.0),
        };
        // how far the tip at arc length L lies past the last detected point: normally the
        // end trim (3.5 px) plus a station; long where motion blur hid the tip
        let extrapolated = l_px - c.s.last().copied().unwrap_or(0.0);
        let q_tip = (1.0 - (extrapolated - 6.0) / 8.0).clamp(0.0, 1.0);
        // A smear past about 5.4 σ is wider than the detector sees as one line (Steger's
        // limit for a bar is 2√3 σ ≈ 3.5 σ; the smear's profile is soft-edged): measured,
        // tips smeared 5.9 px at σ = 1.2 px stay within 0.7 px, 6.9 px ones miss by 1.5 px.
        let q_smear = smear_px(ti)
            .map(|m| (1.0 - (m / k.sigma - 4.6) / 1.6).clamp(0.0, 1.0))
            .unwrap_or(1.0);
        let quality = q_found
            .min(q_width)
            .min(q_res)
            .min(q_len)
            .min(q_snr)
            .min(q_tip)
            .min(q_smear);
        let status = if quality >= 0.5 {
            FrameStatus::Ok
        } else {
            FrameStatus::LowQuality
        };
        records.push(FrameRecord {
            frame: t.frame,
            t_s: time,
            base_mm,
            tip_w_mm: Some(st[SHAPE_STATIONS - 1][0] * l_mm),
            tip_u_mm: Some(st[SHAPE_STATIONS - 1][1] * l_mm),
            tip_rot_deg: Some(rot.to_degrees()),
            length_mm: Some(c.end_s * s_mm),
            quality,
            status,
        });
        shapes.push(ShapeRecord {
            frame: t.frame,
            stations: st,
        });
        end_minus.push(Some(dev));
    }
    Ok(Extraction {
        setup: su,
        scale,
        fps,
        fps_source,
        frames: records,
        shapes,
        end_minus_length_px: end_minus,
        root_px,
        seconds: started.elapsed().as_secs_f64(),
        method_note,
        method_used,
        sigma_px,
        reacquired_frames,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Stations ([w, u] / L) of a free-end bend ψ(ς) = Θ(2ς − ς²), by quadrature.
    fn bend(theta: f64) -> Vec<[f64; 2]> {
        let n = SHAPE_STATIONS;
        let mut out = vec![[0.0, 0.0]];
        let (mut x, mut w) = (0.0, 0.0);
        let sub = 200;
        for k in 1..n {
            for j in 0..sub {
                let s = ((k - 1) as f64 + (j as f64 + 0.5) / sub as f64) / (n - 1) as f64;
                let psi = theta * (2.0 * s - s * s);
                x += psi.cos() / ((n - 1) * sub) as f64;
                w += psi.sin() / ((n - 1) * sub) as f64;
            }
            let s = k as f64 / (n - 1) as f64;
            out.push([w, x - s]);
        }
        out
    }

    #[test]
    fn the_base_centre_is_the_offset_of_the_dominant_sinusoid_despite_gaps() {
        // 9.3 Hz base motion of 2.5 px about 17.25 px, 1600 fps, with lost frames
        let fps = 1600.0;
        let frames: Vec<usize> = (0..260)
            .filter(|i| i % 37 != 5 && !(100..110).contains(i))
            .collect();
        let t: Vec<f64> = frames.iter().map(|&i| i as f64 / fps).collect();
        let b: Vec<f64> = t
            .iter()
            .map(|t| 17.25 + 2.5 * (2.0 * std::f64::consts::PI * 9.3 * t + 0.4).sin())
            .collect();
        let centre = base_centre(&t, &b);
        // the scan's frequencies lie 0.3 % apart, so the fit is at up to 0.15 % off the
        // true frequency, which moves its offset a little (5e-5 px here)
        assert!((centre - 17.25).abs() < 1e-3, "centre {centre}");
        // 1.5 cycles recorded: the mean is off by a good fraction of the amplitude
        let mean = b.iter().sum::<f64>() / b.len() as f64;
        assert!((mean - 17.25).abs() > 0.05, "mean {mean}");
        // the rotation-generated sines agree with sines taken directly
        let (res, offset) = sinusoid_fit(9.3, &t, &b).unwrap();
        let w = 2.0 * std::f64::consts::PI * 9.3;
        let direct: f64 = {
            let mut m = nalgebra::Matrix3::zeros();
            let mut r = nalgebra::Vector3::zeros();
            for (ti, bi) in t.iter().zip(&b) {
                let v = nalgebra::Vector3::new((w * ti).sin(), (w * ti).cos(), 1.0);
                m += v * v.transpose();
                r += v * *bi;
            }
            (m.try_inverse().unwrap() * r)[2]
        };
        assert!(
            (offset - direct).abs() < 1e-9 && res < 1e-12,
            "{offset} vs {direct}, {res}"
        );
    }

    #[test]
    fn the_tip_rotation_is_followed_along_the_beam_past_half_a_turn() {
        for deg in [-250.0, -120.0, 0.0, 45.0, 150.0, 179.0, 181.0, 200.0, 300.0] {
            let theta = f64::to_radians(deg);
            let got = tangent_turn(&bend(theta)).to_degrees();
            // the last chord points along the mean tangent of the last station interval,
            // Θ(1 − h²/3) for ψ = Θ(2ς − ς²); a wrong turn count is off by 360°
            let h = 1.0 / (SHAPE_STATIONS - 1) as f64;
            let last_chord = deg * (1.0 - h * h / 3.0);
            assert!(
                (got - last_chord).abs() < 0.01,
                "{deg}: {got} vs {last_chord}"
            );
        }
    }
}
