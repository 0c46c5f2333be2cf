//! Gaussian-derivative jets at a pixel: the sampled kernels g, g′, g″ of a scale σ, the
//! separable correlation that gives an image's smoothed value, gradient and Hessian there
//! (read in place from the frame's samples, packed rows decoded as runs), and Steger's
//! sub-pixel line offset from a jet.

use super::{unpack_run, Image, Sample, Samples};

/// Largest kernel radius, px: σ up to [`MAX_SIGMA_PX`] at three σ.
pub(super) const MAX_RADIUS: usize = 15;
/// Largest detector scale, px (a beam imaged wider than about 17 px).
pub const MAX_SIGMA_PX: f64 = 5.0;

/// Sampled Gaussian kernels g, g', g'' of scale σ, normalised so that they reproduce the
/// derivatives of constant, linear and quadratic signals exactly.
#[derive(Debug, Clone)]
pub struct Kernels {
    pub sigma: f64,
    pub radius: i64,
    g: Vec<f64>,
    g1: Vec<f64>,
    g2: Vec<f64>,
}

impl Kernels {
    /// Kernels of scale `sigma` px, which must lie in (0, [`MAX_SIGMA_PX`]] (callers check
    /// what users give).
    pub fn new(sigma: f64) -> Self {
        assert!(
            sigma > 0.0 && sigma <= MAX_SIGMA_PX,
            "detector scale {sigma} px outside (0, {MAX_SIGMA_PX}]"
        );
        let radius = ((3.0 * sigma).ceil() as i64).min(MAX_RADIUS as i64);
        let xs: Vec<f64> = (-radius..=radius).map(|i| i as f64).collect();
        let e: Vec<f64> = xs
            .iter()
            .map(|x| (-x * x / (2.0 * sigma * sigma)).exp())
            .collect();
        let s0: f64 = e.iter().sum();
        let g: Vec<f64> = e.iter().map(|v| v / s0).collect();
        // g1 = -x g / σ², scaled so Σ x g1(−x)… reproduces d/dx of x: Σ g1_i (−x_i) = 1
        let mut g1: Vec<f64> = xs.iter().zip(&e).map(|(x, v)| -x * v).collect();
        let n1: f64 = g1.iter().zip(&xs).map(|(k, x)| -k * x).sum();
        g1.iter_mut().for_each(|k| *k /= n1);
        // g2 ∝ (x² − σ²) g, zero-sum, and Σ g2_i x_i²/2 = 1
        let mut g2: Vec<f64> = xs
            .iter()
            .zip(&e)
            .map(|(x, v)| (x * x - sigma * sigma) * v)
            .collect();
        // remove the (sampling) constant response, in proportion to g so symmetry is kept
        let mean: f64 = g2.iter().sum();
        g2.iter_mut().zip(&g).for_each(|(k, w)| *k -= mean * w);
        let n2: f64 = g2.iter().zip(&xs).map(|(k, x)| k * x * x / 2.0).sum();
        g2.iter_mut().for_each(|k| *k /= n2);
        Kernels {
            sigma,
            radius,
            g,
            g1,
            g2,
        }
    }
}

impl Kernels {
    /// (g, g', g'') as sampled, for separable full-frame filtering.
    pub fn parts(&self) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        (self.g.clone(), self.g1.clone(), self.g2.clone())
    }
}

/// Smoothed value, gradient and Hessian at a pixel.
#[derive(Debug, Clone, Copy, Default)]
pub struct Jet {
    pub v: f64,
    pub rx: f64,
    pub ry: f64,
    pub rxx: f64,
    pub rxy: f64,
    pub ryy: f64,
}

impl Jet {
    /// Correlation of the image with the kernels at (x, y): kernel index i ↔ offset i − r,
    /// derivative sign convention: rx ≈ ∂I/∂x.
    pub fn at(img: &Image, k: &Kernels, x: i64, y: i64) -> Jet {
        let v = img.valid;
        let r = k.radius;
        // a window holding a stuck pixel is gathered below, through `at`, which corrects it
        let interior = x - r >= v.x0 as i64
            && y - r >= v.y0 as i64
            && x + r < v.x1 as i64
            && y + r < v.y1 as i64
            && img.defects.as_ref().is_none_or(|d| {
                let (x0, y0, x1, y1) = (x - r, y - r, x + r, y + r);
                let mut inside = d.in_window(x0 as usize, y0 as usize, x1 as usize, y1 as usize);
                inside.next().is_none()
            });
        if interior {
            let (x0, y0) = ((x - r) as usize, (y - r) as usize);
            // the jet is linear in the pixels: the scale to [0, 1] is applied once, after;
            // the usual radii get loops of constant length, which the compiler unrolls
            with_samples!(
                img,
                d,
                s,
                {
                    let n = 2 * r as usize + 1;
                    let row = |j: usize| &d[img.row_start(y0 + j) + x0..][..n];
                    let s = s as f64;
                    match r {
                        3 => Jet::folded::<3, _>(k, s, row),
                        4 => Jet::folded::<4, _>(k, s, row),
                        5 => Jet::folded::<5, _>(k, s, row),
                        6 => Jet::folded::<6, _>(k, s, row),
                        _ => Jet::folded::<0, _>(k, s, row),
                    }
                },
                packed(unpack) => {
                    // the window unpacked first: (2r + 1)² pixels, a few hundred at most
                    let n = 2 * r as usize + 1;
                    let mut window = [[0u16; 2 * MAX_RADIUS + 1]; 2 * MAX_RADIUS + 1];
                    for (j, row) in window.iter_mut().enumerate().take(n) {
                        let start = img.row_start(y0 + j) + x0;
                        if !unpack_run(&img.samples, start, &mut row[..n]) {
                            for (i, v) in row.iter_mut().enumerate().take(n) {
                                *v = unpack(d, start + i);
                            }
                        }
                    }
                    let row = |j: usize| &window[j][..n];
                    let s = s as f64;
                    match r {
                        3 => Jet::folded::<3, _>(k, s, row),
                        4 => Jet::folded::<4, _>(k, s, row),
                        5 => Jet::folded::<5, _>(k, s, row),
                        6 => Jet::folded::<6, _>(k, s, row),
                        _ => Jet::folded::<0, _>(k, s, row),
                    }
                }
            )
        } else {
            // the window gathered first: reads clamped at the edge, stuck pixels corrected
            let n = (2 * r + 1) as usize;
            let mut window = [[0.0f32; 2 * MAX_RADIUS + 1]; 2 * MAX_RADIUS + 1];
            for (j, row) in window.iter_mut().enumerate().take(n) {
                for (i, v) in row.iter_mut().enumerate().take(n) {
                    *v = img.at(x + i as i64 - r, y + j as i64 - r);
                }
            }
            Jet::folded::<0, f32>(k, 1.0, |j| &window[j][..n])
        }
    }

    /// The separable correlation of the (2r+1)² window, row j of which is `row(j)`, with
    /// the kernels. g and g'' are even and g' odd, so each pass adds or subtracts the pixel
    /// pairs either side of the centre first and multiplies once per pair.
    /// `R` is the kernel radius where it is known at compile time, 0 where it is not.
    #[inline(always)]
    fn folded<'a, const R: usize, T: Sample + 'a>(
        k: &Kernels,
        scale: f64,
        row: impl Fn(usize) -> &'a [T],
    ) -> Jet {
        let r = if R > 0 { R } else { k.radius as usize };
        let (g, g1, g2) = (&k.g[r..], &k.g1[r..], &k.g2[r..]);
        let (mut a, mut b, mut c) = (
            [0.0f64; 2 * MAX_RADIUS + 1],
            [0.0; 2 * MAX_RADIUS + 1],
            [0.0; 2 * MAX_RADIUS + 1],
        );
        for j in 0..2 * r + 1 {
            let p = &row(j)[..2 * r + 1];
            let mid = p[r].f64();
            let (mut sa, mut sb, mut sc) = (g[0] * mid, 0.0, g2[0] * mid);
            for i in 1..=r {
                let (hi, lo) = (p[r + i].f64(), p[r - i].f64());
                let (even, odd) = (hi + lo, hi - lo);
                sa += g[i] * even;
                sc += g2[i] * even;
                // correlation with the mirrored derivative kernel: g'(−o) = −g'(o)
                sb -= g1[i] * odd;
            }
            // rows above and below the centre, folded in the column pass below
            (a[j], b[j], c[j]) = (sa, sb, sc);
        }
        let mut jet = Jet {
            v: g[0] * a[r],
            rx: g[0] * b[r],
            rxx: g[0] * c[r],
            ry: 0.0,
            rxy: 0.0,
            ryy: g2[0] * a[r],
        };
        for i in 1..=r {
            let (ae, ao) = (a[r + i] + a[r - i], a[r + i] - a[r - i]);
            let (be, bo) = (b[r + i] + b[r - i], b[r + i] - b[r - i]);
            let ce = c[r + i] + c[r - i];
            jet.v += g[i] * ae;
            jet.rx += g[i] * be;
            jet.rxx += g[i] * ce;
            jet.ry -= g1[i] * ao;
            jet.rxy -= g1[i] * bo;
            jet.ryy += g2[i] * ae;
        }
        Jet {
            v: jet.v * scale,
            rx: jet.rx * scale,
            ry: jet.ry * scale,
            rxx: jet.rxx * scale,
            rxy: jet.rxy * scale,
            ryy: jet.ryy * scale,
        }
    }

    /// Eigen-decomposition of the Hessian: (λ of largest |λ|, unit normal for it).
    pub fn principal(&self) -> (f64, [f64; 2]) {
        let (a, b, c) = (self.rxx, self.rxy, self.ryy);
        let tr = 0.5 * (a + c);
        let disc = (0.25 * (a - c) * (a - c) + b * b).sqrt();
        let (l1, l2) = (tr + disc, tr - disc);
        let l = if l1.abs() >= l2.abs() { l1 } else { l2 };
        // eigenvector of l: (b, l − a) or (l − c, b)
        let (vx, vy) = if (l - a).abs() + b.abs() > (l - c).abs() + b.abs() {
            (b, l - a)
        } else {
            (l - c, b)
        };
        let norm = (vx * vx + vy * vy).sqrt();
        if norm < 1e-300 {
            return (l, [1.0, 0.0]);
        }
        (l, [vx / norm, vy / norm])
    }

    /// Steger's offset along normal n to where the first directional derivative vanishes.
    pub fn line_offset(&self, n: [f64; 2]) -> Option<f64> {
        self.line_offset_on_slope(n, 0.0)
    }

    /// Steger's offset with a backdrop's slope `slope` along `n` taken off the profile's
    /// derivative first (see `ridge::Backdrop::Sloped`).
    pub fn line_offset_on_slope(&self, n: [f64; 2], slope: f64) -> Option<f64> {
        let d1 = self.rx * n[0] + self.ry * n[1] - slope;
        let d2 = self.rxx * n[0] * n[0] + 2.0 * self.rxy * n[0] * n[1] + self.ryy * n[1] * n[1];
        if d2.abs() < 1e-12 {
            return None;
        }
        Some(-d1 / d2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::extract::image::Rect;
    use crate::footage::{Frame, Pixels};

    fn quadratic(w: usize, h: usize) -> Image<'static> {
        let data = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f32, (i / w) as f32);
                0.3 + 0.01 * x - 0.02 * y + 0.001 * x * x + 0.002 * x * y - 0.0005 * y * y
            })
            .collect();
        Image::new(w, h, data)
    }

    #[test]
    fn jets_reproduce_derivatives_of_a_quadratic() {
        let img = quadratic(40, 40);
        let k = Kernels::new(1.3);
        let (x, y) = (20.0, 17.0);
        let j = Jet::at(&img, &k, 20, 17);
        assert!(
            (j.rx - (0.01 + 0.002 * x + 0.002 * y)).abs() < 1e-5,
            "rx {}",
            j.rx
        );
        assert!(
            (j.ry - (-0.02 + 0.002 * x - 0.001 * y)).abs() < 1e-5,
            "ry {}",
            j.ry
        );
        assert!((j.rxx - 0.002).abs() < 1e-5, "rxx {}", j.rxx);
        assert!((j.rxy - 0.002).abs() < 1e-5, "rxy {}", j.rxy);
        assert!((j.ryy + 0.001).abs() < 1e-5, "ryy {}", j.ryy);
    }

    /// The jet by the plain double sum over the window, reads clamped to `valid`.
    fn direct_jet(px: &dyn Fn(i64, i64) -> f64, k: &Kernels, x: i64, y: i64) -> [f64; 6] {
        let r = k.radius;
        let n = (2 * r + 1) as usize;
        let mut out = [0.0; 6];
        for j in 0..n {
            for i in 0..n {
                let v = px(x + i as i64 - r, y + j as i64 - r);
                let (gx, gy) = (k.g[i], k.g[j]);
                let (dx, dy) = (k.g1[n - 1 - i], k.g1[n - 1 - j]);
                out[0] += gx * gy * v;
                out[1] += dx * gy * v;
                out[2] += gx * dy * v;
                out[3] += k.g2[i] * gy * v;
                out[4] += dx * dy * v;
                out[5] += gx * k.g2[j] * v;
            }
        }
        out
    }

    /// Packed 12-bit and 10-bit frames built from `raw`, read in place, against the sum
    /// over pixels decoded one at a time.
    fn packed_jets_match_the_direct_sum(raw: &[u32], (w, h): (usize, usize), k: &Kernels) {
        use crate::footage::packed;
        let bytes: Vec<u8> = raw
            .iter()
            .flat_map(|v| [(v >> 8) as u8, (v >> 20) as u8])
            .collect();
        let lut = crate::footage::cine::p10_table();
        let p12 = &bytes[..w * h * 3 / 2];
        let p10 = &bytes[..w * h * 5 / 4];
        let p12_value = |i| packed::p12(p12, i);
        let p10_value = |i| packed::p10(p10, lut, i);
        let images: [(Image, &dyn Fn(usize) -> u16); 2] = [
            (Image::from_packed12(w, h, 12, p12), &p12_value),
            (Image::from_packed10(w, h, 12, p10), &p10_value),
        ];
        for (n, (img, value)) in images.iter().enumerate() {
            let px = |x: i64, y: i64| {
                let x = x.clamp(0, w as i64 - 1) as usize;
                let y = y.clamp(0, h as i64 - 1) as usize;
                value(y * w + x) as f64 / 4095.0
            };
            for (x, y) in [(18, 14), (10, 12), (0, 0), (2, 27), (36, 6), (4, 6)] {
                let j = Jet::at(img, k, x, y);
                let want = direct_jet(&px, k, x, y);
                let got = [j.v, j.rx, j.ry, j.rxx, j.rxy, j.ryy];
                for (g, e) in got.iter().zip(&want) {
                    assert!(
                        (g - e).abs() < 1e-5,
                        "packing {n}, ({x}, {y}): {got:?} vs {want:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn jets_of_a_frame_read_in_place_match_the_direct_sum() {
        // a width whose rows end mid packed group, a pixel count the packings divide
        let (w, h) = (38, 30);
        // a deterministic pseudo-random texture
        let mut state = 12345u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 33) as u32
        };
        let raw: Vec<u32> = (0..w * h).map(|_| next()).collect();
        let frames = [
            Frame {
                index: 0,
                time_s: None,
                width: w,
                height: h,
                bit_depth: 8,
                pixels: Pixels::U8(raw.iter().map(|v| (v % 256) as u8).collect()),
            },
            Frame {
                index: 0,
                time_s: None,
                width: w,
                height: h,
                bit_depth: 12,
                pixels: Pixels::U16(raw.iter().map(|v| (v % 4096) as u16).collect()),
            },
        ];
        let valids = [
            Rect::full(w, h),
            Rect {
                x0: 3,
                y0: 5,
                x1: 30,
                y1: 21,
            },
        ];
        // window radii 3, 4, 5 and 6, each with a loop of its own length
        for sigma in [0.8, 1.2, 1.6, 2.0] {
            let k = Kernels::new(sigma);
            packed_jets_match_the_direct_sum(&raw, (w, h), &k);
            for f in &frames {
                let unit = 1.0 / ((1u64 << f.bit_depth) - 1) as f64;
                for valid in valids {
                    let img = Image::view(f, valid);
                    let px = |x: i64, y: i64| {
                        let x = x.clamp(valid.x0 as i64, valid.x1 as i64 - 1) as usize;
                        let y = y.clamp(valid.y0 as i64, valid.y1 as i64 - 1) as usize;
                        f.get(y, x) as f64 * unit
                    };
                    // interior points and points whose window crosses an edge
                    for (x, y) in [(18, 14), (10, 12), (0, 0), (2, 27), (36, 6), (4, 6)] {
                        let j = Jet::at(&img, &k, x, y);
                        let want = direct_jet(&px, &k, x, y);
                        let got = [j.v, j.rx, j.ry, j.rxx, j.rxy, j.ryy];
                        for (g, e) in got.iter().zip(&want) {
                            assert!(
                                (g - e).abs() < 1e-5,
                                "σ {sigma}, {} bits, {valid:?}, ({x}, {y}): {got:?} vs {want:?}",
                                f.bit_depth
                            );
                        }
                    }
                }
            }
        }
    }
}
