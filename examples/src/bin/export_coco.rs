//! A session as a COCO instance-segmentation dataset (ksi-dataset), validated.
//!
//! In: a tiny synthetic March session (made here). Out: `OUT/coco/annotations.json` and
//! `OUT/coco/images/`; prints the export summary and the validator's report (the rules
//! pycocotools applies, stricter).

use ksi_dataset::{ExportOptions, export_coco, validate_coco};
use ksi_sim::Month;

fn main() -> anyhow::Result<()> {
    let out = ksi_examples::out_dir("export_coco");
    let sessions = ksi_examples::tiny_world(&out.join("world"), &[Month::March], 3, 0.5)?;
    let dataset = out.join("coco");
    let summary = export_coco(&[sessions[0].as_path()], &dataset, &ExportOptions::default())?;
    println!(
        "exported {} images, {} instances ({} as polygons) to {}",
        summary.images,
        summary.instances,
        summary.polygons,
        dataset.display()
    );
    let report = validate_coco(&dataset.join(ksi_dataset::coco::COCO_FILE))?;
    println!("{report}");
    anyhow::ensure!(report.is_ok(), "the exported dataset does not validate");
    Ok(())
}
