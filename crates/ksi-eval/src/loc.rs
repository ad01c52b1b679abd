//! Localisation scored against GT, in the layout of the paper's table.
//!
//! Takes the localiser's results (`ksi_mapper::QueryResult`, which carry no GT), the query
//! session's GT poses and optionally the world description; gives one [`QueryScore`] per query
//! (lane of the GT position, translation and rotation error, the semantic answer checked
//! against the GT nearest trunk) and the table rows: per configuration and lane (the alley
//! between two vine rows the robot drives in; `all` = every query), the number of queries, how
//! many were localised, median translation and rotation error over the localised queries, and
//! recall at 0.5 / 1 / 5 m over ALL queries (a failed query counts as a miss).

use ksi_core::stats::median;
use ksi_core::{Pose, StampedPose};
use ksi_mapper::{QueryResult, QueryStatus};
use nalgebra::Point3;
use serde::Serialize;

use crate::world::WorldInfo;

/// Recall thresholds, metres.
pub const RECALL_M: [f64; 3] = [0.5, 1.0, 5.0];

/// A localised query's semantic answer checked against the world description.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SemanticCheck {
    /// Lane (`rows a-b`) of the estimated position, when the world is known.
    pub lane: Option<String>,
    /// Row of the answered trunk (world.json).
    pub trunk_row: Option<usize>,
    /// GT: the trunk nearest to the GT camera centre (world.json).
    pub gt_trunk_track: Option<u64>,
    /// Whether the answer names the GT trunk.
    pub correct: Option<bool>,
}

/// One query scored against GT.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct QueryScore {
    /// Frame index in the session (as in the result).
    pub frame: usize,
    /// Lane of the GT position (`all` without world.json or GT).
    pub gt_lane: String,
    /// Translation error vs GT, metres (localised queries with GT only).
    pub t_err_m: Option<f64>,
    /// Rotation error vs GT, degrees.
    pub r_err_deg: Option<f64>,
    /// The semantic answer checked (localised queries with an answer only).
    pub semantic: Option<SemanticCheck>,
}

/// Scores `results` against the GT poses `gt` of the query session (indexed by frame) and
/// the world description.
pub fn score_queries(results: &[QueryResult], gt: Option<&[StampedPose]>, world: Option<&WorldInfo>) -> Vec<QueryScore> {
    results
        .iter()
        .map(|r| {
            let g: Option<&Pose> = gt.and_then(|g| g.get(r.frame)).map(|p| &p.world_from_camera);
            let gt_lane = match (world, g) {
                (Some(w), Some(p)) => w.lane_of(p.translation.vector.x, p.translation.vector.y),
                _ => "all".into(),
            };
            let (t_err_m, r_err_deg) = match (r.world_from_camera, g) {
                (Some(p), Some(g)) => {
                    (Some((p.translation.vector - g.translation.vector).norm()), Some(p.rotation.angle_to(&g.rotation).to_degrees()))
                }
                _ => (None, None),
            };
            let semantic = match (&r.semantic, r.world_from_camera) {
                (Some(a), Some(p)) => {
                    let c = Point3::from(p.translation.vector);
                    let gt_trunk = match (world, g) {
                        (Some(w), Some(g)) => w.nearest_trunk(g.translation.vector.x, g.translation.vector.y).map(|o| o.0.track_id),
                        _ => None,
                    };
                    Some(SemanticCheck {
                        lane: world.map(|w| w.lane_of(c.x, c.y)),
                        trunk_row: a.trunk_track.and_then(|t| world.and_then(|w| w.row_of_track(t))),
                        gt_trunk_track: gt_trunk,
                        correct: match (a.trunk_track, gt_trunk) {
                            (Some(n), Some(g)) => Some(n == g),
                            _ => None,
                        },
                    })
                }
                _ => None,
            };
            QueryScore { frame: r.frame, gt_lane, t_err_m, r_err_deg, semantic }
        })
        .collect()
}

/// The per-query log with the GT scores: one JSON object per line, the result's fields plus
/// `gt_lane`, `t_err_m`, `r_err_deg` and the checked semantic fields.
pub fn scored_query_log(results: &[QueryResult], scores: &[QueryScore]) -> String {
    let mut s = String::new();
    for (r, sc) in results.iter().zip(scores) {
        let mut v = serde_json::to_value(r).unwrap_or(serde_json::Value::Null);
        if let Some(o) = v.as_object_mut() {
            o.insert("gt_lane".into(), sc.gt_lane.clone().into());
            o.insert("t_err_m".into(), serde_json::to_value(sc.t_err_m).unwrap_or_default());
            o.insert("r_err_deg".into(), serde_json::to_value(sc.r_err_deg).unwrap_or_default());
            if let (Some(sem), Some(check)) = (o.get_mut("semantic").and_then(|x| x.as_object_mut()), &sc.semantic)
                && let Ok(serde_json::Value::Object(extra)) = serde_json::to_value(check)
            {
                sem.extend(extra);
            }
        }
        s.push_str(&serde_json::to_string(&v).unwrap_or_default());
        s.push('\n');
    }
    s
}

/// One row of the localisation table.
#[derive(Debug, Clone, Serialize)]
pub struct LocRow {
    /// Configuration, e.g. `SIFT + KSI, BoW retrieval`.
    pub config: String,
    /// Lane (`rows a-b`, `headland`, ...) or `all`.
    pub group: String,
    /// Queries.
    pub queries: usize,
    /// Localised queries.
    pub localised: usize,
    /// Queries reported ambiguous (two places fit; no pose).
    pub ambiguous: usize,
    /// Localised queries more than 2 m from GT: confident wrong poses.
    pub wrong_2m: usize,
    /// Median translation error over localised queries with GT, metres.
    pub median_t_m: Option<f64>,
    /// Median rotation error over localised queries with GT, degrees.
    pub median_r_deg: Option<f64>,
    /// Share of all queries with translation error below 0.5, 1 and 5 m.
    pub recall: [f64; 3],
    /// Median query time, ms.
    pub median_ms: f64,
    /// Semantic answers naming the GT nearest trunk / answers checked.
    pub trunk_correct: Option<(usize, usize)>,
}

fn row(config: &str, group: &str, rs: &[(&QueryResult, &QueryScore)]) -> LocRow {
    let mut t: Vec<f64> = rs.iter().filter_map(|r| r.1.t_err_m).collect();
    let mut rot: Vec<f64> = rs.iter().filter_map(|r| r.1.r_err_deg).collect();
    let mut ms: Vec<f64> = rs.iter().map(|r| r.0.time_ms).collect();
    let n = rs.len().max(1) as f64;
    let recall = RECALL_M.map(|thr| rs.iter().filter(|r| r.1.t_err_m.is_some_and(|e| e < thr)).count() as f64 / n);
    let checked: Vec<bool> = rs.iter().filter_map(|r| r.1.semantic.as_ref().and_then(|s| s.correct)).collect();
    LocRow {
        config: config.to_string(),
        group: group.to_string(),
        queries: rs.len(),
        localised: rs.iter().filter(|r| r.0.status == QueryStatus::Localised).count(),
        ambiguous: rs.iter().filter(|r| r.0.status == QueryStatus::Ambiguous).count(),
        wrong_2m: rs.iter().filter(|r| r.0.status == QueryStatus::Localised && r.1.t_err_m.is_some_and(|e| e > 2.0)).count(),
        median_t_m: median(&mut t),
        median_r_deg: median(&mut rot),
        recall,
        median_ms: median(&mut ms).unwrap_or(0.0),
        trunk_correct: (!checked.is_empty()).then(|| (checked.iter().filter(|c| **c).count(), checked.len())),
    }
}

/// The rows of one configuration: one per lane (sorted), then `all`. `scores` are the
/// results' scores ([`score_queries`]), in the same order.
pub fn loc_rows(config: &str, results: &[QueryResult], scores: &[QueryScore]) -> Vec<LocRow> {
    let both: Vec<(&QueryResult, &QueryScore)> = results.iter().zip(scores).collect();
    let mut groups: Vec<String> = scores.iter().map(|s| s.gt_lane.clone()).collect();
    groups.sort();
    groups.dedup();
    let mut out: Vec<LocRow> = Vec::new();
    if !(groups.len() == 1 && groups[0] == "all") {
        for g in &groups {
            let rs: Vec<(&QueryResult, &QueryScore)> = both.iter().filter(|r| &r.1.gt_lane == g).copied().collect();
            out.push(row(config, g, &rs));
        }
    }
    out.push(row(config, "all", &both));
    out
}

/// The table as Markdown.
pub fn loc_markdown(rows: &[LocRow]) -> String {
    let mut s = String::from(
        "| config | lane | queries | localised | ambiguous | localised > 2 m off | median t (m) | median R (deg) | R@0.5m | R@1m | R@5m | nearest trunk right | median ms |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let f = |v: Option<f64>, p: usize| v.map_or("-".to_string(), |x| format!("{x:.p$}"));
    for r in rows {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {:.1} % | {:.1} % | {:.1} % | {} | {:.0} |\n",
            r.config,
            r.group,
            r.queries,
            r.localised,
            r.ambiguous,
            r.wrong_2m,
            f(r.median_t_m, 3),
            f(r.median_r_deg, 2),
            100.0 * r.recall[0],
            100.0 * r.recall[1],
            100.0 * r.recall[2],
            r.trunk_correct.map_or("-".to_string(), |(a, b)| format!("{a}/{b}")),
            r.median_ms
        ));
    }
    s
}

/// Recall (share of all queries within the threshold) at `steps + 1` thresholds in `0..=max_m`.
pub fn recall_curve(scores: &[QueryScore], max_m: f64, steps: usize) -> Vec<(f64, f64)> {
    let n = scores.len().max(1) as f64;
    (0..=steps)
        .map(|k| {
            let thr = max_m * k as f64 / steps.max(1) as f64;
            (thr, scores.iter().filter(|r| r.t_err_m.is_some_and(|e| e <= thr)).count() as f64 / n)
        })
        .collect()
}

/// The results of one finished `ksi-loc query` run, read from its per-query log: the
/// single-frame answers, and the sequence answers when the run used `--sequence` (`None`
/// otherwise). Every line must parse; the error names the file and line.
pub fn read_log(log: &std::path::Path) -> anyhow::Result<(Vec<QueryResult>, Option<Vec<QueryResult>>)> {
    use anyhow::Context as _;
    let text = std::fs::read_to_string(log).with_context(|| format!("reading {}", log.display()))?;
    let (mut single, mut seq, mut any_seq) = (Vec::new(), Vec::new(), false);
    for (k, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let bad = |e: String| anyhow::anyhow!("{} line {}: {e}", log.display(), k + 1);
        let written = QueryResult::from_log_line_as_written(line).map_err(bad)?;
        any_seq |= written.sequence.is_some();
        single.push(QueryResult::from_log_line(line).map_err(bad)?);
        seq.push(written);
    }
    Ok((single, any_seq.then_some(seq)))
}

/// The GT poses indexed by the queries' own frame numbers, for [`score_queries`]: each query is
/// matched to the GT session's frame at its time stamp (months share image names, not stamps; a
/// thinned ingest of a recording has other frame names and indices). `None` when a query has no
/// GT frame at its stamp (a log of another session).
pub fn gt_by_query_frame(session: &ksi_core::Session, gt: &[StampedPose], results: &[QueryResult]) -> Option<Vec<StampedPose>> {
    let stamps: Vec<f64> = session.meta.frames.iter().map(|f| f.timestamp).collect();
    let n = results.iter().map(|r| r.frame + 1).max().unwrap_or(0);
    let mut out = vec![gt.first()?.clone(); n];
    for r in results {
        out[r.frame] = gt.get(frame_at_stamp(&stamps, r.stamp)?)?.clone();
    }
    Some(out)
}

/// The index of the frame of `stamps` (seconds) within 1 us of `stamp`.
pub fn frame_at_stamp(stamps: &[f64], stamp: f64) -> Option<usize> {
    stamps.iter().position(|&t| (t - stamp).abs() <= 1e-6)
}

/// `ksi eval loc SESSION... --log LOG...`: the localisation table of finished runs, scored
/// against GT. Each log is scored against the session it belongs to (the one holding a frame at
/// every query's time stamp: months share frame names, not stamps; a thinned ingest of a
/// recording has other frame names), with that session's
/// poses.tum and world.json (lanes, nearest trunk): per log (its file stem names the
/// configuration) a row per lane, and the sequence rows of a `--sequence` run. So several
/// months and configurations are one table from one command. The Markdown table; with
/// `table`, also written there (and its rows as JSON beside it).
pub fn eval_loc_cmd(
    sessions: &[std::path::PathBuf],
    logs: &[std::path::PathBuf],
    table: Option<&std::path::Path>,
) -> anyhow::Result<String> {
    use anyhow::Context as _;
    if sessions.is_empty() || logs.is_empty() {
        anyhow::bail!("give the query sessions and the --log files of their `ksi-loc query` runs");
    }
    let mut opened = Vec::with_capacity(sessions.len());
    for dir in sessions {
        let s = ksi_core::Session::open(dir).with_context(|| format!("opening {}", dir.display()))?;
        let gt = s
            .read_poses()
            .with_context(|| format!("{}: poses.tum", dir.display()))?
            .ok_or_else(|| anyhow::anyhow!("{}: no poses.tum: scoring needs the session's GT poses", dir.display()))?;
        let world = WorldInfo::find(dir)?;
        opened.push((s, gt, world));
    }
    let mut rows = Vec::new();
    for log in logs {
        let (single, seq) = read_log(log)?;
        let Some((gt, world)) = opened.iter().find_map(|(s, gt, w)| gt_by_query_frame(s, gt, &single).map(|a| (a, w))) else {
            let names: Vec<String> = sessions.iter().map(|p| p.display().to_string()).collect();
            anyhow::bail!(
                "{}: its frames (names and time stamps) are not those of {} (a log of another session)",
                log.display(),
                names.join(", ")
            );
        };
        let label = log.file_stem().map_or_else(|| log.display().to_string(), |n| n.to_string_lossy().into_owned());
        rows.extend(loc_rows(&label, &single, &score_queries(&single, Some(&gt), world.as_ref())));
        if let Some(q) = seq {
            rows.extend(loc_rows(&format!("{label}, sequence"), &q, &score_queries(&q, Some(&gt), world.as_ref())));
        }
    }
    let md = loc_markdown(&rows);
    if let Some(t) = table {
        ksi_core::io::write_atomic(t, md.as_bytes()).with_context(|| format!("writing {}", t.display()))?;
        ksi_core::io::write_json_atomic(&t.with_extension("json"), &rows).with_context(|| format!("writing {}", t.display()))?;
    }
    Ok(md)
}

#[cfg(test)]
mod tests {
    use nalgebra::{Translation3, UnitQuaternion};

    use super::*;

    fn q(frame: usize, t: Option<f64>) -> QueryResult {
        QueryResult {
            frame,
            image: "x".into(),
            stamp: 0.0,
            status: if t.is_some() { QueryStatus::Localised } else { QueryStatus::Failed },
            reason: None,
            retrieved: vec![],
            keypoints: 0,
            matches: 0,
            inliers: 0,
            time_ms: 10.0,
            stages_ms: Default::default(),
            pose: None,
            confidence: None,
            hypotheses: vec![],
            sequence: None,
            semantic: None,
            inlier_pairs: vec![],
            world_from_camera: t.map(|v| Pose::from_parts(Translation3::new(v, 0.0, 0.0), UnitQuaternion::identity())),
        }
    }

    fn score(lane: &str, t: Option<f64>) -> QueryScore {
        QueryScore { frame: 0, gt_lane: lane.into(), t_err_m: t, r_err_deg: t.map(|v| v * 10.0), semantic: None }
    }

    #[test]
    fn failures_count_as_misses_and_medians_use_localised_queries() {
        let rs = vec![q(0, Some(0.2)), q(1, Some(0.8)), q(2, None), q(3, Some(3.0))];
        let sc = vec![score("rows 0-1", Some(0.2)), score("rows 0-1", Some(0.8)), score("rows 0-1", None), score("rows 1-2", Some(3.0))];
        let rows = loc_rows("c", &rs, &sc);
        assert_eq!(rows.len(), 3);
        let a = &rows[0];
        assert_eq!((a.group.as_str(), a.queries, a.localised), ("rows 0-1", 3, 2));
        assert!((a.median_t_m.unwrap() - 0.5).abs() < 1e-12);
        assert!((a.recall[0] - 1.0 / 3.0).abs() < 1e-12 && (a.recall[1] - 2.0 / 3.0).abs() < 1e-12);
        let all = &rows[2];
        assert_eq!(all.group, "all");
        assert!((all.recall[2] - 0.75).abs() < 1e-12);
        // The 3 m query is localised but more than 2 m off: a confident wrong pose, counted.
        assert_eq!((rows[1].wrong_2m, all.wrong_2m, all.ambiguous), (1, 1, 0));
        assert!(loc_markdown(&rows).contains("| c | rows 1-2 | 1 | 1 | 0 | 1 | 3.000 |"), "{}", loc_markdown(&rows));
        let curve = recall_curve(&sc, 5.0, 10);
        assert_eq!(curve.first().unwrap().1, 0.0);
        assert!((curve.last().unwrap().1 - 0.75).abs() < 1e-12);
    }

    #[test]
    fn errors_come_from_the_gt_poses_of_the_frame() {
        // Estimates at x = 0.2, 0.8 (frames 0, 1), a failure (frame 2); GT at the origin, except
        // frame 1 whose GT is at x = 1 turned by 90 deg.
        let rs = vec![q(0, Some(0.2)), q(1, Some(0.8)), q(2, None)];
        let at = |x: f64, yaw: f64| StampedPose {
            timestamp: 0.0,
            world_from_camera: Pose::from_parts(Translation3::new(x, 0.0, 0.0), UnitQuaternion::from_euler_angles(0.0, 0.0, yaw)),
        };
        let gt = vec![at(0.0, 0.0), at(1.0, std::f64::consts::FRAC_PI_2), at(0.0, 0.0)];
        let s = score_queries(&rs, Some(&gt), None);
        assert!((s[0].t_err_m.unwrap() - 0.2).abs() < 1e-12 && s[0].r_err_deg.unwrap().abs() < 1e-9);
        assert!((s[1].t_err_m.unwrap() - 0.2).abs() < 1e-12 && (s[1].r_err_deg.unwrap() - 90.0).abs() < 1e-9);
        assert_eq!((s[2].t_err_m, s[2].r_err_deg), (None, None));
        assert!(s.iter().all(|x| x.gt_lane == "all" && x.semantic.is_none()));
        // Without GT nothing is scored.
        assert!(score_queries(&rs, None, None).iter().all(|x| x.t_err_m.is_none()));
        let log = scored_query_log(&rs, &s);
        let first: serde_json::Value = serde_json::from_str(log.lines().next().unwrap()).unwrap();
        assert_eq!(first["gt_lane"], "all");
        assert!((first["t_err_m"].as_f64().unwrap() - 0.2).abs() < 1e-12);
    }
}
