//! Tracking: every frame's centreline, followed from the previous frames.
//!
//! The recording is cut into a few contiguous chunks tracked in parallel, sharing one
//! decoder behind a lock; a video, whose reads out of order cost seeks, is tracked as one
//! chunk, read once in order while its helper decodes ahead. Where the frame count is the
//! container's estimate, the recording ends where decoding stops, and every frame before
//! that is kept. Each chunk acquires the beam once by full-frame detection
//! ([`super::ridge::detect_all`], or Canny's edges) and then searches only along the
//! normals of the centreline predicted from its previous three frames: the tangent angles
//! are extrapolated in time and integrated from the root, so the prediction keeps the
//! beam's length and cannot fold. Only the rows the prediction can touch are decoded;
//! 8-bit footage on disk is read in place from mapped windows of frames. A frame whose
//! line is not found along the prediction is searched afresh, whole.
//!
//! Out: one [`Tracked`] per frame, in frame order, before the scale is known.

use super::canny;
use super::centreline;
use super::defects::DefectMap;
use super::image::{Image, Kernels, Rect};
use super::ridge::{self, detect_all};
use super::{ExtractOptions, Method, Setup, Tracked};
use std::collections::VecDeque;
use std::sync::Arc;

mod chunks;
pub use chunks::{track_all, Closing, Tracking};

/// Bytes mapped at a time by each decoder thread where the format allows it (32 frames of
/// 8-bit 1024², 21 of 12-bit, 16 of 16-bit): enough to make the mapping's cost vanish per
/// frame, few enough that the resident set stays small, whatever the pixels' size.
const MAPPED_WINDOW_BYTES: usize = 32 << 20;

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
    /// The setup's stuck pixels, handed to every frame's image.
    defects: Arc<DefectMap>,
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
    /// The backdrop behind the beam as the clamp's surroundings showed it: sloped where
    /// the backdrop beside the root spread beyond its noise (a folded or graded one).
    fn backdrop(&self) -> ridge::Backdrop {
        if self.setup.clamp.uneven_backdrop() {
            ridge::Backdrop::Sloped
        } else {
            ridge::Backdrop::Even
        }
    }

    fn new(setup: &'a Setup, opts: &'a ExtractOptions, k: Kernels, reach_px: f64) -> Self {
        Tracker {
            defects: Arc::new(DefectMap::new(&setup.defective_pixels)),
            setup,
            opts,
            k,
            reach_px,
            length_px: opts.mm_per_px.map(|s| opts.length_mm / s),
            recent_lengths: VecDeque::new(),
            history: VecDeque::new(),
            base: VecDeque::new(),
        }
    }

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

    /// The line searched afresh from the root, within the beam's reach; where the last
    /// frame's curve is `near`, first within its box and a margin.
    fn acquire(&self, img: &Image, root: [f64; 2], near: Option<&Prediction>) -> Vec<[f64; 2]> {
        let r = self.reach_px;
        // a root predicted off the image (a block run out of view) has nothing to search
        if !(root[0].is_finite() && root[1].is_finite()) {
            return Vec::new();
        }
        let full = [
            (root[0] - r).floor().max(0.0),
            (root[1] - r).floor().max(0.0),
            (root[0] + r).ceil().min(img.width as f64 - 1.0),
            (root[1] + r).ceil().min(img.height as f64 - 1.0),
        ];
        if let Some(box_) = near.and_then(|p| self.near_box(root, p, full)) {
            // The beam moves a few px a frame, so the last curve's box holds it at a
            // fraction of the reach's area (a compressed clip whose faint tip the tracker
            // lost every fifth frame spent most of its time searching). A line that comes
            // near a side of the box that is not the reach's may go on past it: then the
            // reach is searched. The detector's response further in than its kernel is
            // the same in either crop, so the line found is the same.
            let chain = self.acquire_in(img, root, box_);
            let edge = self.k.radius as f64 + 8.0;
            let clear = |p: &[f64; 2]| {
                (box_[0] == full[0] || p[0] - box_[0] > edge)
                    && (box_[1] == full[1] || p[1] - box_[1] > edge)
                    && (box_[2] == full[2] || box_[2] - p[0] > edge)
                    && (box_[3] == full[3] || box_[3] - p[1] > edge)
            };
            if chain.len() > 8 && chain.iter().all(clear) {
                return chain;
            }
        }
        self.acquire_in(img, root, full)
    }

    /// The box [x0, y0, x1, y1] of the predicted curve and the root, with a margin for
    /// the frame's motion and the detector, inside `full`; None where it saves little.
    fn near_box(&self, root: [f64; 2], p: &Prediction, full: [f64; 4]) -> Option<[f64; 4]> {
        let m = 40.0 + 2.0 * self.k.radius as f64;
        let mut b = [root[0], root[1], root[0], root[1]];
        for q in &p.points {
            let (x, y) = (root[0] + q[0], root[1] + q[1]);
            b = [b[0].min(x), b[1].min(y), b[2].max(x), b[3].max(y)];
        }
        let b = [
            (b[0] - m).floor().max(full[0]),
            (b[1] - m).floor().max(full[1]),
            (b[2] + m).ceil().min(full[2]),
            (b[3] + m).ceil().min(full[3]),
        ];
        let area = |b: [f64; 4]| (b[2] - b[0]) * (b[3] - b[1]);
        (b.iter().all(|v| v.is_finite()) && area(b) < 0.7 * area(full)).then_some(b)
    }

    /// The line searched from the root within the box [x0, y0, x1, y1] (whole pixels).
    fn acquire_in(&self, img: &Image, root: [f64; 2], box_: [f64; 4]) -> Vec<[f64; 2]> {
        let axis = self.setup.clamp.axis;
        let r = self.reach_px;
        let [x0, y0, x1, y1] = box_.map(|v| v.max(0.0) as usize);
        if x0 >= x1 || y0 >= y1 {
            return Vec::new();
        }
        let crop = img.crop(x0, y0, x1 + 1, y1 + 1);
        let croot = [root[0] - x0 as f64, root[1] - y0 as f64];
        // the clamp is removed: only what lies beyond the root's face is searched
        let hints = &self.opts.hints;
        let keep = |x: usize, y: usize| {
            let (dx, dy) = (x as f64 - croot[0], y as f64 - croot[1]);
            dx * axis[0] + dy * axis[1] > 1.5
                && dx * dx + dy * dy < r * r
                && hints.in_roi((x + x0) as f64, (y + y0) as f64)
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
                // the line's typical strength, unless its faintest tenth is under half of
                // it (a highlight along most of a front-lit strip): the search from the
                // root must reach the faint part
                Some(
                    0.35 * self
                        .setup
                        .beam_strength
                        .min(2.0 * self.setup.beam_strength_faint),
                ),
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
        // the trailing points much fainter than the line before them, and which of them
        // were predicted stations (counted in `found`)
        let mut fading: Vec<bool> = Vec::new();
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
                ridge::refine(img, &self.k, (pol, self.backdrop()), c).filter(|lp| {
                    let off = (lp.p[0] - c[0]) * nrm[0] + (lp.p[1] - c[1]) * nrm[1];
                    off.abs() <= 1.5
                })
            } else {
                None
            };
            let hit = direct
                .or_else(|| {
                    ridge::search_normal(img, &self.k, (pol, self.backdrop()), c, nrm, band)
                })
                .filter(|lp| {
                    if !self.opts.hints.in_roi(lp.p[0], lp.p[1]) {
                        return false;
                    }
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
                    let faint =
                        fades_out(&strengths[..strengths.len() - fading.len()], lp.strength);
                    pts.push(lp.p);
                    strengths.push(lp.strength);
                    if i < n {
                        found += 1;
                    } else {
                        extra.clear();
                    }
                    misses = 0;
                    if faint {
                        fading.push(i < n);
                        // within the prediction a line may come back after a dip
                        if i >= n && fading.len() >= FADED_POINTS {
                            break;
                        }
                    } else {
                        fading.clear();
                    }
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
        // Past the free end a compressed clip's block edges still answer the detector, at
        // a fifth of the line's strength, and the search walked on along them for up to
        // 40 stations (a 640×420 H.264 clip's lines ran 18 px long, and their length,
        // learnt as the longest recent one, carried every next prediction further out).
        // The line ends where it fades: the free end is then found from its last strong
        // point by the half-depth criterion.
        for predicted in fading.drain(..) {
            pts.pop();
            strengths.pop();
            found -= usize::from(predicted);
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
        // with no block (a root given as a hint) nothing measures the base: both None
        let (base, midline) = clamp.measure(img, pred_base);
        let delta = base.unwrap_or(pred_base);
        let root = clamp.root_at(delta);
        let mut acquired = false;
        let (mut raw, mut frac, mut med) = (Vec::new(), 0.0, 0.0);
        if self.opts.method == Method::Canny {
            // Frame by frame, as the paper does: no prediction, no ridge refinement.
            raw = self.acquire(img, root, None);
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
            raw = self.acquire(img, root, plan.prediction.as_ref());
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
            end: curve.as_ref().map(|c| (c.end_s, c.at(c.end_s))),
            end_blur_px: curve.as_ref().and_then(|c| c.end_blur_px),
            end_on_block: curve.as_ref().is_some_and(|c| c.end_on_block),
            parked: None,
            curve,
            found_fraction: frac,
            median_strength: med,
            acquired,
            end_cut: raw.last().is_some_and(|p| {
                self.opts
                    .hints
                    .near_roi_edge(p[0], p[1], 2.0 * self.opts.station_px + 1.0)
            }),
        })
    }
}

/// Consecutive faded points that end a line ([`fades_out`]): one or two faint stations are
/// a dip along the line (a compression block across it), three are past its end.
const FADED_POINTS: usize = 3;

/// A point is past the line's end when its strength is under 40 % of the median of the
/// (up to) ten points before it. The line's own fall at a free end is over a blur's width
/// (its last stations read 0.35–0.45 of the line); the block edges a codec leaves beyond
/// it read 0.12–0.30 (measured on a 640×420 H.264 clip).
fn fades_out(before: &[f64], strength: f64) -> bool {
    if before.len() < 5 {
        return false;
    }
    let recent = &before[before.len() - before.len().min(10)..];
    // The median (the element at k/2 of the sorted k) is above a level exactly where at
    // least k − k/2 of them are: a count, where a selection per point was 5 % of tracking.
    let k = recent.len();
    let above = recent.iter().filter(|&&x| 0.4 * x > strength).count();
    above >= k - k / 2
}

/// How far from the root a whole-frame search for the beam reaches, px: a little past the
/// beam's length where the scale is known, else the image's diagonal.
fn reach_px(opts: &ExtractOptions, width: usize, height: usize) -> f64 {
    match opts.mm_per_px {
        Some(s) => 1.15 * opts.length_mm / s,
        None => {
            let (w, h) = (width as f64, height as f64);
            (w * w + h * h).sqrt()
        }
    }
}

/// One frame's centreline found afresh (no previous frames), as setup's preview draws it.
pub fn centreline_in_frame(
    img: &Image,
    su: &Setup,
    opts: &ExtractOptions,
    k: &Kernels,
) -> Option<Tracked> {
    let mut tr = Tracker::new(su, opts, k.clone(), reach_px(opts, img.width, img.height));
    let plan = Plan {
        prediction: None,
        region: None,
    };
    tr.frame(su.frame, img, &plan)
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

#[cfg(test)]
mod tests {
    use super::fades_out;

    /// The count is the median's comparison: checked against sorting, on strengths with
    /// ties and on the values either side of 40 % of the median.
    #[test]
    fn fading_is_the_median_comparison() {
        let mut seed = 12345u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 40) % 20) as f64 * 0.05
        };
        for n in 0..400 {
            let before: Vec<f64> = (0..5 + n % 14).map(|_| next()).collect();
            let mut recent = before[before.len() - before.len().min(10)..].to_vec();
            recent.sort_by(f64::total_cmp);
            let median = recent[recent.len() / 2];
            for strength in [
                0.4 * median,
                0.4 * median - 1e-9,
                0.4 * median + 1e-9,
                next(),
            ] {
                assert_eq!(
                    fades_out(&before, strength),
                    strength < 0.4 * median,
                    "{before:?} {strength}"
                );
            }
        }
        assert!(
            !fades_out(&[1.0; 4], 0.0),
            "fewer than five points never fade"
        );
    }
}
