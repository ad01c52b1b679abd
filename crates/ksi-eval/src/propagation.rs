//! Label propagation scored against the session's own annotations (synthetic GT), matching
//! instances by track id, and the `ksi data propagate` table. The propagation itself is
//! `ksi_annotate_core::propagate`'s; nothing here changes what it does.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context as _, Result};
use ksi_annotate_core::{ChainStep, PropagateOptions, PropagateReport, propagate_session};
use ksi_core::{ImageAnnotations, Instance, Session};

/// One scored step of a propagation chain ([`score_chain`]).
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
/// Scores `pred` against `gt` by track id: (mean IoU, GT missing, recall, recall at IoU 0.5,
/// mean IoU of the large instances, (large GT instances, their recall at IoU 0.5)).
type Score = (Option<f64>, usize, Option<f64>, Option<f64>, Option<f64>, (usize, Option<f64>));

/// GT masks of at least this many pixels count as "large" in [`StepReport::mean_iou_large`].
pub const LARGE_AREA: u64 = 400;

fn score(pred: &ImageAnnotations, gt: &ImageAnnotations) -> Result<Score> {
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

/// Scores each step of a chain against the session's annotations of its target frame (where
/// there are some).
pub fn score_chain(session: &Session, chain: Vec<ChainStep>) -> Result<Vec<StepReport>> {
    chain
        .into_iter()
        .map(|c| {
            let gt = session.read_annotations(c.frame).with_context(|| format!("frame {}: annotations", c.frame))?;
            let (mean_iou, gt_missing, recall, recall_iou50, mean_iou_large, large) = match &gt {
                Some(g) => score(&c.annotations, g).with_context(|| format!("frame {}: scoring", c.frame))?,
                None => (None, 0, None, None, None, (0, None)),
            };
            Ok(StepReport {
                step: c.step,
                frame: c.frame,
                propagated: c.report.propagated,
                dropped: c.report.dropped(),
                has_gt: gt.is_some(),
                mean_iou,
                gt_instances: gt.as_ref().map_or(0, |g| g.instances.len()),
                gt_missing,
                recall,
                recall_iou50,
                mean_iou_large,
                large,
                report: c.report,
            })
        })
        .collect()
}

/// Propagates frame `from` of `session` over `steps` frames and scores each step.
pub fn propagate_scored(session: &Session, from: usize, steps: usize, opts: &PropagateOptions) -> Result<Vec<StepReport>> {
    let chain = propagate_session(session, from, steps, opts).with_context(|| format!("{}: propagation", session.root().display()))?;
    score_chain(session, chain)
}

/// `ksi data propagate SESSION --from F --steps N`: propagates with the default options and
/// returns the table (step, propagated, dropped, mean IoU vs GT, recall).
pub fn propagate_cmd(session: &Path, from: usize, steps: usize) -> Result<String> {
    let s = Session::open(session).with_context(|| format!("{}", session.display()))?;
    Ok(format_steps(&propagate_scored(&s, from, steps, &PropagateOptions::default())?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_step_on_a_synthetic_session_is_scored_against_its_gt() {
        let dir = tempfile::tempdir().expect("tmp");
        let cfg = ksi_sim::SimConfig {
            months: vec![ksi_sim::Month::March],
            max_frames: 4,
            frame_spacing: 0.5,
            loop_length: 20.0,
            ..ksi_sim::SimConfig::quick()
        };
        ksi_sim::write_world(&cfg, dir.path(), false).expect("sim");
        let session = Session::open(dir.path().join("march")).expect("open");
        let steps = propagate_scored(&session, 0, 1, &PropagateOptions::default()).expect("propagate");
        assert_eq!(steps.len(), 1);
        let s0 = &steps[0];
        assert!(s0.has_gt && s0.gt_instances > 0, "{s0:?}");
        for v in [s0.mean_iou, s0.recall, s0.recall_iou50].into_iter().flatten() {
            assert!((0.0..=1.0).contains(&v), "{s0:?}");
        }
        // Most GT instances are carried (the tiny far ones by their context), and the large ones
        // land on their object (without the context fallback recall was under 0.1).
        assert!(s0.recall.expect("recall") > 0.7, "recall {:?}", s0.recall);
        assert!(s0.large.0 > 0 && s0.large.1.expect("large recall") >= 0.5, "large {:?}, IoU {:?}", s0.large, s0.mean_iou_large);
        assert!(s0.mean_iou_large.expect("large IoU") > 0.5, "large IoU {:?}", s0.mean_iou_large);
        let table = format_steps(&steps);
        assert!(table.contains("mean IoU") && table.lines().count() == 2, "{table}");
    }

    #[test]
    fn scoring_counts_missing_and_misplaced_instances() {
        let (w, h) = (64, 48);
        let block = |id: u32, track: u64, x0: u32| {
            let mut m = ksi_core::Mask::new(w, h);
            for y in 10..40 {
                for x in x0..x0 + 20 {
                    m.set(i64::from(x), i64::from(y), true);
                }
            }
            Instance::from_mask(id, ksi_core::Class::Trunk, Some(track), ksi_core::annotation::Source::Manual, &m)
        };
        let mut gt = ImageAnnotations::new("a.png", w, h);
        gt.instances = vec![block(1, 1, 0), block(2, 2, 40)];
        let mut pred = ImageAnnotations::new("a.png", w, h);
        // Track 1 exact, track 2 shifted by 10 of 20 columns (IoU 1/3), a third without GT.
        pred.instances = vec![block(1, 1, 0), block(2, 2, 30), block(3, 9, 20)];
        let (mean, missing, recall, recall50, mean_large, (n_large, recall_large)) = score(&pred, &gt).expect("score");
        let third = 1.0 / 3.0;
        assert!((mean.expect("mean") - (1.0 + third + 0.0) / 3.0).abs() < 1e-9, "{mean:?}");
        assert_eq!((missing, recall, recall50), (0, Some(1.0), Some(0.5)));
        assert_eq!((n_large, recall_large), (2, Some(0.5)));
        assert!((mean_large.expect("large") - (1.0 + third) / 2.0).abs() < 1e-9);
    }
}
