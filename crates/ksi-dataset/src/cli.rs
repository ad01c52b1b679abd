//! CLI-ready entry points: each runs one `ksi data ...` action and returns the text to print, so
//! the CLI crate only parses arguments.

use std::path::{Path, PathBuf};

use crate::coco::{self, ImportOptions};
use crate::common::ExportOptions;
use crate::error::{DatasetError, Result};
use crate::yolo::{self, SplitRule};

fn refs(sessions: &[PathBuf]) -> Vec<&Path> {
    sessions.iter().map(|p| p.as_path()).collect()
}

/// `ksi data export --format coco|yolo SESSIONS... --out DIR`: exports with default options
/// (YOLO: hashed 70/20/10 split), validates the result and returns both summaries.
pub fn export_cmd(format: &str, sessions: &[PathBuf], out: &Path) -> Result<String> {
    if sessions.is_empty() {
        return Err(DatasetError::Usage("no sessions given".into()));
    }
    let opts = ExportOptions::default();
    let (summary, report) = match format.to_ascii_lowercase().as_str() {
        "coco" => {
            let s = coco::export_coco(&refs(sessions), out, &opts)?;
            (s, coco::validate_coco(&out.join(coco::COCO_FILE))?)
        }
        "yolo" => {
            let s = yolo::export_yolo(&refs(sessions), out, &opts, &SplitRule::default())?;
            (s, yolo::validate_yolo(out)?)
        }
        other => {
            return Err(DatasetError::Usage(format!("unknown export format `{other}` (expected coco or yolo)")));
        }
    };
    Ok(format!("{summary}\n{report}"))
}

/// `ksi data import --format coco|yolo INPUT --out SESSION`: COCO input is the JSON file (images
/// in `<dir>/images/` or next to it), YOLO input the dataset folder with `data.yaml`.
pub fn import_cmd(format: &str, input: &Path, out_session: &Path) -> Result<String> {
    let s = match format.to_ascii_lowercase().as_str() {
        "coco" => coco::import_coco(input, &coco::default_images_dir(input), out_session, &ImportOptions::default())?,
        "yolo" => yolo::import_yolo(input, out_session)?,
        other => {
            return Err(DatasetError::Usage(format!("unknown import format `{other}` (expected coco or yolo)")));
        }
    };
    Ok(s.to_string())
}

/// `ksi data validate --format coco|yolo PATH`: the validator's report; an error when it found
/// problems, so the CLI exits non-zero.
pub fn validate_cmd(format: &str, path: &Path) -> Result<String> {
    let r = match format.to_ascii_lowercase().as_str() {
        "coco" => coco::validate_coco(path)?,
        "yolo" => yolo::validate_yolo(path)?,
        other => {
            return Err(DatasetError::Usage(format!("unknown dataset format `{other}` (expected coco or yolo)")));
        }
    };
    if r.is_ok() { Ok(r.to_string()) } else { Err(DatasetError::Usage(r.to_string())) }
}

/// `ksi data stats SESSIONS...`: the per class and month table.
pub fn stats_cmd(sessions: &[PathBuf]) -> Result<String> {
    Ok(crate::stats::summary(&refs(sessions))?.to_string())
}
