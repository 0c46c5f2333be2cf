//! The free end's shape: a strip's cut end (flat) against a line drawn with a round cap
//! (a half-disc as wide as the line), rendered by `beamscope synth` and by an independent
//! program. The two read apart by most of the line's half-width and their profiles are
//! otherwise alike, so the shape is a hint; given it, the scale inferred from the beam's
//! length comes back to a few hundredths of a percent either way.

use beamscope::extract::free_end::EndShape;
use beamscope::extract::hints::Hints;
use beamscope::extract::{extract, ExtractOptions, Extraction};
use beamscope::footage;
use beamscope::synth::{render, Scene};
use std::path::Path;

/// A bent strip 0.5 mm thick at 0.25 mm/px (2 px), blur σ 0.7 px: wide enough for its
/// end's shape to matter.
fn bend_scene(round_end: bool) -> Scene {
    let text = format!(
        r#"
name = "bend"
frames = 32
format = "mraw8"
[camera]
width = 560
height = 560
mm_per_px = 0.25
fps = 64.0
roll_deg = 0.6
root_px = [279.5, 470.0]
[beam]
length_mm = 81.5
thickness_mm = 0.5
[optics]
blur_sigma_px = 0.7
seed = 5
round_end = {round_end}
[motion]
kind = "prescribed"
shape = "bend"
max_tip_rotation_deg = 60.0
frequency_hz = 2.0
base_amplitude_mm = 2.0
base_frequency_hz = 2.0
"#
    );
    toml::from_str(&text).unwrap()
}

fn inferred(footage: &Path, fps: Option<f64>, shape: EndShape) -> Extraction {
    let opts = ExtractOptions {
        fps,
        length_mm: 81.5,
        hints: Hints {
            free_end: Some(shape),
            ..Hints::default()
        },
        ..Default::default()
    };
    extract(footage::open(footage).unwrap(), &opts, |_, _| {}).unwrap()
}

fn scale_error(ex: &Extraction, truth_mm_per_px: f64) -> f64 {
    ex.scale.mm_per_px / truth_mm_per_px - 1.0
}

#[test]
fn the_scale_from_the_length_holds_for_flat_and_round_ends_when_the_shape_is_given() {
    // measured: flat scene −0.017 % flat, +0.22 % taken as round; round scene −0.25 %
    // taken as flat, −0.035 % as round
    for round in [false, true] {
        let scene = bend_scene(round);
        let dir = tempfile::tempdir().unwrap();
        let footage = render(&scene, dir.path(), |_, _| {}).unwrap().footage;
        let right = if round {
            EndShape::Round
        } else {
            EndShape::Flat
        };
        let wrong = if round {
            EndShape::Flat
        } else {
            EndShape::Round
        };
        let ex = inferred(&footage, None, right);
        let (good, bad) = (
            scale_error(&ex, 0.25),
            scale_error(&inferred(&footage, None, wrong), 0.25),
        );
        eprintln!(
            "round {round}: {good:+.2e} with the shape, {bad:+.2e} without; {:?}",
            ex.free_end
        );
        assert!(good.abs() < 6e-4, "round {round}: scale {good:+e}");
        assert!(
            bad.abs() > 1.5e-3,
            "round {round}: the wrong shape gave {bad:+e}"
        );
        // the end's blur is the optics' 0.7 px widened by the pixels and the sampling
        let blur = ex.free_end.blur_px.unwrap();
        assert!((0.7..1.1).contains(&blur), "blur {blur}");
        assert_eq!(ex.free_end.correction_px > 0.0, round);
    }
}

#[test]
fn the_independent_renders_round_end_is_corrected_when_given() {
    // its beam is stroked 2 px wide with round caps: the detected end lies 0.7–1.0 px past
    // the truth's (measured: scale −0.29 % taken as flat, +0.032 % as round)
    let png = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/independent-render/png");
    let flat = scale_error(&inferred(&png, Some(200.0), EndShape::Flat), 0.28);
    let round = inferred(&png, Some(200.0), EndShape::Round);
    let err = scale_error(&round, 0.28);
    assert!(flat < -2e-3, "flat {flat:+e}");
    assert!(err.abs() < 6e-4, "round {err:+e}: {:?}", round.free_end);
    assert!(round.free_end.note.contains("taken off"));
}

/// `beamscope setup`'s scale from one frame's length takes the same correction: a round
/// cap read as flat puts it a quarter percent small, given as round a few hundredths.
#[test]
fn the_setup_previews_scale_takes_the_round_ends_correction() {
    let scene = bend_scene(true);
    let dir = tempfile::tempdir().unwrap();
    let footage = render(&scene, dir.path(), |_, _| {}).unwrap().footage;
    let scale_as = |shape: EndShape| {
        let opts = ExtractOptions {
            length_mm: 81.5,
            hints: Hints {
                free_end: Some(shape),
                ..Hints::default()
            },
            ..Default::default()
        };
        let mut src = footage::open(&footage).unwrap();
        let (p, _) = beamscope::extract::preview::preview(&mut *src, &opts).unwrap();
        let tip = p
            .findings
            .iter()
            .find(|f| f.part == "tip")
            .unwrap()
            .why
            .clone();
        (p.mm_per_px.unwrap() / 0.25 - 1.0, tip)
    };
    let (flat, _) = scale_as(EndShape::Flat);
    let (round, why) = scale_as(EndShape::Round);
    eprintln!("setup frame's scale: {flat:+.2e} as flat, {round:+.2e} as round ({why})");
    assert!(flat < -1.5e-3, "flat {flat:+e}");
    assert!(round.abs() < 1e-3, "round {round:+e}");
    assert!(why.contains("taken off"), "{why}");
}
