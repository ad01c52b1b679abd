//! CLI-ready entry points: each runs one `ksi data ...` action and returns the text to print, so
//! the CLI crate only parses arguments.

use std::path::{Path, PathBuf};

use crate::coco::{self, ImportOptions};
use crate::common::ExportOptions;
use crate::error::{DatasetError, Result};
use crate::panoptic;
use crate::yolo::{self, SplitRule};

fn refs(sessions: &[PathBuf]) -> Vec<&Path> {
    sessions.iter().map(|p| p.as_path()).collect()
}

/// `ksi data export --format coco|yolo SESSIONS... --out DIR`: exports with default options
/// (YOLO: hashed 70/20/10 split), validates the result and returns both summaries.
pub fn export_cmd(format: &str, sessions: &[PathBuf], out: &Path) -> Result<String> {
    export_cmd_with(format, sessions, out, &ExportOptions::default())
}

/// [`export_cmd`] with explicit options (e.g. `--only accepted|reviewed|all`).
pub fn export_cmd_with(format: &str, sessions: &[PathBuf], out: &Path, opts: &ExportOptions) -> Result<String> {
    if sessions.is_empty() {
        return Err(DatasetError::Usage("no sessions given".into()));
    }
    let (summary, report) = match format.to_ascii_lowercase().as_str() {
        "coco" => {
            let s = coco::export_coco(&refs(sessions), out, opts)?;
            (s, coco::validate_coco(&out.join(coco::COCO_FILE))?)
        }
        "yolo" => {
            let s = yolo::export_yolo(&refs(sessions), out, opts, &SplitRule::default())?;
            (s, yolo::validate_yolo(out)?)
        }
        "panoptic" | "coco-panoptic" => {
            let s = panoptic::export_panoptic(&refs(sessions), out, opts)?;
            (s, panoptic::validate_panoptic(&out.join(panoptic::PANOPTIC_FILE))?)
        }
        other => {
            return Err(DatasetError::Usage(format!("unknown export format `{other}` (expected coco, yolo or panoptic)")));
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
        "panoptic" | "coco-panoptic" => {
            let json = if path.is_dir() { path.join(panoptic::PANOPTIC_FILE) } else { path.to_path_buf() };
            panoptic::validate_panoptic(&json)?
        }
        other => {
            return Err(DatasetError::Usage(format!("unknown dataset format `{other}` (expected coco, yolo or panoptic)")));
        }
    };
    if r.is_ok() { Ok(r.to_string()) } else { Err(DatasetError::Usage(r.to_string())) }
}

/// `ksi data stats SESSIONS...`: the per class and month table.
pub fn stats_cmd(sessions: &[PathBuf]) -> Result<String> {
    Ok(crate::stats::summary(&refs(sessions))?.to_string())
}

/// `ksi data stats SESSIONS... [--png FILE]`: the table, and the grouped bar chart when `png`
/// is given (the text then names the file).
pub fn stats_cmd_png(sessions: &[PathBuf], png: Option<&Path>) -> Result<String> {
    let st = crate::stats::summary(&refs(sessions))?;
    let mut text = st.to_string();
    if let Some(p) = png {
        crate::plot::stats_png(&st, p)?;
        let (w, h) = crate::plot::stats_png_size(&st);
        text.push_str(&format!("\nwrote {} ({w}x{h})", p.display()));
    }
    Ok(text)
}

/// `ksi data split SESSIONS... --out PLAN.json [--seed N] [--ratios TRAIN,VAL,TEST]`: a
/// scene-level split plan (default options otherwise), written atomically; returns its summary.
/// Export with it via [`crate::SplitPlan::read`] + [`crate::SplitPlan::rule`].
pub fn split_cmd(sessions: &[PathBuf], out_json: &Path, seed: u64, ratios: [f64; 3]) -> Result<String> {
    if sessions.is_empty() {
        return Err(DatasetError::Usage("no sessions given".into()));
    }
    let plan = crate::split::plan_to_json(sessions, out_json, seed, ratios)?;
    Ok(format!("{plan}\nwrote {}", out_json.display()))
}

/// `ksi data dups SESSIONS...`: near-duplicate frame pairs with default options, one per line.
pub fn dups_cmd(sessions: &[PathBuf]) -> Result<String> {
    if sessions.is_empty() {
        return Err(DatasetError::Usage("no sessions given".into()));
    }
    let pairs = crate::dups::near_duplicates(&refs(sessions), &crate::dups::NearDupOptions::default())?;
    let mut text = format!("{} near-duplicate pairs", pairs.len());
    for (a, b, r) in &pairs {
        text.push_str(&format!("\n{a}  {b}  ({r})"));
    }
    Ok(text)
}
