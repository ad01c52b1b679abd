//! `ksi segment`: pre-labels session folders with a YOLO-seg ONNX model (ultralytics export).
//!
//! A thin shell over [`ksi_onnx::segment::segment_session`]: predictions are written into each
//! image's annotation file as `source: model`, `review: pending`, with their score; human work
//! is kept unless `--overwrite` is given.

use std::path::PathBuf;

use anyhow::{Context, Result};
use ksi_core::Class;
use ksi_onnx::OnnxModel;
use ksi_onnx::segment::{MergeMode, segment_session};
use ksi_onnx::yolo::{ClassMap, YoloOptions, YoloSeg};

/// Arguments of `ksi segment`.
#[derive(clap::Args, Debug)]
pub struct SegmentArgs {
    /// Session folders to pre-label.
    #[arg(required = true)]
    pub sessions: Vec<PathBuf>,
    /// YOLO-seg ONNX model (ultralytics `export(format="onnx")`; class names from its metadata).
    #[arg(long)]
    pub model: PathBuf,
    /// Confidence threshold (ultralytics `conf`).
    #[arg(long, default_value_t = 0.25)]
    pub conf: f32,
    /// NMS IoU threshold (ultralytics `iou`).
    #[arg(long, default_value_t = 0.7)]
    pub iou: f32,
    /// Maximum detections per image (ultralytics `max_det`).
    #[arg(long, default_value_t = 300)]
    pub max_det: usize,
    /// Map the model's class names to the suite's: `model=suite,...`, `model=-` drops a class
    /// (e.g. `cordon=trunk,post=pole,grass=-`). Names not listed must be suite classes.
    #[arg(long, default_value = "")]
    pub class_map: String,
    /// Keep only these classes (comma-separated suite names, e.g. `trunk,building`).
    #[arg(long, value_delimiter = ',')]
    pub classes: Vec<String>,
    /// Class-agnostic NMS.
    #[arg(long)]
    pub agnostic: bool,
    /// Replace every existing instance instead of keeping human (and human-touched) ones.
    #[arg(long)]
    pub overwrite: bool,
}

/// Parses class names for `--classes`.
pub fn parse_classes(names: &[String]) -> Result<Option<Vec<Class>>> {
    if names.is_empty() {
        return Ok(None);
    }
    let mut out = Vec::new();
    for n in names {
        let c = Class::from_name(n.trim()).with_context(|| {
            format!("--classes: `{n}` is not a class (one of {})", Class::ALL.iter().map(|c| c.name()).collect::<Vec<_>>().join(", "))
        })?;
        out.push(c);
    }
    Ok(Some(out))
}

/// Runs `ksi segment`.
pub fn run(a: &SegmentArgs) -> Result<()> {
    let options = YoloOptions { conf: a.conf, iou: a.iou, max_det: a.max_det, classes: parse_classes(&a.classes)?, agnostic: a.agnostic };
    let map = ClassMap::parse(&a.class_map).map_err(|e| anyhow::anyhow!("--class-map: {e}"))?;
    let yolo = YoloSeg::load_with_map(&a.model, &map)?.with_options(options);
    let mode = if a.overwrite { MergeMode::Overwrite } else { MergeMode::Merge };
    eprintln!(
        "model {} ({} backend): classes {}",
        a.model.display(),
        OnnxModel::backend(),
        yolo.model_class_names()
            .iter()
            .zip(yolo.class_names())
            .map(|(m, c)| match c {
                Some(c) if c.name() == m => m.clone(),
                Some(c) => format!("{m}->{}", c.name()),
                None => format!("{m}->(dropped)"),
            })
            .collect::<Vec<_>>()
            .join(", ")
    );
    for s in &a.sessions {
        let r = segment_session(s, &yolo, mode, true).with_context(|| format!("segmenting {}", s.display()))?;
        println!(
            "{}: {} images, {} instances predicted, {} existing kept, {} replaced, {} not added (already labelled), {} detections with an empty mask at image size not written",
            s.display(),
            r.images,
            r.predicted,
            r.kept,
            r.replaced,
            r.duplicates,
            r.empty_masks
        );
    }
    Ok(())
}
