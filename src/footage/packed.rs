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

/// A 10-bit code's value: one entry a code, so that a masked code indexes it unchecked.
pub type P10Table = [u16; 1024];

/// Pixel `i` of packed 10-bit codes, through the table `lut` to its value.
#[inline(always)]
pub fn p10(b: &[u8], lut: &P10Table, i: usize) -> u16 {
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

/// The 40 bits of 10-bit group `g` (four codes, the first in the high bits): one 8-byte
/// load where the buffer has the bytes past the group, else the group's five bytes.
#[inline(always)]
fn p10_group(b: &[u8], g: usize) -> u64 {
    let at = 5 * g;
    match b.get(at..at + 8) {
        Some(w) => u64::from_be_bytes([w[0], w[1], w[2], w[3], w[4], w[5], w[6], w[7]]) >> 24,
        None => b[at..at + 5].iter().fold(0u64, |v, &x| (v << 8) | x as u64),
    }
}

/// Pixels `start..start + out.len()` of packed 10-bit codes through `lut`, a group of four
/// at a time: each group loaded once, also the partial ones at either end of the run (the
/// jet's window rows are 7–15 px, so the ends are most of a run; a pixel at a time there
/// made unpacking a sixth of a packed 10-bit extraction).
pub fn p10_run(b: &[u8], lut: &P10Table, start: usize, out: &mut [u16]) {
    let code = |v: u64, m: usize| lut[((v >> (30 - 10 * m)) & 0x3ff) as usize];
    let (n, mut g, mut k) = (out.len(), start / 4, 0);
    let first = start % 4;
    if first != 0 && n > 0 {
        let v = p10_group(b, g);
        for m in first..(first + n).min(4) {
            out[k] = code(v, m);
            k += 1;
        }
        g += 1;
    }
    for quad in out[k..].chunks_exact_mut(4) {
        let v = p10_group(b, g);
        quad[0] = code(v, 0);
        quad[1] = code(v, 1);
        quad[2] = code(v, 2);
        quad[3] = code(v, 3);
        (g, k) = (g + 1, k + 4);
    }
    if k < n {
        let v = p10_group(b, g);
        for (m, o) in out[k..].iter_mut().enumerate() {
            *o = code(v, m);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Bytes from a fixed linear congruential sequence: every bit pattern, no pattern.
    fn bytes(n: usize) -> Vec<u8> {
        let mut x = 0x2545_f491_u32;
        (0..n)
            .map(|_| {
                x = x.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                (x >> 24) as u8
            })
            .collect()
    }

    /// Runs of every start and length, up to the buffer's last byte (where the 8-byte
    /// load must fall back), against the pixel-at-a-time readers.
    #[test]
    fn runs_decode_as_the_pixels_do_at_every_start_and_length() {
        let lut: P10Table = std::array::from_fn(|c| (c as u16).wrapping_mul(37) % 4096);
        // 10-bit: 8 groups of four, 32 pixels in 40 bytes
        let b10 = bytes(40);
        let b12 = bytes(48);
        for start in 0..32 {
            for len in 0..=32 - start {
                let mut run = vec![0u16; len];
                p10_run(&b10, &lut, start, &mut run);
                let one: Vec<u16> = (start..start + len).map(|i| p10(&b10, &lut, i)).collect();
                assert_eq!(run, one, "10-bit from {start}, {len} px");
                p12_run(&b12, start, &mut run);
                let one: Vec<u16> = (start..start + len).map(|i| p12(&b12, i)).collect();
                assert_eq!(run, one, "12-bit from {start}, {len} px");
            }
        }
        // the codes' order within a group: 0x3ff, 0, 0x155, 0x2aa
        let group = [0xff, 0xc0, 0x05, 0x56, 0xaa];
        let id: P10Table = std::array::from_fn(|c| c as u16);
        let mut out = [0u16; 4];
        p10_run(&group, &id, 0, &mut out);
        assert_eq!(out, [0x3ff, 0, 0x155, 0x2aa]);
    }
}
