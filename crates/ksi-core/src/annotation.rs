//! Per-image annotations: instances with class, track id, mask, provenance and review status.
//!
//! One file per image, `annotations/<image-stem>.json`, validated against
//! `schemas/annotations.schema.json`.

use std::collections::HashSet;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::classes::Class;
use crate::error::{CoreError, Result};
use crate::mask::{CocoRle, CroppedMask, Mask, Polygon, rasterize_polygons};
use crate::schema::{SchemaKind, load};

/// Review status of a whole image (the annotator's todo list).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ImageStatus {
    /// Not labelled yet.
    #[default]
    Todo,
    /// Labelled, not reviewed.
    Annotated,
    /// Labelled and reviewed.
    Reviewed,
    /// Excluded from the dataset.
    Rejected,
}

/// Where an instance came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Source {
    /// Drawn by a person.
    Manual,
    /// Predicted by a segmentation model.
    Model,
    /// Carried over from a neighbouring frame.
    Propagated,
    /// Exact ground truth of the simulator.
    Synthetic,
    /// Imported from another dataset format.
    Import,
}

/// Review state of one instance.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Review {
    /// Not looked at by a person.
    #[default]
    Pending,
    /// Accepted by a person (or exact by construction).
    Accepted,
    /// Rejected by a person.
    Rejected,
}

fn is_false(b: &bool) -> bool {
    !*b
}
fn is_zero(v: &i32) -> bool {
    *v == 0
}

/// One object instance in an image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Instance {
    /// Unique (>= 1) within the image.
    pub id: u32,
    /// Object class.
    pub class: Class,
    /// Stable identity of the physical object across frames and months.
    #[serde(default)]
    pub track_id: Option<u64>,
    /// Provenance.
    pub source: Source,
    /// Review state.
    #[serde(default)]
    pub review: Review,
    /// Model confidence, for `source: model`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub score: Option<f32>,
    /// The box the model predicted, `[x, y, w, h]` in image pixels (`source: model`; the
    /// mask's own box is `bbox`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model_box: Option<[f64; 4]>,
    /// Draw order: higher is in front.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub z_order: i32,
    /// Protected from edits in the annotator.
    #[serde(default, skip_serializing_if = "is_false")]
    pub locked: bool,
    /// Hidden in the annotator.
    #[serde(default, skip_serializing_if = "is_false")]
    pub hidden: bool,
    /// A crowd region (COCO `iscrowd: 1`): several objects under one mask, exported back as crowd.
    #[serde(default, skip_serializing_if = "is_false")]
    pub iscrowd: bool,
    /// `[x, y, w, h]` of the mask.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bbox: Option<[f64; 4]>,
    /// Mask pixel count.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub area: Option<u64>,
    /// Mask as COCO compressed RLE (authoritative when present).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rle: Option<CocoRle>,
    /// Mask as polygons with holes.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub polygons: Vec<Polygon>,
}

impl Instance {
    /// An instance from a raster mask; fills RLE, bbox and area.
    pub fn from_mask(id: u32, class: Class, track_id: Option<u64>, source: Source, mask: &Mask) -> Self {
        Self {
            id,
            class,
            track_id,
            source,
            review: Review::Pending,
            score: None,
            model_box: None,
            z_order: 0,
            locked: false,
            hidden: false,
            iscrowd: false,
            bbox: mask.bbox(),
            area: Some(mask.area()),
            rle: Some(mask.to_rle()),
            polygons: Vec::new(),
        }
    }

    /// The instance's raster mask (RLE if present, else the polygons filled).
    pub fn mask(&self, width: u32, height: u32) -> Result<Mask> {
        match self.rle_of(width, height)? {
            Some(rle) => rle.decode().map_err(|e| CoreError::Mask(format!("instance {}: {e}", self.id))),
            None => Ok(rasterize_polygons(&self.polygons, width, height)),
        }
    }

    /// The RLE, checked to be of a `width` x `height` image.
    fn rle_of(&self, width: u32, height: u32) -> Result<Option<&CocoRle>> {
        match &self.rle {
            Some(rle) if rle.size != [height, width] => Err(CoreError::Mask(format!(
                "instance {}: RLE size [{}, {}] but the image is {width}x{height}",
                self.id, rle.size[0], rle.size[1]
            ))),
            other => Ok(other.as_ref()),
        }
    }

    /// The instance's mask decoded into its bounding box only (same pixels as
    /// [`mask`](Self::mask)); RLE never touches the full frame.
    pub fn mask_cropped(&self, width: u32, height: u32) -> Result<CroppedMask> {
        match self.rle_of(width, height)? {
            Some(rle) => rle.decode_cropped().map_err(|e| CoreError::Mask(format!("instance {}: {e}", self.id))),
            None => Ok(CroppedMask::from_polygons(&self.polygons, width, height)),
        }
    }
}

/// A model detection whose mask is empty at the image's size (a tiny mask lost when scaled
/// back from the letterbox; ultralytics keeps such detections with their box). Kept with its
/// box and score so a person sees it, but it is not an instance: it has no pixels, so no export
/// writes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EmptyDetection {
    /// Predicted class.
    pub class: Class,
    /// Model confidence.
    pub score: f32,
    /// The model's box, `[x, y, w, h]` in image pixels.
    pub model_box: [f64; 4],
}

/// All annotations of one image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImageAnnotations {
    /// Always `ksi-annotations`.
    pub format: String,
    /// Format version (1).
    pub version: u32,
    /// Image path relative to the session folder.
    pub image: String,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Review status of the image.
    pub status: ImageStatus,
    /// Instances, in no particular order (see `z_order`).
    pub instances: Vec<Instance>,
    /// The model's detections with an empty mask, from the last pre-labelling (not instances).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub empty_detections: Vec<EmptyDetection>,
}

impl ImageAnnotations {
    /// An empty annotation file for an image.
    pub fn new(image: impl Into<String>, width: u32, height: u32) -> Self {
        Self {
            format: "ksi-annotations".into(),
            version: 1,
            image: image.into(),
            width,
            height,
            status: ImageStatus::Todo,
            instances: Vec::new(),
            empty_detections: Vec::new(),
        }
    }

    /// Reads and validates a file (schema, then consistency: unique ids, mask sizes).
    pub fn read(path: &Path) -> Result<Self> {
        let bytes = crate::io::read(path)?;
        let a: ImageAnnotations = load(SchemaKind::Annotations, &bytes, path)?;
        a.check(path)?;
        Ok(a)
    }

    /// Consistency checks the schema cannot express; `path` names the file in errors.
    pub fn check(&self, path: &Path) -> Result<()> {
        let mut ids = HashSet::new();
        for (k, inst) in self.instances.iter().enumerate() {
            if !ids.insert(inst.id) {
                return Err(CoreError::invalid(path, format!("instances[{k}]: duplicate instance id {}", inst.id)));
            }
            if let Some(rle) = &inst.rle {
                if rle.size != [self.height, self.width] {
                    return Err(CoreError::invalid(
                        path,
                        format!(
                            "instances[{k}].rle.size: [{}, {}] but the image is {}x{} (size is [height, width])",
                            rle.size[0], rle.size[1], self.width, self.height
                        ),
                    ));
                }
                // The runs alone give the area and prove the string decodes; no raster needed.
                let rle_area = rle.area().map_err(|e| CoreError::invalid(path, format!("instances[{k}].rle.counts: {e}")))?;
                if let Some(area) = inst.area
                    && area != rle_area
                {
                    return Err(CoreError::invalid(path, format!("instances[{k}].area: {area} but the mask has {rle_area} pixels")));
                }
            }
        }
        Ok(())
    }

    /// Writes the file atomically.
    pub fn write(&self, path: &Path) -> Result<()> {
        crate::io::write_json_atomic(path, self)
    }

    /// Instance-id raster: each pixel holds the index+1 (into `instances`) of the front-most
    /// instance covering it (highest `z_order`, later instances win ties), 0 for none.
    pub fn index_raster(&self) -> Result<Vec<u32>> {
        self.index_raster_of(&self.masks_cropped()?)
    }

    /// Every instance's mask, in file order, each decoded into its bounding box.
    pub fn masks_cropped(&self) -> Result<Vec<CroppedMask>> {
        self.instances.iter().map(|inst| inst.mask_cropped(self.width, self.height)).collect()
    }

    /// [`index_raster`](Self::index_raster) from masks already decoded by
    /// [`masks_cropped`](Self::masks_cropped) (so callers that need the masks too decode once).
    pub fn index_raster_of(&self, masks: &[CroppedMask]) -> Result<Vec<u32>> {
        let (w, h) = (self.width, self.height);
        if masks.len() != self.instances.len() {
            return Err(CoreError::Mask(format!("{} masks for {} instances of {}", masks.len(), self.instances.len(), self.image)));
        }
        let mut out = vec![0u32; w as usize * h as usize];
        let mut order: Vec<usize> = (0..self.instances.len()).collect();
        order.sort_by_key(|&i| self.instances[i].z_order);
        for i in order {
            let m = &masks[i];
            if (m.full_width, m.full_height) != (w, h) {
                return Err(CoreError::Mask(format!(
                    "instance {} of {}: mask of a {}x{} image, the image is {w}x{h}",
                    self.instances[i].id, self.image, m.full_width, m.full_height
                )));
            }
            m.paint(&mut out, i as u32 + 1);
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> ImageAnnotations {
        let mut m = Mask::new(10, 8);
        for r in 2..6 {
            for c in 3..5 {
                m.set(c, r, true);
            }
        }
        let mut a = ImageAnnotations::new("images/000000.png", 10, 8);
        a.instances.push(Instance::from_mask(1, Class::Trunk, Some(42), Source::Synthetic, &m));
        a.instances.push(Instance {
            polygons: vec![Polygon { outer: vec![[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]], holes: vec![] }],
            rle: None,
            ..Instance::from_mask(2, Class::Pole, None, Source::Manual, &Mask::new(10, 8))
        });
        a.instances[1].area = None;
        a.instances[0].score = Some(0.5);
        a.instances[0].model_box = Some([2.5, 1.5, 2.0, 4.5]);
        a.empty_detections.push(EmptyDetection { class: Class::Pipe, score: 0.3, model_box: [1.0, 1.0, 0.5, 0.25] });
        a.status = ImageStatus::Annotated;
        a
    }

    #[test]
    fn write_read_round_trip() {
        let dir = tempfile::tempdir().expect("tmp");
        let p = dir.path().join("a.json");
        let a = sample();
        a.write(&p).expect("write");
        let b = ImageAnnotations::read(&p).expect("read");
        assert_eq!(a, b);
        assert_eq!(b.instances[0].mask(10, 8).expect("mask").area(), 8);
        let raster = b.index_raster().expect("raster");
        assert_eq!(raster[3 * 10 + 3], 1);
    }

    #[test]
    fn unknown_class_and_duplicate_id_are_named() {
        let dir = tempfile::tempdir().expect("tmp");
        let p = dir.path().join("a.json");
        let mut v = serde_json::to_value(sample()).expect("json");
        v["instances"][0]["class"] = "tree".into();
        std::fs::write(&p, serde_json::to_vec(&v).expect("ser")).expect("w");
        let e = ImageAnnotations::read(&p).expect_err("unknown class").to_string();
        assert!(e.contains("/instances/0/class"), "{e}");

        let mut a = sample();
        a.instances[1].id = 1;
        a.write(&p).expect("write");
        let e = ImageAnnotations::read(&p).expect_err("dup").to_string();
        assert!(e.contains("duplicate instance id 1"), "{e}");
    }

    #[test]
    fn wrong_rle_size_is_named() {
        let dir = tempfile::tempdir().expect("tmp");
        let p = dir.path().join("a.json");
        let mut a = sample();
        a.width = 12;
        a.write(&p).expect("write");
        let e = ImageAnnotations::read(&p).expect_err("size").to_string();
        assert!(e.contains("instances[0].rle.size"), "{e}");
    }
}
