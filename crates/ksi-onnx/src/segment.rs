//! Pre-labelling a session with a YOLO-seg model (`ksi segment`).
//!
//! Takes a session folder and a [`YoloSeg`]; gives per-image annotation files whose predicted
//! instances are marked `source: model`, `review: pending`, with their score. Human work is never
//! clobbered silently: in the default [`MergeMode::Merge`] every instance that is not a model
//! prediction, and every model prediction a person has touched (reviewed, locked or hidden), is
//! kept; only untouched earlier predictions are replaced, and a new prediction of an object a
//! kept instance already covers (mask IoU >= [`SAME_OBJECT_IOU`], any class: a person may have
//! corrected the class) is not added, so
//! re-running never duplicates. (The annotator turns a prediction a person edits into `manual`,
//! so such edits are kept too.) [`MergeMode::Overwrite`] replaces the whole file and must be
//! asked for.

use std::path::Path;

use image::RgbImage;
use ksi_core::annotation::{EmptyDetection, Review, Source};
use ksi_core::{ImageAnnotations, Instance, Session};

use crate::OnnxError;
use crate::yolo::{Detection, YoloSeg};

/// What to do with an image's existing annotations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MergeMode {
    /// Keep human and human-touched instances, replace untouched model predictions (default).
    #[default]
    Merge,
    /// Replace every instance with the new predictions.
    Overwrite,
}

/// Counts from [`segment_session`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SegmentReport {
    /// Images processed.
    pub images: usize,
    /// Instances predicted (and written).
    pub predicted: usize,
    /// Existing instances kept (merge mode).
    pub kept: usize,
    /// Earlier untouched model predictions replaced, or (overwrite) all instances dropped.
    pub replaced: usize,
    /// Detections with an empty mask at the image's size: kept with their box and score as the
    /// file's `empty_detections`, not as instances.
    pub empty_masks: usize,
    /// New predictions not added because a kept instance covers the same object (mask IoU >=
    /// [`SAME_OBJECT_IOU`], whatever its class): a person's version of it wins (merge mode).
    pub duplicates: usize,
}

/// Mask IoU from which a prediction is taken for an object already labelled.
pub const SAME_OBJECT_IOU: f64 = 0.5;

/// Mask IoU of two instances (boxes first; 0 when a mask cannot be decoded).
fn instance_iou(a: &Instance, b: &Instance, width: u32, height: u32) -> f64 {
    if let (Some(p), Some(q)) = (a.bbox, b.bbox)
        && (p[0] + p[2] <= q[0] || q[0] + q[2] <= p[0] || p[1] + p[3] <= q[1] || q[1] + q[3] <= p[1])
    {
        return 0.0;
    }
    let (Ok(ma), Ok(mb)) = (a.mask(width, height), b.mask(width, height)) else { return 0.0 };
    ma.iou(&mb).unwrap_or(0.0)
}

/// Whether merging keeps an existing instance.
fn keep_on_merge(inst: &Instance) -> bool {
    inst.source != Source::Model || inst.review != Review::Pending || inst.locked || inst.hidden
}

/// The model's `[x1, y1, x2, y2]` box as `[x, y, w, h]`.
fn xywh(b: [f32; 4]) -> [f64; 4] {
    [f64::from(b[0]), f64::from(b[1]), f64::from(b[2] - b[0]), f64::from(b[3] - b[1])]
}

/// Turns detections into instances with ids `first_id..`, each with its score and the model's
/// own box. A detection whose mask is empty at the image's size (a tiny mask that vanishes when
/// scaled back from the letterbox; ultralytics keeps it with its box) is no instance: an
/// instance without pixels has no mask box. [`empty_detections`] keeps those.
fn instances(dets: &[Detection], first_id: u32) -> Vec<Instance> {
    dets.iter()
        .filter(|d| d.mask.area() > 0)
        .enumerate()
        .map(|(k, d)| {
            let mut inst = Instance::from_mask(first_id + k as u32, d.class, None, Source::Model, &d.mask);
            inst.score = Some(d.score);
            inst.model_box = Some(xywh(d.bbox));
            inst
        })
        .collect()
}

/// The detections whose mask is empty at the image's size, with their box and score.
pub fn empty_detections(dets: &[Detection]) -> Vec<EmptyDetection> {
    dets.iter().filter(|d| d.mask.area() == 0).map(|d| EmptyDetection { class: d.class, score: d.score, model_box: xywh(d.bbox) }).collect()
}

/// Detections whose mask is empty at the image's size (see [`empty_detections`]).
pub fn empty_masks(dets: &[Detection]) -> usize {
    dets.iter().filter(|d| d.mask.area() == 0).count()
}

/// Segments one image: its instances as a fresh annotation record (`image` left empty for the
/// caller to fill; status `todo`). Usable as a mask source for mapping.
pub fn segment_image(model: &YoloSeg, rgb: &RgbImage) -> Result<ImageAnnotations, OnnxError> {
    let dets = model.predict(rgb)?;
    let mut a = ImageAnnotations::new(String::new(), rgb.width(), rgb.height());
    a.instances = instances(&dets, 1);
    a.empty_detections = empty_detections(&dets);
    Ok(a)
}

/// Merges predictions into an image's existing annotations (see [`MergeMode`]). The fresh
/// run's empty-mask detections replace the earlier run's in either mode.
pub fn merge_predictions(
    existing: Option<ImageAnnotations>,
    fresh: ImageAnnotations,
    mode: MergeMode,
) -> Result<(ImageAnnotations, SegmentReport), OnnxError> {
    let mut report = SegmentReport { images: 1, predicted: fresh.instances.len(), ..Default::default() };
    let Some(mut old) = existing else {
        return Ok((fresh, report));
    };
    old.empty_detections = fresh.empty_detections.clone();
    if (old.width, old.height) != (fresh.width, fresh.height) {
        return Err(OnnxError::Invalid {
            what: format!("annotations for {}", old.image),
            msg: format!("{}x{} but the image is {}x{}", old.width, old.height, fresh.width, fresh.height),
        });
    }
    match mode {
        MergeMode::Overwrite => {
            report.replaced = old.instances.len();
            old.instances = fresh.instances;
            old.status = ksi_core::annotation::ImageStatus::Todo;
        }
        MergeMode::Merge => {
            let before = old.instances.len();
            old.instances.retain(keep_on_merge);
            report.kept = old.instances.len();
            report.replaced = before - report.kept;
            let (w, h) = (old.width, old.height);
            let kept = old.instances.clone();
            let mut next = old.instances.iter().map(|i| i.id).max().unwrap_or(0) + 1;
            for mut inst in fresh.instances {
                if kept.iter().any(|k| instance_iou(k, &inst, w, h) >= SAME_OBJECT_IOU) {
                    report.duplicates += 1;
                    continue;
                }
                inst.id = next;
                next += 1;
                old.instances.push(inst);
            }
            report.predicted -= report.duplicates;
        }
    }
    Ok((old, report))
}

/// Runs `model` over every frame of the session at `dir` and writes the annotation files
/// (atomically, one per image), with a progress bar when `progress` is set. Frames are processed
/// on rayon's threads (reading, letterbox, inference on the model's session pool, masks, merge
/// and write per frame); each frame's file is written by one thread, so the result does not
/// depend on the order. The first error stops the run; files already written stay.
pub fn segment_session(dir: &Path, model: &YoloSeg, mode: MergeMode, progress: bool) -> Result<SegmentReport, OnnxError> {
    use rayon::prelude::*;
    let session = Session::open(dir)?;
    let bar = if progress { indicatif::ProgressBar::new(session.len() as u64) } else { indicatif::ProgressBar::hidden() };
    bar.set_style(ksi_core::progress::style("images"));
    let one = |i: usize| -> Result<SegmentReport, OnnxError> {
        let rgb = session.read_image(i)?;
        let existing = session.read_annotations(i)?;
        let dets = model.predict(&rgb)?;
        let mut fresh = ImageAnnotations::new(session.meta.frames[i].image.clone(), rgb.width(), rgb.height());
        fresh.instances = instances(&dets, 1);
        fresh.empty_detections = empty_detections(&dets);
        let (merged, mut r) = merge_predictions(existing, fresh, mode)?;
        r.empty_masks = empty_masks(&dets);
        session.write_annotations(i, &merged)?;
        bar.inc(1);
        Ok(r)
    };
    let reports: Vec<SegmentReport> = (0..session.len()).into_par_iter().map(one).collect::<Result<_, _>>()?;
    bar.finish_and_clear();
    Ok(reports.iter().fold(SegmentReport::default(), |t, r| SegmentReport {
        images: t.images + r.images,
        predicted: t.predicted + r.predicted,
        kept: t.kept + r.kept,
        replaced: t.replaced + r.replaced,
        empty_masks: t.empty_masks + r.empty_masks,
        duplicates: t.duplicates + r.duplicates,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use ksi_core::{Class, Mask};

    #[test]
    fn detections_with_an_empty_mask_are_counted_not_written() {
        let mut m = Mask::new(16, 8);
        m.set(3, 3, true);
        let det = |mask: Mask| Detection { class: Class::Trunk, class_index: 0, score: 0.7, bbox: [2.0, 2.0, 5.0, 5.0], mask };
        let dets = vec![det(Mask::new(16, 8)), det(m)];
        let inst = instances(&dets, 1);
        assert_eq!(inst.len(), 1, "no box-less zero-area instance");
        assert_eq!((inst[0].area, inst[0].score), (Some(1), Some(0.7)));
        assert_eq!(inst[0].model_box, Some([2.0, 2.0, 3.0, 3.0]), "the model's own box, as x, y, w, h");
        assert_eq!(empty_masks(&dets), 1);
        // The empty one keeps its box and score, outside the instances.
        let empty = empty_detections(&dets);
        assert_eq!(empty, vec![EmptyDetection { class: Class::Trunk, score: 0.7, model_box: [2.0, 2.0, 3.0, 3.0] }]);
        let mut a = ImageAnnotations::new("images/x.png", 16, 8);
        a.instances = inst;
        a.empty_detections = empty;
        let text = serde_json::to_string(&a).expect("json");
        let back: ImageAnnotations = serde_json::from_str(&text).expect("back");
        assert_eq!(back, a);
        // A re-run replaces the earlier empty detections, it does not add to them.
        let (m, _) = merge_predictions(Some(a.clone()), a.clone(), MergeMode::Merge).expect("merge");
        assert_eq!(m.empty_detections.len(), 1);
    }
}
