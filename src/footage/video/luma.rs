//! A video's grey decoded by FFmpeg itself, in order, for the `beamscope-luma` helper:
//! [`LumaDecoder`] wraps the C side (`luma.c`) and hands each picture's luma plane over as
//! the frame's grey, its levels spread to 0–255.
//!
//! OpenCV's `read()` turns every picture into BGR (swscale, then a copy into its `Mat`),
//! and the helper then turned that grey (`cvtColor`): on H.264 those two conversions and
//! the copies were a third of the helper's time, as much again as the tracker. The luma a
//! YUV picture carries is already the grey OpenCV computes (the BT.601 weights of the
//! same R, G, B), so where a stream's pixel format has an 8-bit luma plane (H.264, HEVC,
//! VP9, MJPEG, 8-bit grey) the frames are read in order through this decoder
//! ([`super::luma_reader`], in a helper that does not load OpenCV) and OpenCV serves other
//! formats and random access. `decode-rate`, the benchmark's yardstick, stays OpenCV's
//! `read()` loop.

use std::ffi::{c_char, c_int, CStr, CString};
use std::path::Path;
use std::ptr::NonNull;

#[repr(C)]
struct RawLuma {
    _opaque: [u8; 0],
}

extern "C" {
    fn bs_luma_open(
        path: *const c_char,
        threads: c_int,
        err: *mut c_char,
        len: usize,
    ) -> *mut RawLuma;
    fn bs_luma_next(v: *mut RawLuma, err: *mut c_char, len: usize) -> c_int;
    fn bs_luma_plane(
        v: *const RawLuma,
        stride: *mut c_int,
        width: *mut c_int,
        height: *mut c_int,
        full_range: *mut c_int,
    ) -> *const u8;
    fn bs_luma_close(v: *mut RawLuma);
    fn bs_luma_info(
        v: *const RawLuma,
        width: *mut c_int,
        height: *mut c_int,
        frames: *mut i64,
        rate_num: *mut c_int,
        rate_den: *mut c_int,
    );
}

/// What the container says of a stream, before any frame is decoded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StreamInfo {
    pub width: usize,
    pub height: usize,
    /// The container's count (or its duration times its rate): an estimate.
    pub frames_estimate: Option<u64>,
    /// The rate the container plays at, which is not the recording rate.
    pub container_rate_hz: Option<f64>,
}

const ERR_LEN: usize = 256;

/// `BEAMSCOPE_VIDEO_THREADS=N` sets the decoder's threads; unset or 0, FFmpeg chooses (a
/// thread a core and one more). For a machine shared with other work, and for an A/B of
/// the thread count (decision 0022).
pub const THREADS_ENV: &str = "BEAMSCOPE_VIDEO_THREADS";

fn decoder_threads() -> c_int {
    std::env::var(THREADS_ENV)
        .ok()
        .and_then(|v| v.trim().parse::<u16>().ok())
        .map_or(0, c_int::from)
}

fn message(err: &[c_char; ERR_LEN]) -> String {
    // SAFETY: the C side always writes a terminated string into the buffer it was given
    // (snprintf), and the buffer starts zeroed.
    unsafe { CStr::from_ptr(err.as_ptr()) }
        .to_string_lossy()
        .into_owned()
}

/// An open stream, decoded forward only; `next_index` is the frame the next
/// [`LumaDecoder::next_into`] returns.
pub struct LumaDecoder {
    raw: NonNull<RawLuma>,
    pub next_index: usize,
}

// SAFETY: the decoder is one FFmpeg context used by whichever single thread owns it;
// FFmpeg's contexts may move between threads, only not be shared.
unsafe impl Send for LumaDecoder {}

impl LumaDecoder {
    /// Opens `path` where its video stream has an 8-bit luma plane; otherwise (or where
    /// FFmpeg cannot open it) why not, for the caller to fall back to OpenCV.
    pub fn open(path: &Path) -> Result<Self, String> {
        let c_path = CString::new(path.as_os_str().as_encoded_bytes())
            .map_err(|_| "the path holds a NUL byte".to_string())?;
        let mut err = [0 as c_char; ERR_LEN];
        // SAFETY: both pointers live across the call; the C side copies what it keeps.
        let raw = unsafe {
            bs_luma_open(
                c_path.as_ptr(),
                decoder_threads(),
                err.as_mut_ptr(),
                ERR_LEN,
            )
        };
        NonNull::new(raw)
            .map(|raw| LumaDecoder { raw, next_index: 0 })
            .ok_or_else(|| message(&err))
    }

    /// The stream's size, count and rate as its container gives them.
    pub fn stream_info(&self) -> StreamInfo {
        let (mut w, mut h, mut n, mut num, mut den) = (0, 0, 0i64, 0, 1);
        // SAFETY: `raw` is open; the C side writes only the five values.
        unsafe {
            bs_luma_info(
                self.raw.as_ptr(),
                &mut w,
                &mut h,
                &mut n,
                &mut num,
                &mut den,
            )
        };
        let rate = (num > 0 && den > 0).then(|| f64::from(num) / f64::from(den));
        StreamInfo {
            width: w.max(0) as usize,
            height: h.max(0) as usize,
            frames_estimate: (n > 0).then_some(n as u64),
            container_rate_hz: rate.filter(|r| r.is_finite()),
        }
    }

    /// Decodes the next picture's grey into `grey` (resized to `width`·`height`): true, or
    /// false where the stream has ended. A picture of another size is an error (the
    /// container's size is what every frame is checked against).
    pub fn next_into(
        &mut self,
        (width, height): (usize, usize),
        grey: &mut Vec<u8>,
    ) -> Result<bool, String> {
        let mut err = [0 as c_char; ERR_LEN];
        // SAFETY: `raw` is open (closed only in drop); `err` outlives the call.
        let got = unsafe { bs_luma_next(self.raw.as_ptr(), err.as_mut_ptr(), ERR_LEN) };
        match got {
            0 => return Ok(false),
            1 => {}
            _ => return Err(message(&err)),
        }
        let (mut stride, mut w, mut h, mut full) = (0, 0, 0, 0);
        // SAFETY: after a picture was returned, the plane holds `h` rows of `stride` bytes
        // (FFmpeg's frame, valid until the next call on this decoder).
        let plane =
            unsafe { bs_luma_plane(self.raw.as_ptr(), &mut stride, &mut w, &mut h, &mut full) };
        if (w as usize, h as usize) != (width, height) || plane.is_null() || stride < w {
            return Err(format!(
                "frame is {w}×{h}, the container says {width}×{height}"
            ));
        }
        // SAFETY: as above; `stride ≥ w > 0` and rows do not overlap the output.
        let rows = unsafe {
            std::slice::from_raw_parts(plane, stride as usize * (h as usize - 1) + w as usize)
        };
        grey.resize(width * height, 0);
        for (out, row) in grey
            .chunks_exact_mut(width)
            .zip(rows.chunks(stride as usize))
        {
            if full != 0 {
                out.copy_from_slice(&row[..width]);
            } else {
                spread_mpeg_range(&row[..width], out);
            }
        }
        self.next_index += 1;
        Ok(true)
    }
}

/// Luma in MPEG range (16 black, 235 white) spread to 0–255, as swscale does on the way to
/// the BGR that OpenCV turns grey: 255/219 as 298/256, within one level of exact.
fn spread_mpeg_range(luma: &[u8], out: &mut [u8]) {
    for (o, &y) in out.iter_mut().zip(luma) {
        let y = y.clamp(16, 235) as u16 - 16;
        *o = ((y * 298 + 128) >> 8).min(255) as u8;
    }
}

impl Drop for LumaDecoder {
    fn drop(&mut self) {
        // SAFETY: opened by bs_luma_open and closed once, here.
        unsafe { bs_luma_close(self.raw.as_ptr()) }
    }
}

#[cfg(test)]
mod tests {
    use super::spread_mpeg_range;

    #[test]
    fn mpeg_range_spreads_to_full_within_one_level() {
        let luma: Vec<u8> = (0..=255).collect();
        let mut out = vec![0; 256];
        spread_mpeg_range(&luma, &mut out);
        assert_eq!((out[0], out[16], out[235], out[255]), (0, 0, 255, 255));
        for y in 16..=235u8 {
            let exact = (y as f64 - 16.0) * 255.0 / 219.0;
            assert!(
                (out[y as usize] as f64 - exact).abs() <= 1.0,
                "{y}: {}",
                out[y as usize]
            );
        }
        assert!(out.windows(2).all(|w| w[0] <= w[1]));
    }
}
