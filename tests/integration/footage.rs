//! Footage readers against real camera files with independently read reference values
//! (fixtures/external/PROVENANCE.md), round trips of every writer, and bad input.

use beamscope::footage::photron::{parse_cih_text, parse_cihx, MrawWriter};
use beamscope::footage::sequence::{write_sequence, ImageFormat};
use beamscope::footage::{self, cine, FootageError, Frame, Pixels};
use std::path::{Path, PathBuf};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/external")
        .join(name)
}

#[test]
fn photron_16bit_binary_wrapped_cihx_matches_reference_pixels() {
    let mut src = footage::open(&fixture("beam.mraw")).unwrap();
    let info = src.info().clone();
    assert_eq!((info.width, info.height, info.frames), (1024, 80, 4));
    assert_eq!((info.storage_bits, info.effective_bits), (16, 12));
    assert_eq!(info.recording_rate_hz, Some(50000.0));
    assert!((info.shutter_s.unwrap() - 5e-6).abs() < 1e-12);
    let f0 = src.read_frame(0).unwrap();
    let first: Vec<u32> = (0..5).map(|c| f0.get(0, c)).collect();
    assert_eq!(first, [76, 83, 79, 63, 45]);
    assert_eq!(f0.get(40, 512), 2697);
    let f3 = src.read_frame(3).unwrap();
    assert_eq!(f3.get(79, 1023), 922);
    assert!((f3.time_s.unwrap() - 3.0 / 50000.0).abs() < 1e-15);
    // opening by the header finds the same footage
    let mut by_header = footage::open(&fixture("beam.cihx")).unwrap();
    assert_eq!(by_header.read_frame(3).unwrap(), f3);
}

#[test]
fn photron_12bit_packed_matches_reference_pixels() {
    let mut src = footage::open(&fixture("ball_12bit.mraw")).unwrap();
    let info = src.info().clone();
    assert_eq!((info.width, info.height, info.frames), (384, 384, 15));
    assert_eq!(info.storage_bits, 12);
    assert_eq!(info.recording_rate_hz, Some(30000.0));
    let f0 = src.read_frame(0).unwrap();
    assert_eq!((f0.get(0, 0), f0.get(0, 1)), (4095, 4095));
    let f14 = src.read_frame(14).unwrap();
    assert_eq!(f14.get(383, 383), 161);
    assert!(matches!(
        src.read_frame(15),
        Err(FootageError::OutOfRange { frames: 15, .. })
    ));
}

#[test]
fn text_cih_header_is_parsed_and_a_missing_mraw_is_named() {
    let path = fixture("sample_60k_16bit.cih");
    let text = std::fs::read_to_string(&path).unwrap();
    let h = parse_cih_text(&path, &text).unwrap();
    assert_eq!((h.width, h.height, h.frames), (896, 368, 12));
    assert_eq!((h.storage_bits, h.effective_bits), (16, 12));
    assert_eq!(h.recording_rate_hz, Some(60000.0));
    assert!((h.shutter_s.unwrap() - 1.0 / 800000.0).abs() < 1e-15);
    // `Key :Value` spacing and CRLF line ends
    let odd = text.replace(" : ", " :").replace('\n', "\r\n");
    assert_eq!(parse_cih_text(&path, &odd).unwrap().width, 896);
    let e = footage::open(&path).err().unwrap();
    let msg = e.to_string();
    assert!(matches!(e, FootageError::MissingPartner { .. }), "{msg}");
    assert!(msg.contains("sample_60k_16bit.mraw"), "{msg}");
}

#[test]
fn phantom_cine_packed_10bit_matches_reference_and_stands_the_right_way_up() {
    let path = fixture("chart1.cine");
    let bytes = std::fs::read(&path).unwrap();
    let h = cine::parse_header(&path, &bytes).unwrap();
    assert_eq!(h.image_offsets, vec![10520]);
    assert_eq!(
        u32::from_le_bytes(bytes[10520..10524].try_into().unwrap()),
        8,
        "annotation size"
    );
    assert_eq!(
        (h.width, h.height, h.packing),
        (2048, 1080, cine::CinePacking::Packed10)
    );
    assert_eq!(
        (h.real_bpp, h.black_level, h.white_level),
        (10, Some(64), Some(1014))
    );
    assert_eq!(h.frame_rate_hz, Some(25.0));
    let mut src = footage::open(&path).unwrap();
    let f = src.read_frame(0).unwrap();
    assert_eq!(f.bit_depth, 12);
    let Pixels::U16(p) = &f.pixels else {
        panic!("16-bit pixels expected")
    };
    assert!(p.iter().all(|&v| v <= 4095));
    // The ColorChecker's grey row is at the bottom: white patch left, black patch right.
    let mean = |x0: usize, y0: usize| -> f64 {
        let mut s = 0.0;
        for y in y0..y0 + 40 {
            for x in x0..x0 + 40 {
                s += f.get(y, x) as f64;
            }
        }
        s / 1600.0
    };
    let (white, black) = (mean(150, 960), mean(1700, 960));
    assert!(
        white > 3.0 * black,
        "white patch {white}, black patch {black}"
    );
}

fn synthetic_frame(index: usize, w: usize, h: usize, bits: u32) -> Frame {
    let max = (1u32 << bits) - 1;
    let v = |i: usize| ((i * 2654435761 + index * 40503) as u32 % (max + 1)) as u16;
    let pixels = if bits == 8 {
        Pixels::U8((0..w * h).map(|i| v(i) as u8).collect())
    } else {
        Pixels::U16((0..w * h).map(v).collect())
    };
    Frame {
        index,
        time_s: None,
        width: w,
        height: h,
        bit_depth: bits,
        pixels,
    }
}

#[test]
fn mraw_round_trips_are_bit_exact_at_8_12_and_16_bits() {
    let dir = tempfile::tempdir().unwrap();
    for (storage, effective) in [(8, 8), (12, 12), (16, 12), (16, 16)] {
        let stem = dir.path().join(format!("rt{storage}_{effective}"));
        let frames: Vec<Frame> = (0..3)
            .map(|i| synthetic_frame(i, 34, 20, effective))
            .collect();
        let mut w =
            MrawWriter::create(&stem, 34, 20, storage, effective, 1600.0, 1.0 / 8000.0).unwrap();
        for f in &frames {
            w.write(f).unwrap();
        }
        let raw = w.finish().unwrap();
        let mut src = footage::open(&raw).unwrap();
        assert_eq!(src.info().recording_rate_hz, Some(1600.0));
        assert!((src.info().shutter_s.unwrap() - 1.0 / 8000.0).abs() < 1e-12);
        assert_eq!(src.info().frames, 3);
        for f in &frames {
            let back = src.read_frame(f.index).unwrap();
            let a: Vec<u32> = (0..20 * 34).map(|i| f.get(i / 34, i % 34)).collect();
            let b: Vec<u32> = (0..20 * 34).map(|i| back.get(i / 34, i % 34)).collect();
            assert_eq!(
                a, b,
                "{storage}-bit storage, {effective} effective, frame {}",
                f.index
            );
        }
        // reading part of a frame into a frame that holds another one: the rows asked
        // for are this frame's, bit for bit
        let mut into = src.read_frame(2).unwrap();
        for f in &frames[..2] {
            src.read_rows_into(f.index, 5..13, &mut into).unwrap();
            assert_eq!(into.index, f.index);
            for row in 0..20 {
                let want = if (5..13).contains(&row) {
                    f
                } else {
                    &frames[2]
                };
                let a: Vec<u32> = (0..34).map(|c| want.get(row, c)).collect();
                let b: Vec<u32> = (0..34).map(|c| into.get(row, c)).collect();
                assert_eq!(a, b, "{storage}-bit, frame {}, row {row}", f.index);
            }
            frames_kept_after_partial_reads(&mut *src, f);
        }
        // every storage maps in place, window by window, with the pixels read_frame gives
        // (packed 12-bit pixels unpacked here by the layout: pairs in three bytes, the first
        // pixel's high byte first), and a window past the end is an error
        match src.map_frames(1..3) {
            Some(window) => {
                let window = window.unwrap();
                assert_eq!(
                    (window.width, window.height, window.bit_depth),
                    (34, 20, effective)
                );
                assert!(window.pixels(0).is_none() && window.pixels(3).is_none());
                for f in &frames[1..] {
                    let b: Vec<u32> = match window.pixels(f.index).unwrap() {
                        footage::MappedPixels::U8(p) => p.iter().map(|&v| v as u32).collect(),
                        footage::MappedPixels::U16(p) => p.iter().map(|&v| v as u32).collect(),
                        footage::MappedPixels::Packed12(p) => p
                            .chunks_exact(3)
                            .flat_map(|c| {
                                let (a, b, c) = (c[0] as u32, c[1] as u32, c[2] as u32);
                                [(a << 4) | (b >> 4), ((b & 15) << 8) | c]
                            })
                            .collect(),
                        footage::MappedPixels::Packed10(_) => panic!("MRAW is never 10-bit"),
                    };
                    let a: Vec<u32> = (0..20 * 34).map(|i| f.get(i / 34, i % 34)).collect();
                    assert_eq!(a, b, "mapped frame {}", f.index);
                }
                let e = src.map_frames(2..4).unwrap().err().unwrap().to_string();
                assert!(e.contains("has 3 frames"), "{e}");
            }
            None => panic!("{storage}-bit storage with {effective} bits does not map"),
        }
        let header = std::fs::read(stem.with_extension("cihx")).unwrap();
        assert_eq!(parse_cihx(&stem, &header).unwrap().storage_bits, storage);
    }
}

/// A whole-frame read after partial ones is still the whole frame.
fn frames_kept_after_partial_reads(src: &mut dyn footage::FrameSource, f: &Frame) {
    let back = src.read_frame(f.index).unwrap();
    let a: Vec<u32> = (0..20 * 34).map(|i| f.get(i / 34, i % 34)).collect();
    let b: Vec<u32> = (0..20 * 34).map(|i| back.get(i / 34, i % 34)).collect();
    assert_eq!(a, b, "frame {} read whole after partial reads", f.index);
}

/// A Photron-format reader other than ours accepts our files: pyMRAW, where installed.
/// scripts/test.sh installs it and sets BEAMSCOPE_REQUIRE_PYMRAW=1, making it mandatory.
#[test]
fn pymraw_reads_our_mraw_files() {
    let available = std::process::Command::new("python3")
        .args(["-c", "import pyMRAW, numpy"])
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    if !available {
        assert!(
            std::env::var_os("BEAMSCOPE_REQUIRE_PYMRAW").is_none(),
            "pyMRAW required but not importable"
        );
        eprintln!("pyMRAW not installed: cross-reader check not run");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    for (storage, effective) in [(8, 8), (12, 12), (16, 12)] {
        let stem = dir.path().join(format!("py{storage}"));
        let frames: Vec<Frame> = (0..2)
            .map(|i| synthetic_frame(i, 32, 16, effective))
            .collect();
        let mut w =
            MrawWriter::create(&stem, 32, 16, storage, effective, 1600.0, 1.0 / 8000.0).unwrap();
        for f in &frames {
            w.write(f).unwrap();
        }
        w.finish().unwrap();
        let script = format!(
            "import pyMRAW,sys\nimages, info = pyMRAW.load_video({:?})\nprint(int(info['Record Rate(fps)']), images.shape[0], images.shape[1], images.shape[2], int(images[1].astype('int64').sum()), int(images[0][3][5]))",
            stem.with_extension("cihx").display().to_string()
        );
        let out = std::process::Command::new("python3")
            .args(["-c", &script])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "pyMRAW failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = String::from_utf8_lossy(&out.stdout);
        let v: Vec<i64> = text
            .split_whitespace()
            .map(|t| t.parse().unwrap())
            .collect();
        let sum: i64 = (0..16 * 32)
            .map(|i| frames[1].get(i / 32, i % 32) as i64)
            .sum();
        assert_eq!(
            v,
            vec![1600, 2, 16, 32, sum, frames[0].get(3, 5) as i64],
            "{storage}-bit"
        );
    }
}

#[test]
fn png_and_tiff_sequences_round_trip_bit_exactly_in_frame_order() {
    let dir = tempfile::tempdir().unwrap();
    for (fmt, bits) in [
        (ImageFormat::Png, 8),
        (ImageFormat::Png, 16),
        (ImageFormat::Tiff, 8),
        (ImageFormat::Tiff, 16),
    ] {
        let sub = dir.path().join(format!("{fmt:?}{bits}"));
        // indices 2 and 10: numeric order must put frame 2 first
        let frames: Vec<Frame> = [0, 2, 10]
            .iter()
            .map(|&i| synthetic_frame(i, 17, 9, bits))
            .collect();
        write_sequence(&frames, &sub, fmt).unwrap();
        let mut src = footage::open(&sub).unwrap();
        assert_eq!(src.info().frames, 3);
        assert_eq!(src.info().recording_rate_hz, None);
        assert!(src.set_recording_rate(1600.0).is_none());
        for (k, f) in frames.iter().enumerate() {
            let back = src.read_frame(k).unwrap();
            assert_eq!(back.pixels, f.pixels, "{fmt:?} {bits}-bit frame {k}");
            // times follow the file numbers (0, 2, 10), not the order
            assert!((back.time_s.unwrap() - f.index as f64 / 1600.0).abs() < 1e-15);
        }
        assert!(src.info().warnings[0].contains("8 frame(s) missing from the numbering (1, 3-9)"));
        let glob = sub.join(format!(
            "frame_*.{}",
            if fmt == ImageFormat::Png {
                "png"
            } else {
                "tif"
            }
        ));
        assert_eq!(footage::open(&glob).unwrap().info().frames, 3);
    }
}

#[test]
fn truncated_or_contradicted_mraw_and_bad_headers_are_named_errors() {
    let dir = tempfile::tempdir().unwrap();
    let raw = std::fs::read(fixture("beam.mraw")).unwrap();
    let header = std::fs::read(fixture("beam.cihx")).unwrap();
    let frame_bytes = 1024 * 80 * 2;
    // truncated: 2.5 frames on disk of 4
    let t = dir.path().join("trunc.mraw");
    std::fs::write(&t, &raw[..frame_bytes * 5 / 2]).unwrap();
    std::fs::write(t.with_extension("cihx"), &header).unwrap();
    let mut src = footage::open(&t).unwrap();
    assert_eq!(src.info().frames, 2);
    let w = src.info().warnings.join(" ");
    assert!(
        w.contains("truncated") && w.contains("2 missing") && w.contains("partial"),
        "{w}"
    );
    assert_eq!(
        src.read_frame(1).unwrap().get(0, 0),
        footage::open(&fixture("beam.mraw"))
            .unwrap()
            .read_frame(1)
            .unwrap()
            .get(0, 0)
    );
    // longer than the header says: the header contradicts the file
    let l = dir.path().join("long.mraw");
    let mut longer = raw.clone();
    longer.extend_from_slice(&raw[..frame_bytes]);
    std::fs::write(&l, &longer).unwrap();
    std::fs::write(l.with_extension("cihx"), &header).unwrap();
    let e = footage::open(&l).err().unwrap().to_string();
    assert!(
        e.contains("long.cihx") && e.contains("frame count") && e.contains("bytes"),
        "{e}"
    );
    // unknown bit depth
    let cih = std::fs::read_to_string(fixture("sample_60k_16bit.cih"))
        .unwrap()
        .replace("Color Bit : 16", "Color Bit : 10");
    let e = parse_cih_text(Path::new("x.cih"), &cih)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("x.cih") && e.contains("bit depth") && e.contains("10"),
        "{e}"
    );
    // a .mraw with no header beside it
    let lone = dir.path().join("lone.mraw");
    std::fs::write(&lone, &raw[..frame_bytes]).unwrap();
    let e = footage::open(&lone).err().unwrap().to_string();
    assert!(e.contains("lone.mraw") && e.contains("lone.cihx"), "{e}");
    // garbage XML
    let e = parse_cihx(Path::new("bad.cihx"), b"<cih><imageDataInfo>")
        .unwrap_err()
        .to_string();
    assert!(e.contains("bad.cihx") && e.contains("XML"), "{e}");
    // wrapped CIHX whose XML block points past the end
    let mut w = header.clone();
    w[276..284].copy_from_slice(&(1u64 << 40).to_le_bytes());
    let e = parse_cihx(Path::new("wrap.cihx"), &w)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("CIHX XML block") && e.contains("past the end"),
        "{e}"
    );
}

#[test]
fn corrupt_cine_offset_tables_are_named_errors() {
    let path = fixture("chart1.cine");
    let bytes = std::fs::read(&path).unwrap();
    let dir = tempfile::tempdir().unwrap();
    // image count far beyond the file
    let mut b = bytes.clone();
    b[20..24].copy_from_slice(&u32::MAX.to_le_bytes());
    let e = cine::parse_header(Path::new("c.cine"), &b)
        .unwrap_err()
        .to_string();
    assert!(e.contains("c.cine") && e.contains("OffImageOffsets"), "{e}");
    // the single image offset points past the end
    let off_table = u32::from_le_bytes(bytes[32..36].try_into().unwrap()) as usize;
    let mut b = bytes.clone();
    b[off_table..off_table + 8].copy_from_slice(&(bytes.len() as u64 + 100).to_le_bytes());
    let p = dir.path().join("off.cine");
    std::fs::write(&p, &b).unwrap();
    let e = footage::open(&p).err().unwrap().to_string();
    assert!(
        e.contains("off.cine")
            && e.contains("image offset table")
            && e.contains("outside the file"),
        "{e}"
    );
    // not a CINE at all
    let e = cine::parse_header(Path::new("n.cine"), b"XX nothing")
        .unwrap_err()
        .to_string();
    assert!(e.contains("signature"), "{e}");
    // truncated inside the header
    assert!(cine::parse_header(Path::new("t.cine"), &bytes[..30]).is_err());
}

/// A minimal CINE file: header, bitmap header, a setup block with FrameRate, one offset table.
fn tiny_cine(w: usize, h: i32, bit_count: u16, compression: u32, rows: &[Vec<u8>]) -> Vec<u8> {
    let mut b = vec![0u8; 44 + 40];
    b[0..2].copy_from_slice(b"CI");
    b[20..24].copy_from_slice(&1u32.to_le_bytes());
    b[24..28].copy_from_slice(&44u32.to_le_bytes());
    let setup_off = 84usize;
    let setup_len = 900usize;
    b[28..32].copy_from_slice(&(setup_off as u32).to_le_bytes());
    let offsets_off = setup_off + setup_len;
    b[32..36].copy_from_slice(&(offsets_off as u32).to_le_bytes());
    b[44 + 4..44 + 8].copy_from_slice(&(w as i32).to_le_bytes());
    b[44 + 8..44 + 12].copy_from_slice(&h.to_le_bytes());
    b[44 + 14..44 + 16].copy_from_slice(&bit_count.to_le_bytes());
    b[44 + 16..44 + 20].copy_from_slice(&compression.to_le_bytes());
    let mut setup = vec![0u8; setup_len];
    setup[142..144].copy_from_slice(&(setup_len as u16).to_le_bytes());
    setup[768..772].copy_from_slice(&1600u32.to_le_bytes());
    b.extend_from_slice(&setup);
    let image_off = offsets_off + 8;
    b.extend_from_slice(&(image_off as u64).to_le_bytes());
    let data: Vec<u8> = rows.concat();
    b.extend_from_slice(&8u32.to_le_bytes());
    b.extend_from_slice(&(data.len() as u32).to_le_bytes());
    b.extend_from_slice(&data);
    b
}

#[test]
fn cine_unpacked_rows_are_flipped_and_packed_12bit_decodes_msb_first() {
    let dir = tempfile::tempdir().unwrap();
    // unpacked 8-bit, bottom-up: stored rows [bottom, top]
    let p = dir.path().join("u8.cine");
    std::fs::write(
        &p,
        tiny_cine(4, 2, 8, 0, &[vec![1, 2, 3, 4], vec![9, 8, 7, 6]]),
    )
    .unwrap();
    let mut src = footage::open(&p).unwrap();
    assert_eq!(src.info().recording_rate_hz, Some(1600.0));
    let f = src.read_frame(0).unwrap();
    assert_eq!(f.pixels, Pixels::U8(vec![9, 8, 7, 6, 1, 2, 3, 4]));
    // unpacked 16-bit little-endian, top-down (negative height)
    let p = dir.path().join("u16.cine");
    let row: Vec<u8> = [1000u16, 2000]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    std::fs::write(&p, tiny_cine(2, -1, 16, 0, &[row])).unwrap();
    assert_eq!(
        footage::open(&p).unwrap().read_frame(0).unwrap().pixels,
        Pixels::U16(vec![1000, 2000])
    );
    // packed 12-bit: 0xABC, 0x123 in three bytes
    let p = dir.path().join("p12.cine");
    std::fs::write(&p, tiny_cine(2, 1, 12, 1024, &[vec![0xAB, 0xC1, 0x23]])).unwrap();
    assert_eq!(
        footage::open(&p).unwrap().read_frame(0).unwrap().pixels,
        Pixels::U16(vec![0xABC, 0x123])
    );
}

#[test]
fn ffv1_mkv_round_trips_bit_exactly_and_never_takes_the_recording_rate_from_the_container() {
    use beamscope::footage::video::{Codec, VideoWriter};
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("clip.mkv");
    let (w, h) = (64, 48);
    // A gradient with a moving dark line: every grey level and spatial detail must survive.
    let frames: Vec<Vec<u8>> = (0..7)
        .map(|k| {
            (0..w * h)
                .map(|i| {
                    let (r, c) = (i / w, i % w);
                    if c == 10 + 3 * k {
                        7
                    } else {
                        ((r * 5 + c * 3 + k) % 256) as u8
                    }
                })
                .collect()
        })
        .collect();
    let mut writer = VideoWriter::create(&path, Codec::Ffv1, 30.0, w, h, false).unwrap();
    for f in &frames {
        writer.write(f).unwrap();
    }
    assert_eq!(writer.finish().unwrap(), 7);
    let mut src = footage::open(&path).unwrap();
    let info = src.info().clone();
    assert_eq!((info.width, info.height, info.frames), (w, h, 7));
    assert_eq!(info.recording_rate_hz, None, "{:?}", info.sources);
    assert!(info.sources["recording_rate_hz"].contains("30"));
    // Random access both ways, bit-exact.
    for k in [3usize, 0, 6, 1] {
        let f = src.read_frame(k).unwrap();
        assert_eq!(f.pixels, Pixels::U8(frames[k].clone()), "frame {k}");
        assert_eq!(f.time_s, None);
    }
    let note = src.set_recording_rate(1600.0).unwrap();
    assert!(note.contains("30") && note.contains("1600"), "{note}");
    assert!((src.read_frame(4).unwrap().time_s.unwrap() - 4.0 / 1600.0).abs() < 1e-15);
    assert!(src.read_frame(7).is_err());
}

#[test]
fn colour_video_is_read_as_grey_and_an_unfinished_writer_leaves_no_file() {
    use beamscope::footage::video::{Codec, VideoWriter};
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("colour.mkv");
    let (w, h) = (32, 16);
    // Pure grey BGR pixels convert to exactly their grey value.
    let grey: Vec<u8> = (0..w * h).map(|i| (i * 7 % 256) as u8).collect();
    let bgr: Vec<u8> = grey.iter().flat_map(|&g| [g, g, g]).collect();
    let mut writer = VideoWriter::create(&path, Codec::Ffv1, 25.0, w, h, true).unwrap();
    writer.write(&bgr).unwrap();
    assert!(writer.write(&bgr[1..]).is_err(), "a short frame is refused");
    writer.finish().unwrap();
    let f = footage::open(&path).unwrap().read_frame(0).unwrap();
    assert_eq!(f.pixels, Pixels::U8(grey));

    let dropped = dir.path().join("dropped.mkv");
    let mut writer = VideoWriter::create(&dropped, Codec::Ffv1, 25.0, w, h, false).unwrap();
    writer.write(&vec![0u8; w * h]).unwrap();
    drop(writer);
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(!left.iter().any(|n| n.contains("dropped")), "{left:?}");
}

#[test]
fn unreadable_videos_and_unknown_files_get_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("run.avi");
    let e = footage::open(&missing).err().unwrap().to_string();
    assert!(e.contains("run.avi"), "{e}");
    let garbage = dir.path().join("garbage.mp4");
    std::fs::write(&garbage, b"this is not a video file at all").unwrap();
    let e = footage::open(&garbage).err().unwrap().to_string();
    assert!(e.contains("garbage.mp4"), "{e}");
    let e = footage::open(Path::new("nothing-here.xyz"))
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("nothing-here.xyz"), "{e}");
}

#[test]
fn without_its_helper_a_video_is_a_named_error_and_the_helper_refuses_nonsense() {
    use beamscope::footage::video::{Codec, VideoWriter};
    let dir = tempfile::tempdir().unwrap();
    let video = dir.path().join("run.mkv");
    let mut writer = VideoWriter::create(&video, Codec::Ffv1, 25.0, 8, 6, false).unwrap();
    writer.write(&[7u8; 48]).unwrap();
    writer.finish().unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_beamscope"))
        .args(["probe".as_ref(), video.as_os_str()])
        .env("BEAMSCOPE_VIDEO_HELPER", dir.path().join("no-such-helper"))
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(e.contains("run.mkv") && e.contains("no-such-helper"), "{e}");
    // with it, the same command reads the video
    let out = crate::succeeded(crate::beamscope().args(["probe".as_ref(), video.as_os_str()]));
    assert!(String::from_utf8_lossy(&out.stdout).contains("\"width\": 8"));
    // the helper itself: a usage error, and an unknown request answered with an error
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_beamscope-video"))
        .arg("dance")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    use std::io::Write;
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_beamscope-video"))
        .args(["read".as_ref(), video.as_os_str()])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    child.stdin.take().unwrap().write_all(b"jump 3\n").unwrap();
    let out = child.wait_with_output().unwrap();
    let said = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<&str> = said.lines().collect();
    assert!(lines[0].starts_with("ok {"), "{said}");
    assert!(
        lines[1].starts_with("err ") && lines[1].contains("jump 3"),
        "{said}"
    );
    assert!(out.status.success());
}

/// A 2×2 unpacked 8-bit CINE of `stamps.len()` images at 1600 fps with a tagged time block
/// (type 1002, TIME64 {fraction in 2⁻³² s, seconds}) holding `stamps`, laid out as the
/// Phantom files are: setup, tagged blocks, offset table, images.
fn cine_with_time_block(stamps: &[(u32, u32)]) -> Vec<u8> {
    let n = stamps.len();
    let mut b = vec![0u8; 44 + 40];
    b[0..2].copy_from_slice(b"CI");
    b[20..24].copy_from_slice(&(n as u32).to_le_bytes());
    b[24..28].copy_from_slice(&44u32.to_le_bytes());
    let (setup_off, setup_len) = (84usize, 900usize);
    let block_len = 8 + 8 * n;
    let offsets_off = setup_off + setup_len + block_len;
    b[28..32].copy_from_slice(&(setup_off as u32).to_le_bytes());
    b[32..36].copy_from_slice(&(offsets_off as u32).to_le_bytes());
    b[48..52].copy_from_slice(&2i32.to_le_bytes());
    b[52..56].copy_from_slice(&2i32.to_le_bytes());
    b[58..60].copy_from_slice(&8u16.to_le_bytes());
    let mut setup = vec![0u8; setup_len];
    setup[142..144].copy_from_slice(&(setup_len as u16).to_le_bytes());
    setup[768..772].copy_from_slice(&1600u32.to_le_bytes());
    b.extend_from_slice(&setup);
    b.extend_from_slice(&(block_len as u32).to_le_bytes());
    b.extend_from_slice(&1002u16.to_le_bytes());
    b.extend_from_slice(&1u16.to_le_bytes());
    for (seconds, fraction) in stamps {
        b.extend_from_slice(&fraction.to_le_bytes());
        b.extend_from_slice(&seconds.to_le_bytes());
    }
    let first_image = offsets_off + 8 * n;
    for i in 0..n {
        b.extend_from_slice(&((first_image + i * 16) as u64).to_le_bytes());
    }
    for i in 0..n {
        b.extend_from_slice(&8u32.to_le_bytes());
        b.extend_from_slice(&4u32.to_le_bytes());
        b.extend_from_slice(&[i as u8; 4]);
        b.extend_from_slice(&[0u8; 4]);
    }
    b
}

#[test]
fn cine_tagged_time_stamps_give_frame_times_and_show_dropped_frames() {
    // the real sample: one time stamp and one exposure; the exposure block (2⁻³² s units)
    // must agree with the setup's ShutterNs, an independent field of the same file
    let path = fixture("chart1.cine");
    let h = cine::parse_header(&path, &std::fs::read(&path).unwrap()).unwrap();
    assert_eq!(h.image_times_s, Some(vec![0.0]));
    let exposure = h.image_exposures_s.as_ref().unwrap()[0];
    let shutter = h.shutter_s.unwrap();
    assert!(
        (exposure / shutter - 1.0).abs() < 1e-4,
        "{exposure} vs {shutter}"
    );
    assert!(h.tagged_notes.is_empty(), "{:?}", h.tagged_notes);
    // stamps 1/1600 s apart with image 3 dropped: frame times follow the camera's clock
    let dir = tempfile::tempdir().unwrap();
    let tick = (4294967296.0f64 / 1600.0) as u64; // one interval in 2⁻³² s
    let at = |k: u64| {
        let t = 1_000_000u64 * 4294967296 + 4294967000 + k * tick; // crosses a second
        ((t >> 32) as u32, t as u32)
    };
    let stamps: Vec<(u32, u32)> = [0, 1, 2, 4, 5, 6].iter().map(|&k| at(k)).collect();
    let p = dir.path().join("stamped.cine");
    std::fs::write(&p, cine_with_time_block(&stamps)).unwrap();
    let mut src = footage::open(&p).unwrap();
    assert!(
        src.info().sources["time_s"].contains("1 gaps"),
        "{:?}",
        src.info().sources
    );
    for (i, k) in [0u64, 1, 2, 4, 5, 6].into_iter().enumerate() {
        let t = src.read_frame(i).unwrap().time_s.unwrap();
        assert!(
            (t - (k * tick) as f64 / 4294967296.0).abs() < 1e-9,
            "frame {i}: {t}"
        );
        assert_eq!(src.read_frame(i).unwrap().get(0, 0), i as u32);
    }
    // a rate given replaces the camera's clock
    src.set_recording_rate(1000.0);
    assert_eq!(src.read_frame(3).unwrap().time_s, Some(0.003));
    // stamps twice as far apart as the frame rate says: reported, not used
    let slow: Vec<(u32, u32)> = (0..5).map(|k| at(2 * k)).collect();
    let p = dir.path().join("slow.cine");
    std::fs::write(&p, cine_with_time_block(&slow)).unwrap();
    let src = footage::open(&p).unwrap();
    assert!(!src.info().sources.contains_key("time_s"));
    let w = src.info().warnings.join(" ");
    assert!(w.contains("slow.cine") && w.contains("disagree"), "{w}");
}

/// The moderate scene, 40 frames at 256² (0.45 mm/px): small enough to render in each of
/// several storages.
fn small_moderate_scene() -> beamscope::synth::Scene {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut scene =
        beamscope::synth::Scene::from_toml_file(&root.join("fixtures/scenes/moderate.toml"))
            .unwrap();
    (scene.frames, scene.camera.width, scene.camera.height) = (40, 256, 256);
    scene.camera.mm_per_px = 0.45;
    scene
}

/// 16-bit MRAW whose 12 significant bits sit at the top of each word (`side = Higher`)
/// was read by copying, each pixel shifted down; it now maps in place like the others. The
/// mapped words are the pixels × 16, and extraction gives the same rows, bit for bit, as
/// the same footage with its bits at the bottom.
#[test]
fn sixteen_bit_mraw_with_its_bits_at_the_top_maps_and_extracts_as_the_bottom_one() {
    let dir = tempfile::tempdir().unwrap();
    let mut scene = small_moderate_scene();
    scene.format = beamscope::synth::OutputFormat::Mraw16;
    let lower = beamscope::synth::render(&scene, dir.path(), |_, _| {})
        .unwrap()
        .footage
        .with_extension("cihx");
    let higher = dir.path().join("higher.cihx");
    let cihx = std::fs::read_to_string(&lower).unwrap();
    assert!(cihx.contains("<side>Lower</side>"));
    std::fs::write(
        &higher,
        cihx.replace("<side>Lower</side>", "<side>Higher</side>"),
    )
    .unwrap();
    let words: Vec<u8> = std::fs::read(lower.with_extension("mraw"))
        .unwrap()
        .chunks_exact(2)
        .flat_map(|c| {
            let v = u16::from_le_bytes([c[0], c[1]]);
            assert!(v < 4096);
            (v << 4).to_le_bytes()
        })
        .collect();
    std::fs::write(higher.with_extension("mraw"), words).unwrap();

    let (low_src, high_src) = (
        footage::open(&lower).unwrap(),
        footage::open(&higher).unwrap(),
    );
    let (a, b) = (
        low_src.map_frames(0..2).unwrap().unwrap(),
        high_src.map_frames(0..2).unwrap().unwrap(),
    );
    assert_eq!((a.value_shift, b.value_shift), (0, 4));
    match (a.pixels(1).unwrap(), b.pixels(1).unwrap()) {
        (footage::MappedPixels::U16(p), footage::MappedPixels::U16(q)) => {
            assert!(p.iter().zip(q).all(|(&p, &q)| p << 4 == q))
        }
        _ => panic!("16-bit words expected"),
    }
    let opts = beamscope::extract::ExtractOptions::default();
    let run = |src| beamscope::extract::extract(src, &opts, |_, _| {}).unwrap();
    let (low, high) = (run(low_src), run(high_src));
    assert!(low
        .frames
        .iter()
        .all(|r| r.status == beamscope::records::FrameStatus::Ok));
    assert_eq!(
        beamscope::records::frames_csv(&low.frames),
        beamscope::records::frames_csv(&high.frames)
    );
    assert_eq!(
        beamscope::records::shapes_csv(&low.shapes),
        beamscope::records::shapes_csv(&high.shapes)
    );
}

/// CINE as `synth` writes it, in each of Phantom's four packings, against MRAW of the same
/// rendered scene. Each CINE reads back as the MRAW's pixels (the packed 10-bit one through
/// the camera's 10→12-bit table: each value the table's nearest); the frames the tracker
/// maps in place (bottom row first for the unpacked packings) are the frames read; and where
/// the pixels are the MRAW's, extraction gives the MRAW's rows, bit for bit.
#[test]
fn cine_of_every_packing_maps_in_place_and_extracts_as_mraw_does() {
    use beamscope::extract::image::Image;
    use beamscope::synth::OutputFormat;
    let dir = tempfile::tempdir().unwrap();
    let mut scene = small_moderate_scene();
    let fps = scene.camera.fps;
    let mut render_as = |format: OutputFormat| {
        scene.format = format;
        scene.name = format!("{format:?}");
        beamscope::synth::render(&scene, dir.path(), |_, _| {})
            .unwrap()
            .footage
    };
    let (mraw8, mraw16) = (
        render_as(OutputFormat::Mraw8),
        render_as(OutputFormat::Mraw16),
    );
    let opts = beamscope::extract::ExtractOptions::default();
    let rows = |path: &Path| {
        let ex =
            beamscope::extract::extract(footage::open(path).unwrap(), &opts, |_, _| {}).unwrap();
        beamscope::records::frames_csv(&ex.frames)
    };
    let (rows8, rows16) = (rows(&mraw8), rows(&mraw16));
    let table = cine::p10_table();
    for (format, bits, bottom_up) in [
        (OutputFormat::Cine8, 8, true),
        (OutputFormat::Cine16, 12, true),
        (OutputFormat::Cine12, 12, false),
        (OutputFormat::Cine10, 12, false),
    ] {
        let path = render_as(format);
        let mut src = footage::open(&path).unwrap();
        let info = src.info().clone();
        assert_eq!((info.width, info.height, info.frames), (256, 256, 40));
        assert_eq!(info.effective_bits, bits, "{format:?}");
        assert_eq!(info.recording_rate_hz, Some(fps));
        let mut reference = footage::open(if bits == 8 { &mraw8 } else { &mraw16 }).unwrap();
        for i in [0, 23, 39] {
            let (f, m) = (src.read_frame(i).unwrap(), reference.read_frame(i).unwrap());
            if format == OutputFormat::Cine10 {
                for (r, c) in (0..256).flat_map(|r| (0..256).map(move |c| (r, c))) {
                    let (got, want) = (f.get(r, c), m.get(r, c));
                    let nearest = table.iter().map(|&t| (t as u32).abs_diff(want)).min();
                    assert_eq!(Some(got.abs_diff(want)), nearest, "{format:?} ({r}, {c})");
                }
            } else {
                assert_eq!(f.pixels, m.pixels, "{format:?} frame {i}");
            }
            let window = src.map_frames(i..i + 1).unwrap().unwrap();
            assert_eq!(window.bottom_up, bottom_up, "{format:?}");
            let mapped = Image::from_mapped(&window, i).unwrap();
            assert_eq!(
                mapped.to_f32(),
                Image::from_frame(&f).to_f32(),
                "{format:?} frame {i} mapped"
            );
        }
        if format != OutputFormat::Cine10 {
            let want = if bits == 8 { &rows8 } else { &rows16 };
            assert_eq!(&rows(&path), want, "{format:?} extracted");
        }
    }
}

/// A CINE or MRAW writer dropped (or finished) before every frame is written leaves no file
/// under either name.
#[test]
fn an_unfinished_cine_or_mraw_writer_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let frame = synthetic_frame(0, 8, 4, 8);
    let cine_path = dir.path().join("a.cine");
    let two_images = || {
        cine::CineWriter::create(
            &cine_path,
            (8, 4),
            cine::CinePacking::Unpacked8,
            2,
            1000.0,
            1e-4,
        )
        .unwrap()
    };
    let mut c = two_images();
    c.write(&frame).unwrap();
    let e = c.finish().unwrap_err().to_string();
    assert!(e.contains("a.cine") && e.contains("1 of the 2"), "{e}");
    let mut c = two_images();
    c.write(&frame).unwrap();
    drop(c);
    let mut m = MrawWriter::create(&dir.path().join("b"), 8, 4, 8, 8, 1000.0, 1e-4).unwrap();
    m.write(&frame).unwrap();
    drop(m);
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert!(left.is_empty(), "{left:?}");
}
