//! [`Extractor`]: one image (+ masks) -> keypoints, plain and KSI descriptors, instance labels.

use std::sync::Arc;

use image::buffer::ConvertBuffer;
use image::{GrayImage, RgbImage};
use ksi_core::{Class, CroppedMask, ImageAnnotations};
use ksi_features::{DType, Descriptors, Keypoint};
use ksi_onnx::extractor::OnnxExtractor;
use ksi_semantic::{
    AssignOptions, BinaryFusion, EnrichOptions, InstanceRaster, Overlap, RandomProjectionEncoder, SemanticImage, SignCode,
    assign_keypoints, l2_normalize,
};

use crate::{ExtractError, ExtractOptions, FeatureKind, Result, input};

/// Keypoints with their raw descriptors, before any normalisation or KSI.
#[derive(Debug, Clone)]
pub struct LocalFeatures {
    /// Keypoints (input-image pixels, OpenCV centres).
    pub keypoints: Vec<Keypoint>,
    /// Raw descriptors, row k for keypoint k.
    pub raw: Descriptors,
}

/// One image's features, as the map stores them and the localiser matches them.
#[derive(Debug, Clone)]
pub struct ImageFeatures {
    /// Keypoints (input-image pixels, OpenCV centres).
    pub keypoints: Vec<Keypoint>,
    /// Plain descriptors (float rows L2-normalised; binary rows raw).
    pub plain: Descriptors,
    /// KSI descriptors of the same rows, when KSI is on.
    pub enriched: Option<Descriptors>,
    /// The instance (class, track id) each keypoint lies on, over all classes.
    pub labels: Vec<Option<(Class, Option<u64>)>>,
}

impl ImageFeatures {
    /// The plain or enriched descriptors (`None` if enriched ones were not computed).
    pub fn descriptors(&self, enriched: bool) -> Option<&Descriptors> {
        if enriched { self.enriched.as_ref() } else { Some(&self.plain) }
    }
}

/// How raw descriptors are fused with the mask embeddings: float rows with
/// `ksi_semantic::enrich_float`, binary rows with a sign code.
#[derive(Debug, Clone, Copy)]
pub enum KsiFusion<'a> {
    /// `L2(KN(d) + a SN(e))` or concatenation.
    Float(EnrichOptions),
    /// `d XOR code(e)` or `[d, code(e)]`.
    Binary(&'a SignCode, BinaryFusion),
}

/// The plain descriptors of raw ones: float rows L2-normalised (ratio test and MNN are
/// unchanged by a common scale; this removes per-keypoint norm differences), binary rows as
/// they are.
pub fn plain_descriptors(raw: &Descriptors) -> Descriptors {
    match raw.as_f32() {
        Some(v) => {
            let mut unit = v.to_vec();
            unit.chunks_exact_mut(raw.dim()).for_each(l2_normalize);
            // Same shape as `raw`, which was checked.
            Descriptors::float(raw.dim(), unit).unwrap_or_else(|_| raw.clone())
        }
        None => raw.clone(),
    }
}

/// KSI: fuses the embeddings (row-major M x `emb_dim`, M = 0 when the image has no semantic
/// instances) of the instances `assign` names into the raw descriptors. The one place outside
/// `ksi-semantic` that calls its fusion functions; `image` names the input in errors.
pub fn enrich(
    raw: &Descriptors,
    assign: &[Option<u32>],
    embeddings: &[f32],
    emb_dim: usize,
    fusion: KsiFusion<'_>,
    image: &str,
) -> Result<Descriptors> {
    let sem = |e| ExtractError::Semantic { image: image.to_string(), source: e };
    let feat = |e| ExtractError::Features { image: image.to_string(), source: e };
    match (raw.as_f32(), raw.as_u8(), fusion) {
        (Some(d), _, KsiFusion::Float(opts)) => {
            let out = ksi_semantic::enrich_float(d, raw.dim(), assign, embeddings, emb_dim, &opts).map_err(sem)?;
            Descriptors::float(opts.output_dim(raw.dim(), emb_dim), out).map_err(feat)
        }
        (_, Some(d), KsiFusion::Binary(code, how)) => {
            let (out, bytes) = code.enrich(d, raw.dim(), assign, Some(embeddings), how).map_err(sem)?;
            Descriptors::binary(bytes, out).map_err(feat)
        }
        _ => Err(input(format!("{image}: KSI: {} descriptors with the other kind's fusion", raw.dtype().name()))),
    }
}

/// The instance (class, track id) each keypoint lies on, over all classes, within
/// `assign.radius` pixels; `masks` are `ann`'s decoded masks.
pub fn instance_labels(
    ann: &ImageAnnotations,
    masks: &[CroppedMask],
    keypoints: &[Keypoint],
    assign: &AssignOptions,
) -> Result<Vec<Option<(Class, Option<u64>)>>> {
    if ann.instances.is_empty() {
        return Ok(vec![None; keypoints.len()]);
    }
    let raster = InstanceRaster::from_raw(ann.width, ann.height, ann.index_raster_of(masks)?)
        .map_err(|e| ExtractError::Semantic { image: ann.image.clone(), source: e })?;
    Ok(assign_keypoints(&raster, keypoints, assign)
        .into_iter()
        .map(|o| o.and_then(|k| ann.instances.get(k as usize)).map(|i| (i.class, i.track_id)))
        .collect())
}

/// The `max` keypoints of highest response (all when there are fewer; `max` = 0 keeps all),
/// in their original order, with their descriptor rows.
fn strongest(f: LocalFeatures, max: usize) -> std::result::Result<LocalFeatures, ksi_features::FeatureError> {
    if max == 0 || f.keypoints.len() <= max {
        return Ok(f);
    }
    let mut order: Vec<u32> = (0..f.keypoints.len() as u32).collect();
    order.sort_by(|&a, &b| f.keypoints[b as usize].response.total_cmp(&f.keypoints[a as usize].response));
    order.truncate(max);
    order.sort_unstable();
    let raw = f.raw.select_rows(&order)?;
    let keypoints = order.iter().map(|&k| f.keypoints[k as usize]).collect();
    Ok(LocalFeatures { keypoints, raw })
}

/// Loads the learned model of `opts` (and the descriptor head its metadata names), with the
/// model's recommended detection options when `opts.learned.model_defaults` is set, and checks
/// that an export which names its network (`ksi.extractor`, e.g. `aliked-n16`, `disk-depth`) is
/// of the kind asked for.
fn load_learned(path: &std::path::Path, opts: &ExtractOptions) -> Result<OnnxExtractor> {
    let label = || format!("{} (model)", path.display());
    let mut m = OnnxExtractor::load(path, opts.learned.extractor.clone()).map_err(|e| ExtractError::Onnx { image: label(), source: e })?;
    if let Some(net) = m.model().metadata().get("ksi.extractor")
        && matches!(opts.kind, FeatureKind::Aliked | FeatureKind::Disk)
        && !net.starts_with(opts.kind.name())
    {
        return Err(input(format!("{}: features `{}` asked for, but the model is a `{net}` export", label(), opts.kind)));
    }
    if opts.learned.model_defaults {
        let budget = opts.learned.extractor.max_keypoints;
        m.options = ksi_onnx::extractor::ExtractorOptions { max_keypoints: budget, ..m.model_options().clone() };
    }
    Ok(m)
}

/// The extractor with its models built once (random projection, sign code, ONNX model).
pub struct Extractor {
    opts: ExtractOptions,
    encoder: Option<RandomProjectionEncoder>,
    /// A trained encoder given in the options, used instead of `encoder`'s projection.
    trained: Option<crate::options::SharedEncoder>,
    code: Option<SignCode>,
    learned: Option<Arc<OnnxExtractor>>,
}

impl std::fmt::Debug for Extractor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Extractor").field("options", &self.opts).field("ksi", &self.encoder.is_some()).finish()
    }
}

impl Extractor {
    /// Builds the extractor: loads the learned model, and with KSI the random projection
    /// (~2 M Gaussian draws) and, for binary descriptors, the sign code.
    pub fn new(opts: ExtractOptions) -> Result<Self> {
        opts.validate()?;
        let mut opts = opts;
        let sem = |e| ExtractError::Semantic { image: "(encoder)".into(), source: e };
        let learned = match (&opts.learned.model, opts.kind.is_learned()) {
            (Some(path), true) => Some(Arc::new(load_learned(path, &opts)?)),
            _ => None,
        };
        // Additive fusion needs the embedding as wide as the descriptor (128 for SIFT, the
        // model's width for learned features).
        if !opts.kind.is_binary()
            && let Some(dim) = learned.as_ref().map(|m| m.descriptor_dim()).or(opts.kind.fixed_dim())
        {
            opts.ksi.encoder.dim = dim;
        }
        let trained = if opts.ksi.enabled { opts.mask_encoder.clone() } else { None };
        if let Some(t) = &trained {
            let want = opts.ksi.encoder.dim;
            if t.0.uses_image() {
                return Err(input(format!(
                    "mask encoder {}: it reads the image around each mask (mask-image-crop), which the extractor does not pass yet; train a mask-crop or full-mask encoder",
                    t.0.name()
                )));
            }
            if !opts.kind.is_binary() && t.0.dim() != want {
                return Err(input(format!(
                    "mask encoder {}: embeddings of {} values, but the {} descriptors have {want} (additive fusion needs both the same)",
                    t.0.name(),
                    t.0.dim(),
                    opts.kind
                )));
            }
            if opts.kind.is_binary() {
                opts.ksi.encoder.dim = t.0.dim();
            }
        }
        let (encoder, code) = if opts.ksi.enabled {
            let enc = RandomProjectionEncoder::new(opts.ksi.encoder).map_err(sem)?;
            let code = if opts.kind.is_binary() {
                let bits = 8 * opts.kind.fixed_dim().unwrap_or(32);
                Some(SignCode::new(opts.ksi.encoder.dim, bits, opts.ksi.sign_code_seed).map_err(sem)?)
            } else {
                None
            };
            (Some(enc), code)
        } else {
            (None, None)
        };
        Ok(Self { opts, encoder, trained, code, learned })
    }

    /// The options.
    pub fn options(&self) -> &ExtractOptions {
        &self.opts
    }

    /// Feature kind.
    pub fn kind(&self) -> FeatureKind {
        self.opts.kind
    }

    /// Descriptor row width of the plain descriptors (floats or bytes).
    pub fn descriptor_dim(&self) -> usize {
        match &self.learned {
            Some(m) => m.descriptor_dim(),
            None => self.opts.kind.fixed_dim().unwrap_or(0),
        }
    }

    /// Element type of the descriptors.
    pub fn dtype(&self) -> DType {
        if self.opts.kind.is_binary() { DType::U8 } else { DType::F32 }
    }

    /// Whether enriched descriptors are computed.
    pub fn ksi_enabled(&self) -> bool {
        self.encoder.is_some()
    }

    /// The mask encoder, when KSI is on.
    pub fn encoder(&self) -> Option<&RandomProjectionEncoder> {
        self.encoder.as_ref()
    }

    /// The KSI parameters as a map stores them.
    pub fn ksi_params(&self) -> serde_json::Value {
        if !self.ksi_enabled() {
            return serde_json::json!({ "enabled": false });
        }
        let k = &self.opts.ksi;
        let e = &k.enrich;
        serde_json::json!({
            "enabled": true,
            "classes": k.classes.classes().iter().map(|c| c.name()).collect::<Vec<_>>(),
            "alpha": e.alpha,
            "normalize_descriptor": e.normalize_descriptor,
            "normalize_embedding": e.normalize_embedding,
            "fusion": format!("{:?}", e.fusion).to_lowercase(),
            "assign_radius": k.assign.radius,
            "binary_fusion": "xor",
            "sign_code_seed": k.sign_code_seed,
        })
    }

    /// Identity of the mask encoder (empty without KSI).
    pub fn encoder_identity(&self) -> String {
        if let Some(t) = &self.trained {
            return format!("trained {}", t.0.name());
        }
        match &self.encoder {
            None => String::new(),
            Some(e) => {
                let c = e.config();
                format!(
                    "random-projection dim={} seed={:#x} reference_coverage={} smoothing={}",
                    c.dim, c.seed, c.reference_coverage, c.smoothing
                )
            }
        }
    }

    /// Keypoints and raw descriptors of one image. `name` is used in errors.
    pub fn local(&self, rgb: &RgbImage, name: &str) -> Result<LocalFeatures> {
        let feat = |e| ExtractError::Features { image: name.to_string(), source: e };
        match (self.opts.kind, &self.learned) {
            (FeatureKind::Sift | FeatureKind::Orb, _) => self.local_gray(&rgb.convert(), name),
            (_, Some(m)) => {
                let f = m.extract(rgb).map_err(|e| ExtractError::Onnx { image: name.to_string(), source: e })?;
                let raw = Descriptors::float(f.dim.max(1), f.descriptors).map_err(feat)?;
                Ok(LocalFeatures { keypoints: f.keypoints, raw })
            }
            (k, None) => Err(input(format!("{name}: features `{k}` need an ONNX model"))),
        }
    }

    /// [`Extractor::local`] of a greyscale image, for the detectors that work on grey (SIFT,
    /// ORB; e.g. the annotator's label propagation, which keeps the grey frames for its
    /// photometric refinement). A learned kind is an error: its networks read colour.
    pub fn local_gray(&self, gray: &GrayImage, name: &str) -> Result<LocalFeatures> {
        let feat = |e| ExtractError::Features { image: name.to_string(), source: e };
        match self.opts.kind {
            FeatureKind::Sift => {
                let f = ksi_features::sift(gray, &self.opts.sift).map_err(feat)?;
                let raw = Descriptors::float(f.dim.max(1), f.descriptors).map_err(feat)?;
                // SIFT's budget is approximate (ties and second orientations); keep the
                // strongest `max_keypoints` so every kind honours the budget.
                strongest(LocalFeatures { keypoints: f.keypoints, raw }, self.opts.sift.max_keypoints).map_err(feat)
            }
            FeatureKind::Orb => {
                let f = ksi_features::orb(gray, &self.opts.orb).map_err(feat)?;
                let raw = Descriptors::binary(f.bytes.max(1), f.descriptors).map_err(feat)?;
                Ok(LocalFeatures { keypoints: f.keypoints, raw })
            }
            k => Err(input(format!("{name}: features `{k}` read a colour image, not a grey one"))),
        }
    }

    /// The fusion of this extractor's descriptor kind.
    fn fusion(&self) -> Option<KsiFusion<'_>> {
        if self.opts.kind.is_binary() {
            self.code.as_ref().map(|c| KsiFusion::Binary(c, BinaryFusion::Xor))
        } else {
            self.encoder.as_ref().map(|_| KsiFusion::Float(self.opts.ksi.enrich))
        }
    }

    /// Extracts one image's features (`ann`: its instances, if any). `name` is used in errors.
    pub fn extract(&self, rgb: &RgbImage, ann: Option<&ImageAnnotations>, name: &str) -> Result<ImageFeatures> {
        let LocalFeatures { keypoints, raw } = self.local(rgb, name)?;
        // Each mask is decoded once, into its bounding box, for the labels and the encoder.
        let masks = match ann {
            Some(a) => a.masks_cropped()?,
            None => Vec::new(),
        };
        let labels = match ann {
            Some(a) => instance_labels(a, &masks, &keypoints, &self.opts.ksi.assign)?,
            None => vec![None; keypoints.len()],
        };
        let enriched = match (&self.encoder, self.fusion()) {
            (Some(enc), Some(fusion)) => {
                let sem = match ann {
                    Some(a) => Some(
                        SemanticImage::from_decoded(
                            a,
                            &masks,
                            &self.opts.ksi.classes,
                            Overlap::FrontMost,
                            match &self.trained {
                                Some(t) => t.0.as_ref(),
                                None => enc,
                            },
                        )
                        .map_err(|e| ExtractError::Semantic { image: name.to_string(), source: e })?,
                    ),
                    None => None,
                };
                let (assign, emb, emb_dim) = match &sem {
                    Some(s) => (s.assign(&keypoints, &self.opts.ksi.assign), &s.embeddings[..], s.dim),
                    None => (vec![None; keypoints.len()], &[][..], self.opts.ksi.encoder.dim),
                };
                Some(enrich(&raw, &assign, emb, emb_dim, fusion, name)?)
            }
            _ => None,
        };
        Ok(ImageFeatures { plain: plain_descriptors(&raw), keypoints, enriched, labels })
    }

    /// An empty descriptor matrix of this extractor's kind (plain width).
    pub fn empty_descriptors(&self) -> Descriptors {
        Descriptors::empty(self.dtype(), self.descriptor_dim())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn enrich_dispatches_on_the_descriptor_kind_and_refuses_the_other_fusion() {
        let raw = Descriptors::float(2, vec![3.0, 4.0, 1.0, 0.0]).expect("2 x 2");
        let plain = plain_descriptors(&raw);
        assert_eq!(plain.as_f32(), Some(&[0.6, 0.8, 1.0, 0.0][..]));
        // Keypoint 0 on instance 0 (embedding [0, 1]), keypoint 1 background.
        let e = enrich(&raw, &[Some(0), None], &[0.0, 1.0], 2, KsiFusion::Float(EnrichOptions::default()), "img").expect("float");
        let r0 = e.row_f32(0).expect("row");
        let n = (0.6f32 * 0.6 + 1.8 * 1.8).sqrt();
        assert!((r0[0] - 0.6 / n).abs() < 1e-6 && (r0[1] - 1.8 / n).abs() < 1e-6, "{r0:?}");
        assert_eq!(e.row_f32(1), Some(&[1.0, 0.0][..]));
        let code = SignCode::new(2, 8, 1).expect("code");
        let bin = Descriptors::binary(1, vec![0b1010_1010, 7]).expect("2 x 1");
        let b = enrich(&bin, &[Some(0), None], &[0.0, 1.0], 2, KsiFusion::Binary(&code, BinaryFusion::Xor), "img").expect("binary");
        let c = code.code(&[0.0, 1.0]).expect("code")[0];
        assert_eq!(b.as_u8(), Some(&[0b1010_1010 ^ c, 7][..]));
        let err = enrich(&bin, &[None, None], &[], 2, KsiFusion::Float(EnrichOptions::default()), "img.png").expect_err("kind");
        assert!(err.to_string().contains("img.png"), "{err}");
    }
}
