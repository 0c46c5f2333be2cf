//! Regressions of the hardening issue: each test is one bad input or fault that once went
//! wrong, kept as it was found, with what must happen now (a clear error naming the file, or
//! the right result; never a panic, a lossy file name or a silently wrong number).

use beamscope::experiment::batch::{process, BatchSettings};
use beamscope::experiment::manifest::Manifest;
use beamscope::extract::ExtractOptions;
use beamscope::report::{build_report, ReportOptions};
use beamscope::synth::experiment::{render_experiment, ExperimentSpec};
use std::path::{Path, PathBuf};

use crate::report_checks;

/// A name holding every character HTML gives a meaning to, a tab, and text that would
/// become an attribute and an element if it were pasted into the page unescaped.
const HOSTILE: &str = "lv\" onfocus=\"x' <i>&amp;\tq";

/// A small rendered experiment (3 runs, 256×192) whose level, and so its folders and run
/// names, is [`HOSTILE`], in a folder whose name is hostile too.
fn hostile_experiment(dir: &Path) -> PathBuf {
    let spec = format!(
        r#"eta_d = 0.0037
modes = 2
cycles = 3.5
[scene]
format = "mraw8"
[scene.camera]
width = 256
height = 192
fps = 300.0
mm_per_px = 0.45
shutter_s = 0.000125
[scene.optics]
blur_sigma_px = 0.7
motion_samples = 2
seed = 5
[[levels]]
name = {}
base_rms_g = 0.2
runs = [ {{ f_hz = 8.5 }}, {{ f_hz = 9.0 }}, {{ f_hz = 9.6 }} ]
"#,
        toml::Value::String(HOSTILE.into())
    );
    let spec = ExperimentSpec::parse(&spec, "hostile").unwrap();
    render_experiment(&spec, &dir.join(format!("m{HOSTILE}")), |_| {}).unwrap()
}

/// Case 1: a level name holding `"` and a tab gave `report.html` an `onfocus` attribute.
/// Every name is text on the page and every link one URL path, which the browser resolves.
#[test]
fn names_with_quotes_tags_and_tabs_stay_text_in_the_report() {
    let dir = tempfile::tempdir().unwrap();
    let manifest_path = hostile_experiment(dir.path());
    let manifest = Manifest::load(&manifest_path).unwrap();
    assert_eq!(manifest.levels[0].name, HOSTILE);
    let out = dir.path().join(format!("out{HOSTILE}"));
    let settings = BatchSettings {
        extract: ExtractOptions::default(),
        steady: Default::default(),
        force: false,
    };
    let batch = process(&manifest, &out, &settings, |_, _, _| {}).unwrap();
    assert!(batch.rows.iter().any(|r| r.usable()), "{:?}", batch.rows);
    let report = build_report(
        &manifest,
        &out,
        &[],
        &ReportOptions {
            overlays: false,
            ..Default::default()
        },
        |_| {},
    )
    .unwrap();
    let linked = report_checks::check_links(&report.html);
    assert!(
        linked
            .iter()
            .any(|p| p.to_string_lossy().contains(HOSTILE) && p.is_file()),
        "no link into the run folder named {HOSTILE:?}: {linked:?}"
    );
    let page = std::fs::read_to_string(&report.html).unwrap();
    assert!(!page.contains("<i>") && !page.contains("onfocus=\""));
    if let Some(seen) = report_checks::check_in_chromium(&report.html) {
        assert!(seen.links > 0);
        assert!(
            !seen.tags.iter().any(|t| t == "i"),
            "an element from a name: {:?}",
            seen.tags
        );
        let intended = [
            "alt",
            "charset",
            "class",
            "controls",
            "href",
            "id",
            "lang",
            "loop",
            "muted",
            "playsinline",
            "preload",
            "src",
            "type",
        ];
        let foreign: Vec<&String> = seen
            .attributes
            .iter()
            .filter(|a| !intended.contains(&a.as_str()))
            .collect();
        assert!(foreign.is_empty(), "attributes from a name: {foreign:?}");
    }
}

/// A path from raw bytes (a Unix file name may hold any byte but `/` and NUL).
fn raw_path(base: &Path, bytes: &[u8]) -> PathBuf {
    use std::os::unix::ffi::OsStrExt;
    base.join(std::ffi::OsStr::from_bytes(bytes))
}

/// Case 2: footage in a folder whose name is not UTF-8 panicked (the summary's `json!` of
/// the path). Its outputs are written and the summary names the folder byte for byte.
#[test]
fn footage_in_a_folder_that_is_not_utf8_is_extracted_and_named_losslessly() {
    let dir = tempfile::tempdir().unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut scene =
        beamscope::synth::Scene::from_toml_file(&root.join("fixtures/scenes/moderate.toml"))
            .unwrap();
    (scene.frames, scene.camera.width, scene.camera.height) = (24, 256, 256);
    scene.camera.mm_per_px = 0.45;
    let rendered = beamscope::synth::render(&scene, &dir.path().join("take"), |_, _| {}).unwrap();
    let folder = raw_path(dir.path(), b"take\xff\x80");
    std::fs::rename(dir.path().join("take"), &folder).unwrap();
    let footage = folder.join(rendered.footage.file_name().unwrap());
    let out = raw_path(dir.path(), b"out\xfe");
    let written = beamscope::extract::files::extract_to_dir(
        &footage,
        &ExtractOptions::default(),
        &out,
        "given",
        |_, _| {},
    )
    .unwrap();
    let text = std::fs::read_to_string(&written.outputs.summary_json).unwrap();
    let summary: serde_json::Value = serde_json::from_str(&text).unwrap();
    let named: beamscope::extract::files::Fingerprint =
        serde_json::from_value(summary["fingerprint"].clone()).unwrap();
    assert_eq!(named.footage, footage);
    assert_eq!(
        summary["footage"]["unix_bytes"],
        serde_json::json!(footage.as_os_str().as_encoded_bytes())
    );
}

/// Case 3: a video in a folder whose name is not UTF-8 was opened by the helper under the
/// lossy name, which is another folder's (U+FFFD). Each reads its own frames.
#[test]
fn a_video_in_a_folder_that_is_not_utf8_is_the_one_read() {
    use beamscope::footage::video::{Codec, VideoWriter};
    use beamscope::footage::Pixels;
    let dir = tempfile::tempdir().unwrap();
    let (w, h) = (32, 16);
    let mut written = Vec::new();
    for (name, grey, frames) in [
        (&b"v\xff"[..], 40u8, 3usize),
        ("v\u{FFFD}".as_bytes(), 200, 5),
    ] {
        let folder = raw_path(dir.path(), name);
        std::fs::create_dir_all(&folder).unwrap();
        let path = folder.join("clip.mkv");
        let mut writer = VideoWriter::create(&path, Codec::Ffv1, 30.0, w, h, false).unwrap();
        for _ in 0..frames {
            writer.write(&vec![grey; w * h]).unwrap();
        }
        assert_eq!(writer.finish().unwrap(), frames);
        written.push((path, grey, frames));
    }
    for (path, grey, frames) in written {
        let mut src = beamscope::footage::open(&path).unwrap();
        assert_eq!(src.info().frames, frames, "{path:?}");
        assert_eq!(
            src.read_frame(0).unwrap().pixels,
            Pixels::U8(vec![grey; w * h])
        );
    }
}
