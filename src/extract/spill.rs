//! What a long recording keeps out of memory between tracking and measurement (the scale
//! and the rest axis need every frame before any frame can be measured).
//!
//! Tracking hands each frame's [`Tracked`] row to a [`TrackLog`] [`ROW_BLOCK`] rows at a
//! time, and each block is parked, rows and curves, in one temporary [`Spill`] file,
//! unlinked as soon as it is made (nothing is left behind however the process ends); only
//! without a temporary folder do they stay in memory. Parking cost nothing measurable
//! (an 800-frame 1024² and a 70 000-frame 256² recording extracted as fast as with their
//! curves in memory), while curves held in memory cost twice their bytes in the
//! allocator. The log hands the rows back in frame order, and each row's curve, rerooted
//! once the final axis is known. The numbers round-trip exactly (f64 bytes), so parking
//! never changes a result. Statistics over every frame keep a [`Decimated`] sample, so
//! that no pass holds a value per frame either.

use super::centreline::Curve;
use super::Tracked;
use rayon::prelude::*;
use std::borrow::Cow;
use std::io::Write;
use std::os::unix::fs::FileExt;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// Rows a chunk hands over at once, and the rows read back at once.
pub const ROW_BLOCK: usize = 1024;

/// One parked row: frame, flags, where its curve lies, base, midline, the end and the two
/// line measures, each as its 8 bytes.
const ROW_BYTES: usize = 104;

/// Where one parked curve lies in the file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Parked {
    at: u64,
    points: u32,
}

/// The temporary file of parked curves and rows.
pub struct Spill {
    file: Mutex<(std::fs::File, u64)>,
    reader: std::fs::File,
}

impl Spill {
    /// A new, already unlinked, file in the system's temporary folder.
    pub fn new() -> std::io::Result<Spill> {
        static COUNT: AtomicUsize = AtomicUsize::new(0);
        let path = std::env::temp_dir().join(format!(
            ".beamscope-curves-{}-{}",
            std::process::id(),
            COUNT.fetch_add(1, Ordering::Relaxed)
        ));
        let file = std::fs::File::options()
            .read(true)
            .write(true)
            .create_new(true)
            .open(&path)?;
        let _ = std::fs::remove_file(&path);
        let reader = file.try_clone()?;
        Ok(Spill {
            file: Mutex::new((file, 0)),
            reader,
        })
    }

    fn append(&self, buf: &[u8]) -> std::io::Result<u64> {
        let mut file = self.file.lock().unwrap_or_else(|e| e.into_inner());
        let at = file.1;
        file.0.write_all(buf)?;
        file.1 += buf.len() as u64;
        Ok(at)
    }

    fn park(&self, c: &Curve) -> std::io::Result<Parked> {
        let mut buf = Vec::with_capacity(16 + 24 * c.points.len());
        buf.extend(c.end_s.to_le_bytes());
        buf.extend(c.residual_px.to_le_bytes());
        for (p, s) in c.points.iter().zip(&c.s) {
            buf.extend(p[0].to_le_bytes());
            buf.extend(p[1].to_le_bytes());
            buf.extend(s.to_le_bytes());
        }
        Ok(Parked {
            at: self.append(&buf)?,
            points: c.points.len() as u32,
        })
    }

    fn fetch(&self, p: Parked) -> std::io::Result<Curve> {
        let n = p.points as usize;
        let mut buf = vec![0u8; 16 + 24 * n];
        self.reader.read_exact_at(&mut buf, p.at)?;
        let f = |i: usize| f64::from_le_bytes(buf[8 * i..8 * i + 8].try_into().unwrap());
        let (mut points, mut s) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for k in 0..n {
            points.push([f(2 + 3 * k), f(3 + 3 * k)]);
            s.push(f(4 + 3 * k));
        }
        Ok(Curve {
            points,
            s,
            end_s: f(0),
            residual_px: f(1),
            // the row keeps them (Tracked::end_blur_px, Tracked::end_on_block)
            end_blur_px: None,
            end_on_block: false,
        })
    }

    /// Parks a block of consecutive rows and their curves.
    pub fn put_rows(&self, rows: Vec<Tracked>) -> std::io::Result<Segment> {
        let n = rows.len();
        let mut buf = Vec::with_capacity(n * ROW_BYTES);
        for mut t in rows {
            if let Some(c) = t.curve.take() {
                t.parked = Some(self.park(&c)?);
            }
            encode_row(&t, &mut buf);
        }
        Ok(Segment::Parked {
            at: self.append(&buf)?,
            rows: n,
        })
    }
}

fn encode_row(t: &Tracked, buf: &mut Vec<u8>) {
    let start = buf.len();
    let flags = u64::from(t.base_px.is_some())
        | u64::from(t.midline.is_some()) << 1
        | u64::from(t.parked.is_some()) << 2
        | u64::from(t.end.is_some()) << 3
        | u64::from(t.acquired) << 4
        | u64::from(t.end_cut) << 5
        | u64::from(t.end_blur_px.is_some()) << 6
        | u64::from(t.end_on_block) << 7;
    let midline = t.midline.unwrap_or_default();
    let (end_s, end) = t.end.unwrap_or_default();
    let parked = t.parked.unwrap_or(Parked { at: 0, points: 0 });
    buf.extend((t.frame as u64).to_le_bytes());
    buf.extend(flags.to_le_bytes());
    buf.extend(parked.at.to_le_bytes());
    buf.extend(u64::from(parked.points).to_le_bytes());
    for v in [
        t.base_px.unwrap_or_default(),
        midline[0],
        midline[1],
        end_s,
        end[0],
        end[1],
        t.found_fraction,
        t.median_strength,
        t.end_blur_px.unwrap_or_default(),
    ] {
        buf.extend(v.to_le_bytes());
    }
    debug_assert_eq!(buf.len() - start, ROW_BYTES);
}

fn decode_row(b: &[u8]) -> Tracked {
    let u = |i: usize| u64::from_le_bytes(b[8 * i..8 * i + 8].try_into().unwrap());
    let f = |i: usize| f64::from_bits(u(i));
    let flags = u(1);
    let has = |bit: u32| flags >> bit & 1 == 1;
    Tracked {
        frame: u(0) as usize,
        base_px: has(0).then(|| f(4)),
        midline: has(1).then(|| [f(5), f(6)]),
        curve: None,
        parked: has(2).then(|| Parked {
            at: u(2),
            points: u(3) as u32,
        }),
        end: has(3).then(|| (f(7), [f(8), f(9)])),
        found_fraction: f(10),
        median_strength: f(11),
        acquired: has(4),
        end_cut: has(5),
        end_blur_px: has(6).then(|| f(12)),
        end_on_block: has(7),
    }
}

/// A run of consecutive rows, in memory or in the spill.
pub enum Segment {
    Memory(Vec<Tracked>),
    Parked { at: u64, rows: usize },
}

impl Segment {
    fn len(&self) -> usize {
        match self {
            Segment::Memory(v) => v.len(),
            Segment::Parked { rows, .. } => *rows,
        }
    }
}

/// Moves a curve tracked on the setup's axis onto the final one.
pub type Reroot = Box<dyn Fn(&Curve) -> Curve + Send + Sync>;

/// Every tracked frame in order, and its curve on the final rest axis once
/// [`TrackLog::reroot_all`] has set it. A row or curve that cannot be read back is taken as
/// lost and remembered: [`TrackLog::failure`] says so, and extraction then stops with the
/// error.
pub struct TrackLog {
    segments: Vec<Segment>,
    spill: Option<Spill>,
    reroot: Option<Reroot>,
    failed: Mutex<Option<String>>,
}

impl TrackLog {
    pub fn new(segments: Vec<Segment>, spill: Option<Spill>) -> TrackLog {
        TrackLog {
            segments,
            spill,
            reroot: None,
            failed: Mutex::new(None),
        }
    }

    pub fn len(&self) -> usize {
        self.segments.iter().map(Segment::len).sum()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The rows in frame order: borrowed where held in memory, read back where parked.
    pub fn iter(&self) -> Rows<'_> {
        Rows {
            log: self,
            segment: 0,
            pos: 0,
            buf: Vec::new(),
            buf_start: 0,
            buf_rows: 0,
        }
    }

    fn fail(&self, why: String) {
        self.failed
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .get_or_insert(why);
    }

    /// A row's curve, or None where none was tracked.
    pub fn curve<'l>(&self, t: &Cow<'l, Tracked>) -> Option<Cow<'l, Curve>> {
        match t {
            Cow::Borrowed(t) => self.curve_of(t),
            // a row read back has its curve parked: read back too, owned already
            Cow::Owned(t) => self.curve_of(t).map(|c| Cow::Owned(c.into_owned())),
        }
    }

    fn curve_of<'t>(&self, t: &'t Tracked) -> Option<Cow<'t, Curve>> {
        match (&t.curve, t.parked, &self.spill) {
            // a curve held in memory was moved onto the final axis where it lies
            (Some(c), _, _) => Some(Cow::Borrowed(c)),
            (None, Some(p), Some(spill)) => match spill.fetch(p) {
                Ok(c) => Some(Cow::Owned(match &self.reroot {
                    Some(f) => f(&c),
                    None => c,
                })),
                Err(e) => {
                    self.fail(format!(
                        "frame {}: its curve, parked in a temporary file, could not be read back: {e}",
                        t.frame
                    ));
                    None
                }
            },
            _ => None,
        }
    }

    /// `f` of each of `rows` (this log's, in frame order) and its curve, on every core
    /// [`ROW_BLOCK`] rows at a time, parked curves read back and rerooted there too; the
    /// results are handed on in frame order. The passes after tracking measure every
    /// frame's curve; on one core they were most of the slowdown that decision 0020's
    /// "Speed" measured.
    pub fn par_map<'l, R: Send + 'l>(
        &'l self,
        mut rows: impl Iterator<Item = Cow<'l, Tracked>> + 'l,
        f: impl Fn(Cow<'l, Tracked>, Option<Cow<'l, Curve>>) -> R + Sync + 'l,
    ) -> impl Iterator<Item = R> + 'l {
        std::iter::from_fn(move || {
            let block: Vec<Cow<'l, Tracked>> = rows.by_ref().take(ROW_BLOCK).collect();
            if block.is_empty() {
                return None;
            }
            let results: Vec<R> = block
                .into_par_iter()
                .map(|t| {
                    let c = self.curve(&t);
                    f(t, c)
                })
                .collect();
            Some(results)
        })
        .flatten()
    }

    /// Moves every curve onto the final axis: those in memory now, once; parked ones as
    /// they are read back.
    pub fn reroot_all(&mut self, reroot: Option<Reroot>) {
        if let Some(f) = &reroot {
            for s in &mut self.segments {
                if let Segment::Memory(rows) = s {
                    for c in rows.iter_mut().filter_map(|t| t.curve.as_mut()) {
                        *c = f(c);
                    }
                }
            }
        }
        self.reroot = reroot;
    }

    /// The first row or curve that could not be read back, if any.
    pub fn failure(&self) -> Option<String> {
        self.failed
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }
}

/// The rows of a [`TrackLog`] in frame order, parked ones read [`ROW_BLOCK`] at a time.
pub struct Rows<'l> {
    log: &'l TrackLog,
    segment: usize,
    pos: usize,
    buf: Vec<u8>,
    buf_start: usize,
    buf_rows: usize,
}

impl<'l> Iterator for Rows<'l> {
    type Item = Cow<'l, Tracked>;

    fn next(&mut self) -> Option<Cow<'l, Tracked>> {
        loop {
            match self.log.segments.get(self.segment)? {
                Segment::Memory(rows) => {
                    if let Some(t) = rows.get(self.pos) {
                        self.pos += 1;
                        return Some(Cow::Borrowed(t));
                    }
                }
                &Segment::Parked { at, rows } => {
                    if self.pos < rows {
                        if self.pos >= self.buf_start + self.buf_rows {
                            let n = (rows - self.pos).min(ROW_BLOCK);
                            self.buf.resize(n * ROW_BYTES, 0);
                            let spill = self.log.spill.as_ref()?;
                            let offset = at + (self.pos * ROW_BYTES) as u64;
                            if let Err(e) = spill.reader.read_exact_at(&mut self.buf, offset) {
                                self.log.fail(format!(
                                    "tracked frames parked in a temporary file could not be read back: {e}"
                                ));
                                return None;
                            }
                            (self.buf_start, self.buf_rows) = (self.pos, n);
                        }
                        let k = self.pos - self.buf_start;
                        self.pos += 1;
                        return Some(Cow::Owned(decode_row(
                            &self.buf[k * ROW_BYTES..(k + 1) * ROW_BYTES],
                        )));
                    }
                }
            }
            (self.segment, self.pos, self.buf_start, self.buf_rows) = (self.segment + 1, 0, 0, 0);
        }
    }
}

/// An evenly spaced sample of a stream of unknown length: every item while there are at
/// most `cap`, then every second, fourth, … (the stride doubles each time the sample
/// fills). A statistic of a long recording is so taken over all of it in bounded memory,
/// and over exactly its items where there are at most `cap`.
#[derive(Debug, Clone)]
pub struct Decimated<T> {
    items: Vec<T>,
    stride: usize,
    seen: usize,
    cap: usize,
}

/// Items a [`Decimated`] sample keeps at most: a quarter of a million frames.
pub const SAMPLE_CAP: usize = 1 << 18;

impl<T> Default for Decimated<T> {
    fn default() -> Self {
        Decimated::with_cap(SAMPLE_CAP)
    }
}

impl<T> Decimated<T> {
    pub fn with_cap(cap: usize) -> Decimated<T> {
        Decimated {
            items: Vec::new(),
            stride: 1,
            seen: 0,
            cap: cap.max(2),
        }
    }

    pub fn push(&mut self, item: T) {
        if self.seen.is_multiple_of(self.stride) {
            self.items.push(item);
            if self.items.len() > self.cap {
                let mut k = 0;
                self.items.retain(|_| {
                    k += 1;
                    k % 2 == 1
                });
                self.stride *= 2;
            }
        }
        self.seen += 1;
    }

    /// Items pushed, kept or not.
    pub fn seen(&self) -> usize {
        self.seen
    }

    pub fn items(&self) -> &[T] {
        &self.items
    }

    pub fn into_items(self) -> Vec<T> {
        self.items
    }
}

/// Each item with the keys of its neighbours in the stream (None at the ends): what a
/// central difference needs, one item of look-ahead.
pub fn with_neighbours<I: Iterator, K: Copy>(
    items: I,
    key: impl Fn(&I::Item) -> K,
) -> impl Iterator<Item = (Option<K>, I::Item, Option<K>)> {
    let mut items = items.map(move |x| {
        let k = key(&x);
        (x, k)
    });
    let mut ahead = items.next();
    let mut before: Option<K> = None;
    std::iter::from_fn(move || {
        let (item, k) = ahead.take()?;
        ahead = items.next();
        let prev = before.replace(k);
        Some((prev, item, ahead.as_ref().map(|a| a.1)))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn curve(shift: f64) -> Curve {
        Curve {
            points: (0..50)
                .map(|i| [i as f64 * 1.5 + shift, (i as f64).sin() * 3.7])
                .collect(),
            s: (0..50).map(|i| i as f64 * 1.5001).collect(),
            end_s: 73.25,
            residual_px: 0.031,
            end_blur_px: Some(0.7),
            end_on_block: false,
        }
    }

    #[test]
    fn a_parked_curve_comes_back_bit_for_bit() {
        let spill = Spill::new().unwrap();
        let curve = curve(0.1);
        let first = spill.park(&curve).unwrap();
        let second = spill.park(&curve).unwrap();
        assert_ne!(first, second);
        for p in [second, first] {
            let back = spill.fetch(p).unwrap();
            assert_eq!(back.points, curve.points);
            assert_eq!(back.s, curve.s);
            assert_eq!(
                (back.end_s, back.residual_px),
                (curve.end_s, curve.residual_px)
            );
        }
    }

    #[test]
    fn parked_rows_come_back_in_order_with_their_curves() {
        let spill = Spill::new().unwrap();
        let row = |i: usize| Tracked {
            frame: i,
            base_px: (!i.is_multiple_of(3)).then_some(i as f64 * 0.37 - 1.0),
            midline: (!i.is_multiple_of(5)).then_some([0.6, -0.8 + i as f64 * 1e-9]),
            curve: (!i.is_multiple_of(7)).then(|| curve(i as f64)),
            parked: None,
            end: (!i.is_multiple_of(7)).then_some((73.25, [i as f64, -f64::MIN_POSITIVE])),
            found_fraction: 1.0 - i as f64 / 1e5,
            median_strength: 12.5 + i as f64,
            acquired: i.is_multiple_of(11),
            end_cut: i.is_multiple_of(13),
            end_blur_px: (!i.is_multiple_of(17)).then_some(0.7 + i as f64 * 1e-4),
            end_on_block: i.is_multiple_of(19),
        };
        // two whole blocks and a part
        let total = 2 * ROW_BLOCK + 100;
        let mut segments = Vec::new();
        for start in (0..total).step_by(ROW_BLOCK) {
            let block: Vec<Tracked> = (start..(start + ROW_BLOCK).min(total)).map(row).collect();
            segments.push(spill.put_rows(block).unwrap());
        }
        let log = TrackLog::new(segments, Some(spill));
        assert_eq!(log.len(), total);
        let mut n = 0;
        for (i, t) in log.iter().enumerate() {
            let want = row(i);
            assert_eq!(
                (t.frame, t.base_px, t.midline, t.end, t.acquired, t.end_cut),
                (
                    want.frame,
                    want.base_px,
                    want.midline,
                    want.end,
                    want.acquired,
                    want.end_cut
                )
            );
            assert_eq!(t.end_blur_px, want.end_blur_px, "frame {i}");
            assert_eq!(t.end_on_block, want.end_on_block, "frame {i}");
            assert_eq!(
                (t.found_fraction, t.median_strength),
                (want.found_fraction, want.median_strength)
            );
            assert_eq!(
                log.curve(&t).map(|c| c.points.clone()),
                want.curve.map(|c| c.points)
            );
            n += 1;
        }
        assert_eq!(n, total);
        assert_eq!(log.failure(), None);
    }

    #[test]
    fn a_decimated_sample_is_evenly_spaced_and_bounded() {
        let mut d = Decimated::with_cap(8);
        for i in 0..5 {
            d.push(i);
        }
        assert_eq!(d.items(), &[0, 1, 2, 3, 4]);
        for i in 5..100 {
            d.push(i);
        }
        assert_eq!(d.seen(), 100);
        // stride 16 after three halvings: 0, 16, …, 96
        assert_eq!(d.items(), &[0, 16, 32, 48, 64, 80, 96]);
    }

    #[test]
    fn neighbours_are_the_items_either_side() {
        let v: Vec<_> = with_neighbours([1, 2, 3].into_iter(), |x| *x * 10).collect();
        assert_eq!(
            v,
            [
                (None, 1, Some(20)),
                (Some(10), 2, Some(30)),
                (Some(20), 3, None)
            ]
        );
        assert_eq!(with_neighbours(std::iter::empty::<u8>(), |x| *x).count(), 0);
    }
}
