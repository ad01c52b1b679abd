//! End-to-end: write small sessions with `SessionWriter`, read them back with the `mcap`
//! crate directly and through `mcap_reader`.

use std::path::Path;

use ksi_core::{Camera, Pose};
use ksi_record::mcap_reader::{McapFile, read_topic, summarize};
use ksi_record::ros;
use ksi_record::session_writer::topics;
use ksi_record::{GeoOrigin, ImageFormat, RecordedFrame, RecordingOptions, SessionWriter};
use nalgebra::{Translation3, UnitQuaternion, Vector3};

const W: u32 = 8;
const H: u32 = 6;

fn camera() -> Camera {
    Camera::pinhole(W, H, 10.0, 11.0, 3.5, 2.5)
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

/// Frame 0 puts base_link at the world origin; later frames drive forward (+x of base) at 1 m/s
/// while yawing, stamps 100 ms apart.
fn world_from_camera(k: u32) -> Pose {
    let world_from_base = if k == 0 {
        Pose::identity()
    } else {
        Pose::from_parts(Translation3::new(0.1 * k as f64, 0.0, 0.0), UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.0))
    };
    world_from_base * base_from_camera()
}

const T0: u64 = 1_700_000_000_000_000_000;

fn stamp(k: u32) -> u64 {
    T0 + u64::from(k) * 100_000_000
}

fn opts(image_format: ImageFormat, with_depth: bool) -> RecordingOptions {
    RecordingOptions { image_format, with_depth, base_from_camera: base_from_camera(), ..Default::default() }
}

fn write_session(path: &Path, o: RecordingOptions, frames: u32) {
    let mut w = SessionWriter::create(path, &camera(), o).expect("create");
    for k in 0..frames {
        let (c, d) = (rgb(k), depth(k));
        w.write_frame(&RecordedFrame {
            stamp_ns: stamp(k),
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

fn dir_entries(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> =
        std::fs::read_dir(dir).expect("ls").map(|e| e.expect("entry").file_name().to_string_lossy().into_owned()).collect();
    v.sort();
    v
}

#[test]
fn raw_session_has_all_topics_with_ros2_schemas_and_counts() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("s.mcap");
    write_session(&path, opts(ImageFormat::Raw, true), 3);
    assert_eq!(dir_entries(dir.path()), vec!["s.mcap".to_string()], "temp file left behind");

    // Straight through the mcap crate: schemas, encodings and counts.
    let bytes = std::fs::read(&path).expect("read");
    let summary = mcap::Summary::read(&bytes).expect("summary").expect("has summary");
    let want = [
        (topics::COLOR_RAW, "sensor_msgs/msg/Image", 3u64),
        (topics::COLOR_INFO, "sensor_msgs/msg/CameraInfo", 3),
        (topics::DEPTH_RAW, "sensor_msgs/msg/Image", 3),
        (topics::ODOMETRY_GT, "nav_msgs/msg/Odometry", 3),
        (topics::GPS_FIX, "sensor_msgs/msg/NavSatFix", 3),
        (topics::TF, "tf2_msgs/msg/TFMessage", 3),
        (topics::TF_STATIC, "tf2_msgs/msg/TFMessage", 1),
        (topics::LOCAL_XY_ORIGIN, "geometry_msgs/msg/PoseStamped", 1),
    ];
    let stats = summary.stats.as_ref().expect("statistics");
    assert_eq!(summary.channels.len(), want.len());
    for (topic, schema_name, count) in want {
        let ch = summary.channels.values().find(|c| c.topic == topic).unwrap_or_else(|| panic!("no {topic}"));
        assert_eq!(ch.message_encoding, "cdr");
        let schema = ch.schema.as_ref().expect("schema");
        assert_eq!(schema.name, schema_name);
        assert_eq!(schema.encoding, "ros2msg");
        assert_eq!(schema.data.as_ref(), ros::schema_text(schema_name).expect("known").as_bytes());
        assert_eq!(stats.channel_message_counts.get(&ch.id), Some(&count), "{topic}");
    }
    assert_eq!(stats.message_count, 20);
    assert_eq!((stats.message_start_time, stats.message_end_time), (stamp(0), stamp(2)));
    let mut n = 0;
    for m in mcap::MessageStream::new(&bytes).expect("stream") {
        let m = m.expect("message");
        assert_eq!(m.log_time, m.publish_time);
        n += 1;
    }
    assert_eq!(n, 20);

    // And through our summary.
    let s = summarize(&path).expect("summarize");
    assert_eq!(s.message_count, 20);
    assert_eq!((s.first_log_time, s.last_log_time), (Some(stamp(0)), Some(stamp(2))));
    let odom = s.channel(topics::ODOMETRY_GT).expect("odom");
    assert_eq!(odom.schema_name.as_deref(), Some("nav_msgs/msg/Odometry"));
    assert_eq!((odom.schema_encoding.as_str(), odom.message_encoding.as_str()), ("ros2msg", "cdr"));
    assert_eq!(odom.message_count, 3);
    assert_eq!(s.channel(topics::TF_STATIC).expect("tf_static").message_count, 1);
}

#[test]
fn messages_decode_back_to_what_was_written() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("s.mcap");
    write_session(&path, opts(ImageFormat::Raw, true), 3);
    let file = McapFile::open(&path).expect("open");

    let images = file.read_topic::<ros::Image>(topics::COLOR_RAW).expect("images");
    assert_eq!(images.len(), 3);
    for (k, m) in images.iter().enumerate() {
        assert_eq!(m.log_time, stamp(k as u32));
        assert_eq!(m.msg.header.stamp.to_nanos(), Some(stamp(k as u32)));
        assert_eq!(m.msg.header.frame_id, "camera_optical_frame");
        assert_eq!((m.msg.width, m.msg.height, m.msg.step), (W, H, W * 3));
        assert_eq!(m.msg.encoding, "rgb8");
        assert_eq!(m.msg.data, rgb(k as u32));
    }

    let depths = file.read_topic::<ros::Image>(topics::DEPTH_RAW).expect("depth");
    assert_eq!(depths[1].msg.encoding, "16UC1");
    assert_eq!(depths[1].msg.step, W * 2);
    let mm: Vec<u16> = depths[1].msg.data.chunks_exact(2).map(|b| u16::from_le_bytes([b[0], b[1]])).collect();
    assert_eq!(mm, depth(1));

    let infos = file.read_topic::<ros::CameraInfo>(topics::COLOR_INFO).expect("info");
    let info = &infos[2].msg;
    assert_eq!(info.k, [10.0, 0.0, 3.5, 0.0, 11.0, 2.5, 0.0, 0.0, 1.0]);
    assert_eq!(info.p, [10.0, 0.0, 3.5, 0.0, 0.0, 11.0, 2.5, 0.0, 0.0, 0.0, 1.0, 0.0]);
    assert_eq!(info.r, [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
    assert_eq!((info.width, info.height, info.distortion_model.as_str()), (W, H, "plumb_bob"));
    assert_eq!(info.d, vec![0.0; 5]);
    assert_eq!(info.header.stamp.to_nanos(), Some(stamp(2)));

    let odoms = file.read_topic::<ros::Odometry>(topics::ODOMETRY_GT).expect("odom");
    for (k, m) in odoms.iter().enumerate() {
        assert_eq!((m.msg.header.frame_id.as_str(), m.msg.child_frame_id.as_str()), ("map", "base_link"));
        let world_from_base = m.msg.pose.pose.to_isometry().expect("unit quaternion");
        let back = world_from_base * base_from_camera();
        let want = world_from_camera(k as u32);
        assert!((back.to_homogeneous() - want.to_homogeneous()).norm() < 1e-9, "frame {k}");
    }
    // 0.1 m per 100 ms straight ahead: 1 m/s along base x from the second frame on.
    let v = odoms[2].msg.twist.twist.linear;
    assert!((v.x - 1.0).abs() < 1e-6 && v.y.abs() < 1e-9 && v.z.abs() < 1e-9, "{v:?}");
    assert_eq!(odoms[0].msg.twist.twist, ros::Twist::default());

    let tfs = file.read_topic::<ros::TfMessage>(topics::TF).expect("tf");
    assert_eq!(tfs.len(), 3);
    let e = &tfs[1].msg.transforms[0];
    assert_eq!((e.header.frame_id.as_str(), e.child_frame_id.as_str()), ("map", "base_link"));
    let iso = e.transform.to_isometry().expect("unit");
    assert!((iso * base_from_camera()).translation.vector.metric_distance(&world_from_camera(1).translation.vector) < 1e-9);

    let statics = file.read_topic::<ros::TfMessage>(topics::TF_STATIC).expect("tf_static");
    assert_eq!(statics.len(), 1);
    assert_eq!(statics[0].log_time, stamp(0));
    let e = &statics[0].msg.transforms[0];
    assert_eq!((e.header.frame_id.as_str(), e.child_frame_id.as_str()), ("base_link", "camera_optical_frame"));
    let iso = e.transform.to_isometry().expect("unit");
    assert!((iso.to_homogeneous() - base_from_camera().to_homogeneous()).norm() < 1e-12);

    let fixes = read_topic::<ros::NavSatFix>(&path, topics::GPS_FIX).expect("gps");
    let o = GeoOrigin::default();
    let f0 = &fixes[0].msg;
    assert!((f0.latitude - o.lat_deg).abs() < 1e-10 && (f0.longitude - o.lon_deg).abs() < 1e-10);
    assert!((f0.altitude - o.alt_m).abs() < 1e-6);
    assert_eq!(f0.status.status, ros::NavSatStatus::STATUS_FIX);
    assert_eq!(f0.status.service, ros::NavSatStatus::SERVICE_GPS);
    assert_eq!(f0.position_covariance_type, ros::NavSatFix::COVARIANCE_TYPE_KNOWN);
    assert!((f0.position_covariance[0] - 0.02 * 0.02).abs() < 1e-15);
    // Frame 2 is 0.2 m east: longitude grows, latitude stays.
    let enu = o.geodetic_to_enu(fixes[2].msg.latitude, fixes[2].msg.longitude, fixes[2].msg.altitude);
    assert!((enu - Vector3::new(0.2, 0.0, 0.0)).norm() < 1e-6, "{enu}");

    // Asking for the wrong type names the topic.
    let err = file.read_topic::<ros::CameraInfo>(topics::COLOR_RAW).expect_err("wrong type");
    assert!(err.to_string().contains(topics::COLOR_RAW) && err.to_string().contains("sensor_msgs/msg/Image"), "{err}");
}

#[test]
fn jpeg_mode_writes_compressed_images_that_decode() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("j.mcap");
    write_session(&path, opts(ImageFormat::Jpeg { quality: 90 }, false), 2);
    let s = summarize(&path).expect("summarize");
    assert!(s.channel(topics::COLOR_RAW).is_none() && s.channel(topics::DEPTH_RAW).is_none());
    let ch = s.channel(topics::COLOR_COMPRESSED).expect("compressed topic");
    assert_eq!(ch.schema_name.as_deref(), Some("sensor_msgs/msg/CompressedImage"));
    assert_eq!(ch.message_count, 2);
    let imgs = read_topic::<ros::CompressedImage>(&path, topics::COLOR_COMPRESSED).expect("read");
    assert_eq!(imgs[0].msg.format, "jpeg");
    let decoded = image::load_from_memory_with_format(&imgs[0].msg.data, image::ImageFormat::Jpeg).expect("jpeg");
    assert_eq!((decoded.width(), decoded.height()), (W, H));
}

#[test]
fn truncated_or_garbage_files_give_errors_not_panics() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("s.mcap");
    write_session(&path, opts(ImageFormat::Raw, true), 3);
    let bytes = std::fs::read(&path).expect("read");
    let cut = dir.path().join("cut.mcap");
    for len in [0, 5, 8, 40, bytes.len() / 3, bytes.len() / 2, bytes.len() - 30, bytes.len() - 1] {
        std::fs::write(&cut, &bytes[..len]).expect("write");
        let err = summarize(&cut).expect_err("truncated file must not summarise");
        assert!(err.to_string().contains("cut.mcap"), "{err}");
        assert!(read_topic::<ros::Image>(&cut, topics::COLOR_RAW).is_err(), "len {len}");
    }
    std::fs::write(&cut, b"this is not an mcap file at all, not even close").expect("write");
    assert!(summarize(&cut).is_err());
    assert!(summarize(&dir.path().join("missing.mcap")).expect_err("missing").to_string().contains("missing.mcap"));
}

#[test]
fn unfinished_writer_leaves_nothing_and_bad_frames_are_rejected() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("u.mcap");
    {
        let mut w = SessionWriter::create(&path, &camera(), opts(ImageFormat::Raw, true)).expect("create");
        let (c, d) = (rgb(0), depth(0));
        let frame =
            RecordedFrame { stamp_ns: stamp(0), width: W, height: H, rgb: &c, depth_mm: Some(&d), world_from_camera: world_from_camera(0) };
        w.write_frame(&frame).expect("frame");
        let err = w.write_frame(&RecordedFrame { rgb: &c[1..], ..frame }).expect_err("short rgb");
        assert!(err.to_string().contains("frame 1") && err.to_string().contains("rgb"), "{err}");
        let err = w.write_frame(&RecordedFrame { depth_mm: None, ..frame }).expect_err("no depth");
        assert!(err.to_string().contains("depth"), "{err}");
        let err = w.write_frame(&RecordedFrame { width: W + 1, ..frame }).expect_err("size");
        assert!(err.to_string().contains("camera"), "{err}");
        let err = w.write_frame(&RecordedFrame { stamp_ns: u64::MAX, ..frame }).expect_err("stamp");
        assert!(err.to_string().contains("stamp_ns"), "{err}");
        assert_eq!(w.frames_written(), 1);
        // Dropped without finish.
    }
    assert!(dir_entries(dir.path()).is_empty(), "{:?}", dir_entries(dir.path()));

    let err = SessionWriter::create(&path, &camera(), opts(ImageFormat::Jpeg { quality: 0 }, false)).err().expect("quality 0 rejected");
    assert!(err.to_string().contains("quality"), "{err}");
    assert!(dir_entries(dir.path()).is_empty());

    // An empty session is still a valid file with all channels declared.
    let w = SessionWriter::create(&path, &camera(), RecordingOptions::default()).expect("create");
    w.finish().expect("finish");
    let s = summarize(&path).expect("summarize");
    assert_eq!(s.message_count, 0);
    assert_eq!(s.channels.len(), 7, "{:?}", s.channels);
}

/// Cross-check with the reference Python readers when `KSI_MCAP_PYTHON` names a Python that has
/// `mcap` and `mcap-ros2-support` (skipped otherwise, so the suite needs no Python).
#[test]
fn python_reference_reader_decodes_everything() {
    let Some(python) = std::env::var_os("KSI_MCAP_PYTHON") else {
        eprintln!("KSI_MCAP_PYTHON not set: skipping the tools/check_mcap.py cross-check");
        return;
    };
    let dir = tempfile::tempdir().expect("tempdir");
    let raw = dir.path().join("raw.mcap");
    let jpeg = dir.path().join("jpeg.mcap");
    write_session(&raw, opts(ImageFormat::Raw, true), 3);
    write_session(&jpeg, opts(ImageFormat::Jpeg { quality: 80 }, false), 3);
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tools/check_mcap.py");
    let out = std::process::Command::new(python).arg(script).arg(&raw).arg(&jpeg).output().expect("run python");
    let stdout = String::from_utf8_lossy(&out.stdout);
    eprintln!("{stdout}{}", String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "check_mcap.py failed:\n{stdout}");
    assert!(stdout.contains("/camera/depth/image_raw") && stdout.contains("/camera/color/image_raw/compressed"));
}
