//! Pre-labelling a session with a YOLO-seg model (`ksi segment`).
//!
//! Takes a session folder and a [`YoloSeg`]; gives per-image annotation files whose predicted
//! instances are marked `source: model`, `review: pending`, with their score. Human work is never
//! clobbered silently: in the default [`MergeMode::Merge`] every instance that is not a model
//! prediction, and every model prediction a person has touched (reviewed, locked or hidden), is
//! kept; only untouched earlier predictions are replaced. [`MergeMode::Overwrite`] replaces the
//! whole file and must be asked for.

use std::path::Path;

use image::RgbImage;
use ksi_core::annotation::{Review, Source};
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
}

/// Whether merging keeps an existing instance.
fn keep_on_merge(inst: &Instance) -> bool {
    inst.source != Source::Model || inst.review != Review::Pending || inst.locked || inst.hidden
}

/// Turns detections into instances with ids `first_id..`.
fn instances(dets: &[Detection], first_id: u32) -> Vec<Instance> {
    dets.iter()
        .enumerate()
        .map(|(k, d)| {
            let mut inst = Instance::from_mask(first_id + k as u32, d.class, None, Source::Model, &d.mask);
            inst.score = Some(d.score);
            inst
        })
        .collect()
}

/// Segments one image: its instances as a fresh annotation record (`image` left empty for the
/// caller to fill; status `todo`). Usable as a mask source for mapping.
pub fn segment_image(model: &YoloSeg, rgb: &RgbImage) -> Result<ImageAnnotations, OnnxError> {
    let dets = model.predict(rgb)?;
    let mut a = ImageAnnotations::new(String::new(), rgb.width(), rgb.height());
    a.instances = instances(&dets, 1);
    Ok(a)
}

/// Merges predictions into an image's existing annotations (see [`MergeMode`]).
pub fn merge_predictions(
    existing: Option<ImageAnnotations>,
    fresh: ImageAnnotations,
    mode: MergeMode,
) -> Result<(ImageAnnotations, SegmentReport), OnnxError> {
    let mut report = SegmentReport { images: 1, predicted: fresh.instances.len(), ..Default::default() };
    let Some(mut old) = existing else {
        return Ok((fresh, report));
    };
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
            let next = old.instances.iter().map(|i| i.id).max().unwrap_or(0) + 1;
            let mut dets = fresh.instances;
            for (k, inst) in dets.iter_mut().enumerate() {
                inst.id = next + k as u32;
            }
            old.instances.extend(dets);
        }
    }
    Ok((old, report))
}

/// Runs `model` over every frame of the session at `dir` and writes the annotation files
/// (atomically, one per image), with a progress bar when `progress` is set.
pub fn segment_session(dir: &Path, model: &YoloSeg, mode: MergeMode, progress: bool) -> Result<SegmentReport, OnnxError> {
    let session = Session::open(dir)?;
    let bar = if progress { indicatif::ProgressBar::new(session.len() as u64) } else { indicatif::ProgressBar::hidden() };
    bar.set_style(ksi_core::progress::style("images"));
    let mut total = SegmentReport::default();
    for i in 0..session.len() {
        let rgb = session.read_image(i)?;
        let existing = session.read_annotations(i)?;
        let mut fresh = segment_image(model, &rgb)?;
        fresh.image = session.meta.frames[i].image.clone();
        let (merged, r) = merge_predictions(existing, fresh, mode)?;
        session.write_annotations(i, &merged)?;
        total.images += r.images;
        total.predicted += r.predicted;
        total.kept += r.kept;
        total.replaced += r.replaced;
        bar.set_message(format!("{} instances", total.predicted));
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(total)
}
