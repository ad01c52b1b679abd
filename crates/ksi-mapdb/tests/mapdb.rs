//! Round trips, error messages and `check()`.

mod common;

use common::*;
use ksi_core::Class;
use ksi_core::camera::{Distortion, DistortionModel};
use ksi_mapdb::*;

#[test]
fn round_trip_of_every_record_kind() {
    let dir = tempfile::tempdir().expect("tmp");
    let path = dir.path().join("march.map.db");
    let mut cam2 = camera();
    cam2.distortion = Distortion { model: DistortionModel::PlumbBob, coeffs: vec![-0.1, 0.02, 0.001, -0.002, 0.0005] };
    let n = 50;
    let (kps, plain, enr) = (keypoints(n, 1), floats(n * 8, 2), floats(n * 8, 3));
    let (img, img2, pid);
    {
        let mut db = MapDb::create(&path, &meta(8)).expect("create");
        let c1 = db.add_camera(&camera()).expect("camera");
        let c2 = db.add_camera(&cam2).expect("camera");
        img = image("images/000000.png", c1, 0);
        img2 = image("images/000001.png", c2, 1);
        let a = db
            .add_image(
                &img,
                &kps,
                &Descriptors::float(8, plain.clone()).expect("descriptors"),
                Some(&Descriptors::float(8, enr.clone()).expect("descriptors")),
            )
            .expect("add");
        let b = db.add_image(&img2, &[], &Descriptors::float(8, vec![]).expect("descriptors"), None).expect("add empty");
        assert_eq!((a, b), (ImageId(1), ImageId(2)));
        pid = db
            .add_points(&[
                point([1.5, -2.25, 0.125], &[(a, 3), (a, 49)], Some(Class::Building), Some(u64::MAX)),
                point([0.0, 1.0, 2.0], &[(a, 0)], None, None),
            ])
            .expect("points");
        db.close().expect("close");
    }
    assert!(
        !dir.path().join("march.map.db-wal").exists() || std::fs::metadata(dir.path().join("march.map.db-wal")).expect("wal").len() == 0
    );

    let db = MapDb::open(&path).expect("reopen");
    assert_eq!(db.meta(), &meta(8));
    let cams = db.cameras().expect("cameras");
    assert_eq!(cams.len(), 2);
    assert_eq!(cams[0].1, camera());
    assert_eq!(cams[1].1, cam2);

    let images = db.images().expect("images");
    assert_eq!(images.len(), 2);
    assert_eq!(images[0].record, img, "pose, stamp, name and camera are exact");
    assert_eq!(images[0].num_keypoints, n);
    assert_eq!(images[1].record, img2);
    assert_eq!(images[1].num_keypoints, 0);
    assert_eq!(db.image_by_name("images/000001.png").expect("by name").expect("some").id, ImageId(2));
    assert!(db.image_by_name("nope.png").expect("by name").is_none());
    assert!(db.has_image("images/000000.png").expect("has"));
    assert!(!db.has_image("images/000009.png").expect("has"));

    assert_eq!(kp_bits(&db.keypoints(ImageId(1)).expect("kps")), kp_bits(&kps), "keypoints byte-exact");
    let p = db.descriptors(ImageId(1), false).expect("plain").expect("some");
    assert_eq!((p.dim(), p.dtype()), (8, DType::F32));
    assert_eq!(bits(p.as_f32().expect("f32")), bits(&plain), "plain descriptors byte-exact");
    let e = db.descriptors(ImageId(1), true).expect("enriched").expect("some");
    assert_eq!(bits(e.as_f32().expect("f32")), bits(&enr), "enriched descriptors byte-exact");
    assert!(db.descriptors(ImageId(2), true).expect("none").is_none());
    assert_eq!(db.descriptors(ImageId(2), false).expect("empty").expect("some").rows(), 0);
    assert!(db.keypoints(ImageId(7)).is_err());
    assert!(db.descriptors(ImageId(7), false).is_err());

    let pts = db.points3d().expect("points");
    assert_eq!(pts.len(), 2);
    assert_eq!(pts[0].id, pid[0]);
    assert_eq!(pts[0].record, point([1.5, -2.25, 0.125], &[(ImageId(1), 3), (ImageId(1), 49)], Some(Class::Building), Some(u64::MAX)));
    assert_eq!(pts[1].record.class, None);
    assert_eq!(pts[1].record.track_id, None);
    let obs = db.observations_of_image(ImageId(1)).expect("obs");
    assert_eq!(obs.into_iter().collect::<Vec<_>>(), vec![(0, pid[1]), (3, pid[0]), (49, pid[0])]);

    let info = db.info().expect("info");
    assert_eq!(
        (info.cameras, info.images, info.enriched_images, info.keypoints, info.points, info.observations),
        (2, 2, 1, n as u64, 2, 3)
    );
    assert_eq!(info.per_class.get(&Class::Building), Some(&(1, 1)));
    assert!(info.file_size > 0);
    let text = info.to_string();
    assert!(text.contains("images         2 (1 with KSI descriptors)") && text.contains("building"), "{text}");
    assert!(db.check().expect("check").is_ok());
}

#[test]
fn u8_descriptors_round_trip() {
    let dir = tempfile::tempdir().expect("tmp");
    let path = dir.path().join("orb.db");
    let bytes: Vec<u8> = (0..10 * 32).map(|i| (i * 37 % 256) as u8).collect();
    {
        let mut m = meta(32);
        m.feature_type = "orb".into();
        m.encoder = String::new();
        let mut db = MapDb::create(&path, &m).expect("create");
        let c = db.add_camera(&camera()).expect("cam");
        db.add_image(&image("a.png", c, 0), &keypoints(10, 0), &Descriptors::binary(32, bytes.clone()).expect("descriptors"), None)
            .expect("add");
    }
    let db = MapDb::open_read_only(&path).expect("open ro");
    let d = db.descriptors(ImageId(1), false).expect("d").expect("some");
    assert_eq!((d.dim(), d.dtype(), d.as_u8()), (32, DType::U8, Some(&bytes[..])));
    assert_eq!(db.meta().feature_type, "orb");
}

#[test]
fn bad_writes_are_refused_with_clear_errors() {
    let dir = tempfile::tempdir().expect("tmp");
    let (mut db, ids) = small_map(&dir.path().join("m.db"), 5);
    let cam = CameraId(1);
    let e = db
        .add_image(&image("images/000000.png", cam, 0), &keypoints(1, 0), &Descriptors::float(8, floats(8, 0)).expect("descriptors"), None)
        .expect_err("dup");
    assert!(e.to_string().contains("`images/000000.png` is already in the map"), "{e}");
    let e = db
        .add_image(&image("x.png", cam, 0), &keypoints(2, 0), &Descriptors::float(8, floats(8, 0)).expect("descriptors"), None)
        .expect_err("count");
    assert!(e.to_string().contains("for 2 keypoints"), "{e}");
    let e = db
        .add_image(&image("x.png", cam, 0), &keypoints(1, 0), &Descriptors::float(4, floats(4, 0)).expect("descriptors"), None)
        .expect_err("dim");
    assert!(e.to_string().contains("descriptor_dim is 8"), "{e}");
    let e = db
        .add_image(&image("x.png", CameraId(9), 0), &keypoints(1, 0), &Descriptors::float(8, floats(8, 0)).expect("descriptors"), None)
        .expect_err("cam");
    assert!(e.to_string().contains("camera 9 is not in the map"), "{e}");
    assert!(!db.has_image("x.png").expect("has"), "failed writes leave nothing behind");
    let e = db.add_points(&[point([0.0; 3], &[(ids[0], 5)], None, None)]).expect_err("range");
    assert!(e.to_string().contains("keypoint index 5 in image 1 but the image has 5 keypoints"), "{e}");
    let e = db.add_points(&[point([0.0; 3], &[(ids[0], 4)], None, None), point([0.0; 3], &[(ids[0], 4)], None, None)]).expect_err("twice");
    assert!(e.to_string().contains("already observes another point"), "{e}");
    assert_eq!(db.points3d().expect("pts").len(), 3, "a failed add_points adds nothing");
    db.clear_points().expect("clear");
    assert_eq!(db.info().expect("info").observations, 0);
}

#[test]
fn wrong_user_version_is_named() {
    let dir = tempfile::tempdir().expect("tmp");
    let path = dir.path().join("old.map.db");
    MapDb::create(&path, &meta(8)).expect("create").close().expect("close");
    rusqlite::Connection::open(&path).expect("raw").execute_batch("PRAGMA user_version = 7").expect("set");
    let e = MapDb::open(&path).expect_err("version");
    assert!(matches!(e, MapError::Version { found: 7, expected: ksi_mapdb::SCHEMA_VERSION, .. }), "{e:?}");
    let msg = e.to_string();
    assert!(
        msg.contains("old.map.db") && msg.contains("version 7") && msg.contains(&format!("reads version {}", ksi_mapdb::SCHEMA_VERSION)),
        "{msg}"
    );
}

#[test]
fn non_map_files_are_named() {
    let dir = tempfile::tempdir().expect("tmp");
    let junk = dir.path().join("junk.db");
    std::fs::write(&junk, floats(1000, 5).iter().flat_map(|f| f.to_le_bytes()).collect::<Vec<u8>>()).expect("w");
    let e = MapDb::open(&junk).expect_err("junk");
    assert!(matches!(e, MapError::NotAMap { .. }), "{e:?}");
    assert!(e.to_string().contains("junk.db: not a KSI map database: not a SQLite database"), "{e}");

    let empty = dir.path().join("empty.db");
    std::fs::write(&empty, b"").expect("w");
    assert!(MapDb::open(&empty).expect_err("empty").to_string().contains("empty.db: not a KSI map database: the file is empty"));

    let other = dir.path().join("other.sqlite");
    rusqlite::Connection::open(&other).expect("raw").execute_batch("CREATE TABLE t(x)").expect("t");
    let e = MapDb::open(&other).expect_err("other");
    assert!(e.to_string().contains("other.sqlite: not a KSI map database: a SQLite database without the map schema"), "{e}");

    let missing = dir.path().join("missing.db");
    assert!(MapDb::open(&missing).expect_err("missing").to_string().contains("missing.db"));
    assert!(MapDb::create(&other, &meta(8)).expect_err("exists").to_string().contains("already exists"));
}

#[test]
fn corrupt_file_gives_a_clear_error() {
    let dir = tempfile::tempdir().expect("tmp");
    let path = dir.path().join("bad.map.db");
    let (db, _) = small_map(&path, 400);
    db.close().expect("close");
    // Overwrite everything after the first page (the schema page) with garbage.
    let mut bytes = std::fs::read(&path).expect("read");
    assert!(bytes.len() > 8192, "{}", bytes.len());
    let page = u16::from_be_bytes([bytes[16], bytes[17]]) as usize;
    for (i, b) in bytes[page..].iter_mut().enumerate() {
        *b = (i * 151 % 251) as u8;
    }
    std::fs::write(&path, &bytes).expect("write");
    let e = match MapDb::open(&path) {
        Err(e) => e,
        Ok(db) => match db.check() {
            Err(e) => e,
            Ok(r) => {
                assert!(!r.is_ok(), "check must find damage");
                assert!(!r.integrity.is_empty(), "{r}");
                return;
            }
        },
    };
    eprintln!("corrupt map: {e}");
    assert!(e.to_string().contains("bad.map.db"), "{e}");
    assert!(matches!(e, MapError::Corrupt { .. }), "{e:?}");
}

#[test]
fn check_passes_on_a_good_map_and_finds_hand_made_damage() {
    let dir = tempfile::tempdir().expect("tmp");
    let path = dir.path().join("m.db");
    let (db, _) = small_map(&path, 5);
    let r = db.check().expect("check");
    assert!(r.is_ok(), "{r}");
    assert_eq!(r.to_string(), "ok");
    db.close().expect("close");

    let raw = rusqlite::Connection::open(&path).expect("raw");
    raw.execute_batch(
        "PRAGMA foreign_keys = OFF;
         INSERT INTO observations(image_id, keypoint, point_id) VALUES (1, 999, 3);
         DELETE FROM descriptors WHERE image_id = 2 AND kind = 'plain';
         UPDATE points3d SET track_length = 5 WHERE id = 1;
         INSERT INTO observations(image_id, keypoint, point_id) VALUES (3, 4, 42);",
    )
    .expect("break");
    drop(raw);
    let db = MapDb::open(&path).expect("open");
    let r = db.check().expect("check");
    assert!(!r.is_ok());
    let text = r.to_string();
    assert!(text.contains("keypoint index out of range (point, image, keypoint, keypoints in image): 3 1 999 5"), "{text}");
    assert!(text.contains("image without plain descriptors: 2 images/000001.png"), "{text}");
    assert!(text.contains("track_length disagrees with the observations (point, track_length, observations): 1 5 2"), "{text}");
    assert!(text.contains("track_length disagrees with the observations (point, track_length, observations): 3 1 2"), "{text}");
    assert!(r.foreign_keys.iter().any(|l| l.contains("table observations") && l.contains("points3d")), "{text}");
    assert!(r.integrity.is_empty(), "{text}");
}

#[test]
fn stacked_descriptors_cover_every_image_in_order() {
    let dir = tempfile::tempdir().expect("tmp");
    let (db, ids) = small_map(&dir.path().join("m.db"), 6);
    let plain = db.stacked_descriptors(false).expect("plain");
    assert_eq!(plain.images, vec![(ids[0], 0..6), (ids[1], 6..12), (ids[2], 12..18)]);
    let all = plain.descriptors.as_f32().expect("f32");
    assert_eq!(all.len(), 18 * 8);
    assert_eq!(bits(&all[6 * 8..12 * 8]), bits(&floats(6 * 8, 101)));
    assert_eq!(plain.locate(13), Some((ids[2], 1)));
    assert_eq!(plain.locate(18), None);
    let enr = db.stacked_descriptors(true).expect("enriched");
    assert_eq!(enr.images.len(), 2, "the third image has no KSI descriptors");
    assert_eq!(bits(&enr.descriptors.as_f32().expect("f32")[..6 * 8]), bits(&floats(6 * 8, 200)));
}
