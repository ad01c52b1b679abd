//! Session folders: a valid one round-trips; malformed ones fail with errors naming the field.

use std::fs;
use std::path::Path;

use ksi_core::annotation::{ImageAnnotations, Instance, Source};
use ksi_core::pose::{StampedPose, look_at};
use ksi_core::session::{Frame, SessionMeta, SessionSource};
use ksi_core::{Camera, Class, Mask, Session, image_io};
use nalgebra::Point3;

fn make_session(dir: &Path, w: u32, h: u32, frames: usize) -> Session {
    let cam = Camera::zed2_blt(w, h);
    let mut meta = SessionMeta::new(
        "t",
        cam,
        SessionSource { kind: "synthetic".into(), uri: None, generator: None, seed: Some(1), description: None },
    );
    meta.month = Some("march".into());
    meta.date = Some("2026-03-15".into());
    for i in 0..frames {
        let image = format!("images/{i:06}.png");
        image_io::write_rgb(&dir.join(&image), w, h, &vec![100u8; (w * h * 3) as usize], 90).expect("img");
        meta.frames.push(Frame { timestamp: 100.0 + i as f64 * 0.5, image, depth: None });
    }
    let s = Session::create(dir, meta).expect("create");
    let poses: Vec<StampedPose> = (0..frames)
        .map(|i| StampedPose {
            timestamp: 100.0 + i as f64 * 0.5,
            world_from_camera: look_at(Point3::new(1.25, i as f64, 0.76), Point3::new(1.25, i as f64 + 5.0, 0.76), 0.0),
        })
        .collect();
    s.write_poses(&poses).expect("poses");
    s
}

fn edit_json(path: &Path, f: impl FnOnce(&mut serde_json::Value)) {
    let mut v: serde_json::Value = serde_json::from_slice(&fs::read(path).expect("read")).expect("json");
    f(&mut v);
    fs::write(path, serde_json::to_vec_pretty(&v).expect("ser")).expect("write");
}

fn open_err(dir: &Path) -> String {
    match Session::open(dir).and_then(|s| s.validate_files()) {
        Ok(_) => panic!("expected an error"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn valid_session_round_trips() {
    let d = tempfile::tempdir().expect("tmp");
    let s = make_session(d.path(), 64, 36, 3);
    let mut m = Mask::new(64, 36);
    m.set(5, 5, true);
    let mut a = ImageAnnotations::new(&s.meta.frames[0].image, 64, 36);
    a.instances.push(Instance::from_mask(1, Class::Trunk, Some(3), Source::Manual, &m));
    s.write_annotations(0, &a).expect("ann");
    let s2 = Session::open(d.path()).expect("open");
    assert_eq!(s2.meta, s.meta);
    let r = s2.validate_files().expect("valid");
    assert_eq!((r.frames, r.annotations, r.instances, r.poses), (3, 1, 1, true));
    assert_eq!(s2.read_poses().expect("poses").expect("some").len(), 3);
}

#[test]
fn missing_field_is_named() {
    let d = tempfile::tempdir().expect("tmp");
    make_session(d.path(), 64, 36, 1);
    edit_json(&d.path().join("session.json"), |v| {
        v["camera"].as_object_mut().expect("obj").remove("fx");
    });
    let e = open_err(d.path());
    assert!(e.contains("session.json") && e.contains("/camera") && e.contains("fx"), "{e}");
}

#[test]
fn wrong_type_is_named() {
    let d = tempfile::tempdir().expect("tmp");
    make_session(d.path(), 64, 36, 1);
    edit_json(&d.path().join("session.json"), |v| v["frames"][0]["timestamp"] = "noon".into());
    let e = open_err(d.path());
    assert!(e.contains("/frames/0/timestamp"), "{e}");
}

#[test]
fn path_escaping_the_session_is_rejected() {
    let d = tempfile::tempdir().expect("tmp");
    make_session(d.path(), 64, 36, 1);
    edit_json(&d.path().join("session.json"), |v| v["frames"][0]["image"] = "../../etc/x.png".into());
    let e = open_err(d.path());
    assert!(e.contains("/frames/0/image"), "{e}");
}

#[test]
fn image_size_mismatch_names_the_image() {
    let d = tempfile::tempdir().expect("tmp");
    make_session(d.path(), 64, 36, 2);
    image_io::write_rgb(&d.path().join("images/000001.png"), 32, 18, &vec![0u8; 32 * 18 * 3], 90).expect("img");
    let e = open_err(d.path());
    assert!(e.contains("000001.png") && e.contains("32x18 but session.json says 64x36"), "{e}");
}

#[test]
fn unknown_class_in_annotations_is_named() {
    let d = tempfile::tempdir().expect("tmp");
    let s = make_session(d.path(), 64, 36, 1);
    let mut a = ImageAnnotations::new(&s.meta.frames[0].image, 64, 36);
    let mut m = Mask::new(64, 36);
    m.set(1, 1, true);
    a.instances.push(Instance::from_mask(1, Class::Pole, None, Source::Manual, &m));
    s.write_annotations(0, &a).expect("ann");
    edit_json(&s.annotation_path(0), |v| v["instances"][0]["class"] = "grapevine".into());
    let e = open_err(d.path());
    assert!(e.contains("000000.json") && e.contains("/instances/0/class"), "{e}");
}

#[test]
fn poses_must_match_frames() {
    let d = tempfile::tempdir().expect("tmp");
    make_session(d.path(), 64, 36, 3);
    let p = d.path().join("poses.tum");
    let text = fs::read_to_string(&p).expect("read");
    let cut: Vec<&str> = text.lines().take(3).collect();
    fs::write(&p, cut.join("\n")).expect("write");
    let e = open_err(d.path());
    assert!(e.contains("poses.tum") && e.contains("2 poses but session.json lists 3 frames"), "{e}");
    fs::write(&p, "0 1 2\n").expect("write");
    assert!(open_err(d.path()).contains("poses.tum:1:"));
}

#[test]
fn malformed_json_gives_line_and_column() {
    let d = tempfile::tempdir().expect("tmp");
    make_session(d.path(), 64, 36, 1);
    fs::write(d.path().join("session.json"), "{\n \"format\": \"ksi-session\",\n oops\n}").expect("write");
    let e = open_err(d.path());
    assert!(e.contains("line 3"), "{e}");
}
