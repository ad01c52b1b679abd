//! CLI-ready entry points: each runs one `ksi data ...` action and returns the text to print, so
//! the CLI crate only parses arguments.

use std::path::{Path, PathBuf};

use crate::coco::{self, ImportOptions};
use crate::common::ExportOptions;
use crate::error::{DatasetError, Result};
use crate::labelme::{self, LabelmeImportOptions};
use crate::panoptic;
use crate::split::{SplitOptions, SplitPlan};
use crate::yolo::{self, SplitRule};

fn refs(sessions: &[PathBuf]) -> Vec<&Path> {
    sessions.iter().map(|p| p.as_path()).collect()
}

/// `ksi data export --format coco|yolo|panoptic|labelme SESSIONS... --out DIR [--split PLAN.json]`:
/// exports with `opts` (every export checks its input frames, writes beside `out`, validates
/// and then moves the dataset into place; see [`ExportOptions`]). YOLO uses the plan file when
/// given, else the scene-aware split with default options. Returns the summary with the
/// validator's report; any failure is an error, so the CLI exits non-zero.
pub fn export_cmd(format: &str, sessions: &[PathBuf], out: &Path, opts: &ExportOptions, split_plan: Option<&Path>) -> Result<String> {
    if sessions.is_empty() {
        return Err(DatasetError::Usage("no sessions given".into()));
    }
    let format = format.to_ascii_lowercase();
    if split_plan.is_some() && format != "yolo" {
        return Err(DatasetError::Usage(format!("--split applies to the yolo format only, not `{format}`")));
    }
    let summary = match format.as_str() {
        "coco" => coco::export_coco(&refs(sessions), out, opts)?,
        "yolo" => {
            let rule = match split_plan {
                Some(p) => SplitPlan::read(p)?.rule(),
                None => SplitRule::default(),
            };
            yolo::export_yolo(&refs(sessions), out, opts, &rule)?
        }
        "panoptic" | "coco-panoptic" => panoptic::export_panoptic(&refs(sessions), out, opts)?,
        "labelme" => labelme::export_labelme(&refs(sessions), out, opts)?,
        other => {
            return Err(DatasetError::Usage(format!("unknown export format `{other}` (expected coco, yolo, panoptic or labelme)")));
        }
    };
    Ok(summary.to_string())
}

/// `ksi data import --format coco|yolo|labelme|images INPUT --out SESSION [--images DIR]
/// [--class-map label=class,...]`: COCO input is the JSON file or a folder in the KSI, CVAT,
/// Roboflow or Datumaro layout ([`coco::find_coco`]), with its images found from the layout
/// unless `images` is given; YOLO input is the dataset folder with `data.yaml`; labelme input is
/// the folder of labelme JSON files and images, its labels mapped by `class_map`; `images` is a
/// plain folder of images (unlabelled frames, mixed sizes allowed).
pub fn import_cmd_with_map(format: &str, input: &Path, out_session: &Path, images: Option<&Path>, class_map: &str) -> Result<String> {
    let format = format.to_ascii_lowercase();
    if images.is_some() && format != "coco" {
        return Err(DatasetError::Usage(format!("--images applies to COCO imports; a {format} dataset names its own images")));
    }
    if !class_map.trim().is_empty() && format != "labelme" {
        return Err(DatasetError::Usage(format!("--class-map applies to labelme imports, not `{format}`")));
    }
    let s = match format.as_str() {
        "coco" => {
            let json = coco::find_coco(input)?;
            let dir = images.map_or_else(|| coco::default_images_dir(&json), Path::to_path_buf);
            let opts = ImportOptions { images_dir: Some(dir.clone()), ..ImportOptions::default() };
            coco::import_coco(&json, &dir, out_session, &opts)?
        }
        "yolo" => yolo::import_yolo(input, out_session)?,
        "labelme" => {
            let class_map = ksi_core::classes::ClassMap::parse(class_map).map_err(|e| DatasetError::Usage(format!("--class-map: {e}")))?;
            labelme::import_labelme(input, out_session, &LabelmeImportOptions { class_map })?
        }
        "images" => crate::images::import_images(input, out_session)?,
        other => {
            return Err(DatasetError::Usage(format!("unknown import format `{other}` (expected coco, yolo, labelme or images)")));
        }
    };
    Ok(s.to_string())
}

/// [`import_cmd_with_map`] without a class map.
pub fn import_cmd(format: &str, input: &Path, out_session: &Path, images: Option<&Path>) -> Result<String> {
    import_cmd_with_map(format, input, out_session, images, "")
}

/// `ksi data validate --format coco|yolo|panoptic|labelme PATH`: the validator's report; an
/// error when it found problems, so the CLI exits non-zero.
pub fn validate_cmd(format: &str, path: &Path) -> Result<String> {
    let r = match format.to_ascii_lowercase().as_str() {
        "coco" => coco::validate_coco(path)?,
        "yolo" => yolo::validate_yolo(path)?,
        "panoptic" | "coco-panoptic" => {
            let json = if path.is_dir() { path.join(panoptic::PANOPTIC_FILE) } else { path.to_path_buf() };
            panoptic::validate_panoptic(&json)?
        }
        "labelme" => labelme::validate_labelme(path)?,
        other => {
            return Err(DatasetError::Usage(format!("unknown dataset format `{other}` (expected coco, yolo, panoptic or labelme)")));
        }
    };
    if r.is_ok() { Ok(r.to_string()) } else { Err(DatasetError::Usage(r.to_string())) }
}

/// `ksi data stats SESSIONS...`: the per class and month table.
pub fn stats_cmd(sessions: &[PathBuf]) -> Result<String> {
    Ok(crate::stats::summary(&refs(sessions))?.to_string())
}

/// `ksi data split SESSIONS... --out PLAN.json [--seed N] [--ratios TRAIN,VAL,TEST] ...`: the
/// scene split plan ([`crate::split()`]), written atomically; returns its report. Export with it
/// by `ksi data export --split PLAN.json` ([`crate::SplitPlan::read`] + [`crate::SplitPlan::rule`]).
pub fn split_cmd(sessions: &[PathBuf], out_json: &Path, opts: &SplitOptions) -> Result<String> {
    if sessions.is_empty() {
        return Err(DatasetError::Usage("no sessions given".into()));
    }
    let plan = crate::split::plan_to_json(sessions, out_json, opts)?;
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
