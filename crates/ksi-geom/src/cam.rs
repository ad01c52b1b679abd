//! Pixel <-> normalised image coordinates, hand-written on top of [`ksi_core::Camera`].
//!
//! All solvers work on normalised coordinates (`x = X/Z, y = Y/Z` of an undistorted camera).
//! Plumb-bob distortion is removed by the fixed-point iteration OpenCV's `undistortPoints` uses
//! (ksi-core only has the forward model).

use ksi_core::Camera;
use nalgebra::{Point2, Point3};

use crate::error::{GeomError, Result};

/// Checks that a camera's focal lengths and principal point are usable.
pub fn check_camera(camera: &Camera, name: &'static str) -> Result<()> {
    let ok = camera.fx.is_finite() && camera.fy.is_finite() && camera.fx > 0.0 && camera.fy > 0.0;
    if !ok || !camera.cx.is_finite() || !camera.cy.is_finite() {
        return Err(GeomError::Invalid {
            name,
            message: format!("fx {} fy {} cx {} cy {} (focal lengths must be finite and > 0)", camera.fx, camera.fy, camera.cx, camera.cy),
        });
    }
    if camera.distortion.coeffs.iter().any(|c| !c.is_finite()) {
        return Err(GeomError::Invalid { name, message: "non-finite distortion coefficient".into() });
    }
    Ok(())
}

/// Mean focal length in pixels: converts a pixel threshold to normalised units.
pub fn mean_focal(camera: &Camera) -> f64 {
    0.5 * (camera.fx + camera.fy)
}

/// Normalised, undistorted coordinates of a pixel.
pub fn normalise(camera: &Camera, px: &Point2<f64>) -> Point2<f64> {
    let xd = (px.x - camera.cx) / camera.fx;
    let yd = (px.y - camera.cy) / camera.fy;
    if camera.is_undistorted() {
        return Point2::new(xd, yd);
    }
    // Fixed-point inversion of the forward model: x <- x + (xd - distort(x)).
    let (mut x, mut y) = (xd, yd);
    for _ in 0..30 {
        let (dx, dy) = camera.distort_normalised(x, y);
        let (ex, ey) = (xd - dx, yd - dy);
        x += ex;
        y += ey;
        if ex.abs() < 1e-14 && ey.abs() < 1e-14 {
            break;
        }
    }
    Point2::new(x, y)
}

/// Normalises a slice of pixels, checking that each is finite (`what` names the input in errors).
pub fn normalise_all(camera: &Camera, pixels: &[Point2<f64>], what: &'static str) -> Result<Vec<Point2<f64>>> {
    pixels
        .iter()
        .enumerate()
        .map(
            |(i, p)| {
                if p.x.is_finite() && p.y.is_finite() { Ok(normalise(camera, p)) } else { Err(GeomError::NonFinite { what, index: i }) }
            },
        )
        .collect()
}

/// Checks that every 3D point is finite.
pub fn check_points(points: &[Point3<f64>], what: &'static str) -> Result<()> {
    match points.iter().position(|p| !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite())) {
        Some(i) => Err(GeomError::NonFinite { what, index: i }),
        None => Ok(()),
    }
}

/// Pixel distance between an observed pixel and the projection of a camera-frame point; `None`
/// behind the camera.
pub fn reprojection_px(camera: &Camera, p_cam: &Point3<f64>, observed: &Point2<f64>) -> Option<f64> {
    camera.project(p_cam).map(|q| (q - observed).norm())
}

#[cfg(test)]
mod tests {
    use super::*;
    use ksi_core::camera::{Distortion, DistortionModel};

    #[test]
    fn undistortion_inverts_plumb_bob() {
        let mut c = Camera::zed2_blt(640, 360);
        c.distortion = Distortion { model: DistortionModel::PlumbBob, coeffs: vec![-0.2, 0.05, 0.001, -0.002, 0.0] };
        let p = Point3::new(0.7, -0.3, 2.0);
        let px = c.project(&p).expect("front");
        let n = normalise(&c, &px);
        assert!((n.x - 0.35).abs() < 1e-9 && (n.y + 0.15).abs() < 1e-9, "{n}");
    }
}
