//! [`OnnxMaskEncoder`]: any ONNX mask encoder with the layout `[N, C, S, S]` float in,
//! `[N, D]` float out, run through `ksi_onnx::OnnxModel` (the suite's single inference path),
//! as a [`ksi_semantic::MaskEncoder`].
//!
//! Takes masks (and, for the image variant, the grey frame); the input variant comes from the
//! model's `ksi.input_variant` metadata (absent: the paper's full mask, `[N, 1, 128, 128]`),
//! and each mask is turned into the same input the trainer saw ([`crate::prepare_input`]; for
//! the full mask the area resampling [`ksi_semantic::downsample_area`]); all masks of a call go
//! through the network in one batch (in chunks of [`OnnxMaskEncoder::max_batch`]). A model exported from
//! PyTorch with that layout loads the same way as one written by `ksi train-encoder`; the
//! input may have any name when it is the only one (else it must be called `mask`), and the
//! output is `embedding` or the only one.

use std::collections::BTreeMap;
use std::path::Path;

use ksi_core::Mask;
use ksi_onnx::{OnnxModel, TensorInfo};
use ksi_semantic::{ENCODER_SIDE, MaskEncoder, SemanticError, downsample_area, downsample_area_cropped};

use crate::input::{GreyFrame, InputVariant, prepare_input};
use rayon::prelude::*;

use crate::export::{INPUT_NAME, OUTPUT_NAME};
use crate::{EncoderError, Result};

/// A mask encoder backed by an ONNX model.
#[derive(Debug)]
pub struct OnnxMaskEncoder {
    model: OnnxModel,
    label: String,
    input: String,
    output: String,
    dim: usize,
    /// `Some(b)` when the model's batch axis is fixed to `b`.
    fixed_batch: Option<usize>,
    max_batch: usize,
    variant: InputVariant,
}

fn shape_text(t: &TensorInfo) -> String {
    let dims: Vec<String> = t.shape.iter().map(|d| d.map_or("?".to_string(), |d| d.to_string())).collect();
    format!("[{}]", dims.join(", "))
}

impl OnnxMaskEncoder {
    /// Loads and checks a model file.
    pub fn load(path: &Path) -> Result<Self> {
        Self::from_model(OnnxModel::load(path)?, &path.display().to_string())
    }

    /// Loads and checks a model from bytes (`label` names it in errors).
    pub fn from_bytes(bytes: &[u8], label: &str) -> Result<Self> {
        Self::from_model(OnnxModel::from_bytes(bytes, label)?, label)
    }

    /// Checks the layout of an already loaded model (`label` names it in errors).
    pub fn from_model(model: OnnxModel, label: &str) -> Result<Self> {
        let label = label.to_string();
        let bad = |what: String| EncoderError::Model { model: label.clone(), message: what };
        let input: &TensorInfo = match model.inputs() {
            [one] => one,
            many => many.iter().find(|t| t.name == INPUT_NAME).ok_or_else(|| {
                bad(format!(
                    "{} inputs ({:?}) and none is called `{INPUT_NAME}`",
                    many.len(),
                    many.iter().map(|t| &t.name).collect::<Vec<_>>()
                ))
            })?,
        };
        let variant = match model.metadata().get("ksi.input_variant") {
            Some(v) => InputVariant::parse(v).map_err(|e| bad(format!("metadata ksi.input_variant: {e}")))?,
            None => InputVariant::FullMask,
        };
        let (s, c) = (variant.side(), variant.channels());
        let want = [None, Some(c), Some(s), Some(s)];
        let shape_ok = input.shape.len() == 4 && input.shape[1..].iter().zip(&want[1..]).all(|(d, w)| d.is_none() || d == w);
        if !shape_ok {
            return Err(bad(format!(
                "input `{}` has shape {}, expected [N, {c}, {s}, {s}] (input variant {})",
                input.name,
                shape_text(input),
                variant.name()
            )));
        }
        if input.elem != "f32" && !input.elem.to_lowercase().contains("float") {
            return Err(bad(format!("input `{}` is {}, expected f32", input.name, input.elem)));
        }
        let fixed_batch = input.shape[0];
        let output: &TensorInfo = match model.outputs() {
            [one] => one,
            many => many.iter().find(|t| t.name == OUTPUT_NAME).ok_or_else(|| {
                bad(format!(
                    "{} outputs ({:?}) and none is called `{OUTPUT_NAME}`",
                    many.len(),
                    many.iter().map(|t| &t.name).collect::<Vec<_>>()
                ))
            })?,
        };
        if output.shape.len() != 2 && !output.shape.is_empty() {
            return Err(bad(format!("output `{}` has shape {}, expected [N, D]", output.name, shape_text(output))));
        }
        let (input, output) = (input.name.clone(), output.name.clone());
        let mut enc = Self { model, label, input, output: output.clone(), dim: 0, fixed_batch, max_batch: 32, variant };
        // D from the declaration, else from one run on an empty mask.
        enc.dim = match enc.model.outputs().iter().find(|t| t.name == output).and_then(|t| t.shape.get(1).copied().flatten()) {
            Some(d) => d,
            None => {
                let n = fixed_batch.unwrap_or(1);
                enc.run_chunk(&vec![0f32; n * variant.input_len()], n, None)?.len() / n
            }
        };
        if enc.dim == 0 {
            return Err(EncoderError::Model { model: enc.label.clone(), message: format!("output `{output}` has embedding length 0") });
        }
        Ok(enc)
    }

    /// The underlying model.
    pub fn model(&self) -> &OnnxModel {
        &self.model
    }

    /// The model's `metadata_props`.
    pub fn metadata(&self) -> &BTreeMap<String, String> {
        self.model.metadata()
    }

    /// The input the model expects (from its `ksi.input_variant` metadata).
    pub fn input_variant(&self) -> InputVariant {
        self.variant
    }

    /// The fusion weight recorded by training (`ksi.fusion_weight`), if any. For identity
    /// encoders it is already applied in the graph (the output is the unit embedding times it).
    pub fn fusion_weight(&self) -> Option<f32> {
        self.metadata().get("ksi.fusion_weight").and_then(|v| v.parse().ok())
    }

    /// Largest batch sent in one run (default 32).
    pub fn max_batch(&self) -> usize {
        self.max_batch
    }

    /// Sets the largest batch sent in one run (at least 1).
    pub fn with_max_batch(mut self, b: usize) -> Self {
        self.max_batch = b.max(1);
        self
    }

    fn run_chunk(&self, grids: &[f32], n: usize, expect_dim: Option<usize>) -> Result<Vec<f32>> {
        let (s, c) = (self.variant.side(), self.variant.channels());
        let shape = [n, c, s, s];
        let out = self.model.run_f32(&[(&self.input, &shape, grids)])?;
        let (_, oshape, data) = out.into_iter().find(|(name, _, _)| *name == self.output).ok_or_else(|| EncoderError::Model {
            model: self.label.as_str().into(),
            message: format!("run gave no output `{}`", self.output),
        })?;
        let d = expect_dim.unwrap_or(data.len() / n.max(1));
        if oshape.first() != Some(&n) || data.len() != n * d || (oshape.len() == 2 && oshape[1] != d) {
            return Err(EncoderError::Model {
                model: self.label.as_str().into(),
                message: format!("output `{}` has shape {oshape:?} for a batch of {n}, expected [{n}, {d}]", self.output),
            });
        }
        Ok(data)
    }

    /// Embeddings of `n` ready-made inputs (row-major `n` x D): 128 x 128 coverage grids for
    /// the full mask, [`crate::prepare_input`] values for the other variants.
    pub fn encode_grids(&self, grids: &[f32]) -> Result<Vec<f32>> {
        let cells = self.variant.input_len();
        if !grids.len().is_multiple_of(cells) {
            return Err(EncoderError::Shape {
                what: format!("encoder inputs ({}): values, a multiple of {cells}", self.variant.name()),
                expected: cells,
                got: grids.len(),
            });
        }
        let n = grids.len() / cells;
        let mut out = Vec::with_capacity(n * self.dim);
        match self.fixed_batch {
            Some(b) => {
                // A fixed batch axis: pad the last chunk with empty masks and drop their rows.
                for chunk in grids.chunks(b * cells) {
                    let k = chunk.len() / cells;
                    let mut padded = chunk.to_vec();
                    padded.resize(b * cells, 0.0);
                    let e = self.run_chunk(&padded, b, Some(self.dim))?;
                    out.extend_from_slice(&e[..k * self.dim]);
                }
            }
            None => {
                for chunk in grids.chunks(self.max_batch * cells) {
                    out.extend(self.run_chunk(chunk, chunk.len() / cells, Some(self.dim))?);
                }
            }
        }
        Ok(out)
    }
}

fn to_semantic(name: String, e: EncoderError) -> SemanticError {
    match e {
        EncoderError::Semantic(s) => s,
        other => SemanticError::Encoder { encoder: name, message: other.to_string() },
    }
}

impl MaskEncoder for OnnxMaskEncoder {
    fn dim(&self) -> usize {
        self.dim
    }
    fn name(&self) -> String {
        format!("onnx({}, dim {}, {}, {})", self.label.as_str(), self.dim, self.variant.name(), OnnxModel::backend())
    }
    fn encode(&self, mask: &Mask) -> ksi_semantic::Result<Vec<f32>> {
        self.encode_batch(&[mask])
    }
    /// All masks resampled in parallel, then run through the network in batches.
    fn encode_batch(&self, masks: &[&Mask]) -> ksi_semantic::Result<Vec<f32>> {
        if masks.is_empty() {
            return Ok(Vec::new());
        }
        if self.variant != InputVariant::FullMask {
            let crops: Vec<ksi_core::CroppedMask> = masks.par_iter().map(|m| ksi_core::CroppedMask::from_mask(m)).collect();
            return self.encode_cropped_batch(&crops.iter().collect::<Vec<_>>());
        }
        let s = ENCODER_SIDE;
        let grids: Vec<Vec<f32>> = masks.par_iter().map(|m| downsample_area(m, s, s)).collect::<ksi_semantic::Result<_>>()?;
        self.encode_grids(&grids.concat()).map_err(|e| to_semantic(self.name(), e))
    }
    /// Like `encode_batch`, resampling only each mask's bounding box.
    fn encode_cropped_batch(&self, masks: &[&ksi_core::CroppedMask]) -> ksi_semantic::Result<Vec<f32>> {
        if masks.is_empty() {
            return Ok(Vec::new());
        }
        if self.variant != InputVariant::FullMask {
            return self.encode_cropped_batch_with_image(masks, None);
        }
        let s = ENCODER_SIDE;
        let grids: Vec<Vec<f32>> =
            masks.par_iter().map(|m| downsample_area_cropped(m, s, s).map(|(g, _)| g)).collect::<ksi_semantic::Result<_>>()?;
        self.encode_grids(&grids.concat()).map_err(|e| to_semantic(self.name(), e))
    }
    fn uses_image(&self) -> bool {
        self.variant.uses_image()
    }
    /// Every variant: the inputs built by [`crate::prepare_input`] (the image is needed by the
    /// mask-image-crop variant only), run in batches.
    fn encode_cropped_batch_with_image(
        &self,
        masks: &[&ksi_core::CroppedMask],
        image: Option<GreyFrame<'_>>,
    ) -> ksi_semantic::Result<Vec<f32>> {
        if masks.is_empty() {
            return Ok(Vec::new());
        }
        let inputs: Vec<Vec<f32>> = masks
            .par_iter()
            .map(|m| prepare_input(self.variant, m, image))
            .collect::<Result<_>>()
            .map_err(|e| to_semantic(self.name(), e))?;
        self.encode_grids(&inputs.concat()).map_err(|e| to_semantic(self.name(), e))
    }
}
