//! Scoring of propagated frames against the session's own annotations (GT), matching instances
//! by track id, and the report table. Kept in its own module so that it can move to the
//! evaluation layer (ksi-eval) without touching the propagation stages.

use std::collections::HashMap;
use std::fmt::Write as _;

use ksi_core::{ImageAnnotations, Instance};

use super::PropagateReport;
use crate::error::Result;

/// One step of [`propagate_session`].
#[derive(Debug, Clone, PartialEq)]
pub struct StepReport {
    /// Step number, 1-based.
    pub step: usize,
    /// Target frame index.
    pub frame: usize,
    /// Instances propagated into the target frame.
    pub propagated: usize,
    /// Instances dropped in this step.
    pub dropped: usize,
    /// Whether the session has annotations (GT) for the target frame.
    pub has_gt: bool,
    /// Mean mask IoU of the propagated instances against the GT instance with the same track id
    /// (an instance without GT counterpart counts 0); `None` without GT or without instances.
    pub mean_iou: Option<f64>,
    /// GT instances in the target frame.
    pub gt_instances: usize,
    /// GT instances without a propagated counterpart (same track id).
    pub gt_missing: usize,
    /// Fraction of GT instances with a propagated counterpart; `None` without GT instances.
    pub recall: Option<f64>,
    /// Fraction of GT instances with a propagated counterpart of IoU >= 0.5.
    pub recall_iou50: Option<f64>,
    /// [`Self::mean_iou`] over the propagated instances whose GT mask has at least
    /// [`LARGE_AREA`] pixels (what a person labels; one-pixel offsets dominate the IoU of the
    /// many tiny far trunks); `None` when there is none.
    pub mean_iou_large: Option<f64>,
    /// Of the GT instances with at least [`LARGE_AREA`] pixels: how many, and the fraction with a
    /// propagated counterpart of IoU >= 0.5.
    pub large: (usize, Option<f64>),
    /// Details of the single propagation.
    pub report: PropagateReport,
}
/// Scores `pred` against `gt` by track id: (mean IoU, GT missing, recall, recall at IoU 0.5).
/// (mean IoU, GT missing, recall, recall at IoU 0.5).
pub(crate) type Score = (Option<f64>, usize, Option<f64>, Option<f64>, Option<f64>, (usize, Option<f64>));

/// GT masks of at least this many pixels count as "large" in [`StepReport::mean_iou_large`].
pub const LARGE_AREA: u64 = 400;

pub(crate) fn score(pred: &ImageAnnotations, gt: &ImageAnnotations) -> Result<Score> {
    let (w, h) = (gt.width, gt.height);
    let mut by_track: HashMap<u64, &Instance> = HashMap::new();
    for g in &gt.instances {
        if let Some(t) = g.track_id {
            by_track.insert(t, g);
        }
    }
    let mut ious = Vec::with_capacity(pred.instances.len());
    let mut large_ious = Vec::new();
    let mut best_for_gt: HashMap<u64, f64> = HashMap::new();
    for p in &pred.instances {
        let iou = match p.track_id.and_then(|t| by_track.get(&t).map(|g| (t, g))) {
            Some((t, g)) => {
                let gm = g.mask(w, h)?;
                let v = p.mask(w, h)?.iou(&gm)?;
                if gm.area() >= LARGE_AREA {
                    large_ious.push(v);
                }
                let e = best_for_gt.entry(t).or_insert(0.0);
                *e = e.max(v);
                v
            }
            None => 0.0,
        };
        ious.push(iou);
    }
    let mean = (!ious.is_empty()).then(|| ious.iter().sum::<f64>() / ious.len() as f64);
    let n_gt = gt.instances.len();
    let found = gt.instances.iter().filter(|g| g.track_id.is_some_and(|t| best_for_gt.contains_key(&t))).count();
    let found50 = gt.instances.iter().filter(|g| g.track_id.and_then(|t| best_for_gt.get(&t)).is_some_and(|&v| v >= 0.5)).count();
    let recall = (n_gt > 0).then(|| found as f64 / n_gt as f64);
    let recall50 = (n_gt > 0).then(|| found50 as f64 / n_gt as f64);
    let mean_large = (!large_ious.is_empty()).then(|| large_ious.iter().sum::<f64>() / large_ious.len() as f64);
    let mut n_large = 0;
    let mut found_large = 0;
    for g in &gt.instances {
        if g.mask(w, h)?.area() >= LARGE_AREA {
            n_large += 1;
            found_large += usize::from(g.track_id.and_then(|t| best_for_gt.get(&t)).is_some_and(|&v| v >= 0.5));
        }
    }
    let recall_large = (n_large > 0).then(|| found_large as f64 / n_large as f64);
    Ok((mean, n_gt - found, recall, recall50, mean_large, (n_large, recall_large)))
}

fn fmt_opt(v: Option<f64>) -> String {
    v.map_or_else(|| "-".to_string(), |x| format!("{x:.3}"))
}

/// Formats step reports as a text table.
pub fn format_steps(steps: &[StepReport]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:>4} {:>6} {:>10} {:>7} {:>8} {:>7} {:>9} {:>10} {:>14} {:>16}",
        "step", "frame", "propagated", "dropped", "mean IoU", "recall", "recall@.5", "GT missing", "IoU (>=400px)", "recall@.5 (>=400)"
    );
    for r in steps {
        let _ = writeln!(
            s,
            "{:>4} {:>6} {:>10} {:>7} {:>8} {:>7} {:>9} {:>10} {:>14} {:>16}",
            r.step,
            r.frame,
            r.propagated,
            r.dropped,
            fmt_opt(r.mean_iou),
            fmt_opt(r.recall),
            fmt_opt(r.recall_iou50),
            if r.has_gt { format!("{}/{}", r.gt_missing, r.gt_instances) } else { "-".into() },
            fmt_opt(r.mean_iou_large),
            r.large.1.map_or_else(|| "-".to_string(), |v| format!("{v:.3} of {}", r.large.0))
        );
    }
    s
}
