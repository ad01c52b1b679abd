//! Image pairs from known poses (hloc's `pairs_from_poses`).
//!
//! Takes the images' world_from_camera poses; gives pairs `(i, j)`, `i < j`, where `j` is among
//! the `k` nearest camera centres of `i` (or `i` among `j`'s; kiddo k-d tree) and the optical
//! axes differ by less than `max_angle_deg`. Sorted and without duplicates.

use std::num::NonZeroUsize;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use ksi_core::Pose;

/// Pair selection options.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairOptions {
    /// Neighbours per image (default 5).
    pub k: usize,
    /// Largest angle between the two optical axes, degrees (default 30).
    pub max_angle_deg: f64,
    /// Largest distance between the camera centres, metres (default: unlimited).
    pub max_distance: f64,
}

impl Default for PairOptions {
    fn default() -> Self {
        Self { k: 5, max_angle_deg: 30.0, max_distance: f64::INFINITY }
    }
}

/// Angle between the optical axes (camera z) of two poses, degrees.
pub fn viewing_angle_deg(a: &Pose, b: &Pose) -> f64 {
    let za = a.rotation * nalgebra::Vector3::z();
    let zb = b.rotation * nalgebra::Vector3::z();
    za.dot(&zb).clamp(-1.0, 1.0).acos().to_degrees()
}

/// The pairs (see the module docs).
pub fn pairs_from_poses(poses: &[Pose], opts: &PairOptions) -> Vec<(usize, usize)> {
    if poses.len() < 2 || opts.k == 0 {
        return Vec::new();
    }
    let centres: Vec<[f64; 3]> = poses.iter().map(|p| p.translation.vector.into()).collect();
    let Ok(tree) = ImmutableKdTree::<f64, 3>::new_from_slice(&centres) else {
        return Vec::new();
    };
    // k + 1: the image itself is its own nearest neighbour.
    let n = NonZeroUsize::new((opts.k + 1).min(poses.len())).unwrap_or(NonZeroUsize::MIN);
    let mut pairs = Vec::new();
    for (i, c) in centres.iter().enumerate() {
        for nb in tree.query(c).nearest_n::<SquaredEuclidean<f64>>(n).execute() {
            let j = nb.item as usize;
            if j == i || nb.distance.sqrt() > opts.max_distance {
                continue;
            }
            if viewing_angle_deg(&poses[i], &poses[j]) < opts.max_angle_deg {
                pairs.push((i.min(j), i.max(j)));
            }
        }
    }
    pairs.sort_unstable();
    pairs.dedup();
    pairs
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    fn pose(x: f64, yaw_deg: f64) -> Pose {
        Pose::from_parts(Translation3::new(x, 0.0, 0.0), UnitQuaternion::from_euler_angles(0.0, yaw_deg.to_radians(), 0.0))
    }

    #[test]
    fn nearest_centres_with_similar_viewing_direction() {
        // Five cameras on a line; camera 2 looks the other way.
        let poses = [pose(0.0, 0.0), pose(1.0, 0.0), pose(2.0, 180.0), pose(3.0, 0.0), pose(10.0, 0.0)];
        let p = pairs_from_poses(&poses, &PairOptions { k: 2, ..PairOptions::default() });
        assert!(p.contains(&(0, 1)) && p.contains(&(1, 3)), "{p:?}");
        assert!(p.iter().all(|&(a, b)| a != 2 && b != 2), "the reversed camera pairs with nothing: {p:?}");
        assert!(p.contains(&(3, 4)), "4's nearest are 3 and 2; 3 qualifies: {p:?}");
        assert!(!p.contains(&(0, 4)), "{p:?}");
        assert!(p.windows(2).all(|w| w[0] < w[1]), "sorted, no duplicates");
        assert!((viewing_angle_deg(&poses[0], &poses[2]) - 180.0).abs() < 1e-9);
    }
}
