//! Ingest: our own MCAP round trip, and fixtures written by the PyPI `rosbags` package
//! (`tools/make_ros_fixtures.py`, committed under `tests/fixtures/ros/` with `expected.json`).

use std::path::{Path, PathBuf};

use ksi_core::{Camera, Pose, Session};
use ksi_record::{ImageFormat, IngestOptions, RecordedFrame, RecordingOptions, SessionWriter, TopicOverrides, info, ingest};
use nalgebra::{Quaternion, Translation3, UnitQuaternion, Vector3};
use sha2::{Digest, Sha256};

const W: u32 = 16;
const H: u32 = 12;
const T0: u64 = 1_700_000_000_000_000_000;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/ros")
}

fn expected() -> serde_json::Value {
    let text = std::fs::read_to_string(fixtures().join("expected.json")).expect("expected.json");
    serde_json::from_str(&text).expect("json")
}

fn camera() -> Camera {
    Camera::pinhole(W, H, 20.0, 21.0, 7.5, 5.5)
}

fn base_from_camera() -> Pose {
    Pose::from_parts(Translation3::new(0.2, -0.05, 0.76), ksi_core::pose::body_from_optical())
}

fn rgb(k: u32) -> Vec<u8> {
    (0..W * H * 3).map(|i| ((i * 7 + k * 31) % 251) as u8).collect()
}

fn depth(k: u32) -> Vec<u16> {
    (0..W * H).map(|i| (1000 + i * 13 + k * 1000) as u16).collect()
}

fn world_from_camera(k: u32) -> Pose {
    let wb = Pose::from_parts(
        Translation3::new(0.3 * k as f64, 0.1 * k as f64, 0.0),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.1 * k as f64),
    );
    wb * base_from_camera()
}

fn write_sim(path: &Path, format: ImageFormat, frames: u32) {
    let o = RecordingOptions { image_format: format, with_depth: true, base_from_camera: base_from_camera(), ..Default::default() };
    let mut w = SessionWriter::create(path, &camera(), o).expect("create");
    for k in 0..frames {
        let (c, d) = (rgb(k), depth(k));
        w.write_frame(&RecordedFrame {
            stamp_ns: T0 + u64::from(k) * 100_000_000,
            width: W,
            height: H,
            rgb: &c,
            depth_mm: Some(&d),
            world_from_camera: world_from_camera(k),
        })
        .expect("write_frame");
    }
    w.finish().expect("finish");
}

fn assert_pose_close(a: &Pose, b: &Pose, tol: f64, what: &str) {
    let dt = (a.translation.vector - b.translation.vector).norm();
    let dr = a.rotation.angle_to(&b.rotation);
    assert!(dt < tol && dr < tol, "{what}: translation off by {dt}, rotation by {dr} rad\n{a}\n{b}");
}

fn pose7(v: &serde_json::Value) -> Pose {
    let f: Vec<f64> = v.as_array().expect("array").iter().map(|x| x.as_f64().expect("num")).collect();
    Pose::from_parts(Translation3::new(f[0], f[1], f[2]), UnitQuaternion::from_quaternion(Quaternion::new(f[6], f[3], f[4], f[5])))
}

fn sha(bytes: &[u8]) -> String {
    Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

#[test]
fn sim_mcap_raw_round_trip_is_exact_with_default_topics() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mcap = dir.path().join("sim.mcap");
    write_sim(&mcap, ImageFormat::Raw, 4);
    let out = dir.path().join("session");
    let s = ingest(&mcap, &out, &IngestOptions::default()).expect("ingest");
    assert_eq!((s.frames, s.depth_frames, s.dropped_no_pose), (4, 4, 0), "{s}");
    assert!(s.extrinsic_source.starts_with("tf base_link"), "{s}");
    let session = Session::open(&out).expect("open");
    session.validate_files().expect("validate");
    assert_eq!(session.meta.source.kind, "mcap");
    let c = session.camera();
    assert_eq!((c.width, c.height, c.fx, c.fy, c.cx, c.cy), (W, H, 20.0, 21.0, 7.5, 5.5));
    let poses = session.read_poses().expect("poses").expect("some poses");
    for k in 0..4u32 {
        let i = k as usize;
        assert_eq!(session.read_image(i).expect("img").into_raw(), rgb(k), "frame {k} pixels");
        assert_eq!(session.read_depth(i).expect("depth").expect("has depth").mm, depth(k), "frame {k} depth");
        assert!((session.meta.frames[i].timestamp - (1_700_000_000.0 + 0.1 * k as f64)).abs() < 1e-6);
        assert_pose_close(&poses[i].world_from_camera, &world_from_camera(k), 1e-6, &format!("frame {k}"));
    }
    let b = session.meta.base_from_camera.expect("base_from_camera");
    assert_pose_close(&pose7(&serde_json::json!(b)), &base_from_camera(), 1e-9, "base_from_camera");
    // A second ingest into the same folder is refused unless asked to overwrite.
    assert!(ingest(&mcap, &out, &IngestOptions::default()).is_err());
    ingest(&mcap, &out, &IngestOptions { overwrite: true, ..Default::default() }).expect("overwrite");
}

#[test]
fn sim_mcap_jpeg_keeps_recorded_bytes_and_poses() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mcap = dir.path().join("sim_jpeg.mcap");
    write_sim(&mcap, ImageFormat::Jpeg { quality: 95 }, 3);
    let out = dir.path().join("session");
    let s = ingest(&mcap, &out, &IngestOptions::default()).expect("ingest");
    assert_eq!(s.frames, 3);
    assert_eq!(s.image_topic, ksi_record::session_writer::topics::COLOR_COMPRESSED);
    let session = Session::open(&out).expect("open");
    assert!(session.meta.frames[0].image.ends_with(".jpg"));
    let poses = session.read_poses().expect("poses").expect("some");
    for k in 0..3u32 {
        let img = session.read_image(k as usize).expect("img").into_raw();
        let want = rgb(k);
        let mad = img.iter().zip(&want).map(|(a, b)| (*a as f64 - *b as f64).abs()).sum::<f64>() / want.len() as f64;
        assert!(mad < 20.0, "frame {k}: mean abs difference {mad}");
        assert_pose_close(&poses[k as usize].world_from_camera, &world_from_camera(k), 1e-6, "jpeg pose");
    }
}

#[test]
fn stride_and_min_distance_subsample() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mcap = dir.path().join("sim.mcap");
    write_sim(&mcap, ImageFormat::Raw, 6);
    let s = ingest(&mcap, &dir.path().join("a"), &IngestOptions { stride: 2, ..Default::default() }).expect("stride");
    assert_eq!((s.frames, s.skipped_subsample), (3, 3));
    // Frames are ~0.32 m apart: 0.5 m keeps every second one.
    let s = ingest(&mcap, &dir.path().join("b"), &IngestOptions { min_distance: 0.5, ..Default::default() }).expect("dist");
    assert_eq!((s.frames, s.skipped_subsample), (3, 3), "{s}");
    let session = Session::open(dir.path().join("b")).expect("open");
    assert_eq!(session.read_image(1).expect("img").into_raw(), rgb(2));
}

fn check_blt_session(out: &Path, exp: &serde_json::Value, check_depth: bool) {
    let session = Session::open(out).expect("open");
    session.validate_files().expect("validate");
    let c = session.camera();
    let k: Vec<f64> = exp["k"].as_array().expect("k").iter().map(|v| v.as_f64().expect("f")).collect();
    assert_eq!((c.width, c.height), (32, 24));
    assert_eq!((c.fx, c.cx, c.fy, c.cy), (k[0], k[2], k[4], k[5]));
    let d: Vec<f64> = exp["d"].as_array().expect("d").iter().map(|v| v.as_f64().expect("f")).collect();
    assert_eq!(c.distortion.coeffs, d);
    let frames = exp["frames"].as_array().expect("frames");
    assert_eq!(session.len(), frames.len());
    let poses = session.read_poses().expect("poses").expect("some");
    for (i, f) in frames.iter().enumerate() {
        let stamp = f["stamp_ns"].as_u64().expect("stamp") as f64 * 1e-9;
        assert!((session.meta.frames[i].timestamp - stamp).abs() < 1e-6, "frame {i}: header stamp, not log time");
        assert_pose_close(&poses[i].world_from_camera, &pose7(&f["world_from_camera"]), 1e-6, &format!("frame {i}"));
        let img = session.read_image(i).expect("img");
        assert_eq!(sha(img.as_raw()), f["rgb_sha256"].as_str().expect("sha"), "frame {i} pixels");
        if check_depth {
            let dm = session.read_depth(i).expect("depth").expect("has depth");
            let bytes: Vec<u8> = dm.mm.iter().flat_map(|v| v.to_le_bytes()).collect();
            assert_eq!(sha(&bytes), f["depth_sha256"].as_str().expect("sha"), "frame {i} depth");
        }
    }
}

#[test]
fn rosbags_ros1_bag_bz2_with_blt_topics() {
    let exp = expected();
    let e = &exp["blt_tiny"];
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("s");
    let s = ingest(&fixtures().join("blt_tiny.bag"), &out, &IngestOptions::default()).expect("ingest");
    assert_eq!(s.images_seen, 4);
    assert_eq!(s.dropped_no_pose, 1);
    assert_eq!(s.depth_topic.as_deref(), Some("/depth_republish/compressedDepth"));
    assert!(s.extrinsic_source.contains("zed_left_camera_optical_frame"), "{s}");
    assert_pose_close(&s.base_from_camera, &pose7(&e["base_from_camera"]), 1e-9, "tf chain");
    check_blt_session(&out, e, true);
    assert_eq!(Session::open(&out).expect("open").meta.source.kind, "rosbag");
}

#[test]
fn rosbags_ros2_mcap_with_blt_topics_and_raw_rgba() {
    let exp = expected();
    let e = &exp["blt_tiny"];
    let mcap = fixtures().join("blt_tiny_ros2/blt_tiny_ros2.mcap");
    let dir = tempfile::tempdir().expect("tempdir");
    let s = ingest(&mcap, &dir.path().join("a"), &IngestOptions::default()).expect("ingest");
    assert_eq!((s.images_seen, s.frames, s.dropped_no_pose, s.depth_frames), (4, 3, 1, 3));
    check_blt_session(&dir.path().join("a"), e, true);
    // The rgba8 sensor_msgs/Image variant of the same frames (its frame_id has no tf: fallback).
    let topics = TopicOverrides { image: Some("/camera/image_raw".into()), depth: Some(String::new()), ..Default::default() };
    let opts = IngestOptions { topics, base_from_camera: Some(pose7(&e["base_from_camera"])), ..Default::default() };
    let s = ingest(&mcap, &dir.path().join("b"), &opts).expect("ingest rgba");
    assert_eq!(s.extrinsic_source, "option base_from_camera");
    check_blt_session(&dir.path().join("b"), e, false);
}

#[test]
fn rosbags_convert_ros1_to_ros2_mcap() {
    let exp = expected();
    let mcap = fixtures().join("blt_tiny_converted/blt_tiny_converted.mcap");
    let dir = tempfile::tempdir().expect("tempdir");
    let s = ingest(&mcap, &dir.path().join("s"), &IngestOptions::default()).expect("ingest");
    assert_eq!((s.frames, s.dropped_no_pose, s.depth_frames), (3, 1, 3), "{s}");
    check_blt_session(&dir.path().join("s"), &exp["blt_tiny"], true);
    let i = info(&mcap).expect("info");
    assert_eq!(i.topic("/odometry/gps").expect("odom").msg_type, "nav_msgs/msg/Odometry");
    assert_eq!(i.topic("/odometry/gps").expect("odom").encoding, "cdr");
}

#[test]
fn rosbags_ros1_bag_lz4_navsatfix_bgr8() {
    let exp = expected();
    let e = &exp["gps_lz4"];
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("s");
    let topics =
        TopicOverrides { image: Some("/cam/image_raw".into()), camera_info: Some("/cam/camera_info".into()), ..Default::default() };
    let s = ingest(&fixtures().join("gps_lz4.bag"), &out, &IngestOptions { topics, ..Default::default() }).expect("ingest");
    eprintln!("{s}");
    assert!(s.pose_topic.starts_with("/gps/fix"), "{s}");
    assert!(s.notes.iter().any(|n| n.contains("optical rotation")), "{s}");
    check_blt_session(&out, e, false);
}

#[test]
fn info_lists_topics_counts_and_rates() {
    let bag = info(&fixtures().join("blt_tiny.bag")).expect("info bag");
    let odo = bag.topic("/odometry/gps").expect("odometry");
    assert_eq!((odo.count, odo.msg_type.as_str()), (8, "nav_msgs/Odometry"));
    assert!((odo.rate_hz().expect("rate") - 20.0).abs() < 1e-6);
    assert_eq!(bag.topic("/tf_static").expect("tf").count, 1);
    let text = bag.to_string();
    eprintln!("{text}");
    assert!(text.contains("ROS 1 bag") && text.contains("/front/zed_node/rgb/image_rect_color/compressed"), "{text}");
    let m = info(&fixtures().join("blt_tiny_ros2/blt_tiny_ros2.mcap")).expect("info mcap");
    assert_eq!(m.topic("/camera/image_raw").expect("raw").count, 4);
    assert_eq!(m.topic("/odometry/gps").expect("odom").msg_type, "nav_msgs/msg/Odometry");
    assert_eq!(m.message_count, bag.message_count + 4);
    assert!(ksi_record::info_cmd(&fixtures().join("gps_lz4.bag")).expect("cmd").contains("/gps/fix"));
}

#[test]
fn truncated_and_corrupt_files_error_without_panic_or_session() {
    let dir = tempfile::tempdir().expect("tempdir");
    let sim = dir.path().join("sim.mcap");
    write_sim(&sim, ImageFormat::Raw, 3);
    for src in [fixtures().join("blt_tiny.bag"), fixtures().join("gps_lz4.bag"), sim] {
        let bytes = std::fs::read(&src).expect("read");
        for cut in [0usize, 7, 20, 300, bytes.len() / 3, bytes.len() / 2, bytes.len() - 5] {
            let p = dir.path().join(format!("cut_{cut}.{}", src.extension().and_then(|e| e.to_str()).unwrap_or("x")));
            std::fs::write(&p, &bytes[..cut]).expect("write");
            let out = dir.path().join(format!("out_{cut}"));
            let topics =
                TopicOverrides { image: Some("/cam/image_raw".into()), camera_info: Some("/cam/camera_info".into()), ..Default::default() };
            let opts = if src.ends_with("gps_lz4.bag") { IngestOptions { topics, ..Default::default() } } else { IngestOptions::default() };
            let r = ingest(&p, &out, &opts);
            let err = r.expect_err("truncated file must fail").to_string();
            if cut == bytes.len() / 2 {
                eprintln!("{err}");
            }
            assert!(err.contains(&*p.to_string_lossy()), "error names the file: {err}");
            assert!(!out.join("session.json").exists());
            assert!(info(&p).is_err() || cut > 0, "info of an empty file fails");
        }
        // Flip bytes in the middle: error or (if only pixels were hit) a valid session, never a panic.
        let mut bad = bytes.clone();
        for b in bad[bytes.len() / 2..bytes.len() / 2 + 64].iter_mut() {
            *b ^= 0x5A;
        }
        let p = dir.path().join("flipped");
        std::fs::write(&p, &bad).expect("write");
        let _ = ingest(&p, &dir.path().join("out_flipped"), &IngestOptions::default());
        let _ = info(&p);
    }
}

/// A robot-like recording: the fused pose on /odometry/gps, drifting wheel odometry on /odom and
/// GNSS fixes with their own noise and a dropout.
fn write_robot(path: &Path, frames: u32) -> (Vec<Pose>, Vec<Option<[f64; 3]>>) {
    use ksi_record::session_writer::{GnssReading, RobotReadings, topics};
    let o = RecordingOptions {
        base_from_camera: base_from_camera(),
        pose_topic: topics::ODOMETRY_FUSED.into(),
        wheel_odometry: true,
        ..Default::default()
    };
    let mut w = SessionWriter::create(path, &camera(), o).expect("create");
    // Odometry starts at its own origin and drifts in heading.
    let odom_from_world = Pose::from_parts(Translation3::new(-3.0, 1.0, 0.0), UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.4));
    let (mut odo, mut fixes) = (Vec::new(), Vec::new());
    for k in 0..frames {
        let c = rgb(k);
        let drift = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.01 * k as f64);
        let odom_from_camera = Pose::from_parts(Translation3::identity(), drift) * odom_from_world * world_from_camera(k);
        let centre = world_from_camera(k).translation.vector;
        let gnss = (k != 2).then(|| [centre.x + 0.5, centre.y - 0.3, centre.z + 0.1]);
        let robot = RobotReadings { odom_from_camera, gnss: gnss.map(|xyz| GnssReading { world_xyz: xyz, sigma_m: 1.5 }) };
        let frame = RecordedFrame {
            stamp_ns: T0 + u64::from(k) * 100_000_000,
            width: W,
            height: H,
            rgb: &c,
            depth_mm: None,
            world_from_camera: world_from_camera(k),
        };
        // A writer with wheel odometry refuses a frame without the robot's readings.
        if k == 0 {
            assert!(w.write_frame(&frame).is_err());
        }
        w.write_robot_frame(&frame, &robot).expect("write_robot_frame");
        odo.push(odom_from_camera);
        fixes.push(gnss);
    }
    w.finish().expect("finish");
    (odo, fixes)
}

#[test]
fn robot_recording_gives_gnss_in_the_map_frame_and_wheel_odometry() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mcap = dir.path().join("robot.mcap");
    let (odo, fixes) = write_robot(&mcap, 5);
    let out = dir.path().join("session");
    let s = ingest(&mcap, &out, &IngestOptions::default()).expect("ingest");
    assert!(s.pose_topic.starts_with("/odometry/gps"), "{s}");
    let g = s.gnss.as_ref().expect("gnss written");
    assert_eq!((g.topic.as_str(), g.fixes), ("/gps/fix", 4), "{s}");
    assert!(g.datum_source.contains("metadata"), "{s}");
    assert_eq!(s.wheel_odometry_topic.as_deref(), Some("/odom"), "{s}");
    let session = Session::open(&out).expect("open");
    let poses = session.read_poses().expect("poses").expect("poses");
    for (k, p) in poses.iter().enumerate() {
        assert_pose_close(&p.world_from_camera, &world_from_camera(k as u32), 1e-6, &format!("pose {k}"));
    }
    // odometry.tum: the wheel odometry at each frame, in the odom frame (not the map frame).
    let o = session.read_odometry().expect("odometry").expect("odometry.tum");
    for (k, p) in o.iter().enumerate() {
        assert_pose_close(&p.world_from_camera, &odo[k], 1e-6, &format!("odometry {k}"));
    }
    // gnss.csv: the fixes back in the map frame through the recording's datum; the dropout stays a gap.
    let got = session.read_gnss().expect("gnss").expect("gnss.csv");
    let want: Vec<(f64, [f64; 3])> =
        fixes.iter().enumerate().filter_map(|(k, f)| f.map(|x| (session.meta.frames[k].timestamp, x))).collect();
    assert_eq!(got.len(), want.len());
    for (f, (t, x)) in got.iter().zip(&want) {
        assert!((f.timestamp - t).abs() < 1e-6 && (f.sigma_m - 1.5).abs() < 1e-9);
        for a in 0..3 {
            assert!((f.xyz[a] - x[a]).abs() < 1e-4, "fix at {t}: {:?} vs {x:?}", f.xyz);
        }
    }
    // Another datum moves every fix: 0.001 deg further north is about 111 m south in this frame.
    let out2 = dir.path().join("session2");
    let d = ksi_record::GeoOrigin { lat_deg: ksi_record::GeoOrigin::default().lat_deg + 0.001, ..Default::default() };
    let s2 = ingest(&mcap, &out2, &IngestOptions { datum: Some(d), ..Default::default() }).expect("ingest with datum");
    assert_eq!(s2.gnss.as_ref().expect("gnss").datum_source, "option");
    let moved = Session::open(&out2).expect("open").read_gnss().expect("gnss").expect("gnss.csv");
    let dy = got[0].xyz[1] - moved[0].xyz[1];
    assert!((dy - 111.2).abs() < 1.0, "datum shift gave {dy} m");
    // Without wheel odometry (disabled) there is no odometry.tum.
    let out3 = dir.path().join("session3");
    let topics = TopicOverrides { wheel_odometry: Some(String::new()), ..Default::default() };
    let s3 = ingest(&mcap, &out3, &IngestOptions { topics, ..Default::default() }).expect("ingest");
    assert!(s3.wheel_odometry_topic.is_none() && !out3.join("odometry.tum").exists());
    assert!(ksi_record::GeoOrigin::parse("53.2,-0.5,30").is_ok() && ksi_record::GeoOrigin::parse("53.2").is_err());
    assert!(ksi_record::GeoOrigin::parse("95,0").is_err() && ksi_record::GeoOrigin::parse("a,b").is_err());
}

/// The same robot recording as a ROS 1 bag: it ingests to the same session as the MCAP (poses,
/// wheel odometry, GNSS in the map frame through the `/local_xy_origin` datum, the same pixels),
/// and the PyPI `rosbags` reader, when `KSI_BAG_PYTHON` names a Python that has it, opens it
/// through its index, finds every MD5 sum right and decodes every message (tools/check_bag.py).
#[test]
fn robot_bag_ingests_like_the_robot_mcap() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (mcap, bag) = (dir.path().join("robot.mcap"), dir.path().join("robot.bag"));
    let (odo, _) = write_robot(&mcap, 5);
    write_robot(&bag, 5);
    assert_eq!(ksi_record::info(&bag).expect("info").format, ksi_record::RecordingFormat::Bag);
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let sa = ingest(&mcap, &a, &IngestOptions::default()).expect("ingest mcap");
    let sb = ingest(&bag, &b, &IngestOptions::default()).expect("ingest bag");
    assert_eq!(Session::open(&b).expect("open").meta.source.kind, "rosbag");
    assert!(sb.pose_topic.starts_with("/odometry/gps"), "{sb}");
    let g = sb.gnss.as_ref().expect("gnss from the bag");
    assert!(g.datum_source.contains("/local_xy_origin"), "{sb}");
    assert_eq!(g.datum, ksi_record::GeoOrigin::default());
    assert_eq!((g.fixes, sb.wheel_odometry_topic.as_deref()), (4, Some("/odom")), "{sb}");
    let (pa, pb) = (Session::open(&a).expect("a"), Session::open(&b).expect("b"));
    let poses = pb.read_poses().expect("poses").expect("poses");
    for (k, p) in poses.iter().enumerate() {
        assert_pose_close(&p.world_from_camera, &world_from_camera(k as u32), 1e-6, &format!("bag pose {k}"));
    }
    for (k, p) in pb.read_odometry().expect("odometry").expect("odometry.tum").iter().enumerate() {
        assert_pose_close(&p.world_from_camera, &odo[k], 1e-6, &format!("bag odometry {k}"));
    }
    let (ga, gb) = (pa.read_gnss().expect("gnss").expect("a"), pb.read_gnss().expect("gnss").expect("b"));
    assert_eq!(ga.len(), gb.len());
    for (x, y) in ga.iter().zip(&gb) {
        assert!((x.timestamp - y.timestamp).abs() < 1e-9 && (0..3).all(|i| (x.xyz[i] - y.xyz[i]).abs() < 1e-9));
    }
    assert_eq!(pa.meta.frames.len(), pb.meta.frames.len());
    for (fa, fb) in pa.meta.frames.iter().zip(&pb.meta.frames) {
        let (ia, ib) = (std::fs::read(a.join(&fa.image)).expect("a"), std::fs::read(b.join(&fb.image)).expect("b"));
        assert_eq!(sha(&ia), sha(&ib), "{}", fa.image);
    }
    // The two containers carry the same topics and message counts (the bag has no metadata record).
    let (ia, ib) = (ksi_record::info(&mcap).expect("info"), ksi_record::info(&bag).expect("info"));
    for t in &ia.topics {
        assert_eq!(ib.topic(&t.topic).map(|x| x.count), Some(t.count), "{}", t.topic);
    }
    assert_eq!(sa.frames, sb.frames);

    let Some(python) = std::env::var_os("KSI_BAG_PYTHON") else {
        eprintln!("KSI_BAG_PYTHON not set: skipping the tools/check_bag.py (rosbags) cross-check");
        return;
    };
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tools/check_bag.py");
    let out = std::process::Command::new(python).arg(script).arg(&bag).output().expect("run python");
    let stdout = String::from_utf8_lossy(&out.stdout);
    eprintln!("{stdout}{}", String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "check_bag.py failed:\n{stdout}");
    assert!(stdout.contains("/odometry/gps: 5 x nav_msgs/msg/Odometry (cd5e73d190d741a2f92e81eda573aca7)"), "{stdout}");
    assert!(stdout.contains("/gps/fix: 4 x sensor_msgs/msg/NavSatFix"), "{stdout}");
}
