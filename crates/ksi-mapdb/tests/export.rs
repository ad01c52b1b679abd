//! COLMAP text model and PLY export.

mod common;

use common::*;
use ksi_core::Class;
use ksi_mapdb::*;
use nalgebra::{Point3, Quaternion, UnitQuaternion, Vector3};

/// A 2-image, 3-point map whose keypoints are the exact projections of the points.
fn two_image_map(path: &std::path::Path) -> (MapDb, [Point3<f64>; 3]) {
    let cam = camera();
    let mut db = MapDb::create(path, &meta(4)).expect("create");
    let c = db.add_camera(&cam).expect("cam");
    let pts = [Point3::new(1.0, 4.0, 0.5), Point3::new(1.8, 5.0, 0.9), Point3::new(1.2, 6.0, 1.6)];
    let mut ids = Vec::new();
    for k in 0..2 {
        let img = image(&format!("images/{k:06}.png"), c, k);
        // Keypoint 0 is an unmatched one; keypoints 1..=3 are the points' projections.
        let mut kps = vec![Keypoint { x: 10.0, y: 20.0, size: 3.0, angle: -1.0, response: 0.0 }];
        for p in &pts {
            let uv = cam.project(&(img.world_from_camera.inverse() * p)).expect("in front");
            kps.push(Keypoint { x: uv.x as f32, y: uv.y as f32, size: 4.0, angle: 90.0, response: 0.0 });
        }
        ids.push(db.add_image(&img, &kps, &Descriptors::float(4, floats(16, k as u32)).expect("descriptors"), None).expect("add"));
    }
    let obs = |j: u32| [(ids[0], j + 1), (ids[1], j + 1)];
    db.add_points(&[
        point(pts[0].into(), &obs(0), Some(Class::Trunk), Some(3)),
        point(pts[1].into(), &obs(1), Some(Class::Pole), Some(4)),
        point(pts[2].into(), &obs(2)[..1], None, None),
    ])
    .expect("points");
    (db, pts)
}

fn data_lines(text: &str) -> Vec<&str> {
    text.lines().filter(|l| !l.starts_with('#')).collect()
}

fn nums(line: &str) -> Vec<f64> {
    line.split_whitespace().map(|t| t.parse().expect("number")).collect()
}

#[test]
fn colmap_text_model_has_colmap_formats_and_cam_from_world_poses() {
    let dir = tempfile::tempdir().expect("tmp");
    let (db, pts) = two_image_map(&dir.path().join("m.db"));
    let out = dir.path().join("colmap");
    let stats = db.export_colmap(&out).expect("export");
    assert_eq!(stats, ExportStats { cameras: 1, images: 2, points: 3 });
    let leftovers: Vec<_> = std::fs::read_dir(&out).expect("dir").map(|e| e.expect("e").file_name().into_string().expect("utf8")).collect();
    let mut sorted = leftovers.clone();
    sorted.sort();
    assert_eq!(sorted, ["cameras.txt", "images.txt", "points3D.txt"], "no temp files left");

    // cameras.txt: CAMERA_ID MODEL WIDTH HEIGHT fx fy cx cy (COLMAP pixel convention: +0.5).
    let cams = std::fs::read_to_string(out.join("cameras.txt")).expect("cams");
    assert!(cams.contains("# Number of cameras: 1"), "{cams}");
    let cam_lines = data_lines(&cams);
    assert_eq!(cam_lines.len(), 1);
    let f: Vec<&str> = cam_lines[0].split(' ').collect();
    assert_eq!(&f[..4], ["1", "PINHOLE", "640", "360"]);
    let cam = camera();
    let p: Vec<f64> = f[4..].iter().map(|t| t.parse().expect("f")).collect();
    assert_eq!(p, vec![cam.fx, cam.fy, cam.cx + 0.5, cam.cy + 0.5]);

    // images.txt: two lines per image.
    let imgs = std::fs::read_to_string(out.join("images.txt")).expect("imgs");
    assert!(imgs.contains("# Number of images: 2, mean observations per image: 2.5"), "{imgs}");
    let lines = data_lines(&imgs);
    assert_eq!(lines.len(), 4, "{imgs}");
    for k in 0..2 {
        let head: Vec<&str> = lines[2 * k].split(' ').collect();
        assert_eq!(head.len(), 10, "IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME");
        assert_eq!(head[0], (k + 1).to_string());
        assert_eq!(head[8], "1");
        assert_eq!(head[9], format!("images/{k:06}.png"));
        let v: Vec<f64> = head[1..8].iter().map(|t| t.parse().expect("f")).collect();
        let q = UnitQuaternion::from_quaternion(Quaternion::new(v[0], v[1], v[2], v[3]));
        let t = Vector3::new(v[4], v[5], v[6]);
        let p2d = nums(lines[2 * k + 1]);
        assert_eq!(p2d.len(), 4 * 3, "X Y POINT3D_ID per keypoint");
        assert_eq!(&p2d[..3], &[10.5, 20.5, -1.0], "unmatched keypoint: +0.5 pixel shift, id -1");
        // Reproject every point with the exported cam_from_world and COLMAP intrinsics.
        for (j, pw) in pts.iter().enumerate() {
            let (x, y, pid) = (p2d[3 * (j + 1)], p2d[3 * (j + 1) + 1], p2d[3 * (j + 1) + 2]);
            let expected_pid = if k == 1 && j == 2 { -1.0 } else { (j + 1) as f64 };
            assert_eq!(pid, expected_pid, "image {k} keypoint {}", j + 1);
            let pc = q * pw.coords + t;
            assert!(pc.z > 0.0, "point in front of the camera under cam_from_world");
            let (u, w) = (p[0] * pc.x / pc.z + p[2], p[1] * pc.y / pc.z + p[3]);
            assert!((u - x).abs() < 1e-3 && (w - y).abs() < 1e-3, "image {k} point {j}: reprojects to ({u}, {w}), keypoint ({x}, {y})");
        }
        // And the camera centre -R^T t is the map's camera position.
        let centre = -(q.inverse() * t);
        let img = db.image(ImageId(k as i64 + 1)).expect("img").expect("some");
        assert!((centre - img.record.world_from_camera.translation.vector).norm() < 1e-9);
    }

    // points3D.txt: POINT3D_ID X Y Z R G B ERROR (IMAGE_ID POINT2D_IDX)*
    let p3 = std::fs::read_to_string(out.join("points3D.txt")).expect("p3");
    assert!(p3.contains("# Number of points: 3, mean track length: 1.6666"), "{p3}");
    let lines = data_lines(&p3);
    assert_eq!(lines.len(), 3);
    assert_eq!(lines[0], "1 1 4 0.5 10 200 30 0.75 1 1 2 1");
    assert_eq!(lines[1], "2 1.8 5 0.9 10 200 30 0.75 1 2 2 2");
    assert_eq!(lines[2], "3 1.2 6 1.6 10 200 30 0.75 1 3");
}

#[test]
fn distorted_cameras_map_to_opencv_models() {
    let mut c = camera();
    c.distortion =
        ksi_core::camera::Distortion { model: ksi_core::camera::DistortionModel::PlumbBob, coeffs: vec![0.1, -0.2, 0.01, 0.02, 0.0] };
    assert_eq!(colmap_camera(&c).0, "OPENCV");
    assert_eq!(colmap_camera(&c).1.len(), 8);
    c.distortion.coeffs[4] = 0.3;
    let (m, p) = colmap_camera(&c);
    assert_eq!((m, p.len(), p[8]), ("FULL_OPENCV", 12, 0.3));
}

#[test]
fn ply_has_header_and_coloured_vertices() {
    let dir = tempfile::tempdir().expect("tmp");
    let (db, _) = two_image_map(&dir.path().join("m.db"));
    let out = dir.path().join("cloud.ply");
    assert_eq!(db.export_ply(&out, PlyColour::Rgb).expect("ply"), 3);
    let text = std::fs::read_to_string(&out).expect("read");
    let (header, body) = text.split_once("end_header\n").expect("header");
    assert!(header.starts_with("ply\nformat ascii 1.0\n"), "{header}");
    assert!(header.contains("element vertex 3\n"));
    assert!(header.contains(
        "property double x\nproperty double y\nproperty double z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n"
    ));
    let rows: Vec<&str> = body.lines().collect();
    assert_eq!(rows, ["1 4 0.5 10 200 30", "1.8 5 0.9 10 200 30", "1.2 6 1.6 10 200 30"]);
    db.export_ply(&out, PlyColour::Class).expect("ply");
    let text = std::fs::read_to_string(&out).expect("read");
    assert!(text.ends_with("1 4 0.5 0 230 230\n1.8 5 0.9 230 25 25\n1.2 6 1.6 128 128 128\n"), "{text}");
}
