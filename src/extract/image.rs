//! A grey frame as f32 in [0, 1], read in place from the frame's stored samples (8-, 16-bit
//! and packed 10- and 12-bit, stuck pixels corrected), and the reads the detectors need:
//! pixels, lines, rows and bilinear samples. The Gaussian-derivative jets at a pixel and
//! Steger's sub-pixel line offset live in [`jet`], which reads the same samples.

use super::defects::{self, DefectMap};
use crate::footage::{packed, unit_scale, Frame, MappedFrames, MappedPixels, Pixels};
pub use jet::{Jet, Kernels, MAX_SIGMA_PX};
use std::sync::Arc;

/// A pixel rectangle, ends exclusive.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rect {
    pub x0: usize,
    pub y0: usize,
    pub x1: usize,
    pub y1: usize,
}

impl Rect {
    pub fn full(width: usize, height: usize) -> Self {
        Rect {
            x0: 0,
            y0: 0,
            x1: width,
            y1: height,
        }
    }

    /// The rectangle holding the points [xmin, xmax] × [ymin, ymax], grown by `margin` and
    /// clipped to a width × height frame.
    pub fn around(b: [f64; 4], margin: f64, width: usize, height: usize) -> Self {
        let lo = |v: f64| (v - margin).floor().max(0.0) as usize;
        let hi = |v: f64, n: usize| ((v + margin).ceil().max(0.0) as usize + 1).min(n);
        Rect {
            x0: lo(b[0]).min(width),
            y0: lo(b[1]).min(height),
            x1: hi(b[2], width),
            y1: hi(b[3], height),
        }
    }

    pub fn union(self, o: Rect) -> Rect {
        Rect {
            x0: self.x0.min(o.x0),
            y0: self.y0.min(o.y0),
            x1: self.x1.max(o.x1),
            y1: self.y1.max(o.y1),
        }
    }
}

/// The pixels behind an [`Image`]: converted f32, or a frame's own 8- or 16-bit pixels
/// read in place with a scale to [0, 1].
#[derive(Debug, Clone)]
enum Samples<'a> {
    F32(Vec<f32>),
    U8(&'a [u8], f32),
    U16(&'a [u16], f32),
    /// 12-bit pixels packed two to three bytes (Photron's layout), unpacked as read.
    Packed12(&'a [u8], f32),
    /// 10-bit codes packed four to five bytes, each read through Phantom's 10→12-bit table
    /// (the second field).
    Packed10(&'a [u8], &'static packed::P10Table, f32),
}

/// Pixels `start..start + out.len()` of packed samples decoded as a run, a 12-bit pair or
/// a 10-bit group of four at a time (the jet's window rows: a pixel at a time cost the
/// packed formats a tenth of their extraction rate); false for unpacked samples.
fn unpack_run(samples: &Samples, start: usize, out: &mut [u16]) -> bool {
    match samples {
        Samples::Packed12(b, _) => packed::p12_run(b, start, out),
        Samples::Packed10(b, lut, _) => packed::p10_run(b, lut, start, out),
        _ => return false,
    }
    true
}

/// A frame's pixels as values in [0, 1], of which only `valid` need have been decoded:
/// reads outside it are clamped to its edge as reads outside the frame are clamped to the
/// frame's edge, and the tracker checks that nothing it measured came near an edge that is
/// not the frame's.
///
/// An image usually views a frame's own pixels (or a memory-mapped file's) without
/// converting them: tracking touches a few thousand pixels of a frame, and converting the
/// whole region it might touch cost as much as the tracking itself.
#[derive(Debug, Clone)]
pub struct Image<'a> {
    pub width: usize,
    pub height: usize,
    samples: Samples<'a>,
    pub valid: Rect,
    /// Rows stored bottom row first (Phantom's unpacked images, mapped in place): row `y`
    /// of the image is row `height − 1 − y` of the samples.
    bottom_up: bool,
    /// The sensor's stuck pixels, each read as the median of its good neighbours.
    defects: Option<Arc<DefectMap>>,
}

/// Dispatches once on the pixel type and runs `$body` with `$d` bound to the pixel slice,
/// `$s` to the scale that takes its values to [0, 1]; packed pixels, which have no slice,
/// run `$packed` with `$d` bound to the bytes, `$s` to the scale and `$unpack` to the
/// function that reads pixel `i` of them.
macro_rules! with_samples {
    ($img:expr, $d:ident, $s:ident, $body:expr, packed($unpack:ident) => $packed:expr) => {
        match &$img.samples {
            Samples::F32(v) => {
                let ($d, $s) = (&v[..], 1.0f32);
                $body
            }
            Samples::U8(v, sc) => {
                let ($d, $s) = (*v, *sc);
                $body
            }
            Samples::U16(v, sc) => {
                let ($d, $s) = (*v, *sc);
                $body
            }
            Samples::Packed12(v, sc) => {
                let ($d, $s, $unpack) = (*v, *sc, $crate::footage::packed::p12);
                $packed
            }
            Samples::Packed10(v, lut, sc) => {
                let lut: &$crate::footage::packed::P10Table = lut;
                let ($d, $s) = (*v, *sc);
                let $unpack = |b: &[u8], i: usize| $crate::footage::packed::p10(b, lut, i);
                $packed
            }
        }
    };
}

/// A pixel value that converts to f32 and f64 without loss.
pub trait Sample: Copy {
    fn f32(self) -> f32;
    fn f64(self) -> f64;
}
macro_rules! sample {
    ($($t:ty),*) => {$(
        impl Sample for $t {
            #[inline]
            fn f32(self) -> f32 {
                self as f32
            }
            #[inline]
            fn f64(self) -> f64 {
                self as f64
            }
        }
    )*};
}
sample!(f32, u8, u16);

// after the macros above, which it uses
mod jet;

impl Image<'static> {
    pub fn new(width: usize, height: usize, data: Vec<f32>) -> Self {
        assert_eq!(data.len(), width * height, "image data size");
        Image::whole(width, height, Samples::F32(data))
    }
}

impl<'a> Image<'a> {
    /// The whole of a frame, read in place.
    pub fn from_frame(f: &'a Frame) -> Self {
        Image::view(f, Rect::full(f.width, f.height))
    }

    /// A frame of which only the pixels in `valid` are meant to be read (the rows a
    /// partial read filled), read in place.
    pub fn view(f: &'a Frame, valid: Rect) -> Self {
        let (w, h) = (f.width, f.height);
        let scale = unit_scale(f.bit_depth);
        let samples = match &f.pixels {
            Pixels::U8(p) => Samples::U8(&p[..], scale),
            Pixels::U16(p) => Samples::U16(&p[..], scale),
        };
        Image {
            width: w,
            height: h,
            samples,
            valid: Rect {
                x0: valid.x0.min(w),
                y0: valid.y0.min(h),
                x1: valid.x1.min(w),
                y1: valid.y1.min(h),
            },
            bottom_up: false,
            defects: None,
        }
    }

    fn whole(width: usize, height: usize, samples: Samples<'a>) -> Self {
        Image {
            width,
            height,
            samples,
            valid: Rect::full(width, height),
            bottom_up: false,
            defects: None,
        }
    }

    /// Frame `index` of a mapped window, read in place (None outside it, or where its
    /// 16-bit pixels are not aligned).
    pub fn from_mapped(w: &'a MappedFrames, index: usize) -> Option<Self> {
        let (width, height, bits) = (w.width, w.height, w.bit_depth);
        let img = match w.pixels(index)? {
            MappedPixels::U8(p) => Image::from_u8(width, height, bits, p),
            MappedPixels::U16(p) => Image::from_u16_shifted(width, height, bits, w.value_shift, p),
            MappedPixels::Packed12(p) => Image::from_packed12(width, height, bits, p),
            MappedPixels::Packed10(p) => Image::from_packed10(width, height, bits, p),
        };
        Some(if w.bottom_up {
            img.stored_bottom_up()
        } else {
            img
        })
    }

    /// The same pixels with the sensor's stuck pixels in `defects` read as the median of
    /// their good neighbours.
    pub fn with_defects(mut self, defects: &Arc<DefectMap>) -> Self {
        self.defects = (!defects.is_empty()).then(|| defects.clone());
        self
    }

    /// The same pixels, taken as stored bottom row first (Phantom's unpacked images).
    pub fn stored_bottom_up(mut self) -> Self {
        self.bottom_up = true;
        self
    }

    /// Where row `y` of the image starts among the samples.
    #[inline(always)]
    fn row_start(&self, y: usize) -> usize {
        let row = if self.bottom_up {
            self.height - 1 - y
        } else {
            y
        };
        row * self.width
    }

    /// 8-bit pixels of a `width` × `height` frame in place, e.g. straight from a
    /// memory-mapped file.
    pub fn from_u8(width: usize, height: usize, bit_depth: u32, pixels: &'a [u8]) -> Self {
        assert_eq!(pixels.len(), width * height, "image data size");
        Image::whole(width, height, Samples::U8(pixels, unit_scale(bit_depth)))
    }

    /// 16-bit pixels of a `width` × `height` frame in place, e.g. straight from a
    /// memory-mapped file.
    pub fn from_u16(width: usize, height: usize, bit_depth: u32, pixels: &'a [u16]) -> Self {
        Image::from_u16_shifted(width, height, bit_depth, 0, pixels)
    }

    /// 16-bit pixels whose `bit_depth` significant bits sit `shift` bits above the bottom
    /// of each word (Photron's `side = Higher`), in place. The scale takes the power of two
    /// out exactly, so every value equals the shifted-down pixel's where the bits below
    /// are zero.
    pub fn from_u16_shifted(
        width: usize,
        height: usize,
        bit_depth: u32,
        shift: u32,
        pixels: &'a [u16],
    ) -> Self {
        assert_eq!(pixels.len(), width * height, "image data size");
        let scale = unit_scale(bit_depth) / (1u32 << shift.min(16)) as f32;
        Image::whole(width, height, Samples::U16(pixels, scale))
    }

    /// Phantom's packed 10-bit codes of a `width` × `height` frame in place, each pixel read
    /// through the camera's 10→12-bit table as it is used.
    pub fn from_packed10(width: usize, height: usize, bit_depth: u32, bytes: &'a [u8]) -> Self {
        assert_eq!(bytes.len() * 4, width * height * 5, "image data size");
        Image::whole(
            width,
            height,
            Samples::Packed10(
                bytes,
                crate::footage::cine::p10_table(),
                unit_scale(bit_depth),
            ),
        )
    }

    /// 12-bit pixels packed two to three bytes (Photron's layout) of a `width` × `height`
    /// frame in place, e.g. straight from a memory-mapped file: only the pixels read are
    /// unpacked.
    pub fn from_packed12(width: usize, height: usize, bit_depth: u32, bytes: &'a [u8]) -> Self {
        assert_eq!(bytes.len() * 2, width * height * 3, "image data size");
        Image::whole(
            width,
            height,
            Samples::Packed12(bytes, unit_scale(bit_depth)),
        )
    }

    /// The pixels in [0, 1] as one f32 slice, row-major: borrowed where the image holds
    /// f32 already, converted otherwise. For whole-frame filtering.
    pub fn to_f32(&self) -> std::borrow::Cow<'_, [f32]> {
        match &self.samples {
            Samples::F32(v) => std::borrow::Cow::Borrowed(&v[..]),
            _ => {
                let mut out = vec![0.0f32; self.width * self.height];
                for (y, row) in out.chunks_exact_mut(self.width.max(1)).enumerate() {
                    self.row_f32(y, row);
                }
                std::borrow::Cow::Owned(out)
            }
        }
    }

    /// Reads a pixel of every row within `reach` of each point, so that the memory the
    /// measurements along them will read is in the cache before they start: the loads are
    /// independent and overlap, where the measurements' own would wait one by one. The
    /// stored samples are touched as they are (no scale, no stuck pixel corrected), with
    /// one dispatch on their type: through `at`, the touch had cost a fifth of a 1024²
    /// frame's tracking.
    pub fn prefetch_along(&self, points: impl Iterator<Item = [f64; 2]>, reach: i64) {
        let v = self.valid;
        let index = |x: i64, y: i64| {
            let x = x.clamp(v.x0 as i64, v.x1 as i64 - 1) as usize;
            let y = y.clamp(v.y0 as i64, v.y1 as i64 - 1) as usize;
            self.row_start(y) + x
        };
        // Rows each point's column needs that the previous point's did not: along a line
        // the columns overlap, and a row's cache line holds 32 pixels or more of any kind.
        let mut last: Option<(i64, i64)> = None;
        let rows = move |p: [f64; 2]| {
            let (x, y) = (p[0].round() as i64, p[1].round() as i64);
            let (lo, hi) = match last {
                Some((line, py)) if line == x >> 5 && (y - py).abs() <= 2 * reach => {
                    if y >= py {
                        (py + reach + 1, y + reach)
                    } else {
                        (y - reach, py - reach - 1)
                    }
                }
                _ => (y - reach, y + reach),
            };
            last = Some((x >> 5, y));
            (x, lo..=hi)
        };
        let mut sum = 0.0f32;
        with_samples!(
            self,
            d,
            _s,
            {
                for (x, ys) in points.map(rows) {
                    for y in ys {
                        sum += d[index(x, y)].f32();
                    }
                }
            },
            packed(unpack) => {
                for (x, ys) in points.map(rows) {
                    for y in ys {
                        sum += unpack(d, index(x, y)) as f32;
                    }
                }
            }
        );
        std::hint::black_box(sum);
    }

    /// The pixels (x, y) + i·step for i < `out.len()`, as [`Image::at`] reads them, into
    /// `out`, with one dispatch on the pixel type where the whole line lies in the valid
    /// region (its stuck pixels corrected after): a clamp block's scan lines, read every
    /// frame.
    pub fn line_into(&self, (x, y): (i64, i64), step: (i64, i64), out: &mut [f32]) {
        let n = out.len() as i64;
        if n == 0 {
            return;
        }
        let (xe, ye) = (x + (n - 1) * step.0, y + (n - 1) * step.1);
        let v = self.valid;
        let inside = |x: i64, y: i64| {
            x >= v.x0 as i64 && x < v.x1 as i64 && y >= v.y0 as i64 && y < v.y1 as i64
        };
        if !inside(x, y) || !inside(xe, ye) {
            for (i, o) in out.iter_mut().enumerate() {
                let i = i as i64;
                *o = self.at(x + i * step.0, y + i * step.1);
            }
            return;
        }
        let index = |i: usize| {
            let (px, py) = (x + i as i64 * step.0, y + i as i64 * step.1);
            self.row_start(py as usize) + px as usize
        };
        with_samples!(
            self,
            d,
            s,
            {
                for (i, o) in out.iter_mut().enumerate() {
                    *o = d[index(i)].f32() * s;
                }
            },
            packed(unpack) => {
                for (i, o) in out.iter_mut().enumerate() {
                    *o = unpack(d, index(i)) as f32 * s;
                }
            }
        );
        // the few stuck pixels on the line, corrected as `at` corrects them
        if let Some(defects) = &self.defects {
            let (x0, x1) = (x.min(xe) as usize, x.max(xe) as usize);
            let (y0, y1) = (y.min(ye) as usize, y.max(ye) as usize);
            for [dx, dy] in defects.in_window(x0, y0, x1, y1) {
                let (ox, oy) = (dx as i64 - x, dy as i64 - y);
                let i = match step {
                    (0, 0) => 0,
                    (0, sy) => oy / sy,
                    (sx, _) => ox / sx,
                };
                if (0..n).contains(&i) && i * step.0 == ox && i * step.1 == oy {
                    out[i as usize] = self.corrected(defects, dx as i64, dy as i64);
                }
            }
        }
    }

    /// Row `y` in [0, 1] into `out` (the image's width long).
    pub fn row_f32(&self, y: usize, out: &mut [f32]) {
        let w = self.width;
        let at = self.row_start(y);
        with_samples!(
            self,
            d,
            s,
            {
                for (o, &v) in out.iter_mut().zip(&d[at..at + w]) {
                    *o = v.f32() * s;
                }
            },
            packed(unpack) => {
                for (x, o) in out.iter_mut().enumerate().take(w) {
                    *o = unpack(d, at + x) as f32 * s;
                }
            }
        );
        if let Some(defects) = &self.defects {
            for x in defects.in_row(y) {
                out[x] = self.corrected(defects, x as i64, y as i64);
            }
        }
    }

    /// The pixels of `x0..x1` × `y0..y1` as a new f32 image.
    pub fn crop(&self, x0: usize, y0: usize, x1: usize, y1: usize) -> Image<'static> {
        let data: Vec<f32> = with_samples!(
            self,
            d,
            s,
            {
                (y0..y1)
                    .flat_map(|y| {
                        let at = self.row_start(y);
                        d[at + x0..at + x1].iter().map(move |&v| v.f32() * s)
                    })
                    .collect()
            },
            packed(unpack) => {
                (y0..y1)
                    .flat_map(|y| {
                        let at = self.row_start(y);
                        (x0..x1).map(move |x| unpack(d, at + x) as f32 * s)
                    })
                    .collect()
            }
        );
        let mut crop = Image::new(x1 - x0, y1 - y0, data);
        if let (Some(defects), Samples::F32(v)) = (&self.defects, &mut crop.samples) {
            for y in y0..y1 {
                for x in defects.in_row(y).filter(|x| (x0..x1).contains(x)) {
                    v[(y - y0) * (x1 - x0) + x - x0] = self.corrected(defects, x as i64, y as i64);
                }
            }
        }
        crop
    }

    pub fn is_whole(&self) -> bool {
        self.valid == Rect::full(self.width, self.height)
    }

    /// Whether (x, y) lies at least `margin` px inside the decoded region, on every side
    /// where that region is not bounded by the frame's own edge.
    pub fn clear_of_cut(&self, x: f64, y: f64, margin: f64) -> bool {
        let v = self.valid;
        (v.x0 == 0 || x >= v.x0 as f64 + margin)
            && (v.y0 == 0 || y >= v.y0 as f64 + margin)
            && (v.x1 == self.width || x <= v.x1 as f64 - 1.0 - margin)
            && (v.y1 == self.height || y <= v.y1 as f64 - 1.0 - margin)
    }

    /// The pixel at (x, y), reads outside the valid region clamped to its edge, a stuck
    /// pixel read as the median of its good neighbours.
    #[inline]
    pub fn at(&self, x: i64, y: i64) -> f32 {
        if let Some(defects) = &self.defects {
            let v = self.valid;
            let xc = x.clamp(v.x0 as i64, v.x1 as i64 - 1);
            let yc = y.clamp(v.y0 as i64, v.y1 as i64 - 1);
            if defects.is_defect(xc as usize, yc as usize) {
                return self.corrected(defects, xc, yc);
            }
        }
        self.raw_at(x, y)
    }

    /// The pixel as stored (no defect corrected), reads outside the valid region clamped.
    #[inline]
    pub fn raw_at(&self, x: i64, y: i64) -> f32 {
        let v = self.valid;
        let x = x.clamp(v.x0 as i64, v.x1 as i64 - 1) as usize;
        let y = y.clamp(v.y0 as i64, v.y1 as i64 - 1) as usize;
        let i = self.row_start(y) + x;
        with_samples!(self, d, s, d[i].f32() * s, packed(unpack) => unpack(d, i) as f32 * s)
    }

    /// The stuck pixel (x, y) as the median of its neighbours inside the valid region that
    /// are not stuck themselves.
    fn corrected(&self, defects: &DefectMap, x: i64, y: i64) -> f32 {
        let mut good = [0.0f32; 8];
        let mut n = 0;
        for (dx, dy) in defects::NEIGHBOURS {
            let (nx, ny) = (x + dx, y + dy);
            if self.inside(nx as f64, ny as f64, 0.0)
                && !defects.is_defect(nx as usize, ny as usize)
            {
                good[n] = self.raw_at(nx, ny);
                n += 1;
            }
        }
        defects::median(&mut good[..n]).unwrap_or_else(|| self.raw_at(x, y))
    }

    #[inline]
    pub fn inside(&self, x: f64, y: f64, margin: f64) -> bool {
        let v = self.valid;
        x >= v.x0 as f64 + margin
            && y >= v.y0 as f64 + margin
            && x <= v.x1 as f64 - 1.0 - margin
            && y <= v.y1 as f64 - 1.0 - margin
    }

    /// Bilinear sample at (x, y), pixel centres at integers.
    #[inline]
    pub fn bilinear(&self, x: f64, y: f64) -> f32 {
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = ((x - x0) as f32, (y - y0) as f32);
        let (xi, yi) = (x0 as i64, y0 as i64);
        let a = self.at(xi, yi);
        let b = self.at(xi + 1, yi);
        let c = self.at(xi, yi + 1);
        let d = self.at(xi + 1, yi + 1);
        (a * (1.0 - fx) + b * fx) * (1.0 - fy) + (c * (1.0 - fx) + d * fx) * fy
    }

    /// Median of a strided sample of the pixels: the typical background.
    pub fn median_level(&self) -> f32 {
        let mut v: Vec<f32> = with_samples!(
            self,
            d,
            s,
            d.iter().step_by(97).map(|&v| v.f32() * s).collect(),
            packed(unpack) => (0..self.width * self.height)
                .step_by(97)
                .map(|i| unpack(d, i) as f32 * s)
                .collect()
        );
        v.sort_by(|a, b| a.total_cmp(b));
        v[v.len() / 2]
    }
}

#[cfg(test)]
mod tests {
    use super::jet::MAX_RADIUS;
    use super::*;

    /// The jet's run decoder against the pixel-at-a-time one, from every phase of a
    /// packed group and for every run length a window row has.
    #[test]
    fn packed_runs_decode_as_single_pixels_do() {
        let bytes: Vec<u8> = (0..600u32)
            .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8)
            .collect();
        let lut = crate::footage::cine::p10_table();
        let p12 = Samples::Packed12(&bytes, 1.0);
        let p10 = Samples::Packed10(&bytes, lut, 1.0);
        for start in 0..9 {
            for n in 1..=2 * MAX_RADIUS + 1 {
                let mut run = vec![0u16; n];
                assert!(unpack_run(&p12, start, &mut run));
                let single: Vec<u16> = (start..start + n).map(|i| packed::p12(&bytes, i)).collect();
                assert_eq!(run, single, "packed 12 from {start}, {n} pixels");
                assert!(unpack_run(&p10, start, &mut run));
                let single: Vec<u16> = (start..start + n)
                    .map(|i| packed::p10(&bytes, lut, i))
                    .collect();
                assert_eq!(run, single, "packed 10 from {start}, {n} pixels");
            }
        }
        assert!(!unpack_run(&Samples::U8(&bytes, 1.0), 0, &mut [0u16; 4]));
    }

    /// A line read at once equals the same pixels read one by one, stuck pixels corrected
    /// alike, for each stored sample kind, along rows and columns, inside and past the edge.
    #[test]
    fn lines_read_as_pixels_do() {
        let (w, h) = (24usize, 16usize);
        let bytes: Vec<u8> = (0..w * h * 2)
            .map(|i| (i as u32).wrapping_mul(2654435761).rotate_right(11) as u8)
            .collect();
        let words: Vec<u16> = bytes
            .chunks(2)
            .map(|c| u16::from(c[0]) << 4 | u16::from(c[1] >> 4))
            .collect();
        let stuck = Arc::new(DefectMap::new(&[[5, 3], [6, 3], [9, 7], [0, 2], [23, 15]]));
        let images = [
            Image::from_u8(w, h, 8, &bytes[..w * h]),
            Image::from_u16(w, h, 12, &words[..w * h]),
            Image::from_packed12(w, h, 12, &bytes[..w * h * 3 / 2]),
        ];
        for img in images {
            let img = img.with_defects(&stuck);
            let mut line = vec![0.0f32; 12];
            for (start, step) in [
                ((0, 3), (1, 0)),
                ((2, 7), (1, 0)),
                ((9, 0), (0, 1)),
                ((0, 2), (0, 1)),
                ((5, 1), (0, 1)),
                ((18, 15), (1, 0)),
                ((-3, 2), (1, 0)),
            ] {
                img.line_into(start, step, &mut line);
                for (i, &v) in line.iter().enumerate() {
                    let i = i as i64;
                    let one = img.at(start.0 + i * step.0, start.1 + i * step.1);
                    assert_eq!(v, one, "line from {start:?} by {step:?}, pixel {i}");
                }
            }
        }
    }

    /// Packed 12-bit pixels read in place give what the same pixels unpacked give, through
    /// every accessor (a width that is odd puts pairs across rows).
    #[test]
    fn packed_12_bit_pixels_read_as_their_unpacked_values() {
        let (w, h) = (37, 30);
        let values: Vec<u16> = (0..w * h)
            .map(|i| ((i * 2654435761) % 4096) as u16)
            .collect();
        let packed: Vec<u8> = values
            .chunks_exact(2)
            .flat_map(|p| {
                let (a, b) = (p[0], p[1]);
                [(a >> 4) as u8, (((a & 15) << 4) | (b >> 8)) as u8, b as u8]
            })
            .collect();
        let img = Image::from_packed12(w, h, 12, &packed);
        let want = Image::from_u16(w, h, 12, &values);
        for (x, y) in [(0, 0), (1, 0), (36, 0), (0, 1), (17, 13), (36, 29)] {
            assert_eq!(img.at(x, y), want.at(x, y), "({x}, {y})");
        }
        let (mut a, mut b) = (vec![0.0; w], vec![0.0; w]);
        img.row_f32(7, &mut a);
        want.row_f32(7, &mut b);
        assert_eq!(a, b);
        assert_eq!(img.to_f32(), want.to_f32());
        assert_eq!(img.median_level(), want.median_level());
        assert_eq!(
            img.crop(3, 4, 20, 9).to_f32(),
            want.crop(3, 4, 20, 9).to_f32()
        );
        for sigma in [0.8, 1.2, 2.0] {
            let k = Kernels::new(sigma);
            for (x, y) in [(18, 14), (2, 2), (30, 25)] {
                let (p, q) = (Jet::at(&img, &k, x, y), Jet::at(&want, &k, x, y));
                assert_eq!(
                    [p.rx, p.ryy, p.rxy],
                    [q.rx, q.ryy, q.rxy],
                    "σ {sigma} ({x}, {y})"
                );
            }
        }
    }
}
