//! The header parsers never panic on corrupt input: thousands of deterministic mutations
//! (byte flips, splices, truncations) of the real camera headers in fixtures/external must
//! each give a header or a named error. This runs in every test run; the coverage-guided
//! search is `scripts/fuzz.sh` (cargo-fuzz targets in `fuzz/`), and whatever it finds is
//! added here as a regression case.

use beamscope::footage::cine;
use beamscope::footage::photron::{parse_cih_text, parse_cihx};
use std::path::Path;

struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        self.0 >> 17
    }
}

fn mutate(base: &[u8], rng: &mut Lcg) -> Vec<u8> {
    let mut b = base.to_vec();
    match rng.next() % 4 {
        0 => {
            for _ in 0..1 + rng.next() % 8 {
                let i = (rng.next() as usize) % b.len().max(1);
                b[i] = rng.next() as u8;
            }
        }
        1 => b.truncate((rng.next() as usize) % (b.len() + 1)),
        2 => {
            // overwrite a little-endian word with an extreme value
            let i = (rng.next() as usize) % b.len().saturating_sub(8).max(1);
            let v: u64 =
                [0, u64::MAX, u32::MAX as u64, 1 << 40, rng.next()][(rng.next() % 5) as usize];
            let n = (b.len() - i).min(8);
            b[i..i + n].copy_from_slice(&v.to_le_bytes()[..n]);
        }
        _ => {
            let (i, j) = (
                (rng.next() as usize) % b.len().max(1),
                (rng.next() as usize) % b.len().max(1),
            );
            let piece = b[i.min(j)..i.max(j)].to_vec();
            let k = (rng.next() as usize) % b.len().max(1);
            b.splice(k..k, piece);
        }
    }
    b
}

fn fixture(name: &str) -> Vec<u8> {
    std::fs::read(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("fixtures/external")
            .join(name),
    )
    .unwrap()
}

#[test]
fn mutated_cihx_cih_and_cine_headers_never_panic() {
    let mut rng = Lcg(2024);
    let p = Path::new("mutated");
    let cihx = [fixture("beam.cihx"), fixture("ball_12bit.cihx")];
    let cih = fixture("sample_60k_16bit.cih");
    let cine_file = fixture("chart1.cine");
    let cine_head = cine_file[..10600.min(cine_file.len())].to_vec();
    let mut errors = 0;
    for round in 0..3000 {
        let x = mutate(&cihx[round % 2], &mut rng);
        errors += parse_cihx(p, &x).is_err() as usize;
        let t = mutate(&cih, &mut rng);
        errors += parse_cih_text(p, &String::from_utf8_lossy(&t)).is_err() as usize;
        let c = mutate(&cine_head, &mut rng);
        errors += cine::parse_header(p, &c).is_err() as usize;
    }
    // the mutations are strong enough to break many headers, and every break was an Err
    assert!(errors > 1000, "only {errors} mutations were rejected");
}

#[test]
fn every_truncation_of_the_wrapped_cihx_and_the_cine_header_is_an_error_not_a_panic() {
    let p = Path::new("cut");
    let wrapped = fixture("beam.cihx");
    for n in 0..400.min(wrapped.len()) {
        let _ = parse_cihx(p, &wrapped[..n]);
    }
    let c = fixture("chart1.cine");
    for n in 0..300 {
        assert!(cine::parse_header(p, &c[..n]).is_err());
    }
}

/// Found by `scripts/fuzz.sh` (target cine_file): an image offset near 2^64 made the
/// reader's bounds arithmetic overflow (a panic in debug builds, a wrapped comparison in
/// release ones) instead of reporting the image outside the file.
#[test]
fn an_image_offset_at_the_end_of_the_address_space_is_a_named_error() {
    let dir = tempfile::tempdir().unwrap();
    let mut c = fixture("chart1.cine");
    let table = u32::from_le_bytes(c[32..36].try_into().unwrap()) as usize;
    for offset in [u64::MAX - 15, u64::MAX, (1 << 63) + 3] {
        c[table..table + 8].copy_from_slice(&offset.to_le_bytes());
        let path = dir.path().join("far.cine");
        std::fs::write(&path, &c).unwrap();
        let e = cine::Cine::open(&path)
            .err()
            .expect("no readable image")
            .to_string();
        assert!(
            e.contains("far.cine") && e.contains("image offset table") && e.contains("outside"),
            "{e}"
        );
    }
}
