//! SE(3) poses and TUM trajectory files.
//!
//! A pose is an [`Isometry3`] named after the way it maps: `world_from_camera` takes a point in
//! camera coordinates to world coordinates. TUM files (`timestamp tx ty tz qx qy qz qw`) store
//! `world_from_camera`, i.e. the camera's position and orientation in the world, as evo expects.

use std::fmt::Write as _;
use std::path::Path;

use nalgebra::{Isometry3, Point3, Quaternion, Rotation3, Translation3, UnitQuaternion, Vector3};

use crate::error::{CoreError, Result};

/// A rigid transform; the variable name says which way it maps (`a_from_b`).
pub type Pose = Isometry3<f64>;

/// One stamped pose of a trajectory.
#[derive(Debug, Clone, PartialEq)]
pub struct StampedPose {
    /// Seconds (UNIX time for recordings; any monotonic origin is allowed).
    pub timestamp: f64,
    /// Camera-to-world transform.
    pub world_from_camera: Pose,
}

/// Builds a camera pose from its centre and a look-at target in a z-up world, camera axes OpenCV
/// (x right, y down, z forward). `roll` rotates about the optical axis, radians.
pub fn look_at(centre: Point3<f64>, target: Point3<f64>, roll: f64) -> Pose {
    let z = (target - centre).normalize();
    let up = Vector3::z();
    let mut x = z.cross(&up);
    if x.norm() < 1e-9 {
        x = Vector3::x();
    }
    let x = x.normalize();
    let y = z.cross(&x);
    let r = Rotation3::from_basis_unchecked(&[x, y, z]);
    let roll_r = Rotation3::from_axis_angle(&Vector3::z_axis(), roll);
    Isometry3::from_parts(Translation3::from(centre.coords), UnitQuaternion::from_rotation_matrix(&(r * roll_r)))
}

/// The rotation taking ROS body axes (x forward, y left, z up) to OpenCV optical axes: the
/// `base_from_camera` rotation of a forward-facing camera (REP 103 "_optical" frame).
pub fn body_from_optical() -> UnitQuaternion<f64> {
    // Columns: optical x (right) = -body y, optical y (down) = -body z, optical z (forward) = body x.
    let m = nalgebra::Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m))
}

/// Formats one TUM line (9 decimals for time, 6 for translation, 9 for the quaternion).
pub fn tum_line(p: &StampedPose) -> String {
    let t = p.world_from_camera.translation.vector;
    let q = p.world_from_camera.rotation.quaternion();
    format!("{:.9} {:.6} {:.6} {:.6} {:.9} {:.9} {:.9} {:.9}", p.timestamp, t.x, t.y, t.z, q.i, q.j, q.k, q.w)
}

/// Serialises a trajectory as TUM text with a header comment.
pub fn to_tum(poses: &[StampedPose]) -> String {
    let mut s = String::from("# timestamp tx ty tz qx qy qz qw (world_from_camera, world z-up, camera OpenCV)\n");
    for p in poses {
        let _ = writeln!(s, "{}", tum_line(p));
    }
    s
}

/// Writes a TUM file atomically.
pub fn write_tum(path: &Path, poses: &[StampedPose]) -> Result<()> {
    crate::io::write_atomic(path, to_tum(poses).as_bytes())
}

/// Parses TUM text; `path` only names the source in errors. Blank lines and `#` comments are skipped.
pub fn parse_tum(text: &str, path: &Path) -> Result<Vec<StampedPose>> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let err = |message: String| CoreError::Line { path: path.to_path_buf(), line: i + 1, message };
        let fields: Vec<&str> = line.split_whitespace().collect();
        if fields.len() != 8 {
            return Err(err(format!("expected 8 fields (timestamp tx ty tz qx qy qz qw), found {}", fields.len())));
        }
        let mut v = [0f64; 8];
        for (k, f) in fields.iter().enumerate() {
            v[k] = f.parse::<f64>().map_err(|_| err(format!("field {} `{f}` is not a number", k + 1)))?;
            if !v[k].is_finite() {
                return Err(err(format!("field {} is not finite", k + 1)));
            }
        }
        let q = Quaternion::new(v[7], v[4], v[5], v[6]);
        let n = q.norm();
        if (n - 1.0).abs() > 1e-3 {
            return Err(err(format!("quaternion norm {n:.6} is not 1")));
        }
        let rot = UnitQuaternion::from_quaternion(q);
        out.push(StampedPose { timestamp: v[0], world_from_camera: Isometry3::from_parts(Translation3::new(v[1], v[2], v[3]), rot) });
    }
    Ok(out)
}

/// Reads a TUM file.
pub fn read_tum(path: &Path) -> Result<Vec<StampedPose>> {
    let bytes = crate::io::read(path)?;
    let text = String::from_utf8(bytes).map_err(|_| CoreError::invalid(path, "not UTF-8 text"))?;
    parse_tum(&text, path)
}

/// Interpolates a trajectory (sorted by time) at `t`: linear in translation, slerp in rotation.
/// Returns `None` when `t` is outside the trajectory by more than `tolerance` seconds or when the
/// bracketing poses are more than `max_gap` seconds apart.
pub fn interpolate(poses: &[StampedPose], t: f64, tolerance: f64, max_gap: f64) -> Option<Pose> {
    let first = poses.first()?;
    let last = poses.last()?;
    if t <= first.timestamp {
        return (first.timestamp - t <= tolerance).then_some(first.world_from_camera);
    }
    if t >= last.timestamp {
        return (t - last.timestamp <= tolerance).then_some(last.world_from_camera);
    }
    let i = poses.partition_point(|p| p.timestamp <= t);
    let (a, b) = (&poses[i - 1], &poses[i]);
    // A pose stamped at `t` itself needs no interpolation, however far its neighbours are.
    const SAME_STAMP: f64 = 1e-6;
    if (t - a.timestamp).abs() <= SAME_STAMP {
        return Some(a.world_from_camera);
    }
    if (b.timestamp - t).abs() <= SAME_STAMP {
        return Some(b.world_from_camera);
    }
    let dt = b.timestamp - a.timestamp;
    if dt > max_gap {
        return None;
    }
    let s = if dt > 0.0 { (t - a.timestamp) / dt } else { 0.0 };
    Some(a.world_from_camera.lerp_slerp(&b.world_from_camera, s))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tum_round_trip() {
        let p = StampedPose {
            timestamp: 1_700_000_000.123456,
            world_from_camera: look_at(Point3::new(1.0, 2.0, 0.76), Point3::new(1.0, 10.0, 0.76), 0.01),
        };
        let text = to_tum(std::slice::from_ref(&p));
        let back = parse_tum(&text, Path::new("t.tum")).expect("parse");
        assert_eq!(back.len(), 1);
        assert!((back[0].timestamp - p.timestamp).abs() < 1e-6);
        assert!((back[0].world_from_camera.translation.vector - p.world_from_camera.translation.vector).norm() < 1e-6);
        assert!(back[0].world_from_camera.rotation.angle_to(&p.world_from_camera.rotation) < 1e-8);
    }

    #[test]
    fn tum_errors_name_the_line() {
        let err = parse_tum("# c\n0 0 0 0 0 0 0 1\n1 2 3\n", Path::new("p.tum")).expect_err("bad");
        assert!(err.to_string().starts_with("p.tum:3:"), "{err}");
        let err = parse_tum("0 0 0 0 0 0 0 2\n", Path::new("p.tum")).expect_err("bad");
        assert!(err.to_string().contains("quaternion"), "{err}");
    }

    #[test]
    fn look_at_points_optical_axis_at_target() {
        let c = Point3::new(0.0, 0.0, 1.0);
        let pose = look_at(c, Point3::new(0.0, 5.0, 1.0), 0.0);
        // Optical axis (camera z) maps to world +y; camera y (down) maps to world -z.
        let z = pose.rotation * Vector3::z();
        let y = pose.rotation * Vector3::y();
        assert!((z - Vector3::y()).norm() < 1e-12);
        assert!((y + Vector3::z()).norm() < 1e-12);
        // Same rotation as body_from_optical for a body facing +y... check the x-forward case.
        let pose_x = look_at(c, Point3::new(5.0, 0.0, 1.0), 0.0);
        assert!(pose_x.rotation.angle_to(&body_from_optical()) < 1e-12);
    }

    #[test]
    fn interpolation_midpoint_and_bounds() {
        let a = StampedPose { timestamp: 0.0, world_from_camera: Pose::translation(0.0, 0.0, 0.0) };
        let b = StampedPose { timestamp: 1.0, world_from_camera: Pose::translation(2.0, 0.0, 0.0) };
        let m = interpolate(&[a.clone(), b.clone()], 0.5, 0.01, 2.0).expect("inside");
        assert!((m.translation.x - 1.0).abs() < 1e-12);
        assert!(interpolate(&[a.clone(), b.clone()], 1.5, 0.01, 2.0).is_none());
        assert!(interpolate(&[a.clone(), b.clone()], 0.5, 0.01, 0.5).is_none());
        // Exact stamps are used as they are, even across a long gap.
        let c = StampedPose { timestamp: 5.0, world_from_camera: Pose::translation(9.0, 0.0, 0.0) };
        let p = interpolate(&[a, b, c], 1.0, 0.01, 0.5).expect("exact stamp");
        assert!((p.translation.x - 2.0).abs() < 1e-12);
    }
}
