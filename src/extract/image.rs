//! A grey frame as f32 in [0, 1] and the local measurements the detectors need: bilinear
//! samples, Gaussian-derivative jets (value, gradient, Hessian) at a pixel by separable
//! sampled kernels, and Steger's sub-pixel line offset from a jet.

use crate::footage::{Frame, Pixels};

/// A pixel rectangle, ends exclusive.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rect {
    pub x0: usize,
    pub y0: usize,
    pub x1: usize,
    pub y1: usize,
}

impl Rect {
    pub fn full(width: usize, height: usize) -> Self {
        Rect {
            x0: 0,
            y0: 0,
            x1: width,
            y1: height,
        }
    }

    /// The rectangle holding the points [xmin, xmax] × [ymin, ymax], grown by `margin` and
    /// clipped to a width × height frame.
    pub fn around(b: [f64; 4], margin: f64, width: usize, height: usize) -> Self {
        let lo = |v: f64| (v - margin).floor().max(0.0) as usize;
        let hi = |v: f64, n: usize| ((v + margin).ceil().max(0.0) as usize + 1).min(n);
        Rect {
            x0: lo(b[0]).min(width),
            y0: lo(b[1]).min(height),
            x1: hi(b[2], width),
            y1: hi(b[3], height),
        }
    }

    pub fn union(self, o: Rect) -> Rect {
        Rect {
            x0: self.x0.min(o.x0),
            y0: self.y0.min(o.y0),
            x1: self.x1.max(o.x1),
            y1: self.y1.max(o.y1),
        }
    }
}

/// A frame's pixels, of which only `valid` need have been decoded: reads outside it are
/// clamped to its edge as reads outside the frame are clamped to the frame's edge, and
/// the tracker checks that nothing it measured came near an edge that is not the frame's.
#[derive(Debug, Clone)]
pub struct Image {
    pub width: usize,
    pub height: usize,
    pub data: Vec<f32>,
    pub valid: Rect,
}

impl Image {
    pub fn new(width: usize, height: usize, data: Vec<f32>) -> Self {
        Image {
            width,
            height,
            data,
            valid: Rect::full(width, height),
        }
    }

    pub fn from_frame(f: &Frame) -> Self {
        let mut img = Image::new(0, 0, Vec::new());
        img.fill_from(f, Rect::full(f.width, f.height));
        img
    }

    /// Converts the pixels of `rect` of `f` into this image, reusing its buffer: the
    /// tracker decodes only the region its prediction needs, not the whole frame.
    pub fn fill_from(&mut self, f: &Frame, rect: Rect) {
        let (w, h) = (f.width, f.height);
        if self.width != w || self.height != h || self.data.len() != w * h {
            self.width = w;
            self.height = h;
            self.data = vec![0.0; w * h];
        }
        let rect = Rect {
            x0: rect.x0.min(w),
            y0: rect.y0.min(h),
            x1: rect.x1.min(w),
            y1: rect.y1.min(h),
        };
        let scale = 1.0 / ((1u64 << f.bit_depth) - 1) as f32;
        for y in rect.y0..rect.y1 {
            let out = &mut self.data[y * w + rect.x0..y * w + rect.x1];
            match &f.pixels {
                Pixels::U8(p) => {
                    for (o, &v) in out.iter_mut().zip(&p[y * w + rect.x0..y * w + rect.x1]) {
                        *o = v as f32 * scale;
                    }
                }
                Pixels::U16(p) => {
                    for (o, &v) in out.iter_mut().zip(&p[y * w + rect.x0..y * w + rect.x1]) {
                        *o = v as f32 * scale;
                    }
                }
            }
        }
        self.valid = rect;
    }

    pub fn is_whole(&self) -> bool {
        self.valid == Rect::full(self.width, self.height)
    }

    /// Whether (x, y) lies at least `margin` px inside the decoded region, on every side
    /// where that region is not bounded by the frame's own edge.
    pub fn clear_of_cut(&self, x: f64, y: f64, margin: f64) -> bool {
        let v = self.valid;
        (v.x0 == 0 || x >= v.x0 as f64 + margin)
            && (v.y0 == 0 || y >= v.y0 as f64 + margin)
            && (v.x1 == self.width || x <= v.x1 as f64 - 1.0 - margin)
            && (v.y1 == self.height || y <= v.y1 as f64 - 1.0 - margin)
    }

    #[inline]
    pub fn at(&self, x: i64, y: i64) -> f32 {
        let v = self.valid;
        let x = x.clamp(v.x0 as i64, v.x1 as i64 - 1) as usize;
        let y = y.clamp(v.y0 as i64, v.y1 as i64 - 1) as usize;
        self.data[y * self.width + x]
    }

    #[inline]
    pub fn inside(&self, x: f64, y: f64, margin: f64) -> bool {
        let v = self.valid;
        x >= v.x0 as f64 + margin
            && y >= v.y0 as f64 + margin
            && x <= v.x1 as f64 - 1.0 - margin
            && y <= v.y1 as f64 - 1.0 - margin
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
        let v = img.valid;
        let interior = x - r >= v.x0 as i64
            && y - r >= v.y0 as i64
            && x + r < v.x1 as i64
            && y + r < v.y1 as i64;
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
}
