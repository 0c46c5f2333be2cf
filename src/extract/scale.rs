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
    /// length with the tip's speed there (px, px/frame). The lengths of the quarter of the
    /// frames where the tip moved least are taken, their median: a moving tip is smeared
    /// along its path, and its detected end lies up to 0.4 px beyond the true one at 0.5 g,
    /// while near the turning points, where the tip is nearly still and sharp, the end lay
    /// within 0.04 px of it (scripts/bench/axis.sh).
    pub fn from_length(
        length_mm: f64,
        detected: &[(f64, f64)],
        path: &str,
    ) -> Result<ScaleReport, ExtractError> {
        if detected.is_empty() {
            return Err(ExtractError::NoCentreline(path.into(), 0));
        }
        let slow = slowest_quarter(detected);
        let n = slow.len();
        let mut lengths: Vec<f64> = slow.iter().map(|d| d.0).collect();
        let length = median(&mut lengths);
        let mut dev: Vec<f64> = lengths.iter().map(|l| (l - length).abs()).collect();
        let mad = median(&mut dev);
        let fastest = slow[n - 1].1;
        Ok(ScaleReport {
            mm_per_px: length_mm / length,
            source: format!(
                "inferred from the beam length {length_mm} mm and the median detected length {length:.2} px of the {n} frames where the tip moved least (at most {fastest:.2} px a frame)"
            ),
            spread: Some(1.4826 * mad / length),
            frames_used: n,
        })
    }
}

/// Of (value, tip speed) pairs, the quarter (at least 8, or all) where the tip moved
/// least, slowest first: where the tip is nearly still and sharp.
pub fn slowest_quarter(values: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut by_speed = values.to_vec();
    by_speed.sort_by(|a, b| a.1.total_cmp(&b.1));
    let n = (values.len() / 4).max(8).min(values.len());
    by_speed.truncate(n);
    by_speed
}

/// Each frame's detected free-end arc length, corrected for the end's shape
/// ([`super::free_end::FreeEnd::corrected_end_px`]), with the tip's speed there (px,
/// px/frame), over an evenly spaced sample of the tracked frames whose end is not cut by
/// the region of interest: what [`ScaleReport::from_length`] takes.
pub fn slow_ends(
    log: &super::spill::TrackLog,
    free_end: &super::free_end::FreeEnd,
) -> Vec<(f64, f64)> {
    with_tip_speed(log, |t| {
        t.end
            .filter(|_| !t.end_cut)
            .map(|e| free_end.corrected_end_px(e.0, t.end_on_block))
    })
}

/// `value` of each tracked frame that has one, with the tip's speed there (px/frame),
/// over an evenly spaced sample of the frames.
pub fn with_tip_speed(
    log: &super::spill::TrackLog,
    value: impl Fn(&super::Tracked) -> Option<f64>,
) -> Vec<(f64, f64)> {
    let mut sampled = super::spill::Decimated::default();
    let tip = |t: &std::borrow::Cow<super::Tracked>| (t.frame, t.end.map(|e| e.1));
    for (before, t, after) in super::spill::with_neighbours(log.iter(), tip) {
        let speed = tip_speed(before, tip(&t), after);
        if let Some(v) = value(&t) {
            // a frame with no tracked neighbour has no speed: taken last
            sampled.push((v, speed.unwrap_or(f64::INFINITY)));
        }
    }
    sampled.into_items()
}

/// The tip's speed in each frame, px per frame: the change of its position between the
/// frames either side (one side at the ends, None where the neighbours are not tracked).
pub fn tip_speeds(tips: &[(usize, Option<[f64; 2]>)]) -> Vec<Option<f64>> {
    (0..tips.len())
        .map(|i| {
            let before = i.checked_sub(1).map(|j| tips[j]);
            tip_speed(before, tips[i], tips.get(i + 1).copied())
        })
        .collect()
}

/// A frame's number and its tip's point (None where not tracked).
type Tip = (usize, Option<[f64; 2]>);

/// One frame's tip speed ([`tip_speeds`]) from its tip and its neighbours' (None beyond
/// the ends).
fn tip_speed(before: Option<Tip>, here: Tip, after: Option<Tip>) -> Option<f64> {
    let at = |t: Option<Tip>| t.and_then(|(f, p)| p.map(|p| (f as f64, p)));
    let here = at(Some(here))?;
    let ((f0, a), (f1, b)) = (at(before).unwrap_or(here), at(after).unwrap_or(here));
    (f1 > f0).then(|| (b[0] - a[0]).hypot(b[1] - a[1]) / (f1 - f0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scale_comes_from_the_frames_where_the_tip_moved_least() {
        // 600 px where the tip is slow, 0.4 px longer where it is fast (smeared), and a
        // few frames shortened by blur in between
        let detected: Vec<(f64, f64)> = (0..100)
            .map(|i| {
                let speed = (i as f64 * 0.37).sin().abs() * 60.0;
                let len = if speed < 25.0 {
                    600.0 + 0.001 * i as f64
                } else {
                    600.4 - (i % 7) as f64
                };
                (len, speed)
            })
            .collect();
        let s = ScaleReport::from_length(81.5, &detected, "x").unwrap();
        assert_eq!(s.frames_used, 25);
        assert!((s.mm_per_px * 600.05 / 81.5 - 1.0).abs() < 1e-4, "{s:?}");
        assert!(matches!(
            ScaleReport::from_length(81.5, &[], "clip.mraw"),
            Err(ExtractError::NoCentreline(p, _)) if p == "clip.mraw"
        ));
        // fewer than 32 frames: the slowest 8
        let s = ScaleReport::from_length(81.5, &detected[..10], "x").unwrap();
        assert_eq!(s.frames_used, 8);
    }

    #[test]
    fn the_tip_speed_is_the_change_between_neighbouring_frames() {
        let tips = vec![
            (0, Some([0.0, 0.0])),
            (1, Some([3.0, 4.0])),
            (2, Some([6.0, 8.0])),
            (3, None),
            (5, Some([6.0, 8.0])),
        ];
        let v = tip_speeds(&tips);
        assert_eq!(v[0], Some(5.0));
        assert_eq!(v[1], Some(5.0));
        assert_eq!(v[2], Some(5.0));
        assert_eq!(v[3], None);
        // no tracked neighbour: no speed
        assert_eq!(v[4], None);
    }
}
