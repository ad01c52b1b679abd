//! Labelling progress and per-class counts over a session (the annotator's dataset panel).
//!
//! [`scan`] reads every annotation file (rayon over frames; a file that fails to read counts as
//! an error for that frame, not for the scan); [`FrameSummary::of`] updates one frame when the
//! open document changes, so the panel never rescans the session while someone labels.

use ksi_core::annotation::{ImageStatus, Review, Source};
use ksi_core::{Class, ImageAnnotations, Session};
use rayon::prelude::*;

/// What the dataset panel needs to know about one frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FrameSummary {
    /// Image status; `None` when the frame has no annotation file.
    pub status: Option<ImageStatus>,
    /// Instances per class, in [`Class::ALL`] order.
    pub per_class: [u32; 6],
    /// Instances from propagation or a model still waiting for acceptance.
    pub pending: u32,
    /// The annotation file could not be read (message).
    pub error: Option<String>,
    /// Largest track id in the frame.
    pub max_track: Option<u64>,
}

impl FrameSummary {
    /// Summary of one image's annotations.
    pub fn of(ann: &ImageAnnotations) -> Self {
        let mut s = FrameSummary { status: Some(ann.status), ..Default::default() };
        for i in &ann.instances {
            s.per_class[i.class.index()] += 1;
            s.max_track = s.max_track.max(i.track_id);
            if i.review == Review::Pending && matches!(i.source, Source::Propagated | Source::Model) {
                s.pending += 1;
            }
        }
        s
    }

    /// Whether the frame counts as unlabelled (no file or status `todo`), as in [`crate::nav`].
    pub fn unlabelled(&self) -> bool {
        matches!(self.status, None | Some(ImageStatus::Todo))
    }
}

/// Totals over a session.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DatasetStats {
    /// Frames in the session.
    pub frames: usize,
    /// Frames per status: todo (including frames without a file), annotated, reviewed, rejected.
    pub by_status: [usize; 4],
    /// Instances per class over non-rejected frames, in [`Class::ALL`] order.
    pub per_class: [u64; 6],
    /// Pending propagated/model instances.
    pub pending: u64,
    /// Frames whose annotation file could not be read.
    pub errors: usize,
    /// Largest track id in the session (new tracks start above it).
    pub max_track: Option<u64>,
}

impl DatasetStats {
    /// Totals of per-frame summaries.
    pub fn from_frames(frames: &[FrameSummary]) -> Self {
        let mut s = DatasetStats { frames: frames.len(), ..Default::default() };
        for f in frames {
            let k = match f.status {
                None | Some(ImageStatus::Todo) => 0,
                Some(ImageStatus::Annotated) => 1,
                Some(ImageStatus::Reviewed) => 2,
                Some(ImageStatus::Rejected) => 3,
            };
            s.by_status[k] += 1;
            s.max_track = s.max_track.max(f.max_track);
            if f.error.is_some() {
                s.errors += 1;
            }
            if f.status != Some(ImageStatus::Rejected) {
                for (t, c) in s.per_class.iter_mut().zip(f.per_class) {
                    *t += c as u64;
                }
                s.pending += f.pending as u64;
            }
        }
        s
    }

    /// Fraction of frames that are annotated, reviewed or rejected (done with labelling).
    pub fn labelled_fraction(&self) -> f64 {
        if self.frames == 0 { 0.0 } else { (self.frames - self.by_status[0]) as f64 / self.frames as f64 }
    }

    /// Fraction of frames reviewed or rejected.
    pub fn reviewed_fraction(&self) -> f64 {
        if self.frames == 0 { 0.0 } else { (self.by_status[2] + self.by_status[3]) as f64 / self.frames as f64 }
    }

    /// Instances of `class`.
    pub fn count(&self, class: Class) -> u64 {
        self.per_class[class.index()]
    }
}

/// Summaries of every frame of `session` (parallel over frames).
pub fn scan(session: &Session) -> Vec<FrameSummary> {
    (0..session.len())
        .into_par_iter()
        .map(|i| match session.read_annotations(i) {
            Ok(Some(a)) => FrameSummary::of(&a),
            Ok(None) => FrameSummary::default(),
            Err(e) => FrameSummary { error: Some(e.to_string()), ..Default::default() },
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::autosave::tests::{content, session};

    #[test]
    fn counts_and_progress() {
        let dir = tempfile::tempdir().expect("tmp");
        let s = session(dir.path(), 4);
        let mut a = content(1);
        a.status = ImageStatus::Annotated;
        a.instances[0].class = Class::Building;
        a.instances[1].source = Source::Propagated;
        s.write_annotations(0, &a).expect("w");
        let mut r = content(2);
        r.status = ImageStatus::Rejected;
        s.write_annotations(1, &r).expect("w");
        std::fs::write(s.annotation_path(3), b"{ torn").expect("w");
        let frames = scan(&s);
        assert_eq!(frames.len(), 4);
        assert_eq!(frames[0].per_class, [1, 0, 0, 0, 5, 0]);
        assert_eq!((frames[0].pending, frames[2].status, frames[2].unlabelled()), (1, None, true));
        assert!(frames[3].error.as_deref().is_some_and(|e| e.contains("000003.json")), "{:?}", frames[3].error);
        let st = DatasetStats::from_frames(&frames);
        assert_eq!(st.by_status, [2, 1, 0, 1]);
        assert_eq!(st.max_track, Some(205), "content(2) has tracks 200..=205");
        assert_eq!((st.count(Class::Trunk), st.count(Class::Building), st.pending, st.errors), (5, 1, 1, 1), "rejected frame not counted");
        assert_eq!((st.labelled_fraction(), st.reviewed_fraction()), (0.5, 0.25));
    }
}
