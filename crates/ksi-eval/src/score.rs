//! Scoring the matches of one frame pair: instance accuracy (a), reprojection precision (b),
//! counts and match domains.
//!
//! Pure functions over keypoints, per-keypoint instance assignments, per-instance track ids and
//! (optionally) frame A's depth, both GT poses and the intrinsics, so they can be checked on
//! hand-built cases.

use ksi_core::image_io::DepthImage;
use ksi_core::{Camera, Pose};
use ksi_features::Keypoint;
use serde::Serialize;

/// Ground-truth geometry of a pair, for (b).
#[derive(Debug, Clone, Copy)]
pub struct PairGeometry<'a> {
    /// Intrinsics (shared by both frames).
    pub camera: &'a Camera,
    /// Z-depth of frame A.
    pub depth_a: &'a DepthImage,
    /// GT pose of frame A.
    pub world_from_camera_a: &'a Pose,
    /// GT pose of frame B.
    pub world_from_camera_b: &'a Pose,
}

/// One side (frame) of a pair.
#[derive(Debug, Clone, Copy)]
pub struct Side<'a> {
    /// Keypoints (the matcher's rows).
    pub keypoints: &'a [Keypoint],
    /// Selected instance of each keypoint (`None` = background), from the assignment.
    pub instance: &'a [Option<u32>],
    /// Track id of each selected instance.
    pub tracks: &'a [Option<u64>],
}

impl Side<'_> {
    fn track(&self, k: usize) -> (bool, Option<u64>) {
        match self.instance.get(k).copied().flatten() {
            Some(i) => (true, self.tracks.get(i as usize).copied().flatten()),
            None => (false, None),
        }
    }
}

/// Counts of one configuration over one or more pairs; all shares derive from them.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct MatchCounts {
    /// Frame pairs scored.
    pub pairs: u64,
    /// All matches.
    pub matches: u64,
    /// Semantic (A) <-> semantic (B).
    pub sem_sem: u64,
    /// Semantic (A) <-> background (B).
    pub sem_bg: u64,
    /// Background (A) <-> semantic (B).
    pub bg_sem: u64,
    /// Background <-> background.
    pub bg_bg: u64,
    /// Semantic-semantic matches where both instances have a track id (denominator of (a)).
    pub sem_sem_tracked: u64,
    /// ... of which both track ids are equal (numerator of (a) and of (a')).
    pub sem_sem_same_track: u64,
    /// Matches whose first keypoint (frame A) lies on an instance with a track id, whatever the
    /// second keypoint lies on (denominator of (a'): a match to background counts as wrong).
    pub first_tracked: u64,
    /// Matches checked for (b): frame A has depth at the keypoint and the pair has GT geometry.
    pub with_depth: u64,
    /// Matches excluded from (b): no geometry for the pair, or no depth at the keypoint.
    pub without_depth: u64,
    /// Matches with reprojection error below the threshold (numerator of (b)); a point that
    /// lands behind camera B counts as wrong.
    pub precise: u64,
    /// Semantic-semantic matches checked for (b).
    pub sem_sem_with_depth: u64,
    /// ... of which precise.
    pub sem_sem_precise: u64,
}

fn share(n: u64, d: u64) -> Option<f64> {
    (d > 0).then(|| n as f64 / d as f64)
}

impl MatchCounts {
    /// (a) share of semantic-semantic matches landing on the same instance (by track id).
    pub fn instance_accuracy(&self) -> Option<f64> {
        share(self.sem_sem_same_track, self.sem_sem_tracked)
    }
    /// (a') share of the matches whose first keypoint lies on a (tracked) instance that land on
    /// the same instance: (a) with matches to background counted as wrong.
    pub fn instance_accuracy_first(&self) -> Option<f64> {
        share(self.sem_sem_same_track, self.first_tracked)
    }
    /// (b) share of depth-checked matches with reprojection error below the threshold.
    pub fn precision(&self) -> Option<f64> {
        share(self.precise, self.with_depth)
    }
    /// (b) restricted to semantic-semantic matches.
    pub fn sem_sem_precision(&self) -> Option<f64> {
        share(self.sem_sem_precise, self.sem_sem_with_depth)
    }
    /// Domain shares `[sem-sem, sem-bg, bg-sem, bg-bg]` of all matches.
    pub fn domain_shares(&self) -> [Option<f64>; 4] {
        [self.sem_sem, self.sem_bg, self.bg_sem, self.bg_bg].map(|n| share(n, self.matches))
    }
    /// Adds another set of counts.
    pub fn add(&mut self, o: &MatchCounts) {
        self.pairs += o.pairs;
        self.matches += o.matches;
        self.sem_sem += o.sem_sem;
        self.sem_bg += o.sem_bg;
        self.bg_sem += o.bg_sem;
        self.bg_bg += o.bg_bg;
        self.sem_sem_tracked += o.sem_sem_tracked;
        self.sem_sem_same_track += o.sem_sem_same_track;
        self.first_tracked += o.first_tracked;
        self.with_depth += o.with_depth;
        self.without_depth += o.without_depth;
        self.precise += o.precise;
        self.sem_sem_with_depth += o.sem_sem_with_depth;
        self.sem_sem_precise += o.sem_sem_precise;
    }
}

/// Reprojection error (pixels) of a match: keypoint `ka` of frame A lifted with A's depth,
/// moved to camera B with the GT poses and projected, against keypoint `kb`. `None` when A has
/// no depth at the keypoint's pixel; infinity when the point lands behind camera B.
pub fn reprojection_error(g: &PairGeometry<'_>, ka: &Keypoint, kb: &Keypoint) -> Option<f64> {
    let z = g.depth_a.metres(ka.x.round() as i64, ka.y.round() as i64)?;
    let p_a = g.camera.unproject(ka.x as f64, ka.y as f64, z);
    let cam_b_from_cam_a = g.world_from_camera_b.inverse() * g.world_from_camera_a;
    let p_b = cam_b_from_cam_a * p_a;
    Some(match g.camera.project(&p_b) {
        Some(px) => ((px.x - kb.x as f64).powi(2) + (px.y - kb.y as f64).powi(2)).sqrt(),
        None => f64::INFINITY,
    })
}

/// Scores the matches `pairs` (`(row in A, row in B)`) of one frame pair.
pub fn score_matches(
    a: &Side<'_>,
    b: &Side<'_>,
    pairs: &[(u32, u32)],
    geometry: Option<&PairGeometry<'_>>,
    threshold_px: f64,
) -> MatchCounts {
    let mut c = MatchCounts { pairs: 1, ..Default::default() };
    for &(i, j) in pairs {
        let (i, j) = (i as usize, j as usize);
        c.matches += 1;
        let ((sa, ta), (sb, tb)) = (a.track(i), b.track(j));
        c.first_tracked += u64::from(ta.is_some());
        match (sa, sb) {
            (true, true) => {
                c.sem_sem += 1;
                if let (Some(x), Some(y)) = (ta, tb) {
                    c.sem_sem_tracked += 1;
                    c.sem_sem_same_track += u64::from(x == y);
                }
            }
            (true, false) => c.sem_bg += 1,
            (false, true) => c.bg_sem += 1,
            (false, false) => c.bg_bg += 1,
        }
        let err = geometry.and_then(|g| reprojection_error(g, &a.keypoints[i], &b.keypoints[j]));
        match err {
            None => c.without_depth += 1,
            Some(e) => {
                let ok = e < threshold_px;
                c.with_depth += 1;
                c.precise += u64::from(ok);
                if sa && sb {
                    c.sem_sem_with_depth += 1;
                    c.sem_sem_precise += u64::from(ok);
                }
            }
        }
    }
    c
}
