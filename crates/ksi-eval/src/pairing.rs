//! Pair rules of the matching experiment: which frame is matched against which.
//!
//! Takes GT camera poses (`world_from_camera`, one per frame); gives frame pairs `(first,
//! second)`. Three rules:
//! - [`PairRule::Step`]: frame `i` with frame `i + step` of the same session (the default,
//!   consecutive frames);
//! - [`PairRule::Baselines`]: within a session, for each baseline `b`, each frame `i` with the
//!   frame `j > i` ahead of it (searched along the trajectory up to a path length of
//!   `2 (b + tolerance)`) whose camera centre is nearest to `b` metres away, kept when
//!   `| |c_j - c_i| - b | <= tolerance` and the optical axes differ by at most `max_angle_deg`;
//! - [`PairRule::CrossMonth`]: each frame of a month with the nearest frame (camera centre) of
//!   the reference month (March) among those whose optical axis is within `max_angle_deg`,
//!   kept when the centres are at most `max_distance_m` apart.
//!
//! Frames are chosen by pose, never by index: each month's path starts differently, so frame
//! `k` of two months can be metres apart.

use ksi_core::Pose;
use serde::Serialize;

/// Pairs within one month at fixed distances between the two cameras.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BaselineRule {
    /// Baselines, metres (one table and one point of the curve each).
    pub baselines_m: Vec<f64>,
    /// Largest difference between a pair's camera distance and its baseline, metres.
    pub tolerance_m: f64,
    /// Largest angle between the two optical axes, degrees.
    pub max_angle_deg: f64,
}

impl Default for BaselineRule {
    fn default() -> Self {
        // 0.25 m: half the default world's 0.5 m frame spacing, so every baseline finds a frame.
        Self { baselines_m: vec![0.5, 1.0, 2.5], tolerance_m: 0.25, max_angle_deg: 30.0 }
    }
}

/// Pairs of each month's frames with the nearest pose of the reference month.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CrossMonthRule {
    /// Largest distance between the two camera centres, metres.
    pub max_distance_m: f64,
    /// Largest angle between the two optical axes, degrees.
    pub max_angle_deg: f64,
}

impl Default for CrossMonthRule {
    fn default() -> Self {
        Self { max_distance_m: 0.5, max_angle_deg: 30.0 }
    }
}

/// Which frames are paired (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PairRule {
    /// Frame `i` with frame `i + step` (1 = consecutive frames).
    Step(usize),
    /// Within a month, by GT pose, at each baseline.
    Baselines(BaselineRule),
    /// Each month against the reference month (March), by GT pose.
    CrossMonth(CrossMonthRule),
}

impl Default for PairRule {
    fn default() -> Self {
        PairRule::Step(1)
    }
}

impl PairRule {
    /// One sentence saying how pairs were chosen (printed with the tables).
    pub fn describe(&self) -> String {
        match self {
            PairRule::Step(1) => "consecutive frames".into(),
            PairRule::Step(s) => format!("frames {s} apart"),
            PairRule::Baselines(r) => format!(
                "pairs by GT pose within each month: each frame with the frame ahead of it whose camera is nearest to the baseline \
                 away (searched along the path up to twice the baseline), kept within +-{} m of the baseline and {} deg between \
                 the optical axes",
                r.tolerance_m, r.max_angle_deg
            ),
            PairRule::CrossMonth(r) => format!(
                "each frame of a month paired by GT pose with the nearest March camera whose optical axis is within {} deg, \
                 kept within {} m; the month's frame is the first of the pair",
                r.max_angle_deg, r.max_distance_m
            ),
        }
    }
}

/// Angle between the optical axes (camera z) of two poses, degrees (the mapper's pair
/// definition, `ksi_mapper` pairs).
pub fn viewing_angle_deg(a: &Pose, b: &Pose) -> f64 {
    let za = a.rotation * nalgebra::Vector3::z();
    let zb = b.rotation * nalgebra::Vector3::z();
    za.dot(&zb).clamp(-1.0, 1.0).acos().to_degrees()
}

fn distance(a: &Pose, b: &Pose) -> f64 {
    (a.translation.vector - b.translation.vector).norm()
}

/// Pairs `(i, j)`, `j > i`, of one trajectory at `baseline_m` (see the module docs), sorted by `i`.
pub fn baseline_pairs(poses: &[Pose], baseline_m: f64, tolerance_m: f64, max_angle_deg: f64) -> Vec<(usize, usize)> {
    let reach = 2.0 * (baseline_m + tolerance_m);
    let mut out = Vec::new();
    for i in 0..poses.len() {
        let mut path = 0.0;
        let mut best: Option<(f64, usize)> = None;
        for j in i + 1..poses.len() {
            path += distance(&poses[j - 1], &poses[j]);
            if path > reach {
                break;
            }
            if viewing_angle_deg(&poses[i], &poses[j]) > max_angle_deg {
                continue;
            }
            let off = (distance(&poses[i], &poses[j]) - baseline_m).abs();
            if best.is_none_or(|b| off < b.0) {
                best = Some((off, j));
            }
        }
        if let Some((off, j)) = best
            && off <= tolerance_m
        {
            out.push((i, j));
        }
    }
    out
}

/// Pairs `(q, r)`: each query pose `q` with its nearest reference pose `r` (see the module
/// docs), sorted by `q`; queries without a reference pose within the limits are left out.
pub fn cross_pairs(query: &[Pose], reference: &[Pose], rule: &CrossMonthRule) -> Vec<(usize, usize)> {
    query
        .iter()
        .enumerate()
        .filter_map(|(q, pq)| {
            reference
                .iter()
                .enumerate()
                .filter(|(_, pr)| viewing_angle_deg(pq, pr) <= rule.max_angle_deg)
                .map(|(r, pr)| (distance(pq, pr), r))
                .min_by(|a, b| a.0.total_cmp(&b.0))
                .filter(|&(d, _)| d <= rule.max_distance_m)
                .map(|(_, r)| (q, r))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use nalgebra::{Translation3, UnitQuaternion};

    use super::*;

    /// Camera at (x, y) looking along yaw (deg) about the world z axis (camera z = optical axis).
    fn pose(x: f64, y: f64, yaw_deg: f64) -> Pose {
        // Optical axis horizontal (camera z -> world y at yaw 0), turned by yaw about world z.
        let look = UnitQuaternion::from_euler_angles(-std::f64::consts::FRAC_PI_2, 0.0, 0.0);
        Pose::from_parts(Translation3::new(x, y, 1.0), UnitQuaternion::from_euler_angles(0.0, 0.0, yaw_deg.to_radians()) * look)
    }

    #[test]
    fn baseline_pairs_pick_the_frame_nearest_to_the_distance_ahead() {
        // Frames every 0.3 m along y.
        let poses: Vec<Pose> = (0..10).map(|k| pose(0.0, 0.3 * k as f64, 0.0)).collect();
        // 1 m: 0.9 m (3 frames) is 0.1 off, 1.2 m is 0.2 off: j = i + 3, frames 7..9 have no partner.
        let p = baseline_pairs(&poses, 1.0, 0.15, 30.0);
        assert_eq!(p, (0..7).map(|i| (i, i + 3)).collect::<Vec<_>>());
        // A tolerance below the 0.1 m offset drops every pair.
        assert!(baseline_pairs(&poses, 1.0, 0.05, 30.0).is_empty());
        // 0.3 m: the next frame, exactly.
        assert_eq!(baseline_pairs(&poses, 0.3, 0.01, 30.0).len(), 9);
    }

    #[test]
    fn baseline_pairs_respect_the_angle_and_look_ahead_only() {
        // Frame 1 is 1 m ahead but turned by 90 deg; frame 2 is 1.1 m ahead and straight.
        let poses = vec![pose(0.0, 0.0, 0.0), pose(0.0, 1.0, 90.0), pose(0.0, 1.1, 0.0)];
        assert_eq!(baseline_pairs(&poses, 1.0, 0.2, 30.0), vec![(0, 2)]);
        assert_eq!(baseline_pairs(&poses, 1.0, 0.2, 100.0), vec![(0, 1)]);
        // A loop that comes back: the frame 1 m from frame 0 by straight line but 21 m along the
        // path is never reached (path search stops at twice the baseline).
        let mut lap: Vec<Pose> = (0..=20).map(|k| pose(0.0, k as f64, 0.0)).collect();
        lap.push(pose(0.0, -1.0, 0.0));
        let p = baseline_pairs(&lap, 1.0, 0.1, 30.0);
        assert!(p.iter().all(|&(i, j)| j == i + 1), "{p:?}");
        assert_eq!(p.len(), 20);
    }

    #[test]
    fn cross_pairs_use_the_nearest_reference_pose_within_limits() {
        let reference: Vec<Pose> = (0..10).map(|k| pose(0.0, 0.5 * k as f64, 0.0)).collect();
        // Offset by 0.2 m along the path: query k is nearest to reference k (0.2 < 0.3).
        let query: Vec<Pose> = (0..10).map(|k| pose(0.0, 0.5 * k as f64 + 0.2, 0.0)).collect();
        assert_eq!(cross_pairs(&query, &reference, &CrossMonthRule::default()), (0..10).map(|k| (k, k)).collect::<Vec<_>>());
        // Offset by 0.4: nearest is k + 1 (0.1 away), except the last one (0.4 from reference 9).
        let query: Vec<Pose> = (0..10).map(|k| pose(0.0, 0.5 * k as f64 + 0.4, 0.0)).collect();
        let p = cross_pairs(&query, &reference, &CrossMonthRule::default());
        assert_eq!(&p[..9], &(0..9).map(|k| (k, k + 1)).collect::<Vec<_>>()[..]);
        assert_eq!(p[9], (9, 9));
        // Too far sideways, or looking the other way: no pair.
        let far = vec![pose(0.6, 0.0, 0.0)];
        assert!(cross_pairs(&far, &reference, &CrossMonthRule::default()).is_empty());
        let back = vec![pose(0.0, 1.0, 180.0)];
        assert!(cross_pairs(&back, &reference, &CrossMonthRule::default()).is_empty());
        assert_eq!(cross_pairs(&back, &reference, &CrossMonthRule { max_angle_deg: 181.0, ..Default::default() }), vec![(0, 2)]);
    }
}
