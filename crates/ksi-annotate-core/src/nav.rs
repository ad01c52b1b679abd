//! Navigation over a session's frames and the per-image status.
//!
//! "Unlabelled" = no annotation file, or status `todo`. "Unreviewed" = status `annotated`
//! (labelled, waiting for review). Searches run forward from the frame after `from` (or from
//! frame 0 when `from` is `None`) to the end, without wrapping; status is read with a light parse
//! of the `status` field only (the full file is validated when it is opened).

use std::path::Path;

use ksi_core::annotation::ImageStatus;
use ksi_core::{CoreError, ImageAnnotations, Session};

use crate::error::Result;

/// The frame after `i`, if any.
pub fn next_frame(session: &Session, i: usize) -> Option<usize> {
    (i + 1 < session.len()).then_some(i + 1)
}

/// The frame before `i`, if any.
pub fn prev_frame(session: &Session, i: usize) -> Option<usize> {
    i.checked_sub(1).filter(|&j| j < session.len())
}

/// Status of frame `i`: `None` when it has no annotation file.
pub fn frame_status(session: &Session, i: usize) -> Result<Option<ImageStatus>> {
    let path = session.annotation_path(i);
    if !path.exists() {
        return Ok(None);
    }
    #[derive(serde::Deserialize)]
    struct StatusOnly {
        status: ImageStatus,
    }
    let bytes = ksi_core::io::read(&path)?;
    let s: StatusOnly =
        serde_json::from_slice(&bytes).map_err(|e| CoreError::Json { path: path.clone(), message: format!("status: {e}") })?;
    Ok(Some(s.status))
}

fn find(session: &Session, from: Option<usize>, pred: impl Fn(Option<ImageStatus>) -> bool) -> Result<Option<usize>> {
    let start = from.map_or(0, |i| i + 1);
    for i in start..session.len() {
        if pred(frame_status(session, i)?) {
            return Ok(Some(i));
        }
    }
    Ok(None)
}

/// Next frame with no annotation file or status `todo`.
pub fn next_unlabelled(session: &Session, from: Option<usize>) -> Result<Option<usize>> {
    find(session, from, |s| matches!(s, None | Some(ImageStatus::Todo)))
}

/// Next frame with status `annotated` (labelled, not yet reviewed or rejected).
pub fn next_unreviewed(session: &Session, from: Option<usize>) -> Result<Option<usize>> {
    find(session, from, |s| s == Some(ImageStatus::Annotated))
}

/// Sets frame `i`'s status on disk, creating an empty annotation file if there is none. (For the
/// open document use [`crate::Doc::set_status`], which is undoable and autosaved.)
pub fn set_frame_status(session: &Session, i: usize, status: ImageStatus) -> Result<()> {
    let mut a = match session.read_annotations(i)? {
        Some(a) => a,
        None => {
            let (w, h) = session.frame_size(i);
            ImageAnnotations::new(session.meta.frames[i].image.clone(), w, h)
        }
    };
    if a.status != status || !Path::new(&session.annotation_path(i)).exists() {
        a.status = status;
        session.write_annotations(i, &a)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::autosave::tests::session;

    #[test]
    fn navigation_and_status() {
        let dir = tempfile::tempdir().expect("tmp");
        let s = session(dir.path(), 5);
        assert_eq!((next_frame(&s, 0), next_frame(&s, 4)), (Some(1), None));
        assert_eq!((prev_frame(&s, 0), prev_frame(&s, 3)), (None, Some(2)));
        assert_eq!(next_unlabelled(&s, None).expect("n"), Some(0));
        set_frame_status(&s, 0, ImageStatus::Annotated).expect("set");
        set_frame_status(&s, 1, ImageStatus::Todo).expect("set");
        set_frame_status(&s, 2, ImageStatus::Reviewed).expect("set");
        set_frame_status(&s, 3, ImageStatus::Annotated).expect("set");
        assert_eq!(frame_status(&s, 1).expect("st"), Some(ImageStatus::Todo));
        assert_eq!(frame_status(&s, 4).expect("st"), None);
        assert_eq!(next_unlabelled(&s, None).expect("n"), Some(1));
        assert_eq!(next_unlabelled(&s, Some(1)).expect("n"), Some(4));
        assert_eq!(next_unlabelled(&s, Some(4)).expect("n"), None);
        assert_eq!(next_unreviewed(&s, None).expect("n"), Some(0));
        assert_eq!(next_unreviewed(&s, Some(0)).expect("n"), Some(3));
        assert_eq!(next_unreviewed(&s, Some(3)).expect("n"), None);
        set_frame_status(&s, 3, ImageStatus::Rejected).expect("set");
        assert_eq!(next_unreviewed(&s, Some(0)).expect("n"), None);
        let a = s.read_annotations(3).expect("read").expect("some");
        assert_eq!((a.status, a.image.as_str(), a.width), (ImageStatus::Rejected, "images/000003.png", 32));
        std::fs::write(s.annotation_path(4), b"{ bad").expect("w");
        let e = next_unlabelled(&s, Some(1)).expect_err("bad file").to_string();
        assert!(e.contains("000004.json"), "{e}");
    }
}
