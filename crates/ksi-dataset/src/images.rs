//! A plain folder of images as a session (`ksi data import --format images`, `ksi-annotate
//! <dir-of-images>`).
//!
//! In: a folder with PNG/JPEG images (found recursively; hidden entries skipped), of any sizes.
//! Out: a new session folder with every image as an unlabelled frame, in path order, each frame
//! with its own image size where it differs from the first image's (see
//! `ksi_core::SessionMeta::frame_size`); placeholder intrinsics, timestamps = frame indices.

use std::path::Path;

use crate::common::{self, ImportImage, ImportSummary};
use crate::error::{DatasetError, Result};

/// Imports the images under `dir` into the new session `out_session` (see the module docs).
pub fn import_images(dir: &Path, out_session: &Path) -> Result<ImportSummary> {
    if !dir.is_dir() {
        return Err(DatasetError::Usage(format!("{}: not a folder of images", dir.display())));
    }
    let (_, files) = crate::labelme::list_files(dir)?;
    if files.is_empty() {
        return Err(DatasetError::Usage(format!("{}: no PNG or JPEG images found", dir.display())));
    }
    let mut summary = ImportSummary::default();
    let mut images = Vec::with_capacity(files.len());
    for p in files {
        let rel = crate::labelme::rel_of(dir, &p);
        let (w, h) = common::checked_size(&p, &rel)?;
        summary.unannotated += 1;
        images.push(ImportImage { src: p, rel, width: w, height: h, instances: Vec::new(), annotated: false, data: None });
    }
    common::write_import_session(out_session, &dir.display().to_string(), "images", images, summary, common::Sizes::Mixed)
}

/// Makes the plain image folder `dir` a session in place (`ksi-annotate <dir-of-images>`):
/// writes `dir/session.json` listing every image under it by its relative path (nothing is
/// copied; annotation files go to `dir/annotations/`). Refused when `dir` already is a session,
/// holds JSON files (a labelme folder: import it with `ksi data import --format labelme`), has
/// no images, or two images share a file stem (their annotation files would collide; import a
/// copy with `ksi data import --format images`). Returns the session.
pub fn session_in_place(dir: &Path) -> Result<ksi_core::Session> {
    use ksi_core::session::{Frame, SESSION_FILE, SessionMeta, SessionSource};

    if dir.join(SESSION_FILE).exists() {
        return Err(DatasetError::Usage(format!("{}: already a session", dir.display())));
    }
    let (jsons, files) = crate::labelme::list_files(dir)?;
    if let Some(j) = jsons.first() {
        return Err(DatasetError::Usage(format!(
            "{}: has JSON files ({}, ...); for a labelme folder run `ksi data import --format labelme {} --out <session>`",
            dir.display(),
            j.display(),
            dir.display()
        )));
    }
    if files.is_empty() {
        return Err(DatasetError::Usage(format!("{}: no PNG or JPEG images found", dir.display())));
    }
    let mut stems: std::collections::HashMap<String, String> = std::collections::HashMap::new();
    let mut sized = Vec::with_capacity(files.len());
    for p in &files {
        let rel = crate::labelme::rel_of(dir, p);
        let ext = p.extension().map(|e| e.to_string_lossy().into_owned()).unwrap_or_default();
        if !matches!(ext.as_str(), "png" | "PNG" | "jpg" | "JPG" | "jpeg" | "JPEG") {
            return Err(DatasetError::invalid(
                p,
                &rel,
                "the extension must be png, jpg or jpeg in one case (the session format's rule); rename it or import a copy with `ksi data import --format images`",
            ));
        }
        let stem = Path::new(&rel).file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        if let Some(other) = stems.insert(stem.clone(), rel.clone()) {
            return Err(DatasetError::Usage(format!(
                "{}: `{other}` and `{rel}` have the same file stem `{stem}`, so their annotation files would collide; import a copy with `ksi data import --format images {} --out <session>`",
                dir.display(),
                dir.display()
            )));
        }
        let (w, h) = common::checked_size(p, &rel)?;
        sized.push((rel, w, h));
    }
    let (_, w0, h0) = sized[0];
    let camera = ksi_core::Camera::pinhole(w0, h0, w0 as f64, w0 as f64, w0 as f64 / 2.0, h0 as f64 / 2.0);
    let name = dir.file_name().map(|n| common::sanitize(&n.to_string_lossy())).unwrap_or_else(|| "images".into());
    let source = SessionSource {
        kind: "images".into(),
        uri: Some(dir.display().to_string()),
        generator: Some(concat!("ksi-dataset ", env!("CARGO_PKG_VERSION")).into()),
        seed: None,
        description: Some(
            "a plain image folder, in place; camera intrinsics unknown: placeholder pinhole fx = fy = width of the first image; \
             timestamps are frame indices"
                .into(),
        ),
    };
    let mut meta = SessionMeta::new(name, camera, source);
    for (i, (rel, w, h)) in sized.into_iter().enumerate() {
        meta.push_frame_sized(Frame { timestamp: i as f64, image: rel, depth: None }, w, h);
    }
    Ok(ksi_core::Session::create(dir, meta)?)
}

/// Whether `dir` directly holds a PNG or JPEG image (a plain image folder rather than a folder
/// of sessions).
pub fn has_images(dir: &Path) -> bool {
    std::fs::read_dir(dir).map(|rd| rd.flatten().any(|e| common::session_ext(&e.path()).is_some())).unwrap_or(false)
}
