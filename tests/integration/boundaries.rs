//! The failure boundary of each extraction method, as `examples/failure_boundaries.rs`
//! measured it (bench/boundaries.json): for each imaging parameter, a value just inside
//! the boundary, where the method meets its targets, and one just outside, where it no
//! longer does and says so: some frames are flagged, and no frame is reported `ok` while
//! more than 1 px off the truth.
//!
//! Each trial renders the reference scene with one parameter changed (`synth::sweep`).

use beamscope::extract::centreline::EndLoad;
use beamscope::extract::{ExtractOptions, Method};
use beamscope::synth::evaluate::{trial, Targets, Trial, CANNY_TARGETS, RIDGE_TARGETS};
use beamscope::synth::sweep::{scene_with, Knob};
use std::path::Path;

fn run(knob: Knob, value: f64, method: Method) -> Trial {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let scene = scene_with(root, knob, value).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let opts = ExtractOptions {
        method,
        mm_per_px: Some(scene.camera.mm_per_px),
        ..Default::default()
    };
    let t = trial(&scene, &opts, dir.path()).unwrap();
    eprintln!(
        "{} = {value}, {method:?}: centreline {:.3} px, tip w {:.3} u {:.3} px, rotation {:.3} deg, ok {} low {} lost {}, ok but > 1 px {}",
        knob.name(),
        t.accuracy.centreline_rms_px,
        t.accuracy.tip_w_rms_px,
        t.accuracy.tip_u_rms_px,
        t.accuracy.tip_rotation_rms_deg,
        t.ok,
        t.low_quality,
        t.lost,
        t.ok_but_over_1px
    );
    t
}

fn targets(method: Method) -> Targets {
    match method {
        Method::Canny => CANNY_TARGETS,
        _ => RIDGE_TARGETS,
    }
}

/// Just inside: the targets hold, over every frame.
fn holds(knob: Knob, value: f64, method: Method) -> Trial {
    let t = run(knob, value, method);
    assert!(
        t.meets(&targets(method)),
        "{} = {value}: {method:?} should meet its targets: {:?}",
        knob.name(),
        t.accuracy
    );
    assert_eq!(t.ok_but_over_1px, 0);
    t
}

/// Just outside: the targets fail, and the extraction says so.
fn flagged(knob: Knob, value: f64, method: Method) {
    let t = run(knob, value, method);
    assert!(
        !t.meets(&targets(method)),
        "{} = {value}: {method:?} was expected past its boundary",
        knob.name()
    );
    assert!(t.ok < knob.frames(), "no frame flagged");
    assert_eq!(
        t.ok_but_over_1px, 0,
        "frames more than 1 px off reported ok"
    );
}

// Values from bench/boundaries.json (moderate scene, 48 frames of its fastest swing; the
// bend scene, 40 frames around the largest rotation). Where the targets fail gradually
// first, with every frame still within the flags' 1 px, the outside value is the first
// one whose frames are also flagged; the note says what lies between.

#[test]
fn ridge_noise_boundary() {
    // The boundary lies between 4 DN (line SNR 9: 0.048 px in a release build, 0.052 px in
    // the test profile: presumably last-bit differences between the builds move a few
    // pixels by a grey level, and at this noise the error moves by ±10 % with the image)
    // and 6 DN (SNR 6: 0.07 px, every frame flagged); 3 DN is inside in both builds.
    holds(Knob::Noise, 3.0, Method::Ridge);
    flagged(Knob::Noise, 6.0, Method::Ridge);
}

#[test]
fn ridge_contrast_boundary() {
    // 90 DN: 0.032 px; at 45 DN tip u misses by 8 % (0.108 px) with every frame ok and
    // within 0.3 px; 30 DN: SNR 6, every frame flagged
    holds(Knob::Contrast, 90.0, Method::Ridge);
    flagged(Knob::Contrast, 30.0, Method::Ridge);
}

#[test]
fn ridge_optical_blur_boundary() {
    // σ 1.2 px (line 3.1 px wide): 0.024 px; σ 1.6 px (4.1 px, past 2√3 σ of the default
    // scale): 0.072 px and every frame flagged (`auto` widens σ instead)
    holds(Knob::OpticalBlur, 1.2, Method::Ridge);
    flagged(Knob::OpticalBlur, 1.6, Method::Ridge);
}

#[test]
fn ridge_shutter_boundary() {
    // 1/3200 s: tip u 0.054 px, rotation 0.070° (0.200° before the free end's shape,
    // decision 0020, when 1/4000 s was held here for margin); 1/2400 s: tip w 0.98 px, the
    // most smeared frames flagged (decision 0019 moved the boundary from between 1/4000
    // and 1/3200 s)
    let bare = holds(Knob::Shutter, 3200.0, Method::Ridge);
    // the moderate scene's end is bare, smeared or not
    assert_eq!(bare.end_load, Some(EndLoad::Free));
    flagged(Knob::Shutter, 2400.0, Method::Ridge);
}

#[test]
fn ridge_bend_boundary() {
    // 120°: rotation 0.10°, the end's shear fitted (decision 0020); 150°: tip w 0.13 px,
    // rotation 0.27°
    let bent = holds(Knob::Bend, 120.0, Method::Ridge);
    // the bend ψ = θ(2s − s²) is a tip-loaded cantilever's: its end carries a shear, which
    // the recording shows, and without which the rotation was 0.19°
    assert_eq!(bent.end_load, Some(EndLoad::Sheared));
    assert!(
        bent.accuracy.tip_rotation_rms_deg < 0.15,
        "{:?}",
        bent.accuracy
    );
    flagged(Knob::Bend, 150.0, Method::Ridge);
}

#[test]
fn canny_noise_boundary() {
    // canny outlasts ridge in noise: 10 DN (SNR 4) still 0.18 px; 12 DN (SNR 3): lost track
    holds(Knob::Noise, 10.0, Method::Canny);
    flagged(Knob::Noise, 12.0, Method::Canny);
}

#[test]
fn canny_contrast_boundary() {
    holds(Knob::Contrast, 20.0, Method::Canny);
    flagged(Knob::Contrast, 15.0, Method::Canny);
}

#[test]
fn canny_optical_blur_boundary() {
    // σ 1.6 px: 0.23 px, too close to 0.25 px for a noise realisation that differs between
    // builds, so 1.2 px (0.15 px) is tested inside; σ 2 px: 0.26 px, unflagged; σ 2.5 px:
    // the edges merge, frames lost
    holds(Knob::OpticalBlur, 1.2, Method::Canny);
    flagged(Knob::OpticalBlur, 2.5, Method::Canny);
}

#[test]
fn canny_shutter_boundary() {
    holds(Knob::Shutter, 3200.0, Method::Canny);
    flagged(Knob::Shutter, 2400.0, Method::Canny);
}

#[test]
fn canny_bend_fails_from_150_degrees_and_says_so() {
    // below that canny misses its own 0.25 px on this scene too (0.25-0.52 px at 60-120°),
    // so there is no inside value to test
    flagged(Knob::Bend, 150.0, Method::Canny);
}
