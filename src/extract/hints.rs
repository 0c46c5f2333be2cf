//! Hints: what a user knows about the scene and detection may not settle on its own.
//!
//! Every hint is optional; each one given is used and reported in the summary
//! ([`Hints::describe`]). They reach extraction from the command line (`--roi`, `--root`,
//! `--axis`, `--polarity`, `--frames`, `--gravity`) or from a manifest's `[camera.hints]`,
//! `[levels.hints]` or a run's `hints` table, the most specific winning field by field
//! ([`Hints::over`]).
//!
//! Image coordinates are pixels with x to the right and y down, the origin at the top-left
//! pixel's centre. Directions are angles in degrees counter-clockwise from image right as the
//! image is viewed (up is 90), or the names `up`, `down`, `left`, `right`.

use super::ridge::Polarity;
use serde::{Deserialize, Serialize};
use std::fmt;

/// Hints for one footage file: on the command line as `--roi` and the rest (the help text
/// below), in a manifest under the field names.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, clap::Args)]
#[serde(deny_unknown_fields)]
#[command(next_help_heading = "Hints (each used and reported where given)")]
pub struct Hints {
    /// Region of interest X0,Y0,X1,Y1, px: the beam is looked for only inside it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[arg(long = "roi", value_name = "X0,Y0,X1,Y1", value_parser = parse_rect)]
    pub roi_px: Option<[f64; 4]>,
    /// The beam's root X,Y, px (where it leaves the clamp). With no clamp block there, the
    /// root is taken as fixed: no base motion is measured.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[arg(long = "root", value_name = "X,Y", value_parser = parse_point)]
    pub root_px: Option<[f64; 2]>,
    /// The rest axis from root to tip: up, down, left, right, degrees counter-clockwise
    /// from image right (up = 90), or a second point X,Y on it (with the root).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[arg(long, value_name = "DIRECTION|X,Y")]
    pub axis: Option<AxisHint>,
    /// The beam's polarity: dark (backlit: darker than what is behind it) or bright
    /// (front-lit).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[arg(long, value_enum)]
    pub polarity: Option<Polarity>,
    /// Frames to measure, FIRST..END (END excluded; either may be left out; in a manifest
    /// `[first, end]`): the rest are not read.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[arg(long, value_name = "FIRST..END", value_parser = parse_frames)]
    pub frames: Option<[usize; 2]>,
    /// The direction gravity points in the image (default down): with the axis it says
    /// whether the beam stands upright, hangs or lies horizontal.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[arg(long, value_name = "DIRECTION")]
    pub gravity: Option<Direction>,
    /// Frames FIRST..END in which the beam is at rest (before the shaker starts): the rest
    /// axis is taken from the beam's shape in them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[arg(long, value_name = "FIRST..END", value_parser = parse_frames)]
    pub rest_frames: Option<[usize; 2]>,
    /// The shape of the beam's free end: flat (a cut strip, the default) or round (a
    /// half-disc cap as wide as the line, as a stroked drawing or a rod's rounded tip):
    /// a round end's detected end is moved back by the amount its width and blur give.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[arg(long = "free-end", value_enum)]
    pub free_end: Option<super::free_end::EndShape>,
}

/// A direction in the image.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(into = "String", try_from = "String")]
pub struct Direction {
    /// Degrees counter-clockwise from image right, as viewed.
    pub degrees: f64,
}

impl Direction {
    /// The unit vector in image coordinates (y down).
    pub fn unit(self) -> [f64; 2] {
        let r = self.degrees.to_radians();
        [r.cos(), -r.sin()]
    }

    pub fn of_unit(v: [f64; 2]) -> Direction {
        Direction {
            degrees: (-v[1]).atan2(v[0]).to_degrees(),
        }
    }
}

impl std::str::FromStr for Direction {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let degrees = match s.trim().to_ascii_lowercase().as_str() {
            "right" => 0.0,
            "up" => 90.0,
            "left" => 180.0,
            "down" => 270.0,
            other => other.trim_end_matches("deg").trim().parse::<f64>().map_err(|_| {
                format!("{s:?} is not a direction: give up, down, left, right or degrees counter-clockwise from image right (up = 90)")
            })?,
        };
        if !degrees.is_finite() {
            return Err(format!("direction {s:?} must be a finite angle"));
        }
        Ok(Direction { degrees })
    }
}

impl TryFrom<String> for Direction {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        s.parse()
    }
}

impl From<Direction> for String {
    fn from(d: Direction) -> String {
        d.to_string()
    }
}

impl fmt::Display for Direction {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let d = self.degrees.rem_euclid(360.0);
        match d {
            0.0 => write!(f, "right"),
            90.0 => write!(f, "up"),
            180.0 => write!(f, "left"),
            270.0 => write!(f, "down"),
            _ => write!(f, "{d}"),
        }
    }
}

/// The rest axis as a hint: a direction, or a point on it towards the tip (the root and
/// that point then fix it).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum AxisHint {
    Toward([f64; 2]),
    Direction(Direction),
}

impl std::str::FromStr for AxisHint {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s.contains(',') {
            let p = parse_point(s)?;
            return Ok(AxisHint::Toward(p));
        }
        s.parse().map(AxisHint::Direction)
    }
}

/// `X,Y` in pixels.
pub fn parse_point(s: &str) -> Result<[f64; 2], String> {
    let v = parse_numbers(s, 2)?;
    Ok([v[0], v[1]])
}

/// `X0,Y0,X1,Y1` in pixels.
pub fn parse_rect(s: &str) -> Result<[f64; 4], String> {
    let v = parse_numbers(s, 4)?;
    Ok([v[0], v[1], v[2], v[3]])
}

/// `FIRST..END` (end exclusive; either may be left out) or `FIRST,END`.
pub fn parse_frames(s: &str) -> Result<[usize; 2], String> {
    let (a, b) = s
        .split_once("..")
        .or_else(|| s.split_once(','))
        .ok_or_else(|| format!("{s:?} is not a frame range: give FIRST..END (END excluded)"))?;
    let num = |t: &str, empty: usize| -> Result<usize, String> {
        let t = t.trim();
        if t.is_empty() {
            return Ok(empty);
        }
        t.parse::<usize>()
            .map_err(|_| format!("{t:?} in frame range {s:?} is not a frame number"))
    };
    Ok([num(a, 0)?, num(b, usize::MAX)?])
}

fn parse_numbers(s: &str, n: usize) -> Result<Vec<f64>, String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|t| t.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("{s:?}: expected {n} numbers separated by commas"))?;
    if v.len() != n {
        return Err(format!(
            "{s:?}: expected {n} numbers separated by commas, got {}",
            v.len()
        ));
    }
    if v.iter().any(|x| !x.is_finite()) {
        return Err(format!("{s:?}: every number must be finite"));
    }
    Ok(v)
}

impl Hints {
    /// These hints where given, `general`'s elsewhere: a run's over its level's over the
    /// camera's.
    pub fn over(&self, general: &Hints) -> Hints {
        Hints {
            roi_px: self.roi_px.or(general.roi_px),
            root_px: self.root_px.or(general.root_px),
            axis: self.axis.or(general.axis),
            polarity: self.polarity.or(general.polarity),
            frames: self.frames.or(general.frames),
            gravity: self.gravity.or(general.gravity),
            rest_frames: self.rest_frames.or(general.rest_frames),
            free_end: self.free_end.or(general.free_end),
        }
    }

    pub fn is_empty(&self) -> bool {
        *self == Hints::default()
    }

    /// Checks the hints against the image size: each problem named, none silently clipped.
    pub fn check(&self, width: usize, height: usize, frames: usize) -> Result<(), String> {
        let (w, h) = (width as f64, height as f64);
        let inside = |p: [f64; 2]| (0.0..w).contains(&p[0]) && (0.0..h).contains(&p[1]);
        if let Some(r) = self.roi_px {
            if !(r[2] > r[0] && r[3] > r[1]) {
                return Err(format!(
                    "the region of interest {r:?} is empty: give x0,y0,x1,y1 with x1 > x0 and y1 > y0"
                ));
            }
            if r[2] - r[0] < 16.0 || r[3] - r[1] < 16.0 {
                return Err(format!(
                    "the region of interest {r:?} is narrower than 16 px: too small to hold a beam"
                ));
            }
            // it must overlap the image
            if !(r[0] < w && r[1] < h && r[2] > 0.0 && r[3] > 0.0) {
                return Err(format!(
                    "the region of interest {r:?} lies outside the {width}×{height} image"
                ));
            }
        }
        if let Some(p) = self.root_px {
            if !inside(p) {
                return Err(format!(
                    "the root {p:?} lies outside the {width}×{height} image"
                ));
            }
            if let Some(r) = self.roi_px {
                if !(r[0]..=r[2]).contains(&p[0]) || !(r[1]..=r[3]).contains(&p[1]) {
                    return Err(format!(
                        "the root {p:?} lies outside the region of interest {r:?}: the two hints contradict each other"
                    ));
                }
            }
        }
        if let Some(AxisHint::Toward(q)) = self.axis {
            let Some(p) = self.root_px else {
                return Err(format!(
                    "the axis is given as a point {q:?}, which needs the root (--root) to fix a direction"
                ));
            };
            if (q[0] - p[0]).hypot(q[1] - p[1]) < 10.0 {
                return Err(format!(
                    "the axis point {q:?} is within 10 px of the root {p:?}: too close to fix a direction"
                ));
            }
        }
        for (what, range) in [
            ("frame range", self.frames),
            ("rest-frame range", self.rest_frames),
        ] {
            let Some([a, b]) = range else { continue };
            if b <= a {
                return Err(format!("the {what} {a}..{b} is empty"));
            }
            if a >= frames {
                return Err(format!(
                    "the {what} starts at frame {a}, past the footage's {frames} frames"
                ));
            }
        }
        if let (Some([r0, r1]), Some([f0, f1])) = (self.rest_frames, self.frames) {
            if r1 <= f0 || r0 >= f1 {
                return Err(format!(
                    "the rest frames {r0}..{r1} lie outside the frames measured ({f0}..{f1}): the two hints contradict each other"
                ));
            }
        }
        Ok(())
    }

    /// The rest axis the hints fix, unit, root → tip.
    pub fn axis_unit(&self) -> Option<[f64; 2]> {
        match self.axis? {
            AxisHint::Direction(d) => Some(d.unit()),
            AxisHint::Toward(q) => {
                let p = self.root_px?;
                let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
                let l = dx.hypot(dy);
                (l > 0.0).then(|| [dx / l, dy / l])
            }
        }
    }

    /// True where a pixel lies inside the region of interest (everywhere without one).
    pub fn in_roi(&self, x: f64, y: f64) -> bool {
        self.roi_px
            .is_none_or(|r| x >= r[0] && x <= r[2] && y >= r[1] && y <= r[3])
    }

    /// True where a point inside the region of interest lies within `margin` px of its
    /// edge (never without a region).
    pub fn near_roi_edge(&self, x: f64, y: f64, margin: f64) -> bool {
        self.roi_px
            .is_some_and(|r| (x - r[0]).min(r[2] - x).min(y - r[1]).min(r[3] - y) < margin)
    }

    /// One line per hint given, for the summary and the terminal.
    pub fn describe(&self) -> Vec<String> {
        let mut out = Vec::new();
        if let Some(r) = self.roi_px {
            out.push(format!(
                "region of interest x {}..{}, y {}..{} px",
                r[0], r[2], r[1], r[3]
            ));
        }
        if let Some(p) = self.root_px {
            out.push(format!("root at ({}, {}) px", p[0], p[1]));
        }
        match self.axis {
            Some(AxisHint::Direction(d)) => out.push(format!("rest axis towards {d}")),
            Some(AxisHint::Toward(q)) => {
                out.push(format!("rest axis through ({}, {}) px", q[0], q[1]))
            }
            None => {}
        }
        if let Some(p) = self.polarity {
            out.push(format!("polarity {}", p.name()));
        }
        if let Some([a, b]) = self.frames {
            if b == usize::MAX {
                out.push(format!("frames from {a}"));
            } else {
                out.push(format!("frames {a}..{b}"));
            }
        }
        if let Some(g) = self.gravity {
            out.push(format!("gravity towards {g}"));
        }
        if let Some([a, b]) = self.rest_frames {
            out.push(format!("at rest in frames {a}..{b}"));
        }
        if let Some(shape) = self.free_end {
            out.push(format!(
                "free end {}",
                serde_json::to_value(shape).unwrap_or_default()
            ));
        }
        out
    }
}

/// How the beam stands: from the rest axis and the direction of gravity in the image.
pub fn orientation_of(axis: [f64; 2], gravity: Direction) -> &'static str {
    let g = gravity.unit();
    let c = axis[0] * g[0] + axis[1] * g[1];
    if c < -0.7 {
        "upright"
    } else if c > 0.7 {
        "hanging"
    } else {
        "horizontal"
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn directions_read_as_names_or_degrees_and_point_the_right_way_in_the_image() {
        let up: Direction = "up".parse().unwrap();
        assert!((up.unit()[1] + 1.0).abs() < 1e-12, "up is image −y");
        let d: Direction = "30".parse().unwrap();
        let u = d.unit();
        assert!((u[0] - 30f64.to_radians().cos()).abs() < 1e-12 && u[1] < 0.0);
        assert!((Direction::of_unit(u).degrees - 30.0).abs() < 1e-9);
        assert!("sideways".parse::<Direction>().is_err());
        assert!("nan".parse::<Direction>().is_err());
        assert_eq!(
            orientation_of([0.0, -1.0], "down".parse().unwrap()),
            "upright"
        );
        assert_eq!(
            orientation_of([0.0, 1.0], "down".parse().unwrap()),
            "hanging"
        );
        assert_eq!(
            orientation_of([1.0, 0.0], "down".parse().unwrap()),
            "horizontal"
        );
    }

    #[test]
    fn hints_that_point_outside_the_image_or_contradict_each_other_are_refused_by_name() {
        let base = Hints {
            root_px: Some([100.0, 200.0]),
            ..Default::default()
        };
        assert!(base.check(640, 420, 100).is_ok());
        let outside = Hints {
            root_px: Some([700.0, 10.0]),
            ..Default::default()
        };
        assert!(outside
            .check(640, 420, 100)
            .unwrap_err()
            .contains("outside"));
        let roi_elsewhere = Hints {
            roi_px: Some([300.0, 0.0, 600.0, 400.0]),
            ..base.clone()
        };
        assert!(roi_elsewhere
            .check(640, 420, 100)
            .unwrap_err()
            .contains("contradict"));
        let empty = Hints {
            roi_px: Some([10.0, 10.0, 5.0, 50.0]),
            ..Default::default()
        };
        assert!(empty.check(640, 420, 100).unwrap_err().contains("empty"));
        let point_axis_without_root = Hints {
            axis: Some("300,10".parse().unwrap()),
            ..Default::default()
        };
        assert!(point_axis_without_root
            .check(640, 420, 100)
            .unwrap_err()
            .contains("root"));
        let late = Hints {
            frames: Some(parse_frames("200..").unwrap()),
            ..Default::default()
        };
        assert!(late.check(640, 420, 100).unwrap_err().contains("past"));
        assert!(parse_frames("5..2").is_ok() && parse_frames("x..2").is_err());
        assert!(parse_point("1,2,3").is_err() && parse_rect("1,2,3,inf").is_err());
    }

    #[test]
    fn the_most_specific_hint_wins_field_by_field() {
        let camera = Hints {
            polarity: Some(Polarity::Bright),
            root_px: Some([1.0, 2.0]),
            ..Default::default()
        };
        let run = Hints {
            root_px: Some([5.0, 6.0]),
            ..Default::default()
        };
        let h = run.over(&camera);
        assert_eq!(h.root_px, Some([5.0, 6.0]));
        assert_eq!(h.polarity, Some(Polarity::Bright));
    }
}
