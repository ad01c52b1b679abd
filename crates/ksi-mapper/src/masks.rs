//! Where instance masks come from: the session's annotations today, a segmenter model later.
//!
//! Takes a session frame (and its decoded image, for model-based sources); gives the frame's
//! instances as [`ImageAnnotations`] (class, track id, mask), or `None` when there are none.
//! Both the build and the query go through [`MaskSource`], so a YOLO-seg source plugs in
//! without touching them.

use ksi_core::{ImageAnnotations, Session};

use crate::Result;

/// A source of instance masks for the frames of a session.
pub trait MaskSource: Send + Sync {
    /// Short name for logs and the map's metadata.
    fn name(&self) -> String;
    /// The instances of frame `frame` (decoded image `rgb`), `None` if it has none.
    fn masks(&self, session: &Session, frame: usize, rgb: &image::RgbImage) -> Result<Option<ImageAnnotations>>;
}

/// The session's own annotation files (`annotations/<stem>.json`).
#[derive(Debug, Clone, Copy, Default)]
pub struct AnnotationMasks;

impl MaskSource for AnnotationMasks {
    fn name(&self) -> String {
        "annotations".into()
    }
    fn masks(&self, session: &Session, frame: usize, _rgb: &image::RgbImage) -> Result<Option<ImageAnnotations>> {
        Ok(session.read_annotations(frame)?)
    }
}

/// No masks: every keypoint is background (KSI then leaves descriptors as they are).
#[derive(Debug, Clone, Copy, Default)]
pub struct NoMasks;

impl MaskSource for NoMasks {
    fn name(&self) -> String {
        "none".into()
    }
    fn masks(&self, _session: &Session, _frame: usize, _rgb: &image::RgbImage) -> Result<Option<ImageAnnotations>> {
        Ok(None)
    }
}
