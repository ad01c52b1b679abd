//! Keypoint-to-instance assignment.
//!
//! Takes an [`InstanceRaster`] and keypoints; gives, per keypoint, the index of the instance it
//! lies on (`None` for background). As in the official KSI code a keypoint within `radius`
//! pixels (default 2) of a mask counts. The keypoint's pixel is `(round(x), round(y))`
//! (pixel-centre convention); if that pixel belongs to an instance, it wins; otherwise the
//! nearest instance pixel in the disc of radius `radius` around it (Euclidean distance between
//! pixel centres, `dx^2 + dy^2 <= radius^2`; ties go to the first in row-major order) decides.
//!
//! Cost is O(N (2r + 1)^2) lookups and nothing per image pixel, so it is independent of the
//! image size and the number of masks; it is written here because it is only this window scan.

use ksi_features::Keypoint;

use crate::InstanceRaster;

/// Assignment options.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AssignOptions {
    /// Tolerance in pixels: a keypoint this close to a mask counts as on it. Default 2.
    pub radius: u32,
}

impl Default for AssignOptions {
    fn default() -> Self {
        Self { radius: 2 }
    }
}

/// Instance index (raster value - 1) of each keypoint, `None` for background or non-finite
/// coordinates.
pub fn assign_keypoints(raster: &InstanceRaster, keypoints: &[Keypoint], opts: &AssignOptions) -> Vec<Option<u32>> {
    let r = opts.radius.min(64) as i64;
    // Window offsets sorted by distance (stable: row-major among equals), centre first.
    let mut offsets: Vec<(i64, i64, i64)> = Vec::with_capacity(((2 * r + 1) * (2 * r + 1)) as usize);
    for dy in -r..=r {
        for dx in -r..=r {
            let d2 = dx * dx + dy * dy;
            if d2 <= r * r {
                offsets.push((d2, dx, dy));
            }
        }
    }
    offsets.sort_by_key(|o| o.0);
    let (w, h) = (raster.width() as i64, raster.height() as i64);
    let data = raster.as_raw();
    keypoints
        .iter()
        .map(|k| {
            if !(k.x.is_finite() && k.y.is_finite()) {
                return None;
            }
            let (cx, cy) = (k.x.round() as i64, k.y.round() as i64);
            // Fast path: window fully inside the image.
            if cx - r >= 0 && cy - r >= 0 && cx + r < w && cy + r < h {
                for &(_, dx, dy) in &offsets {
                    let v = data[((cy + dy) * w + cx + dx) as usize];
                    if v != 0 {
                        return Some(v - 1);
                    }
                }
                None
            } else {
                offsets.iter().map(|&(_, dx, dy)| raster.get(cx + dx, cy + dy)).find(|&v| v != 0).map(|v| v - 1)
            }
        })
        .collect()
}
