//! Times and scores ksi-geom's essential-matrix and PnP RANSAC on a correspondence file.
//!
//! ```text
//! cargo run --release -p ksi-geom --example bench_geometry -- correspondences.json [--repeat N]
//! ```
//!
//! The file (written by `tools/bench_geometry.py`, which also runs OpenCV and poselib on the same
//! data) is JSON:
//! ```text
//! { "camera": {"width", "height", "fx", "fy", "cx", "cy"},
//!   "relpose": [ {"R": 3x3, "t": [3] (cam2_from_cam1), "x1": [[u, v]...], "x2": [[u, v]...],
//!                 "threshold_px", "iterations"} ... ],
//!   "pnp":     [ {"R": 3x3, "t": [3] (cam_from_world), "world": [[x, y, z]...], "pixels": [[u, v]...],
//!                 "threshold_px", "iterations"} ... ] }
//! ```
//! Prints one JSON object: per problem kind, the median over instances of the time (ms, best of
//! `--repeat` runs), rotation error (deg) and translation error (direction in deg for relpose,
//! metres for PnP), plus failures.

use std::time::Instant;

use anyhow::{Context, Result, bail};
use ksi_core::Camera;
use ksi_geom::relpose::{direction_error_deg, rotation_error_deg};
use ksi_geom::{PnpOptions, RelPoseOptions, pnp_ransac, relative_pose};
use nalgebra::{Isometry3, Matrix3, Point2, Point3, Translation3, UnitQuaternion, Vector3};
use serde::Deserialize;

#[derive(Deserialize)]
struct Cam {
    width: u32,
    height: u32,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
}

#[derive(Deserialize)]
struct Rel {
    #[serde(rename = "R")]
    r: [[f64; 3]; 3],
    t: [f64; 3],
    x1: Vec<[f64; 2]>,
    x2: Vec<[f64; 2]>,
    threshold_px: f64,
    iterations: usize,
}

#[derive(Deserialize)]
struct Abs {
    #[serde(rename = "R")]
    r: [[f64; 3]; 3],
    t: [f64; 3],
    world: Vec<[f64; 3]>,
    pixels: Vec<[f64; 2]>,
    threshold_px: f64,
    iterations: usize,
}

#[derive(Deserialize)]
struct File {
    camera: Cam,
    #[serde(default)]
    relpose: Vec<Rel>,
    #[serde(default)]
    pnp: Vec<Abs>,
}

fn pose(r: &[[f64; 3]; 3], t: &[f64; 3]) -> Isometry3<f64> {
    let m = Matrix3::new(r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2]);
    Isometry3::from_parts(Translation3::new(t[0], t[1], t[2]), UnitQuaternion::from_matrix(&m))
}

fn median(mut v: Vec<f64>) -> f64 {
    ksi_core::stats::median(&mut v).unwrap_or(f64::NAN)
}

fn best_time<T>(repeat: usize, mut f: impl FnMut() -> T) -> (f64, T) {
    let mut best = f64::INFINITY;
    let mut last = None;
    for _ in 0..repeat.max(1) {
        let t = Instant::now();
        let r = f();
        best = best.min(t.elapsed().as_secs_f64() * 1e3);
        last = Some(r);
    }
    (best, last.expect("at least one run"))
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(path) = args.first() else { bail!("usage: bench_geometry <correspondences.json> [--repeat N]") };
    let repeat = match args.iter().position(|a| a == "--repeat") {
        Some(i) => args.get(i + 1).context("--repeat needs a number")?.parse().context("--repeat needs a number")?,
        None => 3,
    };
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {path}"))?;
    let file: File = serde_json::from_str(&text).with_context(|| format!("{path}: not a correspondence file"))?;
    let c = &file.camera;
    let cam = Camera::pinhole(c.width, c.height, c.fx, c.fy, c.cx, c.cy);
    let p2 = |v: &[[f64; 2]]| v.iter().map(|p| Point2::new(p[0], p[1])).collect::<Vec<_>>();

    let (mut times, mut rot, mut dir, mut fails, mut inl) = (Vec::new(), Vec::new(), Vec::new(), 0usize, Vec::new());
    for (k, inst) in file.relpose.iter().enumerate() {
        let (a, b) = (p2(&inst.x1), p2(&inst.x2));
        let opts = RelPoseOptions {
            max_epipolar_px: inst.threshold_px,
            max_iters: inst.iterations,
            min_iters: inst.iterations,
            seed: k as u64,
            ..Default::default()
        };
        let (ms, r) = best_time(repeat, || relative_pose(&cam, &cam, &a, &b, &opts));
        times.push(ms);
        let gt = pose(&inst.r, &inst.t);
        match r {
            Ok(r) => {
                rot.push(rotation_error_deg(&r.cam2_from_cam1.rotation, &gt.rotation));
                dir.push(direction_error_deg(&r.cam2_from_cam1.translation.vector, &gt.translation.vector));
                inl.push(r.num_inliers as f64);
            }
            Err(_) => fails += 1,
        }
    }
    let rel = serde_json::json!({
        "instances": file.relpose.len(), "time_ms": median(times), "rot_err_deg": median(rot), "t_err_deg": median(dir),
        "inliers": median(inl), "failures": fails,
    });

    let (mut times, mut rot, mut terr, mut fails) = (Vec::new(), Vec::new(), Vec::new(), 0usize);
    for (k, inst) in file.pnp.iter().enumerate() {
        let world: Vec<Point3<f64>> = inst.world.iter().map(|p| Point3::new(p[0], p[1], p[2])).collect();
        let px = p2(&inst.pixels);
        let opts = PnpOptions {
            max_reproj_px: inst.threshold_px,
            max_iters: inst.iterations,
            min_inliers: 12,
            seed: k as u64,
            ..Default::default()
        };
        let (ms, r) = best_time(repeat, || pnp_ransac(&cam, &world, &px, &opts));
        times.push(ms);
        let cam_from_world = pose(&inst.r, &inst.t);
        match r {
            Ok(r) => {
                let est = r.world_from_camera.inverse();
                rot.push(rotation_error_deg(&est.rotation, &cam_from_world.rotation));
                // Camera-centre distance, metres.
                let c_est: Vector3<f64> = r.world_from_camera.translation.vector;
                let c_gt: Vector3<f64> = cam_from_world.inverse().translation.vector;
                terr.push((c_est - c_gt).norm());
            }
            Err(_) => fails += 1,
        }
    }
    let abs = serde_json::json!({
        "instances": file.pnp.len(), "time_ms": median(times), "rot_err_deg": median(rot), "t_err_m": median(terr), "failures": fails,
    });
    println!("{}", serde_json::json!({ "tool": "ksi-geom", "relpose": rel, "pnp": abs }));
    Ok(())
}
