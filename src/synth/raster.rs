//! Drawing one exposure: the beam as a strip of its physical thickness seen through a
//! Gaussian point-spread function, integrated over each pixel by supersampling and over
//! the shutter by averaging sub-exposures; then the clamp block, background illumination,
//! clutter, flicker, shot and read noise and hot pixels.
//!
//! Across a locally straight strip of width t blurred by G_σ the blocked fraction at
//! distance d from its centre is ½[erf((d + t/2)/(σ√2)) − erf((d − t/2)/(σ√2))]; it is
//! tabulated once per scene. Only pixels within a few σ of the curve are visited.

pub use crate::special::erf;

/// How the strip's free end is drawn.
#[derive(Debug, Clone, Copy)]
pub struct EndDrawing {
    /// The blur along the strip at its end, px.
    pub sigma_px: f64,
    /// A half-disc cap of this radius beyond the end (a stroked line's round cap); None
    /// for a flat cut.
    pub cap_radius_px: Option<f64>,
}

/// The blocked fraction at `along` px beyond the end and `across` px from the strip's
/// axis due to a half-disc cap of `radius` beyond a flat end, blurred by a Gaussian σ:
/// ∫ g_σ(across − y) [Φ((√(r² − y²) − along)/σ) − Φ(−along/σ)] dy over |y| < r, by the
/// midpoint rule on 48 strips (the flat end's own part is the across-profile times
/// Φ(−along/σ)).
pub fn blurred_cap(along: f64, across: f64, radius: f64, sigma: f64) -> f64 {
    if along < -radius - 5.0 * sigma
        || along > radius + 5.0 * sigma
        || across.abs() > radius + 5.0 * sigma
    {
        return 0.0;
    }
    const STRIPS: usize = 48;
    let dy = 2.0 * radius / STRIPS as f64;
    let k = 1.0 / (sigma * std::f64::consts::SQRT_2);
    let phi = |x: f64| 0.5 * (1.0 + erf(x * k));
    let flat = phi(-along);
    let norm = 1.0 / (sigma * (2.0 * std::f64::consts::PI).sqrt());
    (0..STRIPS)
        .map(|i| {
            let y = -radius + (i as f64 + 0.5) * dy;
            let g = norm * (-0.5 * ((across - y) / sigma).powi(2)).exp();
            let x_cap = (radius * radius - y * y).max(0.0).sqrt();
            g * (phi(x_cap - along) - flat)
        })
        .sum::<f64>()
        * dy
}

/// Tabulated cross-profile of the blurred strip.
pub struct Profile {
    step: f64,
    table: Vec<f32>,
    pub radius: f64,
}

impl Profile {
    pub fn new(width_px: f64, sigma_px: f64) -> Self {
        let sigma = sigma_px.max(1e-3);
        let radius = 0.5 * width_px + 4.5 * sigma + 0.5;
        let step = 1.0 / 512.0;
        let n = (radius / step) as usize + 2;
        let k = 1.0 / (sigma * std::f64::consts::SQRT_2);
        let table = (0..n)
            .map(|i| {
                let d = i as f64 * step;
                (0.5 * (erf((d + 0.5 * width_px) * k) - erf((d - 0.5 * width_px) * k))) as f32
            })
            .collect();
        Profile {
            step,
            table,
            radius,
        }
    }

    #[inline]
    pub fn at(&self, d: f64) -> f32 {
        let x = d / self.step;
        let i = x as usize;
        if i + 1 >= self.table.len() {
            return 0.0;
        }
        let f = (x - i as f64) as f32;
        self.table[i] * (1.0 - f) + self.table[i + 1] * f
    }

    /// Peak blocked fraction (at the centre).
    pub fn peak(&self) -> f32 {
        self.table[0]
    }
}

/// The strip's profile integrated over a whole pixel, for a locally straight line at
/// distance d from the pixel centre whose normal makes angle θ with the pixel axes:
/// (P ∗ K_θ)(d), K_θ the distribution of x cos θ + y sin θ over the unit box. Exact pixel
/// integration with one lookup, instead of s² samples per pixel.
pub struct PixelProfile {
    step: f64,
    nd: usize,
    nang: usize,
    table: Vec<f32>,
}

impl PixelProfile {
    /// The table for `profile`, built once per process: it costs about 0.2 s, and every run
    /// of a rendered experiment (and most scenes a test renders) has the same strip.
    pub fn shared(profile: &Profile) -> std::sync::Arc<PixelProfile> {
        use std::sync::{Arc, Mutex};
        type Built = Vec<((u64, Vec<f32>), Arc<PixelProfile>)>;
        static BUILT: Mutex<Built> = Mutex::new(Vec::new());
        // a poisoned lock only means another thread panicked while building: rebuild
        let mut built = BUILT.lock().unwrap_or_else(|e| e.into_inner());
        let key = (profile.radius.to_bits(), profile.table.clone());
        if let Some((_, table)) = built.iter().find(|(k, _)| *k == key) {
            return Arc::clone(table);
        }
        let table = Arc::new(PixelProfile::new(profile));
        if built.len() >= 8 {
            built.remove(0);
        }
        built.push((key, Arc::clone(&table)));
        table
    }

    pub fn new(profile: &Profile) -> Self {
        let step = 1.0 / 128.0;
        let nd = ((profile.radius + 1.0) / step) as usize + 2;
        let nang = 33;
        let m = 48;
        let mut table = vec![0.0f32; nd * nang];
        for a in 0..nang {
            let th = a as f64 / (nang - 1) as f64 * std::f64::consts::FRAC_PI_4;
            let (c, sn) = (th.cos(), th.sin());
            // the projection of m×m uniform points of the box onto the normal
            let proj: Vec<f64> = (0..m * m)
                .map(|k| {
                    let (x, y) = ((k % m) as f64 + 0.5, (k / m) as f64 + 0.5);
                    (x / m as f64 - 0.5) * c + (y / m as f64 - 0.5) * sn
                })
                .collect();
            for i in 0..nd {
                let d = i as f64 * step;
                let sum: f64 = proj.iter().map(|t| profile.at((d - t).abs()) as f64).sum();
                table[a * nd + i] = (sum / proj.len() as f64) as f32;
            }
        }
        PixelProfile {
            step,
            nd,
            nang,
            table,
        }
    }

    /// At distance d from a line with unit normal n.
    #[inline]
    pub fn at(&self, d: f64, n: [f64; 2]) -> f32 {
        let (a, b) = (n[0].abs(), n[1].abs());
        let th = a.min(b).atan2(a.max(b));
        let fa = th / std::f64::consts::FRAC_PI_4 * (self.nang - 1) as f64;
        let ia = (fa as usize).min(self.nang - 2);
        let wa = (fa - ia as f64) as f32;
        let x = d / self.step;
        let i = x as usize;
        if i + 1 >= self.nd {
            return 0.0;
        }
        let f = (x - i as f64) as f32;
        let row = |k: usize| {
            self.table[k * self.nd + i] * (1.0 - f) + self.table[k * self.nd + i + 1] * f
        };
        row(ia) * (1.0 - wa) + row(ia + 1) * wa
    }
}

#[inline]
fn seg_dist2(px: f64, py: f64, a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((px - a[0]) * dx + (py - a[1]) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (ex, ey) = (a[0] + t * dx - px, a[1] + t * dy - py);
    ex * ex + ey * ey
}

/// How strongly a curve is drawn: `overall` (a sub-exposure's share) times each
/// segment's own gain where given (a front-lit strip's highlight).
#[derive(Debug, Clone, Copy)]
pub struct Weight<'a> {
    pub overall: f32,
    pub segment_gain: Option<&'a [f32]>,
}

impl Weight<'_> {
    pub fn uniform(overall: f32) -> Self {
        Weight {
            overall,
            segment_gain: None,
        }
    }

    fn of_segment(&self, k: usize) -> f32 {
        match self.segment_gain {
            Some(g) if !g.is_empty() => self.overall * g[k.min(g.len() - 1)],
            _ => self.overall,
        }
    }
}

/// Per-frame scratch buffers for the curve coverage.
pub struct CoverageCanvas {
    pub width: usize,
    pub height: usize,
    /// Accumulated blocked fraction, averaged over sub-exposures.
    pub coverage: Vec<f32>,
    best: Vec<f32>,
    seg: Vec<u32>,
    stamp: Vec<u32>,
    touched: Vec<u32>,
    all_touched: Vec<u32>,
    pass: u32,
}

impl CoverageCanvas {
    pub fn new(width: usize, height: usize) -> Self {
        let n = width * height;
        CoverageCanvas {
            width,
            height,
            coverage: vec![0.0; n],
            best: vec![f32::INFINITY; n],
            seg: vec![0; n],
            stamp: vec![0; n],
            touched: Vec::new(),
            all_touched: Vec::new(),
            pass: 0,
        }
    }

    /// Clears what the last frame drew.
    pub fn clear(&mut self) {
        for &i in &self.all_touched {
            self.coverage[i as usize] = 0.0;
        }
        self.all_touched.clear();
    }

    /// Adds `weight` × the blurred strip along `curve` (pixel coordinates, x = column,
    /// y = row, pixel centres at integers), each pixel integrated on an s×s grid.
    /// The free end (the curve's last point) is a flat cut seen through the PSF of scale
    /// `end.sigma_px`: the across-profile times Φ(−along/σ), half strength at the end
    /// itself; with `end.cap_radius_px` a half-disc cap beyond it is added, blurred exactly.
    pub fn add_curve(
        &mut self,
        curve: &[[f64; 2]],
        profile: &Profile,
        pixel: Option<&PixelProfile>,
        supersample: usize,
        weight: Weight,
        end_drawing: EndDrawing,
    ) {
        let end_sigma = end_drawing.sigma_px;
        self.pass = self.pass.wrapping_add(1).max(1);
        self.touched.clear();
        let r = profile.radius;
        let (w, h) = (self.width as i64, self.height as i64);
        for (si, pair) in curve.windows(2).enumerate() {
            let (a, b) = (pair[0], pair[1]);
            let x0 = ((a[0].min(b[0]) - r).floor() as i64).max(0);
            let x1 = ((a[0].max(b[0]) + r).ceil() as i64).min(w - 1);
            let y0 = ((a[1].min(b[1]) - r).floor() as i64).max(0);
            let y1 = ((a[1].max(b[1]) + r).ceil() as i64).min(h - 1);
            for y in y0..=y1 {
                for x in x0..=x1 {
                    let d2 = seg_dist2(x as f64, y as f64, a, b);
                    if d2 > (r + 1.0) * (r + 1.0) {
                        continue;
                    }
                    let i = (y * w + x) as usize;
                    if self.stamp[i] != self.pass {
                        self.stamp[i] = self.pass;
                        self.best[i] = f32::INFINITY;
                        self.touched.push(i as u32);
                    }
                    if (d2 as f32) < self.best[i] {
                        self.best[i] = d2 as f32;
                        self.seg[i] = si as u32;
                    }
                }
            }
        }
        let s = supersample.max(1);
        let inv = 1.0 / (s * s) as f32;
        let nseg = curve.len() - 1;
        let end = curve[nseg];
        let before = curve[nseg - 1];
        let (ex, ey) = (end[0] - before[0], end[1] - before[1]);
        let el = (ex * ex + ey * ey).sqrt().max(1e-12);
        let dir = [ex / el, ey / el];
        let k_end = 1.0 / (end_sigma.max(0.05) * std::f64::consts::SQRT_2);
        for &i in &self.touched {
            let i = i as usize;
            let (px, py) = ((i % self.width) as f64, (i / self.width) as f64);
            let k = self.seg[i] as usize;
            let lo = k.saturating_sub(1);
            let hi = (k + 1).min(nseg - 1);
            let mut acc = 0.0f32;
            let along_c = (px - end[0]) * dir[0] + (py - end[1]) * dir[1];
            if let (Some(pp), true) = (pixel, along_c < -4.0 / k_end - 1.0) {
                // away from the free end: exact pixel integration by table
                let (mut d2, mut best) = (f64::INFINITY, k);
                for j in lo..=hi {
                    let dj = seg_dist2(px, py, curve[j], curve[j + 1]);
                    if dj < d2 {
                        d2 = dj;
                        best = j;
                    }
                }
                let (ex, ey) = (
                    curve[best + 1][0] - curve[best][0],
                    curve[best + 1][1] - curve[best][1],
                );
                let el = (ex * ex + ey * ey).sqrt().max(1e-12);
                acc = pp.at(d2.sqrt(), [-ey / el, ex / el]) * (s * s) as f32;
                if self.coverage[i] == 0.0 {
                    self.all_touched.push(i as u32);
                }
                self.coverage[i] += weight.of_segment(k) * acc * inv;
                continue;
            }
            for sy in 0..s {
                for sx in 0..s {
                    let qx = px + (sx as f64 + 0.5) / s as f64 - 0.5;
                    let qy = py + (sy as f64 + 0.5) / s as f64 - 0.5;
                    let along = (qx - end[0]) * dir[0] + (qy - end[1]) * dir[1];
                    let mut d2 = f64::INFINITY;
                    for j in lo..=hi {
                        d2 = d2.min(seg_dist2(qx, qy, curve[j], curve[j + 1]));
                    }
                    if along > -4.0 / k_end {
                        // near the free end: distance to the last segment's line, not its cap
                        let across = -(qx - end[0]) * dir[1] + (qy - end[1]) * dir[0];
                        d2 = d2.min(across * across);
                        acc += profile.at(d2.sqrt()) * (0.5 * (1.0 - erf(along * k_end))) as f32;
                        if let Some(radius) = end_drawing.cap_radius_px {
                            acc += blurred_cap(along, across, radius, end_sigma) as f32;
                        }
                    } else {
                        acc += profile.at(d2.sqrt());
                    }
                }
            }
            if self.coverage[i] == 0.0 {
                self.all_touched.push(i as u32);
            }
            self.coverage[i] += weight.of_segment(k) * acc * inv;
        }
    }

    /// Adds `weight` × a rectangle seen through the optics ([`Rectangle::cover`]): a block
    /// carried by the beam, drawn in every sub-exposure as the strip is, so it smears with it.
    pub fn add_rectangle(&mut self, rect: &Rectangle, sigma: f64, weight: f32) {
        let reach = rect.half_len.hypot(rect.half_width) + 4.0 * sigma + 2.0;
        let (w, h) = (self.width as i64, self.height as i64);
        let x0 = ((rect.centre[0] - reach).floor() as i64).max(0);
        let x1 = ((rect.centre[0] + reach).ceil() as i64).min(w - 1);
        let y0 = ((rect.centre[1] - reach).floor() as i64).max(0);
        let y1 = ((rect.centre[1] + reach).ceil() as i64).min(h - 1);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let c = rect.cover(x as f64, y as f64, sigma) as f32;
                if c <= 0.0 {
                    continue;
                }
                let i = (y * w + x) as usize;
                if self.coverage[i] == 0.0 {
                    self.all_touched.push(i as u32);
                }
                self.coverage[i] += weight * c;
            }
        }
    }
}

/// A rectangle in pixel coordinates: its centre, the unit direction of its length, and
/// its half extents along and across that direction, px.
#[derive(Debug, Clone, Copy)]
pub struct Rectangle {
    pub centre: [f64; 2],
    pub axis: [f64; 2],
    pub half_len: f64,
    pub half_width: f64,
}

impl Rectangle {
    /// The fraction of pixel (px, py) the rectangle covers seen through the optics: the
    /// product of blurred steps across its two pairs of sides (exact for a Gaussian PSF
    /// and a rectangle aligned with its own axes), with σ including the pixel's box
    /// integration (σ² + 1/12).
    pub fn cover(&self, px: f64, py: f64, sigma: f64) -> f64 {
        let (dx, dy) = (px - self.centre[0], py - self.centre[1]);
        let along = dx * self.axis[0] + dy * self.axis[1];
        let across = -dx * self.axis[1] + dy * self.axis[0];
        let k = 1.0 / ((sigma * sigma + 1.0 / 12.0).sqrt() * std::f64::consts::SQRT_2);
        let step = |d: f64| 0.5 * (1.0 + erf(d * k));
        step(self.half_len - along.abs()) * step(self.half_width - across.abs())
    }
}

/// xoshiro256** seeded by splitmix64: fast, deterministic per (seed, frame).
pub struct Rng {
    s: [u64; 4],
}

impl Rng {
    pub fn new(seed: u64) -> Self {
        let mut z = seed;
        let mut next = || {
            z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut x = z;
            x = (x ^ (x >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            x = (x ^ (x >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            x ^ (x >> 31)
        };
        Rng {
            s: [next(), next(), next(), next()],
        }
    }

    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        let result = self.s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = self.s[1] << 17;
        self.s[2] ^= self.s[0];
        self.s[3] ^= self.s[1];
        self.s[1] ^= self.s[2];
        self.s[0] ^= self.s[3];
        self.s[2] ^= t;
        self.s[3] = self.s[3].rotate_left(45);
        result
    }

    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}

/// A table of standard normal deviates, indexed by a fast stream: per-pixel noise at the
/// cost of one RNG step.
pub struct NormalTable {
    table: Vec<f32>,
}

impl NormalTable {
    pub fn new(seed: u64) -> Self {
        let mut rng = Rng::new(seed ^ 0x005e_ed0f_f00d);
        NormalTable {
            table: (0..1 << 16).map(|_| rng.normal() as f32).collect(),
        }
    }

    #[inline]
    pub fn sample(&self, rng: &mut Rng) -> (f32, f32) {
        let r = rng.next_u64();
        (
            self.table[(r & 0xffff) as usize],
            self.table[((r >> 16) & 0xffff) as usize],
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strip_profile_integrates_to_its_width() {
        let p = Profile::new(0.55, 0.8);
        let mut s = 0.0;
        let h = 1e-3;
        let mut d = -p.radius;
        while d < p.radius {
            s += p.at(d.abs()) as f64 * h;
            d += h;
        }
        assert!((s - 0.55).abs() < 2e-3, "area {s}");
    }
}
