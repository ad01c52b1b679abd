#![allow(dead_code)]

use ksi_core::pose::look_at;
use ksi_core::{Camera, Class};
use ksi_mapdb::*;
use nalgebra::Point3;

pub fn meta(dim: usize) -> MapMeta {
    MapMeta {
        feature_type: "sift".into(),
        descriptor_dim: dim,
        ksi_params: serde_json::json!({"classes": ["trunk", "building"], "alpha": 0.5}),
        encoder: "mask-ae-v1 sha256:0123abcd".into(),
        tool_version: "ksi-map 0.1.0".into(),
        source_session: "world/march".into(),
    }
}

pub fn camera() -> Camera {
    Camera::zed2_blt(640, 360)
}

/// Deterministic pseudo-random f32s including awkward bit patterns.
pub fn floats(n: usize, seed: u32) -> Vec<f32> {
    let mut s = seed.wrapping_mul(2654435761).wrapping_add(1);
    (0..n)
        .map(|i| {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            match i % 97 {
                0 => -0.0,
                1 => f32::MIN_POSITIVE / 3.0, // subnormal
                2 => f32::MAX,
                _ => (s as f32 / u32::MAX as f32) - 0.5,
            }
        })
        .collect()
}

pub fn keypoints(n: usize, seed: u32) -> Vec<Keypoint> {
    floats(n * 4, seed)
        .chunks(4)
        .map(|c| Keypoint { x: c[0] * 600.0 + 300.0, y: c[1] * 300.0 + 150.0, size: c[2].abs() * 10.0, angle: c[3] * 360.0, response: 0.0 })
        .collect()
}

pub fn image(name: &str, cam: CameraId, k: usize) -> ImageRecord {
    let centre = Point3::new(1.25, k as f64 * 0.5, 0.76);
    ImageRecord {
        name: name.into(),
        stamp: 1000.0 + k as f64 * 0.1,
        camera: cam,
        world_from_camera: look_at(centre, centre + nalgebra::Vector3::new(0.3, 1.0, -0.035), 0.01 * k as f64),
    }
}

pub fn point(xyz: [f64; 3], obs: &[(ImageId, u32)], class: Option<Class>, track: Option<u64>) -> Point3dRecord {
    Point3dRecord {
        xyz: Point3::new(xyz[0], xyz[1], xyz[2]),
        rgb: [10, 200, 30],
        error: 0.75,
        class,
        track_id: track,
        observations: obs.iter().map(|&(image, keypoint)| Observation { image, keypoint }).collect(),
    }
}

pub fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

pub fn kp_bits(v: &[Keypoint]) -> Vec<u32> {
    v.iter().flat_map(|k| [k.x, k.y, k.size, k.angle]).map(f32::to_bits).collect()
}

/// A small map: 3 images of `n` keypoints (dim 8 f32), the first two enriched, 3 points.
pub fn small_map(path: &std::path::Path, n: usize) -> (MapDb, Vec<ImageId>) {
    let mut db = MapDb::create(path, &meta(8)).expect("create");
    let cam = db.add_camera(&camera()).expect("camera");
    let mut ids = Vec::new();
    for k in 0..3 {
        let kps = keypoints(n, k as u32);
        let plain = Descriptors::float(8, floats(n * 8, 100 + k as u32)).expect("descriptors");
        let enr = Descriptors::float(8, floats(n * 8, 200 + k as u32)).expect("descriptors");
        let id = db.add_image(&image(&format!("images/{k:06}.png"), cam, k), &kps, &plain, (k < 2).then_some(&enr)).expect("add image");
        ids.push(id);
    }
    db.add_points(&[
        point([1.0, 5.0, 0.5], &[(ids[0], 0), (ids[1], 1)], Some(Class::Trunk), Some(17)),
        point([2.0, 6.0, 0.7], &[(ids[0], 2), (ids[1], 3), (ids[2], 0)], Some(Class::Trunk), Some(18)),
        point([3.0, 7.0, 2.0], &[(ids[2], 1)], None, None),
    ])
    .expect("points");
    (db, ids)
}
