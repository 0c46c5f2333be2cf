//! From detected line points to the beam's centreline: ordered by arc length from the
//! root, lightly smoothed, measured, resampled, and reduced to tip quantities.
//!
//! Points arrive ordered along the beam (tracking stations or an acquisition walk), so the
//! order survives shapes that fold past horizontal. Arc length is the cumulative chord of
//! the smoothed points from the root; the tip is taken at arc length L (the beam is
//! inextensible) and the detected free end is kept beside it. Tip rotation is the
//! direction of a straight line fitted to the last 5 % of the length, as in the paper.

use super::free_end::EndBlock;
use super::image::Image;
use super::ridge::Polarity;

/// A measured centreline in image coordinates, root first.
#[derive(Debug, Clone)]
pub struct Curve {
    pub points: Vec<[f64; 2]>,
    /// Arc length of each point from the root, px.
    pub s: Vec<f64>,
    /// Arc length of the detected free end, px.
    pub end_s: f64,
    /// RMS distance of the raw points from the smoothed curve, px.
    pub residual_px: f64,
    /// The end's blur along the line, σ px ([`super::free_end::blur_along`]).
    pub end_blur_px: Option<f64>,
    /// The line ended at a block it carries (a tip mass, a marker): `end_s` is the block's
    /// near face ([`super::free_end::block_start`]).
    pub end_on_block: bool,
}

/// Local quadratic smoothing in the arc-length parameter over ±`half` points.
fn smooth(points: &[[f64; 2]], s: &[f64], half: usize) -> Vec<[f64; 2]> {
    let n = points.len();
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let lo = i.saturating_sub(half);
        let hi = (i + half + 1).min(n);
        if hi - lo < 4 {
            out.push(points[i]);
            continue;
        }
        // fit x(s), y(s) = a + b(s−s_i) + c(s−s_i)² by least squares
        let (mut m00, mut m01, mut m02, mut m11, mut m12, mut m22) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        let (mut bx, mut by) = ([0.0; 3], [0.0; 3]);
        for j in lo..hi {
            let t = s[j] - s[i];
            let (t2, t3, t4) = (t * t, t * t * t, t * t * t * t);
            m00 += 1.0;
            m01 += t;
            m02 += t2;
            m11 += t2;
            m12 += t3;
            m22 += t4;
            for (b, v) in [(&mut bx, points[j][0]), (&mut by, points[j][1])] {
                b[0] += v;
                b[1] += v * t;
                b[2] += v * t2;
            }
        }
        let m = nalgebra::Matrix3::new(m00, m01, m02, m01, m11, m12, m02, m12, m22);
        match m.try_inverse() {
            Some(inv) => {
                let ax = (inv * nalgebra::Vector3::from(bx))[0];
                let ay = (inv * nalgebra::Vector3::from(by))[0];
                out.push([ax, ay]);
            }
            None => out.push(points[i]),
        }
    }
    out
}

fn chord_lengths(root: [f64; 2], pts: &[[f64; 2]]) -> Vec<f64> {
    let mut s = Vec::with_capacity(pts.len());
    let mut prev = root;
    let mut acc = 0.0;
    for p in pts {
        acc += ((p[0] - prev[0]).powi(2) + (p[1] - prev[1]).powi(2)).sqrt();
        s.push(acc);
        prev = *p;
    }
    s
}

/// Line depth at c across normal n: |extremum within ±1 px − mean of samples at ±4 px|.
pub(super) fn depth_at(img: &Image, pol: Polarity, c: [f64; 2], n: [f64; 2]) -> f64 {
    let (centre, side) = levels_at(img, pol, c, n);
    side - centre
}

/// The two levels [`depth_at`] takes the difference of, signed so that the line is low:
/// the extremum within ±1 px across the normal (the centre) and the mean of the samples
/// at ±4 px (the side).
pub(super) fn levels_at(img: &Image, pol: Polarity, c: [f64; 2], n: [f64; 2]) -> (f64, f64) {
    let bg = 0.5
        * (img.bilinear(c[0] + 4.0 * n[0], c[1] + 4.0 * n[1])
            + img.bilinear(c[0] - 4.0 * n[0], c[1] - 4.0 * n[1])) as f64;
    let mut ext = f64::INFINITY;
    for k in -4..=4 {
        let o = k as f64 * 0.25;
        let v = pol.sign() * img.bilinear(c[0] + o * n[0], c[1] + o * n[1]) as f64;
        ext = ext.min(v);
    }
    (ext, pol.sign() * bg)
}

/// Where the line's depth falls to half of `reference` along the tangent `t` from its last
/// point `last`, px along `t` (negative: behind the last point); None where it does not
/// within the search. Forward from 2 px behind the last point; where the depth there is
/// already below half (compression blocks carried the detected points past a line that
/// ends before them), backward from it: the forward rule alone divided by the zero
/// difference of two background samples there and put a frame's end 4·10⁸ mm away.
fn free_end_offset(
    img: &Image,
    pol: Polarity,
    last: [f64; 2],
    t: [f64; 2],
    reference: f64,
) -> Option<f64> {
    if reference <= 0.0 {
        return None;
    }
    let half = 0.5 * reference;
    let nrm = [-t[1], t[0]];
    let at = |tau: f64| [last[0] + tau * t[0], last[1] + tau * t[1]];
    let depth = |tau: f64| depth_at(img, pol, at(tau), nrm);
    // between a sample at or above half and one below it
    let cross = |(ta, da): (f64, f64), (tb, db): (f64, f64)| {
        ta + (tb - ta) * ((da - half) / (da - db)).clamp(0.0, 1.0)
    };
    let start = (-2.0, depth(-2.0));
    if start.1 >= half {
        let mut prev = start;
        while prev.0 < 15.0 {
            let tau = prev.0 + 0.25;
            let c = at(tau);
            if !img.inside(c[0], c[1], 5.0) {
                return None;
            }
            let d = depth(tau);
            if d < half {
                return Some(cross(prev, (tau, d)));
            }
            prev = (tau, d);
        }
        return None;
    }
    let mut next = start;
    while next.0 > -10.0 {
        let tau = next.0 - 0.25;
        let d = depth(tau);
        if d >= half {
            return Some(cross((tau, d), next));
        }
        next = (tau, d);
    }
    None
}

/// The points smoothed over ±3 where they scatter as on clean footage (0.016–0.025 px RMS
/// about the smoothed line on the rendered 1024² scenes).
const SMOOTH_HALF: usize = 3;

/// How many points either side the smoothing takes, from the points' scatter about the
/// ±3 smoothing (`residual_px`): ±3 on clean footage, growing with the scatter to ±9. A
/// codec moves the line by tenths of a pixel, at times a whole one, at its block
/// boundaries (H.264: 0.04–0.06 px RMS): ±3 points (±4.5 px) followed those steps, which
/// lengthened the arc and so biased the tip's u. On H.264 at 640² (480 frames)
/// ±6 gave tip u 0.45 → 0.18 px and the centreline 0.18 → 0.16 px, ±10 gave 0.11 px and
/// 0.15 px; on the clean scenes ±10 cost up to 0.01° of rotation (`extreme`, `thick`),
/// ±6 nothing measurable.
fn smoothing_half(residual_px: f64) -> usize {
    const CLEAN_RESIDUAL_PX: f64 = 0.02;
    let half = (SMOOTH_HALF as f64 * residual_px / CLEAN_RESIDUAL_PX).round();
    if half.is_finite() {
        (half as usize).clamp(SMOOTH_HALF, 9)
    } else {
        SMOOTH_HALF
    }
}

/// The points smoothed over the width their scatter asks for ([`smoothing_half`]), with
/// that scatter (the RMS distance of the points from their ±3 smoothing, px) and the
/// half-width taken.
fn smooth_to_scatter(raw: &[[f64; 2]], s_raw: &[f64]) -> (Vec<[f64; 2]>, f64, usize) {
    let sm = smooth(raw, s_raw, SMOOTH_HALF);
    let residual = (raw
        .iter()
        .zip(&sm)
        .map(|(a, b)| (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2))
        .sum::<f64>()
        / raw.len() as f64)
        .sqrt();
    let half = smoothing_half(residual);
    if half > SMOOTH_HALF {
        (smooth(raw, s_raw, half), residual, half)
    } else {
        (sm, residual, half)
    }
}

/// Builds the curve from root and ordered raw points; finds the free end by the
/// half-depth criterion along the last tangent.
pub fn build(img: &Image, pol: Polarity, root: [f64; 2], raw: &[[f64; 2]]) -> Option<Curve> {
    if raw.len() < 8 {
        return None;
    }
    // points on a block the line carries at its end are not the beam's
    let block = block_at_end(img, pol, raw).filter(|b| b.start >= 8);
    let raw = &raw[..block.map_or(raw.len(), |b| b.start)];
    let s_raw = chord_lengths(root, raw);
    let (sm, residual, _) = smooth_to_scatter(raw, &s_raw);
    let mut points = vec![root];
    points.extend_from_slice(&sm);
    let mut s = vec![0.0];
    s.extend(chord_lengths(root, &sm));
    // free end: walk past the last point along the tangent of the last 6 px
    let n = points.len();
    let last = points[n - 1];
    let back = (0..n).rev().find(|&i| s[n - 1] - s[i] >= 6.0).unwrap_or(0);
    let (tx, ty) = (last[0] - points[back][0], last[1] - points[back][1]);
    let tl = (tx * tx + ty * ty).sqrt().max(1e-9);
    let t = [tx / tl, ty / tl];
    let end = end_along(img, pol, last, t, block);
    let end_s = s[n - 1] + end.tau.unwrap_or(0.0);
    // Points within a few smoothing scales of the free end are pulled by the end itself
    // (the Hessian of a line's end is blob-like); the tip is reached by extrapolation from
    // the points before them, where the free end's vanishing curvature makes it straight.
    let keep = points
        .iter()
        .zip(&s)
        .take_while(|(_, &si)| si <= end_s - END_TRIM_PX)
        .count()
        .max(points.len().min(8));
    points.truncate(keep);
    s.truncate(keep);
    Some(Curve {
        points,
        s,
        end_s,
        residual_px: residual,
        end_blur_px: end.blur_px,
        end_on_block: end.on_block,
    })
}

/// Where the line ends along the tangent `t` from its last point `last`.
struct LineEnd {
    /// px along `t` (None: not found, the last point is taken).
    tau: Option<f64>,
    /// The end's blur along the line where it falls off ([`super::free_end::blur_along`]).
    blur_px: Option<f64>,
    /// The end is the near face of a block the line carries.
    on_block: bool,
}

/// The free end: the near face of a block, where the points ran onto one (`block`) or
/// the line's centre darkens onto one before its depth falls to half
/// ([`super::free_end::block_ahead`]); otherwise where the depth falls to half of the
/// line's 2–10 px behind the last point.
fn end_along(
    img: &Image,
    pol: Polarity,
    last: [f64; 2],
    t: [f64; 2],
    block: Option<EndBlock>,
) -> LineEnd {
    let levels = super::free_end::levels_along(img, pol, last, t);
    let nrm = [-t[1], t[0]];
    let behind: Vec<(f64, f64)> = (2..10)
        .map(|k| {
            let k = k as f64;
            levels_at(img, pol, [last[0] - k * t[0], last[1] - k * t[1]], nrm)
        })
        .collect();
    let reference = super::median(&mut behind.iter().map(|(c, s)| s - c).collect::<Vec<_>>());
    let side = super::median(&mut behind.iter().map(|b| b.1).collect::<Vec<_>>());
    let flat = free_end_offset(img, pol, last, t, reference);
    let block_centre = block.map(|b| b.block_centre).or_else(|| {
        flat.and_then(|end| super::free_end::block_ahead(&levels, side, reference, end))
    });
    let face = block_centre.and_then(|centre| {
        super::free_end::block_face(|tau| side - levels(tau).0, reference, side - centre)
    });
    let tau = face.or(flat);
    // a block's face rises: it has no falling edge to fit
    let blur_px = tau.filter(|_| face.is_none()).and_then(|tau| {
        super::free_end::blur_along(
            super::free_end::depth_along(img, pol, last, t),
            reference,
            tau,
        )
    });
    LineEnd {
        tau,
        blur_px,
        on_block: face.is_some(),
    }
}

/// The block at the end of `raw`, from each point's levels across the chain's local
/// normal ([`super::free_end::block_start`]). Most lines carry none: the last point is
/// first compared with 6 points further in, and only a last point that is darker looks
/// further (the whole outer half cost 14 % of the extraction's time on every frame).
fn block_at_end(img: &Image, pol: Polarity, raw: &[[f64; 2]]) -> Option<EndBlock> {
    let n = raw.len();
    if n < 16 {
        return None;
    }
    let levels = |i: usize| {
        let (a, b) = (raw[i.saturating_sub(1)], raw[(i + 1).min(n - 1)]);
        let (tx, ty) = (b[0] - a[0], b[1] - a[1]);
        let l = tx.hypot(ty).max(1e-9);
        levels_at(img, pol, raw[i], [-ty / l, tx / l])
    };
    let inner = n.saturating_sub(40).max(n / 2);
    let window: Vec<(f64, f64)> = (inner..inner + 6).map(levels).collect();
    if !super::free_end::darker_than_the_line(levels(n - 1).0, &window) {
        return None;
    }
    // block_start looks at the outer half and the few points before it
    let from = (n / 2).saturating_sub(8);
    let (centre, side): (Vec<f64>, Vec<f64>) = (0..n)
        .map(|i| if i < from { (0.0, 0.0) } else { levels(i) })
        .unzip();
    super::free_end::block_start(&centre, &side)
}

/// A straight line through the tail's detected points ([`Curve::tail_line`]).
#[derive(Debug, Clone, Copy)]
struct TailLine {
    centre: [f64; 2],
    /// Unit, towards the free end.
    direction: [f64; 2],
    /// The mean arc length of the points the line went through, px.
    s_mean: f64,
}

/// What the end of the line carries, and so which powers of t its shape holds
/// ([`Curve::free_end_fit`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EndLoad {
    /// A bare free end: no moment, no shear; y = a + b t + c₄ t⁴ + c₅ t⁵.
    Free,
    /// A shear at the end (a point load: a small tip mass, a marker, a bend imposed from
    /// outside); y = a + b t + c₃ t³ + c₄ t⁴ + c₅ t⁵.
    Sheared,
}

/// A free end's shape over the tail ([`Curve::free_end_fit`]): in the frame of a line
/// through the tail, y = Σ cₖ tᵏ over the powers its [`EndLoad`] allows, t the distance
/// from the free end along the line over `scale`.
#[derive(Debug, Clone, Copy)]
pub struct FreeEndFit {
    centre: [f64; 2],
    /// Unit, towards the free end.
    direction: [f64; 2],
    /// The free end's coordinate along the line from `centre`, px.
    x_end: f64,
    scale: f64,
    /// c₀ … c₅ (px); those the load does not allow are 0.
    coefficients: [f64; 6],
}

impl FreeEndFit {
    /// The free end (t = 0), image px.
    pub fn end(&self) -> [f64; 2] {
        let (d, a) = (self.direction, self.coefficients[0]);
        [
            self.centre[0] + self.x_end * d[0] - a * d[1],
            self.centre[1] + self.x_end * d[1] + a * d[0],
        ]
    }

    /// Direction (unit, towards the free end) of the least-squares line through the fitted
    /// shape over the last `span` px.
    ///
    /// For points spread evenly over t ∈ [0, T], the line through tᵏ has the slope
    /// 6k/((k + 1)(k + 2)) Tᵏ⁻¹; the tail's slope in t is the sum of its terms'.
    pub fn direction_over(&self, span: f64) -> [f64; 2] {
        let big_t = span / self.scale;
        let dy_dt: f64 = (1..6)
            .map(|k: i32| {
                let slope = 6.0 * k as f64 / ((k + 1) * (k + 2)) as f64 * big_t.powi(k - 1);
                self.coefficients[k as usize] * slope
            })
            .sum();
        // t grows away from the end, x towards it
        let dy_dx = -dy_dt / self.scale;
        let d = self.direction;
        let n = [-d[1], d[0]];
        let v = [d[0] + dy_dx * n[0], d[1] + dy_dx * n[1]];
        let l = v[0].hypot(v[1]);
        [v[0] / l, v[1] / l]
    }
}

/// The sums a tail's shape is fitted from ([`Curve::tail_moments`]).
#[derive(Debug, Clone, Copy)]
pub struct TailMoments {
    line: TailLine,
    x_end: f64,
    scale: f64,
    /// Σ tⁱ, i = 0 … 10.
    t_powers: [f64; 11],
    /// Σ y tⁱ, i = 0 … 5.
    y_t_powers: [f64; 6],
    count: usize,
}

impl TailMoments {
    /// The least-squares shape the load allows ([`FreeEndFit`]).
    pub fn fit(&self, load: EndLoad) -> Option<FreeEndFit> {
        let mut coefficients = [0.0; 6];
        match load {
            EndLoad::Free => self.solve([0, 1, 4, 5], &mut coefficients)?,
            EndLoad::Sheared => self.solve([0, 1, 3, 4, 5], &mut coefficients)?,
        }
        Some(FreeEndFit {
            centre: self.line.centre,
            direction: self.line.direction,
            x_end: self.x_end,
            scale: self.scale,
            coefficients,
        })
    }

    /// The normal equations over the given powers of t, solved into `out[power]`.
    fn solve<const N: usize>(&self, powers: [usize; N], out: &mut [f64; 6]) -> Option<()> {
        let m =
            nalgebra::SMatrix::<f64, N, N>::from_fn(|i, j| self.t_powers[powers[i] + powers[j]]);
        let v = nalgebra::SVector::<f64, N>::from_fn(|i, _| self.y_t_powers[powers[i]]);
        let c = m.cholesky()?.solve(&v);
        for (&k, ck) in powers.iter().zip(c.iter()) {
            out[k] = *ck;
        }
        Some(())
    }
}

/// Points closer than this to the detected free end are dropped, px.
pub const END_TRIM_PX: f64 = 3.5;

impl Curve {
    /// Position at arc length `at` (px), extrapolating along the last tangent past the end.
    pub fn at(&self, at: f64) -> [f64; 2] {
        let n = self.points.len();
        if at <= 0.0 {
            return self.points[0];
        }
        // s is non-decreasing: the first station at or past `at` by bisection
        let first = self.s.partition_point(|&v| v < at);
        match (first < n).then_some(first) {
            Some(i) if i > 0 => {
                let f = (at - self.s[i - 1]) / (self.s[i] - self.s[i - 1]).max(1e-12);
                let (a, b) = (self.points[i - 1], self.points[i]);
                [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])]
            }
            Some(_) => self.points[0],
            None => {
                // along the line fitted to the last 10 px
                let tail: Vec<[f64; 2]> = (0..n)
                    .filter(|&i| self.s[n - 1] - self.s[i] <= 10.0)
                    .map(|i| self.points[i])
                    .collect();
                let b = self.points[n - 1];
                let a = self.points[(0..n)
                    .rev()
                    .find(|&i| self.s[n - 1] - self.s[i] >= 4.0)
                    .unwrap_or(0)];
                let mut d =
                    super::clamp::line_direction(&tail).unwrap_or([b[0] - a[0], b[1] - a[1]]);
                if d[0] * (b[0] - a[0]) + d[1] * (b[1] - a[1]) < 0.0 {
                    d = [-d[0], -d[1]];
                }
                let dl = (d[0] * d[0] + d[1] * d[1]).sqrt().max(1e-12);
                let f = at - self.s[n - 1];
                [b[0] + f * d[0] / dl, b[1] + f * d[1] / dl]
            }
        }
    }

    /// The straight line (TLS) through the detected points from arc length `from` on: a
    /// point on it, its unit direction (towards the free end) and the points' mean arc
    /// length. None with fewer than four points there.
    fn tail_line(&self, from: f64) -> Option<TailLine> {
        let tail: Vec<([f64; 2], f64)> = self
            .points
            .iter()
            .zip(&self.s)
            .filter(|(_, s)| **s >= from)
            .map(|(p, s)| (*p, *s))
            .collect();
        if tail.len() < 4 {
            return None;
        }
        let pts: Vec<[f64; 2]> = tail.iter().map(|(p, _)| *p).collect();
        let (centre, d) = super::clamp::fit_line(&pts)?;
        let (first, last) = (pts[0], pts[pts.len() - 1]);
        let direction = if d[0] * (last[0] - first[0]) + d[1] * (last[1] - first[1]) < 0.0 {
            [-d[0], -d[1]]
        } else {
            d
        };
        Some(TailLine {
            centre,
            direction,
            s_mean: tail.iter().map(|(_, s)| s).sum::<f64>() / tail.len() as f64,
        })
    }

    /// The point at arc length `at` on the line through the detected points from arc
    /// length `from` on ([`Curve::tail_line`]); None with fewer than four points there.
    ///
    /// Near the free end the bending moment and the shear vanish, so the curvature falls
    /// as (L − s)²: over the last 5 % of the length the line is straight to far below a
    /// pixel, and the tip placed on it averages the tail's points. [`Curve::at`] past the
    /// last point extrapolates from that point alone, whose noise a smeared end multiplies
    /// (tip w 0.21 px RMS where the tip moved 5.7 px in the exposure; decision 0019).
    pub fn on_tail_line(&self, from: f64, at: f64) -> Option<[f64; 2]> {
        let l = self.tail_line(from)?;
        let f = at - l.s_mean;
        Some([
            l.centre[0] + f * l.direction[0],
            l.centre[1] + f * l.direction[1],
        ])
    }

    /// The free end's shape fitted to the detected points from arc length `from` on, the
    /// free end at arc length `end` ([`FreeEndFit`]); None with fewer than eight points
    /// there.
    ///
    /// At a free end the bending moment and the shear vanish, and so, to first order,
    /// does the change of the distributed load (inertia and gravity) along the beam: the
    /// curvature grows as t² + t³ with the distance t from the end. In the frame of a line
    /// through the tail, the centreline is then y = a + b t + c₄ t⁴ + c₅ t⁵ up to terms
    /// in t⁶. A shear at the end (`EndLoad::Sheared`) adds c₃ t³. The fit over a longer
    /// tail averages several times the points the last 5 % hold, and the line the paper
    /// fits to those 5 % follows from it exactly.
    pub fn free_end_fit(&self, from: f64, end: f64, load: EndLoad) -> Option<FreeEndFit> {
        self.tail_moments(from, end)?.fit(load)
    }

    /// The sums over the tail's points that any [`FreeEndFit`] needs: Σ tⁱ (i ≤ 10) and
    /// Σ y tⁱ (i ≤ 5), in the frame of the tail's line. Both loads' fits come from one pass.
    pub fn tail_moments(&self, from: f64, end: f64) -> Option<TailMoments> {
        let line = self.tail_line(from)?;
        let d = line.direction;
        let n = [-d[1], d[0]];
        // the free end along the line: the tail is straight to far below a pixel over the
        // few px past the last point, so arc length and chord agree
        let x_end = end - line.s_mean;
        let scale = (end - from).max(1.0);
        let mut moments = TailMoments {
            line,
            x_end,
            scale,
            t_powers: [0.0; 11],
            y_t_powers: [0.0; 6],
            count: 0,
        };
        for (q, s) in self.points.iter().zip(&self.s) {
            if *s < from {
                continue;
            }
            let q = [q[0] - line.centre[0], q[1] - line.centre[1]];
            let t = (x_end - (q[0] * d[0] + q[1] * d[1])) / scale;
            let y = q[0] * n[0] + q[1] * n[1];
            let mut power = 1.0;
            for (i, sum) in moments.t_powers.iter_mut().enumerate() {
                *sum += power;
                if i < 6 {
                    moments.y_t_powers[i] += y * power;
                }
                power *= t;
            }
            moments.count += 1;
        }
        (moments.count >= 8).then_some(moments)
    }

    /// Direction (unit) of the TLS line through the curve between arc lengths a and b,
    /// oriented from a to b.
    pub fn direction_between(&self, a: f64, b: f64) -> [f64; 2] {
        // a span that runs past the detected points (the tip's): the line through those
        // points alone; the end extrapolated from the last of them would add their noise
        // at the longest lever arm
        if b >= self.s[self.s.len() - 1] {
            if let Some(l) = self.tail_line(a) {
                return l.direction;
            }
        }
        let mut pts: Vec<[f64; 2]> = self
            .s
            .iter()
            .zip(&self.points)
            .filter(|(s, _)| **s >= a && **s <= b)
            .map(|(_, p)| *p)
            .collect();
        if b > self.s[self.s.len() - 1] {
            pts.push(self.at(b));
        }
        let (p0, p1) = (self.at(a), self.at(b));
        // Too few detected points in the span (a short tail, a coarse scale): fit the curve's
        // own samples instead, so the direction is never a default.
        if pts.len() < 3 {
            pts = (0..=4)
                .map(|i| self.at(a + (b - a) * i as f64 / 4.0))
                .collect();
        }
        let chord = [p1[0] - p0[0], p1[1] - p0[1]];
        let d = super::clamp::line_direction(&pts).unwrap_or_else(|| {
            let l = chord[0].hypot(chord[1]).max(1e-12);
            [chord[0] / l, chord[1] / l]
        });
        if d[0] * chord[0] + d[1] * chord[1] < 0.0 {
            [-d[0], -d[1]]
        } else {
            d
        }
    }

    /// Transverse offset (px, along `w_dir`) of the root that the beam near the clamp
    /// implies: a fit of w = a + c h² + d h³ over 2.5–25 px above the root (no linear term:
    /// the clamp holds the tangent along the axis).
    pub fn root_offset(&self, axis: [f64; 2], w_dir: [f64; 2]) -> Option<f64> {
        let r = self.points[0];
        let mut m = nalgebra::Matrix3::<f64>::zeros();
        let mut v = nalgebra::Vector3::<f64>::zeros();
        let mut count = 0;
        // only the part next to the root along the line: a beam curled past horizontal
        // crosses these heights again far out, and those points say nothing of the root
        for (p, _) in self
            .points
            .iter()
            .zip(&self.s)
            .skip(1)
            .take_while(|(_, &s)| s <= 30.0)
        {
            let (dx, dy) = (p[0] - r[0], p[1] - r[1]);
            let h = dx * axis[0] + dy * axis[1];
            if !(2.5..=25.0).contains(&h) {
                continue;
            }
            let w = dx * w_dir[0] + dy * w_dir[1];
            let b = nalgebra::Vector3::new(1.0, h * h, h * h * h);
            m += b * b.transpose();
            v += b * w;
            count += 1;
        }
        if count < 6 {
            return None;
        }
        m.try_inverse().map(|inv| (inv * v)[0])
    }

    /// Stations every `step` px from the root to the detected end (for prediction).
    /// The same curve from another root: the first point moved there and every arc length
    /// shifted by the change in the first segment's length. A root moved along the axis (the
    /// base motion re-projected on a corrected axis) changes every arc length by as much.
    pub fn rerooted(&self, root: [f64; 2]) -> Curve {
        let mut c = self.clone();
        if c.points.len() < 2 {
            c.points[0] = root;
            return c;
        }
        let seg = |p: [f64; 2]| (c.points[1][0] - p[0]).hypot(c.points[1][1] - p[1]);
        let shift = seg(root) - seg(self.points[0]);
        c.points[0] = root;
        for s in c.s.iter_mut().skip(1) {
            *s += shift;
        }
        c.end_s += shift;
        c
    }

    pub fn stations(&self, step: f64) -> Vec<[f64; 2]> {
        let n = (self.end_s / step).floor() as usize;
        (0..=n).map(|k| self.at(k as f64 * step)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points 1.5 px apart along an arc of radius 400 px, moved across it as a codec's
    /// blocks move a line: by `sigma` at random, one offset for each run of 5 points
    /// (7.5 px, about an 8-px block). The arc's length from the smoothing, less the true
    /// length, px, and the smoothing's half-width (None: the one the scatter chooses).
    fn arc_excess(sigma: f64, half: Option<usize>) -> (f64, usize) {
        let mut rng = crate::synth::raster::Rng::new(11);
        let (root, r, n) = ([0.0, 0.0], 400.0, 170);
        let mut e = 0.0;
        let raw: Vec<[f64; 2]> = (1..=n)
            .map(|k| {
                let (p, t) = arc(root, r, 1.5 * k as f64);
                if k % 5 == 1 {
                    e = sigma * rng.normal();
                }
                [p[0] - e * t[1], p[1] + e * t[0]]
            })
            .collect();
        let s_raw = chord_lengths(root, &raw);
        let (sm, half) = match half {
            Some(h) => (smooth(&raw, &s_raw, h), h),
            None => {
                let (sm, _, h) = smooth_to_scatter(&raw, &s_raw);
                (sm, h)
            }
        };
        let s = chord_lengths(root, &sm);
        // the true arc length to the last point's foot
        (s[n - 1] - 1.5 * n as f64, half)
    }

    /// Steps across the line lengthen the arc through the points (each by about the
    /// step squared over twice the run it is taken over): ±3 points followed a codec's
    /// steps and biased the tip's u. The smoothing widens with the scatter and takes most
    /// of that bias away; points as clean footage scatters them keep ±3.
    #[test]
    fn the_smoothing_widens_with_the_points_scatter_and_keeps_the_arc_length() {
        let (clean, half) = arc_excess(0.01, None);
        assert_eq!(half, SMOOTH_HALF, "clean points keep ±3");
        assert!(clean.abs() < 0.05, "{clean} px");
        let (narrow, _) = arc_excess(0.4, Some(SMOOTH_HALF));
        let (adaptive, half) = arc_excess(0.4, None);
        eprintln!("±3: {narrow} px, ±{half}: {adaptive} px");
        assert!(half >= 6, "±{half}");
        assert!(narrow > 0.3, "±3 over 0.4 px steps: {narrow} px long");
        assert!(
            adaptive.abs() < 0.5 * narrow,
            "{adaptive} against {narrow} px"
        );
    }

    /// An arc of radius `r` px from `root`, starting upwards and bending towards +x:
    /// the point at arc length `s`, and its unit tangent.
    fn arc(root: [f64; 2], r: f64, s: f64) -> ([f64; 2], [f64; 2]) {
        let a = s / r;
        (
            [root[0] + r * (1.0 - a.cos()), root[1] - r * a.sin()],
            [a.sin(), -a.cos()],
        )
    }

    /// A dark line of Gaussian profile (σ 0.8 px) along the arc up to arc length `len`,
    /// ending as a half-disc of the same profile.
    fn arc_image(root: [f64; 2], r: f64, len: f64) -> Image<'static> {
        let (w, h) = (200, 220);
        let centre = [root[0] + r, root[1]];
        let end = arc(root, r, len).0;
        let mut data = vec![0f32; w * h];
        for y in 0..h {
            for x in 0..w {
                let (dx, dy) = (x as f64 - centre[0], y as f64 - centre[1]);
                // arc length of the nearest point of the circle, from the root
                let s = r * (-dy).atan2(-dx);
                let d = if (0.0..=len).contains(&s) {
                    (dx.hypot(dy) - r).abs()
                } else if s > len {
                    (x as f64 - end[0]).hypot(y as f64 - end[1])
                } else {
                    f64::INFINITY
                };
                data[y * w + x] = (0.8 - 0.5 * (-d * d / (2.0 * 0.64)).exp()) as f32;
            }
        }
        Image::new(w, h, data)
    }

    #[test]
    fn an_arc_of_known_curvature_keeps_its_radius_length_and_tip_direction() {
        let (root, r, len) = ([40.0, 200.0], 150.0, 170.0);
        let img = arc_image(root, r, len);
        // what tracking hands over: points every 1.5 px from 2 px above the root to the end
        let raw: Vec<[f64; 2]> = (0..)
            .map(|i| 2.0 + 1.5 * i as f64)
            .take_while(|&s| s <= len)
            .map(|s| arc(root, r, s).0)
            .collect();
        let c = build(&img, Polarity::Dark, root, &raw).expect("a curve");
        let centre = [root[0] + r, root[1]];
        // on the circle: local quadratic smoothing keeps a circle to within 1e-3 px
        for p in &c.points {
            let off = (p[0] - centre[0]).hypot(p[1] - centre[1]) - r;
            assert!(off.abs() < 1e-3, "{p:?} is {off} px off the arc");
        }
        // arc length by chords: at s = 100 px the curve is where the arc is
        let (want, _) = arc(root, r, 100.0);
        let got = c.at(100.0);
        let miss = (got[0] - want[0]).hypot(got[1] - want[1]);
        assert!(miss < 0.01, "at s = 100 px: {got:?} vs {want:?}");
        // The free end is where the line's depth falls to half, which for this profile
        // (σ 0.8 px, a half-disc end) lies σ√(2 ln 2) = 0.94 px past the centreline's end:
        // the bias of the half-depth criterion, measured here to 0.07 px.
        let half_depth_end = len + 0.8 * (2.0 * 2f64.ln()).sqrt();
        assert!(
            (c.end_s - half_depth_end).abs() < 0.15,
            "end at {} px, half depth at {half_depth_end}",
            c.end_s
        );
        // The tip direction from a line fitted to the last 5 %: detected points stop 3.5 px
        // short of the end (`END_TRIM_PX`) and the curve goes on from there along its last
        // direction, so on an arc the fitted direction lags the arc's mid-span tangent by
        // about what the arc turns over 2 px (measured 0.65°, 0.76° over 2 px). A physical
        // free end is straight, where the lag vanishes.
        let dir = c.direction_between(0.95 * len, len);
        let (_, mid) = arc(root, r, 0.975 * len);
        let lag = (dir[0] * mid[1] - dir[1] * mid[0])
            .atan2(dir[0] * mid[0] + dir[1] * mid[1])
            .to_degrees();
        let turn_over_2px = (2.0 / r).to_degrees();
        assert!(lag > 0.0 && lag < turn_over_2px, "lag {lag:.3}°");
        assert!(c.residual_px < 1e-3);
    }

    /// The case that once failed (an H.264 frame at 1024², `bench/video.json`: a frame's
    /// length came out −4·10⁸ mm): the detected points run 5 px past a line that ends
    /// before them, so the depth 2 px behind the last point is already the background's.
    /// The end is found behind the last point, at the line's own half-depth end.
    #[test]
    fn points_that_overrun_the_line_put_the_end_at_the_line_not_at_infinity() {
        let (w, h, y0, x_end) = (160, 100, 50.0, 115.0);
        let mut data = vec![0f32; w * h];
        for y in 0..h {
            for x in 0..w {
                let dx = (x as f64 - x_end).max(0.0);
                let d = dx.hypot(y as f64 - y0);
                data[y * w + x] = (0.8 - 0.5 * (-d * d / (2.0 * 0.64)).exp()) as f32;
            }
        }
        let img = Image::new(w, h, data);
        let root = [20.0, y0];
        let raw: Vec<[f64; 2]> = (0..)
            .map(|i| 22.0 + 1.5 * i as f64)
            .take_while(|&x| x <= x_end + 5.0)
            .map(|x| [x, y0])
            .collect();
        let c = build(&img, Polarity::Dark, root, &raw).expect("a curve");
        let half_depth_end = x_end - root[0] + 0.8 * (2.0 * 2f64.ln()).sqrt();
        assert!(
            (c.end_s - half_depth_end).abs() < 0.15,
            "end at {} px, the line's half depth at {half_depth_end} px",
            c.end_s
        );
    }

    const TAIL_LEN: f64 = 630.0;

    /// The first mode's tangent, ψ ∝ φ₁′, scaled to `tip_deg` at the tip: it satisfies
    /// the free end's conditions (ψ′ = ψ″ = 0 at the tip).
    fn first_mode(tip_deg: f64) -> impl Fn(f64) -> f64 {
        let beta = 1.875_104_068_7_f64;
        let sigma = (beta.cosh() + beta.cos()) / (beta.sinh() + beta.sin());
        let slope = move |x: f64| {
            (beta * x).sinh() + (beta * x).sin() - sigma * ((beta * x).cosh() - (beta * x).cos())
        };
        move |x| tip_deg.to_radians() * slope(x) / slope(1.0)
    }

    /// A cantilever bent by a point load at its tip, ψ = θ (2x − x²): no moment at the end
    /// (ψ′ = 0) but a shear (ψ″ ≠ 0).
    fn tip_loaded(tip_deg: f64) -> impl Fn(f64) -> f64 {
        move |x| tip_deg.to_radians() * (2.0 * x - x * x)
    }

    /// A beam of 630 px whose tangent is ψ(s / L): points every px up to 3.5 px short of
    /// the tip, as tracking hands them over, each displaced across the tangent by
    /// `noise(i)`; and the exact centreline every 1/16 px.
    fn bent_tail(
        psi: &impl Fn(f64) -> f64,
        noise: impl Fn(usize) -> f64,
    ) -> (Curve, Vec<[f64; 2]>) {
        let len = TAIL_LEN;
        let psi = |s: f64| psi(s / len);
        // the exact centreline at every 1/16 px, by the midpoint rule
        let mut exact = vec![[0.0, 0.0]];
        let h = 1.0 / 16.0;
        for i in 0..(len / h) as usize {
            let (sn, cs) = psi((i as f64 + 0.5) * h).sin_cos();
            let [x, y] = exact[i];
            exact.push([x + h * sn, y + h * cs]);
        }
        let at = |s: f64| exact[(s / h).round() as usize];
        let mut points = Vec::new();
        let mut s = Vec::new();
        for i in 0..=(len - END_TRIM_PX) as usize {
            let (p, t) = (at(i as f64), psi(i as f64));
            let e = noise(i);
            points.push([p[0] + e * t.cos(), p[1] - e * t.sin()]);
            s.push(i as f64);
        }
        let curve = Curve {
            points,
            s,
            end_s: len,
            residual_px: 0.0,
            end_blur_px: None,
            end_on_block: false,
        };
        (curve, exact)
    }

    /// The line through the exact centreline's last 5 %, towards the tip.
    fn five_percent_line(exact: &[[f64; 2]]) -> [f64; 2] {
        let from = ((0.95 * TAIL_LEN) * 16.0) as usize;
        let (_, d) = super::super::clamp::fit_line(&exact[from..]).unwrap();
        let run = [
            exact[exact.len() - 1][0] - exact[from][0],
            exact[exact.len() - 1][1] - exact[from][1],
        ];
        if d[0] * run[0] + d[1] * run[1] < 0.0 {
            [-d[0], -d[1]]
        } else {
            d
        }
    }

    fn angle_between(a: [f64; 2], b: [f64; 2]) -> f64 {
        (a[0] * b[1] - a[1] * b[0])
            .atan2(a[0] * b[0] + a[1] * b[1])
            .to_degrees()
    }

    /// The 5 % line's error from the fit, without noise, and the free end's miss, px.
    fn fit_errors(psi: &impl Fn(f64) -> f64, load: EndLoad) -> (f64, f64) {
        let len = TAIL_LEN;
        let (curve, exact) = bent_tail(psi, |_| 0.0);
        let fit = curve.free_end_fit(0.8 * len, len, load).unwrap();
        let off = angle_between(five_percent_line(&exact), fit.direction_over(0.05 * len));
        let (end, tip) = (fit.end(), exact[exact.len() - 1]);
        (off, (end[0] - tip[0]).hypot(end[1] - tip[1]))
    }

    #[test]
    fn the_free_ends_shape_gives_the_last_5_percents_line_from_a_longer_tail() {
        let len = TAIL_LEN;
        let mode = first_mode(100.0);
        let (off, miss) = fit_errors(&mode, EndLoad::Free);
        assert!(
            off.abs() < 0.005,
            "the 5 % line from the fit is {off:.4}° off"
        );
        assert!(miss < 0.02, "the free end is {miss:.3} px off");
        // with 0.1 px of independent noise on every point: the rotation's error against
        // the line through the last 5 %'s points alone (the ratio the fit's basis
        // predicts is 0.38 for a tail of 20 %)
        let truth = five_percent_line(&bent_tail(&mode, |_| 0.0).1);
        let mut rng = crate::synth::raster::Rng::new(7);
        let (mut by_fit, mut by_line) = (0.0, 0.0);
        let trials = 200;
        for _ in 0..trials {
            let draws: Vec<f64> = (0..700).map(|_| 0.1 * rng.normal()).collect();
            let (noisy, _) = bent_tail(&mode, |i| draws[i]);
            let fit = noisy.free_end_fit(0.8 * len, len, EndLoad::Free).unwrap();
            by_fit += angle_between(truth, fit.direction_over(0.05 * len)).powi(2);
            by_line += angle_between(truth, noisy.direction_between(0.95 * len, len)).powi(2);
        }
        let (by_fit, by_line) = (
            (by_fit / trials as f64).sqrt(),
            (by_line / trials as f64).sqrt(),
        );
        eprintln!("rotation RMS: {by_fit:.4}° by the fit, {by_line:.4}° by the 5 % line");
        assert!(by_fit < 0.5 * by_line, "{by_fit:.4}° against {by_line:.4}°");
    }

    /// A shear at the end (a point load at the tip) leaves a t³ term that the free end's
    /// shape has no place for: its 5 % line is then off by about 0.07 % of the tip's
    /// angle, which the sheared shape takes back.
    #[test]
    fn a_shear_at_the_end_is_fitted_where_the_free_ends_shape_would_miss_it() {
        let loaded = tip_loaded(120.0);
        let (free_off, _) = fit_errors(&loaded, EndLoad::Free);
        assert!(
            (0.05..0.12).contains(&free_off.abs()),
            "the free end's shape on a sheared end: {free_off:.4}°"
        );
        let (off, miss) = fit_errors(&loaded, EndLoad::Sheared);
        assert!(
            off.abs() < 0.005,
            "the sheared shape's 5 % line is {off:.4}° off"
        );
        assert!(miss < 0.02, "the sheared shape's end is {miss:.3} px off");
        // and on a free end the sheared shape is unbiased too, only noisier
        let (off, miss) = fit_errors(&first_mode(100.0), EndLoad::Sheared);
        assert!(off.abs() < 0.005 && miss < 0.02, "{off:.4}°, {miss:.3} px");
    }
}
