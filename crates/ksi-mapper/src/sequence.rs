//! Sequence localisation: a robot drives, so consecutive queries are tied by its odometry.
//!
//! Takes the single-frame results of a session in frame order (each with its per-place PnP
//! hypotheses, [`QueryResult::hypotheses`]) and the session's odometry (`odometry.tum`: drifts,
//! only the motion between frames is used); gives the results revised by the sequence:
//! - **One consistent chain.** A Viterbi pass picks at most one hypothesis per frame so that the
//!   total of the picked inliers is largest, where consecutive picks must agree with the
//!   odometry between their frames (translation within `gate_m + gate_per_m * distance`,
//!   rotation within `gate_deg`), skipped frames cost `gap_cost` each and a chain may break
//!   (start again anywhere) at `break_cost`. A place and its twin on a repeating row get the
//!   same inliers in one frame, but only the true one continues into the frames where the row
//!   is not repeated, so the chain resolves `ambiguous` queries.
//! - **Confirmed or rejected.** A picked hypothesis with no consistent neighbour on the chain
//!   (both links are breaks) is not confirmed and its frame is reported `failed`: a wrong
//!   single-frame pose is rejected instead of being reported.
//! - **Gaps bridged.** A frame without a picked hypothesis between two consistently linked
//!   picks at most `max_gap` frames apart gets the previous pick's pose moved by the odometry.
//!
//! The pass uses only the hypotheses and the odometry, so it can be re-run on a resumed log.
//! Written here: no crate does Viterbi over PnP hypotheses; the geometry is nalgebra's.

use ksi_core::{Pose, StampedPose};
use nalgebra::{Point3, Quaternion, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};

use crate::query::{LocalisedMap, QueryResult, QueryStatus, SemanticAnswer, pose7};
use crate::{Result, input};

/// Options of [`localise_sequence`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SequenceOptions {
    /// Translation gate between consecutive picks, metres, plus `gate_per_m` per metre driven.
    pub gate_m: f64,
    /// Growth of the translation gate per metre of odometry between the picks (its drift).
    pub gate_per_m: f64,
    /// Rotation gate between consecutive picks, degrees.
    pub gate_deg: f64,
    /// Most frames between two consistently linked picks.
    pub max_gap: usize,
    /// Cost of a skipped frame inside a chain, in inliers.
    pub gap_cost: f64,
    /// Cost of breaking the chain (or starting it), in inliers.
    pub break_cost: f64,
}

impl Default for SequenceOptions {
    fn default() -> Self {
        Self { gate_m: 1.0, gate_per_m: 0.1, gate_deg: 10.0, max_gap: 10, gap_cost: 1.0, break_cost: 30.0 }
    }
}

/// What the sequence did to a query, beside its single-frame answer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SequenceNote {
    /// The single-frame status.
    pub single_status: QueryStatus,
    /// The single-frame pose.
    pub single_pose: Option<[f64; 7]>,
    /// The single-frame reason.
    pub single_reason: Option<String>,
    /// The single-frame semantic answer.
    pub single_semantic: Option<SemanticAnswer>,
    /// The single-frame inliers.
    pub single_inliers: usize,
    /// `chain` (a picked hypothesis), `odometry` (bridged from the previous pick), `rejected`
    /// (a single-frame pose no neighbour confirms), or `none`.
    pub verdict: String,
}

fn pose_of(p: &[f64; 7]) -> Pose {
    let q = UnitQuaternion::from_quaternion(Quaternion::new(p[6], p[3], p[4], p[5]));
    Pose::from_parts(Translation3::new(p[0], p[1], p[2]), q)
}

struct Node {
    t: usize,
    pose: Pose,
    inliers: usize,
    hyp: usize,
    score: f64,
    /// Previous node on the best chain and whether the link is consistent.
    prev: Option<(usize, bool)>,
}

/// Revises single-frame `results` (sorted by frame) with the session's `odometry` (one pose per
/// session frame, indexed by [`QueryResult::frame`]).
pub fn localise_sequence(
    results: &[QueryResult],
    odometry: &[StampedPose],
    map: &LocalisedMap,
    opts: &SequenceOptions,
) -> Result<Vec<QueryResult>> {
    if let Some(r) = results.iter().find(|r| r.frame >= odometry.len()) {
        return Err(input(format!("--sequence: frame {} has no odometry ({} poses)", r.frame, odometry.len())));
    }
    if results.windows(2).any(|w| w[0].frame >= w[1].frame) {
        return Err(input("internal: sequence results must be sorted by frame"));
    }
    let odo = |a: usize, b: usize| odometry[results[a].frame].world_from_camera.inverse() * odometry[results[b].frame].world_from_camera;
    let consistent = |a: &Node, b: &Node| {
        let rel = odo(a.t, b.t);
        let pred = a.pose * rel;
        let dt = (pred.translation.vector - b.pose.translation.vector).norm();
        let dr = (pred.rotation.inverse() * b.pose.rotation).angle().to_degrees();
        dt <= opts.gate_m + opts.gate_per_m * rel.translation.vector.norm() && dr <= opts.gate_deg
    };
    // Nodes in frame order; `best_upto[t]` is the best chain score over nodes of results < t.
    let mut nodes: Vec<Node> = Vec::new();
    let mut first_of: Vec<usize> = Vec::with_capacity(results.len() + 1);
    let mut best_upto = vec![(f64::NEG_INFINITY, None::<usize>); results.len() + 1];
    for (t, r) in results.iter().enumerate() {
        first_of.push(nodes.len());
        let start = nodes.len();
        for (h, hyp) in r.hypotheses.iter().enumerate() {
            let mut n = Node { t, pose: pose_of(&hyp.pose), inliers: hyp.inliers, hyp: h, score: 0.0, prev: None };
            // A chain starts (or breaks) here.
            let (b, bi) = best_upto[t];
            let mut best = (-opts.break_cost, None);
            if bi.is_some() && b - opts.break_cost > best.0 {
                best = (b - opts.break_cost, bi.map(|i| (i, false)));
            }
            let lo = first_of[t.saturating_sub(opts.max_gap + 1)];
            for (m, node) in nodes[lo..start].iter().enumerate() {
                if t - node.t > opts.max_gap + 1 || !consistent(node, &n) {
                    continue;
                }
                let s = node.score - opts.gap_cost * (t - node.t - 1) as f64;
                if s > best.0 {
                    best = (s, Some((lo + m, true)));
                }
            }
            n.score = n.inliers as f64 + best.0;
            n.prev = best.1;
            nodes.push(n);
        }
        let here = (start..nodes.len()).map(|i| (nodes[i].score, Some(i))).fold(best_upto[t], |a, b| if b.0 > a.0 { b } else { a });
        best_upto[t + 1] = here;
    }
    // Backtrack the best chain.
    let mut pick: Vec<Option<usize>> = vec![None; results.len()];
    let mut link_in: Vec<bool> = vec![false; results.len()];
    let mut cur = best_upto[results.len()].1;
    while let Some(i) = cur {
        pick[nodes[i].t] = Some(i);
        link_in[nodes[i].t] = nodes[i].prev.is_some_and(|p| p.1);
        cur = nodes[i].prev.map(|p| p.0);
    }
    // Picks no neighbour confirms (both links are breaks) are rejected and their frames become
    // gaps; the remaining consecutive picks are linked where the odometry agrees.
    let mut rejected = vec![false; results.len()];
    let picked: Vec<usize> = (0..results.len()).filter(|&t| pick[t].is_some()).collect();
    for (k, &t) in picked.iter().enumerate() {
        let out_link = picked.get(k + 1).is_some_and(|&u| link_in[u]);
        if !link_in[t] && !out_link {
            rejected[t] = true;
        }
    }
    let kept: Vec<usize> = picked.iter().copied().filter(|&t| !rejected[t]).collect();
    link_in.iter_mut().for_each(|l| *l = false);
    for w in kept.windows(2) {
        let (a, b) = (&nodes[pick[w[0]].unwrap_or_default()], &nodes[pick[w[1]].unwrap_or_default()]);
        link_in[w[1]] = w[1] - w[0] <= opts.max_gap + 1 && consistent(a, b);
    }
    for &t in &picked {
        if rejected[t] {
            pick[t] = None;
        }
    }
    // The next pick after each frame, for confirmation and gaps.
    let mut next_pick: Vec<Option<usize>> = vec![None; results.len()];
    let mut nx = None;
    for t in (0..results.len()).rev() {
        next_pick[t] = nx;
        if pick[t].is_some() {
            nx = Some(t);
        }
    }
    let mut prev_pick = None;
    let mut out = Vec::with_capacity(results.len());
    for (t, r) in results.iter().enumerate() {
        let mut s = r.clone();
        let note = |verdict: &str| SequenceNote {
            single_status: r.status,
            single_pose: r.pose,
            single_reason: r.reason.clone(),
            single_semantic: r.semantic.clone(),
            single_inliers: r.inliers,
            verdict: verdict.to_string(),
        };
        let answer = |s: &mut QueryResult, pose: Pose, inliers: usize, reason: Option<String>| {
            s.status = QueryStatus::Localised;
            s.pose = Some(pose7(&pose));
            s.world_from_camera = Some(pose);
            s.inliers = inliers;
            s.reason = reason;
            let near = map.nearest_trunk(&Point3::from(pose.translation.vector));
            s.semantic = Some(SemanticAnswer { trunk_track: near.map(|n| n.0), distance_m: near.map(|n| n.1) });
        };
        if let Some(i) = pick[t] {
            let n = &nodes[i];
            answer(&mut s, n.pose, n.inliers, None);
            if n.hyp != 0 || r.status != QueryStatus::Localised {
                s.inlier_pairs.clear();
            }
            s.sequence = Some(note("chain"));
            prev_pick = Some(t);
        } else if let (Some(p), Some(u)) = (prev_pick, next_pick[t])
            && link_in[u]
        {
            let pi = pick[p].unwrap_or_default();
            let pose = nodes[pi].pose * odo(p, t);
            answer(&mut s, pose, 0, Some(format!("sequence: frame {}'s pose moved by the odometry", results[p].frame)));
            s.inlier_pairs.clear();
            s.sequence = Some(note("odometry"));
        } else {
            if s.status == QueryStatus::Localised {
                // A single-frame pose off the chain (or on it, unconfirmed) is one the sequence
                // contradicts.
                s.status = QueryStatus::Failed;
                s.reason = Some(format!(
                    "rejected by the sequence: no frame within {} frames agrees with this pose through the odometry",
                    opts.max_gap
                ));
                s.pose = None;
                s.world_from_camera = None;
                s.semantic = None;
                s.inlier_pairs.clear();
                s.sequence = Some(note("rejected"));
            } else {
                s.sequence = Some(note("none"));
            }
        }
        out.push(s);
    }
    Ok(out)
}
