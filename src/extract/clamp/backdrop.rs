//! The backdrop beside a clamp block's root, and a block's centre against it: the
//! backdrop's level and spread, its pixel noise (second differences, blind to folds and
//! gradients), the contrast a block must stand above it by, whether it is uneven, and a
//! scan line's centre between the block's two edges where it is (decision 0024).

use crate::extract::image::Image;

/// The background beside the beam's end, off the beam (`d` points into the clamp): its
/// level (median of a ring of samples) and its noise (robust σ from the quartiles).
pub(super) fn background_beside(img: &Image, root_end: [f64; 2], d: [f64; 2]) -> (f32, f32) {
    let side = [-d[1], d[0]];
    let mut ring: Vec<f32> = Vec::new();
    for t in [-12.0, -8.0, -4.0] {
        for o in [-9.0, -6.0, 6.0, 9.0] {
            let (x, y) = (
                root_end[0] + t * d[0] + o * side[0],
                root_end[1] + t * d[1] + o * side[1],
            );
            if img.inside(x, y, 1.0) {
                ring.push(img.bilinear(x, y));
            }
        }
    }
    ring.sort_by(|a, b| a.total_cmp(b));
    if ring.len() >= 4 {
        (
            ring[ring.len() / 2],
            (ring[3 * ring.len() / 4] - ring[ring.len() / 4]) / 1.35,
        )
    } else {
        (img.median_level(), 0.01)
    }
}

/// The pixel noise beside the beam's end (σ, robust): second differences of whole pixels
/// along rows and columns in two 9 × 9 patches either side of the beam. A second
/// difference cancels a backdrop's level and its slope, so a folded or graded backdrop
/// (whose spread over the ring of [`background_beside`] is its folds, not its noise) does
/// not count; the median of |Δ²| over 1.4826·√6 is σ for Gaussian noise.
pub(super) fn pixel_noise_beside(img: &Image, root_end: [f64; 2], d: [f64; 2]) -> Option<f32> {
    let side = [-d[1], d[0]];
    let mut second: Vec<f32> = Vec::new();
    for o in [-12.0, 12.0] {
        let c = [
            root_end[0] - 8.0 * d[0] + o * side[0],
            root_end[1] - 8.0 * d[1] + o * side[1],
        ];
        let (cx, cy) = (c[0].round() as i64, c[1].round() as i64);
        if !img.inside(c[0], c[1], 6.0) {
            continue;
        }
        for y in cy - 4..=cy + 4 {
            for x in cx - 4..=cx + 4 {
                let p = img.at(x, y);
                second.push((img.at(x - 1, y) - 2.0 * p + img.at(x + 1, y)).abs());
                second.push((img.at(x, y - 1) - 2.0 * p + img.at(x, y + 1)).abs());
            }
        }
    }
    if second.len() < 40 {
        return None;
    }
    let mid = second.len() / 2;
    let (_, median, _) = second.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
    Some(*median * 1.4826 / 6f32.sqrt())
}

/// A backdrop spreading (robust σ over the ring beside the root) by more than this many
/// times its pixel noise is uneven: folds or a gradient, not noise.
const UNEVEN_SPREAD_OVER_NOISE: f32 = 4.0;
/// ... and by more than this share of the block's contrast, below which one line across
/// the block biases its centroids less than the edges' own noise costs. Compressed video
/// has almost no pixel noise left, and its quantisation alone spreads a plain backdrop
/// by about 1 % of a black block's contrast; the folded scenes spread by 17 % (a dark
/// backdrop behind a block 0.09 above it) and 32 %.
const UNEVEN_SPREAD_OVER_CONTRAST: f32 = 0.05;

/// Whether the backdrop beside the root is uneven ([`Block::uneven_backdrop`]).
pub(super) fn uneven_backdrop(noise: Option<f32>, spread: f32, contrast: f32) -> bool {
    noise.is_some_and(|n| spread > UNEVEN_SPREAD_OVER_NOISE * n)
        && spread > UNEVEN_SPREAD_OVER_CONTRAST * contrast
}

/// Half the window (px) over which an edge's area is summed. A blur of σ 0.8 px lies
/// inside it; a wider one is cut symmetrically once the window is centred on the edge
/// (the second pass), and the two cut tails cancel. Wider windows reach further from the
/// backdrop's fit: on the folded scenes (30 % folds every 60 px, 40 frames) ±3 px put
/// the block's roll 0.04° and 0.03° off, ±4 px 0.12° and 0.05°, ±5 px 0.17°.
const EDGE_HALF_WINDOW_PX: i64 = 3;
/// The backdrop beside an edge is a quadratic through this many pixels just outside its
/// window (5 gave a noisier roll, σ 0.28° a frame against 0.20°; 10 reached into more
/// of the fold's curvature, 0.06° off).
const EDGE_BACKDROP_PX: i64 = 7;

/// A block's centre on one scan line (`line` from `x0`, the block predicted centred on
/// `xm` with half width `half`, at level `block_level`) as the midpoint of its two edges.
/// Each edge is placed by area: over a window across it, the fraction of backdrop
/// (v − K)/(B(x) − K) summed pixel by pixel is the edge's distance from the window's
/// outer end, exactly for a step under any symmetric blur, with B(x) a quadratic through
/// the backdrop just outside the window, so a fold's level, slope and curvature there do
/// not move the edge. The windows follow
/// the edges once where the prediction was more than a pixel off. `None` where a window
/// leaves the line or an edge does not fall inside its window.
pub(super) fn edge_centre(
    line: &[f32],
    x0: i64,
    (xm, half): (f64, f64),
    block_level: f32,
) -> Option<f64> {
    let k = f64::from(block_level);
    let value = |x: i64| -> Option<f64> {
        let i = usize::try_from(x - x0).ok()?;
        line.get(i).map(|&v| f64::from(v))
    };
    // outward: −1 for the left edge (backdrop at lower x), +1 for the right
    let edge = |predicted: f64, outward: i64| -> Option<f64> {
        let centre = predicted.round() as i64;
        let (a, b) = (centre - EDGE_HALF_WINDOW_PX, centre + EDGE_HALF_WINDOW_PX);
        // the backdrop just outside the window, as a quadratic in the distance from it
        let mut m = nalgebra::Matrix3::<f64>::zeros();
        let mut rhs = nalgebra::Vector3::<f64>::zeros();
        for j in 1..=EDGE_BACKDROP_PX {
            let x = if outward < 0 { a - j } else { b + j };
            let basis =
                nalgebra::Vector3::new(1.0, (x - centre) as f64, ((x - centre) as f64).powi(2));
            m += basis * basis.transpose();
            rhs += basis * value(x)?;
        }
        let c = m.try_inverse()? * rhs;
        let backdrop = |x: i64| {
            let t = (x - centre) as f64;
            c[0] + c[1] * t + c[2] * t * t
        };
        let mut share = 0.0;
        for x in a..=b {
            let contrast = backdrop(x) - k;
            if contrast.abs() < 1e-3 {
                return None;
            }
            share += (value(x)? - k) / contrast;
        }
        let e = if outward < 0 {
            a as f64 - 0.5 + share
        } else {
            b as f64 + 0.5 - share
        };
        (a as f64 - 0.5..=b as f64 + 0.5).contains(&e).then_some(e)
    };
    let (mut left, mut right) = (xm - half, xm + half);
    for pass in 0..2 {
        let (l, r) = (edge(left, -1)?, edge(right, 1)?);
        let settled = (l - left).abs() <= 1.0 && (r - right).abs() <= 1.0;
        (left, right) = (l, r);
        if settled || pass == 1 {
            break;
        }
    }
    Some(0.5 * (left + right))
}

/// The contrast a block must have against the background beside the root: eight times the
/// pixel noise, so noise cannot fake a block, and twice the backdrop's own spread, so a fold
/// or a gradient cannot either; and not under 0.04 (of full scale) on a noiseless image.
/// Where the pixel noise cannot be read, the spread stands for it, as before.
pub(super) fn block_contrast_floor(noise: Option<f32>, spread: f32) -> f32 {
    let noise = noise.map_or(spread, |n| n.min(spread));
    (8.0 * noise).max(2.0 * spread).max(0.04)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One scan line across a block (level 0.17, 70 px wide, edges blurred σ 0.8 px, area
    /// sampled) in front of a folded backdrop 0.8·(1 + 0.3 cos(2πx/60 + φ)), at every fold
    /// phase and subpixel position: the edges' midpoint is the block's centre to within
    /// 0.06 px, where the contrast centroid against one line through the margins misses by
    /// pixels.
    #[test]
    fn a_blocks_centre_between_its_edges_ignores_the_folds_behind_it() {
        let erf_cdf = |z: f64| 0.5 * (1.0 + crate::special::erf(z / std::f64::consts::SQRT_2));
        let (k, half, x0) = (0.17f64, 35.0, 20i64);
        let mut worst = 0.0f64;
        for phase in 0..12 {
            let phi = phase as f64 * std::f64::consts::TAU / 12.0;
            for sub in 0..5 {
                let centre = 70.0 + sub as f64 * 0.2;
                let line: Vec<f32> = (x0..x0 + 101)
                    .map(|x| {
                        let bg = 0.8
                            * (1.0 + 0.3 * (std::f64::consts::TAU * x as f64 / 60.0 + phi).cos());
                        // the share of the pixel covered by the block, blurred
                        let inside = erf_cdf((x as f64 - (centre - half)) / 0.8)
                            - erf_cdf((x as f64 - (centre + half)) / 0.8);
                        (bg + (k - bg) * inside) as f32
                    })
                    .collect();
                let predicted = centre + 1.3;
                let found = edge_centre(&line, x0, (predicted, half - 1.0), k as f32)
                    .expect("both edges found");
                worst = worst.max((found - centre).abs());
            }
        }
        assert!(worst < 0.06, "centre {worst} px off");
    }

    /// Pixel noise read from second differences beside the root: a steep gradient (0.015
    /// a pixel across the beam, which spreads the ring of samples by σ 0.1) with σ 0.01 of
    /// noise added reads σ within 15 %.
    #[test]
    fn the_pixel_noise_beside_the_root_ignores_the_backdrops_gradient() {
        let (w, h) = (96, 96);
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut gauss = || {
            // Box–Muller from two uniforms of a xorshift
            let mut u = || {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
            };
            let (a, b) = (u(), u());
            (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
        };
        let data: Vec<f32> = (0..w * h)
            .map(|i| (0.2 + 0.015 * (i % w) as f64 + 0.01 * gauss()) as f32)
            .collect();
        let img = Image::new(w, h, data);
        let (root_end, d) = ([48.0, 40.0], [0.0, 1.0]);
        let noise = pixel_noise_beside(&img, root_end, d).expect("read");
        let (_, spread) = background_beside(&img, root_end, d);
        assert!((noise - 0.01).abs() < 0.0015, "noise σ {noise}");
        assert!(
            spread > 5.0 * noise,
            "the ring's spread {spread} is the gradient's"
        );
        assert!(
            block_contrast_floor(Some(noise), spread) < 0.63,
            "a black block passes"
        );
    }
}
