//! The `ridge` detector: a sub-pixel curvilinear-line detector of Steger's kind (C. Steger,
//! "An unbiased detector of curvilinear structures", IEEE Trans. PAMI 20(2), 113–125, 1998).
//!
//! At a pixel the Gaussian-derivative Hessian gives the direction across the line (its
//! eigenvector of largest |λ|, with the sign fixed by the polarity: a dark line is a
//! valley, λ > 0) and the line centre is where the first directional derivative vanishes,
//! t = −(n·∇r)/(nᵀHn) from the pixel; the point is accepted when it falls inside the pixel.
//! The beam is thinner than a pixel at usual scales, so it images as one blurred line, not
//! as two edges: one extremum across it, which this criterion finds directly.
//!
//! Tracking searches only along the normals of the centreline predicted from earlier
//! frames; [`acquire`] runs the detector over the whole frame and links points from the
//! root outwards when there is no prediction.

use super::image::{Image, Jet, Kernels};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Polarity {
    /// Dark beam on a bright background.
    Dark,
    /// Bright beam on a dark background.
    Bright,
}

impl Polarity {
    /// +1 for a valley (dark line), −1 for a ridge.
    pub fn sign(self) -> f64 {
        match self {
            Polarity::Dark => 1.0,
            Polarity::Bright => -1.0,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Polarity::Dark => "dark (the beam darker than its background)",
            Polarity::Bright => "bright (the beam brighter than its background)",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinePoint {
    pub p: [f64; 2],
    /// Unit normal across the line.
    pub n: [f64; 2],
    /// Scale-normalised line strength σ²|λ| (in image units, 0..1 full scale).
    pub strength: f64,
}

/// What lies behind the line, as far as its centre is concerned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backdrop {
    /// Level across the line: Steger's offset as it is.
    Even,
    /// Sloped across the line (folds, a gradient): a backdrop's slope g adds g to the
    /// smoothed profile's derivative and moves Steger's zero by g/r″, a pixel for a thin
    /// dark strip crossing a fold; so the slope is measured beside the line and taken off
    /// ([`backdrop_slope`]). It costs two more jets a point and some noise on an even
    /// backdrop (the 640² moderate scene: 0.025 → 0.030 px), so only where setup found
    /// the backdrop uneven.
    Sloped,
}

/// The backdrop's slope along `n` at pixel `q`: the mean of the smoothed derivative along
/// `n` at two pixels symmetric about `q`, 3σ + 2 px out. A symmetric line's own
/// derivative is odd about its centre and cancels in the mean (its tail there is under
/// e^−4.5 of its peak); a backdrop's is even, and the mean of two symmetric samples of a
/// derivative is its value at the centre for any quadratic backdrop. Where either pixel
/// is outside the image, 0 (Steger's offset as it is).
fn backdrop_slope(img: &Image, k: &Kernels, (qx, qy): (i64, i64), n: [f64; 2]) -> f64 {
    let reach = (3.0 * k.sigma + 2.0).ceil();
    let (ox, oy) = ((reach * n[0]).round() as i64, (reach * n[1]).round() as i64);
    if !(jet_fits(img, qx + ox, qy + oy) && jet_fits(img, qx - ox, qy - oy)) {
        return 0.0;
    }
    let (a, b) = (
        Jet::at(img, k, qx + ox, qy + oy),
        Jet::at(img, k, qx - ox, qy - oy),
    );
    0.5 * ((a.rx + b.rx) * n[0] + (a.ry + b.ry) * n[1])
}

/// Whether a pixel lies a pixel inside the image's valid region, where [`refine`] takes
/// a jet.
fn jet_fits(img: &Image, x: i64, y: i64) -> bool {
    let v = img.valid;
    x > v.x0 as i64 && y > v.y0 as i64 && x < v.x1 as i64 - 1 && y < v.y1 as i64 - 1
}

/// Refines a guess to the line centre by Steger's criterion, moving at most two pixels.
pub fn refine(
    img: &Image,
    k: &Kernels,
    (pol, backdrop): (Polarity, Backdrop),
    guess: [f64; 2],
) -> Option<LinePoint> {
    let (mut qx, mut qy) = (guess[0].round() as i64, guess[1].round() as i64);
    for _ in 0..3 {
        if !jet_fits(img, qx, qy) {
            return None;
        }
        let jet = Jet::at(img, k, qx, qy);
        let (l, n) = jet.principal();
        if l * pol.sign() <= 0.0 {
            return None;
        }
        let t = match backdrop {
            Backdrop::Even => jet.line_offset(n)?,
            Backdrop::Sloped => jet.line_offset_on_slope(n, backdrop_slope(img, k, (qx, qy), n))?,
        };
        let (dx, dy) = (t * n[0], t * n[1]);
        // 0.55, not 0.5: a line exactly between two pixel centres is ±0.5 from both, and a
        // strict test would reject it from both sides. The Taylor step overshoots a
        // Gaussian profile (0.557 px from 0.5 px for a 1 px line at σ = 1.2 px), so such a
        // line is still rejected and the station is missed; accepting up to 0.6 keeps those
        // points with their 0.05 px bias, which measured worse on the extreme scene (tip
        // rotation 0.178° → 0.213° RMS) and is not done.
        if dx.abs() <= 0.55 && dy.abs() <= 0.55 {
            return Some(LinePoint {
                p: [qx as f64 + dx, qy as f64 + dy],
                n,
                strength: l.abs() * k.sigma * k.sigma,
            });
        }
        if dx.abs() > 2.5 || dy.abs() > 2.5 {
            return None;
        }
        qx += dx.round() as i64;
        qy += dy.round() as i64;
    }
    None
}

/// Searches along `n` from `c` within ±`band` px for the line, then refines it.
/// The coarse search takes the extremum of the raw profile (three samples along the
/// tangent averaged), preferring positions near the prediction.
pub fn search_normal(
    img: &Image,
    k: &Kernels,
    (pol, backdrop): (Polarity, Backdrop),
    c: [f64; 2],
    n: [f64; 2],
    band: f64,
) -> Option<LinePoint> {
    let steps = band.ceil() as i64;
    let t = [-n[1], n[0]];
    let mut best = (f64::INFINITY, 0i64);
    let mut prof = Vec::with_capacity((2 * steps + 1) as usize);
    for j in -steps..=steps {
        let (x, y) = (c[0] + j as f64 * n[0], c[1] + j as f64 * n[1]);
        if !img.inside(x, y, 1.0) {
            prof.push(f64::NAN);
            continue;
        }
        let v = (img.bilinear(x - t[0], y - t[1])
            + img.bilinear(x, y)
            + img.bilinear(x + t[0], y + t[1])) as f64;
        prof.push(v);
    }
    for (i, j) in (-steps..=steps).enumerate() {
        let v = prof[i];
        if v.is_nan() {
            continue;
        }
        let score = pol.sign() * v + 1e-4 * (j as f64).abs();
        if score < best.0 {
            best = (score, j);
        }
    }
    if !best.0.is_finite() {
        return None;
    }
    let j = best.1 as f64;
    let lp = refine(img, k, (pol, backdrop), [c[0] + j * n[0], c[1] + j * n[1]])?;
    // must lie within the band of the prediction
    let off = (lp.p[0] - c[0]) * n[0] + (lp.p[1] - c[1]) * n[1];
    (off.abs() <= band + 0.5).then_some(lp)
}

/// All Steger points of a frame whose strength exceeds `threshold`, as a per-pixel map.
pub struct PointMap {
    pub width: usize,
    pub height: usize,
    pub points: Vec<LinePoint>,
    /// index into `points` + 1, per pixel (0: none)
    pub at: Vec<u32>,
}

/// Runs the detector at every pixel (separable filtering), keeping points of the given
/// polarity above `threshold`, or above a noise-based threshold when `None`.
pub fn detect_all(
    img: &Image,
    k: &Kernels,
    pol: Polarity,
    threshold: Option<f64>,
    keep: impl Fn(usize, usize) -> bool + Sync,
) -> PointMap {
    detect_all_mad(img, k, pol, threshold, 10.0, keep)
}

/// As [`detect_all`], with the noise threshold at `k_mad` robust σ above the median.
pub fn detect_all_mad(
    img: &Image,
    k: &Kernels,
    pol: Polarity,
    threshold: Option<f64>,
    k_mad: f64,
    keep: impl Fn(usize, usize) -> bool + Sync,
) -> PointMap {
    let (w, h) = (img.width, img.height);
    if w == 0 || h == 0 {
        return PointMap {
            width: w,
            height: h,
            points: Vec::new(),
            at: Vec::new(),
        };
    }
    let taps = SeparableTaps::new(k);
    let r = taps.radius;
    // Bands of rows in parallel, each streaming through its own ring; their points are
    // joined in row order, as one pass would have found them.
    let rows = r..h.saturating_sub(r);
    let bands = rayon::current_num_threads().min(rows.len() / 64).max(1);
    let per = rows.len().div_ceil(bands);
    let parts: Vec<Band> = (0..bands)
        .into_par_iter()
        .map(|b| {
            let own = rows.start + b * per..(rows.start + (b + 1) * per).min(rows.end);
            detect_band(img, &taps, own, pol, threshold, &keep)
        })
        .collect();
    let (mut sampled, mut cand) = (Vec::new(), Vec::new());
    for part in parts {
        sampled.extend(part.sampled);
        cand.extend(part.candidates);
    }
    let thr = threshold.unwrap_or_else(|| mad_threshold(sampled, k_mad));
    let mut map = PointMap {
        width: w,
        height: h,
        points: Vec::new(),
        at: vec![0; w * h],
    };
    for c in cand {
        if c.strength >= thr {
            map.points.push(LinePoint {
                p: c.p,
                n: c.n,
                strength: c.strength,
            });
            map.at[c.y * w + c.x] = map.points.len() as u32;
        }
    }
    map
}

/// The Gaussian and its derivatives as f32 taps, the first derivative mirrored:
/// correlation with the mirrored kernel is convolution with it.
struct SeparableTaps {
    radius: usize,
    sigma: f64,
    g: Vec<f32>,
    g1_mirrored: Vec<f32>,
    g2: Vec<f32>,
}

impl SeparableTaps {
    fn new(k: &Kernels) -> Self {
        let (g, g1, g2) = kernels_of(k);
        let f32s = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
        SeparableTaps {
            radius: k.radius as usize,
            sigma: k.sigma,
            g: f32s(&g),
            g1_mirrored: f32s(&g1.iter().rev().copied().collect::<Vec<f64>>()),
            g2: f32s(&g2),
        }
    }

    fn len(&self) -> usize {
        2 * self.radius + 1
    }

    /// Row `yy` smoothed, differentiated once and twice along x (borders replicated),
    /// into `a`, `b` and `c`; `padded` is scratch of the row's width plus 2r.
    fn horizontal(
        &self,
        img: &Image,
        yy: usize,
        padded: &mut [f32],
        (a, b, c): (&mut [f32], &mut [f32], &mut [f32]),
    ) {
        let (w, r) = (img.width, self.radius);
        img.row_f32(yy, &mut padded[r..r + w]);
        let (first, last) = (padded[r], padded[r + w - 1]);
        padded[..r].fill(first);
        padded[r + w..].fill(last);
        // slices of exactly w let the compiler drop the bounds checks and vectorise
        let (a, b, c) = (&mut a[..w], &mut b[..w], &mut c[..w]);
        a.fill(0.0);
        b.fill(0.0);
        c.fill(0.0);
        for i in 0..self.len() {
            let src = &padded[i..i + w];
            let (ka, kb, kc) = (self.g[i], self.g1_mirrored[i], self.g2[i]);
            for x in 0..w {
                a[x] += ka * src[x];
                b[x] += kb * src[x];
                c[x] += kc * src[x];
            }
        }
    }
}

/// A pixel whose sub-pixel line point lies within it, before the strength threshold.
struct Candidate {
    x: usize,
    y: usize,
    p: [f64; 2],
    n: [f64; 2],
    strength: f64,
}

/// One band's candidates and its sample of strengths for the noise threshold.
struct Band {
    sampled: Vec<f32>,
    candidates: Vec<Candidate>,
}

/// The line candidates of rows `rows`. Separable passes tap by tap over whole rows: the
/// inner loops are plain multiply-adds over contiguous memory, which the compiler
/// vectorises. The frame streams through: the horizontal pass keeps the last 2r + 1 rows
/// in a ring, so memory stays at a few rows whatever the frame's size.
fn detect_band(
    img: &Image,
    taps: &SeparableTaps,
    rows: std::ops::Range<usize>,
    pol: Polarity,
    threshold: Option<f64>,
    keep: &(impl Fn(usize, usize) -> bool + Sync),
) -> Band {
    let (w, h, r, n) = (img.width, img.height, taps.radius, taps.len());
    let ring_of = || vec![vec![0.0f32; w]; n];
    let (mut hs, mut hd, mut hdd) = (ring_of(), ring_of(), ring_of());
    let mut padded = vec![0.0f32; w + 2 * r];
    let clamp_row = |yy: i64| yy.clamp(0, h as i64 - 1) as usize;
    // ring slot of source row yy (rows past the frame's edges repeat the edge rows)
    let slot_of = |yy: usize| yy % n;
    let mut filled_to = rows.start.saturating_sub(r); // rows before it are in the ring
    let mut acc = [(); 5].map(|_| vec![0.0f32; w]);
    let mut band = Band {
        sampled: Vec::new(),
        candidates: Vec::new(),
    };
    let sigma2 = taps.sigma * taps.sigma;
    for y in rows {
        while filled_to <= (y + r).min(h - 1) {
            let slot = slot_of(filled_to);
            let rings = (&mut hs[slot][..], &mut hd[slot][..], &mut hdd[slot][..]);
            taps.horizontal(img, filled_to, &mut padded, rings);
            filled_to += 1;
        }
        acc.iter_mut().for_each(|a| a.fill(0.0));
        let [arx, ary, arxx, arxy, aryy] = &mut acc;
        let (arx, ary, arxx, arxy, aryy) = (
            &mut arx[..w],
            &mut ary[..w],
            &mut arxx[..w],
            &mut arxy[..w],
            &mut aryy[..w],
        );
        for i in 0..n {
            let s = slot_of(clamp_row(y as i64 + i as i64 - r as i64));
            let (s_row, d_row, dd_row) = (&hs[s][..w], &hd[s][..w], &hdd[s][..w]);
            let (ka, kb, kc) = (taps.g[i], taps.g1_mirrored[i], taps.g2[i]);
            for x in 0..w {
                arx[x] += ka * d_row[x];
                ary[x] += kb * s_row[x];
                arxx[x] += ka * dd_row[x];
                arxy[x] += kb * d_row[x];
                aryy[x] += kc * s_row[x];
            }
        }
        for x in r..w.saturating_sub(r) {
            if !keep(x, y) {
                continue;
            }
            let (rxx, rxy, ryy) = (arxx[x] as f64, arxy[x] as f64, aryy[x] as f64);
            // With a threshold given, most pixels are dismissed before the eigenvalues:
            // |λ| ≤ max(|rxx|, |ryy|) + |rxy| (Gershgorin), with a margin for rounding.
            if let Some(t) = threshold {
                if (rxx.abs().max(ryy.abs()) + rxy.abs()) * sigma2 * (1.0 + 1e-6) < t {
                    continue;
                }
            }
            let jet = Jet {
                v: 0.0,
                rx: arx[x] as f64,
                ry: ary[x] as f64,
                rxx,
                rxy,
                ryy,
            };
            let (l, nn) = jet.principal();
            if l * pol.sign() <= 0.0 {
                continue;
            }
            let s = (l.abs() * sigma2) as f32;
            if (y * w + x).is_multiple_of(7) && s > 0.0 {
                band.sampled.push(s);
            }
            if let Some(t) = jet.line_offset(nn) {
                let (dx, dy) = (t * nn[0], t * nn[1]);
                if dx.abs() <= 0.55 && dy.abs() <= 0.55 {
                    band.candidates.push(Candidate {
                        x,
                        y,
                        p: [x as f64 + dx, y as f64 + dy],
                        n: nn,
                        strength: s as f64,
                    });
                }
            }
        }
    }
    band
}

/// The strength threshold `k_mad` robust standard deviations above the sampled median.
fn mad_threshold(mut sampled: Vec<f32>, k_mad: f64) -> f64 {
    if sampled.is_empty() {
        return f64::INFINITY;
    }
    sampled.sort_by(|a, b| a.total_cmp(b));
    let med = sampled[sampled.len() / 2] as f64;
    let mut d: Vec<f64> = sampled.iter().map(|s| (*s as f64 - med).abs()).collect();
    d.sort_by(|a, b| a.total_cmp(b));
    let mad = d[d.len() / 2];
    med + k_mad * 1.4826 * mad.max(1e-6)
}

fn kernels_of(k: &Kernels) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    k.parts()
}

impl PointMap {
    /// Points within `radius` of `c`.
    pub fn near(&self, c: [f64; 2], radius: f64) -> Vec<usize> {
        let r = radius.ceil() as i64;
        let (cx, cy) = (c[0].round() as i64, c[1].round() as i64);
        let mut out = Vec::new();
        for y in (cy - r).max(0)..=(cy + r).min(self.height as i64 - 1) {
            for x in (cx - r).max(0)..=(cx + r).min(self.width as i64 - 1) {
                let id = self.at[y as usize * self.width + x as usize];
                if id > 0 {
                    let p = self.points[id as usize - 1].p;
                    if (p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2) <= radius * radius {
                        out.push(id as usize - 1);
                    }
                }
            }
        }
        out
    }

    /// Walks from `start` in direction `dir`, step by step to the next point ahead, allowing
    /// gaps up to `max_gap` px and turns up to 35° per step. Returns the ordered chain.
    pub fn walk(
        &self,
        start: [f64; 2],
        dir: [f64; 2],
        max_gap: f64,
        max_len: f64,
    ) -> Vec<[f64; 2]> {
        let mut chain = vec![start];
        let mut used = std::collections::HashSet::new();
        let mut p = start;
        let mut d = dir;
        let mut len = 0.0;
        while len < max_len {
            let mut best: Option<(f64, usize)> = None;
            let mut radius = 2.0;
            while radius <= max_gap && best.is_none() {
                for id in self.near(p, radius) {
                    if used.contains(&id) {
                        continue;
                    }
                    let q = self.points[id].p;
                    let (vx, vy) = (q[0] - p[0], q[1] - p[1]);
                    let dist = (vx * vx + vy * vy).sqrt();
                    if dist < 0.6 {
                        continue;
                    }
                    let cos = (vx * d[0] + vy * d[1]) / dist;
                    if cos < 0.82 {
                        continue;
                    }
                    let score = dist * (2.0 - cos);
                    if best.map(|b| score < b.0).unwrap_or(true) {
                        best = Some((score, id));
                    }
                }
                radius += 1.0;
            }
            let Some((_, id)) = best else { break };
            // mark everything close behind as used so the walk cannot turn back
            for j in self.near(p, 1.2) {
                used.insert(j);
            }
            used.insert(id);
            let q = self.points[id].p;
            let (vx, vy) = (q[0] - p[0], q[1] - p[1]);
            let dist = (vx * vx + vy * vy).sqrt();
            // smooth the direction over the last few steps
            d = [0.6 * d[0] + 0.4 * vx / dist, 0.6 * d[1] + 0.4 * vy / dist];
            let dn = (d[0] * d[0] + d[1] * d[1]).sqrt();
            d = [d[0] / dn, d[1] / dn];
            len += dist;
            p = q;
            chain.push(q);
        }
        chain
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A dark line (σ_line 1 px, 0.25 deep) vertical at x0 on a backdrop sloping 0.03 a
    /// pixel across it (a fold's steepest, 30 % of 0.8 every 60 px): Steger's zero moves
    /// by the slope over the profile's curvature, a large share of a pixel; taken against
    /// the slope beside the line it is back within the detector's pixel locking.
    #[test]
    fn a_sloped_backdrop_does_not_move_the_line_once_its_slope_is_taken_off() {
        let (w, h) = (64, 64);
        let k = Kernels::new(1.2);
        let mut worst = [0.0f64; 2];
        for step in 0..8 {
            // off the half-pixel, where the Taylor step overshoots 0.55 from both sides
            let x0 = 31.0 + (step as f64 + 0.5) / 8.0;
            let mut data = vec![0f32; w * h];
            for y in 0..h {
                for x in 0..w {
                    let d = x as f64 - x0;
                    data[y * w + x] = (0.6 + 0.03 * d - 0.25 * (-d * d / 2.0).exp()) as f32;
                }
            }
            let img = Image::new(w, h, data);
            for (i, backdrop) in [Backdrop::Even, Backdrop::Sloped].into_iter().enumerate() {
                let lp = refine(&img, &k, (Polarity::Dark, backdrop), [x0.round(), 32.0])
                    .unwrap_or_else(|| panic!("{backdrop:?} at {x0}: no line"));
                worst[i] = worst[i].max((lp.p[0] - x0).abs());
            }
        }
        assert!(
            worst[0] > 0.2,
            "the slope moves Steger's centre: {} px",
            worst[0]
        );
        assert!(worst[1] < 0.06, "taken off, it does not: {} px", worst[1]);
    }

    /// A straight dark line of Gaussian profile (σ_line = 1 px, 40 % deep) on a level
    /// background, through (x0, 32) at `tilt_deg` from the image's vertical.
    fn line_image(x0: f64, tilt_deg: f64) -> (Image<'static>, [f64; 2]) {
        let (w, h) = (64, 64);
        let t = tilt_deg.to_radians();
        let n = [t.cos(), t.sin()]; // the line's normal
        let mut data = vec![0f32; w * h];
        for y in 0..h {
            for x in 0..w {
                let d = (x as f64 - x0) * n[0] + (y as f64 - 32.0) * n[1];
                data[y * w + x] = (0.8 - 0.4 * (-d * d / 2.0).exp()) as f32;
            }
        }
        (Image::new(w, h, data), n)
    }

    /// Steger's offset comes from a Taylor step at the pixel centre, exact for a parabolic
    /// profile. For a Gaussian one of σ_l seen at σ (s² = σ_l² + σ²) the step from a pixel
    /// x off the line is x / (1 − x²/s²): the point lands x³/(s² − x²) beyond the line. That
    /// is the detector's pixel locking: 0 on a pixel centre, 0.057 px half-way between
    /// (σ_l = 1, σ = 1.2), about 0.02 px RMS over all offsets. The sampled image and
    /// kernels make it 0.55–0.9 of that (measured 0.051 px at 0.5, 0.0037 px at 0.25).
    fn taylor_bias(x: f64) -> f64 {
        let s2 = 1.0 + 1.2 * 1.2;
        x * x * x / (s2 - x * x)
    }

    /// `d` is the bias predicted for a pixel `x` off the line: within 1.1 of it (and a
    /// thousandth of a pixel), and at least half of it where it exceeds 0.005 px.
    fn has_the_taylor_bias(d: f64, x: f64) -> bool {
        let p = -taylor_bias(x);
        d.abs() <= 1.1 * p.abs() + 1e-3 && (p.abs() < 5e-3 || d / p >= 0.5)
    }

    #[test]
    fn refinement_finds_a_line_at_a_known_subpixel_offset_with_its_predicted_bias() {
        let k = Kernels::new(1.2);
        let mut worst = 0.0f64;
        for tilt in [0.0, 7.0, 30.0] {
            for offset in [0.0, 0.25, 0.45, -0.37, 0.81] {
                let x0 = 30.0 + offset;
                let (img, n) = line_image(x0, tilt);
                // Newton's step converges from the pixel nearest a guess within about
                // 0.9 px of the line (further it overshoots; the normal search is for that)
                for start in [-0.4, 0.0, 0.4] {
                    let guess = [x0 + start * n[0], 32.0 + start * n[1]];
                    let lp = refine(&img, &k, (Polarity::Dark, Backdrop::Even), guess)
                        .unwrap_or_else(|| panic!("no line from {guess:?}"));
                    let d = (lp.p[0] - x0) * n[0] + (lp.p[1] - 32.0) * n[1];
                    assert!((lp.n[0] * n[0] + lp.n[1] * n[1]).abs() > 0.9999);
                    // the pixel it was accepted at is one of those beside the line, and the
                    // point lies where that pixel's Taylor step puts it
                    let beside = [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)]
                        .map(|(i, j)| [x0.floor() + i, 31.0 + j]);
                    let x_of = |q: [f64; 2]| (x0 - q[0]) * n[0] + (32.0 - q[1]) * n[1];
                    assert!(
                        beside.iter().any(|&q| has_the_taylor_bias(d, -x_of(q))),
                        "tilt {tilt}, offset {offset}: {d} px against {:?}",
                        beside.map(|q| taylor_bias(x_of(q)))
                    );
                    worst = worst.max(d.abs());
                }
                // the wrong polarity sees no line
                assert!(refine(&img, &k, (Polarity::Bright, Backdrop::Even), [x0, 32.0]).is_none());
            }
        }
        // measured: 0.072 px at 30° of tilt, where the nearest pixel can be 0.6 px off
        eprintln!("worst pixel-locking error {worst:.3} px");
        // A line exactly half-way between pixel centres is rejected from both (see the
        // acceptance test in `refine`): the tracker misses that station.
        let (img, _) = line_image(30.5, 0.0);
        assert!(refine(&img, &k, (Polarity::Dark, Backdrop::Even), [30.5, 32.0]).is_none());
        assert!(refine(&img, &k, (Polarity::Dark, Backdrop::Even), [30.45, 32.0]).is_none());
    }

    #[test]
    fn the_normal_search_finds_the_line_within_its_band_and_not_beyond() {
        let k = Kernels::new(1.2);
        let (img, _) = line_image(35.3, 0.0);
        let found = search_normal(
            &img,
            &k,
            (Polarity::Dark, Backdrop::Even),
            [31.0, 32.0],
            [1.0, 0.0],
            6.0,
        )
        .expect("4.3 px away in a 6 px band");
        assert!(
            has_the_taylor_bias(found.p[0] - 35.3, 35.0 - 35.3),
            "{:?}",
            found.p
        );
        assert!(search_normal(
            &img,
            &k,
            (Polarity::Dark, Backdrop::Even),
            [25.0, 32.0],
            [1.0, 0.0],
            3.0
        )
        .is_none());
    }
}
