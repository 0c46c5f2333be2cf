//! The setup preview: what setup found in the first frames, with a confidence for each
//! part, before a whole recording is tracked. `beamscope setup` prints it and draws it
//! ([`crate::report::setup_image`]); extraction's summary carries the same parts.
//!
//! Data flow: footage → [`super::setup::choose_method`] (polarity, beam, clamp or a given
//! root, method and scale) → [`super::axis::axis_from_block_sample`] (the rest axis), both
//! as extraction runs them → one
//! frame's centreline found afresh ([`super::tracking::centreline_in_frame`]) → [`Preview`].

use super::axis;
use super::centreline::Curve;
use super::image::Image;
use super::setup::Chosen;
use super::{ExtractError, ExtractOptions, Method, Setup, Tracked};
use crate::footage::{Frame, FrameSource};
use serde::{Deserialize, Serialize};

/// One part of the scene, how sure setup is of it (0 to 1), and why.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Finding {
    pub part: String,
    pub value: String,
    pub confidence: f64,
    pub why: String,
}

/// What setup found, for the preview image and the printed summary; extraction's summary
/// carries it as `setup_preview`, from which the report draws each run's setup image.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Preview {
    pub setup: Setup,
    pub method_used: Method,
    pub method_note: String,
    pub sigma_px: f64,
    /// The setup frame's centreline (image px, root first), where one was followed.
    pub centreline_px: Vec<[f64; 2]>,
    /// The tip at the beam's length where the scale is given, else the detected end.
    pub tip_px: Option<[f64; 2]>,
    /// mm/px: given, or what this frame's detected length implies.
    pub mm_per_px: Option<f64>,
    pub findings: Vec<Finding>,
    pub hints_used: Vec<String>,
    pub roi_px: Option<[f64; 4]>,
    pub seconds: f64,
}

fn ramp(v: f64, bad: f64, good: f64) -> f64 {
    ((v - bad) / (good - bad)).clamp(0.0, 1.0)
}

/// Runs setup on `src` and measures the setup frame's centreline; the setup frame comes
/// back with the preview, for drawing it on.
pub fn preview(
    src: &mut dyn FrameSource,
    opts: &ExtractOptions,
) -> Result<(Preview, Frame), ExtractError> {
    let started = std::time::Instant::now();
    let path = src.info().path.display().to_string();
    let (
        Chosen {
            setup: su,
            kernels,
            method_used,
            method_note,
        },
        sample,
    ) = super::set_up(src, opts, &path)?;
    let frame = src.read_frame(su.frame)?;
    let img = Image::from_frame(&frame);
    let run = ExtractOptions {
        method: method_used,
        ..opts.clone()
    };
    let tracked = super::tracking::centreline_in_frame(&img, &su, &run, &kernels);
    let mut p = Preview::assemble(
        su,
        &sample,
        opts,
        (method_used, method_note, kernels.sigma),
        tracked.as_ref(),
    );
    p.seconds = started.elapsed().as_secs_f64();
    Ok((p, frame))
}

impl Preview {
    /// The preview of what setup found and the setup frame's track (`tracked`, where it
    /// was followed); `method` is the method used, why, and the detector scale.
    pub fn assemble(
        su: Setup,
        sample: &axis::BlockSample,
        opts: &ExtractOptions,
        (method_used, method_note, sigma_px): (Method, String, f64),
        tracked: Option<&Tracked>,
    ) -> Preview {
        // this frame's end, less what its shape makes it read long by, as extraction
        // corrects every frame's (`free_end`)
        let free_end = super::free_end::FreeEnd::assess(
            opts.hints.free_end.unwrap_or_default(),
            opts.hints.free_end.is_some(),
            su.line_width_px,
            &tracked
                .and_then(|t| t.end_blur_px)
                .map(|b| vec![(b, 0.0)])
                .unwrap_or_default(),
        );
        let curve: Option<Curve> = tracked.and_then(|t| t.curve.clone()).map(|mut c| {
            c.end_s = free_end.corrected_end_px(c.end_s, c.end_on_block);
            c
        });
        let curve = curve.as_ref();
        let length_px = opts.mm_per_px.map(|s| opts.length_mm / s);
        let tip_px = curve.map(|c| c.at(length_px.unwrap_or(c.end_s).min(c.end_s.max(1.0))));
        let mm_per_px = opts
            .mm_per_px
            .or_else(|| curve.map(|c| opts.length_mm / c.end_s));
        let end_cut = tracked.is_some_and(|t| t.end_cut);
        let findings = findings(
            &su,
            sample,
            opts,
            curve,
            length_px,
            end_cut,
            free_end.correction_px,
        );
        Preview {
            centreline_px: curve.map(|c| c.points.clone()).unwrap_or_default(),
            tip_px,
            mm_per_px,
            findings,
            hints_used: opts.hints.describe(),
            roi_px: opts.hints.roi_px,
            method_used,
            method_note,
            sigma_px,
            setup: su,
            seconds: 0.0,
        }
    }
}

/// What setup saw, from which each part's [`Finding`] is drawn.
struct Seen<'a> {
    su: &'a Setup,
    sample: &'a axis::BlockSample,
    opts: &'a ExtractOptions,
    curve: Option<&'a Curve>,
    length_px: Option<f64>,
    end_cut: bool,
    /// Taken off the detected end for its shape (`--free-end`), px.
    end_correction_px: f64,
    /// The beam's line strength over the noise.
    snr: f64,
}

fn findings(
    su: &Setup,
    sample: &axis::BlockSample,
    opts: &ExtractOptions,
    curve: Option<&Curve>,
    length_px: Option<f64>,
    end_cut: bool,
    end_correction_px: f64,
) -> Vec<Finding> {
    let seen = Seen {
        su,
        sample,
        opts,
        curve,
        length_px,
        end_cut,
        end_correction_px,
        snr: su.beam_strength / su.strength_noise,
    };
    let mut out = vec![
        seen.polarity(),
        seen.clamp(),
        seen.root(),
        seen.axis(),
        seen.line(),
        seen.tip(),
        seen.scale(),
    ];
    out.extend(stuck_pixels(su));
    out
}

/// The sensor's stuck pixels, where there are any.
fn stuck_pixels(su: &Setup) -> Option<Finding> {
    let px = &su.defective_pixels;
    if px.is_empty() {
        return None;
    }
    // the first only: the legend under a small frame has room for one line (the summary's
    // `setup.defective_pixels` lists them all)
    Some(Finding {
        part: "defects".into(),
        value: format!(
            "{} stuck pixel{}, corrected; the first at ({}, {})",
            px.len(),
            if px.len() == 1 { "" } else { "s" },
            px[0][0],
            px[0][1]
        ),
        confidence: 1.0,
        why: format!(
            "beyond all eight neighbours by more than {:.0} % of full scale in every setup frame (hot or dead pixels of the sensor), read as the median of their neighbours",
            100.0 * super::defects::DEPARTURE
        ),
    })
}

impl Seen<'_> {
    fn polarity(&self) -> Finding {
        let Seen { su, snr, opts, .. } = *self;
        let h = &opts.hints;
        Finding {
            part: "polarity".into(),
            value: match su.polarity {
                super::ridge::Polarity::Dark => "dark (backlit)".into(),
                super::ridge::Polarity::Bright => "bright (front-lit)".into(),
            },
            confidence: if h.polarity.is_some() {
                1.0
            } else {
                ramp(snr, 3.0, 10.0)
            },
            why: if h.polarity.is_some() {
                "given".into()
            } else {
                format!("the beam's line stands {snr:.1} times above the noise in this polarity")
            },
        }
    }

    fn clamp(&self) -> Finding {
        let Seen { su, .. } = *self;
        match &su.clamp.block {
            Some(b) => {
                let contrast = (b.level - b.background_level).abs() as f64;
                Finding {
                    part: "clamp".into(),
                    value: format!(
                        "block {:.0} px wide, {:.0} px deep",
                        2.0 * b.half_width_px,
                        b.depth_px
                    ),
                    confidence: ramp(contrast, 0.04, 0.2),
                    why: format!(
                        "the block's level differs from the background by {contrast:.2} of full scale{}",
                        if b.uneven_backdrop {
                            "; the backdrop beside it is uneven (folds or a gradient), so its rows are centred between its edges and the line is taken against the backdrop's slope"
                        } else {
                            ""
                        }
                    ),
                }
            }
            None => Finding {
                part: "clamp".into(),
                value: "none: the root is fixed".into(),
                confidence: 1.0,
                why: format!(
                    "the root was given and no block lies there; no base motion is measured{}",
                    if su.clamp.uneven_backdrop_at_root {
                        "; the backdrop beside the beam's first pixels is uneven (folds or a gradient), so the line is taken against the backdrop's slope"
                    } else {
                        ""
                    }
                ),
            },
        }
    }

    fn root(&self) -> Finding {
        let Seen {
            su, curve, opts, ..
        } = *self;
        let h = &opts.hints;
        let root = su.clamp.root;
        let first_gap = curve
            .and_then(|c| c.points.get(1))
            .map(|p| (p[0] - root[0]).hypot(p[1] - root[1]));
        Finding {
            part: "root".into(),
            value: format!("({:.1}, {:.1}) px", root[0], root[1]),
            confidence: if h.root_px.is_some() {
                1.0
            } else {
                first_gap.map_or(0.0, |g| 1.0 - ramp(g, 4.0, 12.0))
            },
            why: match (h.root_px, first_gap) {
                (Some(_), _) => "given".into(),
                (None, Some(g)) => format!(
                    "where the beam meets the block's face; the first line point is {g:.1} px from it"
                ),
                (None, None) => {
                    "where the beam meets the block's face; no line was followed from it".into()
                }
            },
        }
    }

    fn axis(&self) -> Finding {
        let Seen {
            su, sample, opts, ..
        } = *self;
        let h = &opts.hints;
        let roll = su.clamp.roll_deg;
        Finding {
            part: "rest axis".into(),
            value: format!(
                "roll {roll:.3}° from image up ({})",
                su.orientation(h.gravity)
            ),
            confidence: if h.axis.is_some() {
                1.0
            } else if su.clamp.block.is_some() && sample.frames == 0 {
                0.8
            } else if su.clamp.block.is_some() {
                1.0 - ramp(sample.spread_deg, 0.05, 0.5)
            } else {
                0.5
            },
            why: if h.axis.is_some() {
                "given".into()
            } else if su.clamp.block.is_some() && sample.frames == 0 {
                "normal to the face of a clamp bar too thin for its midline, in the setup frame"
                    .into()
            } else if su.clamp.block.is_some() {
                format!(
                    "the clamp block's midline in {} frames, spread {:.3}°; refined over every frame during extraction",
                    sample.frames, sample.spread_deg
                )
            } else {
                "the line's direction over 60 px from the given root in one frame: give --axis if the beam was not at rest".into()
            },
        }
    }

    fn line(&self) -> Finding {
        let Seen { su, curve, snr, .. } = *self;
        match curve {
            Some(c) => {
                let found = c.end_s;
                Finding {
                    part: "line".into(),
                    value: format!("{:.0} px long, {:.1} px wide", found, su.line_width_px),
                    confidence: ramp(snr, 4.0, 10.0) * (1.0 - ramp(c.residual_px, 0.15, 0.5)),
                    why: format!(
                        "followed from the root; signal-to-noise {snr:.1}, smoothing residual {:.3} px",
                        c.residual_px
                    ),
                }
            }
            None => Finding {
                part: "line".into(),
                value: "not followed from the root".into(),
                confidence: 0.0,
                why: "no line starts at the root in this frame: check the root and the axis".into(),
            },
        }
    }

    fn tip(&self) -> Finding {
        let Seen {
            curve,
            length_px,
            end_cut,
            end_correction_px,
            ..
        } = *self;
        let corrected = if end_correction_px > 0.0 {
            format!(" (a round end: {end_correction_px:.2} px taken off where it was detected)")
        } else {
            String::new()
        };
        match (length_px, curve) {
            (Some(l), Some(c)) if end_cut => Finding {
                part: "tip".into(),
                value: format!("at {l:.0} px along the line (the given length and scale)"),
                confidence: 1.0 - ramp(l - c.s.last().copied().unwrap_or(0.0), 2.0, 10.0),
                why: "the line runs to the edge of the region of interest, which ends it there; the tip lies before that edge".into(),
            },
            (Some(l), Some(c)) => Finding {
                part: "tip".into(),
                value: format!("at {l:.0} px along the line (the given length and scale)"),
                confidence: 1.0 - ramp((c.end_s - l).abs(), 2.0, 10.0),
                why: format!("the detected end lies {:+.1} px from it{corrected}", c.end_s - l),
            },
            (None, Some(c)) => Finding {
                part: "tip".into(),
                value: format!("the detected end, {:.0} px along the line", c.end_s),
                confidence: 0.5,
                why: format!("the scale is inferred from the length: the tip is the detected end{corrected}, over every frame during extraction"),
            },
            (_, None) => Finding {
                part: "tip".into(),
                value: "not found".into(),
                confidence: 0.0,
                why: "no line was followed".into(),
            },
        }
    }

    fn scale(&self) -> Finding {
        let Seen { opts, curve, .. } = *self;
        Finding {
            part: "scale".into(),
            value: match (opts.mm_per_px, curve) {
                (Some(s), _) => format!("{s:.5} mm/px"),
                (None, Some(c)) => format!("{:.5} mm/px", opts.length_mm / c.end_s),
                (None, None) => "unknown".into(),
            },
            confidence: if opts.mm_per_px.is_some() {
                1.0
            } else if curve.is_some() {
                0.5
            } else {
                0.0
            },
            why: if opts.mm_per_px.is_some() {
                "given (--mm-per-px)".into()
            } else {
                format!(
                    "this frame's detected length against {} mm; extraction infers it from every frame",
                    opts.length_mm
                )
            },
        }
    }
}
