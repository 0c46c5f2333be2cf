//! Checks of a written report against the result files it was drawn from: the plotted
//! numbers (each figure's `.data.csv` and the SVG's circles) are the ones in `frf.csv`, the
//! model output and the per-run period files; measured and model curves agree where the
//! physics says they must (same base phase convention); the red circles of the frame
//! figure lie on the beam in the recorded frame; every image and link of `report.html`
//! resolves, checked by the file system and, where Debian's chromium is installed, by a
//! headless browser.

use beamscope::experiment::frf::{read_frf_csv, FrfRow};
use beamscope::experiment::manifest::Manifest;
use beamscope::report::ReportResult;
use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

#[derive(Debug, Clone)]
pub struct Point {
    pub panel: usize,
    pub series: String,
    pub mark: String,
    pub x: f64,
    pub y: f64,
}

pub fn figure_data(out: &Path, name: &str) -> Vec<Point> {
    let path = out.join("figures").join(format!("{name}.data.csv"));
    let mut rdr = csv::Reader::from_path(&path).unwrap_or_else(|e| panic!("{path:?}: {e}"));
    rdr.records()
        .map(|r| {
            let r = r.unwrap();
            Point {
                panel: r[0].parse().unwrap(),
                series: r[1].to_string(),
                mark: r[2].to_string(),
                x: r[4].parse().unwrap(),
                y: r[5].parse().unwrap(),
            }
        })
        .collect()
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * b.abs().max(1e-12)
}

fn columns(path: &Path) -> HashMap<String, Vec<String>> {
    let mut rdr = csv::Reader::from_path(path).unwrap_or_else(|e| panic!("{path:?}: {e}"));
    let header: Vec<String> = rdr.headers().unwrap().iter().map(str::to_string).collect();
    let mut cols: HashMap<String, Vec<String>> =
        header.iter().map(|h| (h.clone(), Vec::new())).collect();
    for rec in rdr.records() {
        let rec = rec.unwrap();
        for (h, v) in header.iter().zip(rec.iter()) {
            cols.get_mut(h).unwrap().push(v.to_string());
        }
    }
    cols
}

fn num(cols: &HashMap<String, Vec<String>>, name: &str) -> Vec<f64> {
    cols[name].iter().map(|s| s.parse().unwrap()).collect()
}

/// Measured circles are exactly the usable runs of frf.csv (their w_d, u_d and lag behind
/// the base, one panel each); model lines are exactly the model file's points, stable ones
/// solid and unstable ones dashed; the SVG has one circle per measured point (plus the
/// legend's).
pub fn check_frequency_response(out: &Path, level: &str) {
    let rows: Vec<FrfRow> = read_frf_csv(&out.join("frf.csv"))
        .unwrap()
        .into_iter()
        .filter(|r| r.level == level && r.usable())
        .collect();
    assert!(!rows.is_empty());
    let pts = figure_data(out, &format!("frf_{level}"));
    let model = columns(&out.join("model").join(format!("{level}.response.csv")));
    let (mf, mstable) = (num(&model, "f_hz"), &model["stable"]);
    for (panel, pick, model_col) in [
        (
            0,
            (|r: &FrfRow| r.w_d_peak.unwrap()) as fn(&FrfRow) -> f64,
            "w_d_peak",
        ),
        (1, |r: &FrfRow| r.u_d_peak.unwrap(), "u_d_peak"),
        (2, |r: &FrfRow| r.w_lag_deg.unwrap(), "w_lag_deg"),
    ] {
        let circles: Vec<&Point> = pts
            .iter()
            .filter(|p| p.panel == panel && p.mark == "circle")
            .collect();
        assert_eq!(circles.len(), rows.len(), "{level} panel {panel}");
        for r in &rows {
            assert!(
                circles
                    .iter()
                    .any(|p| close(p.x, r.f_hz, 1e-9) && close(p.y, pick(r), 1e-8)),
                "{level}: run {} not plotted at ({}, {})",
                r.run,
                r.f_hz,
                pick(r)
            );
        }
        let my = num(&model, model_col);
        let lines: Vec<&Point> = pts
            .iter()
            .filter(|p| p.panel == panel && (p.mark == "line" || p.mark == "dashed"))
            .collect();
        // an error bar of ±1 cycle-to-cycle spread through every run that has one
        let spread_of: fn(&FrfRow) -> Option<f64> = match panel {
            0 => |r| r.w_d_spread,
            1 => |r| r.u_d_spread,
            _ => |r| r.w_lag_spread_deg,
        };
        let bars: Vec<&Point> = pts
            .iter()
            .filter(|p| p.panel == panel && p.mark == "error_bar")
            .collect();
        for r in rows
            .iter()
            .filter(|r| spread_of(r).is_some_and(|s| s > 0.0))
        {
            let (y, sd) = (pick(r), spread_of(r).unwrap());
            for end in [y - sd, y + sd] {
                assert!(
                    bars.iter()
                        .any(|p| close(p.x, r.f_hz, 1e-9) && close(p.y, end, 1e-8)),
                    "{level}: run {} has no error bar end at {end}",
                    r.run
                );
            }
        }
        assert!(!bars.is_empty(), "{level}: no error bars");
        for i in 0..mf.len() {
            let want = if mstable[i] == "true" {
                "line"
            } else {
                "dashed"
            };
            assert!(
                lines
                    .iter()
                    .any(|p| p.mark == want && close(p.x, mf[i], 1e-8) && close(p.y, my[i], 1e-7)),
                "{level}: model point {i} ({}, {}) not drawn {want}",
                mf[i],
                my[i]
            );
        }
        for p in &lines {
            assert!(
                (0..mf.len()).any(|i| close(p.x, mf[i], 1e-8) && close(p.y, my[i], 1e-7)),
                "{level}: a model line point ({}, {}) is not in the model file",
                p.x,
                p.y
            );
        }
    }
    let svg =
        std::fs::read_to_string(out.join("figures").join(format!("frf_{level}.svg"))).unwrap();
    let panels = 3;
    let legend_circles = panels
        * [
            rows.iter().any(|r| r.sweep.as_deref() != Some("down")),
            rows.iter().any(|r| r.sweep.as_deref() == Some("down")),
        ]
        .iter()
        .filter(|&&b| b)
        .count();
    assert_eq!(
        svg.matches("<circle").count(),
        panels * rows.len() + legend_circles
    );
}

fn interpolate_periodic(phase: &[f64], y: &[f64], p: f64) -> f64 {
    let n = phase.len();
    let p = p.rem_euclid(1.0);
    let j = phase.iter().position(|&q| q > p).unwrap_or(n);
    let (a, b) = ((j + n - 1) % n, j % n);
    let (pa, mut pb) = (phase[a], phase[b]);
    let mut pp = p;
    if pb <= pa {
        pb += 1.0;
        if pp < pa {
            pp += 1.0;
        }
    }
    let t = if pb > pa { (pp - pa) / (pb - pa) } else { 0.0 };
    y[a] + t * (y[b] - y[a])
}

/// The tip figure plots the run's period file (divided by L) and the model orbit file, and
/// the two agree: the measured and the model phase conventions are the same.
pub fn check_tip_histories(
    out: &Path,
    level: &str,
    period_csv: &Path,
    length_mm: f64,
) -> (f64, f64) {
    let pts = figure_data(out, &format!("tip_{level}"));
    let period = columns(period_csv);
    let phase = num(&period, "phase_d");
    let model = columns(&out.join("model").join(format!("{level}.peak.tip.csv")));
    let mphase = num(&model, "t_n");
    let mut rms = [0.0; 3];
    for (panel, col, scale, mcol) in [
        (0, "tip_w_mm", length_mm, "tip_w_d"),
        (1, "tip_u_mm", length_mm, "tip_u_d"),
        (2, "tip_rot_deg", 1.0, "tip_rot_deg"),
    ] {
        let want = num(&period, col);
        let measured: Vec<&Point> = pts
            .iter()
            .filter(|p| p.panel == panel && p.series == "measured")
            .collect();
        assert_eq!(measured.len(), want.len());
        for (p, (&ph, &w)) in measured.iter().zip(phase.iter().zip(&want)) {
            assert!(
                close(p.x, ph, 1e-8) && close(p.y, w / scale, 1e-6),
                "{level} {col}"
            );
        }
        let my = num(&model, mcol);
        let drawn: Vec<&Point> = pts
            .iter()
            .filter(|p| p.panel == panel && p.series == "model")
            .collect();
        assert_eq!(drawn.len(), my.len());
        let sq: f64 = phase
            .iter()
            .zip(&want)
            .map(|(&ph, &w)| (w / scale - interpolate_periodic(&mphase, &my, ph)).powi(2))
            .sum();
        rms[panel] = (sq / phase.len() as f64).sqrt();
    }
    // Next to the 0.2 g fold the orbit's phase is very sensitive to the model (N = 4 against
    // the N = 6 it was rendered from moves the fold by a few mHz): 3.0 % L RMS at the
    // manifest's E, 3.3 % at a ring-down's f₁ (2–5·10⁻⁵ from the rendered one). A wrong
    // phase convention (sign, half or quarter period) would give 50–110 % L.
    assert!(
        rms[0] < 0.05,
        "{level}: tip w/L measured against model RMS {}",
        rms[0]
    );
    assert!(
        rms[2] < 4.0,
        "{level}: tip rotation measured against model RMS {} deg",
        rms[2]
    );
    (rms[0], rms[2])
}

fn distance_to_polyline(p: (f64, f64), line: &[(f64, f64)]) -> f64 {
    line.windows(2)
        .map(|w| {
            let (a, b) = (w[0], w[1]);
            let (dx, dy) = (b.0 - a.0, b.1 - a.1);
            let l2 = dx * dx + dy * dy;
            let t = if l2 > 0.0 {
                (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / l2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            ((p.0 - a.0 - t * dx).powi(2) + (p.1 - a.1 - t * dy).powi(2)).sqrt()
        })
        .fold(f64::INFINITY, f64::min)
}

/// Every measured shape of the shapes figure lies on the model's shape of the same phase.
pub fn check_shapes(out: &Path, level: &str) -> f64 {
    let pts = figure_data(out, &format!("shapes_{level}"));
    let mut worst: f64 = 0.0;
    let mut phases = 0;
    let names: Vec<String> = {
        let mut v: Vec<String> = pts
            .iter()
            .filter(|p| p.series.starts_with("t/T"))
            .map(|p| p.series.clone())
            .collect();
        v.dedup();
        v
    };
    for name in &names {
        let model_name = format!("model, {name}");
        let line: Vec<(f64, f64)> = pts
            .iter()
            .filter(|p| p.series == model_name)
            .map(|p| (p.x, p.y))
            .collect();
        assert!(line.len() > 40, "{level}: no model shape for {name}");
        for p in pts.iter().filter(|p| &p.series == name) {
            worst = worst.max(distance_to_polyline((p.x, p.y), &line));
        }
        phases += 1;
    }
    assert_eq!(phases, beamscope::report::figures::SHAPE_PHASES);
    // The chosen model (N = 4, at the calibrated η) differs from the rendered orbit (N = 6)
    // by a few % L at worst next to the 0.2 g fold, where the phase is most sensitive to
    // the model: 0.052 L at the manifest's E, 0.057–0.062 L at a ring-down's f₁ (2–5·10⁻⁵
    // from the rendered one). A wrong phase convention puts shapes a good fraction of L
    // apart (the tip alone 50–110 % L).
    assert!(
        worst < 0.1,
        "{level}: a measured shape point lies {worst} L from the model's"
    );
    worst
}

/// The red circles of the frame figure lie on the dark line of the recorded frame: each
/// is darker than the image 3 px to either side across the line.
pub fn check_frame(out: &Path, level: &str, footage: &Path) -> f64 {
    let pts = figure_data(out, &format!("frame_{level}"));
    let circles: Vec<&Point> = pts
        .iter()
        .filter(|p| p.panel == 0 && p.mark == "circle")
        .collect();
    assert_eq!(circles.len(), 51);
    let frame_index: usize = circles[0]
        .series
        .rsplit("frame ")
        .next()
        .and_then(|s| s.parse().ok())
        .expect("the centreline series names its frame");
    let mut src = beamscope::footage::open(footage).unwrap();
    let frame = src.read_frame(frame_index).unwrap();
    let grey = frame.to_unit_f32();
    let at = |x: f64, y: f64| -> f64 {
        // bilinear
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (fx, fy) = (x - x0 as f64, y - y0 as f64);
        let g = |c: usize, r: usize| {
            grey[r.min(frame.height - 1) * frame.width + c.min(frame.width - 1)] as f64
        };
        (1.0 - fy) * ((1.0 - fx) * g(x0, y0) + fx * g(x0 + 1, y0))
            + fy * ((1.0 - fx) * g(x0, y0 + 1) + fx * g(x0 + 1, y0 + 1))
    };
    let img: Vec<(f64, f64)> = circles.iter().map(|p| (p.x, -p.y)).collect();
    let mut darker = 0;
    let inner = &img[3..img.len() - 1];
    for (i, p) in inner.iter().enumerate() {
        let (a, b) = (img[i + 2], img[i + 4]);
        let (tx, ty) = (b.0 - a.0, b.1 - a.1);
        let n = (tx * tx + ty * ty).sqrt().max(1e-9);
        let (nx, ny) = (-ty / n, tx / n);
        let v = at(p.0, p.1);
        let side = at(p.0 + 3.0 * nx, p.1 + 3.0 * ny).min(at(p.0 - 3.0 * nx, p.1 - 3.0 * ny));
        if v < side {
            darker += 1;
        }
    }
    let fraction = darker as f64 / inner.len() as f64;
    assert!(
        fraction > 0.9,
        "{level}: only {:.0} % of the centreline circles lie on the beam",
        100.0 * fraction
    );
    fraction
}

/// Every `src` and `href` of the page names an existing file; returns them.
/// A relative URL's path back to the file name it encodes, byte for byte.
pub fn percent_decoded(link: &str) -> PathBuf {
    use std::os::unix::ffi::OsStringExt;
    let b = link.as_bytes();
    let (mut out, mut i) = (Vec::new(), 0);
    while i < b.len() {
        if b[i] == b'%' && i + 2 < b.len() {
            out.push(u8::from_str_radix(&link[i + 1..i + 3], 16).expect("a %XX escape"));
            i += 3;
        } else {
            out.push(b[i]);
            i += 1;
        }
    }
    PathBuf::from(std::ffi::OsString::from_vec(out))
}

/// A `file://` URL of an absolute path, every byte but the unreserved ones and `/` escaped.
fn file_url(path: &Path) -> String {
    let mut url = String::from("file://");
    for &b in path.as_os_str().as_encoded_bytes() {
        if b.is_ascii_alphanumeric() || b"-._~/".contains(&b) {
            url.push(b as char);
        } else {
            url.push_str(&format!("%{b:02X}"));
        }
    }
    url
}

pub fn check_links(html: &Path) -> Vec<PathBuf> {
    let page = std::fs::read_to_string(html).unwrap();
    let dir = html.parent().unwrap();
    let mut targets = Vec::new();
    for attr in ["src=\"", "href=\""] {
        for chunk in page.split(attr).skip(1) {
            let link = &chunk[..chunk.find('"').unwrap()];
            let path = dir.join(percent_decoded(link));
            assert!(path.exists(), "report.html links to a missing file {link}");
            targets.push(path);
        }
    }
    targets
}

/// Opens the page in headless chromium with a script that loads every image and fetches
/// every link; `None` when chromium is not installed (test.sh installs it and sets
/// BEAMSCOPE_REQUIRE_CHROMIUM, which makes its absence a failure).
///
/// The script's verdict comes back on the console (chromium's log on stderr), read as it
/// is printed, so that its timeouts are in real time. `--dump-dom` with a virtual-time
/// budget raced the media decoder instead: virtual time jumps to the next timer whenever
/// the page's main thread is idle, so a "10 s" timeout fired as soon as a loaded CI
/// machine was slower to decode a frame than the page was to finish its own work.
pub fn check_in_chromium(html: &Path) -> Option<BrowserCheck> {
    let browser = ["chromium", "chromium-browser", "google-chrome"]
        .into_iter()
        .find(|b| {
            Command::new(b)
                .arg("--version")
                .output()
                .is_ok_and(|o| o.status.success())
        });
    let Some(browser) = browser else {
        assert!(
            std::env::var_os("BEAMSCOPE_REQUIRE_CHROMIUM").is_none(),
            "BEAMSCOPE_REQUIRE_CHROMIUM is set but chromium is not installed"
        );
        eprintln!("chromium not installed: the browser check of report.html is skipped");
        return None;
    };
    let page = std::fs::read_to_string(html).unwrap();
    let probe = r#"<script>
window.addEventListener('load', () => {
  const imgs = [...document.images];
  const badImgs = imgs.filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.getAttribute('src'));
  const links = [...document.querySelectorAll('a[href]')].map(a => a.href);
  const badLinks = [];
  for (const l of links) {
    try {
      const x = new XMLHttpRequest();
      x.open('HEAD', l, false);
      x.send();
      if (!(x.status === 0 || x.status === 200)) badLinks.push(l);
    } catch (e) { badLinks.push(l); }
  }
  // every video must decode a frame (readyState >= 2) that, drawn to a canvas, shows the
  // footage (a spread of grey levels, not a blank)
  const videos = [...document.querySelectorAll('video')];
  const played = videos.map(v => new Promise(done => {
    const src = v.currentSrc || (v.querySelector('source') || {}).src;
    const fail = why => done(src + ': ' + why);
    setTimeout(() => fail('no frame within 30 s (readyState ' + v.readyState + ')'), 30000);
    v.addEventListener('error', () => fail('error ' + (v.error && v.error.message)));
    const check = () => {
      try {
        const c = document.createElement('canvas');
        c.width = v.videoWidth; c.height = v.videoHeight;
        const g = c.getContext('2d');
        g.drawImage(v, 0, 0);
        const d = g.getImageData(0, 0, c.width, c.height).data;
        let lo = 255, hi = 0;
        for (let i = 0; i < d.length; i += 4) { lo = Math.min(lo, d[i + 1]); hi = Math.max(hi, d[i + 1]); }
        hi - lo > 60 ? done(null) : fail('a blank frame (grey ' + lo + ' to ' + hi + ')');
      } catch (e) { fail('canvas: ' + e); }
    };
    // loaded afresh, whole: headless chromium paints no frame of a video preloaded for its
    // metadata only
    v.addEventListener('loadeddata', check, { once: true });
    v.preload = 'auto';
    v.load();
  }));
  Promise.all(played).then(results => {
    const badVideos = results.filter(r => r !== null);
    const tags = new Set(), attrs = new Set();
    for (const e of document.querySelectorAll('*')) {
      if (e.tagName === 'SCRIPT' && e.textContent.includes('beamscope-check')) continue;
      tags.add(e.tagName.toLowerCase());
      for (const a of e.attributes) attrs.add(a.name);
    }
    console.log('beamscope-check: tags=' + JSON.stringify([...tags].sort()) + ' attributes=' + JSON.stringify([...attrs].sort()) + ' images=' + imgs.length + ' links=' + links.length + ' videos=' + videos.length + ' bad_images=' + JSON.stringify(badImgs) + ' bad_links=' + JSON.stringify(badLinks) + ' bad_videos=' + JSON.stringify(badVideos) + ' end');
  });
});
</script></body>"#;
    let check = html.with_file_name("report.check.html");
    std::fs::write(&check, page.replace("</body>", probe)).unwrap();
    let profile = tempfile::tempdir().unwrap();
    let mut chromium = Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--allow-file-access-from-files",
            "--autoplay-policy=no-user-gesture-required",
            "--enable-logging=stderr",
            "--v=0",
        ])
        .arg(format!("--user-data-dir={}", profile.path().display()))
        .arg(file_url(&check.canonicalize().unwrap()))
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = chromium.stderr.take().unwrap();
    let (sender, verdict) = std::sync::mpsc::channel();
    let reader = std::thread::spawn(move || {
        let mut log = Vec::new();
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if let Some(found) = line.split("beamscope-check: ").nth(1) {
                let found = found.split(" end").next().unwrap_or(found).to_string();
                let _ = sender.send(found);
            }
            log.push(line);
        }
        log
    });
    // every video has 30 s of its own; the page's images, links and start take the rest
    let result = verdict.recv_timeout(std::time::Duration::from_secs(120));
    let _ = chromium.kill();
    let _ = chromium.wait();
    let log = reader.join().unwrap_or_default();
    let _ = std::fs::remove_file(&check);
    let line = result.unwrap_or_else(|_| {
        panic!(
            "no check result from chromium within 120 s: {}",
            log.join("\n")
        )
    });
    assert!(
        line.contains("bad_images=[]"),
        "images that did not load: {line}"
    );
    assert!(
        line.contains("bad_links=[]"),
        "links that did not resolve: {line}"
    );
    assert!(
        line.contains("bad_videos=[]"),
        "videos the browser did not play: {line}"
    );
    let count = |key: &str| -> usize {
        line.split(key)
            .nth(1)
            .and_then(|s| s.split(' ').next())
            .and_then(|s| s.parse().ok())
            .unwrap()
    };
    let names = |key: &str| -> Vec<String> {
        let list = line
            .split(key)
            .nth(1)
            .and_then(|s| s.split(' ').next())
            .unwrap();
        serde_json::from_str(list).unwrap()
    };
    Some(BrowserCheck {
        images: count("images="),
        links: count("links="),
        videos: count("videos="),
        tags: names("tags="),
        attributes: names("attributes="),
    })
}

/// What the browser found in a page: how many images, links and videos (each of which
/// loaded), and every element and attribute name in its document.
pub struct BrowserCheck {
    pub images: usize,
    pub links: usize,
    pub videos: usize,
    pub tags: Vec<String>,
    pub attributes: Vec<String>,
}

/// All of the above for a report of the rendered CI experiment.
pub fn check_report(out: &Path, manifest: &Manifest, report: &ReportResult) {
    assert!(report.problems.is_empty(), "{:?}", report.problems);
    let names: Vec<&str> = report.figures.iter().map(|f| f.name.as_str()).collect();
    for want in [
        "frf_0.2g",
        "frf_0.5g",
        "shapes_0.2g",
        "shapes_0.5g",
        "tip_0.2g",
        "tip_0.5g",
        "frame_0.2g",
        "frame_0.5g",
        "fig11_exact_vs_third_order",
        "fig12_convergence_in_modes",
    ] {
        assert!(
            names.contains(&want),
            "figure {want} missing from {names:?}"
        );
    }
    // the developers' benchmark charts are not the user's business
    assert!(!names.iter().any(|n| n.starts_with("bench_")), "{names:?}");
    for f in &report.figures {
        let png = image::open(&f.png).unwrap();
        assert!(png.width() > 400 && png.height() > 300);
        let svg = std::fs::read_to_string(&f.svg).unwrap();
        assert!(
            svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"),
            "{}",
            f.name
        );
    }
    let cal: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("calibration.json")).unwrap())
            .unwrap();
    let length_mm = manifest.beam.length_m * 1e3;
    for level in &manifest.levels {
        check_frequency_response(out, &level.name);
        let orbit = cal["model_responses"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["level"] == level.name.as_str())
            .unwrap()["peak_orbit"]
            .clone();
        let run_id = orbit["run"].as_str().unwrap();
        let run = level.runs.iter().find(|r| r.id == run_id).unwrap();
        let stem = run
            .footage
            .file_stem()
            .unwrap()
            .to_string_lossy()
            .to_string();
        let period = out
            .join("runs")
            .join(&level.name)
            .join(format!("{stem}.period.csv"));
        let (w_rms, rot_rms) = check_tip_histories(out, &level.name, &period, length_mm);
        let shape_worst = check_shapes(out, &level.name);
        let on_beam = check_frame(out, &level.name, &run.footage);
        eprintln!(
            "report {}: tip w/L RMS vs model {w_rms:.4}, rotation {rot_rms:.2} deg; shapes within {shape_worst:.4} L; {:.0} % of centreline circles on the beam",
            level.name,
            100.0 * on_beam
        );
    }
    let links = check_links(&report.html);
    let page = std::fs::read_to_string(&report.html).unwrap();
    assert_eq!(page.matches("<img ").count(), report.figures.len());
    for v in &report.overlays {
        assert!(links.contains(v), "overlay {v:?} not linked");
    }
    // every run's setup image: the setup frame at its size with the legend beneath, linked
    for level in &manifest.levels {
        for run in &level.runs {
            let stem = run.footage.file_stem().unwrap().to_string_lossy();
            let png = out
                .join("runs")
                .join(&level.name)
                .join(format!("{stem}.setup.png"));
            let img = image::open(&png).unwrap_or_else(|e| panic!("{}: {e}", png.display()));
            let width = beamscope::footage::open(&run.footage).unwrap().info().width;
            assert_eq!(img.width() as usize, width, "{}", png.display());
            assert!(
                links.iter().any(|l| l.ends_with(png.file_name().unwrap())),
                "{} not linked",
                png.display()
            );
        }
    }
    if let Some(BrowserCheck {
        images,
        links: links_seen,
        videos,
        ..
    }) = check_in_chromium(&report.html)
    {
        assert_eq!(videos, report.overlays.len(), "every overlay is embedded");
        assert_eq!(images, report.figures.len());
        assert_eq!(links_seen, page.matches("<a href=").count());
        eprintln!("chromium: {images} images loaded, {links_seen} links resolved");
    }
}
