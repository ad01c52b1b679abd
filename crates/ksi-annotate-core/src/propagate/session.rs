//! Propagation over a session: chains ([`propagate_session`], optionally written to a separate
//! folder) and the annotator's forward merge into the frames' files ([`propagate_forward`]).
//! Takes a session and a start frame; gives the per-step results (and files). Scoring against
//! the session's own annotations and the `ksi data propagate` table are `ksi_eval::propagation`'s.

use std::path::Path;

use image::GrayImage;
use ksi_core::annotation::{ImageStatus, Review, Source};
use ksi_core::{ImageAnnotations, Session};
use ksi_features::Features;
use rayon::prelude::*;

use super::chain::Chain;
use super::estimate::gray_features;
use super::{PropagateOptions, PropagateReport, gray};
use crate::error::{EditError, Result};

/// One step of a propagation chain over a session ([`propagate_session`]).
#[derive(Debug, Clone, PartialEq)]
pub struct ChainStep {
    /// Step number, 1-based.
    pub step: usize,
    /// Target frame index.
    pub frame: usize,
    /// The propagated annotations of the target frame (instances keep their ids and track ids).
    pub annotations: ImageAnnotations,
    /// Details of the step's propagation.
    pub report: PropagateReport,
}

/// Propagates the annotations of frame `from` over the next `steps` frames (fewer if the session
/// ends), each step from the previous propagated result. Writes nothing; scoring the steps
/// against the session's own annotations is the evaluation layer's
/// (`ksi_eval::propagation`).
pub fn propagate_session(session: &Session, from: usize, steps: usize, opts: &PropagateOptions) -> Result<Vec<ChainStep>> {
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
        out.push(ChainStep { step: k + 1, frame, annotations: next.clone(), report });
        cur = next;
    }
    Ok(out)
}

/// [`propagate_session`], also writing each propagated frame's annotations as
/// `<out_dir>/<frame stem>.json`. Refuses to write into the session's own `annotations/` folder.
pub fn propagate_session_write(
    session: &Session,
    from: usize,
    steps: usize,
    out_dir: &Path,
    opts: &PropagateOptions,
) -> Result<Vec<ChainStep>> {
    let gt_dir = session.root().join("annotations");
    std::fs::create_dir_all(out_dir).map_err(|e| EditError::Invalid(format!("{}: {e}", out_dir.display())))?;
    if let (Ok(a), Ok(b)) = (std::fs::canonicalize(out_dir), std::fs::canonicalize(&gt_dir))
        && a == b
    {
        return Err(EditError::Invalid(format!("{} is the session's annotation folder; choose a separate folder", out_dir.display())));
    }
    let steps = propagate_session(session, from, steps, opts)?;
    for s in &steps {
        let path = out_dir.join(format!("{}.json", session.meta.frames[s.frame].stem()));
        s.annotations.check(&path)?;
        s.annotations.write(&path)?;
    }
    Ok(steps)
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
        assert_eq!((steps[0].step, steps[0].frame), (1, 1));
        assert!(steps[0].report.propagated > 0, "{:?}", steps[0].report);
        // GT untouched, propagated file written separately and valid.
        assert_eq!(std::fs::read(session.annotation_path(1)).expect("gt"), before);
        let stem = session.meta.frames[1].stem();
        let p = ImageAnnotations::read(&out.join(format!("{stem}.json"))).expect("read propagated");
        assert_eq!(p.instances.len(), steps[0].report.propagated);
        assert_eq!(p, steps[0].annotations);
        assert!(p.instances.iter().all(|i| i.source == Source::Propagated));
        assert!(propagate_session_write(&session, 0, 1, &root.join("annotations"), &PropagateOptions::default()).is_err());
    }
}
