//! Real footage that no renderer made: two tuning forks filmed at 1000 frames/s, H.264 from a
//! consumer camera (fixtures/real/PROVENANCE.md). Each tine is a cantilever from the fork's
//! base. There is no rendered truth; physics and a second, simple method stand in for it:
//! the tine's tip, measured by `extract` with the hints a user gives (the root, a region
//! that stops below the tip weights, a scale and the length), must move at the frequency a
//! column centroid of the tine at the tip's height gives in the same clip, within 0.1 %, and
//! with the same peak-to-peak amplitude within 0.1 px; and that frequency is the fork's.

use beamscope::extract::hints::Hints;
use beamscope::extract::{extract, ExtractOptions};
use beamscope::footage::{self, Pixels};
use beamscope::records::FrameStatus;
use std::f64::consts::TAU;
use std::path::{Path, PathBuf};

fn clip(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/real")
        .join(name)
}

/// The x of the tine's darkness centroid on rows `row − 1 ..= row + 1`, columns `x0..x1`,
/// every frame: the background is the median of the window's three outer columns each side.
fn column_centroid(path: &Path, row: usize, x0: usize, x1: usize) -> Vec<f64> {
    let mut src = footage::open(path).unwrap();
    let (w, frames) = (src.info().width, src.info().frames);
    let mut out = Vec::with_capacity(frames);
    for i in 0..frames {
        let f = src.read_frame(i).unwrap();
        let Pixels::U8(px) = &f.pixels else {
            panic!("8-bit video expected")
        };
        let mean_col = |x: usize| {
            (row - 1..=row + 1)
                .map(|y| px[y * w + x] as f64)
                .sum::<f64>()
                / 3.0
        };
        let cols: Vec<f64> = (x0..x1).map(mean_col).collect();
        let mut edge: Vec<f64> = cols[..3]
            .iter()
            .chain(&cols[cols.len() - 3..])
            .copied()
            .collect();
        edge.sort_by(|a, b| a.total_cmp(b));
        let bg = 0.5 * (edge[2] + edge[3]);
        let (mut sw, mut swx) = (0.0, 0.0);
        for (j, v) in cols.iter().enumerate() {
            let d = (bg - v).max(0.0);
            sw += d;
            swx += d * (x0 + j) as f64;
        }
        out.push(swx / sw);
    }
    out
}

/// The signal less its best quadratic in time (the camera's slow drift).
fn detrended(v: &[f64]) -> Vec<f64> {
    let n = v.len() as f64;
    let t: Vec<f64> = (0..v.len()).map(|i| 2.0 * i as f64 / n - 1.0).collect();
    let mut m = nalgebra::Matrix3::<f64>::zeros();
    let mut b = nalgebra::Vector3::<f64>::zeros();
    for (ti, vi) in t.iter().zip(v) {
        let row = nalgebra::Vector3::new(1.0, *ti, ti * ti);
        m += row * row.transpose();
        b += row * *vi;
    }
    let c = m.lu().solve(&b).unwrap();
    t.iter()
        .zip(v)
        .map(|(ti, vi)| vi - c[0] - c[1] * ti - c[2] * ti * ti)
        .collect()
}

/// The amplitude of the best sine at `f_hz` (least squares, cos and sin together).
fn sine_amplitude(s: &[f64], fs: f64, f_hz: f64) -> f64 {
    let (mut cc, mut ss, mut cs, mut yc, mut ys) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (i, y) in s.iter().enumerate() {
        let ph = TAU * f_hz * i as f64 / fs;
        let (c, sn) = (ph.cos(), ph.sin());
        cc += c * c;
        ss += sn * sn;
        cs += c * sn;
        yc += y * c;
        ys += y * sn;
    }
    let det = cc * ss - cs * cs;
    let a = (yc * ss - ys * cs) / det;
    let b = (ys * cc - yc * cs) / det;
    a.hypot(b)
}

/// The dominant frequency above 5 Hz (the peak of the least-squares sine fit, scanned at
/// 0.02 Hz and refined by golden section) and the peak-to-peak amplitude of that sine.
fn dominant(signal: &[f64], fs: f64) -> (f64, f64) {
    let s = detrended(signal);
    let fit = |f: f64| sine_amplitude(&s, fs, f);
    let mut best = (0.0, 0.0);
    let mut f = 5.0;
    while f < 200.0 {
        let a = fit(f);
        if a > best.1 {
            best = (f, a);
        }
        f += 0.02;
    }
    let (mut lo, mut hi) = (best.0 - 0.02, best.0 + 0.02);
    let g = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..40 {
        let (m1, m2) = (hi - g * (hi - lo), lo + g * (hi - lo));
        if fit(m1) > fit(m2) {
            hi = m2;
        } else {
            lo = m1;
        }
    }
    let f = 0.5 * (lo + hi);
    (f, 2.0 * fit(f))
}

struct Fork {
    clip: &'static str,
    nominal_hz: f64,
    hints: Hints,
    /// The tine's length from the root to the tip measured, px.
    length_px: f64,
    /// The row at that tip's height and the columns around the tine there, for the centroid.
    row: usize,
    columns: (usize, usize),
}

fn check_fork(fork: &Fork) {
    let path = clip(fork.clip);
    let scale = 0.1;
    let opts = ExtractOptions {
        fps: Some(1000.0),
        mm_per_px: Some(scale),
        length_mm: fork.length_px * scale,
        hints: fork.hints.clone(),
        ..Default::default()
    };
    let ex = extract(footage::open(&path).unwrap(), &opts, |_, _| {})
        .unwrap_or_else(|e| panic!("{}: {e}", fork.clip));
    assert!(
        ex.setup.clamp.block.is_none(),
        "the fork's base is not a block"
    );
    let n = ex.frames.len();
    assert_eq!(n, 3336, "{}: every frame", fork.clip);
    let ok = ex
        .frames
        .iter()
        .filter(|r| r.status == FrameStatus::Ok)
        .count();
    assert!(ok * 1000 >= n * 998, "{}: {ok} of {n} frames ok", fork.clip);
    // every frame measured, so the series is whole in time
    let tip_w_px: Vec<f64> = ex
        .frames
        .iter()
        .map(|r| {
            r.tip_w_mm
                .unwrap_or_else(|| panic!("frame {} lost", r.frame))
                / scale
        })
        .collect();
    let (f_tip, pp_tip) = dominant(&tip_w_px, 1000.0);
    let centroid = column_centroid(&path, fork.row, fork.columns.0, fork.columns.1);
    let (f_col, pp_col) = dominant(&centroid, 1000.0);
    eprintln!(
        "{}: tip {f_tip:.4} Hz {pp_tip:.3} px p-p; column centroid {f_col:.4} Hz {pp_col:.3} px p-p",
        fork.clip
    );
    assert!(
        (f_tip / f_col - 1.0).abs() < 1e-3,
        "{}: tip at {f_tip} Hz, centroid at {f_col} Hz",
        fork.clip
    );
    assert!(
        (pp_tip - pp_col).abs() < 0.1,
        "{}: tip {pp_tip} px p-p, centroid {pp_col} px p-p",
        fork.clip
    );
    // and it is the fork's note, to the camera's clock and the fork's tolerance
    assert!(
        (f_tip / fork.nominal_hz - 1.0).abs() < 5e-3,
        "{}: {f_tip} Hz against the fork's {} Hz",
        fork.clip,
        fork.nominal_hz
    );
}

/// The 128 Hz fork: the left tine from the fork's base (y 338) to below its weight, 0.8 px
/// peak to peak. Measured: tip 127.985 Hz, 0.800 px; centroid 127.984 Hz, 0.770 px.
#[test]
fn the_128_hz_forks_tine_moves_at_the_frequency_and_amplitude_a_column_centroid_gives() {
    check_fork(&Fork {
        clip: "fork128_rec1000fps.mp4",
        nominal_hz: 128.0,
        hints: Hints {
            root_px: Some([309.0, 338.0]),
            roi_px: Some([270.0, 141.0, 390.0, 400.0]),
            ..Default::default()
        },
        length_px: 194.0,
        row: 144,
        columns: (303, 330),
    });
}

/// The 32 Hz fork, whose base is below the frame: the root is given on the tine where it
/// enters the picture. Measured: tip 31.971 Hz, 2.562 px; centroid 31.971 Hz, 2.559 px.
#[test]
fn the_32_hz_forks_tine_out_of_its_clamps_view_moves_at_the_centroids_frequency() {
    check_fork(&Fork {
        clip: "fork32_rec1000fps.mp4",
        nominal_hz: 32.0,
        hints: Hints {
            root_px: Some([304.0, 405.0]),
            roi_px: Some([260.0, 131.0, 400.0, 419.0]),
            ..Default::default()
        },
        length_px: 271.0,
        row: 134,
        columns: (290, 312),
    });
}

/// Without hints the fork fails fast and says what it saw and which hint would settle it.
#[test]
fn the_fork_without_hints_fails_fast_naming_the_lines_it_saw_and_the_hint_to_give() {
    let started = std::time::Instant::now();
    let opts = ExtractOptions {
        fps: Some(1000.0),
        ..Default::default()
    };
    let Err(e) = extract(
        footage::open(&clip("fork128_rec1000fps.mp4")).unwrap(),
        &opts,
        |_, _| {},
    ) else {
        panic!("no clamp block in view: setup must not guess")
    };
    let e = e.to_string();
    assert!(e.contains("fork128_rec1000fps.mp4"), "{e}");
    assert!(e.contains("dark line of"), "the candidates: {e}");
    assert!(e.contains("--root"), "the hint: {e}");
    eprintln!("failed in {:.2} s", started.elapsed().as_secs_f64());
}

/// What setup finds on the 128 Hz fork with the hints a user gives, as `setup --json` prints
/// it, the grey decoded as the helper chooses or, with `opencv`, by OpenCV.
fn fork_setup(opencv: bool) -> serde_json::Value {
    let mut command = crate::beamscope();
    if opencv {
        command.env("BEAMSCOPE_VIDEO_DECODER", "opencv");
    }
    let out_png = tempfile::tempdir().unwrap();
    let done = crate::succeeded(
        command
            .arg("setup")
            .arg(clip("fork128_rec1000fps.mp4"))
            .args(["--root", "309,338", "--roi", "270,141,390,400"])
            .args(["--mm-per-px", "0.1", "--length-mm", "19.4", "--json", "-o"])
            .arg(out_png.path().join("setup.png")),
    );
    serde_json::from_slice(&done.stdout).unwrap()
}

/// Regression: the fork's colour H.264 read as its luma plane is 2.7 levels brighter than
/// OpenCV's grey of its BGR (saturated colours clip in BGR, not in luma). That tipped setup
/// at the tine's root, where the dark handle's edge meets it: it took a 21-point piece for
/// the beam, measured no width, kept σ = 1.2 px, on which the 7.5 px tine is two edges, and
/// 3308 of 3336 frames were lost. What setup finds must not hang on a level or two.
#[test]
fn the_forks_setup_is_the_same_whichever_decoder_gives_its_grey() {
    let (luma, opencv) = (fork_setup(false), fork_setup(true));
    let f = |v: &serde_json::Value, key: &str| v["setup"][key].as_f64().unwrap();
    let width = [f(&luma, "line_width_px"), f(&opencv, "line_width_px")];
    assert!(
        (width[0] - 7.5).abs() < 0.3 && (width[1] - 7.5).abs() < 0.3,
        "{width:?}"
    );
    let sigma = [
        luma["sigma_px"].as_f64().unwrap(),
        opencv["sigma_px"].as_f64().unwrap(),
    ];
    assert!((sigma[0] - sigma[1]).abs() < 0.1, "{sigma:?}");
    let roll = |v: &serde_json::Value| v["setup"]["clamp"]["roll_deg"].as_f64().unwrap();
    assert!(
        (roll(&luma) - roll(&opencv)).abs() < 0.5,
        "{} {}",
        roll(&luma),
        roll(&opencv)
    );
    // the line followed up the tine to the region's top edge, 197 px above the root
    let reach = |v: &serde_json::Value| {
        let end = v["centreline_px"]
            .as_array()
            .unwrap()
            .last()
            .unwrap()
            .clone();
        let (x, y) = (end[0].as_f64().unwrap(), end[1].as_f64().unwrap());
        (x - 309.0).hypot(y - 338.0)
    };
    assert!(
        reach(&luma) > 180.0 && reach(&opencv) > 180.0,
        "{} {}",
        reach(&luma),
        reach(&opencv)
    );
}
