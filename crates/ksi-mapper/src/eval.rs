//! Localisation scores in the layout of the paper's table: per configuration and lane (the
//! alley between two vine rows the robot drives in; `all` = every query), the number of
//! queries, how many were localised, median translation and rotation error over the localised
//! queries, and recall at 0.5 / 1 / 5 m over ALL queries (a failed query counts as a miss).

use serde::Serialize;

use crate::{QueryResult, QueryStatus};

/// Recall thresholds, metres.
pub const RECALL_M: [f64; 3] = [0.5, 1.0, 5.0];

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

/// Median of a list (NaN-free), `None` if empty.
pub fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    Some(if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) })
}

fn row(config: &str, group: &str, rs: &[&QueryResult]) -> LocRow {
    let mut t: Vec<f64> = rs.iter().filter_map(|r| r.t_err_m).collect();
    let mut rot: Vec<f64> = rs.iter().filter_map(|r| r.r_err_deg).collect();
    let mut ms: Vec<f64> = rs.iter().map(|r| r.time_ms).collect();
    let n = rs.len().max(1) as f64;
    let recall = RECALL_M.map(|thr| rs.iter().filter(|r| r.t_err_m.is_some_and(|e| e < thr)).count() as f64 / n);
    let checked: Vec<bool> = rs.iter().filter_map(|r| r.semantic.as_ref().and_then(|s| s.correct)).collect();
    LocRow {
        config: config.to_string(),
        group: group.to_string(),
        queries: rs.len(),
        localised: rs.iter().filter(|r| r.status == QueryStatus::Localised).count(),
        median_t_m: median(&mut t),
        median_r_deg: median(&mut rot),
        recall,
        median_ms: median(&mut ms).unwrap_or(0.0),
        trunk_correct: (!checked.is_empty()).then(|| (checked.iter().filter(|c| **c).count(), checked.len())),
    }
}

/// The rows of one configuration: one per lane (sorted), then `all`.
pub fn loc_rows(config: &str, results: &[QueryResult]) -> Vec<LocRow> {
    let mut groups: Vec<String> = results.iter().map(|r| r.gt_lane.clone()).collect();
    groups.sort();
    groups.dedup();
    let mut out: Vec<LocRow> = Vec::new();
    if !(groups.len() == 1 && groups[0] == "all") {
        for g in &groups {
            let rs: Vec<&QueryResult> = results.iter().filter(|r| &r.gt_lane == g).collect();
            out.push(row(config, g, &rs));
        }
    }
    out.push(row(config, "all", &results.iter().collect::<Vec<_>>()));
    out
}

/// The table as Markdown.
pub fn loc_markdown(rows: &[LocRow]) -> String {
    let mut s = String::from(
        "| config | lane | queries | localised | median t (m) | median R (deg) | R@0.5m | R@1m | R@5m | nearest trunk right | median ms |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let f = |v: Option<f64>, p: usize| v.map_or("-".to_string(), |x| format!("{x:.p$}"));
    for r in rows {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {:.1} % | {:.1} % | {:.1} % | {} | {:.0} |\n",
            r.config,
            r.group,
            r.queries,
            r.localised,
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
pub fn recall_curve(results: &[QueryResult], max_m: f64, steps: usize) -> Vec<(f64, f64)> {
    let n = results.len().max(1) as f64;
    (0..=steps)
        .map(|k| {
            let thr = max_m * k as f64 / steps.max(1) as f64;
            (thr, results.iter().filter(|r| r.t_err_m.is_some_and(|e| e <= thr)).count() as f64 / n)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn q(lane: &str, t: Option<f64>) -> QueryResult {
        QueryResult {
            frame: 0,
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
            gt_lane: lane.into(),
            t_err_m: t,
            r_err_deg: t.map(|v| v * 10.0),
            semantic: None,
            inlier_pairs: vec![],
            world_from_camera: None,
        }
    }

    #[test]
    fn failures_count_as_misses_and_medians_use_localised_queries() {
        let rs = vec![q("rows 0-1", Some(0.2)), q("rows 0-1", Some(0.8)), q("rows 0-1", None), q("rows 1-2", Some(3.0))];
        let rows = loc_rows("c", &rs);
        assert_eq!(rows.len(), 3);
        let a = &rows[0];
        assert_eq!((a.group.as_str(), a.queries, a.localised), ("rows 0-1", 3, 2));
        assert!((a.median_t_m.unwrap() - 0.5).abs() < 1e-12);
        assert!((a.recall[0] - 1.0 / 3.0).abs() < 1e-12 && (a.recall[1] - 2.0 / 3.0).abs() < 1e-12);
        let all = &rows[2];
        assert_eq!(all.group, "all");
        assert!((all.recall[2] - 0.75).abs() < 1e-12);
        assert!(loc_markdown(&rows).contains("| c | rows 1-2 | 1 | 1 | 3.000 |"));
        let curve = recall_curve(&rs, 5.0, 10);
        assert_eq!(curve.first().unwrap().1, 0.0);
        assert!((curve.last().unwrap().1 - 0.75).abs() < 1e-12);
    }
}
