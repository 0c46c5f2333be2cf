//! Special functions shared by the renderer, extraction and the stages after it.

/// An angle difference (degrees) brought into (−180, 180].
pub fn wrap_deg(d: f64) -> f64 {
    d - 360.0 * ((d + 180.0) / 360.0).ceil() + 360.0
}

/// Error function, |error| < 1.5e-7 (Abramowitz & Stegun 7.1.26).
pub fn erf(x: f64) -> f64 {
    let s = x.signum();
    let x = x.abs();
    let t = 1.0 / (1.0 + 0.327_591_1 * x);
    let y = 1.0
        - (((((1.061_405_429 * t - 1.453_152_027) * t) + 1.421_413_741) * t - 0.284_496_736) * t
            + 0.254_829_592)
            * t
            * (-x * x).exp();
    s * y
}

/// The standard normal distribution function Φ(x).
pub fn normal_cdf(x: f64) -> f64 {
    0.5 * (1.0 + erf(x / std::f64::consts::SQRT_2))
}

/// Φ⁻¹(p) for 0 < p < 1: Newton's method on [`normal_cdf`] from a logistic start,
/// to 1e-10 in x (a few steps where p lies within 1e-6 of 0 or 1).
pub fn normal_quantile(p: f64) -> f64 {
    let p = p.clamp(1e-12, 1.0 - 1e-12);
    let mut x = (p / (1.0 - p)).ln() / 1.702;
    for _ in 0..60 {
        let density = (-0.5 * x * x).exp() / (2.0 * std::f64::consts::PI).sqrt();
        let step = (normal_cdf(x) - p) / density.max(1e-300);
        x -= step.clamp(-1.0, 1.0);
        if step.abs() < 1e-10 {
            break;
        }
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn erf_and_the_normal_quantile_are_accurate() {
        for (x, v) in [
            (0.0, 0.0),
            (0.5, 0.520_499_877_8),
            (1.0, 0.842_700_792_9),
            (2.0, 0.995_322_265),
            (-1.0, -0.842_700_792_9),
        ] {
            assert!((erf(x) - v).abs() < 2e-7, "erf({x})");
        }
        // Φ⁻¹ of tabulated quantiles (the 97.5 % point 1.959964, the 84.13 % point 1)
        for (p, x) in [
            (0.975, 1.959_964),
            (0.841_344_746, 1.0),
            (0.5, 0.0),
            (0.01, -2.326_348),
        ] {
            assert!((normal_quantile(p) - x).abs() < 2e-6, "Φ⁻¹({p})");
        }
    }
}
