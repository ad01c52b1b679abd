//! Issue 17 (6, 11): damaged frames inside a recording (a truncated or a *scrambled* JPEG, a
//! truncated raw image) are found, listed and skipped (or stop the ingest), and an ingest never
//! mixes into a non-empty folder. The recordings are written
//! by our MCAP writer from a fresh synthetic (procedural) frame, then one message is damaged by re-writing
//! the file with the `mcap` crate.

use std::collections::BTreeMap;
use std::path::Path;

use ksi_core::{Camera, Pose, Session};
use ksi_record::ros;
use ksi_record::{BadFrame, ImageFormat, IngestOptions, RecordedFrame, RecordingOptions, SessionWriter, ingest};
use nalgebra::{Translation3, UnitQuaternion};

const W: u32 = 160;
const H: u32 = 90;
const T0: u64 = 1_700_000_000_000_000_000;

/// A synthetic textured frame: stripes ("vine rows"), a gradient sky and deterministic noise,
/// so the JPEG has real entropy-coded content. (ksi-sim depends on this crate, so the test
/// draws its own frame instead of rendering one.)
fn frame_rgb() -> Vec<u8> {
    let mut state = 11u32;
    let mut out = Vec::with_capacity((W * H * 3) as usize);
    for y in 0..H {
        for x in 0..W {
            state ^= state << 13;
            state ^= state >> 17;
            state ^= state << 5;
            let noise = (state & 31) as u8;
            let row = (x / 12) % 2 == 0 && y > H / 3;
            let base = if y < H / 3 {
                [120, 160, 220 - (y * 2) as u8]
            } else if row {
                [70, 50, 30]
            } else {
                [60, 130, 50]
            };
            out.extend(base.iter().map(|v| v.saturating_add(noise)));
        }
    }
    out
}

fn write_mcap(path: &Path, format: ImageFormat, frames: u32) {
    let camera = Camera::pinhole(W, H, 100.0, 100.0, 80.0, 45.0);
    let mut w = SessionWriter::create(path, &camera, RecordingOptions { image_format: format, ..Default::default() }).expect("create");
    let rgb = frame_rgb();
    for k in 0..frames {
        let pose = Pose::from_parts(Translation3::new(0.3 * k as f64, 0.0, 0.0), UnitQuaternion::identity());
        w.write_frame(&RecordedFrame {
            stamp_ns: T0 + u64::from(k) * 100_000_000,
            width: W,
            height: H,
            rgb: &rgb,
            depth_mm: None,
            world_from_camera: pose,
        })
        .expect("frame");
    }
    w.finish().expect("finish");
}

/// Copies the MCAP at `src` to `dst`, passing the `k`-th message of `topic` through `damage`.
fn rewrite(src: &Path, dst: &Path, topic: &str, k: usize, damage: impl Fn(&[u8]) -> Vec<u8>) {
    let bytes = std::fs::read(src).expect("read");
    let mut w = mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(dst).expect("create"))).expect("writer");
    let mut channels: BTreeMap<u16, u16> = BTreeMap::new();
    let mut seen = 0;
    for m in mcap::MessageStream::new(&bytes).expect("stream") {
        let m = m.expect("message");
        let id = *channels.entry(m.channel.id).or_insert_with(|| {
            let s = m.channel.schema.as_ref().expect("schema");
            let sid = w.add_schema(&s.name, &s.encoding, &s.data).expect("schema");
            w.add_channel(sid, &m.channel.topic, &m.channel.message_encoding, &m.channel.metadata).expect("channel")
        });
        let mut data = m.data.to_vec();
        if m.channel.topic == topic {
            if seen == k {
                data = damage(&data);
            }
            seen += 1;
        }
        let header =
            mcap::records::MessageHeader { channel_id: id, sequence: m.sequence, log_time: m.log_time, publish_time: m.publish_time };
        w.write_to_known_channel(&header, &data).expect("write");
    }
    w.finish().expect("finish");
}

/// Cuts the JPEG's entropy-coded data in half, as an interrupted copy would.
fn truncate_jpeg(cdr: &[u8]) -> Vec<u8> {
    let mut c: ros::CompressedImage = ros::decode(cdr).expect("decode");
    let n = c.data.len();
    c.data.truncate(n / 2);
    ros::encode(&c).expect("encode")
}

#[test]
fn a_truncated_jpeg_is_skipped_and_listed_or_stops_the_ingest() {
    let tmp = tempfile::tempdir().expect("tmp");
    let good = tmp.path().join("good.mcap");
    write_mcap(&good, ImageFormat::Jpeg { quality: 90 }, 6);
    let bad = tmp.path().join("bad.mcap");
    rewrite(&good, &bad, ksi_record::session_writer::topics::COLOR_COMPRESSED, 2, truncate_jpeg);
    let out = tmp.path().join("s");
    let s = ingest(&bad, &out, &IngestOptions::default()).expect("ingest skips");
    assert_eq!(s.frames, 5, "{s}");
    assert_eq!(s.bad_frames.len(), 1, "{s}");
    assert!(s.bad_frames[0].contains("message 2") && s.bad_frames[0].contains("corrupt JPEG"), "{s}");
    assert!(s.to_string().contains("1 frames skipped because their image is damaged"), "{s}");
    let session = Session::open(&out).expect("open");
    assert_eq!(session.len(), 5);
    session.validate(true).expect("the session decodes completely");
    let err =
        ingest(&bad, &tmp.path().join("stop"), &IngestOptions { on_bad_frame: BadFrame::Stop, ..Default::default() }).expect_err("stop");
    assert!(err.to_string().contains("message 2") && err.to_string().contains("corrupt JPEG"), "{err}");
    assert!(!tmp.path().join("stop").exists(), "a stopped ingest leaves no session");
}

/// XORs 64 bytes of the JPEG's entropy-coded data (the damage of issue 17 item 6), choosing,
/// among the scrambles of the unit test in `src/ingest/convert.rs`, the first that the `image`
/// crate's decode and zune-jpeg's strict decode both accept: only the entropy check
/// (`ksi_record::ingest::check_jpeg`) catches it, as libjpeg does.
fn scramble_jpeg(cdr: &[u8]) -> Vec<u8> {
    let mut c: ros::CompressedImage = ros::decode(cdr).expect("decode");
    let good = c.data.clone();
    let mut state = 0x1234_5678u32;
    for k in 0..200 {
        let mut bad = good.clone();
        let start = good.len() / 4 + (k * 37) % (good.len() / 2);
        for b in &mut bad[start..(start + 64).min(good.len() - 2)] {
            state ^= state << 13;
            state ^= state >> 17;
            state ^= state << 5;
            *b ^= (state & 0xff) as u8 | 1;
        }
        let mut zune = zune_jpeg::JpegDecoder::new_with_options(
            zune_core::bytestream::ZCursor::new(&bad),
            zune_core::options::DecoderOptions::default().set_strict_mode(true),
        );
        if image::load_from_memory(&bad).is_ok() && zune.decode().is_ok() && ksi_record::ingest::check_jpeg(&bad).is_err() {
            c.data = bad;
            return ros::encode(&c).expect("encode");
        }
    }
    panic!("no scramble that only the entropy check reports");
}

#[test]
fn a_scrambled_jpeg_is_skipped_and_listed_or_stops_the_ingest() {
    let tmp = tempfile::tempdir().expect("tmp");
    let good = tmp.path().join("good.mcap");
    write_mcap(&good, ImageFormat::Jpeg { quality: 90 }, 6);
    let bad = tmp.path().join("bad.mcap");
    rewrite(&good, &bad, ksi_record::session_writer::topics::COLOR_COMPRESSED, 3, scramble_jpeg);
    let out = tmp.path().join("s");
    let s = ingest(&bad, &out, &IngestOptions::default()).expect("ingest skips");
    assert_eq!((s.frames, s.bad_frames.len()), (5, 1), "{s}");
    assert!(s.bad_frames[0].contains("message 3") && s.bad_frames[0].contains("corrupt JPEG data at byte"), "{s}");
    let session = Session::open(&out).expect("open");
    assert_eq!(session.len(), 5);
    session.validate(true).expect("the session decodes completely");
    let err =
        ingest(&bad, &tmp.path().join("stop"), &IngestOptions { on_bad_frame: BadFrame::Stop, ..Default::default() }).expect_err("stop");
    assert!(err.to_string().contains("message 3") && err.to_string().contains("corrupt JPEG data at byte"), "{err}");
    assert!(!tmp.path().join("stop").exists(), "a stopped ingest leaves no session");
}

#[test]
fn a_truncated_raw_image_is_skipped_and_listed() {
    let tmp = tempfile::tempdir().expect("tmp");
    let good = tmp.path().join("good.mcap");
    write_mcap(&good, ImageFormat::Raw, 5);
    let bad = tmp.path().join("bad.mcap");
    rewrite(&good, &bad, ksi_record::session_writer::topics::COLOR_RAW, 1, |cdr| {
        let mut img: ros::Image = ros::decode(cdr).expect("decode");
        img.data.truncate(img.data.len() / 3);
        ros::encode(&img).expect("encode")
    });
    let s = ingest(&bad, &tmp.path().join("s"), &IngestOptions::default()).expect("ingest skips");
    assert_eq!((s.frames, s.bad_frames.len()), (4, 1), "{s}");
    assert!(s.bad_frames[0].contains("message 1"), "{s}");
    // Cut the CDR message itself short: the message does not even decode.
    let cut = tmp.path().join("cut.mcap");
    rewrite(&good, &cut, ksi_record::session_writer::topics::COLOR_RAW, 3, |cdr| cdr[..cdr.len() / 2].to_vec());
    let s = ingest(&cut, &tmp.path().join("s2"), &IngestOptions::default()).expect("ingest skips");
    assert_eq!((s.frames, s.bad_frames.len()), (4, 1), "{s}");
    assert!(s.bad_frames[0].contains("message 3"), "{s}");
}

#[test]
fn ingest_refuses_a_non_empty_folder_and_overwrite_replaces_it() {
    let tmp = tempfile::tempdir().expect("tmp");
    let m = tmp.path().join("r.mcap");
    write_mcap(&m, ImageFormat::Raw, 3);
    let out = tmp.path().join("s");
    std::fs::create_dir_all(out.join("images")).expect("mkdir");
    std::fs::write(out.join("images/999999.png"), b"stale").expect("stale");
    let err = ingest(&m, &out, &IngestOptions::default()).expect_err("not empty");
    assert!(err.to_string().contains("--overwrite"), "{err}");
    assert!(out.join("images/999999.png").exists(), "nothing touched");
    ingest(&m, &out, &IngestOptions { overwrite: true, ..Default::default() }).expect("overwrite");
    assert!(!out.join("images/999999.png").exists(), "the old folder is replaced, not mixed");
    assert_eq!(Session::open(&out).expect("open").len(), 3);
}
