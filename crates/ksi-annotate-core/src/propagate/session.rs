//! Propagation over a session: scored chains ([`propagate_session`], optionally written to a
//! separate folder), the annotator's forward merge into the frames' files
//! ([`propagate_forward`]) and the `ksi data propagate` command. Takes a session and a start
//! frame; gives per-step reports (and files).

use std::path::Path;

use image::GrayImage;
use ksi_core::annotation::{ImageStatus, Review, Source};
use ksi_core::{ImageAnnotations, Session};
use ksi_features::Features;
use rayon::prelude::*;

use super::chain::Chain;
use super::estimate::gray_features;
use super::score::{StepReport, format_steps, score};
use super::{PropagateOptions, gray};
use crate::error::{EditError, Result};

fn run_session(session: &Session, from: usize, steps: usize, opts: &PropagateOptions) -> Result<Vec<(StepReport, ImageAnnotations)>> {
    let n = session.len();
    if from >= n {
        return Err(EditError::Invalid(format!("frame {from} is out of range (the session has {n} frames)")));
    }
    let Some(start) = session.read_annotations(from)? else {
        return Err(EditError::Invalid(format!("frame {from} has no annotations to propagate")));
    };
    let last = (from + steps).min(n - 1);
    let feats: Vec<Result<(Features, GrayImage)>> = (from..=last)
        .into_par_iter()
        .map(|i| {
            let g = gray(&session.read_image(i)?);
            Ok((gray_features(&g, opts)?, g))
        })
        .collect();
    let feats: Vec<(Features, GrayImage)> = feats.into_iter().collect::<Result<_>>()?;
    let mut chain = Chain::new(feats[0].1.clone(), &start);
    let mut cur = start;
    let mut out = Vec::with_capacity(last - from);
    for (k, frame) in (from + 1..=last).enumerate() {
        let (fa, fb) = (&feats[k], &feats[k + 1]);
        let (mut next, report) = chain.step(&fa.0, &fa.1, &cur, &fb.0, &fb.1, opts)?;
        next.image = session.meta.frames[frame].image.clone();
        let gt = session.read_annotations(frame)?;
        let (mean_iou, gt_missing, recall, recall_iou50, mean_iou_large, large) = match &gt {
            Some(g) => score(&next, g)?,
            None => (None, 0, None, None, None, (0, None)),
        };
        let step = StepReport {
            step: k + 1,
            frame,
            propagated: report.propagated,
            dropped: report.dropped(),
            has_gt: gt.is_some(),
            mean_iou,
            gt_instances: gt.as_ref().map_or(0, |g| g.instances.len()),
            gt_missing,
            recall,
            recall_iou50,
            mean_iou_large,
            large,
            report,
        };
        out.push((step, next.clone()));
        cur = next;
    }
    Ok(out)
}

/// Propagates the annotations of frame `from` over the next `steps` frames (fewer if the session
/// ends), each step from the previous propagated result, and scores each step against the
/// session's annotations of the target frame where present. Writes nothing.
pub fn propagate_session(session: &Session, from: usize, steps: usize, opts: &PropagateOptions) -> Result<Vec<StepReport>> {
    Ok(run_session(session, from, steps, opts)?.into_iter().map(|(s, _)| s).collect())
}

/// [`propagate_session`], also writing each propagated frame's annotations as
/// `<out_dir>/<frame stem>.json`. Refuses to write into the session's own `annotations/` folder.
pub fn propagate_session_write(
    session: &Session,
    from: usize,
    steps: usize,
    out_dir: &Path,
    opts: &PropagateOptions,
) -> Result<Vec<StepReport>> {
    let gt_dir = session.root().join("annotations");
    std::fs::create_dir_all(out_dir).map_err(|e| EditError::Invalid(format!("{}: {e}", out_dir.display())))?;
    if let (Ok(a), Ok(b)) = (std::fs::canonicalize(out_dir), std::fs::canonicalize(&gt_dir))
        && a == b
    {
        return Err(EditError::Invalid(format!("{} is the session's annotation folder; choose a separate folder", out_dir.display())));
    }
    let steps = run_session(session, from, steps, opts)?;
    let mut reports = Vec::with_capacity(steps.len());
    for (s, ann) in steps {
        let path = out_dir.join(format!("{}.json", session.meta.frames[s.frame].stem()));
        ann.check(&path)?;
        ann.write(&path)?;
        reports.push(s);
    }
    Ok(reports)
}

/// One target frame of [`propagate_forward`].
#[derive(Debug, Clone, PartialEq)]
pub struct ForwardStep {
    /// Target frame index.
    pub frame: usize,
    /// Propagated instances added to the frame.
    pub added: usize,
    /// Propagated instances not added because the frame already has their track id.
    pub kept_existing: usize,
    /// Instances lost by the propagation in this step.
    pub dropped: usize,
    /// The frame was rejected and left alone.
    pub skipped_rejected: bool,
}

/// The annotator's propagation: carries `start` (the annotations of frame `from`, e.g. the open
/// document with unsaved edits) over the next `steps` frames, chaining each step from the previous
/// propagated result, and merges the results into the frames' annotation files: existing
/// instances stay untouched, a propagated instance is added (new id, `source: propagated`,
/// review pending) unless the frame already has the same object (its track id, or a mask IoU >=
/// [`crate::merge::SAME_OBJECT_IOU`]). Rejected frames are skipped (the
/// chain goes on through them). Files are written atomically; `progress(done, total)` is called
/// after each step.
pub fn propagate_forward(
    session: &Session,
    from: usize,
    start: &ImageAnnotations,
    steps: usize,
    opts: &PropagateOptions,
    mut progress: impl FnMut(usize, usize),
) -> Result<Vec<ForwardStep>> {
    let n = session.len();
    if from >= n {
        return Err(EditError::Invalid(format!("frame {from} is out of range (the session has {n} frames)")));
    }
    let last = (from + steps).min(n - 1);
    let total = last - from;
    let mut prev_gray = gray(&session.read_image(from)?);
    let mut prev_feat = gray_features(&prev_gray, opts)?;
    let mut chain = Chain::new(prev_gray.clone(), start);
    let mut cur = start.clone();
    let mut out = Vec::with_capacity(total);
    for frame in from + 1..=last {
        let g = gray(&session.read_image(frame)?);
        let feat = gray_features(&g, opts)?;
        let (next, report) = chain.step(&prev_feat, &prev_gray, &cur, &feat, &g, opts)?;
        let img = &g;
        let mut target = match crate::autosave::recover(session, frame) {
            Some(a) => a,
            None => ImageAnnotations::new(session.meta.frames[frame].image.clone(), img.width(), img.height()),
        };
        let mut step = ForwardStep { frame, added: 0, kept_existing: 0, dropped: report.dropped(), skipped_rejected: false };
        if target.status == ImageStatus::Rejected {
            step.skipped_rejected = true;
        } else {
            let mut id = target.instances.iter().map(|i| i.id).max().unwrap_or(0);
            for inst in &next.instances {
                // Already there: same track id, or an untracked copy of the same object: one that
                // overlaps the propagated mask, or the unmoved source mask (what "copy previous"
                // leaves when the object moved by more than the copy's overlap).
                let source = cur.instances.iter().find(|s| s.id == inst.id);
                if crate::merge::same_object(&target, inst, crate::merge::SAME_OBJECT_IOU).is_some()
                    || source.is_some_and(|s| crate::merge::same_object(&target, s, crate::merge::SAME_OBJECT_IOU).is_some())
                {
                    step.kept_existing += 1;
                    continue;
                }
                id += 1;
                let mut inst = inst.clone();
                inst.id = id;
                inst.source = Source::Propagated;
                inst.review = Review::Pending;
                inst.locked = false;
                inst.hidden = false;
                target.instances.push(inst);
                step.added += 1;
            }
            if step.added > 0 {
                session.write_annotations(frame, &target)?;
                let _ = std::fs::remove_file(crate::autosave::AutosavePaths::for_frame(session, frame).journal);
            }
        }
        out.push(step);
        progress(frame - from, total);
        prev_feat = feat;
        prev_gray = g;
        cur = next;
    }
    Ok(out)
}

/// Opens the session at `session`, propagates from frame `from` for `steps` frames with the
/// default options and returns the table (step, propagated, dropped, mean IoU vs GT, recall).
pub fn propagate_cmd(session: &Path, from: usize, steps: usize) -> Result<String> {
    let s = Session::open(session)?;
    let steps = propagate_session(&s, from, steps, &PropagateOptions::default())?;
    Ok(format_steps(&steps))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn synthetic_session_one_step() {
        let dir = tempfile::tempdir().expect("tmp");
        let cfg = ksi_sim::SimConfig {
            months: vec![ksi_sim::Month::March],
            max_frames: 4,
            frame_spacing: 0.5,
            loop_length: 20.0,
            ..ksi_sim::SimConfig::quick()
        };
        ksi_sim::write_world(&cfg, dir.path(), false).expect("sim");
        let root = dir.path().join("march");
        let session = Session::open(&root).expect("open");
        let before = std::fs::read(session.annotation_path(1)).expect("gt");
        let out = dir.path().join("propagated");
        let steps = propagate_session_write(&session, 0, 1, &out, &PropagateOptions::default()).expect("propagate");
        assert_eq!(steps.len(), 1);
        for s in &steps {
            assert!(s.has_gt);
            for v in [s.mean_iou, s.recall, s.recall_iou50].into_iter().flatten() {
                assert!((0.0..=1.0).contains(&v), "{s:?}");
            }
        }
        // Most GT instances are carried (the tiny far ones by their context), and the large ones
        // land on their object (without the context fallback recall was under 0.1).
        let s0 = &steps[0];
        assert!(s0.recall.expect("recall") > 0.7, "recall {:?}", s0.recall);
        assert!(s0.large.0 > 0 && s0.large.1.expect("large recall") >= 0.5, "large {:?}, IoU {:?}", s0.large, s0.mean_iou_large);
        assert!(s0.mean_iou_large.expect("large IoU") > 0.5, "large IoU {:?}", s0.mean_iou_large);
        // GT untouched, propagated file written separately and valid.
        assert_eq!(std::fs::read(session.annotation_path(1)).expect("gt"), before);
        let stem = session.meta.frames[1].stem();
        let p = ImageAnnotations::read(&out.join(format!("{stem}.json"))).expect("read propagated");
        assert_eq!(p.instances.len(), steps[0].propagated);
        assert!(p.instances.iter().all(|i| i.source == Source::Propagated));
        let table = format_steps(&steps);
        assert!(table.contains("mean IoU"), "{table}");
        assert!(propagate_session_write(&session, 0, 1, &root.join("annotations"), &PropagateOptions::default()).is_err());
    }
}
