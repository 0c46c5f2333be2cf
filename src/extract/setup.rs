//! Setup: what the first frames say about the scene, before any frame is tracked.
//!
//! One frame gives the line's polarity (dark on bright, or bright on dark), the beam (the
//! longest connected line of the full-frame ridge detector, [`super::ridge`]), the clamp
//! block at one of its ends ([`super::clamp`]), the line's strength over the noise and its
//! imaged width. [`choose_method`] then settles the method and the detector scale that
//! `auto` stands for, redoing the setup at a wider scale where the beam images as a band.

use super::clamp::{ClampError, ClampGeometry};
use super::hints::Hints;
use super::image::{self, Image, Kernels};
use super::ridge::{self, Polarity};
use super::{median, ExtractError, ExtractOptions, Method, Setup};
use crate::footage::FrameSource;
use std::collections::VecDeque;

/// What the method choice settled: the setup at the chosen scale, the method that will
/// measure the frames and why.
pub struct Chosen {
    pub setup: Setup,
    pub kernels: Kernels,
    pub method_used: Method,
    pub method_note: String,
}

/// Below this line SNR the ridge tracker loses the line (moderate scene, 10 DN of read
/// noise: 28 px off), while canny's whole-frame edges still measure it to 0.2 px
/// (bench/boundaries.json); above it ridge is the more exact by several times.
const AUTO_CANNY_BELOW_SNR: f64 = 5.0;

/// Setup on the first of the first five frames with a beam and a clamp, and the method.
/// `auto` tries larger scales where the default finds none (a beam imaged as a wide band
/// shows the default two edges).
pub fn choose_method(
    src: &mut dyn FrameSource,
    opts: &ExtractOptions,
    path: &str,
) -> Result<Chosen, ExtractError> {
    let frames = src.info().frames;
    let first = opts.hints.frames.map_or(0, |f| f[0]);
    let last = opts.hints.frames.map_or(frames, |f| f[1].min(frames));
    let scales: Vec<f64> = if opts.method == Method::Auto {
        [opts.sigma_px, 2.5 * opts.sigma_px, 4.0 * opts.sigma_px]
            .into_iter()
            .map(|s| s.min(image::MAX_SIGMA_PX))
            .collect()
    } else {
        vec![opts.sigma_px]
    };
    let mut setup_result = None;
    let mut first_failure: Option<SetupFailure> = None;
    let mut k = Kernels::new(opts.sigma_px);
    'scales: for &sigma in &scales {
        k = Kernels::new(sigma);
        for i in first..last.min(first + 5) {
            let frame = src.read_frame(i)?;
            let img = Image::from_frame(&frame);
            match setup(&img, &k, i, path, &opts.hints) {
                Ok(s) => {
                    setup_result = Some(s);
                    break 'scales;
                }
                Err(f) => {
                    // a frame with lines in it says what the next frames would: only a
                    // blank or broken first frame is worth passing over
                    let seen_lines = !f.candidates.is_empty();
                    // the first scale's failure is the one worth reporting
                    if first_failure.is_none() {
                        first_failure = Some(f);
                    }
                    if seen_lines {
                        continue 'scales;
                    }
                }
            }
        }
    }
    let Some(mut su) = setup_result else {
        return Err(explain(
            first_failure,
            path,
            first..last.min(first + 5),
            &opts.hints,
        ));
    };
    // `auto`: the ridge detector sees a bar of width W as one line only when σ ≥ W/(2√3);
    // a beam imaged wider than the default scale allows gets a larger σ (and the setup is
    // redone with it). Canny is chosen only for a line too faint for the ridge tracker:
    // everywhere else it is several times less exact and slower (bench/extract.json).
    let mut sigma_px = k.sigma;
    let needed = 1.15 * su.line_width_px / (2.0 * 3f64.sqrt());
    let line_snr = su.beam_strength / su.strength_noise;
    let mut method_used = match opts.method {
        Method::Canny => Method::Canny,
        _ => Method::Ridge,
    };
    let method_note = match opts.method {
        Method::Auto if line_snr < AUTO_CANNY_BELOW_SNR => {
            method_used = Method::Canny;
            format!(
                "auto chose canny: the line's signal-to-noise ratio is {line_snr:.1}, below {AUTO_CANNY_BELOW_SNR}, where the ridge tracker loses the line and canny still measures it to about 0.2 px"
            )
        }
        Method::Ridge => "ridge: Steger line detector tracked along predicted normals".to_string(),
        Method::Canny => "canny: OpenCV Canny edges (Gaussian-derivative gradients), the line's two edges paired into midpoints, every frame anew".to_string(),
        Method::Auto if needed > sigma_px => {
            // A wide band measured at too small a scale reads narrower than it is (the
            // points sit at its edges): widen until the scale covers the width it measures.
            let frame = src.read_frame(su.frame)?;
            let img = Image::from_frame(&frame);
            let mut needed = needed;
            // the same beam at a larger scale: its polarity does not change with the
            // scale. Left free, the fork's clip (no hints) swapped a dark line from a
            // spurious block for a bright one 270 px away.
            let same_beam = Hints {
                polarity: Some(su.polarity),
                ..opts.hints.clone()
            };
            for _ in 0..3 {
                if needed <= 1.02 * sigma_px || sigma_px >= image::MAX_SIGMA_PX {
                    break;
                }
                sigma_px = needed.min(image::MAX_SIGMA_PX);
                k = Kernels::new(sigma_px);
                let at = su.frame..su.frame + 1;
                su = setup(&img, &k, su.frame, path, &same_beam)
                    .map_err(|f| explain(Some(f), path, at, &opts.hints))?;
                needed = 1.15 * su.line_width_px / (2.0 * 3f64.sqrt());
            }
            format!(
                "auto chose ridge at sigma = {sigma_px:.2} px: the beam images as a band {:.1} px wide (full width at half depth), too wide for the default sigma = {:.2} px to see as one line",
                su.line_width_px, opts.sigma_px
            )
        }
        Method::Auto if sigma_px > opts.sigma_px => format!(
            "auto chose ridge at sigma = {sigma_px:.2} px: no beam with a clamp was found at the default sigma = {:.2} px, and the beam images as a band {:.1} px wide (full width at half depth), which this scale sees as one line",
            opts.sigma_px, su.line_width_px
        ),
        Method::Auto => format!(
            "auto chose ridge at sigma = {sigma_px:.2} px: the beam images as a line {:.1} px wide (full width at half depth), which the ridge detector is built for; canny measured several times less exact on such lines",
            su.line_width_px
        ),
    };
    su.defective_pixels = stuck_pixels(src, su.frame, last)?;
    Ok(Chosen {
        setup: su,
        kernels: k,
        method_used,
        method_note,
    })
}

/// Setup frames that confirm a pixel is stuck: it departs from its neighbours in each.
const DEFECT_FRAMES: usize = 5;

/// The sensor's stuck pixels in the setup frame and the next few (the setup has read them
/// already; a video's are in its decoder's prefix).
fn stuck_pixels(
    src: &mut dyn FrameSource,
    from: usize,
    last: usize,
) -> Result<Vec<[u32; 2]>, ExtractError> {
    let mut frames = Vec::new();
    for i in from..last.min(from + DEFECT_FRAMES).max(from + 1) {
        match src.read_frame(i) {
            Ok(f) => frames.push(f),
            // a stream shorter than its estimate: the frames there are
            Err(crate::footage::FootageError::EndOfStream { .. }) if !frames.is_empty() => break,
            Err(e) => return Err(e.into()),
        }
    }
    let images: Vec<Image> = frames.iter().map(Image::from_frame).collect();
    Ok(super::defects::find(&images))
}

/// The error for a setup that found no beam: what was looked for, the lines found
/// instead, and the hint that would settle it.
fn explain(
    failure: Option<SetupFailure>,
    path: &str,
    frames: std::ops::Range<usize>,
    hints: &Hints,
) -> ExtractError {
    let Some(SetupFailure { error, candidates }) = failure else {
        return ExtractError::NoBeam(path.into(), "the footage has no frames to set up on".into());
    };
    let found = if candidates.is_empty() {
        "no line of either polarity was found (a blank, saturated or featureless frame?)"
            .to_string()
    } else {
        let list: Vec<String> = candidates.iter().take(4).map(|c| c.to_string()).collect();
        format!("the longest lines found: {}", list.join("; "))
    };
    let advice = if hints.root_px.is_some() {
        "check the root (--root X,Y) lies on the beam where it leaves the clamp; --polarity and --sigma-px settle a faint or wide line"
    } else {
        "give the root (--root X,Y, where the beam leaves the clamp) to take the line there as the beam; --roi X0,Y0,X1,Y1 and --polarity dark|bright narrow the search; `beamscope setup` shows what was found"
    };
    let frames = format!("frames {}..{}", frames.start, frames.end);
    match error {
        ExtractError::NoBeam(p, why) => {
            let looked = if why.is_empty() {
                format!("a line of at least {MIN_BEAM_POINTS} px with a clamp block at one end")
            } else {
                why
            };
            ExtractError::NoBeam(
                p,
                format!("in {frames}: looked for {looked}; {found}. To settle it: {advice}"),
            )
        }
        ExtractError::Clamp(e, p) => ExtractError::Clamp(
            ClampError::NotFound(format!(
                "{} (in {frames}; {found}). If the clamp is out of view or is not a block: {advice}",
                match e {
                    ClampError::NotFound(m) => m,
                }
            )),
            p,
        ),
        e => e,
    }
}

fn union_find_components(map: &ridge::PointMap) -> Vec<Vec<usize>> {
    let n = map.points.len();
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    // Points within LINK_PX are linked, not only pixel neighbours: a thin, faint line
    // leaves gaps of a pixel or two where it crosses pixel boundaries.
    for i in 0..n {
        for j in map.near(map.points[i].p, LINK_PX) {
            let (ra, rb) = (find(&mut parent, i), find(&mut parent, j));
            if ra != rb {
                parent[ra] = rb;
            }
        }
    }
    let mut groups: std::collections::HashMap<usize, Vec<usize>> = std::collections::HashMap::new();
    for i in 0..n {
        let r = find(&mut parent, i);
        groups.entry(r).or_default().push(i);
    }
    groups.into_values().collect()
}

/// Largest gap bridged between detected points of one line, px.
const LINK_PX: f64 = 3.5;

/// Geodesic end points of a component: farthest from an arbitrary point, then farthest
/// from that, along links between points within `LINK_PX`.
fn component_ends(map: &ridge::PointMap, comp: &[usize]) -> ([f64; 2], [f64; 2]) {
    let set: std::collections::HashSet<usize> = comp.iter().copied().collect();
    let bfs = |start: usize| -> usize {
        let mut seen = std::collections::HashSet::new();
        let mut q = VecDeque::new();
        q.push_back(start);
        seen.insert(start);
        let mut last = start;
        while let Some(i) = q.pop_front() {
            last = i;
            for j in map.near(map.points[i].p, LINK_PX) {
                if set.contains(&j) && seen.insert(j) {
                    q.push_back(j);
                }
            }
        }
        last
    };
    let a = bfs(comp[0]);
    let b = bfs(a);
    (map.points[a].p, map.points[b].p)
}

/// More line points than one pixel in this many means the noise threshold let the image's
/// texture through: a beam, even bent across the frame, is a few thousand points.
const NOISE_FREE_POINTS_PER_PIXEL: usize = 50;

/// The threshold of noise-free footage, as a fraction of its strongest line responses (the
/// 99.9th percentile of the points found, where the beam and the clamp's edges lie).
const FLOOR_OF_STRONGEST: f64 = 0.15;

/// A line setup found that was not taken as the beam, for the error that explains why no
/// beam was found.
#[derive(Debug, Clone)]
pub struct Candidate {
    pub polarity: Polarity,
    /// Detected points along it (about one a pixel).
    pub points: usize,
    pub ends: [[f64; 2]; 2],
}

impl std::fmt::Display for Candidate {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let [a, b] = self.ends;
        write!(
            f,
            "a {} line of {} points from ({:.0}, {:.0}) to ({:.0}, {:.0})",
            match self.polarity {
                Polarity::Dark => "dark",
                Polarity::Bright => "bright",
            },
            self.points,
            a[0],
            a[1],
            b[0],
            b[1]
        )
    }
}

/// Why one frame gave no setup: the error, and the lines seen on the way.
pub struct SetupFailure {
    pub error: ExtractError,
    pub candidates: Vec<Candidate>,
}

/// Fewest points of a line taken as a beam.
const MIN_BEAM_POINTS: usize = 40;

/// Finds the beam, its polarity and the clamp in one frame, with the hints given.
pub fn setup(
    img: &Image,
    k: &Kernels,
    frame: usize,
    path: &str,
    hints: &Hints,
) -> Result<Setup, SetupFailure> {
    // a strict noise threshold first; dim, noisy footage needs a lower one
    let mut last = ExtractError::NoBeam(path.into(), String::new());
    let mut candidates = Vec::new();
    for k_mad in [10.0, 7.0, 5.0] {
        match setup_at(img, k, frame, path, k_mad, hints) {
            Ok(s) => return Ok(s),
            Err(f) => {
                if !matches!(last, ExtractError::Clamp(..)) {
                    last = f.error
                }
                if candidates.is_empty() {
                    candidates = f.candidates;
                }
            }
        }
    }
    Err(SetupFailure {
        error: last,
        candidates,
    })
}

fn setup_at(
    img: &Image,
    k: &Kernels,
    frame: usize,
    path: &str,
    k_mad: f64,
    hints: &Hints,
) -> Result<Setup, SetupFailure> {
    // backlit (dark) beams are the common case: a long dark line with a clamp at one end
    // settles it without running the detector for the other polarity
    let mut best: Option<(usize, Setup)> = None;
    let mut last_err = ExtractError::NoBeam(path.into(), String::new());
    let mut candidates = Vec::new();
    let polarities = match hints.polarity {
        Some(p) => vec![p],
        None => vec![Polarity::Dark, Polarity::Bright],
    };
    for pol in polarities {
        let (map, comps) = lines(img, k, k_mad, pol, hints);
        // a line of a few points is noise, not a candidate worth naming
        candidates.extend(comps.iter().filter(|c| c.len() >= 10).take(3).map(|c| {
            let (a, b) = component_ends(&map, c);
            Candidate {
                polarity: pol,
                points: c.len(),
                ends: [a, b],
            }
        }));
        match setup_polarity(img, k, frame, path, pol, hints, &map, &comps) {
            Ok((len, s)) if len >= 150 => return Ok(s),
            Ok((len, s)) => {
                if best.as_ref().map(|b| len > b.0).unwrap_or(true) {
                    best = Some((len, s));
                }
            }
            // a clamp problem says more than "no line" from the other polarity
            Err(e) => {
                if !matches!(last_err, ExtractError::Clamp(..)) {
                    last_err = e
                }
            }
        }
    }
    candidates.sort_by_key(|c| std::cmp::Reverse(c.points));
    best.map(|b| b.1).ok_or(SetupFailure {
        error: last_err,
        candidates,
    })
}

/// One polarity's line points in the region of interest, and their connected lines,
/// longest first.
fn lines(
    img: &Image,
    k: &Kernels,
    k_mad: f64,
    pol: Polarity,
    hints: &Hints,
) -> (ridge::PointMap, Vec<Vec<usize>>) {
    let keep = |x: usize, y: usize| hints.in_roi(x as f64, y as f64);
    let mut map = ridge::detect_all_mad(img, k, pol, None, k_mad, keep);
    let area = match hints.roi_px {
        Some(r) => ((r[2] - r[0]) * (r[3] - r[1])).max(1.0) as usize,
        None => img.width * img.height,
    };
    if map.points.len() * NOISE_FREE_POINTS_PER_PIXEL > area {
        // Footage without pixel noise (video whose quantiser smoothed it away) has a noise
        // threshold near zero, and its block edges all pass as lines, merging with the beam
        // into one blob: a fraction of the strongest responses sets the threshold instead.
        let mut s: Vec<f64> = map.points.iter().map(|p| p.strength).collect();
        s.sort_by(|a, b| a.total_cmp(b));
        let strongest = s[(s.len() * 999 / 1000).min(s.len() - 1)];
        map = ridge::detect_all(img, k, pol, Some(FLOOR_OF_STRONGEST * strongest), keep);
    }
    let mut comps = union_find_components(&map);
    comps.sort_by_key(|c| std::cmp::Reverse(c.len()));
    (map, comps)
}

/// The line nearest a given root, within this distance, px, is the beam.
const ROOT_HINT_REACH_PX: f64 = 20.0;
/// ... or within this distance where the line's nearest point lies on the mount's axis
/// from the root (within [`ROOT_AXIS_CORRIDOR_PX`] of it): a faint strip whose first
/// pixels cross a backdrop's bright folds breaks into short pieces there (on the folded
/// clamp-out-of-view scene the line began 35 px up the axis).
const ROOT_HINT_AXIAL_REACH_PX: f64 = 45.0;
const ROOT_AXIS_CORRIDOR_PX: f64 = 6.0;

#[allow(clippy::too_many_arguments)]
fn setup_polarity(
    img: &Image,
    k: &Kernels,
    frame: usize,
    path: &str,
    pol: Polarity,
    hints: &Hints,
    map: &ridge::PointMap,
    comps: &[Vec<usize>],
) -> Result<(usize, Setup), ExtractError> {
    let no_beam = |why: String| ExtractError::NoBeam(path.into(), why);
    let (comp, clamp) = match hints.root_px {
        Some(root) => {
            let mount = mount_at_root(img, map, root, hints);
            // The line that leaves the root along the mount's axis: nearest the root and a
            // point 40 px up that axis. The nearest to the root alone, the first rule, took
            // a fork's handle edge that meets the tine at its root.
            let up = [
                root[0] + 40.0 * mount.axis[0],
                root[1] + 40.0 * mount.axis[1],
            ];
            let distance_to = |c: &[usize], q: [f64; 2]| {
                c.iter()
                    .map(|&i| {
                        let p = map.points[i].p;
                        (p[0] - q[0]).hypot(p[1] - q[1])
                    })
                    .fold(f64::INFINITY, f64::min)
            };
            // how far the line's nearest point to the root lies, and whether on the axis
            let reach = |c: &[usize]| {
                let nearest = c.iter().map(|&i| map.points[i].p).min_by(|a, b| {
                    let d = |p: [f64; 2]| (p[0] - root[0]).hypot(p[1] - root[1]);
                    d(*a).total_cmp(&d(*b))
                })?;
                let (dx, dy) = (nearest[0] - root[0], nearest[1] - root[1]);
                let along = dx * mount.axis[0] + dy * mount.axis[1];
                let off_axis = (dy * mount.axis[0] - dx * mount.axis[1]).abs();
                let d = dx.hypot(dy);
                let on_axis = along > 0.0 && off_axis <= ROOT_AXIS_CORRIDOR_PX;
                (d <= ROOT_HINT_REACH_PX || (on_axis && d <= ROOT_HINT_AXIAL_REACH_PX)).then_some(d)
            };
            let near = comps
                .iter()
                .filter(|c| c.len() >= MIN_BEAM_POINTS / 2)
                .filter_map(|c| Some((reach(c)?, c)))
                .min_by(|a, b| {
                    (a.0 + distance_to(a.1, up)).total_cmp(&(b.0 + distance_to(b.1, up)))
                });
            let Some((_, comp)) = near else {
                return Err(no_beam(format!(
                    "no line within {ROOT_HINT_REACH_PX} px of the root given at ({:.0}, {:.0}), nor within {ROOT_HINT_AXIAL_REACH_PX} px up its axis",
                    root[0], root[1]
                )));
            };
            (comp, mount)
        }
        None => {
            // the longest line with a block at one end: a longer line without one (a
            // ruler's edge, a cable, a fork's other tine) is clutter
            let mut first_err = None;
            let mut found = None;
            for comp in comps.iter().take(3).filter(|c| c.len() >= MIN_BEAM_POINTS) {
                match block_at_either_end(img, map, comp) {
                    Ok(clamp) => {
                        found = Some((comp, clamp));
                        break;
                    }
                    Err(e) => {
                        first_err.get_or_insert(e);
                    }
                }
            }
            match (found, first_err) {
                (Some(f), _) => f,
                (None, Some(e)) => return Err(ExtractError::Clamp(e, path.into())),
                (None, None) => return Err(no_beam(String::new())),
            }
        }
    };
    let mut clamp = clamp;
    if let Some(a) = hints.axis_unit() {
        clamp.set_direction(a);
    }
    let (mut line_width_px, depth) = line_width_and_depth(img, pol, map, comp, clamp.root);
    if depth.is_finite() {
        clamp.judge_backdrop_at_root(img, depth as f32);
    }
    let mut strengths: Vec<f64> = comp.iter().map(|&i| map.points[i].strength).collect();
    let beam_strength = median(&mut strengths).max(1e-6);
    // `median` sorted them
    let beam_strength_faint = strengths
        .get(strengths.len() / 10)
        .copied()
        .unwrap_or(beam_strength)
        .max(1e-6);
    if line_width_px.is_nan() && hints.root_px.is_some() {
        // The line found at the root is a short piece (a wide band with a highlight down
        // its middle splits, at a small scale, into two lines that break near a junction):
        // across the axis the band itself is still measured, and sets the scale.
        line_width_px = line_width_along(img, pol, clamp.root, clamp.axis);
    }
    Ok((
        comp.len(),
        Setup {
            frame,
            polarity: pol,
            clamp,
            strength_noise: strength_noise(img, k, pol),
            beam_strength,
            beam_strength_faint,
            line_width_px,
            defective_pixels: Vec::new(),
        },
    ))
}

/// The mount at a root the user gave: the block there if one is found within a few pixels
/// of it, else the root itself, fixed. The axis is the hint's, else the block's, else the
/// line's direction over its first 60 px from the root.
fn mount_at_root(
    img: &Image,
    map: &ridge::PointMap,
    root: [f64; 2],
    hints: &Hints,
) -> ClampGeometry {
    let guess = hints
        .axis_unit()
        .unwrap_or_else(|| longest_line_from(map, root));
    let chain = map.walk(root, guess, 4.0, 60.0);
    let axis = hints.axis_unit().unwrap_or_else(|| {
        super::clamp::line_direction(&chain)
            .map(|d| {
                if d[0] * guess[0] + d[1] * guess[1] < 0.0 {
                    [-d[0], -d[1]]
                } else {
                    d
                }
            })
            .unwrap_or(guess)
    });
    if chain.len() >= 8 {
        if let Ok(g) = ClampGeometry::find(img, root, [-axis[0], -axis[1]], &chain[1..]) {
            if (g.root[0] - root[0]).hypot(g.root[1] - root[1]) <= 8.0 {
                return g;
            }
        }
    }
    ClampGeometry::fixed(root, axis)
}

/// The direction from `root` in which the longest line leaves it: the beam is the longest
/// line that starts at its root. The centroid of the line points around the root, the
/// first rule, sat at a junction (a fork's tine meeting its stem and the dark handle) where
/// the handle's edge pulled it 40° off; one grey level of difference between two decoders
/// of the same clip tipped it between the tine and the edge.
fn longest_line_from(map: &ridge::PointMap, root: [f64; 2]) -> [f64; 2] {
    let unit = |d: [f64; 2]| {
        let l = d[0].hypot(d[1]);
        (l > 0.5).then(|| [d[0] / l, d[1] / l])
    };
    let near: Vec<[f64; 2]> = map
        .near(root, 12.0)
        .iter()
        .map(|&i| map.points[i].p)
        .collect();
    let (sx, sy) = near
        .iter()
        .fold((0.0, 0.0), |a, p| (a.0 + p[0], a.1 + p[1]));
    let n = near.len().max(1) as f64;
    let centroid = unit([sx / n - root[0], sy / n - root[1]]);
    // the centroid's direction first, so that it wins a tie; then one direction per 15°
    // towards the points around the root
    let mut guesses: Vec<[f64; 2]> = centroid.into_iter().collect();
    for p in &near {
        if let Some(d) = unit([p[0] - root[0], p[1] - root[1]]) {
            if guesses.iter().all(|g| g[0] * d[0] + g[1] * d[1] < 0.966) {
                guesses.push(d);
            }
        }
    }
    let reach = |d: [f64; 2]| {
        let chain = map.walk(root, d, 4.0, 400.0);
        chain
            .windows(2)
            .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
            .sum::<f64>()
    };
    let mut best: Option<([f64; 2], f64)> = None;
    for g in guesses {
        let r = reach(g);
        if best.is_none_or(|b| r > b.1 + 1.0) {
            best = Some((g, r));
        }
    }
    best.map_or([0.0, -1.0], |b| b.0)
}

/// Least cosine between a block's axis and the line leaving it (35°): the first 12 line
/// points from the block bend little even at the largest tip rotations, where the beam's
/// slope at the clamp is still zero.
const MIN_AXIS_ALONG_LINE_COS: f64 = 0.82;

/// The clamp block at whichever end of the beam has one; where both ends have one (a tip
/// mass or a marker at the free end), the wider: a clamp holds the strip across its whole
/// width and more, a mass rides on it. (The more contrasted, the first rule, took a mass
/// as dark as the beam for the clamp and measured everything from the tip.)
fn block_at_either_end(
    img: &Image,
    map: &ridge::PointMap,
    comp: &[usize],
) -> Result<ClampGeometry, ClampError> {
    let (e1, e2) = component_ends(map, comp);
    let mut errors = Vec::new();
    let mut found: Option<(f64, ClampGeometry)> = None;
    for (end, other) in [(e1, e2), (e2, e1)] {
        // the beam's local direction at this end, from the points within 6 px of it (the
        // direction to the other end can be far off on a strongly bent beam)
        let near = map.near(end, 6.0);
        let (cx, cy) = near.iter().fold((0.0, 0.0), |a, &i| {
            (a.0 + map.points[i].p[0], a.1 + map.points[i].p[1])
        });
        let cnt = near.len().max(1) as f64;
        let mut dir0 = [cx / cnt - end[0], cy / cnt - end[1]];
        if dir0[0].hypot(dir0[1]) < 0.5 {
            dir0 = [other[0] - end[0], other[1] - end[1]];
        }
        let l = (dir0[0] * dir0[0] + dir0[1] * dir0[1]).sqrt();
        let mut chain = map.walk(end, [dir0[0] / l, dir0[1] / l], 4.0, 60.0);
        if chain.len() < 8 {
            // A block's face within 6 px of the end pulls those points' centroid across
            // the beam: ridge at σ 0.8 px on the moderate scene's 2.4 px line walked one
            // point from the clamp end that way and took the free end for the root. The
            // direction to the other end is coarse but never across the beam.
            let d = [other[0] - end[0], other[1] - end[1]];
            let l = d[0].hypot(d[1]).max(1e-9);
            chain = map.walk(end, [d[0] / l, d[1] / l], 4.0, 60.0);
        }
        if chain.len() < 8 {
            continue;
        }
        let inner = chain[chain.len().min(12) - 1];
        let into = [end[0] - inner[0], end[1] - inner[1]];
        let il = (into[0] * into[0] + into[1] * into[1]).sqrt();
        match ClampGeometry::find(img, end, [into[0] / il, into[1] / il], &chain) {
            // A clamp holds its beam square to its face, and a clamped beam leaves it so
            // however far it bends: a block whose axis crosses the line leaving it is some
            // other dark shape there (a fork's stem took 55° off the tine for a bar).
            Ok(g)
                if -(g.axis[0] * into[0] + g.axis[1] * into[1]) / il < MIN_AXIS_ALONG_LINE_COS =>
            {
                errors.push(ClampError::NotFound(format!(
                    "the dark shape at ({:.0}, {:.0}) lies across the line, not square to it",
                    end[0], end[1]
                )));
            }
            Ok(g) => {
                let width = g.block.as_ref().map_or(0.0, |b| b.half_width_px);
                if found.as_ref().map(|f| width > f.0).unwrap_or(true) {
                    found = Some((width, g));
                }
            }
            Err(e) => errors.push(e),
        }
    }
    found.map(|f| f.1).ok_or_else(|| {
        errors.into_iter().next().unwrap_or(ClampError::NotFound(
            "no clamp at either end of the beam".into(),
        ))
    })
}

/// Full width at half depth of the line across it, and its depth below the backdrop
/// (medians over points spread along the component, away from the clamp): the width sets
/// the detector's scale; the depth is the contrast a fixed root's backdrop is judged
/// against.
fn line_width_and_depth(
    img: &Image,
    pol: Polarity,
    map: &ridge::PointMap,
    comp: &[usize],
    root: [f64; 2],
) -> (f64, f64) {
    let step = (comp.len() / 24).max(1);
    let (widths, depths): (Vec<f64>, Vec<f64>) = comp
        .iter()
        .step_by(step)
        .filter_map(|&i| {
            let lp = map.points[i];
            ((lp.p[0] - root[0]).hypot(lp.p[1] - root[1]) >= 40.0)
                .then(|| across(img, pol, lp.p, lp.n))
                .flatten()
        })
        .unzip();
    (median_or_nan(widths), median_or_nan(depths))
}

/// Full width at half depth across the rest axis, 40 to 136 px from the root along it.
fn line_width_along(img: &Image, pol: Polarity, root: [f64; 2], axis: [f64; 2]) -> f64 {
    let normal = [-axis[1], axis[0]];
    let widths = (0..24).filter_map(|j| {
        let t = 40.0 + 4.0 * j as f64;
        let p = [root[0] + t * axis[0], root[1] + t * axis[1]];
        width_across(img, pol, p, normal)
    });
    median_or_nan(widths.collect())
}

fn median_or_nan(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        f64::NAN
    } else {
        median(&mut v)
    }
}

/// Full width at half depth of the line through `p` across `normal`: from the deepest
/// point within 8 px to where the depth below the background falls to half. The
/// background is the straight line through the medians of either side beyond 9 px: a
/// backdrop's slope across the line (a fold, a gradient), taken as level, put the half
/// depth far out on the downhill side, and a 2 px strip on 30 % folds measured 10.7 px,
/// which sent setup to a scale at which the strip was not seen. None near the image's
/// edge or where no line is there.
fn width_across(img: &Image, pol: Polarity, p: [f64; 2], normal: [f64; 2]) -> Option<f64> {
    across(img, pol, p, normal).map(|(width, _)| width)
}

/// The line's full width at half depth across it ([`width_across`]), and that depth.
fn across(img: &Image, pol: Polarity, p: [f64; 2], normal: [f64; 2]) -> Option<(f64, f64)> {
    if !img.inside(p[0], p[1], 14.0) {
        return None;
    }
    let at = |d: f64| pol.sign() * img.bilinear(p[0] + d * normal[0], p[1] + d * normal[1]) as f64;
    let ds: Vec<f64> = (-48..=48).map(|j| j as f64 * 0.25).collect();
    let side = |sign: f64| -> f64 {
        let mut v: Vec<f64> = ds
            .iter()
            .filter(|&&d| d * sign >= 9.0)
            .map(|&d| at(d))
            .collect();
        median(&mut v)
    };
    // each side's median stands at the middle of its samples, 10.5 px out
    let (before, after) = (side(-1.0), side(1.0));
    let bg = |d: f64| 0.5 * (before + after) + (after - before) * d / 21.0;
    let depth: Vec<f64> = ds.iter().map(|&d| bg(d) - at(d)).collect();
    // the deepest point within 8 px (a wide bar's ridge points may sit at an edge)
    let (jm, &peak) = depth
        .iter()
        .enumerate()
        .filter(|(j, _)| ds[*j].abs() <= 8.0)
        .max_by(|a, b| a.1.total_cmp(b.1))?;
    if peak <= 0.0 {
        return None;
    }
    let half = 0.5 * peak;
    let cross = |range: &mut dyn Iterator<Item = usize>| -> Option<f64> {
        let mut prev = jm;
        for j in range {
            if depth[j] < half {
                let f = (depth[prev] - half) / (depth[prev] - depth[j]).max(1e-12);
                return Some(ds[prev] + f * (ds[j] - ds[prev]));
            }
            prev = j;
        }
        None
    };
    let width = cross(&mut (jm + 1..ds.len()))? - cross(&mut (0..jm).rev())?;
    Some((width, peak))
}

/// Robust σ of the line strength over background pixels (a grid of samples).
fn strength_noise(img: &Image, k: &Kernels, pol: Polarity) -> f64 {
    let mut v = Vec::new();
    let step = (img.width.max(img.height) / 48).max(4);
    for y in (k.radius as usize..img.height - k.radius as usize).step_by(step) {
        for x in (k.radius as usize..img.width - k.radius as usize).step_by(step) {
            let j = image::Jet::at(img, k, x as i64, y as i64);
            let (l, _) = j.principal();
            v.push((l * pol.sign()).abs() * k.sigma * k.sigma);
        }
    }
    v.sort_by(|a, b| a.total_cmp(b));
    (v[v.len() / 2] * 1.4826).max(1e-6)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A dark line 2 px wide (a box blurred by σ 0.8 px), vertical, on a backdrop of
    /// `slope` a pixel across it.
    fn line_on_slope(slope: f32) -> Image<'static> {
        let (w, h) = (64usize, 32usize);
        let erf_box = |x: f32| {
            // the box [-1, 1] under a Gaussian of σ 0.8, by the logistic approximation of
            // the normal CDF (within 1 % of it, plenty for a width)
            let cdf = |t: f32| 1.0 / (1.0 + (-1.702 * t / 0.8).exp());
            cdf(x + 1.0) - cdf(x - 1.0)
        };
        let data = (0..w * h)
            .map(|i| {
                let x = (i % w) as f32 - 32.0;
                0.6 + slope * x - 0.3 * erf_box(x)
            })
            .collect();
        Image::new(w, h, data)
    }

    /// The width that sets the detector's scale is the line's, on a level backdrop and on
    /// one that slopes across it as a fold's flank does (0.01 a pixel: a third of the
    /// folded scenes' steepest). Against a level background, the depth on the downhill
    /// side never fell to half within 12 px, and no width was measured at all.
    #[test]
    fn a_line_is_measured_as_wide_on_a_sloped_backdrop_as_on_a_level_one() {
        let measure = |slope| {
            width_across(
                &line_on_slope(slope),
                Polarity::Dark,
                [32.0, 16.0],
                [1.0, 0.0],
            )
            .unwrap()
        };
        let level = measure(0.0);
        // a 2 px box under σ 0.8 px is 2.42 px wide at half depth
        assert!((level - 2.42).abs() < 0.1, "{level}");
        for slope in [0.01, -0.01, 0.03] {
            let sloped = measure(slope);
            assert!(
                (sloped - level).abs() < 0.1 * level,
                "slope {slope}: {sloped} px against {level} px"
            );
        }
    }
}
