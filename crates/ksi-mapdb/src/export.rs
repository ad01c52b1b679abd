//! COLMAP text model and PLY export.
//!
//! COLMAP differs from the map in two conventions, converted here:
//! - it stores `cam_from_world` (world-to-camera: `p_cam = R(q) p_world + t`), the map stores
//!   `world_from_camera`;
//! - its pixel origin is the top-left *corner* (the centre of the top-left pixel is (0.5, 0.5)),
//!   the map's is the top-left pixel *centre*: principal points and keypoints get +0.5.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::Path;

use ksi_core::Camera;
use ksi_core::camera::DistortionModel;

use crate::db::MapDb;
use crate::error::{MapError, Result};
use crate::types::{ImageId, PointId};

/// How `export_ply` colours the points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PlyColour {
    /// The points' own colours.
    #[default]
    Rgb,
    /// The class colours (points on no instance grey).
    Class,
}

/// What an export wrote.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ExportStats {
    /// Cameras written.
    pub cameras: usize,
    /// Images written.
    pub images: usize,
    /// Points written.
    pub points: usize,
}

/// COLMAP model name and parameters for a camera, in COLMAP's pixel convention.
pub fn colmap_camera(camera: &Camera) -> (&'static str, Vec<f64>) {
    let (fx, fy, cx, cy) = (camera.fx, camera.fy, camera.cx + 0.5, camera.cy + 0.5);
    let c = |i: usize| camera.distortion.coeffs.get(i).copied().unwrap_or(0.0);
    if camera.is_undistorted() {
        return ("PINHOLE", vec![fx, fy, cx, cy]);
    }
    match camera.distortion.model {
        DistortionModel::None => ("PINHOLE", vec![fx, fy, cx, cy]),
        DistortionModel::PlumbBob if c(4) == 0.0 => ("OPENCV", vec![fx, fy, cx, cy, c(0), c(1), c(2), c(3)]),
        // FULL_OPENCV's radial part is (1 + k1 r2 + k2 r4 + k3 r6) / (1 + k4 r2 + k5 r4 + k6 r6).
        DistortionModel::PlumbBob => ("FULL_OPENCV", vec![fx, fy, cx, cy, c(0), c(1), c(2), c(3), c(4), 0.0, 0.0, 0.0]),
    }
}

fn join(v: &[f64]) -> String {
    v.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(" ")
}

impl MapDb {
    /// Writes `cameras.txt`, `images.txt` and `points3D.txt` of a COLMAP text model into `dir`
    /// (created if missing), each atomically.
    pub fn export_colmap(&self, dir: &Path) -> Result<ExportStats> {
        let cameras = self.cameras()?;
        let images = self.images()?;
        let points = self.points3d()?;

        let mut cam_txt = String::from("# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n");
        let _ = writeln!(cam_txt, "# Number of cameras: {}", cameras.len());
        for (id, cam) in &cameras {
            let (model, params) = colmap_camera(cam);
            let _ = writeln!(cam_txt, "{id} {model} {} {} {}", cam.width, cam.height, join(&params));
        }

        let mut point_of: HashMap<(ImageId, u32), PointId> = HashMap::new();
        for p in &points {
            for o in &p.record.observations {
                point_of.insert((o.image, o.keypoint), p.id);
            }
        }
        let n_obs: usize = points.iter().map(|p| p.record.observations.len()).sum();
        let mut img_txt = String::from(
            "# Image list with two lines of data per image:\n#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n#   POINTS2D[] as (X, Y, POINT3D_ID)\n",
        );
        let mean_obs = if images.is_empty() { 0.0 } else { n_obs as f64 / images.len() as f64 };
        let _ = writeln!(img_txt, "# Number of images: {}, mean observations per image: {mean_obs}", images.len());
        for img in &images {
            let name = &img.record.name;
            if name.is_empty() || name.chars().any(char::is_whitespace) {
                return Err(MapError::invalid(
                    self.path(),
                    format!("image `{name}`: COLMAP image names cannot be empty or contain whitespace"),
                ));
            }
            let cam_from_world = img.record.world_from_camera.inverse();
            let q = cam_from_world.rotation.quaternion();
            let t = cam_from_world.translation.vector;
            let _ = writeln!(img_txt, "{} {} {} {} {} {} {} {} {} {name}", img.id, q.w, q.i, q.j, q.k, t.x, t.y, t.z, img.record.camera);
            let kps = self.keypoints(img.id)?;
            let line: Vec<String> = kps
                .iter()
                .enumerate()
                .map(|(k, kp)| {
                    let pid = point_of.get(&(img.id, k as u32)).map(|p| p.0).unwrap_or(-1);
                    format!("{} {} {pid}", kp.x as f64 + 0.5, kp.y as f64 + 0.5)
                })
                .collect();
            img_txt.push_str(&line.join(" "));
            img_txt.push('\n');
        }

        let mut pts_txt = String::from(
            "# 3D point list with one line of data per point:\n#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n",
        );
        let mean_track = if points.is_empty() { 0.0 } else { n_obs as f64 / points.len() as f64 };
        let _ = writeln!(pts_txt, "# Number of points: {}, mean track length: {mean_track}", points.len());
        for p in &points {
            let r = &p.record;
            let _ = write!(pts_txt, "{} {} {} {} {} {} {} {}", p.id, r.xyz.x, r.xyz.y, r.xyz.z, r.rgb[0], r.rgb[1], r.rgb[2], r.error);
            for o in &r.observations {
                let _ = write!(pts_txt, " {} {}", o.image, o.keypoint);
            }
            pts_txt.push('\n');
        }

        ksi_core::io::write_atomic(&dir.join("cameras.txt"), cam_txt.as_bytes())?;
        ksi_core::io::write_atomic(&dir.join("images.txt"), img_txt.as_bytes())?;
        ksi_core::io::write_atomic(&dir.join("points3D.txt"), pts_txt.as_bytes())?;
        Ok(ExportStats { cameras: cameras.len(), images: images.len(), points: points.len() })
    }

    /// Writes the 3D points as an ASCII PLY (x y z as double, red green blue as uchar), atomically.
    pub fn export_ply(&self, path: &Path, colour: PlyColour) -> Result<usize> {
        let points = self.points3d()?;
        let mut s = String::from("ply\nformat ascii 1.0\n");
        let _ = writeln!(s, "comment KSI map {} ({} points)", self.path().display(), points.len());
        let _ = writeln!(s, "element vertex {}", points.len());
        s.push_str("property double x\nproperty double y\nproperty double z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n");
        for p in &points {
            let r = &p.record;
            let c = match colour {
                PlyColour::Rgb => r.rgb,
                PlyColour::Class => r.class.map(|c| c.colour()).unwrap_or([128, 128, 128]),
            };
            let _ = writeln!(s, "{} {} {} {} {} {}", r.xyz.x, r.xyz.y, r.xyz.z, c[0], c[1], c[2]);
        }
        ksi_core::io::write_atomic(path, s.as_bytes())?;
        Ok(points.len())
    }
}
