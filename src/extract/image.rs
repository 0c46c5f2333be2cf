//! A grey frame as f32 in [0, 1] and the local measurements the detectors need: bilinear
//! samples, Gaussian-derivative jets (value, gradient, Hessian) at a pixel by separable
//! sampled kernels, and Steger's sub-pixel line offset from a jet.

use crate::footage::{Frame, Pixels};

#[derive(Debug, Clone)]
pub struct Image {
    pub width: usize,
    pub height: usize,
    pub data: Vec<f32>,
}

impl Image {
    pub fn from_frame(f: &Frame) -> Self {
        let scale = 1.0 / ((1u32 << f.bit_depth) - 1) as f32;
        let data = match &f.pixels {
            Pixels::U8(p) => p.iter().map(|&v| v as f32 * scale).collect(),
            Pixels::U16(p) => p.iter().map(|&v| v as f32 * scale).collect(),
        };
        Image {
            width: f.width,
            height: f.height,
            data,
        }
    }

    #[inline]
    pub fn at(&self, x: i64, y: i64) -> f32 {
        let x = x.clamp(0, self.width as i64 - 1) as usize;
        let y = y.clamp(0, self.height as i64 - 1) as usize;
        self.data[y * self.width + x]
    }

    #[inline]
    pub fn inside(&self, x: f64, y: f64, margin: f64) -> bool {
        x >= margin
            && y >= margin
            && x <= self.width as f64 - 1.0 - margin
            && y <= self.height as f64 - 1.0 - margin
    }

    /// Bilinear sample at (x, y), pixel centres at integers.
    #[inline]
    pub fn bilinear(&self, x: f64, y: f64) -> f32 {
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = ((x - x0) as f32, (y - y0) as f32);
        let (xi, yi) = (x0 as i64, y0 as i64);
        let a = self.at(xi, yi);
        let b = self.at(xi + 1, yi);
        let c = self.at(xi, yi + 1);
        let d = self.at(xi + 1, yi + 1);
        (a * (1.0 - fx) + b * fx) * (1.0 - fy) + (c * (1.0 - fx) + d * fx) * fy
    }

    /// Median of a strided sample of the pixels: the typical background.
    pub fn median_level(&self) -> f32 {
        let mut v: Vec<f32> = self.data.iter().step_by(97).copied().collect();
        v.sort_by(|a, b| a.total_cmp(b));
        v[v.len() / 2]
    }
}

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
    pub fn new(sigma: f64) -> Self {
        let radius = (3.0 * sigma).ceil() as i64;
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
        let r = k.radius;
        let n = (2 * r + 1) as usize;
        let mut rows = [[0.0f64; 3]; 32];
        let interior =
            x - r >= 0 && y - r >= 0 && x + r < img.width as i64 && y + r < img.height as i64;
        for j in 0..n {
            let yy = y + j as i64 - r;
            let (mut a, mut b, mut c) = (0.0, 0.0, 0.0);
            if interior {
                let base = yy as usize * img.width + (x - r) as usize;
                let row = &img.data[base..base + n];
                for i in 0..n {
                    let v = row[i] as f64;
                    a += k.g[i] * v;
                    // flip: correlation with the mirrored derivative kernel = convolution
                    b += k.g1[n - 1 - i] * v;
                    c += k.g2[i] * v;
                }
            } else {
                for i in 0..n {
                    let v = img.at(x + i as i64 - r, yy) as f64;
                    a += k.g[i] * v;
                    b += k.g1[n - 1 - i] * v;
                    c += k.g2[i] * v;
                }
            }
            rows[j] = [a, b, c];
        }
        let mut jet = Jet::default();
        for j in 0..n {
            let [a, b, c] = rows[j];
            jet.v += k.g[j] * a;
            jet.rx += k.g[j] * b;
            jet.rxx += k.g[j] * c;
            jet.ry += k.g1[n - 1 - j] * a;
            jet.rxy += k.g1[n - 1 - j] * b;
            jet.ryy += k.g2[j] * a;
        }
        jet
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
        let d1 = self.rx * n[0] + self.ry * n[1];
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

    fn quadratic(w: usize, h: usize) -> Image {
        let data = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f32, (i / w) as f32);
                0.3 + 0.01 * x - 0.02 * y + 0.001 * x * x + 0.002 * x * y - 0.0005 * y * y
            })
            .collect();
        Image {
            width: w,
            height: h,
            data,
        }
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
}
