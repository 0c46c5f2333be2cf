//! Setup: what the first frames say about the scene, before any frame is tracked.
//!
//! One frame gives the line's polarity (dark on bright, or bright on dark), the beam (the
//! longest connected line of the full-frame ridge detector, [`super::ridge`]), the clamp
//! block at one of its ends ([`super::clamp`]), the line's strength over the noise and its
//! imaged width. [`choose_method`] then settles the method and the detector scale that
//! `auto` stands for, redoing the setup at a wider scale where the beam images as a band.

use super::clamp::{ClampError, ClampGeometry};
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
    let scales: Vec<f64> = if opts.method == Method::Auto {
        [opts.sigma_px, 2.5 * opts.sigma_px, 4.0 * opts.sigma_px]
            .into_iter()
            .map(|s| s.min(image::MAX_SIGMA_PX))
            .collect()
    } else {
        vec![opts.sigma_px]
    };
    let mut setup_result = None;
    let mut last_err = None;
    let mut k = Kernels::new(opts.sigma_px);
    'scales: for &sigma in &scales {
        k = Kernels::new(sigma);
        for i in 0..frames.min(5) {
            let frame = src.read_frame(i)?;
            let img = Image::from_frame(&frame);
            match setup(&img, &k, i, path) {
                Ok(s) => {
                    setup_result = Some(s);
                    break 'scales;
                }
                // the first scale's error is the one worth reporting
                Err(e) => {
                    if last_err.is_none() {
                        last_err = Some(e)
                    }
                }
            }
        }
    }
    let Some(mut su) = setup_result else {
        return Err(last_err.unwrap_or(ExtractError::NoBeam(path.into())));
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
            sigma_px = needed.min(image::MAX_SIGMA_PX);
            k = Kernels::new(sigma_px);
            let frame = src.read_frame(su.frame)?;
            su = setup(&Image::from_frame(&frame), &k, su.frame, path)?;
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
    Ok(Chosen {
        setup: su,
        kernels: k,
        method_used,
        method_note,
    })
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

/// Finds the beam, its polarity and the clamp in one frame.
pub fn setup(img: &Image, k: &Kernels, frame: usize, path: &str) -> Result<Setup, ExtractError> {
    // a strict noise threshold first; dim, noisy footage needs a lower one
    let mut last = ExtractError::NoBeam(path.into());
    for k_mad in [10.0, 7.0, 5.0] {
        match setup_at(img, k, frame, path, k_mad) {
            Ok(s) => return Ok(s),
            Err(e) => {
                if !matches!(last, ExtractError::Clamp(..)) {
                    last = e
                }
            }
        }
    }
    Err(last)
}

fn setup_at(
    img: &Image,
    k: &Kernels,
    frame: usize,
    path: &str,
    k_mad: f64,
) -> Result<Setup, ExtractError> {
    // backlit (dark) beams are the common case: a long dark line with a clamp at one end
    // settles it without running the detector for the other polarity
    let mut best: Option<(usize, Setup)> = None;
    let mut last_err = ExtractError::NoBeam(path.into());
    for pol in [Polarity::Dark, Polarity::Bright] {
        match setup_polarity(img, k, frame, path, k_mad, pol) {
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
    best.map(|b| b.1).ok_or(last_err)
}

fn setup_polarity(
    img: &Image,
    k: &Kernels,
    frame: usize,
    path: &str,
    k_mad: f64,
    pol: Polarity,
) -> Result<(usize, Setup), ExtractError> {
    let mut map = ridge::detect_all_mad(img, k, pol, None, k_mad, |_, _| true);
    if map.points.len() * NOISE_FREE_POINTS_PER_PIXEL > img.width * img.height {
        // Footage without pixel noise (video whose quantiser smoothed it away) has a noise
        // threshold near zero, and its block edges all pass as lines, merging with the beam
        // into one blob: a fraction of the strongest responses sets the threshold instead.
        let mut s: Vec<f64> = map.points.iter().map(|p| p.strength).collect();
        s.sort_by(|a, b| a.total_cmp(b));
        let strongest = s[(s.len() * 999 / 1000).min(s.len() - 1)];
        map = ridge::detect_all(img, k, pol, Some(FLOOR_OF_STRONGEST * strongest), |_, _| {
            true
        });
    }
    let Some(comp) = union_find_components(&map)
        .into_iter()
        .max_by_key(|c| c.len())
    else {
        return Err(ExtractError::NoBeam(path.into()));
    };
    let len = comp.len();
    if len < 40 {
        return Err(ExtractError::NoBeam(path.into()));
    }
    let (e1, e2) = component_ends(&map, &comp);
    let mut errors = Vec::new();
    let mut found: Option<(f32, ClampGeometry)> = None;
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
        let chain = map.walk(end, [dir0[0] / l, dir0[1] / l], 4.0, 60.0);
        if chain.len() < 8 {
            continue;
        }
        let inner = chain[chain.len().min(12) - 1];
        let into = [end[0] - inner[0], end[1] - inner[1]];
        let il = (into[0] * into[0] + into[1] * into[1]).sqrt();
        match ClampGeometry::find(img, end, [into[0] / il, into[1] / il], &chain) {
            Ok(g) => {
                let contrast = (g.block_level - g.background_level).abs();
                if found.as_ref().map(|f| contrast > f.0).unwrap_or(true) {
                    found = Some((contrast, g));
                }
            }
            Err(e) => errors.push(e),
        }
    }
    let Some((_, clamp)) = found else {
        let e = errors.into_iter().next().unwrap_or(ClampError::NotFound(
            "no clamp at either end of the beam".into(),
        ));
        return Err(ExtractError::Clamp(e, path.into()));
    };
    let mut strengths: Vec<f64> = comp.iter().map(|&i| map.points[i].strength).collect();
    let beam_strength = median(&mut strengths).max(1e-6);
    let line_width_px = line_width(img, pol, &map, &comp, clamp.root);
    Ok((
        len,
        Setup {
            frame,
            polarity: pol,
            clamp,
            strength_noise: strength_noise(img, k, pol),
            beam_strength,
            line_width_px,
        },
    ))
}

/// Full width at half depth of the line across it (median over points spread along the
/// component, away from the clamp): what sets the detector's scale.
fn line_width(
    img: &Image,
    pol: Polarity,
    map: &ridge::PointMap,
    comp: &[usize],
    root: [f64; 2],
) -> f64 {
    let mut widths = Vec::new();
    let step = (comp.len() / 24).max(1);
    for &i in comp.iter().step_by(step) {
        let lp = map.points[i];
        if (lp.p[0] - root[0]).hypot(lp.p[1] - root[1]) < 40.0
            || !img.inside(lp.p[0], lp.p[1], 14.0)
        {
            continue;
        }
        let at =
            |d: f64| pol.sign() * img.bilinear(lp.p[0] + d * lp.n[0], lp.p[1] + d * lp.n[1]) as f64;
        let ds: Vec<f64> = (-48..=48).map(|j| j as f64 * 0.25).collect();
        let mut outer: Vec<f64> = ds
            .iter()
            .filter(|d| d.abs() >= 9.0)
            .map(|&d| at(d))
            .collect();
        let bg = median(&mut outer);
        let depth: Vec<f64> = ds.iter().map(|&d| bg - at(d)).collect();
        // the deepest point within 8 px (a wide bar's ridge points may sit at an edge)
        let (jm, &peak) = depth
            .iter()
            .enumerate()
            .filter(|(j, _)| ds[*j].abs() <= 8.0)
            .max_by(|a, b| a.1.total_cmp(b.1))
            .unwrap();
        if peak <= 0.0 {
            continue;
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
        if let (Some(a), Some(b)) = (cross(&mut (0..jm).rev()), cross(&mut (jm + 1..ds.len()))) {
            widths.push(b - a);
        }
    }
    if widths.is_empty() {
        f64::NAN
    } else {
        median(&mut widths)
    }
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
