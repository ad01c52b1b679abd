//! COCO panoptic export (SemanticBLT is described as a panoptic dataset) and its validator.
//!
//! Layout, as `panopticapi` and detectron2's `load_coco_panoptic_json` expect:
//! - `panoptic.json`: `info`, `licenses`, `images` (as in the instance export), `categories`
//!   (`id`, `name`, `supercategory`, `isthing`, `color`) and one `annotations` record per image
//!   with `image_id`, `file_name` (the PNG) and `segments_info` (`id`, `category_id`, `area`,
//!   `bbox` xywh, `iscrowd`);
//! - `panoptic/<name>.png`: RGB, segment id = R + 256·G + 256²·B (panopticapi's `rgb2id`), 0 is
//!   void (unlabelled);
//! - `images/`: the images, as in the instance export.
//!
//! All six KSI classes are "things" (countable instances). A panoptic PNG holds one label per
//! pixel, so overlapping instances are resolved by `z_order` (higher in front, ties: later in
//! the file in front, as `ImageAnnotations::index_raster` does); `area` and `bbox` are those of
//! the visible part, and an instance hidden completely is left out (counted as skipped).
//!
//! Hand-written: the format is a JSON layout plus PNG encoding, written with serde_json and the
//! `image` crate; no Rust crate implements it.

use std::path::Path;

use image::{ImageBuffer, Rgb};
use serde::{Deserialize, Serialize};

use crate::coco::{self, CocoImage, ksi_categories};
use crate::common::{self, ExportInstance, ExportOptions, ExportSummary};
use crate::error::{DatasetError, Result};
use crate::output::Staging;
use crate::report::Report;

/// File name of the panoptic JSON inside the export folder.
pub const PANOPTIC_FILE: &str = "panoptic.json";
/// Folder of the panoptic PNGs inside the export folder.
pub const PANOPTIC_DIR: &str = "panoptic";

/// A COCO panoptic dataset file.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PanopticDataset {
    /// Free-form dataset information.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub info: Option<serde_json::Value>,
    /// Licences.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub licenses: Option<Vec<serde_json::Value>>,
    /// Images.
    pub images: Vec<CocoImage>,
    /// One record per image.
    pub annotations: Vec<PanopticAnnotation>,
    /// Categories.
    pub categories: Vec<PanopticCategory>,
}

/// The segments of one image.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PanopticAnnotation {
    /// Image id.
    pub image_id: u64,
    /// PNG name inside `panoptic/`.
    pub file_name: String,
    /// Segments, in id order.
    pub segments_info: Vec<SegmentInfo>,
}

/// One segment of a panoptic PNG.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SegmentInfo {
    /// Segment id as encoded in the PNG (>= 1).
    pub id: u32,
    /// Category id.
    pub category_id: u64,
    /// Visible pixels.
    pub area: u64,
    /// Bounding box of the visible pixels, `[x, y, w, h]` in pixel edges.
    pub bbox: [f64; 4],
    /// 0 for every instance KSI writes.
    #[serde(default)]
    pub iscrowd: u8,
    /// KSI track id of the instance, when it has one (an extension; readers ignore it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub track_id: Option<u64>,
}

/// A panoptic category.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PanopticCategory {
    /// 1-based id (the same ids as the instance export).
    pub id: u64,
    /// Class name.
    pub name: String,
    /// Super-category.
    #[serde(default)]
    pub supercategory: String,
    /// 1 for things (instances), 0 for stuff.
    pub isthing: u8,
    /// Display colour.
    pub color: [u8; 3],
}

/// panopticapi's `id2rgb`.
pub fn id_to_rgb(id: u32) -> [u8; 3] {
    [(id & 0xff) as u8, ((id >> 8) & 0xff) as u8, ((id >> 16) & 0xff) as u8]
}

/// panopticapi's `rgb2id`.
pub fn rgb_to_id(rgb: [u8; 3]) -> u32 {
    u32::from(rgb[0]) + 256 * u32::from(rgb[1]) + 65536 * u32::from(rgb[2])
}

/// The six KSI classes as panoptic categories (all things).
pub fn panoptic_categories() -> Vec<PanopticCategory> {
    ksi_categories()
        .into_iter()
        .zip(ksi_core::Class::ALL)
        .map(|(c, class)| PanopticCategory {
            id: c.id,
            name: c.name,
            supercategory: c.supercategory.unwrap_or_default(),
            isthing: 1,
            color: class.colour(),
        })
        .collect()
}

/// Paints `instances` into one id raster (id k+1 for instance k, 0 void), front-most by z-order,
/// and returns the raster with the visible pixel count and bbox `[x0, y0, x1, y1)` per instance.
pub(crate) fn paint(instances: &[ExportInstance], width: u32, height: u32) -> (Vec<u32>, Vec<(u64, [u32; 4])>) {
    let mut ids = vec![0u32; width as usize * height as usize];
    let mut order: Vec<usize> = (0..instances.len()).collect();
    order.sort_by_key(|&k| instances[k].z_order); // stable: ties keep file order, later in front
    for k in order {
        for (o, &v) in ids.iter_mut().zip(instances[k].mask.as_raw()) {
            if v != 0 {
                *o = k as u32 + 1;
            }
        }
    }
    let mut stats = vec![(0u64, [u32::MAX, u32::MAX, 0, 0]); instances.len()];
    for (i, &id) in ids.iter().enumerate() {
        if id == 0 {
            continue;
        }
        let (x, y) = ((i % width as usize) as u32, (i / width as usize) as u32);
        let s = &mut stats[id as usize - 1];
        s.0 += 1;
        s.1[0] = s.1[0].min(x);
        s.1[1] = s.1[1].min(y);
        s.1[2] = s.1[2].max(x + 1);
        s.1[3] = s.1[3].max(y + 1);
    }
    (ids, stats)
}

/// Exports `sessions` as one COCO panoptic dataset into `out` (`panoptic.json`, `panoptic/`,
/// `images/`), written beside `out`, validated with [`validate_panoptic`] and then moved into
/// place (as the other exporters). Crowd instances keep `iscrowd: 1`.
pub fn export_panoptic(sessions: &[&Path], out_final: &Path, opts: &ExportOptions) -> Result<ExportSummary> {
    let mut summary =
        ExportSummary { format: "panoptic".into(), out: out_final.to_path_buf(), worst_polygon_iou: 1.0, ..Default::default() };
    let frames = common::gather(sessions, opts, &mut summary)?;
    let staging = Staging::begin(out_final, opts.overwrite)?;
    let out = staging.dir().to_path_buf();
    let png_dir = out.join(PANOPTIC_DIR);
    std::fs::create_dir_all(&png_dir).map_err(|e| DatasetError::io(&png_dir, e))?;
    let mut images = Vec::new();
    let mut annotations = Vec::new();
    for (k, f) in frames.iter().enumerate() {
        let image_id = k as u64 + 1;
        let file_name = format!("{}.{}", f.name, f.ext);
        common::place_file(&f.src, &out.join("images").join(&file_name), opts.link)?;
        let (ids, stats) = paint(&f.instances, f.width, f.height);
        // Renumber the visible segments 1..=n so ids stay small and contiguous.
        let mut renumber = vec![0u32; f.instances.len() + 1];
        let mut segments = Vec::new();
        for (j, (inst, (area, b))) in f.instances.iter().zip(&stats).enumerate() {
            if *area == 0 {
                summary.skipped_instances += 1;
                continue;
            }
            let id = segments.len() as u32 + 1;
            renumber[j + 1] = id;
            segments.push(SegmentInfo {
                id,
                category_id: inst.class.index() as u64 + 1,
                area: *area,
                bbox: [f64::from(b[0]), f64::from(b[1]), f64::from(b[2] - b[0]), f64::from(b[3] - b[1])],
                iscrowd: u8::from(inst.iscrowd),
                track_id: inst.track_id,
            });
            summary.per_class[inst.class.index()] += 1;
            summary.instances += 1;
        }
        let mut rgb = Vec::with_capacity(ids.len() * 3);
        for &id in &ids {
            rgb.extend_from_slice(&id_to_rgb(renumber[id as usize]));
        }
        let png_name = format!("{}.png", f.name);
        let img: ImageBuffer<Rgb<u8>, Vec<u8>> = ImageBuffer::from_raw(f.width, f.height, rgb).expect("buffer length is width*height*3");
        let mut bytes = Vec::new();
        img.write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Png).map_err(|e| DatasetError::Invalid {
            path: png_dir.join(&png_name),
            record: "panoptic PNG".into(),
            message: e.to_string(),
        })?;
        ksi_core::io::write_atomic(&png_dir.join(&png_name), &bytes)?;
        images.push(coco::coco_image(f, image_id, file_name));
        annotations.push(PanopticAnnotation { image_id, file_name: png_name, segments_info: segments });
    }
    summary.images = images.len();
    let ds = PanopticDataset {
        info: Some(common::coco_info("KSI vineyard panoptic segmentation (six thing classes)")),
        licenses: Some(common::coco_licenses()),
        images,
        annotations,
        categories: panoptic_categories(),
    };
    let bytes = serde_json::to_vec(&ds).map_err(|e| DatasetError::json(out.join(PANOPTIC_FILE), &e))?;
    ksi_core::io::write_atomic(&out.join(PANOPTIC_FILE), &bytes)?;
    let report = validate_panoptic(&out.join(PANOPTIC_FILE))?;
    if !report.is_ok() {
        return Err(DatasetError::InvalidOutput { out: out_final.to_path_buf(), report: staging.rename_in(&report.to_string()) });
    }
    summary.validation = Some(report);
    staging.commit()?;
    Ok(summary)
}

/// Checks a panoptic export: every PNG exists with the image's size, every declared segment is in
/// its PNG with the declared area and bbox, no PNG holds an undeclared id, ids are unique per image,
/// categories exist, `file_name`s stay inside the folder.
pub fn validate_panoptic(json: &Path) -> Result<Report> {
    let bytes = std::fs::read(json).map_err(|e| DatasetError::io(json, e))?;
    let ds: PanopticDataset = serde_json::from_slice(&bytes).map_err(|e| DatasetError::json(json, &e))?;
    let dir = json.parent().unwrap_or(Path::new("."));
    let jname = json.file_name().and_then(|n| n.to_str()).unwrap_or(PANOPTIC_FILE).to_string();
    let mut report = Report::new("panoptic");
    let cats: std::collections::HashMap<u64, &PanopticCategory> = ds.categories.iter().map(|c| (c.id, c)).collect();
    let images: std::collections::HashMap<u64, &CocoImage> = ds.images.iter().map(|i| (i.id, i)).collect();
    report.images = ds.images.len();
    for (a_idx, ann) in ds.annotations.iter().enumerate() {
        let loc = format!("{jname}: annotations[{a_idx}] (image_id {})", ann.image_id);
        let Some(img) = images.get(&ann.image_id) else {
            report.problem(&loc, "image_id is not in images");
            continue;
        };
        if let Err(m) = common::check_relative(&ann.file_name) {
            report.problem(&loc, format!("file_name: {m}"));
            continue;
        }
        if ann.segments_info.is_empty() {
            report.background_images += 1;
        }
        let png = dir.join(PANOPTIC_DIR).join(&ann.file_name);
        let (w, h) = match common::checked_size(&png, &loc) {
            Ok(s) => s,
            Err(e) => {
                report.problem(&loc, e.to_string());
                continue;
            }
        };
        if (w, h) != (img.width, img.height) {
            report.problem(&loc, format!("{} is {w}x{h} but the image is {}x{}", ann.file_name, img.width, img.height));
            continue;
        }
        let decoded = match image::open(&png) {
            Ok(i) => i.to_rgb8(),
            Err(e) => {
                report.problem(&loc, format!("{}: {e}", png.display()));
                continue;
            }
        };
        let mut found: std::collections::HashMap<u32, (u64, [u32; 4])> = std::collections::HashMap::new();
        for (x, y, p) in decoded.enumerate_pixels() {
            let id = rgb_to_id(p.0);
            if id == 0 {
                continue;
            }
            let e = found.entry(id).or_insert((0, [u32::MAX, u32::MAX, 0, 0]));
            e.0 += 1;
            e.1 = [e.1[0].min(x), e.1[1].min(y), e.1[2].max(x + 1), e.1[3].max(y + 1)];
        }
        let mut seen = std::collections::HashSet::new();
        for (s_idx, seg) in ann.segments_info.iter().enumerate() {
            let sloc = format!("{loc}: segments_info[{s_idx}] (id {})", seg.id);
            report.annotations += 1;
            if seg.id == 0 {
                report.problem(&sloc, "segment id 0 is reserved for void");
            }
            if !seen.insert(seg.id) {
                report.problem(&sloc, "duplicate segment id");
            }
            match cats.get(&seg.category_id) {
                None => report.problem(&sloc, format!("category_id {} is not in categories", seg.category_id)),
                Some(c) => *report.per_class.entry(c.name.clone()).or_default() += 1,
            }
            match found.get(&seg.id) {
                None => report.problem(&sloc, "segment id does not occur in the PNG"),
                Some((area, b)) => {
                    if *area != seg.area {
                        report.problem(&sloc, format!("area {} but the PNG has {area} pixels", seg.area));
                    }
                    let want = [f64::from(b[0]), f64::from(b[1]), f64::from(b[2] - b[0]), f64::from(b[3] - b[1])];
                    if want.iter().zip(&seg.bbox).any(|(a, b)| (a - b).abs() > 1e-6) {
                        report.problem(&sloc, format!("bbox {:?} but the PNG's segment spans {want:?}", seg.bbox));
                    }
                }
            }
        }
        let mut undeclared: Vec<u32> = found.keys().filter(|id| !seen.contains(id)).copied().collect();
        undeclared.sort_unstable();
        if !undeclared.is_empty() {
            report.problem(&loc, format!("PNG holds segment ids not in segments_info: {undeclared:?}"));
        }
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    use ksi_core::{Class, Mask};

    use super::*;

    fn square(w: u32, h: u32, x0: u32, y0: u32, s: u32) -> Mask {
        let mut m = Mask::new(w, h);
        for y in y0..y0 + s {
            for x in x0..x0 + s {
                m.set(i64::from(x), i64::from(y), true);
            }
        }
        m
    }

    #[test]
    fn ids_round_trip_through_rgb() {
        for id in [0u32, 1, 255, 256, 65535, 65536, 0xff_ffff] {
            assert_eq!(rgb_to_id(id_to_rgb(id)), id);
        }
        assert_eq!(id_to_rgb(258), [2, 1, 0]);
    }

    #[test]
    fn front_most_instance_wins_overlaps() {
        let (w, h) = (10, 10);
        let back = ExportInstance {
            class: Class::Building,
            track_id: None,
            mask: square(w, h, 0, 0, 6),
            z_order: 0,
            iscrowd: false,
            polygons: Vec::new(),
        };
        let front = ExportInstance {
            class: Class::Trunk,
            track_id: Some(3),
            mask: square(w, h, 4, 4, 4),
            z_order: 5,
            iscrowd: false,
            polygons: Vec::new(),
        };
        let hidden = ExportInstance {
            class: Class::Pole,
            track_id: None,
            mask: square(w, h, 5, 5, 2),
            z_order: 1,
            iscrowd: false,
            polygons: Vec::new(),
        };
        let (ids, stats) = paint(&[front, back, hidden], w, h);
        assert_eq!(ids[5 * 10 + 5], 1, "front (z 5) covers the overlap");
        assert_eq!(ids[0], 2);
        assert_eq!(ids[9 * 10 + 9], 0, "void");
        assert_eq!(stats[0], (16, [4, 4, 8, 8]));
        assert_eq!(stats[1].0, 36 - 4, "back loses the 2x2 overlap");
        assert_eq!(stats[2].0, 0, "fully hidden");
    }
}
