//! Two-view epipolar geometry: the fundamental matrix of two posed cameras and the Sampson
//! distance of a correspondence to it.
//!
//! Takes intrinsics and `world_from_camera` poses (or homogeneous points); gives `F` (pixels of
//! camera 1 to epipolar lines of camera 2) and the first-order geometric distance of a match to
//! those lines. The mapper verifies matches with it against the known poses; [`crate::relpose`]
//! scores essential-matrix hypotheses with the same formula in normalised coordinates.

use ksi_core::{Camera, Pose};
use nalgebra::{Matrix3, Point2, Vector3};

/// Fundamental matrix taking pixels of camera 1 to epipolar lines of camera 2 (`x2^T F x1 = 0`),
/// from both cameras' intrinsics and `world_from_camera` poses.
pub fn fundamental_from_poses(camera1: &Camera, world_from_camera1: &Pose, camera2: &Camera, world_from_camera2: &Pose) -> Matrix3<f64> {
    let cam2_from_cam1 = world_from_camera2.inverse() * world_from_camera1;
    let t = cam2_from_cam1.translation.vector;
    let tx = Matrix3::new(0.0, -t.z, t.y, t.z, 0.0, -t.x, -t.y, t.x, 0.0);
    let e = tx * cam2_from_cam1.rotation.to_rotation_matrix().matrix();
    let k1 = camera1.k_matrix().try_inverse().unwrap_or_else(Matrix3::identity);
    let k2 = camera2.k_matrix().try_inverse().unwrap_or_else(Matrix3::identity);
    k2.transpose() * e * k1
}

/// Squared Sampson distance of the homogeneous correspondence `x1 <-> x2` under `f` (an
/// essential or fundamental matrix; the units are those of the points). Infinite when the
/// epipolar lines degenerate.
#[inline]
pub fn sampson_sq(f: &Matrix3<f64>, x1: &Vector3<f64>, x2: &Vector3<f64>) -> f64 {
    let fx1 = f * x1;
    let ftx2 = f.tr_mul(x2);
    let c = x2.dot(&fx1);
    let d = fx1.x * fx1.x + fx1.y * fx1.y + ftx2.x * ftx2.x + ftx2.y * ftx2.y;
    if d <= 1e-300 { f64::INFINITY } else { c * c / d }
}

/// Sampson distance (pixels) of the pixel correspondence `a <-> b` to the fundamental matrix `f`.
pub fn sampson_px(f: &Matrix3<f64>, a: &Point2<f64>, b: &Point2<f64>) -> f64 {
    sampson_sq(f, &Vector3::new(a.x, a.y, 1.0), &Vector3::new(b.x, b.y, 1.0)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point3, Translation3, UnitQuaternion};

    #[test]
    fn sampson_distance_is_zero_for_true_correspondences_and_grows_off_the_line() {
        let cam = Camera::pinhole(640, 360, 350.0, 350.0, 320.0, 180.0);
        let p1 = Pose::identity();
        let p2 = Pose::from_parts(Translation3::new(0.3, 0.05, 0.4), UnitQuaternion::from_euler_angles(0.02, -0.1, 0.03));
        let f = fundamental_from_poses(&cam, &p1, &cam, &p2);
        for xyz in [[0.5, -0.2, 5.0], [-1.0, 0.3, 3.0], [0.1, 0.1, 9.0]] {
            let w = Point3::from(xyz);
            let a = cam.project(&(p1.inverse() * w)).expect("in front");
            let b = cam.project(&(p2.inverse() * w)).expect("in front");
            assert!(sampson_px(&f, &a, &b) < 1e-6, "true match");
            let off = Point2::new(b.x, b.y + 10.0);
            let d = sampson_px(&f, &a, &off);
            assert!(d > 2.0 && d < 10.01, "10 px off in y: {d}");
        }
        assert_eq!(sampson_sq(&Matrix3::zeros(), &Vector3::x(), &Vector3::y()), f64::INFINITY, "degenerate F");
    }
}
