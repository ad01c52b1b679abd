//! Pinhole camera model with optional plumb-bob (Brown–Conrady) distortion.
//!
//! Pixel coordinates follow OpenCV: the centre of the top-left pixel is (0, 0), u grows right, v down.
//! Camera axes follow OpenCV too: x right, y down, z forward.

use nalgebra::{Point2, Point3, Vector3};
use serde::{Deserialize, Serialize};

/// Projection model of a camera.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraModel {
    /// Ideal pinhole; distortion is described separately.
    Pinhole,
}

/// Lens distortion model, named as in ROS `sensor_msgs/CameraInfo`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum DistortionModel {
    /// No distortion (coefficients empty or all zero).
    #[default]
    None,
    /// k1, k2, p1, p2, k3 as in OpenCV / ROS `plumb_bob`.
    PlumbBob,
}

/// Distortion model and its coefficients.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Distortion {
    /// Which model the coefficients belong to.
    pub model: DistortionModel,
    /// Coefficients in the model's order (plumb_bob: k1, k2, p1, p2, k3).
    #[serde(default)]
    pub coeffs: Vec<f64>,
}

/// Intrinsics of one camera, in pixels, for images of `width` x `height`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    /// Projection model.
    pub model: CameraModel,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// Lens distortion.
    #[serde(default)]
    pub distortion: Distortion,
}

impl Camera {
    /// An undistorted pinhole camera.
    pub fn pinhole(width: u32, height: u32, fx: f64, fy: f64, cx: f64, cy: f64) -> Self {
        Self { model: CameraModel::Pinhole, width, height, fx, fy, cx, cy, distortion: Distortion::default() }
    }

    /// The ZED2-like intrinsics of the Bacchus Long Term (BLT) recordings (1920x1080), scaled to
    /// `width` x `height`.
    pub fn zed2_blt(width: u32, height: u32) -> Self {
        Self::pinhole(1920, 1080, 1057.0, 1057.0, 952.2, 553.6).scaled(width, height)
    }

    /// The same camera for images resized to `width` x `height` (pixel-centre convention kept).
    pub fn scaled(&self, width: u32, height: u32) -> Self {
        let sx = width as f64 / self.width as f64;
        let sy = height as f64 / self.height as f64;
        Self {
            width,
            height,
            fx: self.fx * sx,
            fy: self.fy * sy,
            cx: (self.cx + 0.5) * sx - 0.5,
            cy: (self.cy + 0.5) * sy - 0.5,
            ..self.clone()
        }
    }

    /// 3x3 intrinsic matrix K.
    pub fn k_matrix(&self) -> nalgebra::Matrix3<f64> {
        nalgebra::Matrix3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }

    /// Whether the distortion coefficients are all zero.
    pub fn is_undistorted(&self) -> bool {
        self.distortion.model == DistortionModel::None || self.distortion.coeffs.iter().all(|c| *c == 0.0)
    }

    /// Projects a point in camera coordinates to pixels; `None` behind the camera (z <= 1e-9).
    pub fn project(&self, p_cam: &Point3<f64>) -> Option<Point2<f64>> {
        if p_cam.z <= 1e-9 {
            return None;
        }
        let (mut x, mut y) = (p_cam.x / p_cam.z, p_cam.y / p_cam.z);
        if !self.is_undistorted() {
            (x, y) = self.distort_normalised(x, y);
        }
        Some(Point2::new(self.fx * x + self.cx, self.fy * y + self.cy))
    }

    /// Applies the plumb-bob model to normalised image coordinates.
    pub fn distort_normalised(&self, x: f64, y: f64) -> (f64, f64) {
        let c = |i: usize| self.distortion.coeffs.get(i).copied().unwrap_or(0.0);
        let (k1, k2, p1, p2, k3) = (c(0), c(1), c(2), c(3), c(4));
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        let xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
        (xd, yd)
    }

    /// Ray direction (z = 1) through an undistorted pixel.
    pub fn ray(&self, u: f64, v: f64) -> Vector3<f64> {
        Vector3::new((u - self.cx) / self.fx, (v - self.cy) / self.fy, 1.0)
    }

    /// Back-projects pixel (u, v) with z-depth `z` (metres along the optical axis) into camera
    /// coordinates. Ignores distortion: use on undistorted images.
    pub fn unproject(&self, u: f64, v: f64, z: f64) -> Point3<f64> {
        Point3::from(self.ray(u, v) * z)
    }

    /// Whether a pixel position lies inside the image (pixel-centre convention).
    pub fn contains(&self, p: &Point2<f64>) -> bool {
        p.x >= -0.5 && p.y >= -0.5 && p.x < self.width as f64 - 0.5 && p.y < self.height as f64 - 0.5
    }

    /// Horizontal field of view in degrees.
    pub fn hfov_deg(&self) -> f64 {
        2.0 * (self.width as f64 / (2.0 * self.fx)).atan().to_degrees()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zed2_scaled_to_640x360() {
        let c = Camera::zed2_blt(640, 360);
        assert!((c.fx - 1057.0 / 3.0).abs() < 1e-9);
        assert!((c.cx - ((952.2 + 0.5) / 3.0 - 0.5)).abs() < 1e-9);
        assert_eq!((c.width, c.height), (640, 360));
    }

    #[test]
    fn project_unproject_round_trip() {
        let c = Camera::zed2_blt(640, 360);
        let p = Point3::new(0.3, -0.2, 4.0);
        let px = c.project(&p).expect("in front");
        let q = c.unproject(px.x, px.y, 4.0);
        assert!((p - q).norm() < 1e-9);
        assert!(c.project(&Point3::new(0.0, 0.0, -1.0)).is_none());
    }

    #[test]
    fn distortion_moves_off_axis_points_only() {
        let mut c = Camera::zed2_blt(640, 360);
        c.distortion = Distortion { model: DistortionModel::PlumbBob, coeffs: vec![-0.1, 0.01, 0.0, 0.0, 0.0] };
        let centre = c.project(&Point3::new(0.0, 0.0, 1.0)).expect("front");
        assert!((centre.x - c.cx).abs() < 1e-12);
        let off = c.project(&Point3::new(0.5, 0.0, 1.0)).expect("front");
        assert!(off.x < c.cx + c.fx * 0.5);
    }
}
