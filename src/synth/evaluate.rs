//! Accuracy of an extraction against the renderer's exact truth: the perpendicular
//! distance of every measured station to the true centreline (a 2001-station truth, so the
//! truth's own chord error is below 1e-4 px), tip errors and per-frame worst errors, all in
//! pixels of the rendered scale.

use super::motion::Motion;
use super::Scene;
use crate::records::{FrameRecord, FrameStatus, ShapeRecord};
use serde::Serialize;

#[derive(Debug, Clone, Serialize)]
pub struct Accuracy {
    pub frames: usize,
    pub frames_measured: usize,
    pub centreline_rms_px: f64,
    pub centreline_max_px: f64,
    pub tip_w_rms_px: f64,
    pub tip_u_rms_px: f64,
    pub tip_rotation_rms_deg: f64,
    pub base_rms_px: f64,
    /// Worst station distance per frame (NaN where lost).
    pub frame_max_px: Vec<f64>,
    pub status: Vec<FrameStatus>,
}

fn dist_to_polyline(p: [f64; 2], xs: &[f64], ws: &[f64], lo: usize, hi: usize) -> f64 {
    let mut best = f64::INFINITY;
    for i in lo..hi {
        let (ax, aw, bx, bw) = (xs[i], ws[i], xs[i + 1], ws[i + 1]);
        let (dx, dw) = (bx - ax, bw - aw);
        let l2 = dx * dx + dw * dw;
        let t = if l2 > 0.0 {
            (((p[0] - ax) * dx + (p[1] - aw) * dw) / l2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let (ex, ew) = (ax + t * dx - p[0], aw + t * dw - p[1]);
        best = best.min((ex * ex + ew * ew).sqrt());
    }
    best
}

fn rms(v: &[f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

/// Compares frames and shapes (as `extract` writes them) with the truth of `scene`.
/// Frames of every status are included (a flagged frame's error is part of the figure);
/// `only_ok` restricts the figures to frames reported `ok`.
pub fn evaluate(
    scene: &Scene,
    motion: &Motion,
    frames: &[FrameRecord],
    shapes: &[ShapeRecord],
    only_ok: bool,
) -> Accuracy {
    let l = scene.beam.length_mm;
    let px = l / scene.camera.mm_per_px;
    let dense = 2001;
    let (mut cl, mut tw, mut tu, mut tr, mut tb) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut frame_max = vec![f64::NAN; frames.len()];
    let mut by_frame = std::collections::HashMap::new();
    for s in shapes {
        by_frame.insert(s.frame, s);
    }
    let mut measured = 0;
    for (fi, r) in frames.iter().enumerate() {
        if r.status == FrameStatus::Lost || (only_ok && r.status != FrameStatus::Ok) {
            continue;
        }
        let Some(shape) = by_frame.get(&r.frame) else {
            continue;
        };
        measured += 1;
        let t = scene.start_time_s + r.frame as f64 / scene.camera.fps;
        let c = motion.centreline(t, dense);
        let xs: Vec<f64> = (0..dense)
            .map(|i| i as f64 / (dense - 1) as f64 + c.u_d[i])
            .collect();
        let n = shape.stations.len();
        let mut worst: f64 = 0.0;
        for (k, [w, u]) in shape.stations.iter().enumerate() {
            let s = k as f64 / (n - 1) as f64;
            let centre = (s * (dense - 1) as f64) as usize;
            let (lo, hi) = (centre.saturating_sub(60), (centre + 60).min(dense - 1));
            let d = dist_to_polyline([s + u, *w], &xs, &c.w_d, lo, hi) * px;
            worst = worst.max(d);
            cl.push(d);
        }
        frame_max[fi] = worst;
        let tip = dense - 1;
        if let (Some(w), Some(u), Some(rot)) = (r.tip_w_mm, r.tip_u_mm, r.tip_rot_deg) {
            tw.push((w / l - c.w_d[tip]) * px);
            tu.push((u / l - c.u_d[tip]) * px);
            tr.push(rot - c.tip_rotation_rad.to_degrees());
        }
        if let Some(b) = r.base_mm {
            tb.push((b - motion.base_m(t) * 1e3) / scene.camera.mm_per_px);
        }
    }
    Accuracy {
        frames: frames.len(),
        frames_measured: measured,
        centreline_rms_px: rms(&cl),
        centreline_max_px: cl.iter().fold(0.0, |a: f64, b| a.max(*b)),
        tip_w_rms_px: rms(&tw),
        tip_u_rms_px: rms(&tu),
        tip_rotation_rms_deg: rms(&tr),
        base_rms_px: rms(&tb),
        frame_max_px: frame_max,
        status: frames.iter().map(|r| r.status).collect(),
    }
}

/// One rendered scene extracted with one set of options and scored against its truth:
/// what the failure-boundary sweep (`examples/failure_boundaries.rs`) and its tests share.
#[derive(Debug, Clone, Serialize)]
pub struct Trial {
    pub accuracy: Accuracy,
    /// Frames reported `ok`, `low_quality` and `lost`.
    pub ok: usize,
    pub low_quality: usize,
    pub lost: usize,
    /// Frames reported `ok` although more than 1 px off the truth somewhere: must be none.
    pub ok_but_over_1px: usize,
    /// The extractor's own line signal-to-noise ratio (beam strength over noise), None
    /// where the setup failed.
    pub line_snr: Option<f64>,
    /// Why the extraction stopped, where it did.
    pub error: Option<String>,
    /// What the tip's fit took the free end to carry (`extract::tip::EndShearTest`).
    pub end_load: Option<crate::extract::centreline::EndLoad>,
}

/// The accuracy targets of the `ridge` detector (issue 4): centreline RMS 0.05 px, tip w
/// and u 0.1 px, tip rotation 0.2°, no frame lost.
pub const RIDGE_TARGETS: Targets = Targets {
    centreline_px: 0.05,
    tip_px: 0.1,
    rotation_deg: 0.2,
};

/// `canny` misses the ridge targets on clean footage (whole-pixel edges); its own stated
/// accuracy on the reference scenes (tests/extract.rs) is its target.
pub const CANNY_TARGETS: Targets = Targets {
    centreline_px: 0.25,
    tip_px: 0.8,
    rotation_deg: 1.2,
};

#[derive(Debug, Clone, Copy, Serialize)]
pub struct Targets {
    pub centreline_px: f64,
    pub tip_px: f64,
    pub rotation_deg: f64,
}

impl Trial {
    /// Whether the extraction meets `t` over every frame, with none lost.
    pub fn meets(&self, t: &Targets) -> bool {
        let a = &self.accuracy;
        self.error.is_none()
            && self.lost == 0
            && a.centreline_rms_px <= t.centreline_px
            && a.tip_w_rms_px <= t.tip_px
            && a.tip_u_rms_px <= t.tip_px
            && a.tip_rotation_rms_deg <= t.rotation_deg
    }
}

/// Renders `scene` into `dir`, extracts it with `opts` and scores it.
pub fn trial(
    scene: &Scene,
    opts: &crate::extract::ExtractOptions,
    dir: &std::path::Path,
) -> anyhow::Result<Trial> {
    let summary = super::render(scene, dir, |_, _| {})?;
    let motion = super::build_motion(scene)?;
    let src = crate::footage::open(&summary.footage)?;
    let ex = match crate::extract::extract(src, opts, |_, _| {}) {
        Ok(ex) => ex,
        Err(e) => {
            return Ok(Trial {
                accuracy: evaluate(scene, &motion, &[], &[], false),
                ok: 0,
                low_quality: 0,
                lost: scene.frames,
                ok_but_over_1px: 0,
                line_snr: None,
                error: Some(e.to_string()),
                end_load: None,
            })
        }
    };
    let accuracy = evaluate(scene, &motion, &ex.frames, &ex.shapes, false);
    let count = |s: FrameStatus| ex.frames.iter().filter(|f| f.status == s).count();
    let ok_but_over_1px = accuracy
        .frame_max_px
        .iter()
        .zip(&accuracy.status)
        .filter(|(w, s)| **s == FrameStatus::Ok && **w > 1.0)
        .count();
    Ok(Trial {
        ok: count(FrameStatus::Ok),
        low_quality: count(FrameStatus::LowQuality),
        lost: count(FrameStatus::Lost),
        ok_but_over_1px,
        line_snr: Some(ex.setup.beam_strength / ex.setup.strength_noise),
        error: None,
        end_load: ex.totals.end_shear.map(|t| t.end_load),
        accuracy,
    })
}
