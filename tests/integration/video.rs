//! Video files as they come: containers whose frame counts are estimates, files without a
//! seek index, clips cut short, a decoder that hangs, a parent that is killed. The clips
//! are written by beamscope's own FFV1 writer and then damaged the way real files are.

use beamscope::extract::{extract, ExtractOptions};
use beamscope::footage::{self, FootageError, FrameSource, Pixels};
use beamscope::synth::{render, OutputFormat, Scene};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures")
}

/// The moderate scene at 640×420, `frames` frames of lossless FFV1 in MKV.
fn rendered_mkv(dir: &Path, frames: usize) -> PathBuf {
    let mut scene = Scene::from_toml_file(&fixtures().join("scenes/moderate.toml")).unwrap();
    scene.frames = frames;
    scene.format = OutputFormat::Mkv;
    scene.camera.width = 640;
    scene.camera.height = 420;
    scene.camera.mm_per_px = 0.32;
    render(&scene, dir, |_, _| {}).unwrap().footage
}

/// Where the Matroska segment's Duration (ID 0x4489, an 8-byte float in timescale units)
/// lies in `bytes`: OpenCV estimates the frame count from it.
fn duration_at(bytes: &[u8]) -> usize {
    let at = bytes
        .windows(3)
        .position(|w| w == [0x44, 0x89, 0x88])
        .expect("an 8-byte Duration element");
    at + 3
}

fn set_duration(path: &Path, ticks: f64) {
    let mut bytes = std::fs::read(path).unwrap();
    let at = duration_at(&bytes);
    bytes[at..at + 8].copy_from_slice(&ticks.to_be_bytes());
    std::fs::write(path, bytes).unwrap();
}

/// Cuts the file before its Cues (ID 0x1C53BB6B, the muxer's seek index, written last),
/// as a recorder stopped before it closed the file would leave it.
fn strip_seek_index(path: &Path) {
    let bytes = std::fs::read(path).unwrap();
    let id = [0x1C, 0x53, 0xBB, 0x6B];
    let cues = bytes
        .windows(4)
        .rposition(|w| w == id)
        .expect("the muxer writes Cues");
    // the first occurrence is the SeekHead's reference to it; the last is the element
    assert!(cues > bytes.len() / 2, "Cues at {cues} of {}", bytes.len());
    std::fs::write(path, &bytes[..cues]).unwrap();
}

fn frames_in_order(src: &mut dyn FrameSource) -> (Vec<Pixels>, Option<FootageError>) {
    let mut out = Vec::new();
    loop {
        match src.read_frame(out.len()) {
            Ok(f) => out.push(f.pixels),
            Err(e) => return (out, Some(e)),
        }
        if out.len() > 10_000 {
            return (out, None);
        }
    }
}

#[test]
fn a_container_that_over_counts_by_one_keeps_every_frame_and_notes_the_end() {
    let dir = tempfile::tempdir().unwrap();
    let clip = rendered_mkv(dir.path(), 40);
    let original = {
        let mut src = footage::open(&clip).unwrap();
        assert_eq!(src.info().frames, 40, "{:?}", src.info().sources);
        frames_in_order(&mut *src).0
    };
    assert_eq!(original.len(), 40);
    let opts = ExtractOptions {
        fps: Some(1600.0),
        ..Default::default()
    };
    let whole = extract(footage::open(&clip).unwrap(), &opts, |_, _| {}).unwrap();
    assert!(whole.footage_notes.is_empty(), "{:?}", whole.footage_notes);

    // the muxer's playback rate is 1000 fps, a tick 1 ms: one tick more is one frame more
    set_duration(&clip, 41.0);
    let mut src = footage::open(&clip).unwrap();
    assert_eq!(src.info().frames, 41);
    let (read, end) = frames_in_order(&mut *src);
    assert_eq!(read, original, "every frame, bit for bit");
    match end {
        Some(FootageError::EndOfStream {
            index: 40,
            announced: 41,
            ..
        }) => {}
        e => panic!("{e:?}"),
    }
    let ex = extract(footage::open(&clip).unwrap(), &opts, |_, _| {}).unwrap();
    assert_eq!(ex.frames.len(), 40);
    let note = ex.footage_notes.join("; ");
    assert!(note.contains("41") && note.contains("40"), "{note}");
    // the same measurement as from the honest file
    for (a, b) in ex.frames.iter().zip(&whole.frames) {
        assert_eq!(
            (a.frame, a.tip_w_mm, a.tip_rot_deg),
            (b.frame, b.tip_w_mm, b.tip_rot_deg)
        );
    }
}

#[test]
fn a_clip_cut_short_keeps_its_whole_frames() {
    let dir = tempfile::tempdir().unwrap();
    let clip = rendered_mkv(dir.path(), 40);
    let original = frames_in_order(&mut *footage::open(&clip).unwrap()).0;
    let bytes = std::fs::read(&clip).unwrap();
    let cut = dir.path().join("cut.mkv");
    std::fs::write(&cut, &bytes[..bytes.len() * 6 / 10]).unwrap();
    let mut src = footage::open(&cut).unwrap();
    let (read, end) = frames_in_order(&mut *src);
    // FFV1 frames are the same size: about 60 % of them are whole
    assert!((20..=24).contains(&read.len()), "{} frames", read.len());
    assert_eq!(
        read[..],
        original[..read.len()],
        "the frames kept are whole"
    );
    assert!(
        matches!(end, Some(FootageError::EndOfStream { index, .. }) if index == read.len()),
        "{end:?}"
    );
    let opts = ExtractOptions {
        fps: Some(1600.0),
        ..Default::default()
    };
    let ex = extract(footage::open(&cut).unwrap(), &opts, |_, _| {}).unwrap();
    assert_eq!(ex.frames.len(), read.len());
    assert!(ex.footage_notes[0].contains("decoding ended after"));
}

/// Runs `beamscope ARGS` with the helper's decoder counts left in `stats`, every frame on
/// the pipe where `pipe`.
fn extract_with_stats(clip: &Path, out_dir: &Path, stats: &Path, pipe: bool) {
    let mut command = crate::beamscope();
    if pipe {
        command.env("BEAMSCOPE_VIDEO_TRANSPORT", "pipe");
    }
    command
        .args(["extract".as_ref(), clip.as_os_str(), "--fps".as_ref()])
        .args(["1600".as_ref(), "-o".as_ref(), out_dir.as_os_str()])
        .env("BEAMSCOPE_VIDEO_STATS", stats)
        .env("CI", "1");
    crate::succeeded(&mut command);
}

fn decoder_stats(stats: &Path) -> Vec<serde_json::Value> {
    std::fs::read_dir(stats)
        .unwrap()
        .map(|e| {
            serde_json::from_str(&std::fs::read_to_string(e.unwrap().path()).unwrap()).unwrap()
        })
        .collect()
}

#[test]
fn a_clip_without_a_seek_index_is_extracted_decoding_each_frame_once_in_order() {
    let dir = tempfile::tempdir().unwrap();
    let clip = rendered_mkv(dir.path(), 48);
    strip_seek_index(&clip);
    // through the shared ring (where the system has one), then every frame on the pipe
    let mut frames_csv = Vec::new();
    for transport in ["ring", "pipe"] {
        let stats = dir.path().join(format!("stats-{transport}"));
        std::fs::create_dir(&stats).unwrap();
        let out_dir = dir.path().join(format!("out-{transport}"));
        extract_with_stats(&clip, &out_dir, &stats, transport == "pipe");
        let s = decoder_stats(&stats);
        assert_eq!(s.len(), 1, "one helper: {s:?}");
        assert_eq!(s[0]["seeks"], 0, "{s:?}");
        assert_eq!(s[0]["reopens"], 0, "{s:?}");
        assert_eq!(s[0]["decoded"], 48, "each frame once: {s:?}");
        let in_ring = if transport == "ring" && cfg!(target_os = "linux") {
            48
        } else {
            0
        };
        assert_eq!(s[0]["ring_frames"], in_ring, "{transport}: {s:?}");
        let csv = std::fs::read_to_string(out_dir.join(format!(
            "{}.frames.csv",
            clip.file_stem().unwrap().to_string_lossy()
        )))
        .unwrap();
        assert_eq!(csv.lines().count(), 49);
        frames_csv.push(csv);
    }
    assert_eq!(
        frames_csv[0], frames_csv[1],
        "the same pixels, so the same measurements, both ways"
    );
}

#[test]
fn probe_of_a_file_whose_duration_lies_returns_at_once_with_the_estimate() {
    let dir = tempfile::tempdir().unwrap();
    let clip = rendered_mkv(dir.path(), 12);
    // a billion frames announced
    set_duration(&clip, 1e9);
    let out = crate::succeeded(
        crate::beamscope()
            .args(["probe".as_ref(), clip.as_os_str()])
            // a probe that walked the stream would hang past this and fail
            .env("BEAMSCOPE_VIDEO_TIMEOUT_S", "20"),
    );
    let info: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(info["frames"], 1_000_000_000u64, "{info}");
    assert!(info["sources"]["frames"]
        .as_str()
        .unwrap()
        .contains("estimate"));
    // and reading it ends where its frames do
    let mut src = footage::open(&clip).unwrap();
    let (read, end) = frames_in_order(&mut *src);
    assert_eq!(read.len(), 12);
    assert!(
        matches!(end, Some(FootageError::EndOfStream { index: 12, .. })),
        "{end:?}"
    );
}

/// A fake helper that never answers: the client gives up after its timeout and says why.
#[test]
fn a_helper_that_hangs_times_out_with_a_clear_error() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let fake = dir.path().join("hung-helper");
    std::fs::write(&fake, "#!/bin/sh\nexec sleep 60\n").unwrap();
    std::fs::set_permissions(&fake, std::fs::Permissions::from_mode(0o755)).unwrap();
    let clip = dir.path().join("run.mkv");
    std::fs::write(&clip, b"whatever").unwrap();
    let started = Instant::now();
    let out = Command::new(env!("CARGO_BIN_EXE_beamscope"))
        .args(["probe".as_ref(), clip.as_os_str()])
        .env("BEAMSCOPE_VIDEO_HELPER", &fake)
        .env("BEAMSCOPE_VIDEO_TIMEOUT_S", "1")
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(
        started.elapsed() < Duration::from_secs(30),
        "the hung helper was waited on"
    );
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains("run.mkv") && e.contains("no answer for 1 s"),
        "{e}"
    );
}

fn alive(pid: u32) -> bool {
    // a zombie has ended; only its parent's wait is missing
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(stat) => !stat
            .rsplit_once(") ")
            .is_some_and(|(_, rest)| rest.starts_with('Z')),
        Err(_) => false,
    }
}

fn children_of(pid: u32) -> Vec<u32> {
    std::fs::read_to_string(format!("/proc/{pid}/task/{pid}/children"))
        .unwrap_or_default()
        .split_whitespace()
        .filter_map(|p| p.parse().ok())
        .collect()
}

/// The helper's input stays open (a `sleep` writes to it), so only its watch on its parent
/// can end it when the parent is killed. The parent names itself as beamscope does: on a
/// busy machine the helper may still be loading when its parent dies.
/// Both helpers: the OpenCV one and the luma reader.
#[test]
fn a_killed_parent_takes_its_helper_with_it_within_a_second() {
    let dir = tempfile::tempdir().unwrap();
    let clip = rendered_mkv(dir.path(), 4);
    for helper in [
        env!("CARGO_BIN_EXE_beamscope-video"),
        env!("CARGO_BIN_EXE_beamscope-luma"),
    ] {
        helper_dies_with_its_parent(helper, &clip);
    }
}

fn helper_dies_with_its_parent(program: &str, clip: &Path) {
    let script =
        format!("sleep 10 | BEAMSCOPE_VIDEO_PARENT=$$ {program:?} read {clip:?} > /dev/null");
    // the pipeline's `sleep` outlives the shell: with the test's pipes it held them open
    // past the test's end (nextest's LEAK)
    let mut parent = Command::new("sh")
        .args(["-c", &script])
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let helper = (0..200)
        .find_map(|_| {
            std::thread::sleep(Duration::from_millis(20));
            children_of(parent.id()).into_iter().find(|&c| {
                std::fs::read_to_string(format!("/proc/{c}/comm"))
                    .is_ok_and(|n| n.starts_with("beamscope-"))
            })
        })
        .expect("the helper started");
    // it has opened the clip and waits for requests
    std::thread::sleep(Duration::from_millis(300));
    assert!(alive(helper), "{program}");
    parent.kill().unwrap();
    parent.wait().unwrap();
    let killed = Instant::now();
    while alive(helper) && killed.elapsed() < Duration::from_secs(3) {
        std::thread::sleep(Duration::from_millis(10));
    }
    let gone_after = killed.elapsed();
    assert!(!alive(helper), "{program} outlived its parent by 3 s");
    assert!(
        gone_after < Duration::from_secs(1),
        "{program}: {gone_after:?}"
    );
}

/// The moderate scene as H.264 (the project's writer) with `frames` frames, `size` and
/// scale, extracted as a user would (the rate given, the scale not), and its accuracy.
fn h264_extraction(
    frames: usize,
    size: Option<(usize, usize, f64)>,
) -> (
    Scene,
    beamscope::extract::Extraction,
    beamscope::synth::evaluate::Accuracy,
) {
    use beamscope::synth::build_motion;
    use beamscope::synth::evaluate::evaluate;
    let dir = tempfile::tempdir().unwrap();
    let mut scene = Scene::from_toml_file(&fixtures().join("scenes/moderate.toml")).unwrap();
    scene.frames = frames;
    scene.format = OutputFormat::Mp4;
    if let Some((w, h, mm_per_px)) = size {
        (scene.camera.width, scene.camera.height) = (w, h);
        scene.camera.mm_per_px = mm_per_px;
    }
    let clip = render(&scene, dir.path(), |_, _| {}).unwrap().footage;
    let opts = ExtractOptions {
        fps: Some(scene.camera.fps),
        ..Default::default()
    };
    let ex = extract(footage::open(&clip).unwrap(), &opts, |_, _| {}).unwrap();
    let motion = build_motion(&scene).unwrap();
    let acc = evaluate(&scene, &motion, &ex.frames, &ex.shapes, false);
    (scene, ex, acc)
}

/// H.264 at libx264's defaults smooths the camera's pixel noise away: the noise threshold
/// then falls to nothing and the block edges pass as lines. The beam must still be found
/// and measured. (At 1024² the frames reported `ok` were measured within 0.97 px of the
/// truth, the codec's own loss; at 640×420, below.)
#[test]
fn h264_footage_without_pixel_noise_is_measured() {
    use beamscope::records::FrameStatus;
    let (_, ex, acc) = h264_extraction(40, None);
    let ok: Vec<f64> = ex
        .frames
        .iter()
        .zip(&acc.frame_max_px)
        .filter(|(f, _)| f.status == FrameStatus::Ok)
        .map(|(_, &e)| e)
        .collect();
    assert!(ok.len() >= 36, "{} of 40 frames ok", ok.len());
    let worst = ok.iter().copied().fold(0.0, f64::max);
    assert!(worst < 1.5, "an ok frame {worst} px off the truth");
}

/// At 640×420 the beam images 1.5 px thick and libx264 leaves block edges beyond its free
/// end that answer the ridge detector at a fifth of the line's strength. The tracker
/// walked on along them: lines ran up to 18 px long, the length learnt from them carried
/// every next prediction further out, and a fifth of the frames were searched afresh
/// (320 frames: centreline 1.18 px RMS, tip w 3.5 px, rotation 11.7°, 268 frames
/// flagged). The line now ends where it fades.
#[test]
fn h264_at_640x420_ends_the_line_at_the_free_end_not_in_the_block_edges_past_it() {
    use beamscope::records::FrameStatus;
    let (scene, ex, acc) = h264_extraction(320, Some((640, 420, 0.32)));
    eprintln!("{acc:?}, {} frames searched afresh", ex.reacquired_frames);
    // measured: centreline 0.28 px, tip w 0.43 px, 3 frames searched afresh
    assert!(acc.centreline_rms_px < 0.35, "{acc:?}");
    assert!(acc.tip_w_rms_px < 0.7, "{acc:?}");
    assert!(ex.reacquired_frames < 10, "{}", ex.reacquired_frames);
    // the scale from the detected length: the length is the beam's, not the block edges'
    let truth_mm_per_px = scene.camera.mm_per_px;
    let scale_error = ex.scale.mm_per_px / truth_mm_per_px - 1.0;
    assert!(scale_error.abs() < 0.005, "scale {scale_error:+.4} off");
    let ok = ex
        .frames
        .iter()
        .filter(|f| f.status == FrameStatus::Ok)
        .count();
    assert!(ok >= 240, "{ok} of 320 frames ok");
}

/// `beamscope frame INDEX` of `clip` as grey levels, decoded as the helper chooses or, with
/// `opencv`, by OpenCV for every frame.
fn frame_levels(clip: &Path, index: usize, opencv: bool, out: &Path) -> Vec<u8> {
    let mut command = crate::beamscope();
    if opencv {
        command.env("BEAMSCOPE_VIDEO_DECODER", "opencv");
    }
    crate::succeeded(
        command
            .args(["frame".as_ref(), clip.as_os_str(), "-i".as_ref()])
            .arg(index.to_string())
            .args(["-o".as_ref(), out.as_os_str()]),
    );
    image::open(out).unwrap().into_luma8().into_raw()
}

/// H.264 (MPEG range) and MJPEG (JPEG range) are read as FFmpeg decodes their luma plane,
/// not through OpenCV's BGR: the grey must be the one OpenCV computes from that BGR, within
/// the level its rounding and the range's spreading leave, and an extraction must read every
/// frame that way, once, in order.
#[test]
fn h264_and_mjpeg_are_read_as_their_luma_plane_the_grey_opencv_gives() {
    let dir = tempfile::tempdir().unwrap();
    for format in [OutputFormat::Mp4, OutputFormat::Avi] {
        let mut scene = Scene::from_toml_file(&fixtures().join("scenes/moderate.toml")).unwrap();
        (scene.frames, scene.format) = (24, format);
        (scene.camera.width, scene.camera.height) = (320, 320);
        let clip = render(&scene, dir.path(), |_, _| {}).unwrap().footage;
        let png = dir.path().join("frame.png");
        for index in [0, 7, 23] {
            let luma = frame_levels(&clip, index, false, &png);
            let opencv = frame_levels(&clip, index, true, &png);
            let worst = luma
                .iter()
                .zip(&opencv)
                .map(|(a, b)| a.abs_diff(*b))
                .max()
                .unwrap();
            let mean = luma
                .iter()
                .zip(&opencv)
                .map(|(&a, &b)| a as f64 - b as f64)
                .sum::<f64>()
                / luma.len() as f64;
            assert!(
                worst <= 1 && mean.abs() < 0.5,
                "{format:?} frame {index}: {worst} {mean}"
            );
        }
        let stats = dir.path().join(format!("stats-{format:?}"));
        std::fs::create_dir(&stats).unwrap();
        let out_dir = dir.path().join(format!("out-{format:?}"));
        extract_with_stats(&clip, &out_dir, &stats, false);
        let s = decoder_stats(&stats);
        assert_eq!(s.len(), 1, "one helper: {s:?}");
        // the reader that does not load OpenCV's video libraries
        assert_eq!(s[0]["helper"], "beamscope-luma", "{s:?}");
        assert_eq!(
            (s[0]["decoded"].as_u64(), s[0]["luma_frames"].as_u64()),
            (Some(24), Some(24)),
            "{s:?}"
        );
        assert_eq!(
            (s[0]["seeks"].as_u64(), s[0]["reopens"].as_u64()),
            (Some(0), Some(0)),
            "{s:?}"
        );
    }
}

/// The luma reader decodes only forward. A frame past its reach (more than 96 ahead, or
/// an early one once it has gone past the first 96) is read by OpenCV, which seeks: the same
/// frame within the level that OpenCV's BGR rounding leaves, and reading goes on in order
/// from there.
#[test]
fn a_jump_past_the_luma_readers_reach_is_read_by_opencv_the_same_frame() {
    let dir = tempfile::tempdir().unwrap();
    let mut scene = Scene::from_toml_file(&fixtures().join("scenes/moderate.toml")).unwrap();
    (scene.frames, scene.format) = (140, OutputFormat::Mp4);
    (scene.camera.width, scene.camera.height) = (160, 160);
    let clip = render(&scene, dir.path(), |_, _| {}).unwrap().footage;
    let mut in_order = footage::open(&clip).unwrap();
    let (all, end) = frames_in_order(&mut *in_order);
    drop(in_order);
    assert_eq!(all.len(), 140, "{end:?}");
    let mut jumping = footage::open(&clip).unwrap();
    // in reach, then past it forward, on in order, and back to an early frame
    for index in [0, 1, 2, 120, 121, 122, 139, 3, 4] {
        let got = jumping.read_frame(index).unwrap();
        let (Pixels::U8(a), Pixels::U8(b)) = (&got.pixels, &all[index]) else {
            panic!("8-bit frames");
        };
        let worst = a.iter().zip(b).map(|(x, y)| x.abs_diff(*y)).max();
        assert!(worst <= Some(1), "frame {index}: {worst:?}");
    }
    // which helpers read: frame 50 is in the luma reader's reach from the start, 120 not
    for (index, want) in [
        (50, vec!["beamscope-luma"]),
        (120, vec!["beamscope-luma", "beamscope-video"]),
    ] {
        let stats = dir.path().join(format!("stats-{index}"));
        std::fs::create_dir(&stats).unwrap();
        let png = dir.path().join("frame.png");
        crate::succeeded(
            crate::beamscope()
                .args(["frame".as_ref(), clip.as_os_str(), "-i".as_ref()])
                .arg(index.to_string())
                .args(["-o".as_ref(), png.as_os_str()])
                .env("BEAMSCOPE_VIDEO_STATS", &stats),
        );
        let mut helpers: Vec<String> = decoder_stats(&stats)
            .iter()
            .map(|s| s["helper"].as_str().unwrap().to_string())
            .collect();
        helpers.sort();
        assert_eq!(helpers, want, "frame {index}");
    }
}

/// A phone's clip carries how it is to be displayed (the MP4 track's matrix): OpenCV turns
/// its pictures so, and a user gives hints on what they see. The luma plane would be the
/// picture unturned, so such a stream is read through OpenCV, turned.
#[test]
fn a_clip_displayed_turned_is_read_turned_as_opencv_shows_it() {
    let dir = tempfile::tempdir().unwrap();
    let mut scene = Scene::from_toml_file(&fixtures().join("scenes/moderate.toml")).unwrap();
    (scene.frames, scene.format) = (8, OutputFormat::Mp4);
    (scene.camera.width, scene.camera.height) = (320, 240);
    let upright = render(&scene, dir.path(), |_, _| {}).unwrap().footage;
    // the track header's matrix (after version/flags, times, track id, duration, layer,
    // group, volume) set to a half turn about the picture's centre
    let mut bytes = std::fs::read(&upright).unwrap();
    let tkhd = bytes.windows(4).position(|w| w == b"tkhd").unwrap();
    let times = if bytes[tkhd + 4] == 1 { 32 } else { 20 };
    let matrix = tkhd + 8 + times + 8 + 8;
    let half_turn: [i32; 9] = [-65536, 0, 0, 0, -65536, 0, 320 << 16, 240 << 16, 1 << 30];
    for (k, v) in half_turn.iter().enumerate() {
        bytes[matrix + 4 * k..matrix + 4 * k + 4].copy_from_slice(&v.to_be_bytes());
    }
    let turned = dir.path().join("turned.mp4");
    std::fs::write(&turned, &bytes).unwrap();
    let probe = crate::beamscope()
        .args(["probe".as_ref(), turned.as_os_str()])
        .output()
        .unwrap();
    let info: serde_json::Value = serde_json::from_slice(&probe.stdout).unwrap();
    assert!(
        info["sources"]["grey"].as_str().unwrap().contains("OpenCV"),
        "{info}"
    );
    let png = dir.path().join("frame.png");
    for index in [0, 5] {
        let a = frame_levels(&upright, index, false, &png);
        let b = frame_levels(&turned, index, false, &png);
        // b is a turned half way round
        let worst = a
            .iter()
            .zip(b.iter().rev())
            .map(|(x, y)| x.abs_diff(*y))
            .max();
        assert!(worst <= Some(1), "frame {index}: {worst:?}");
    }
}
