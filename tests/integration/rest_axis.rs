//! The rest axis from the beam itself: a camera rolled a few degrees and a strip clamped
//! 0.5° askew and off-centre in its block, rendered with known truth. The block's edges then
//! give the wrong axis; the beam's steady motion (symmetric about its rest axis over whole
//! cycles) or its rest frames give the right one. Each is measured with the scale given and
//! compared with the same footage measured with the true axis as a hint, the reference.

use beamscope::extract::axis::AxisSource;
use beamscope::extract::hints::{AxisHint, Direction, Hints};
use beamscope::extract::{extract, ExtractOptions, Extraction};
use beamscope::footage;
use beamscope::synth::motion::Prescribed;
use beamscope::synth::scene::MotionSpec;
use beamscope::synth::{build_motion, evaluate::evaluate, evaluate::Accuracy, render, Scene};
use std::path::{Path, PathBuf};

const MM_PER_PX: f64 = 0.25;
const SIZE: usize = 560;

/// The moderate scene (the 0.2 g orbit) at 560², 0.25 mm/px (the beam 326 px long), 400
/// frames/s for 2.2 cycles, rolled 2.5°, its block 0.5° askew and 0.3 px off-centre.
fn askew_scene() -> Scene {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/scenes/moderate.toml");
    let mut s = Scene::from_toml_file(&path).unwrap();
    s.camera.width = SIZE;
    s.camera.height = SIZE;
    s.camera.mm_per_px = MM_PER_PX;
    s.camera.fps = 400.0;
    s.camera.roll_deg = 2.5;
    s.frames = 96;
    s.optics.blur_sigma_px = 1.0;
    s.clamp.askew_deg = 0.5;
    s.clamp.offset_mm = 0.3 * MM_PER_PX;
    s
}

/// The scene rendered into a temporary folder (kept as long as the first value lives).
fn rendered(scene: &Scene) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let footage = render(scene, dir.path(), |_, _| {}).unwrap().footage;
    (dir, footage)
}

fn measure(scene: &Scene, footage: &Path, hints: Hints) -> (Extraction, Accuracy) {
    let opts = ExtractOptions {
        mm_per_px: Some(scene.camera.mm_per_px),
        length_mm: scene.beam.length_mm,
        hints,
        ..Default::default()
    };
    let ex = extract(footage::open(footage).unwrap(), &opts, |_, _| {}).unwrap();
    let motion = build_motion(scene).unwrap();
    let acc = evaluate(scene, &motion, &ex.frames, &ex.shapes, false);
    eprintln!(
        "{}: roll {:.4}° ({:?}, σ {:?}°, block {:?}°), tip w {:.3} u {:.3} px, rotation {:.3}°; {}",
        scene.name,
        ex.setup.clamp.roll_deg,
        ex.axis.source,
        ex.axis.sigma_deg,
        ex.axis.block_roll_deg,
        acc.tip_w_rms_px,
        acc.tip_u_rms_px,
        acc.tip_rotation_rms_deg,
        ex.axis.note
    );
    (ex, acc)
}

/// The true rest axis as a hint: the scene's roll.
fn true_axis(scene: &Scene) -> Hints {
    Hints {
        axis: Some(AxisHint::Direction(Direction {
            degrees: 90.0 + scene.camera.roll_deg,
        })),
        ..Default::default()
    }
}

#[test]
fn an_askew_clamp_is_noticed_and_the_beams_steady_motion_gives_the_axis() {
    let scene = askew_scene();
    let (_dir, footage) = rendered(&scene);
    let (ex, acc) = measure(&scene, &footage, Hints::default());
    let (_, reference) = measure(&scene, &footage, true_axis(&scene));
    let a = &ex.axis;
    assert_eq!(a.source, AxisSource::SteadyMotion, "{a:?}");
    assert!(a.askew, "{a:?}");
    let block_error = a.block_roll_deg.unwrap() - scene.camera.roll_deg;
    assert!(
        (block_error.abs() - 0.5).abs() < 0.1,
        "the block's axis is the askew block's: {block_error}°"
    );
    let roll_error = ex.setup.clamp.roll_deg - scene.camera.roll_deg;
    let sigma = a.sigma_deg.unwrap();
    assert!(
        roll_error.abs() < 0.005,
        "roll error {roll_error}°, σ {sigma}°"
    );
    assert!(sigma > 0.0 && sigma < 0.005, "σ {sigma}°");
    assert!(
        a.cycles.unwrap() > 2.0 && a.asymmetry.unwrap() < 0.02,
        "{a:?}"
    );
    // within a hundredth of a pixel of the true axis given (at this scale the reference
    // itself is 0.05 px: the full-size figures are in scripts/bench/axis.sh)
    assert!(acc.tip_w_rms_px < reference.tip_w_rms_px + 0.01, "{acc:?}");
    assert!(acc.tip_u_rms_px < reference.tip_u_rms_px + 0.01, "{acc:?}");
    // The rotation's RMS at this scale (16 px of line) is noise and one frame: frame 12 of
    // the run with the beam's axis is tracked with its last points bent (quality 0.61, still
    // `ok`), 1.4° off before decision 0019 and 1.7° after, and that frame alone is 0.17° of
    // its RMS; the rest of its frames match the reference's 0.30°.
    assert!(
        acc.tip_rotation_rms_deg < reference.tip_rotation_rms_deg + 0.06,
        "{acc:?}"
    );
    // the scale inferred from the length, from the frames where the tip moved least
    let opts = ExtractOptions {
        length_mm: scene.beam.length_mm,
        ..Default::default()
    };
    let inferred = extract(footage::open(&footage).unwrap(), &opts, |_, _| {}).unwrap();
    let scale_error = inferred.scale.mm_per_px / MM_PER_PX - 1.0;
    eprintln!("scale {scale_error:+.2e}: {}", inferred.scale.source);
    assert!(scale_error.abs() < 3e-4, "scale {scale_error:+e}");
    // the same footage said to lie horizontal (gravity to the image's left): gravity would
    // bend such a beam, so its mean shape is not its axis, and the block's is kept
    let hints = Hints {
        gravity: Some(Direction { degrees: 180.0 }),
        ..Default::default()
    };
    let (ex, _) = measure(&scene, &footage, hints);
    assert_eq!(ex.axis.source, AxisSource::Block, "{:?}", ex.axis);
    assert!(ex.axis.note.contains("horizontal"), "{}", ex.axis.note);
}

#[test]
fn a_still_beams_rest_frames_give_its_axis() {
    let mut scene = askew_scene();
    scene.name = "still".into();
    scene.camera.roll_deg = -1.5;
    scene.frames = 24;
    scene.motion = MotionSpec::Prescribed {
        shape: Prescribed::Straight { angle_deg: 0.0 },
        base_amplitude_mm: 0.0,
        base_frequency_hz: 9.0,
    };
    let hints = Hints {
        rest_frames: Some([0, 24]),
        ..Default::default()
    };
    let (_dir, footage) = rendered(&scene);
    let (ex, acc) = measure(&scene, &footage, hints);
    let (_, reference) = measure(&scene, &footage, true_axis(&scene));
    assert_eq!(ex.axis.source, AxisSource::RestFrames, "{:?}", ex.axis);
    assert!(ex.axis.askew, "{:?}", ex.axis);
    let roll_error = ex.setup.clamp.roll_deg - scene.camera.roll_deg;
    assert!(roll_error.abs() < 0.005, "roll error {roll_error}°");
    assert!(acc.tip_w_rms_px < reference.tip_w_rms_px + 0.01, "{acc:?}");
    // without the hint, a still beam has no cycles: the block's axis, said so
    let (ex, _) = measure(&scene, &footage, Hints::default());
    assert_eq!(ex.axis.source, AxisSource::Block, "{:?}", ex.axis);
    assert!(ex.axis.note.contains("cycles"), "{}", ex.axis.note);
}
