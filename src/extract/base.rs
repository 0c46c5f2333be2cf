//! The base motion's centre: the clamp's transverse position is measured in every frame
//! (`ClampGeometry::measure`), and `base_mm` is reported from the centre of its
//! oscillation, so that it reads as the displacement about the mean position.

/// Centre of the base oscillation: the offset of a least-squares sinusoid at the dominant
/// frequency (a plain mean is biased by a fraction of a cycle), or the mean when the
/// motion is not periodic enough to fit.
pub fn base_centre(t: &[f64], b: &[f64]) -> f64 {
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

#[cfg(test)]
mod tests {
    use super::*;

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
}
