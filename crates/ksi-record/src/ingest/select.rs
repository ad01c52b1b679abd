//! Between the passes: the robot trajectory, the camera mounting and intrinsics, which images
//! become frames, and which depth message goes with each frame.
//!
//! In: [`Pass1`] and the chosen topics. Out: [`Trajectory`] (`world_from_base` over time),
//! `base_from_camera`, the [`Camera`], [`Selection`] (frames with stamp and `world_from_camera`)
//! and the depth matching.

use std::collections::HashMap;
use std::path::Path;

use ksi_core::camera::{Distortion, DistortionModel};
use ksi_core::{Camera, Pose, StampedPose};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use super::IngestOptions;
use super::scan::{Candidates, Chosen, GpsFix, Pass1};
use crate::error::{RecordError, Result};
use crate::geo::GeoOrigin;

/// The robot trajectory `world_from_base`, times relative to the first image stamp `t0_ns`.
pub(crate) struct Trajectory {
    /// Topic and type, for the summary.
    pub pose_topic: String,
    /// The topic alone.
    pub topic: String,
    /// The ENU origin when the poses come from NavSatFix fixes.
    pub gps_origin: Option<GeoOrigin>,
    pub base_frame: String,
    pub poses: Vec<StampedPose>,
    pub t0_ns: u64,
}

impl Trajectory {
    /// Seconds since `t0_ns`.
    pub fn rel(&self, ns: u64) -> f64 {
        (ns as i128 - self.t0_ns as i128) as f64 * 1e-9
    }
}

/// GPS fixes -> local ENU poses around the first fix, heading from the direction of travel.
fn gps_poses(fixes: &[GpsFix], rel: impl Fn(u64) -> f64) -> (Vec<StampedPose>, GeoOrigin) {
    let mut g = fixes.to_vec();
    g.sort_by_key(|x| x.stamp_ns);
    let origin = GeoOrigin { lat_deg: g[0].lat, lon_deg: g[0].lon, alt_m: g[0].alt };
    let enu: Vec<Vector3<f64>> = g.iter().map(|x| origin.geodetic_to_enu(x.lat, x.lon, x.alt)).collect();
    let mut traj = Vec::new();
    for (k, e) in enu.iter().enumerate() {
        // Heading from the neighbouring fixes (central difference; one-sided at the ends).
        let (a, b) = (enu[k.saturating_sub(1)], enu[(k + 1).min(enu.len() - 1)]);
        let d = b - a;
        let yaw = if d.xy().norm() > 1e-3 { d.y.atan2(d.x) } else { 0.0 };
        traj.push(StampedPose {
            timestamp: rel(g[k].stamp_ns),
            world_from_camera: Isometry3::from_parts(Translation3::from(*e), UnitQuaternion::from_euler_angles(0.0, 0.0, yaw)),
        });
    }
    (traj, origin)
}

/// The trajectory from odometry, or else from GPS fixes.
pub(crate) fn trajectory(
    path: &Path,
    p: &Pass1,
    chosen: &Chosen,
    c: &Candidates<'_>,
    opts: &IngestOptions,
    notes: &mut Vec<String>,
) -> Result<Trajectory> {
    let images = &p.images[&chosen.image_topic];
    let t0_ns = images.iter().map(|i| i.stamp_ns).min().unwrap_or(0);
    let mut t = Trajectory {
        pose_topic: String::new(),
        topic: String::new(),
        gps_origin: None,
        base_frame: opts.base_frame.clone(),
        poses: Vec::new(),
        t0_ns,
    };
    let pick = |c: &[&str], has: &dyn Fn(&str) -> bool| c.iter().find(|t| has(t)).map(|t| t.to_string());
    if let Some(ot) = pick(&c.odom, &|x| p.odom.contains_key(x)) {
        let o = &p.odom[&ot];
        if let Some(base) = o.iter().map(|x| x.2.clone()).find(|f| !f.is_empty()) {
            t.base_frame = base;
        }
        let poses = o.iter().map(|(s, pose, _)| StampedPose { timestamp: t.rel(*s), world_from_camera: *pose }).collect();
        t.poses = poses;
        t.pose_topic = format!("{ot} (nav_msgs/Odometry)");
        t.topic = ot;
    } else if let Some(gt) = pick(&c.gps, &|x| p.gps.contains_key(x)) {
        let (poses, origin) = gps_poses(&p.gps[&gt], |ns| t.rel(ns));
        t.poses = poses;
        t.gps_origin = Some(origin);
        notes.push(format!(
            "poses from NavSatFix: local ENU of the first fix ({:.8}, {:.8}, {:.3} m), heading from the direction of travel, no roll/pitch",
            origin.lat_deg, origin.lon_deg, origin.alt_m
        ));
        t.pose_topic = format!("{gt} (sensor_msgs/NavSatFix)");
        t.topic = gt;
    } else {
        return Err(RecordError::Ingest {
            path: path.into(),
            message: format!("no odometry on {} and no GPS fix on {}; {}", c.odom.join(", "), c.gps.join(", "), p.available()),
        });
    }
    t.poses.sort_by(|a, b| a.timestamp.total_cmp(&b.timestamp));
    Ok(t)
}

/// `base_from_camera` from tf (static, then first-seen dynamic edges), the option, or the bare
/// optical rotation at the base origin; with where it came from.
pub(crate) fn mounting(p: &mut Pass1, chosen: &Chosen, traj: &Trajectory, opts: &IngestOptions, notes: &mut Vec<String>) -> (Pose, String) {
    let cam_frame = p.image_frame.get(&chosen.image_topic).cloned().unwrap_or_default();
    for (child, edge) in std::mem::take(&mut p.tf_dynamic.edges) {
        p.tf.edges.entry(child).or_insert(edge);
    }
    let base_frame = &traj.base_frame;
    match (p.tf.lookup(base_frame, &cam_frame), opts.base_from_camera) {
        (Some(x), _) if !cam_frame.is_empty() => (x, format!("tf {base_frame} -> {cam_frame}")),
        (_, Some(x)) => {
            notes.push(format!("no tf chain {base_frame} -> `{cam_frame}`: used the base_from_camera option"));
            (x, "option base_from_camera".to_string())
        }
        _ => {
            notes.push(format!(
                "no tf chain {base_frame} -> `{cam_frame}`: assumed the camera at the base origin with the optical rotation (x right, y down, z forward)"
            ));
            (
                Pose::from_parts(Translation3::identity(), ksi_core::pose::body_from_optical()),
                "identity optical rotation (no tf)".to_string(),
            )
        }
    }
}

/// The camera of the first CameraInfo message (plumb-bob distortion kept, others noted).
pub(crate) fn camera_from_info(path: &Path, p: &Pass1, chosen: &Chosen, notes: &mut Vec<String>) -> Result<Camera> {
    let ci = &p.info[&chosen.info_topic];
    let [fx, _, cx, _, fy, cy, ..] = ci.k;
    if !(fx > 0.0 && fy > 0.0 && cx.is_finite() && cy.is_finite() && fx.is_finite() && fy.is_finite()) {
        return Err(RecordError::Field {
            what: format!("{}: topic {}: CameraInfo", path.display(), chosen.info_topic),
            field: "K".into(),
            message: format!("fx={fx} fy={fy} cx={cx} cy={cy} are not valid intrinsics"),
        });
    }
    let mut camera = Camera::pinhole(ci.width, ci.height, fx, fy, cx, cy);
    if ci.d.iter().any(|v| *v != 0.0) {
        if ci.distortion_model == "plumb_bob" || ci.distortion_model == "rational_polynomial" && ci.d[5..].iter().all(|v| *v == 0.0) {
            let mut d = ci.d.clone();
            d.resize(5, 0.0);
            camera.distortion = Distortion { model: DistortionModel::PlumbBob, coeffs: d };
        } else {
            notes.push(format!("distortion model `{}` is not supported: written as undistorted", ci.distortion_model));
        }
    }
    Ok(camera)
}

/// One frame to write.
pub(crate) struct FramePlan {
    pub stamp_ns: u64,
    pub world_from_camera: Pose,
    pub jpeg: bool,
}

/// The frames kept from the image topic.
pub(crate) struct Selection {
    /// Image message index within its topic -> frame number.
    pub by_index: HashMap<u64, usize>,
    pub frames: Vec<FramePlan>,
    pub dropped: usize,
    pub skipped: usize,
}

/// Keeps the images with a pose, then every `stride`-th and at least `min_distance` apart.
pub(crate) fn select_frames(
    path: &Path,
    p: &Pass1,
    chosen: &Chosen,
    traj: &Trajectory,
    base_from_camera: &Pose,
    opts: &IngestOptions,
) -> Result<Selection> {
    let images = &p.images[&chosen.image_topic];
    let mut order: Vec<usize> = (0..images.len()).collect();
    order.sort_by_key(|&i| images[i].stamp_ns);
    let mut s = Selection { by_index: HashMap::new(), frames: Vec::new(), dropped: 0, skipped: 0 };
    let mut posed = 0usize;
    let mut last_pos: Option<Vector3<f64>> = None;
    for &i in &order {
        let Some(wb) = ksi_core::pose::interpolate(&traj.poses, traj.rel(images[i].stamp_ns), opts.pose_tolerance_s, opts.max_pose_gap_s)
        else {
            s.dropped += 1;
            continue;
        };
        let wc = wb * base_from_camera;
        posed += 1;
        let pos = wc.translation.vector;
        let stride_ok = (posed - 1).is_multiple_of(opts.stride);
        let dist_ok = opts.min_distance <= 0.0 || last_pos.is_none_or(|l| (pos - l).norm() >= opts.min_distance);
        if !(stride_ok && dist_ok) {
            s.skipped += 1;
            continue;
        }
        last_pos = Some(pos);
        s.by_index.insert(images[i].index, s.frames.len());
        s.frames.push(FramePlan { stamp_ns: images[i].stamp_ns, world_from_camera: wc, jpeg: images[i].jpeg });
    }
    if s.frames.is_empty() {
        return Err(RecordError::Ingest {
            path: path.into(),
            message: format!(
                "no frame kept: {} images on {}, {} without a pose within {} s on {}, {} skipped by subsampling",
                images.len(),
                chosen.image_topic,
                s.dropped,
                opts.pose_tolerance_s,
                traj.pose_topic,
                s.skipped
            ),
        });
    }
    Ok(s)
}

/// Depth message index -> the frames it is nearest to (within `depth_tolerance_s`).
pub(crate) fn match_depth(p: &Pass1, chosen: &Chosen, sel: &Selection, opts: &IngestOptions) -> HashMap<usize, Vec<usize>> {
    let mut depth_for: HashMap<usize, Vec<usize>> = HashMap::new();
    let Some(dt) = &chosen.depth_topic else { return depth_for };
    let mut sorted: Vec<(u64, usize)> = p.depth[dt].iter().enumerate().map(|(k, s)| (*s, k)).collect();
    sorted.sort();
    for (f, fr) in sel.frames.iter().enumerate() {
        let stamp = fr.stamp_ns;
        let j = sorted.partition_point(|x| x.0 < stamp);
        let best = [j.checked_sub(1), Some(j)].into_iter().flatten().filter_map(|k| sorted.get(k)).min_by_key(|x| x.0.abs_diff(stamp));
        if let Some(&(s, k)) = best
            && s.abs_diff(stamp) as f64 * 1e-9 <= opts.depth_tolerance_s
        {
            depth_for.entry(k).or_default().push(f);
        }
    }
    depth_for
}
