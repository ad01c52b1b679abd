//! Near-duplicate frames: pairs that would leak between splits or inflate a dataset.
//!
//! In: session folders and [`NearDupOptions`]. Out: frame pairs with the reason.
//!
//! - A session **with poses** (`poses.tum`): two frames of that session are near duplicates when
//!   their camera centres are at most `max_distance_m` apart and their optical axes at most
//!   `max_angle_deg` (a robot standing still, or creeping). Poses of different sessions need
//!   not share a world frame, so they are not compared across sessions.
//! - Frames of sessions **without poses**: a 64-bit difference hash (dHash) of each image; two
//!   frames (of any of these sessions) are near duplicates when the hashes differ in at most
//!   `hash_threshold` bits.
//!
//! The dHash is hand-written (box-average the grayscale image down to 9x8, one bit per
//! horizontal neighbour comparison): it is a dozen lines, and the perceptual-hash crates either
//! pin an old `image` major version or pull in FFT/DCT machinery that a 64-bit hash does not need.

use std::fmt;
use std::path::Path;

use ksi_core::Session;

use crate::error::Result;

/// Options of [`near_duplicates`].
#[derive(Debug, Clone, PartialEq)]
pub struct NearDupOptions {
    /// Largest camera-centre distance of a pose duplicate (metres).
    pub max_distance_m: f64,
    /// Largest angle between the optical axes of a pose duplicate (degrees).
    pub max_angle_deg: f64,
    /// Largest Hamming distance of two 64-bit dHashes of a hash duplicate.
    pub hash_threshold: u32,
}

impl Default for NearDupOptions {
    fn default() -> Self {
        Self { max_distance_m: 0.2, max_angle_deg: 5.0, hash_threshold: 4 }
    }
}

/// A frame of a session.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct FrameRef {
    /// Session name.
    pub session: String,
    /// Frame index in the session.
    pub index: usize,
    /// Image stem.
    pub stem: String,
}

impl fmt::Display for FrameRef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.session, self.stem)
    }
}

/// Why two frames are near duplicates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DupReason {
    /// Close poses.
    Pose {
        /// Camera-centre distance (metres).
        distance_m: f64,
        /// Angle between the optical axes (degrees).
        angle_deg: f64,
    },
    /// Similar image hashes.
    Hash {
        /// Hamming distance of the 64-bit dHashes.
        bits: u32,
    },
}

impl fmt::Display for DupReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DupReason::Pose { distance_m, angle_deg } => write!(f, "pose: {distance_m:.3} m, {angle_deg:.1} deg"),
            DupReason::Hash { bits } => write!(f, "image hash: {bits} of 64 bits differ"),
        }
    }
}

/// 64-bit difference hash of an RGB image: grayscale (Rec. 601 luma), box-averaged to 9x8
/// cells, bit `8 * row + col` set when cell `col` is brighter than cell `col + 1`.
pub fn dhash(img: &image::RgbImage) -> u64 {
    let (w, h) = (img.width() as usize, img.height() as usize);
    if w == 0 || h == 0 {
        return 0;
    }
    let mut cells = [[0f64; 9]; 8];
    for (r, row) in cells.iter_mut().enumerate() {
        let (y0, y1) = (r * h / 8, ((r + 1) * h / 8).max(r * h / 8 + 1).min(h));
        for (c, cell) in row.iter_mut().enumerate() {
            let (x0, x1) = (c * w / 9, ((c + 1) * w / 9).max(c * w / 9 + 1).min(w));
            let mut sum = 0.0;
            for y in y0..y1 {
                for x in x0..x1 {
                    let p = img.get_pixel(x as u32, y as u32).0;
                    sum += 0.299 * p[0] as f64 + 0.587 * p[1] as f64 + 0.114 * p[2] as f64;
                }
            }
            *cell = sum / ((y1 - y0) * (x1 - x0)) as f64;
        }
    }
    let mut hash = 0u64;
    for (r, row) in cells.iter().enumerate() {
        for c in 0..8 {
            if row[c] > row[c + 1] {
                hash |= 1 << (8 * r + c);
            }
        }
    }
    hash
}

/// Near-duplicate frame pairs of `sessions` (see the module docs), pose pairs first, each pair
/// once with the earlier frame first.
pub fn near_duplicates(sessions: &[&Path], opts: &NearDupOptions) -> Result<Vec<(FrameRef, FrameRef, DupReason)>> {
    let mut out = Vec::new();
    let mut hashed: Vec<(FrameRef, u64)> = Vec::new();
    let cos_max = opts.max_angle_deg.clamp(0.0, 180.0).to_radians().cos();
    for dir in sessions {
        let s = Session::open(dir)?;
        let frame = |i: usize| FrameRef { session: s.meta.name.clone(), index: i, stem: s.meta.frames[i].stem() };
        match s.read_poses()?.filter(|p| p.len() == s.len()) {
            Some(poses) => {
                let cams: Vec<([f64; 3], [f64; 3])> = poses
                    .iter()
                    .map(|p| {
                        let t = p.world_from_camera.translation.vector;
                        let m = p.world_from_camera.rotation.to_rotation_matrix();
                        let m = m.matrix();
                        ([t.x, t.y, t.z], [m[(0, 2)], m[(1, 2)], m[(2, 2)]])
                    })
                    .collect();
                for i in 0..cams.len() {
                    for j in i + 1..cams.len() {
                        let (a, b) = (&cams[i], &cams[j]);
                        let d = ((a.0[0] - b.0[0]).powi(2) + (a.0[1] - b.0[1]).powi(2) + (a.0[2] - b.0[2]).powi(2)).sqrt();
                        if !(d <= opts.max_distance_m) {
                            continue;
                        }
                        let cos = (a.1[0] * b.1[0] + a.1[1] * b.1[1] + a.1[2] * b.1[2]).clamp(-1.0, 1.0);
                        if cos >= cos_max - 1e-12 {
                            out.push((frame(i), frame(j), DupReason::Pose { distance_m: d, angle_deg: cos.acos().to_degrees() }));
                        }
                    }
                }
            }
            None => {
                for i in 0..s.len() {
                    hashed.push((frame(i), dhash(&s.read_image(i)?)));
                }
            }
        }
    }
    for i in 0..hashed.len() {
        for j in i + 1..hashed.len() {
            let bits = (hashed[i].1 ^ hashed[j].1).count_ones();
            if bits <= opts.hash_threshold {
                out.push((hashed[i].0.clone(), hashed[j].0.clone(), DupReason::Hash { bits }));
            }
        }
    }
    Ok(out)
}
