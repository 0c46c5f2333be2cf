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
    let settings = default_batch();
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
    let scene = moderate_scene(24, 256, 0.45);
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

/// The moderate scene (the 0.2 g orbit) with `frames` frames of `size`² at `mm_per_px`.
fn moderate_scene(frames: usize, size: usize, mm_per_px: f64) -> beamscope::synth::Scene {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut scene =
        beamscope::synth::Scene::from_toml_file(&root.join("fixtures/scenes/moderate.toml"))
            .unwrap();
    (scene.frames, scene.camera.width, scene.camera.height) = (frames, size, size);
    scene.camera.mm_per_px = mm_per_px;
    scene
}

/// Batch settings as `frf` has them by default.
fn default_batch() -> BatchSettings {
    BatchSettings {
        extract: ExtractOptions::default(),
        steady: Default::default(),
        force: false,
    }
}

/// A small rendered MRAW (24 frames, 256²) in `dir`; its `.cihx` path.
fn small_mraw(dir: &Path) -> PathBuf {
    let scene = moderate_scene(24, 256, 0.45);
    let rendered = beamscope::synth::render(&scene, dir, |_, _| {}).unwrap();
    rendered.footage.with_extension("cihx")
}

/// Case 4: editing a `.cihx` (shutter 1/8000 s → 1/1111 s, same size, same time) left the
/// results "up to date": the fingerprint held only the header's size. It holds its content.
#[test]
fn an_edited_header_of_the_same_size_and_time_makes_results_stale() {
    use beamscope::extract::files::Fingerprint;
    let dir = tempfile::tempdir().unwrap();
    let cihx = small_mraw(dir.path());
    let mraw = cihx.with_extension("mraw");
    let opts = ExtractOptions::default();
    let before = [Fingerprint::of(&mraw, &opts), Fingerprint::of(&cihx, &opts)];
    let text = std::fs::read_to_string(&cihx).unwrap();
    let edited = text
        .replace(">8000<", ">1111<")
        .replace(">125000<", ">900090<");
    assert_eq!(edited.len(), text.len());
    let time = std::fs::metadata(&cihx).unwrap().modified().unwrap();
    std::fs::write(&cihx, edited).unwrap();
    std::fs::File::options()
        .write(true)
        .open(&cihx)
        .unwrap()
        .set_modified(time)
        .unwrap();
    let after = [Fingerprint::of(&mraw, &opts), Fingerprint::of(&cihx, &opts)];
    for (b, a) in before.iter().zip(&after) {
        let (b, a) = (b.as_ref().unwrap(), a.as_ref().unwrap());
        assert_eq!((b.bytes, b.modified_ns), (a.bytes, a.modified_ns));
        assert_ne!(b, a, "an edited header must make the outputs stale");
    }
    // the raw frames count when the header is the file named
    std::fs::OpenOptions::new()
        .append(true)
        .open(&mraw)
        .unwrap()
        .set_len(std::fs::metadata(&mraw).unwrap().len() + 1)
        .unwrap();
    assert_ne!(after[1], Fingerprint::of(&cihx, &opts));
}

/// Case 5: a header claiming 65536×65536 beside a sparse file (no disk used) aborted on an
/// 8 GiB allocation at 16 bits and took 4 GB at 8. It is refused by name before any frame
/// is read, for every format that has a header.
#[test]
fn a_header_claiming_a_huge_frame_is_refused_before_any_allocation() {
    let dir = tempfile::tempdir().unwrap();
    let cihx = small_mraw(dir.path());
    let text = std::fs::read_to_string(&cihx).unwrap();
    for bits in [8, 16] {
        let huge = text
            .replace("<width>256</width>", "<width>65536</width>")
            .replace("<height>256</height>", "<height>65536</height>")
            .replace("<bit>8</bit>", &format!("<bit>{bits}</bit>"))
            .replace("<depth>8</depth>", &format!("<depth>{bits}</depth>"));
        std::fs::write(&cihx, huge).unwrap();
        let mraw = cihx.with_extension("mraw");
        std::fs::File::options()
            .write(true)
            .open(&mraw)
            .unwrap()
            .set_len(24 * 65536 * 65536 * bits / 8)
            .unwrap();
        let err = beamscope::footage::open(&cihx).err().expect("refused");
        let msg = err.to_string();
        assert!(
            msg.contains("65536x65536") && msg.contains(&cihx.display().to_string()),
            "{bits} bits: {msg}"
        );
    }
    // a PNG whose header claims as much
    let png = dir.path().join("frames/f_0001.png");
    std::fs::create_dir_all(png.parent().unwrap()).unwrap();
    std::fs::write(&png, png_header_only(65536, 65536)).unwrap();
    let msg = beamscope::footage::open(png.parent().unwrap())
        .err()
        .expect("refused")
        .to_string();
    assert!(
        msg.contains("65536x65536") && msg.contains("f_0001.png"),
        "{msg}"
    );
}

/// The signature and IHDR chunk of an 8-bit grey PNG of the given size, no pixel data.
fn png_header_only(width: u32, height: u32) -> Vec<u8> {
    fn crc32(bytes: &[u8]) -> u32 {
        let mut c = 0xffff_ffffu32;
        for &b in bytes {
            c ^= u32::from(b);
            for _ in 0..8 {
                c = if c & 1 == 1 {
                    0xedb8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
            }
        }
        !c
    }
    let mut ihdr = width.to_be_bytes().to_vec();
    ihdr.extend(height.to_be_bytes());
    ihdr.extend([8, 0, 0, 0, 0]);
    let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
    // an empty zlib stream as the only data: the decoder reads the header up to it
    for (kind, data) in [
        (&b"IHDR"[..], ihdr),
        (b"IDAT", vec![0x78, 0x9c, 0x03, 0, 0, 0, 0, 1]),
        (b"IEND", vec![]),
    ] {
        let chunk = [kind, &data].concat();
        png.extend((data.len() as u32).to_be_bytes());
        png.extend(&chunk);
        png.extend(crc32(&chunk).to_be_bytes());
    }
    png
}

/// Case 6: a PNG sequence with one image missing from its numbering was renumbered
/// silently, so every later time was a frame early. Times follow the numbers, the gap is
/// reported, and the tip after the gap is where the rendered truth has it at that time.
#[test]
fn a_gap_in_a_sequences_numbering_is_reported_and_times_follow_the_numbers() {
    let dir = tempfile::tempdir().unwrap();
    let mut scene = moderate_scene(40, 256, 0.45);
    scene.format = beamscope::synth::scene::OutputFormat::Png;
    let rendered = beamscope::synth::render(&scene, dir.path(), |_, _| {}).unwrap();
    let mut images: Vec<PathBuf> = std::fs::read_dir(&rendered.footage)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    images.sort();
    assert_eq!(images.len(), 40);
    std::fs::remove_file(&images[17]).unwrap();
    let src = beamscope::footage::open(&rendered.footage).unwrap();
    let warnings = src.info().warnings.join("; ");
    assert!(
        warnings.contains("1 frame(s) missing") && warnings.contains("(17)"),
        "{warnings}"
    );
    let opts = ExtractOptions {
        fps: Some(scene.camera.fps),
        mm_per_px: Some(scene.camera.mm_per_px),
        ..Default::default()
    };
    let ex = beamscope::extract::extract(src, &opts, |_, _| {}).unwrap();
    let truth = beamscope::records::read_frames_csv(&rendered.truth_frames).unwrap();
    assert_eq!(ex.frames.len(), 39);
    for (index, f) in ex.frames.iter().enumerate() {
        let recorded = if index < 17 { index } else { index + 1 };
        let t = &truth[recorded];
        assert!((f.t_s - t.t_s).abs() < 1e-12, "frame {index}: {} s", f.t_s);
        let (w, w_true) = (f.tip_w_mm.unwrap(), t.tip_w_mm.unwrap());
        // the image after the gap is the truth at its number (the tip moves up to 1.4 mm a
        // frame here); its time is checked above
        assert!(
            (w - w_true).abs() < 0.3,
            "frame {index}: tip w {w} mm, truth {w_true} mm"
        );
    }
}

/// Case 7: a glob of seven or eight stars against a long name took seconds to minutes (every
/// split of every star was tried). A name that almost matches must be rejected at once.
#[test]
fn a_glob_of_many_stars_against_a_long_name_is_answered_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let long = format!("{}.png", "a".repeat(200));
    std::fs::write(dir.path().join(&long), png_header_only(4, 4)).unwrap();
    let pattern = dir.path().join("*a*a*a*a*a*a*a*b*.png");
    let err = beamscope::footage::open(&pattern)
        .err()
        .expect("no image matches");
    assert!(err.to_string().contains("no PNG or TIFF images"), "{err}");
    let matching = dir.path().join("*a*a*a*a*a*a*a*a*.png");
    assert!(beamscope::footage::sequence::list_images(&matching).is_ok());
}

/// Case 8: `--fps 0`, `NaN`, `-800` and `inf`, a header rate of 1e-300 and a shutter of
/// 1e21 s were accepted, and times came out NaN, negative or 300 digits long. A rate given
/// outside the plausible range is refused by name; a header's is ignored with a warning,
/// and the footage then needs a rate given.
#[test]
fn implausible_rates_and_shutters_are_refused_or_ignored_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let cihx = small_mraw(dir.path());
    for fps in [0.0, f64::NAN, -800.0, f64::INFINITY, 1e300] {
        let opts = ExtractOptions {
            fps: Some(fps),
            ..Default::default()
        };
        let src = beamscope::footage::open(&cihx).unwrap();
        let msg = beamscope::extract::extract(src, &opts, |_, _| {})
            .err()
            .unwrap_or_else(|| panic!("--fps {fps} accepted"))
            .to_string();
        assert!(msg.contains("--fps") && msg.contains("moderate"), "{msg}");
    }
    let text = std::fs::read_to_string(&cihx).unwrap();
    std::fs::write(
        &cihx,
        text.replace("<recordRate>1600<", "<recordRate>1e-300<")
            .replace("<shutterSpeedNsec>125000<", "<shutterSpeedNsec>1e30<"),
    )
    .unwrap();
    let src = beamscope::footage::open(&cihx).unwrap();
    let info = src.info().clone();
    assert_eq!((info.recording_rate_hz, info.shutter_s), (None, None));
    let warned = info.warnings.join("; ");
    assert!(
        warned.contains("recording rate 1e-300") && warned.contains("shutter"),
        "{warned}"
    );
    let msg = beamscope::extract::extract(src, &ExtractOptions::default(), |_, _| {})
        .expect_err("no rate")
        .to_string();
    assert!(msg.contains("no recording rate"), "{msg}");
}

/// Case 13: a CINE whose setup offset lies past the end lost its rate and shutter
/// silently. The footage still opens (its images are intact), and a warning says why it
/// has no rate.
#[test]
fn a_cine_setup_block_past_the_end_is_a_warning_not_silence() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut bytes = std::fs::read(root.join("fixtures/external/chart1.cine")).unwrap();
    let past = bytes.len() as u32 + 4096;
    bytes[28..32].copy_from_slice(&past.to_le_bytes());
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cut.cine");
    std::fs::write(&path, &bytes).unwrap();
    let src = beamscope::footage::open(&path).unwrap();
    let info = src.info();
    assert_eq!(info.recording_rate_hz, None);
    let warned = info.warnings.join("; ");
    assert!(
        warned.contains("setup block") && warned.contains(&past.to_string()),
        "{warned}"
    );
}

/// Case 9: the same extraction with one thread and with two differed in every row, by up
/// to 0.28° of tip rotation at the chunk boundary (both frames `ok`): chunks were one per
/// thread. They are fixed by the recording, and every number is the same whatever the
/// thread count.
#[test]
fn results_are_identical_whatever_the_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let scene = moderate_scene(900, 192, 0.6);
    let rendered = beamscope::synth::render(&scene, dir.path(), |_, _| {}).unwrap();
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let src = beamscope::footage::open(&rendered.footage).unwrap();
            beamscope::extract::extract(src, &ExtractOptions::default(), |_, _| {}).unwrap()
        })
    };
    let (one, three) = (run(1), run(3));
    assert_eq!(one.frames.len(), 900);
    let rows = |e: &beamscope::extract::Extraction| beamscope::records::frames_csv(&e.frames);
    assert_eq!(rows(&one), rows(&three));
    assert_eq!(
        beamscope::records::shapes_csv(&one.shapes),
        beamscope::records::shapes_csv(&three.shapes)
    );
}

/// A manifest of one level holding `runs` (TOML inline tables), written in `dir`.
fn manifest_with(dir: &Path, level: &str, runs: &[String]) -> PathBuf {
    let path = dir.join("manifest.toml");
    let text = format!(
        "[camera]\nfps = 1600\n\n[[levels]]\nname = {}\nbase_rms_g = 0.2\nruns = [\n{}\n]\n",
        toml::Value::String(level.into()),
        runs.join(",\n")
    );
    std::fs::write(&path, text).unwrap();
    path
}

/// Case 14: two runs whose footage has one stem in different folders were refused (camera
/// software names recordings `C001H001S0001` in every session's folder). Each run is named
/// by its path from the manifest's folder, its files kept apart; an `id` may name it
/// instead, and one that would leave the run's folder is refused.
#[test]
fn recordings_of_one_name_in_two_folders_are_two_runs() {
    let dir = tempfile::tempdir().unwrap();
    let rendered = small_mraw(&dir.path().join("render"));
    for day in ["day1", "day2", "day3"] {
        std::fs::create_dir_all(dir.path().join(day)).unwrap();
        for ext in ["mraw", "cihx"] {
            std::fs::copy(
                rendered.with_extension(ext),
                dir.path().join(format!("{day}/C001H001S0001.{ext}")),
            )
            .unwrap();
        }
    }
    let runs: Vec<String> = [("day1", 9.0), ("day2", 9.2)]
        .iter()
        .map(|(day, f)| format!("{{ footage = \"{day}/C001H001S0001.cihx\", f_hz = {f} }}"))
        .chain(["{ id = \"third\", footage = \"day3/C001H001S0001.cihx\", f_hz = 9.4 }".into()])
        .collect();
    let manifest = Manifest::load(&manifest_with(dir.path(), "0.2g", &runs)).unwrap();
    let names: Vec<&str> = manifest.levels[0]
        .runs
        .iter()
        .map(|r| r.name.as_str())
        .collect();
    assert_eq!(names, ["day1/C001H001S0001", "day2/C001H001S0001", "third"]);
    let out = dir.path().join("out");
    let settings = default_batch();
    let batch = process(&manifest, &out, &settings, |_, _, _| {}).unwrap();
    assert_eq!(batch.rows.len(), 3);
    for name in names {
        let summary = out.join(format!("runs/0.2g/{name}.summary.json"));
        assert!(summary.is_file(), "{summary:?}");
    }
    // written back, the names survive
    let text = manifest.to_toml();
    let again = Manifest::parse(&text, &dir.path().join("again.toml")).unwrap();
    assert_eq!(again.levels[0].runs[2].name, "third");
    for bad in ["../escape", "a//b", "/abs", "."] {
        let runs = vec![format!(
            "{{ id = \"{bad}\", footage = \"day1/C001H001S0001.cihx\", f_hz = 9 }}"
        )];
        let err = Manifest::load(&manifest_with(dir.path(), "0.2g", &runs))
            .expect_err(bad)
            .to_string();
        assert!(
            err.contains("run id") && err.contains("line 8"),
            "{bad}: {err}"
        );
    }
}

/// Case 11: level names `.` and `..` put a level's files in the results folder itself (or
/// above it) and runs failed at random. A level's name must be one folder's name.
#[test]
fn level_names_that_are_not_one_folder_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    for bad in [".", "..", "a/b", "", "x\u{0}y"] {
        let err = Manifest::load(&manifest_with(
            dir.path(),
            bad,
            &["{ footage = \"a.mraw\", f_hz = 9 }".into()],
        ))
        .expect_err(bad)
        .to_string();
        assert!(
            err.contains("levels.name") && err.contains("line 5"),
            "{bad:?}: {err}"
        );
    }
}

/// Case 10: two `run`s on one results folder shared its partial files, and one report said
/// its overlays had failed while valid ones were on disk. A folder is held by one process:
/// a second is refused at once, by name, and goes ahead once the first is done.
#[test]
fn a_results_folder_is_held_by_one_run_at_a_time() {
    let dir = tempfile::tempdir().unwrap();
    let rendered = small_mraw(dir.path());
    let runs: Vec<String> = [9.0, 9.2, 9.4]
        .iter()
        .map(|f| {
            format!(
                "{{ id = \"r{f}\", footage = {:?}, f_hz = {f} }}",
                rendered.display().to_string()
            )
        })
        .collect();
    let manifest = Manifest::load(&manifest_with(dir.path(), "0.2g", &runs)).unwrap();
    let out = dir.path().join("out");
    let settings = default_batch();
    let held = beamscope::results::ResultsDir::new(&out).lock().unwrap();
    let err = process(&manifest, &out, &settings, |_, _, _| {}).expect_err("the folder is held");
    let msg = format!("{err:#}");
    assert!(
        msg.contains("another beamscope") && msg.contains(&out.display().to_string()),
        "{msg}"
    );
    let report = build_report(&manifest, &out, &[], &ReportOptions::default(), |_| {});
    assert!(format!("{:#}", report.expect_err("held")).contains("another beamscope"));
    drop(held);
    assert_eq!(
        process(&manifest, &out, &settings, |_, _, _| {})
            .unwrap()
            .rows
            .len(),
        3
    );
    // a partial video is named by the process writing it
    let a = beamscope::footage::video::partial_path(Path::new("o/x.mp4"), 17);
    let b = beamscope::footage::video::partial_path(Path::new("o/x.mp4"), 18);
    assert_ne!(a, b);
    assert_eq!(a.extension().unwrap(), "mp4");
}

/// Runs the `beamscope` binary; its exit status and standard error.
fn beamscope(args: &[&std::ffi::OsStr]) -> (std::process::ExitStatus, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_beamscope"))
        .args(args)
        .env("CI", "true")
        .output()
        .unwrap();
    (
        out.status,
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Case 12: an MRAW cut mid-frame was measured with its warning only in summary.json. The
/// frames before the cut are kept, and the warning is on standard error too.
#[test]
fn a_recording_cut_mid_frame_is_warned_of_on_stderr() {
    let dir = tempfile::tempdir().unwrap();
    let cihx = small_mraw(dir.path());
    let mraw = cihx.with_extension("mraw");
    let len = std::fs::metadata(&mraw).unwrap().len();
    std::fs::File::options()
        .write(true)
        .open(&mraw)
        .unwrap()
        .set_len(len - 1000)
        .unwrap();
    let out = dir.path().join("out");
    let (status, stderr) = beamscope(&[
        "extract".as_ref(),
        cihx.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
    ]);
    assert!(status.success(), "{stderr}");
    assert!(
        stderr.contains("warning") && stderr.contains("truncated: 23 whole frames of the 24"),
        "{stderr}"
    );
    assert!(stderr.contains("23 frames ("), "{stderr}");
}

/// Case 15: messages that said too little or said it twice: "Is a directory (os error 21):
/// Is a directory (os error 21)", "entity not found: entity not found", a missing `.mraw`
/// reported as "no Photron header beside it", an unknown footage type without the known
/// ones, a partial `[beam]` reported one missing field at a time, 300-digit numbers.
#[test]
fn messages_say_what_is_wrong_once_in_words() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let said = |args: &[&std::ffi::OsStr]| {
        let (status, stderr) = beamscope(args);
        assert!(!status.success(), "{args:?} succeeded: {stderr}");
        stderr
    };
    let folder = said(&["frf".as_ref(), d.as_os_str()]);
    assert!(
        folder.contains("is a folder, where a file was expected"),
        "{folder}"
    );
    assert!(!folder.contains("os error"), "{folder}");
    let gone = said(&["extract".as_ref(), d.join("gone.mraw").as_os_str()]);
    assert!(gone.contains("gone.mraw: does not exist"), "{gone}");
    let gone = said(&["extract".as_ref(), d.join("gone.foo").as_os_str()]);
    assert!(
        gone.contains("gone.foo: does not exist") && !gone.contains("entity"),
        "{gone}"
    );
    std::fs::write(d.join("clip.xyz"), b"?").unwrap();
    let unknown = said(&["extract".as_ref(), d.join("clip.xyz").as_os_str()]);
    assert!(
        unknown.contains("\"xyz\"") && unknown.contains(".cine") && unknown.contains(".mkv"),
        "{unknown}"
    );
    let manifest = d.join("m.toml");
    std::fs::write(
        &manifest,
        "[beam]\nlength_mm = 60\nthickness_mm = 0.1\n\n[camera]\nfps = 1e-300\nfrobnicate = 3\n\n[[levels]]\nname = \"0.2g\"\nbase_rms_g = 0.2\nruns = [ { footage = \"a.mraw\", f_hz = 9, colour = \"red\" } ]\n",
    )
    .unwrap();
    let shape = said(&["frf".as_ref(), manifest.as_os_str()]);
    assert!(shape.contains("3 problem(s)"), "{shape}");
    assert!(
        shape.contains("line 1: [beam] lacks width_mm, youngs_modulus_gpa, density_kg_m3"),
        "{shape}"
    );
    assert!(
        shape.contains("line 7: [camera]: unknown key `frobnicate`"),
        "{shape}"
    );
    assert!(
        shape.contains("line 12: run: unknown key `colour`"),
        "{shape}"
    );
    let text = std::fs::read_to_string(&manifest).unwrap();
    std::fs::write(
        &manifest,
        text.replace(
            "thickness_mm = 0.1\n",
            "thickness_mm = 0.1\nwidth_mm = 10\nyoungs_modulus_gpa = 201\ndensity_kg_m3 = 7850\n",
        )
        .replace("frobnicate = 3\n", "")
        .replace(", colour = \"red\"", ""),
    )
    .unwrap();
    let value = said(&["frf".as_ref(), manifest.as_os_str()]);
    assert!(
        value.contains("camera.fps 1e-300 frames/s must lie between"),
        "{value}"
    );
}

/// Runs `beamscope extract FOOTAGE -o OUT` and returns its peak resident set, kB (the
/// kernel's own account of the child, `wait4`), failing on a non-zero exit.
// wait4 reaps the child itself, so std's wait() is never called
#[allow(clippy::zombie_processes)]
fn extract_peak_rss_kb(footage: &Path, out: &Path) -> i64 {
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_beamscope"))
        .arg("extract")
        .arg(footage)
        .arg("-o")
        .arg(out)
        .env("CI", "true")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut status = 0;
    // SAFETY: rusage is plain data the kernel fills; the pid is our own unreaped child.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let pid = unsafe { libc::wait4(child.id() as i32, &mut status, 0, &mut usage) };
    assert_eq!(pid, child.id() as i32);
    assert!(
        libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0,
        "extract {} failed: {status}",
        footage.display()
    );
    usage.ru_maxrss
}

/// `copies` periods of `period` (an 8-bit MRAW and its .cihx) end to end in `dir/name`.
fn repeated_mraw(period: &Path, copies: usize, dir: &Path, name: &str) -> PathBuf {
    let frames = std::fs::read(period.with_extension("mraw")).unwrap();
    let cihx = std::fs::read_to_string(period).unwrap();
    let per = (frames.len() / (192 * 192)).to_string();
    let total = (copies * frames.len() / (192 * 192)).to_string();
    let mut out =
        std::io::BufWriter::new(std::fs::File::create(dir.join(format!("{name}.mraw"))).unwrap());
    for _ in 0..copies {
        std::io::Write::write_all(&mut out, &frames).unwrap();
    }
    let cihx = cihx
        .replace(
            &format!("<totalFrame>{per}<"),
            &format!("<totalFrame>{total}<"),
        )
        .replace(
            &format!("<recordedFrame>{per}<"),
            &format!("<recordedFrame>{total}<"),
        );
    assert!(cihx.contains(&format!("<totalFrame>{total}<")));
    let path = dir.join(format!("{name}.cihx"));
    std::fs::write(&path, cihx).unwrap();
    path
}

/// Case 16: extraction's memory grew with the recording, about 6 kB a frame at 256² (and
/// 0.3 kB once curves were parked): every frame's tracking record stayed in memory until
/// all were measured. One period of the moderate scene at 192² repeated 4 and 64 times
/// (696 and 11 136 frames): the longer recording may cost the mapped footage's window
/// more, not a record a frame: 12 MB more now, 38 MB when the records were held.
#[test]
fn memory_does_not_grow_with_the_recording() {
    let dir = tempfile::tempdir().unwrap();
    let scene = moderate_scene(174, 192, 0.6);
    let rendered = beamscope::synth::render(&scene, dir.path(), |_, _| {}).unwrap();
    let period = rendered.footage.with_extension("cihx");
    let short = repeated_mraw(&period, 4, dir.path(), "short");
    let short_kb = extract_peak_rss_kb(&short, &dir.path().join("o1"));
    std::fs::remove_file(short.with_extension("mraw")).unwrap();
    let long = repeated_mraw(&period, 64, dir.path(), "long");
    let long_kb = extract_peak_rss_kb(&long, &dir.path().join("o2"));
    let frames = std::fs::read_to_string(dir.path().join("o2/long.frames.csv"))
        .unwrap()
        .lines()
        .filter(|l| l.ends_with(",ok,"))
        .count();
    assert!(frames > 10_000, "only {frames} of 11 136 frames ok");
    let growth_kb = long_kb - short_kb;
    assert!(
        growth_kb < 20 * 1024,
        "peak RSS {short_kb} kB at 696 frames, {long_kb} kB at 11 136: {:.2} kB a frame more",
        growth_kb as f64 / 10_440.0
    );
}

/// Found while hardening: `beamscope extract a/x.cihx b/x.cihx -o out` wrote both into
/// `out/x.*`, the second silently over the first, and exited 0. The second is refused by
/// name, and the first's results are its own.
#[test]
fn two_footage_files_of_one_stem_never_overwrite_each_others_results() {
    let dir = tempfile::tempdir().unwrap();
    let render = |sub: &str, frames: usize| {
        let d = dir.path().join(sub);
        std::fs::create_dir_all(&d).unwrap();
        let scene = moderate_scene(frames, 256, 0.45);
        let r = beamscope::synth::render(&scene, &d, |_, _| {}).unwrap();
        r.footage.with_extension("cihx")
    };
    let (a, b) = (render("a", 24), render("b", 30));
    assert_eq!(a.file_name(), b.file_name());
    let out = dir.path().join("out");
    let (status, stderr) = beamscope(&[
        "extract".as_ref(),
        a.as_os_str(),
        b.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
    ]);
    assert!(!status.success(), "{stderr}");
    let named = |p: &Path| stderr.contains(&p.display().to_string());
    assert!(
        named(&b) && named(&a) && stderr.contains("own folder"),
        "{stderr}"
    );
    let stem = a.file_stem().unwrap().to_string_lossy().into_owned();
    let rows = std::fs::read_to_string(out.join(format!("{stem}.frames.csv")))
        .unwrap()
        .lines()
        .count();
    assert_eq!(rows, 1 + 24, "the results are not the first file's");
}

/// Found while hardening: footage named by a glob (`frames/*.png`) had no fingerprint, so
/// every `frf` extracted it anew. It has one now: the same images are up to date, and one
/// image rewritten makes them stale.
#[test]
fn a_glob_of_images_has_a_fingerprint_that_follows_its_images() {
    use beamscope::extract::files::Fingerprint;
    let dir = tempfile::tempdir().unwrap();
    let mut scene = moderate_scene(12, 256, 0.45);
    scene.format = beamscope::synth::OutputFormat::Png;
    let rendered = beamscope::synth::render(&scene, dir.path(), |_, _| {}).unwrap();
    let folder = if rendered.footage.is_dir() {
        rendered.footage.clone()
    } else {
        rendered.footage.parent().unwrap().to_path_buf()
    };
    let glob = folder.join("*.png");
    let opts = ExtractOptions::default();
    let first = Fingerprint::of(&glob, &opts).expect("a glob's fingerprint");
    assert_eq!(Fingerprint::of(&glob, &opts), Some(first.clone()));
    let mut images: Vec<PathBuf> = std::fs::read_dir(&folder)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .collect();
    images.sort();
    assert_eq!(images.len(), 12);
    // the same pixels written again, one byte longer (a trailing byte PNG readers ignore)
    let mut bytes = std::fs::read(&images[5]).unwrap();
    bytes.push(0);
    std::fs::write(&images[5], bytes).unwrap();
    let after = Fingerprint::of(&glob, &opts).unwrap();
    assert_ne!(after, first);
}
