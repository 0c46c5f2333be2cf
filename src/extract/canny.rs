//! The `canny` detector: the reference paper's way, the baseline every other method is
//! compared with (J. Canny, "A computational approach to edge detection", IEEE Trans. PAMI
//! 8(6), 679–698, 1986). OpenCV's Canny finds the beam's edges; the clamp is left out by the
//! caller's mask; the two edges of the thin dark (or bright) line are paired across it and
//! their midpoints are the centreline's points ("the edge converted into a line").
//!
//! The gradients are Gaussian derivatives at the tracker's scale, computed here and handed
//! to `cv::Canny` as derivative images, so the thresholds are in known units: the high one
//! is the larger of a multiple of the gradient noise (robust σ over the searched region)
//! and a fraction of the strongest gradients there (the beam's edges); the low one is half
//! of it. Edge positions are whole pixels: the pairing halves that quantisation and the
//! centreline's smoothing averages the rest, which is why this method is less exact than
//! `ridge`, whose line centre is sub-pixel by construction.

use super::image::{Image, Kernels};
use super::ridge::{LinePoint, PointMap, Polarity};
use opencv::core::{Mat, CV_16SC1, CV_32F};
use opencv::prelude::*;

/// Thresholds of the edge search.
#[derive(Debug, Clone, Copy)]
pub struct EdgeSettings {
    /// High threshold at least this many robust σ of the gradient noise.
    pub noise_sigmas: f64,
    /// ... and at least this fraction of the 99.9th percentile of the gradient.
    pub strong_fraction: f64,
    /// Farthest the second edge of the line may lie from the first, px.
    pub max_width_px: f64,
}

impl Default for EdgeSettings {
    fn default() -> Self {
        EdgeSettings {
            noise_sigmas: 6.0,
            strong_fraction: 0.25,
            max_width_px: 5.0,
        }
    }
}

/// Gaussian-derivative gradients (correlation with the same kernels as the ridge
/// detector), with OpenCV's separable filter.
fn gradients(img: &Image, k: &Kernels) -> opencv::Result<(Mat, Mat)> {
    let (g, g1, _) = k.parts();
    // The kernels are applied as g1[n-1-i]·v(x+i-r): a correlation with g1 reversed.
    let g1r: Vec<f32> = g1.iter().rev().map(|&v| v as f32).collect();
    let g: Vec<f32> = g.iter().map(|&v| v as f32).collect();
    let data = img.to_f32();
    let src = Mat::new_rows_cols_with_data(img.height as i32, img.width as i32, &data)?;
    let (kg, kd) = (Mat::from_slice(&g)?, Mat::from_slice(&g1r)?);
    let (mut gx, mut gy) = (Mat::default(), Mat::default());
    let anchor = opencv::core::Point::new(-1, -1);
    let border = opencv::core::BORDER_REPLICATE;
    opencv::imgproc::sep_filter_2d(&src, &mut gx, CV_32F, &kd, &kg, anchor, 0.0, border)?;
    opencv::imgproc::sep_filter_2d(&src, &mut gy, CV_32F, &kg, &kd, anchor, 0.0, border)?;
    Ok((gx, gy))
}

fn to_i16(m: &Mat, scale: f64) -> opencv::Result<Mat> {
    let mut out = Mat::default();
    m.convert_to(&mut out, CV_16SC1, scale, 0.0)?;
    Ok(out)
}

/// The q-quantile of `v` (reordered in place).
fn quantile(v: &mut [f32], q: f64) -> f64 {
    let k = ((v.len() - 1) as f64 * q) as usize;
    *v.select_nth_unstable_by(k, |a, b| a.total_cmp(b)).1 as f64
}

/// Centre points of the line in `img` (usually a crop around the beam), from its Canny
/// edges inside `keep`.
pub fn detect(
    img: &Image,
    k: &Kernels,
    pol: Polarity,
    settings: &EdgeSettings,
    keep: impl Fn(usize, usize) -> bool,
) -> opencv::Result<PointMap> {
    let (w, h) = (img.width, img.height);
    let (mgx, mgy) = gradients(img, k)?;
    let (gx, gy) = (mgx.data_typed::<f32>()?, mgy.data_typed::<f32>()?);
    let mag = |i: usize| (gx[i] * gx[i] + gy[i] * gy[i]).sqrt();
    let mut sample: Vec<f32> = (0..w * h)
        .step_by(3)
        .filter(|&i| keep(i % w, i / w))
        .map(mag)
        .collect();
    let mut map = PointMap {
        width: w,
        height: h,
        points: Vec::new(),
        at: vec![0; w * h],
    };
    if sample.len() < 100 {
        return Ok(map);
    }
    let med = quantile(&mut sample, 0.5);
    let strong = quantile(&mut sample, 0.999);
    let mut dev: Vec<f32> = sample
        .iter()
        .map(|s| (*s as f64 - med).abs() as f32)
        .collect();
    let mad = quantile(&mut dev, 0.5);
    let high = (med + settings.noise_sigmas * 1.4826 * mad).max(settings.strong_fraction * strong);
    let low = 0.5 * high;
    let peak = gx
        .iter()
        .chain(gy.iter())
        .fold(0.0f32, |a, &b| a.max(b.abs()))
        .max(1e-9);
    let scale = 30000.0 / peak;
    let (mdx, mdy) = (to_i16(&mgx, scale as f64)?, to_i16(&mgy, scale as f64)?);
    let mut edges = Mat::default();
    opencv::imgproc::canny_derivative(
        &mdx,
        &mdy,
        &mut edges,
        low * scale as f64,
        high * scale as f64,
        true,
    )?;
    let bytes = edges.data_bytes()?;
    let is_edge = |x: i64, y: i64| -> bool {
        x >= 0
            && y >= 0
            && (x as usize) < w
            && (y as usize) < h
            && bytes[y as usize * w + x as usize] != 0
    };
    // For a dark line the gradient points away from its centre on both edges.
    let towards_centre = -pol.sign() as f32;
    for y in 0..h {
        for x in 0..w {
            if bytes[y * w + x] == 0 || !keep(x, y) {
                continue;
            }
            let i = y * w + x;
            let m = mag(i);
            if m <= 0.0 {
                continue;
            }
            let g = [gx[i] / m, gy[i] / m];
            let c = [towards_centre * g[0], towards_centre * g[1]];
            let mut partner = None;
            let mut t = 1.0f32;
            while t <= settings.max_width_px as f32 && partner.is_none() {
                let (qx, qy) = (
                    (x as f32 + t * c[0]).round() as i64,
                    (y as f32 + t * c[1]).round() as i64,
                );
                if (qx, qy) != (x as i64, y as i64) && is_edge(qx, qy) {
                    let j = qy as usize * w + qx as usize;
                    let mj = mag(j).max(1e-12);
                    // the other edge of the same line: its gradient points the other way
                    if (gx[j] * g[0] + gy[j] * g[1]) / mj < -0.3 {
                        partner = Some((qx, qy));
                    }
                }
                t += 0.5;
            }
            let Some((qx, qy)) = partner else { continue };
            let p = [0.5 * (x as f64 + qx as f64), 0.5 * (y as f64 + qy as f64)];
            map.points.push(LinePoint {
                p,
                n: [g[0] as f64, g[1] as f64],
                strength: m as f64,
            });
            let (px, py) = (p[0].round() as usize, p[1].round() as usize);
            if px < w && py < h {
                map.at[py * w + px] = map.points.len() as u32;
            }
        }
    }
    Ok(map)
}

/// Means of consecutive points over arc-length bins of `bin_px` (chord length along the
/// ordered chain).
pub fn bin_along(chain: &[[f64; 2]], bin_px: f64) -> Vec<[f64; 2]> {
    let mut out = Vec::new();
    let (mut acc, mut n, mut s, mut next) = ([0.0, 0.0], 0usize, 0.0, bin_px);
    for (i, p) in chain.iter().enumerate() {
        if i > 0 {
            let q = chain[i - 1];
            s += ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
        }
        if s > next && n > 0 {
            out.push([acc[0] / n as f64, acc[1] / n as f64]);
            (acc, n) = ([0.0, 0.0], 0);
            while next < s {
                next += bin_px;
            }
        }
        acc[0] += p[0];
        acc[1] += p[1];
        n += 1;
    }
    if n > 0 {
        out.push([acc[0] / n as f64, acc[1] / n as f64]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A dark straight line of Gaussian profile at a known sub-pixel position.
    fn line_image(x0: f64, slope: f64) -> Image<'static> {
        let (w, h) = (80, 60);
        let mut data = vec![0.8f32; w * h];
        for y in 0..h {
            for x in 0..w {
                let d = (x as f64 - (x0 + slope * y as f64)) / (1.0 + slope * slope).sqrt();
                data[y * w + x] -= (0.3 * (-d * d / (2.0 * 0.8 * 0.8)).exp()) as f32;
            }
        }
        Image::new(w, h, data)
    }

    #[test]
    fn paired_edges_put_points_on_the_line_centre() {
        let k = Kernels::new(1.0);
        for (x0, slope) in [(30.3, 0.0), (25.7, 0.2), (40.0, -0.35)] {
            let img = line_image(x0, slope);
            let map = detect(
                &img,
                &k,
                Polarity::Dark,
                &EdgeSettings::default(),
                |_, y| (5..55).contains(&y),
            )
            .unwrap();
            assert!(map.points.len() > 40, "{}", map.points.len());
            let norm = (1.0 + slope * slope).sqrt();
            let worst = map
                .points
                .iter()
                .map(|p| ((p.p[0] - (x0 + slope * p.p[1])) / norm).abs())
                .fold(0.0, f64::max);
            // whole-pixel edges: midpoints within half a pixel of the true centre
            assert!(worst <= 0.75, "line at {x0}, slope {slope}: {worst} px off");
        }
        // a bright line is not found as a dark one
        let dark_line = line_image(30.3, 0.0);
        let inverted = dark_line.to_f32().iter().map(|v| 1.0 - v).collect();
        let img = Image::new(dark_line.width, dark_line.height, inverted);
        let dark = detect(
            &img,
            &k,
            Polarity::Dark,
            &EdgeSettings::default(),
            |_, _| true,
        )
        .unwrap();
        let bright = detect(
            &img,
            &k,
            Polarity::Bright,
            &EdgeSettings::default(),
            |_, _| true,
        )
        .unwrap();
        assert!(bright.points.len() > 40 && dark.points.len() < bright.points.len() / 4);
    }
}
