//! The tf tree of a recording: `/tf_static` edges, then first-seen `/tf` edges, and lookups of
//! `a_from_b` through the nearest common ancestor.
//!
//! In: `tf2_msgs/TFMessage`s. Out: the camera mounting `base_from_camera` for the ingest.

use std::collections::HashMap;

use nalgebra::Isometry3;

use crate::ros;

#[derive(Default)]
pub(crate) struct TfTree {
    /// child -> (parent, parent_from_child)
    pub(crate) edges: HashMap<String, (String, Isometry3<f64>)>,
}

impl TfTree {
    pub(crate) fn add(&mut self, msg: &ros::TfMessage, replace: bool) {
        for t in &msg.transforms {
            let (parent, child) = (t.header.frame_id.trim_start_matches('/'), t.child_frame_id.trim_start_matches('/'));
            if let Some(iso) = t.transform.to_isometry()
                && (replace || !self.edges.contains_key(child))
            {
                self.edges.insert(child.to_string(), (parent.to_string(), iso));
            }
        }
    }

    /// Chain from `frame` up to its root: (frame name, root_from_frame) for every ancestor.
    fn ancestors(&self, frame: &str) -> Vec<(String, Isometry3<f64>)> {
        let mut out = vec![(frame.to_string(), Isometry3::identity())];
        let mut cur = frame.to_string();
        let mut acc = Isometry3::identity(); // cur_from_frame
        while let Some((parent, p_from_c)) = self.edges.get(&cur) {
            if out.iter().any(|(n, _)| n == parent) || out.len() > 64 {
                break; // cycle
            }
            acc = p_from_c * acc;
            out.push((parent.clone(), acc));
            cur = parent.clone();
        }
        out
    }

    /// `a_from_b` through the nearest common ancestor.
    pub(crate) fn lookup(&self, a: &str, b: &str) -> Option<Isometry3<f64>> {
        let (ua, ub) = (self.ancestors(a), self.ancestors(b));
        for (name, anc_from_b) in &ub {
            if let Some((_, anc_from_a)) = ua.iter().find(|(n, _)| n == name) {
                return Some(anc_from_a.inverse() * anc_from_b);
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros;

    #[test]
    fn tf_lookup_goes_through_the_common_ancestor() {
        let edge = |p: &str, c: &str, x: f64| ros::TransformStamped {
            header: ros::Header { frame_id: p.into(), ..Default::default() },
            child_frame_id: c.into(),
            transform: ros::Transform { translation: ros::Vector3 { x, y: 0.0, z: 0.0 }, rotation: ros::Quaternion::default() },
        };
        let mut t = TfTree::default();
        t.add(
            &ros::TfMessage {
                transforms: vec![edge("base_link", "cam_mount", 1.0), edge("cam_mount", "cam", 0.5), edge("base_link", "imu", 2.0)],
            },
            true,
        );
        assert!((t.lookup("base_link", "cam").unwrap().translation.x - 1.5).abs() < 1e-12);
        assert!((t.lookup("imu", "cam").unwrap().translation.x + 0.5).abs() < 1e-12);
        assert!(t.lookup("base_link", "elsewhere").is_none());
    }
}
