//! The image scale, mm/px: given, or inferred from the beam's known length and the
//! detected free-end arc lengths over all frames.

use super::{median, ExtractError};
use serde::Serialize;

#[derive(Debug, Clone, Serialize)]
pub struct ScaleReport {
    pub mm_per_px: f64,
    pub source: String,
    /// Relative spread (MAD / median) of the per-frame lengths it was inferred from.
    pub spread: Option<f64>,
    pub frames_used: usize,
}

impl ScaleReport {
    pub fn given(mm_per_px: f64) -> ScaleReport {
        ScaleReport {
            mm_per_px,
            source: "given (--mm-per-px)".into(),
            spread: None,
            frames_used: 0,
        }
    }

    /// The scale from the beam length `length_mm` and each frame's detected free-end arc
    /// length, px. The upper quartile is taken: motion blur hides a moving tip and
    /// shortens detections, while frames near the turning points, where the tip is nearly
    /// still, are right.
    pub fn from_length(
        length_mm: f64,
        detected_px: &mut [f64],
        path: &str,
    ) -> Result<ScaleReport, ExtractError> {
        if detected_px.is_empty() {
            return Err(ExtractError::NoCentreline(path.into(), 0));
        }
        detected_px.sort_by(|a, b| a.total_cmp(b));
        let upper = detected_px[(3 * detected_px.len()) / 4];
        let mut dev: Vec<f64> = detected_px.iter().map(|l| (l - upper).abs()).collect();
        let mad = median(&mut dev);
        Ok(ScaleReport {
            mm_per_px: length_mm / upper,
            source: format!(
                "inferred from the beam length {length_mm} mm and the upper-quartile detected length {upper:.2} px"
            ),
            spread: Some(1.4826 * mad / upper),
            frames_used: detected_px.len(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scale_follows_the_upper_quartile_of_the_detected_lengths() {
        // about 600 px in most frames, a quarter shortened by blur: the upper quartile
        // ignores them (sorted, index 75 is the 51st of the long ones, i = 67)
        let mut lens: Vec<f64> = (0..100)
            .map(|i| {
                if i % 4 == 0 {
                    560.0
                } else {
                    600.0 + 0.01 * i as f64
                }
            })
            .collect();
        let s = ScaleReport::from_length(81.5, &mut lens, "x").unwrap();
        assert!((s.mm_per_px - 81.5 / 600.67).abs() < 1e-9, "{s:?}");
        assert_eq!(s.frames_used, 100);
        assert!(matches!(
            ScaleReport::from_length(81.5, &mut [], "clip.mraw"),
            Err(ExtractError::NoCentreline(p, _)) if p == "clip.mraw"
        ));
    }
}
