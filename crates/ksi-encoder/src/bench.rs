//! Benchmark of the whole per-image KSI step with the paper's encoder (a plain `Instant` loop,
//! median of `reps`; no criterion, so it also runs from the `ksi bench ksi` command).
//!
//! Synthetic input: a 1280 x 720 image with 20 trunk-like ellipse masks and 2000 uniform random
//! keypoints with random 128-D descriptors. Stages: resampling the 20 masks to 128 x 128,
//! encoding them in one ONNX batch through `ksi_onnx` (whichever backend this build selected,
//! tract by default, onnxruntime with `--features onnxruntime`), painting the instance raster,
//! assigning keypoints (2 px) and fusing. Each mask is encoded once. The candle forward pass of
//! the same encoder is timed for reference when the model is the built-in one.

use std::fmt;
use std::path::Path;

use ksi_core::Mask;
use ksi_semantic::{AssignOptions, EnrichOptions, InstanceRaster, MaskEncoder, assign_keypoints, downsample_area, enrich_float};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::{Autoencoder, AutoencoderConfig, EncoderError, ExportMetadata, OnnxMaskEncoder, Result, encoder_onnx};

/// Sizes of [`ksi_step`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct KsiStepSizes {
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Instance masks in the image.
    pub masks: usize,
    /// Keypoints.
    pub keypoints: usize,
    /// Timed repetitions (median reported).
    pub reps: usize,
}

impl Default for KsiStepSizes {
    fn default() -> Self {
        Self { width: 1280, height: 720, masks: 20, keypoints: 2000, reps: 21 }
    }
}

/// Medians of [`ksi_step`], milliseconds.
#[derive(Debug, Clone, PartialEq)]
pub struct KsiStepTimes {
    /// Sizes measured.
    pub sizes: KsiStepSizes,
    /// `ksi_onnx` backend.
    pub backend: &'static str,
    /// rayon threads.
    pub threads: usize,
    /// Encoder name.
    pub encoder: String,
    /// Embedding length.
    pub dim: usize,
    /// Keypoints that landed on a mask.
    pub on_mask: usize,
    /// Resampling the masks to 128 x 128.
    pub resample_ms: f64,
    /// Encoding the resampled masks in one ONNX batch.
    pub encode_onnx_ms: f64,
    /// The same with candle (built-in model only).
    pub encode_candle_ms: Option<f64>,
    /// Painting the instance raster.
    pub raster_ms: f64,
    /// Assignment (radius 2).
    pub assign_ms: f64,
    /// Fusion (add).
    pub fuse_ms: f64,
    /// The whole step: resample + encode + raster + assign + fuse.
    pub whole_ms: f64,
}

impl fmt::Display for KsiStepTimes {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = &self.sizes;
        writeln!(
            f,
            "KSI step: {}x{}, {} masks, {} keypoints ({} on a mask), D = {}, backend {}, {} threads, median of {}",
            s.width, s.height, s.masks, s.keypoints, self.on_mask, self.dim, self.backend, self.threads, s.reps
        )?;
        writeln!(f, "  encoder: {}", self.encoder)?;
        writeln!(f, "  resample {} masks to 128x128:    {:8.3} ms", s.masks, self.resample_ms)?;
        writeln!(f, "  encode {} masks (ONNX, 1 batch): {:8.3} ms", s.masks, self.encode_onnx_ms)?;
        if let Some(c) = self.encode_candle_ms {
            writeln!(f, "  encode {} masks (candle, ref.):  {:8.3} ms", s.masks, c)?;
        }
        writeln!(f, "  paint instance raster:           {:8.3} ms", self.raster_ms)?;
        writeln!(f, "  assignment (r = 2):              {:8.3} ms", self.assign_ms)?;
        writeln!(f, "  fusion (add):                    {:8.3} ms", self.fuse_ms)?;
        writeln!(f, "  assignment + fusion:             {:8.3} ms   (goal <= 2 ms)", self.assign_ms + self.fuse_ms)?;
        write!(f, "  whole KSI step:                  {:8.3} ms   (goal <= 40 ms)", self.whole_ms)
    }
}

/// Median wall time of `reps` runs of `f`, in milliseconds (ksi-semantic's benchmark timer).
fn median(reps: usize, f: impl FnMut()) -> f64 {
    ksi_semantic::bench::median(reps, f).as_secs_f64() * 1e3
}

fn paint(raster: &mut InstanceRaster, masks: &[Mask]) {
    for (k, m) in masks.iter().enumerate() {
        for (o, &v) in raster.as_raw_mut().iter_mut().zip(m.as_raw()) {
            if v != 0 {
                *o = k as u32 + 1;
            }
        }
    }
}

/// Times the KSI step with the encoder in `encoder` (an ONNX file), or with the paper's
/// architecture (D = 128) with seeded random weights when `None` (speed does not depend on the
/// weights).
pub fn ksi_step(encoder: Option<&Path>, sizes: KsiStepSizes) -> Result<KsiStepTimes> {
    if sizes.width == 0 || sizes.height == 0 || sizes.keypoints == 0 {
        return Err(EncoderError::Option { name: "sizes", message: format!("image and keypoint counts must be positive, got {sizes:?}") });
    }
    let (width, height) = (sizes.width, sizes.height);
    let model = Autoencoder::new(AutoencoderConfig::default(), 0)?;
    let (enc, builtin) = match encoder {
        Some(p) => (OnnxMaskEncoder::load(p)?, false),
        None => {
            (OnnxMaskEncoder::from_bytes(&encoder_onnx(&model, &ExportMetadata::default())?, "paper-architecture (random weights)")?, true)
        }
    };
    let dim = enc.dim();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let masks = ksi_semantic::bench::synthetic_masks(&mut rng, sizes.masks, width, height);
    let refs: Vec<&Mask> = masks.iter().collect();
    let kps = ksi_semantic::bench::random_keypoints(&mut rng, sizes.keypoints, width, height);
    let desc: Vec<f32> = (0..sizes.keypoints * dim).map(|_| rng.random::<f32>()).collect();
    let reps = sizes.reps.max(1);

    let mut first_err: Option<EncoderError> = None;
    let mut grids = Vec::new();
    let resample_ms = median(reps, || {
        let g: Vec<Vec<f32>> = refs.par_iter().map(|m| downsample_area(m, 128, 128).unwrap_or_default()).collect();
        grids = g.concat();
    });
    // Warm-up run (plans the batch shape once), and its error if any.
    let mut emb = enc.encode_grids(&grids)?;
    let encode_onnx_ms = median(reps, || match enc.encode_grids(&grids) {
        Ok(e) => emb = e,
        Err(e) => first_err = Some(e),
    });
    let encode_candle_ms = if builtin { Some(median(reps.min(5), || drop(model.embed(&grids)))) } else { None };
    let mut raster = InstanceRaster::empty(width, height);
    let raster_ms = median(reps, || {
        raster = InstanceRaster::empty(width, height);
        paint(&mut raster, &masks);
    });
    let mut a = Vec::new();
    let assign_ms = median(reps, || a = assign_keypoints(&raster, &kps, &AssignOptions::default()));
    let on_mask = a.iter().filter(|x| x.is_some()).count();
    let mut out = Vec::new();
    let fuse_ms = median(reps, || out = enrich_float(&desc, dim, &a, &emb, dim, &EnrichOptions::default()).unwrap_or_default());
    let whole_ms = median(reps, || {
        let e = match enc.encode_batch(&refs) {
            Ok(e) => e,
            Err(e) => {
                first_err = Some(EncoderError::Semantic(e));
                return;
            }
        };
        let mut r = InstanceRaster::empty(width, height);
        paint(&mut r, &masks);
        let a = assign_keypoints(&r, &kps, &AssignOptions::default());
        out = enrich_float(&desc, dim, &a, &e, dim, &EnrichOptions::default()).unwrap_or_default();
    });
    if let Some(e) = first_err {
        return Err(e);
    }
    if out.len() != sizes.keypoints * dim {
        return Err(EncoderError::Shape { what: "fused descriptors".into(), expected: sizes.keypoints * dim, got: out.len() });
    }
    Ok(KsiStepTimes {
        sizes,
        backend: ksi_onnx::OnnxModel::backend(),
        threads: rayon::current_num_threads(),
        encoder: enc.name(),
        dim,
        on_mask,
        resample_ms,
        encode_onnx_ms,
        encode_candle_ms,
        raster_ms,
        assign_ms,
        fuse_ms,
        whole_ms,
    })
}
