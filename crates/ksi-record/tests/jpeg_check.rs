//! Issue 17 item 6: the JPEG entropy check ([`ksi_record::ingest::check_jpeg`], run by
//! `decode_jpeg_strict` on every ingested frame) raises no false alarm on valid files from two
//! encoders (the `image` crate's and `jpeg-encoder`, which adds 4:2:2 / 4:2:0 / 4:1:1 sampling,
//! restart intervals, optimised Huffman tables and progressive files), and reports every
//! scramble that OpenCV (libjpeg-turbo) reports (`tools/check_jpeg_corruption.py`, run when
//! `KSI_JPEG_PYTHON` names a python with opencv-python-headless).

use ksi_record::ingest::{Corruption, JpegReport, check_jpeg, decode_jpeg_strict};

/// Stripes plus xorshift noise, `channels` bytes per pixel.
fn texture(w: u32, h: u32, channels: u32, seed: u32) -> Vec<u8> {
    let mut s = seed | 1;
    (0..w * h * channels)
        .map(|i| {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            let x = i / channels % w;
            let y = i / channels / w;
            (((x / 5 + y / 7) % 2) as u8 * 120 + (i % channels) as u8 * 30).saturating_add((s & 63) as u8)
        })
        .collect()
}

/// MCUs and restart markers a file must have, derived from its frame (as libjpeg lays it out).
fn expected_mcus_and_restarts(r: &JpegReport, restart_interval: u64) -> (u64, u64) {
    let (w, h) = (u64::from(r.size.0), u64::from(r.size.1));
    let hmax = u64::from(r.components.iter().map(|c| c.1).max().unwrap_or(1));
    let vmax = u64::from(r.components.iter().map(|c| c.2).max().unwrap_or(1));
    let per_scan: Vec<u64> = if r.components.len() == 1 || r.scans > 1 {
        // Non-interleaved: one scan per component, its own size in blocks.
        r.components
            .iter()
            .map(|&(_, hi, vi)| (w * u64::from(hi)).div_ceil(hmax).div_ceil(8) * (h * u64::from(vi)).div_ceil(vmax).div_ceil(8))
            .collect()
    } else {
        vec![w.div_ceil(8 * hmax) * h.div_ceil(8 * vmax)]
    };
    let restarts = if restart_interval == 0 { 0 } else { per_scan.iter().map(|m| (m - 1) / restart_interval).sum() };
    (per_scan.iter().sum(), restarts)
}

fn check_valid(jpg: &[u8], what: &str, restart_interval: u64, progressive: bool) -> JpegReport {
    let r = check_jpeg(jpg).unwrap_or_else(|e| panic!("false alarm on a valid JPEG ({what}): {e}"));
    assert_eq!(r.entropy_checked, !progressive, "{what}");
    if !progressive {
        assert_eq!((r.mcus, r.restarts), expected_mcus_and_restarts(&r, restart_interval), "{what}: every MCU decoded, {r:?}");
    }
    decode_jpeg_strict(jpg).unwrap_or_else(|e| panic!("decode_jpeg_strict refuses a valid JPEG ({what}): {e}"));
    r
}

const SIZES: [(u32, u32); 9] = [(1, 1), (7, 5), (8, 8), (15, 17), (16, 16), (33, 21), (64, 48), (160, 90), (250, 131)];

#[test]
fn valid_jpegs_from_the_image_crate_never_fail() {
    let mut n = 0;
    let mut sampling = std::collections::BTreeSet::new();
    for (i, &(w, h)) in SIZES.iter().enumerate() {
        for quality in [5u8, 50, 75, 90, 100] {
            for (channels, colour) in [(3, image::ExtendedColorType::Rgb8), (1, image::ExtendedColorType::L8)] {
                let px = texture(w, h, channels, 7 + i as u32);
                let mut jpg = Vec::new();
                image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpg, quality).encode(&px, w, h, colour).expect("encode");
                let r = check_valid(&jpg, &format!("image crate {w}x{h} q{quality} {colour:?}"), 0, false);
                sampling.insert(r.components.iter().map(|c| (c.1, c.2)).collect::<Vec<_>>());
                n += 1;
            }
        }
    }
    // The image crate's docs say 4:2:2, but its encoder writes every component 1x1 (4:4:4).
    assert_eq!(sampling.into_iter().collect::<Vec<_>>(), vec![vec![(1, 1)], vec![(1, 1), (1, 1), (1, 1)]]);
    eprintln!("image crate: {n} valid JPEGs, 0 false alarms");
    assert_eq!(n, 90);
}

#[test]
fn valid_jpegs_from_jpeg_encoder_with_subsampling_and_restarts_never_fail() {
    use jpeg_encoder::{ColorType, Encoder, SamplingFactor};
    let samplings = [
        SamplingFactor::F_1_1,
        SamplingFactor::F_2_1,
        SamplingFactor::F_1_2,
        SamplingFactor::F_2_2,
        SamplingFactor::F_4_1,
        SamplingFactor::F_2_4,
    ];
    let (mut n, mut restarts, mut multi_scan, mut zune_refused) = (0, 0, 0, Vec::new());
    for (i, &(w, h)) in SIZES.iter().enumerate() {
        for (k, &sampling) in samplings.iter().enumerate() {
            // jpeg-encoder 0.7.1 panics ("Got zero size code") when optimised Huffman tables
            // meet a restart interval, so the optimised files have none.
            for (restart_interval, optimize) in [(0u16, false), (1, false), (3, false), (0, true)] {
                for (colour, channels) in [(ColorType::Rgb, 3), (ColorType::Luma, 1), (ColorType::Cmyk, 4)] {
                    if colour != ColorType::Rgb && k > 1 {
                        continue; // grey and CMYK: two samplings are enough
                    }
                    let quality = [30u8, 75, 95][(i + k) % 3];
                    let px = texture(w, h, channels, 100 + i as u32);
                    let mut jpg = Vec::new();
                    let mut e = Encoder::new(&mut jpg, quality);
                    e.set_sampling_factor(sampling);
                    e.set_restart_interval(restart_interval);
                    e.set_optimized_huffman_tables(optimize);
                    e.encode(&px, w as u16, h as u16, colour).expect("encode");
                    let what = format!("jpeg-encoder {w}x{h} q{quality} {sampling:?} DRI {restart_interval} opt {optimize} {colour:?}");
                    if optimize {
                        // Optimised tables: one scan per component. zune-jpeg 0.5.15 refuses
                        // (or panics on, caught) some of these valid files (OpenCV decodes them without
                        // a warning), so only the entropy check is asserted here.
                        let r = check_jpeg(&jpg).unwrap_or_else(|e| panic!("false alarm on a valid JPEG ({what}): {e}"));
                        assert_eq!((r.mcus, r.restarts), expected_mcus_and_restarts(&r, 0), "{what}: {r:?}");
                        multi_scan += usize::from(r.scans > 1);
                        // decode_jpeg_strict turns a decoder panic into this frame's error: it
                        // must never panic itself (this test would fail if it did).
                        if decode_jpeg_strict(&jpg).is_err() {
                            zune_refused.push(what);
                        }
                    } else {
                        let r = check_valid(&jpg, &what, u64::from(restart_interval), false);
                        restarts += r.restarts;
                    }
                    n += 1;
                }
            }
        }
    }
    // Progressive files: structure checked, entropy data skipped (see the module docs).
    for &(w, h) in &SIZES[3..] {
        let px = texture(w, h, 3, 5);
        let mut jpg = Vec::new();
        let mut e = Encoder::new(&mut jpg, 80);
        e.set_progressive(true);
        e.encode(&px, w as u16, h as u16, ColorType::Rgb).expect("encode");
        let r = check_valid(&jpg, &format!("progressive {w}x{h}"), 0, true);
        assert!(r.scans > 1 && r.sof == 0xC2, "{r:?}");
        n += 1;
    }
    eprintln!(
        "jpeg-encoder: {n} valid JPEGs ({multi_scan} with one scan per component, {restarts} RST markers checked), 0 false \
         alarms; zune-jpeg refused or panicked on {} multi-scan files: {zune_refused:?}",
        zune_refused.len()
    );
    assert!(restarts > 1000, "restart intervals were exercised: {restarts}");
    assert!(multi_scan > 50, "non-interleaved scans were exercised: {multi_scan}");
}

/// The clean frame of the scramble test in `src/ingest/convert.rs` (same pixels, same encoder).
fn test_jpeg() -> Vec<u8> {
    let (w, h) = (160u32, 90u32);
    let mut state = 7u32;
    let rgb: Vec<u8> = (0..w * h * 3)
        .map(|i| {
            state ^= state << 13;
            state ^= state >> 17;
            state ^= state << 5;
            (((i / 3) % w / 10 % 2) as u8 * 90).saturating_add((state & 63) as u8)
        })
        .collect();
    let mut out = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 90).encode(&rgb, w, h, image::ExtendedColorType::Rgb8).expect("encode");
    out
}

/// The 200 scrambles of that test (and of `check_jpeg_corruption.py --scramble`).
fn scrambles(good: &[u8]) -> Vec<Vec<u8>> {
    let mut state = 0x1234_5678u32;
    (0..200)
        .map(|k| {
            let mut bad = good.to_vec();
            let start = good.len() / 4 + (k * 37) % (good.len() / 2);
            for b in &mut bad[start..(start + 64).min(good.len() - 2)] {
                state ^= state << 13;
                state ^= state >> 17;
                state ^= state << 5;
                *b ^= (state & 0xff) as u8 | 1;
            }
            bad
        })
        .collect()
}

/// Writes the 200 scrambles and 12 clean files into a folder, runs the OpenCV tool on it and
/// compares. Skipped (passes with a note) unless `KSI_JPEG_PYTHON` is set; `KSI_JPEG_KEEP_DIR`
/// keeps the files in that folder instead of a temporary one.
#[test]
fn scrambles_reported_by_opencv_are_reported_by_the_check() {
    let Ok(python) = std::env::var("KSI_JPEG_PYTHON") else {
        eprintln!("skipped: set KSI_JPEG_PYTHON to a python with opencv-python-headless to cross-check against libjpeg");
        return;
    };
    let tmp = tempfile::tempdir().expect("tmp");
    let dir = std::env::var("KSI_JPEG_KEEP_DIR").map(std::path::PathBuf::from).unwrap_or_else(|_| tmp.path().to_path_buf());
    std::fs::create_dir_all(&dir).expect("mkdir");
    let good = test_jpeg();
    let mut files: Vec<(String, Vec<u8>)> =
        scrambles(&good).into_iter().enumerate().map(|(k, b)| (format!("scramble_{k:03}.jpg"), b)).collect();
    files.push(("clean_000.jpg".into(), good.clone()));
    for (i, &(w, h)) in SIZES.iter().enumerate().skip(1) {
        let mut jpg = Vec::new();
        let mut e = jpeg_encoder::Encoder::new(&mut jpg, 70);
        e.set_sampling_factor(jpeg_encoder::SamplingFactor::F_2_2);
        e.set_restart_interval(2);
        e.encode(&texture(w, h, 3, i as u32), w as u16, h as u16, jpeg_encoder::ColorType::Rgb).expect("encode");
        files.push((format!("clean_{i:03}.jpg"), jpg));
    }
    for (name, bytes) in &files {
        std::fs::write(dir.join(name), bytes).expect("write");
    }
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tools/check_jpeg_corruption.py");
    let out = std::process::Command::new(&python).arg(&script).arg(&dir).arg("--json").output().expect("run the OpenCV tool");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let verdicts: std::collections::BTreeMap<String, (bool, String)> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).expect("json line");
            (v["file"].as_str().unwrap_or_default().to_string(), (v["corrupt"].as_bool().unwrap_or(false), v["message"].to_string()))
        })
        .collect();
    assert_eq!(verdicts.len(), files.len(), "a verdict per file");
    let (mut opencv, mut ours, mut zune_or_ours) = (0, 0, 0);
    let mut kinds = std::collections::BTreeMap::new();
    let (mut opencv_only, mut ours_only) = (Vec::new(), Vec::new());
    for (name, bytes) in &files {
        let (cv, message) = &verdicts[name];
        let check = check_jpeg(bytes);
        let clean = name.starts_with("clean");
        if clean {
            assert!(!cv && check.is_ok(), "{name} is valid: OpenCV {message}, ours {check:?}");
            continue;
        }
        opencv += usize::from(*cv);
        ours += usize::from(check.is_err());
        zune_or_ours += usize::from(decode_jpeg_strict(bytes).is_err());
        if let Err(e) = &check {
            // Which check fired here, and which warning libjpeg printed first (it goes on after
            // a coefficient index past 63, which it does not report, and counts extraneous
            // bytes after its bit buffer's read-ahead, so its count can be up to 7 lower).
            let ours = match &e.kind {
                Corruption::Extraneous { .. } => "extraneous",
                Corruption::PrematureEnd { .. } => "premature end",
                Corruption::BadHuffmanCode => "bad Huffman code",
                Corruption::CoefficientPast63(_) => "index past 63",
                _ => "other",
            };
            let theirs = ["extraneous", "premature end", "bad Huffman code"]
                .into_iter()
                .find(|k| message.contains(k.split(' ').next().unwrap_or_default()))
                .unwrap_or("other");
            *kinds.entry(format!("{ours} / {theirs}")).or_insert(0) += 1;
        }
        match (cv, &check) {
            (true, Ok(_)) => opencv_only.push(format!("{name}: {message}")),
            (false, Err(e)) => ours_only.push(format!("{name}: {e}")),
            _ => {}
        }
    }
    eprintln!(
        "200 scrambles: entropy check {ours}, decode_jpeg_strict {zune_or_ours}, OpenCV {opencv} (ours / libjpeg's first \
         warning: {kinds:?}); OpenCV only {}: {opencv_only:?}; ours only {}: {ours_only:?}",
        opencv_only.len(),
        ours_only.len()
    );
    assert!(opencv_only.is_empty(), "every scramble OpenCV reports is reported: {opencv_only:?}");
    assert!(ours >= opencv, "{ours} vs {opencv}");
}
