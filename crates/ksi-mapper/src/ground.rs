//! The ground under the robot's path, from the camera poses and the camera's mounting: the base
//! frame's origin lies on the ground (ROS REP 105 `base_footprint`; the synthetic world writes
//! it so), so each frame gives one ground height, `world_from_camera * base_from_camera^-1`.
//! A point is below the ground when it lies more than a tolerance under the height of the
//! nearest such base position (a kiddo 2-D k-d tree). Sessions without `base_from_camera`
//! have no known ground, and the filter is off for them.

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use ksi_core::Pose;
use nalgebra::Point3;

use crate::{Result, input};

/// The session's camera mounting (`base_from_camera`, `[tx, ty, tz, qx, qy, qz, qw]`) as a
/// pose, if it has one.
pub fn base_from_camera(meta: &ksi_core::SessionMeta) -> Option<Pose> {
    let b = meta.base_from_camera?;
    Some(Pose::from_parts(
        nalgebra::Translation3::new(b[0], b[1], b[2]),
        nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(b[6], b[3], b[4], b[5])),
    ))
}

/// Ground heights under the base positions of a session.
pub struct Ground {
    tree: ImmutableKdTree<f64, 2>,
    heights: Vec<f64>,
}

impl Ground {
    /// From the `world_from_camera` poses of the frames and the camera's mounting; `None` when
    /// there are no poses.
    pub fn from_poses(world_from_camera: &[Pose], base_from_camera: &Pose) -> Result<Option<Self>> {
        if world_from_camera.is_empty() {
            return Ok(None);
        }
        let camera_from_base = base_from_camera.inverse();
        let bases: Vec<nalgebra::Vector3<f64>> = world_from_camera.iter().map(|w| (w * camera_from_base).translation.vector).collect();
        if bases.iter().any(|b| !b.iter().all(|v| v.is_finite())) {
            return Err(input("ground: a base position is not finite"));
        }
        let xy: Vec<[f64; 2]> = bases.iter().map(|b| [b.x, b.y]).collect();
        let tree = ImmutableKdTree::new_from_slice(&xy).map_err(|e| input(format!("ground: k-d tree of base positions: {e:?}")))?;
        Ok(Some(Self { tree, heights: bases.iter().map(|b| b.z).collect() }))
    }

    /// Ground height under (x, y): that of the nearest base position.
    pub fn height_at(&self, x: f64, y: f64) -> f64 {
        let nn = self.tree.query(&[x, y]).nearest_one::<SquaredEuclidean<f64>>().execute();
        self.heights[nn.item as usize]
    }

    /// Whether `p` lies more than `tolerance` metres under the ground.
    pub fn is_below(&self, p: &Point3<f64>, tolerance: f64) -> bool {
        p.z < self.height_at(p.x, p.y) - tolerance
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

    #[test]
    fn ground_follows_the_base_under_a_mounted_camera() {
        // Camera 0.9 m above the base, base on a slope rising 1 m over 10 m of y.
        let b_from_c = Isometry3::from_parts(Translation3::new(0.2, 0.0, 0.9), UnitQuaternion::identity());
        let poses: Vec<Pose> = (0..11)
            .map(|i| {
                let base = Isometry3::from_parts(Translation3::new(0.0, i as f64, 0.1 * i as f64), UnitQuaternion::identity());
                base * b_from_c
            })
            .collect();
        let g = Ground::from_poses(&poses, &b_from_c).expect("ground").expect("some");
        assert!((g.height_at(0.3, 5.1) - 0.5).abs() < 1e-9);
        assert!(g.is_below(&Point3::new(1.0, 8.0, 0.6), 0.1), "0.2 m under the 0.8 m ground");
        assert!(!g.is_below(&Point3::new(1.0, 8.0, 0.75), 0.1), "within the tolerance");
        assert!(!g.is_below(&Point3::new(1.0, 8.0, 2.0), 0.1));
        assert!(Ground::from_poses(&[], &b_from_c).expect("empty").is_none());
        let bad = vec![Isometry3::from_parts(Translation3::from(Vector3::new(f64::NAN, 0.0, 0.0)), UnitQuaternion::identity())];
        assert!(Ground::from_poses(&bad, &b_from_c).is_err());
    }
}
