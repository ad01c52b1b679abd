//! Model pre-labelling: the [`PreLabeler`] trait the annotator calls to fill a frame with model
//! predictions (`source: model`, with scores, review pending, editable like any instance), and
//! [`YoloPreLabeler`], the YOLO-seg ONNX segmenter of `ksi-onnx` behind it
//! (`ksi-annotate --model yolo-seg.onnx <session>`).

use std::path::Path;

use image::RgbImage;
use ksi_core::{Class, Mask};
use ksi_onnx::yolo::YoloSeg;

/// One predicted instance.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    /// Predicted class.
    pub class: Class,
    /// Confidence in `[0, 1]`.
    pub score: f32,
    /// Mask, the size of the image (empty when the model's mask vanished at that size: such a
    /// prediction is kept as an empty detection with its box, not added as an instance).
    pub mask: Mask,
    /// The model's box, `[x, y, w, h]` in image pixels (`None` for a labeler without boxes).
    pub model_box: Option<[f64; 4]>,
}

impl Prediction {
    /// The prediction as a new instance `id`: `source: model`, review pending, with its score.
    pub fn into_instance(self, id: u32) -> ksi_core::Instance {
        let mut inst = ksi_core::Instance::from_mask(id, self.class, None, ksi_core::annotation::Source::Model, &self.mask);
        inst.score = Some(self.score);
        inst.model_box = self.model_box;
        inst
    }
}

/// A segmentation model that proposes instances for a frame.
pub trait PreLabeler: Send {
    /// Short name shown in the menu (e.g. the model file).
    fn name(&self) -> String;
    /// Predictions for `image`; an error message when the model fails.
    fn predict(&mut self, image: &RgbImage) -> Result<Vec<Prediction>, String>;
}

/// The YOLO-seg ONNX segmenter ([`ksi_onnx::yolo::YoloSeg`]) as a [`PreLabeler`].
pub struct YoloPreLabeler {
    model: YoloSeg,
    name: String,
}

impl YoloPreLabeler {
    /// Loads a YOLO-seg ONNX model (ultralytics export whose `names` are the suite's classes).
    /// The error names the file.
    pub fn load(path: &Path) -> Result<Self, String> {
        Self::load_with_map(path, &ksi_onnx::yolo::ClassMap::default())
    }

    /// Loads a YOLO-seg ONNX model whose class names are mapped through `map` (the error names
    /// the file and every unmapped class).
    pub fn load_with_map(path: &Path, map: &ksi_onnx::yolo::ClassMap) -> Result<Self, String> {
        let model = YoloSeg::load_with_map(path, map).map_err(|e| format!("{}: {e}", path.display()))?;
        Ok(Self::from_model(model, path.file_name().map_or_else(|| path.display().to_string(), |n| n.to_string_lossy().into_owned())))
    }

    /// The model's own class names (its `names` metadata), to build a class map for it.
    pub fn model_class_names(path: &Path) -> Result<Vec<String>, String> {
        let m = ksi_onnx::OnnxModel::load(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let text = m.metadata().get("names").ok_or_else(|| format!("{}: no `names` metadata", path.display()))?;
        let names = ksi_onnx::yolo::parse_names(text).map_err(|e| format!("{}: names: {e}", path.display()))?;
        Ok(names.into_iter().map(|(_, n)| n).collect())
    }

    /// Wraps an already loaded model.
    pub fn from_model(model: YoloSeg, name: String) -> Self {
        Self { model, name }
    }
}

impl PreLabeler for YoloPreLabeler {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn predict(&mut self, image: &RgbImage) -> Result<Vec<Prediction>, String> {
        let dets = self.model.predict(image).map_err(|e| format!("{}: {e}", self.name))?;
        Ok(dets
            .into_iter()
            .map(|d| {
                let b = d.bbox.map(f64::from);
                Prediction { class: d.class, score: d.score, mask: d.mask, model_box: Some([b[0], b[1], b[2] - b[0], b[3] - b[1]]) }
            })
            .collect())
    }
}
