//! The set-ups labs have, rendered with known truth: front-lit, hanging, horizontal from the
//! left, a thin clamp bar, a clamp out of view with the root given, a second parallel line
//! in view, colour footage, a tip mass or marker, a highlight sliding along a front-lit
//! strip, H.264 at a typical quality. Each is measured as a user would run
//! it (the scale and the length given, hints only where the scene needs them) and held to
//! the targets: centreline ≤ 0.1 px RMS (0.3 px compressed), tip rotation ≤ 0.3°
//! RMS, and no frame more than 1 px off reported `ok`.

use beamscope::extract::hints::{AxisHint, Hints};
use beamscope::extract::{extract, ExtractOptions, Extraction};
use beamscope::footage;
use beamscope::records::FrameStatus;
use beamscope::synth::scene::Polarity;
use beamscope::synth::{build_motion, evaluate::evaluate, render, Scene};
use std::path::{Path, PathBuf};

const MM_PER_PX: f64 = 0.2;
const SIZE: usize = 640;

/// The moderate scene (the 0.2 g orbit) at 640², 0.2 mm/px, 40 frames.
fn base_scene() -> Scene {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/scenes/moderate.toml");
    let mut s = Scene::from_toml_file(&path).unwrap();
    s.frames = 40;
    s.camera.width = SIZE;
    s.camera.height = SIZE;
    s.camera.mm_per_px = MM_PER_PX;
    s
}

struct Targets {
    centreline_px: f64,
    tip_rotation_deg: f64,
}

const UNCOMPRESSED: Targets = Targets {
    centreline_px: 0.1,
    tip_rotation_deg: 0.3,
};

/// Renders `scene`, extracts it as a user would and holds it to `t`; the extraction comes
/// back with the footage (kept while the folder lives) for a second look.
fn check(
    name: &str,
    scene: &Scene,
    hints: Hints,
    t: &Targets,
) -> (Extraction, tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let summary = render(scene, dir.path(), |_, _| {}).unwrap();
    let opts = as_a_user_would(scene, hints);
    let ex = extract(footage::open(&summary.footage).unwrap(), &opts, |_, _| {})
        .unwrap_or_else(|e| panic!("{name}: {e}"));
    let motion = build_motion(scene).unwrap();
    let acc = evaluate(scene, &motion, &ex.frames, &ex.shapes, false);
    let ok = acc.status.iter().filter(|s| **s == FrameStatus::Ok).count();
    eprintln!(
        "{name}: centreline {:.3} px, tip w {:.3} u {:.3} px, rotation {:.3}°, {ok}/{} ok, roll {:.3}°",
        acc.centreline_rms_px,
        acc.tip_w_rms_px,
        acc.tip_u_rms_px,
        acc.tip_rotation_rms_deg,
        acc.frames,
        ex.setup.clamp.roll_deg
    );
    assert_meets(name, &acc, t);
    assert!(ok * 10 >= acc.frames * 9, "{name}: {ok} frames ok");
    (ex, dir, summary.footage)
}

/// Every frame measured, the centreline and the tip rotation within `t`, and no frame
/// more than a pixel off reported `ok`.
fn assert_meets(name: &str, acc: &beamscope::synth::evaluate::Accuracy, t: &Targets) {
    assert_eq!(
        acc.frames_measured, acc.frames,
        "{name}: every frame measured"
    );
    assert!(
        acc.centreline_rms_px <= t.centreline_px,
        "{name}: centreline {} px RMS",
        acc.centreline_rms_px
    );
    assert!(
        acc.tip_rotation_rms_deg <= t.tip_rotation_deg,
        "{name}: tip rotation {}° RMS",
        acc.tip_rotation_rms_deg
    );
    assert_ok_frames_within_a_pixel(name, acc);
}

#[test]
fn a_front_lit_bright_beam_on_a_dark_background_is_measured_to_a_tenth_of_a_pixel() {
    let mut s = base_scene();
    s.optics.polarity = Polarity::Bright;
    s.optics.light_dn = 210.0;
    s.optics.dark_dn = 25.0;
    s.clamp.level_dn = 120.0;
    check("front-lit", &s, Hints::default(), &UNCOMPRESSED);
}

/// Front-lit with a specular highlight that slides along the strip as it bends: each part
/// brightened by gain·exp(−½((θ − θ₀)/w)²) of its tangent's angle θ. A broad one (3× at
/// 30°, w 10°) and a sharp one (5× at −40°, w 4°) over the outer half, while the tip turns
/// from −43° to +35° over the 40 frames. Measured: 0.065 px, 0.19°; 0.060 px, 0.14°.
/// Before, the sharp one lost every frame: setup's median strength was the highlight's,
/// and the search from the root did not see the faint part under 0.35 of it.
#[test]
fn a_highlight_sliding_along_a_front_lit_strip_is_measured_through() {
    use beamscope::synth::scene::Highlight;
    for (gain, angle_deg, width_deg) in [(2.0, 30.0, 10.0), (4.0, -40.0, 4.0)] {
        let mut s = base_scene();
        s.optics.polarity = Polarity::Bright;
        s.optics.light_dn = 210.0;
        s.optics.dark_dn = 25.0;
        s.clamp.level_dn = 120.0;
        s.optics.highlight = Some(Highlight {
            gain,
            angle_deg,
            width_deg,
        });
        let name = format!("highlight of gain {gain} at {angle_deg}°");
        let (ex, ..) = check(&name, &s, Hints::default(), &UNCOMPRESSED);
        assert_eq!(
            ex.free_end.block_frames, 0,
            "{name}: a highlight is no block"
        );
    }
}

/// Colour footage under a warm light (red 1.0, green 0.8, blue 0.55 of the grey image, each
/// channel with its own read noise): a colour PNG sequence (0.068 px, 0.055°: the channels'
/// noise and rounding cost a little against grey), and MJPEG, whose colour is subsampled
/// and compressed (60 frames: 0.048 px, 0.084°), both read as grey.
#[test]
fn colour_footage_is_read_as_grey_and_measured_as_grey_is() {
    let mut s = base_scene();
    s.optics.colour = Some([1.0, 0.8, 0.55]);
    s.format = beamscope::synth::OutputFormat::Png;
    check("colour png", &s, Hints::default(), &UNCOMPRESSED);
    // MJPEG's own loss sets the rotation here: over 40 frames (too few to judge the free
    // end's span, decision 0021) the same frames in grey MJPEG gave 0.34° (0.04 px), in
    // colour 0.41° (0.07 px). Over 60 the span is judged: 0.084°.
    s.frames = 60;
    s.format = beamscope::synth::OutputFormat::Avi;
    let (ex, ..) = check("colour mjpeg", &s, Hints::default(), &UNCOMPRESSED);
    assert_eq!(ex.totals.tail_span.map(|t| t.share), Some(0.3));
}

/// H.264 at libx264's defaults (the project's writer): the codec moves the 2-px line by
/// tenths of a pixel at its block boundaries, and its edges stand beyond the free end.
/// 480 frames (2.8 cycles), so that the rest axis comes from the beam: the clamp block's
/// compressed edges give it 0.15° off. Measured: centreline 0.18 px, rotation 0.24° (0.46°
/// with the free end fitted over 20 %: decision 0021).
#[test]
fn h264_at_a_typical_quality_is_measured_to_the_compressed_targets() {
    let mut s = base_scene();
    s.frames = 480;
    s.format = beamscope::synth::OutputFormat::Mp4;
    let compressed = Targets {
        centreline_px: 0.3,
        tip_rotation_deg: 0.3,
    };
    let (ex, ..) = check("h264", &s, Hints::default(), &compressed);
    let span = ex.totals.tail_span.expect("the span was judged");
    assert_eq!(span.share, 0.3, "{span:?}");
}

#[test]
fn a_hanging_beam_and_one_clamped_at_the_left_are_found_and_measured_without_hints() {
    let mut hanging = base_scene();
    hanging.camera.roll_deg = 180.3;
    hanging.camera.root_px = Some([319.5, 50.0]);
    check("hanging", &hanging, Hints::default(), &UNCOMPRESSED);
    let mut left = base_scene();
    // the rest axis towards image +x: the block's centroids run along columns
    left.camera.roll_deg = -90.4;
    left.camera.root_px = Some([50.0, 319.5]);
    check(
        "clamped at the left",
        &left,
        Hints::default(),
        &UNCOMPRESSED,
    );
}

#[test]
fn a_thin_clamp_bar_is_a_clamp() {
    let mut s = base_scene();
    s.clamp.width_mm = 30.0;
    s.clamp.height_mm = 2.4;
    check("thin bar", &s, Hints::default(), &UNCOMPRESSED);
}

/// No block in view: the root and the axis given, the base still (a fixed mount), the
/// free-end bend of `bend150.toml` to 60°.
#[test]
fn a_clamp_out_of_view_is_measured_from_the_root_and_axis_given() {
    let (s, hints) = clamp_out_of_view();
    let (ex, _, _) = check("clamp out of view", &s, hints, &UNCOMPRESSED);
    assert!(
        !ex.setup.clamp.uneven_backdrop(),
        "a plain backdrop is even"
    );
}

/// The same on a folded backdrop (30 % folds every 60 px). The 0.3 px strip, faint where
/// it crosses the folds' bright crests, broke into short pieces over its first 35 px, and
/// the folds' slope across it read it 10.7 px wide: setup stopped with "no line within 20
/// px of the root". Taken as on an even backdrop, its centre was 0.80 px RMS off and its
/// tip rotation 1.45°.
#[test]
fn a_clamp_out_of_view_on_a_folded_backdrop_is_measured_from_the_root_given() {
    let (mut s, hints) = clamp_out_of_view();
    s.optics.folds = 0.3;
    s.optics.fold_period_px = 60.0;
    let name = "clamp out of view, folded backdrop";
    let (ex, acc) = extract_and_evaluate(&s, hints);
    assert!(ex.setup.clamp.block.is_none(), "{name}: no block");
    assert!(
        ex.setup.clamp.uneven_backdrop(),
        "{name}: the backdrop at the root is seen uneven"
    );
    assert_meets(name, &acc, &UNCOMPRESSED);
    // 31 of 40: the others are flagged where the line is not found across a crest
    let ok = acc.status.iter().filter(|s| **s == FrameStatus::Ok).count();
    assert!(ok * 4 >= 3 * acc.frames, "{name}: {ok} frames ok");
}

/// The clamp-out-of-view scene (`clamp_out_of_view.toml`: the bend of `bend150.toml` to
/// 60°, the base still) and the hints a user gives it.
fn clamp_out_of_view() -> (Scene, Hints) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/scenes/clamp_out_of_view.toml");
    let s = Scene::from_toml_file(&path).unwrap();
    assert!(!s.clamp.visible && s.camera.root_px == Some([319.5, 600.0]));
    let hints = Hints {
        root_px: Some([319.5, 600.0]),
        axis: Some(AxisHint::Direction("up".parse().unwrap())),
        ..Default::default()
    };
    (s, hints)
}

/// A still line beside the beam, as long as the beam's image and with no block at its end
/// (a fork's other tine): clutter, not the beam. The 20 frames keep the beam on the other
/// side of its rest axis; where the beam reaches the line (frame 29 on), the frames are
/// flagged, not measured (KNOWN_LIMITS.md).
#[test]
fn a_second_parallel_line_in_view_is_not_taken_for_the_beam() {
    let mut s = base_scene();
    s.frames = 20;
    s.optics.parallel_line_mm = Some(14.0);
    check("parallel line", &s, Hints::default(), &UNCOMPRESSED);
}

/// A block carried at the free end, as dark as the beam: a magnet or tip mass 3 mm across
/// and 2 mm along (15 × 10 px), and a marker 1 mm square (5 × 5 px). The free length ends
/// at the block's near face; the centreline stops there and the tip is taken at L, and
/// the scale inferred from the length holds. Measured: 0.026 px, 0.135° and 0.150°, 39/40
/// ok; scale +0.006 % both (the same scene without a block: 0.026 px, 0.166°, −0.007 %).
/// Before, setup took the mass for the clamp (it was the more contrasted block) and the
/// marker lengthened every line by its own length.
#[test]
fn a_tip_mass_or_marker_ends_the_free_length_at_its_near_face() {
    use beamscope::synth::scene::TipMass;
    for (name, length_mm, width_mm) in [("tip mass", 2.0, 3.0), ("tip marker", 1.0, 1.0)] {
        let mut s = base_scene();
        s.beam.tip_mass = Some(TipMass {
            length_mm,
            width_mm,
        });
        let (ex, _dir, footage) = check(name, &s, Hints::default(), &UNCOMPRESSED);
        assert!(ex.free_end.block_frames > 0, "{name}: {:?}", ex.free_end);
        let opts = ExtractOptions {
            length_mm: s.beam.length_mm,
            ..Default::default()
        };
        let inferred = extract(footage::open(&footage).unwrap(), &opts, |_, _| {}).unwrap();
        let err = inferred.scale.mm_per_px / MM_PER_PX - 1.0;
        eprintln!("{name}: scale {err:+.2e}; {}", ex.free_end.note);
        assert!(err.abs() < 3e-4, "{name}: scale from the length {err:+e}");
    }
}

/// `beamscope setup` on a rendered scene: the findings name the root and the roll the scene
/// was drawn with, the image is the frame with its legend beneath, and a hint outside the
/// image is refused by name with a non-zero exit.
/// `beamscope setup --json ARGS -o PNG FOOTAGE`, which must succeed, as JSON.
fn setup_json(args: &[&str], png: &Path, footage: &Path) -> serde_json::Value {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_beamscope"))
        .args(["setup", "--json"])
        .args(args)
        .arg("-o")
        .arg(png)
        .arg(footage)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn setup_reports_the_scenes_root_and_roll_and_draws_them() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = base_scene();
    s.frames = 8;
    let footage = render(&s, dir.path(), |_, _| {}).unwrap().footage;
    let png = dir.path().join("setup.png");
    let p = setup_json(&["--mm-per-px", "0.2"], &png, &footage);
    let clamp = &p["setup"]["clamp"];
    let root = [
        clamp["root"][0].as_f64().unwrap(),
        clamp["root"][1].as_f64().unwrap(),
    ];
    let truth = [0.5 * (SIZE as f64 - 1.0), 0.92 * SIZE as f64];
    // the root sits on the face the block is drawn with, blurred: within a pixel
    assert!(
        (root[0] - truth[0]).abs() < 1.0 && (root[1] - truth[1]).abs() < 1.0,
        "root {root:?} against {truth:?}"
    );
    let roll = clamp["roll_deg"].as_f64().unwrap();
    assert!((roll - s.camera.roll_deg).abs() < 0.05, "roll {roll}°");
    let parts: Vec<&str> = p["findings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["part"].as_str().unwrap())
        .collect();
    assert_eq!(
        parts,
        [
            "polarity",
            "clamp",
            "root",
            "rest axis",
            "line",
            "tip",
            "scale",
            "defects"
        ]
    );
    // the scene's hot pixels, none of them on the frame's edge
    let stuck = p["setup"]["defective_pixels"].as_array().unwrap().len();
    assert_eq!(
        stuck, s.optics.hot_pixels,
        "{}",
        p["setup"]["defective_pixels"]
    );
    let img = image::open(&png).unwrap();
    assert_eq!(img.width() as usize, SIZE);
    assert!(img.height() as usize > SIZE, "the legend under the frame");
    let bad = std::process::Command::new(env!("CARGO_BIN_EXE_beamscope"))
        .args(["setup", "--root", "900,10", "-o"])
        .arg(dir.path().join("bad.png"))
        .arg(&footage)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(!bad.status.success());
    assert!(err.contains("root") && err.contains("outside"), "{err}");
    assert!(!dir.path().join("bad.png").exists());
}

/// Regression: ridge at σ 0.8 px on the moderate scene at its own 1024², 0.14 mm/px (a line
/// 2.4 px wide, the `bench/extract.json` setting `ridge --sigma-px 0.8`). The block's face
/// lay within 6 px of the line's clamp end, its points pulled the end's direction across
/// the beam, the walk from that end stopped after one point, and the free end was taken
/// for the root: "no clamp found".
#[test]
fn the_clamp_end_is_found_where_the_blocks_face_skews_its_direction() {
    let dir = tempfile::tempdir().unwrap();
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/scenes/moderate.toml");
    let mut s = Scene::from_toml_file(&path).unwrap();
    s.frames = 6;
    let footage = render(&s, dir.path(), |_, _| {}).unwrap().footage;
    let args = [
        "--method",
        "ridge",
        "--sigma-px",
        "0.8",
        "--mm-per-px",
        "0.14",
    ];
    let p = setup_json(&args, &dir.path().join("setup.png"), &footage);
    let root = &p["setup"]["clamp"]["root"];
    let size = s.camera.width as f64;
    let truth = [0.5 * (size - 1.0), 0.92 * size];
    let (x, y) = (root[0].as_f64().unwrap(), root[1].as_f64().unwrap());
    assert!(
        (x - truth[0]).abs() < 1.0 && (y - truth[1]).abs() < 1.0,
        "root ({x}, {y}) against {truth:?}"
    );
}

/// A stuck pixel on the tip's path: the beam passes over it at the same phase of every
/// cycle, so its error does not average out (one under the tip's turning point put the tip
/// 1.4 px off there, in frames marked `ok`, and a run's w_d 2.6 % high). A hot pixel at
/// one turning point and a dead one at the other are found and read as their neighbours:
/// the frames beside them are measured within 0.25 px.
#[test]
fn stuck_pixels_on_the_tips_path_are_found_and_read_as_their_neighbours() {
    let mut s = base_scene();
    s.optics.hot_pixels = 0;
    s.frames = 176; // a whole cycle: both turning points
    let dir = tempfile::tempdir().unwrap();
    let clean = render(&s, dir.path(), |_, _| {}).unwrap();
    let truth = beamscope::records::read_frames_csv(&clean.truth_frames).unwrap();
    let tip_px = |r: &beamscope::records::FrameRecord| {
        let along = (s.beam.length_mm + r.tip_u_mm.unwrap()) / MM_PER_PX;
        let across = (r.tip_w_mm.unwrap() + r.base_mm.unwrap()) / MM_PER_PX;
        let (o, up, w) = (
            clean.clamp_root_px,
            clean.beam_up_unit_px,
            clean.w_positive_unit_px,
        );
        [
            o[0] + along * up[0] + across * w[0],
            o[1] + along * up[1] + across * w[1],
        ]
    };
    // the tip's two turning points, a pixel inside the free end
    let w = |r: &&beamscope::records::FrameRecord| r.tip_w_mm.unwrap();
    let turning = [
        truth.iter().max_by(|a, b| w(a).total_cmp(&w(b))).unwrap(),
        truth.iter().min_by(|a, b| w(a).total_cmp(&w(b))).unwrap(),
    ];
    let stuck: Vec<(usize, [usize; 2])> = turning
        .iter()
        .map(|r| {
            let [x, y] = tip_px(r);
            // two pixels inside the free end, along the tip's tangent (uncorrected, there
            // the frames beside it were 0.4 px off and the tip rotation 0.32° RMS)
            let (sin, cos) = r.tip_rot_deg.unwrap().to_radians().sin_cos();
            let (up, w) = (clean.beam_up_unit_px, clean.w_positive_unit_px);
            let t = [cos * up[0] + sin * w[0], cos * up[1] + sin * w[1]];
            let p = [
                (x - 2.0 * t[0]).round() as usize,
                (y - 2.0 * t[1]).round() as usize,
            ];
            (r.frame, p)
        })
        .collect();
    // the pixels lie on the beam in those frames: darker than the background by half the
    // line's depth
    let mut src = footage::open(&clean.footage).unwrap();
    for &(i, [x, y]) in &stuck {
        let f = src.read_frame(i).unwrap();
        let v = beamscope::extract::image::Image::from_frame(&f).at(x as i64, y as i64) * 255.0;
        assert!(
            (v as f64) < s.optics.light_dn - 0.5 * clean.line_contrast_dn,
            "({x}, {y}) in frame {i} is not on the beam: {v} DN"
        );
    }
    s.optics.hot_pixels_at = vec![stuck[0].1];
    s.optics.dead_pixels_at = vec![stuck[1].1];
    let (ex, _dir, _) = check("stuck pixels", &s, Hints::default(), &UNCOMPRESSED);
    // where the tip lies on them, the frames are measured as the clean footage's are
    let motion = build_motion(&s).unwrap();
    let acc = evaluate(&s, &motion, &ex.frames, &ex.shapes, false);
    for &(i, p) in &stuck {
        let near: Vec<f64> = (i.saturating_sub(3)..(i + 4).min(s.frames))
            .map(|j| acc.frame_max_px[j])
            .collect();
        eprintln!(
            "frames {}..: worst {near:.3?} px (stuck pixel at {p:?})",
            i.saturating_sub(3)
        );
        assert!(near.iter().all(|&e| e < 0.25), "{near:?} around frame {i}");
    }
    let found: Vec<[usize; 2]> = ex
        .setup
        .defective_pixels
        .iter()
        .map(|p| [p[0] as usize, p[1] as usize])
        .collect();
    assert_eq!(found, vec![stuck[0].1, stuck[1].1], "{found:?}");
}

/// A cantilever leaves a rigid clamp along its rest axis, whatever its load: the beam's
/// tangent at the root checks the axis the shapes are measured in. The moderate scene's
/// axis, from its block, departs by 0.03° (statistical σ 0.05°, 0.15° with the systematic
/// part); given 1° off (`--axis`, as a user who misread the camera's roll would), the
/// departure reads that 1° to 0.05°, and every frame
/// is flagged (`rest_axis`) instead of 4 px off and `ok`.
#[test]
fn an_axis_the_beam_does_not_leave_its_clamp_along_flags_every_frame() {
    let s = base_scene();
    let (ex, _dir, footage) = check("root departure", &s, Hints::default(), &UNCOMPRESSED);
    let d = ex.axis.root_departure_deg.expect("a block, so a departure");
    assert!(d.abs() < 0.15, "the block's axis departs {d}°");
    assert!(!ex.axis.axis_doubtful(), "{:?}", ex.axis);
    let root = ex.setup.clamp.root;
    let wrong = (s.camera.roll_deg + 1.0).to_radians();
    let toward = [root[0] - 300.0 * wrong.sin(), root[1] - 300.0 * wrong.cos()];
    let opts = ExtractOptions {
        fps: Some(s.camera.fps),
        mm_per_px: Some(s.camera.mm_per_px),
        length_mm: s.beam.length_mm,
        hints: Hints {
            root_px: Some(root),
            axis: Some(AxisHint::Toward(toward)),
            ..Default::default()
        },
        ..Default::default()
    };
    let off = extract(footage::open(&footage).unwrap(), &opts, |_, _| {}).unwrap();
    let d = off.axis.root_departure_deg.unwrap();
    assert!((d - 1.0).abs() < 0.1, "an axis 1° off departs {d}°");
    assert!(off.axis.axis_doubtful() && off.axis.note.contains("rest_axis"));
    // a frame another factor already flagged keeps that flag (the first of equals)
    let flagged_before = ex.frames.iter().filter(|f| f.flag.is_some()).count();
    let rest_axis = off
        .frames
        .iter()
        .filter(|f| f.flag == Some(beamscope::records::QualityFactor::RestAxis))
        .count();
    assert!(off
        .frames
        .iter()
        .all(|f| f.status == FrameStatus::LowQuality));
    assert!(
        rest_axis + flagged_before >= off.frames.len(),
        "{rest_axis} flagged rest_axis"
    );
}

/// A backdrop folded behind the clamp (30 % pleats every 60 px, slanted 20°) with the
/// moderate scene's dark strip and block in front. The backdrop beside the root spreads by
/// σ 0.2, far beyond its pixel noise: before, that spread set the block's contrast floor
/// (8σ = 1.6, over the black block's 0.63) and setup stopped at "no clamp found"; with a
/// block found, its row centroids against one line across the block put its roll 2.4° off.
/// Now the floor is from the pixel noise, the block's rows are centred between its edges
/// against the backdrop just outside each, and the strip's centre is taken against the
/// backdrop's slope across it. Measured: roll 0.730° (truth 0.70°), centreline 0.14 px RMS,
/// tip rotation 0.30°, 26 of 40 frames ok, the worst of them 0.43 px off.
#[test]
fn a_folded_backdrop_behind_a_dark_strip_is_measured_through() {
    let mut s = base_scene();
    s.optics.folds = 0.3;
    s.optics.fold_period_px = 60.0;
    let name = "folded backdrop, dark strip";
    let (ex, acc) = extract_and_evaluate(&s, Hints::default());
    let block = ex
        .setup
        .clamp
        .block
        .as_ref()
        .expect("the clamp block is found");
    assert!(block.uneven_backdrop, "{name}: the backdrop is seen uneven");
    let roll_error = ex.setup.clamp.roll_deg - s.camera.roll_deg;
    assert!(
        roll_error.abs() <= 0.1,
        "{name}: roll {roll_error:+.3}° off"
    );
    assert!(
        acc.centreline_rms_px <= 0.2,
        "{name}: centreline {} px",
        acc.centreline_rms_px
    );
    assert!(
        acc.tip_rotation_rms_deg <= 0.35,
        "{name}: rotation {}°",
        acc.tip_rotation_rms_deg
    );
    assert_ok_frames_within_a_pixel(name, &acc);
    let ok = acc.status.iter().filter(|s| **s == FrameStatus::Ok).count();
    assert!(
        ok * 2 >= acc.frames,
        "{name}: {ok} of {} frames ok",
        acc.frames
    );
}

/// The same folds on a dark backdrop behind a bright strip, where the block (0.17) stands
/// only 0.09 above the backdrop: its edges against the folds leave its roll 0.04° off but
/// with a σ of 0.20° a frame, which does not shrink with more frames (the backdrop under
/// the edges moves with the block), so the block's axis cannot place the tip within a pixel
/// (1.4 px at 1σ): every frame is flagged `rest_axis`. With the axis given, the strip is
/// measured to 0.05 px and 0.05°, 39 of 40 frames ok.
#[test]
fn a_folded_dark_backdrop_flags_the_blocks_axis_and_a_given_axis_measures() {
    let mut s = base_scene();
    s.optics.folds = 0.3;
    s.optics.fold_period_px = 60.0;
    s.optics.polarity = Polarity::Bright;
    let (ex, acc) = extract_and_evaluate(&s, Hints::default());
    let l_px = s.beam.length_mm / MM_PER_PX;
    assert!(
        ex.axis.tip_sigma_px(l_px) > 0.75,
        "the block's axis σ {:?}° is too small to be honest",
        ex.axis.sigma_deg
    );
    assert!(ex.frames.iter().all(|f| f.status != FrameStatus::Ok));
    assert!(ex
        .frames
        .iter()
        .any(|f| f.flag == Some(beamscope::records::QualityFactor::RestAxis)));
    assert!(acc.frames_measured == acc.frames);
    let axis = format!("{}", 90.0 + s.camera.roll_deg);
    let hints = Hints {
        axis: Some(AxisHint::Direction(axis.parse().unwrap())),
        ..Default::default()
    };
    check("folded dark backdrop, axis given", &s, hints, &UNCOMPRESSED);
}

/// Frames whose free end is spoiled, as a compressed frame's is by a wrong motion vector:
/// in frames 5 and 20 of the moderate scene the 70 × 65 px around the tip is moved 3 px
/// sideways, which puts the tip 4.2 px off in frame 20. Every other measure passes them;
/// the tip's second difference over their neighbours does not. Each loses `ok` with the
/// two frames either side of it (they share its triples), and no other frame does: frame 5
/// too, although a limit needs 20 frames' scatter, since the first frames wait for it.
#[test]
fn a_frame_whose_free_end_jumps_off_its_neighbours_path_is_not_ok() {
    let s = base_scene();
    let dir = tempfile::tempdir().unwrap();
    let summary = render(&s, dir.path(), |_, _| {}).unwrap();
    let mraw = summary.footage.with_extension("mraw");
    let mut bytes = std::fs::read(&mraw).unwrap();
    let (w, h) = (SIZE, SIZE);
    assert_eq!(
        bytes.len(),
        w * h * s.frames,
        "8-bit frames, one after another"
    );
    // each frame's tip region (x, y ranges)
    for (glitched, xs, ys) in [(5, 115..185, 195..260), (20, 265..335, 150..215)] {
        let frame = glitched * w * h;
        let original = bytes[frame..frame + w * h].to_vec();
        for y in ys {
            for x in xs.clone() {
                bytes[frame + y * w + x + 3] = original[y * w + x];
            }
        }
    }
    std::fs::write(&mraw, &bytes).unwrap();
    let opts = as_a_user_would(&s, Hints::default());
    let ex = extract(footage::open(&summary.footage).unwrap(), &opts, |_, _| {}).unwrap();
    let motion = build_motion(&s).unwrap();
    let acc = evaluate(&s, &motion, &ex.frames, &ex.shapes, false);
    for glitched in [5, 20] {
        assert!(
            acc.frame_max_px[glitched] > 1.0,
            "the glitch moves frame {glitched}'s tip: {}",
            acc.frame_max_px[glitched]
        );
    }
    let jumped: Vec<usize> = ex
        .frames
        .iter()
        .filter(|f| f.flag == Some(beamscope::records::QualityFactor::TipJump))
        .map(|f| f.frame)
        .collect();
    assert!(
        jumped.contains(&5) && jumped.contains(&20),
        "flagged tip_jump: {jumped:?}"
    );
    assert!(
        jumped
            .iter()
            .all(|f| (3..=7).contains(f) || (18..=22).contains(f)),
        "{jumped:?}"
    );
    assert_ok_frames_within_a_pixel("glitched tip", &acc);
}

/// The options a user gives for `scene`: its scale and length, and its recording rate
/// (video containers carry none a user could trust), with `hints`.
fn as_a_user_would(scene: &Scene, hints: Hints) -> ExtractOptions {
    ExtractOptions {
        fps: Some(scene.camera.fps),
        mm_per_px: Some(scene.camera.mm_per_px),
        length_mm: scene.beam.length_mm,
        hints,
        ..Default::default()
    }
}

/// Extracts `scene` as a user would and evaluates it.
fn extract_and_evaluate(
    scene: &Scene,
    hints: Hints,
) -> (Extraction, beamscope::synth::evaluate::Accuracy) {
    let dir = tempfile::tempdir().unwrap();
    let summary = render(scene, dir.path(), |_, _| {}).unwrap();
    let opts = as_a_user_would(scene, hints);
    let ex = extract(footage::open(&summary.footage).unwrap(), &opts, |_, _| {}).unwrap();
    let motion = build_motion(scene).unwrap();
    let acc = evaluate(scene, &motion, &ex.frames, &ex.shapes, false);
    (ex, acc)
}

fn assert_ok_frames_within_a_pixel(name: &str, acc: &beamscope::synth::evaluate::Accuracy) {
    for (worst, status) in acc.frame_max_px.iter().zip(&acc.status) {
        assert!(
            *status != FrameStatus::Ok || *worst <= 1.0,
            "{name}: a frame {worst:.2} px off is reported ok"
        );
    }
}
