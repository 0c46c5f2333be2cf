//! Packed pixels as cameras store them, decoded by pixel index: Photron's and Phantom's
//! 12-bit pairs (two pixels in three bytes, the first pixel's high bits first) and
//! Phantom's 10-bit groups (four codes in five bytes, big-endian bit order, each looked up
//! in the camera's 10→12-bit table). One decoder for the readers that copy frames and for
//! the tracker's images that read mapped frames in place.

/// Pixel `i` of 12-bit pixels packed two to three bytes.
#[inline(always)]
pub fn p12(b: &[u8], i: usize) -> u16 {
    let at = 3 * (i / 2);
    if i.is_multiple_of(2) {
        ((b[at] as u16) << 4) | ((b[at + 1] as u16) >> 4)
    } else {
        (((b[at + 1] & 0x0f) as u16) << 8) | b[at + 2] as u16
    }
}

/// Pixel `i` of packed 10-bit codes, through the table `lut` (1024 entries) to its value.
#[inline(always)]
pub fn p10(b: &[u8], lut: &[u16], i: usize) -> u16 {
    let bit = 10 * (i % 4);
    let at = 5 * (i / 4) + bit / 8;
    let code = ((((b[at] as u16) << 8) | b[at + 1] as u16) >> (6 - bit % 8)) & 0x3ff;
    lut[code as usize]
}

/// Pixels `start..start + out.len()` of 12-bit packed pixels, a pair at a time.
pub fn p12_run(b: &[u8], start: usize, out: &mut [u16]) {
    let (n, mut i, mut k) = (out.len(), start, 0);
    if i % 2 == 1 && k < n {
        out[k] = p12(b, i);
        (i, k) = (i + 1, k + 1);
    }
    while k + 2 <= n {
        let at = 3 * (i / 2);
        let (b0, b1, b2) = (b[at] as u16, b[at + 1] as u16, b[at + 2] as u16);
        out[k] = (b0 << 4) | (b1 >> 4);
        out[k + 1] = ((b1 & 0x0f) << 8) | b2;
        (i, k) = (i + 2, k + 2);
    }
    if k < n {
        out[k] = p12(b, i);
    }
}

/// Pixels `start..start + out.len()` of packed 10-bit codes through `lut`, a group of four
/// at a time.
pub fn p10_run(b: &[u8], lut: &[u16], start: usize, out: &mut [u16]) {
    let (n, mut i, mut k) = (out.len(), start, 0);
    while k < n && i % 4 != 0 {
        out[k] = p10(b, lut, i);
        (i, k) = (i + 1, k + 1);
    }
    while k + 4 <= n {
        let g = &b[5 * (i / 4)..5 * (i / 4) + 5];
        let v = g.iter().fold(0u64, |v, &x| (v << 8) | x as u64);
        for (m, o) in out[k..k + 4].iter_mut().enumerate() {
            *o = lut[((v >> (30 - 10 * m)) & 0x3ff) as usize];
        }
        (i, k) = (i + 4, k + 4);
    }
    while k < n {
        out[k] = p10(b, lut, i);
        (i, k) = (i + 1, k + 1);
    }
}
