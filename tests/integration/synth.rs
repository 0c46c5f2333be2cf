//! The renderer's truth is right: straight and circular-arc beams of known geometry, with
//! the line's position measured from the image itself (intensity-weighted centre across
//! the line) against the truth files, to 0.02 px. And determinism for a given seed.

use beamscope::footage::{self};
use beamscope::records::{read_frames_csv, read_shapes_csv};
use beamscope::synth::motion::Prescribed;
use beamscope::synth::{render, MotionSpec, OutputFormat, Scene};

fn clean_scene(name: &str, shape: Prescribed) -> Scene {
    let mut s = Scene {
        name: name.into(),
        frames: 2,
        format: OutputFormat::Mraw16,
        motion: MotionSpec::Prescribed {
            shape,
            base_amplitude_mm: 0.0,
            base_frequency_hz: 9.0,
        },
        ..Default::default()
    };
    s.camera.width = 512;
    s.camera.height = 512;
    s.camera.mm_per_px = 0.2;
    s.camera.roll_deg = 0.9;
    s.camera.root_px = Some([255.3, 470.6]);
    s.optics.full_well_e = 0.0;
    s.optics.read_noise_dn = 0.0;
    s.optics.vignette = 0.0;
    s.optics.gradient = 0.0;
    s.optics.flicker = 0.0;
    s.optics.hot_pixels = 0;
    s
}

/// Offsets (px) of the image's intensity-weighted line centre from the truth centreline,
/// measured across the line at interior stations.
fn centre_offsets(scene: &Scene, dir: &std::path::Path) -> Vec<f64> {
    let summary = render(scene, dir, |_, _| {}).unwrap();
    let mut src = footage::open(&summary.footage).unwrap();
    let frame = src.read_frame(0).unwrap();
    let shapes = read_shapes_csv(&summary.truth_shapes).unwrap();
    let truth = read_frames_csv(&summary.truth_frames).unwrap();
    assert_eq!(truth.len(), scene.frames);
    let (up, wdir) = (summary.beam_up_unit_px, summary.w_positive_unit_px);
    let root = summary.clamp_root_px;
    let scale = scene.beam.length_mm / scene.camera.mm_per_px;
    let st = &shapes[0].stations;
    let px = |k: usize| -> [f64; 2] {
        let s = k as f64 / 50.0;
        let (w, u) = (st[k][0], st[k][1]);
        let x = (s + u) * scale;
        [
            root[0] + x * up[0] + w * scale * wdir[0],
            root[1] + x * up[1] + w * scale * wdir[1],
        ]
    };
    let background = 200.0 * 16.0;
    let mut offsets = Vec::new();
    for k in 8..46 {
        let (p, a, b) = (px(k), px(k - 1), px(k + 1));
        let t = [b[0] - a[0], b[1] - a[1]];
        let tl = (t[0] * t[0] + t[1] * t[1]).sqrt();
        let (tx, ty) = (t[0] / tl, t[1] / tl);
        let (nx, ny) = (-ty, tx);
        let (mut sw, mut swd) = (0.0, 0.0);
        // a smooth window along the line (a hard cut would include pixels of a tilted line
        // asymmetrically), a wide one across it
        for y in (p[1] as i64 - 8)..=(p[1] as i64 + 8) {
            for x in (p[0] as i64 - 8)..=(p[0] as i64 + 8) {
                let (dx, dy) = (x as f64 - p[0], y as f64 - p[1]);
                let along = dx * tx + dy * ty;
                let across = dx * nx + dy * ny;
                if across.abs() > 5.0 {
                    continue;
                }
                let window = (-0.5 * (along / 1.2).powi(2)).exp();
                let wgt = window * (background - frame.get(y as usize, x as usize) as f64).max(0.0);
                sw += wgt;
                swd += wgt * across;
            }
        }
        offsets.push(swd / sw);
    }
    offsets
}

#[test]
fn straight_and_arc_truth_agree_with_the_image_to_two_hundredths_of_a_pixel() {
    let dir = tempfile::tempdir().unwrap();
    for shape in [
        Prescribed::Straight { angle_deg: 12.0 },
        Prescribed::Arc {
            tip_rotation_deg: 70.0,
        },
    ] {
        let name = match shape {
            Prescribed::Straight { .. } => "straight",
            _ => "arc",
        };
        let offsets = centre_offsets(&clean_scene(name, shape), dir.path());
        let worst = offsets.iter().fold(0.0f64, |a, b| a.max(b.abs()));
        assert!(
            worst < 0.02,
            "{name}: intensity centre off the truth by up to {worst:.4} px: {offsets:?}"
        );
    }
    // the truth itself: an arc's tip lies on the circle
    let t = read_frames_csv(&dir.path().join("arc.truth.frames.csv")).unwrap();
    let theta = 70f64.to_radians();
    let l = 81.5;
    assert!((t[0].tip_w_mm.unwrap() - l / theta * (1.0 - theta.cos())).abs() < 1e-5);
    assert!((t[0].tip_u_mm.unwrap() - (l / theta * theta.sin() - l)).abs() < 1e-5);
    assert!((t[0].tip_rot_deg.unwrap() - 70.0).abs() < 1e-9);
}

#[test]
fn rendering_is_deterministic_for_a_seed_and_changes_with_it() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = clean_scene(
        "a",
        Prescribed::Bend {
            max_tip_rotation_deg: 150.0,
            frequency_hz: 10.0,
        },
    );
    s.optics.read_noise_dn = 1.0;
    s.optics.full_well_e = 20000.0;
    s.frames = 3;
    s.format = OutputFormat::Mraw8;
    let a = render(&s, &dir.path().join("1"), |_, _| {}).unwrap();
    let b = render(&s, &dir.path().join("2"), |_, _| {}).unwrap();
    s.optics.seed = 99;
    let c = render(&s, &dir.path().join("3"), |_, _| {}).unwrap();
    let read = |p: &std::path::Path| std::fs::read(p).unwrap();
    assert_eq!(read(&a.footage), read(&b.footage));
    assert_ne!(read(&a.footage), read(&c.footage));
}

#[test]
fn bad_scenes_are_refused_with_the_field_named() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bad.toml");
    std::fs::write(&p, "name = \"x\"\n[camera]\nfps = -3.0\n").unwrap();
    let e = format!("{:#}", Scene::from_toml_file(&p).unwrap_err());
    assert!(e.contains("bad.toml") && e.contains("camera.fps"), "{e}");
    std::fs::write(&p, "name = \"x\"\n[camera]\nshuter_s = 0.001\n").unwrap();
    let e = format!("{:#}", Scene::from_toml_file(&p).unwrap_err());
    assert!(e.contains("shuter_s"), "{e}");
    // colour where the format is grey only, and a gain out of range
    std::fs::write(&p, "name = \"x\"\n[optics]\ncolour = [1.0, 0.8, 0.5]\n").unwrap();
    let e = format!("{:#}", Scene::from_toml_file(&p).unwrap_err());
    assert!(e.contains("optics.colour") && e.contains("MRAW"), "{e}");
    std::fs::write(
        &p,
        "name = \"x\"\nformat = \"png\"\n[optics]\ncolour = [1.0, -0.8, 0.5]\n",
    )
    .unwrap();
    let e = format!("{:#}", Scene::from_toml_file(&p).unwrap_err());
    assert!(e.contains("optics.colour") && e.contains("-0.8"), "{e}");
}

#[test]
fn every_fixture_scene_parses() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/scenes");
    let mut n = 0;
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().map(|x| x == "toml").unwrap_or(false) {
            Scene::from_toml_file(&p).unwrap();
            n += 1;
        }
    }
    assert!(n >= 6);
}
