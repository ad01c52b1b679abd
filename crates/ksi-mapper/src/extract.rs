//! Per-image features: keypoints, plain and KSI-enriched descriptors, and the instance each
//! keypoint lies on.
//!
//! Takes a grayscale image and its instance masks; gives [`ImageFeatures`]. The KSI descriptors
//! are built exactly as `ksi eval matching` builds them (random-projection encoder with the
//! blurred input, `ksi_semantic::DEFAULT_SMOOTHING`; `d' = L2(L2(d) + e)`; ORB: XOR with the sign
//! code), so the map and the matching experiment measure the same thing. Plain float
//! descriptors are stored L2-normalised, like the experiment's baseline.

use ksi_core::{Class, ImageAnnotations};
use ksi_features::{Keypoint, OrbOptions, SiftOptions};
use ksi_mapdb::Descriptors;
use ksi_semantic::{
    AssignOptions, BinaryFusion, ClassSet, EnrichOptions, InstanceRaster, Overlap, RandomProjectionConfig, RandomProjectionEncoder,
    SemanticImage, SignCode, assign_keypoints, l2_normalize,
};
use serde::Serialize;

use crate::{MapperError, Result, input};

/// Local feature type.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FeatureKind {
    /// SIFT, 128 f32 (stored L2-normalised).
    Sift,
    /// ORB, 32 bytes.
    Orb,
}

impl FeatureKind {
    /// `sift` or `orb`.
    pub fn name(self) -> &'static str {
        match self {
            FeatureKind::Sift => "sift",
            FeatureKind::Orb => "orb",
        }
    }
    /// Parses `sift` / `orb`.
    pub fn from_name(s: &str) -> Option<Self> {
        match s {
            "sift" => Some(FeatureKind::Sift),
            "orb" => Some(FeatureKind::Orb),
            _ => None,
        }
    }
    /// Descriptor row width (floats or bytes).
    pub fn dim(self) -> usize {
        match self {
            FeatureKind::Sift => 128,
            FeatureKind::Orb => 32,
        }
    }
}

/// SIFT settings of a map, stored in its metadata (`feature_options`) so that queries extract
/// the same way.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SiftSettings {
    /// -1: upsample 2x before the pyramid (OpenCV's and COLMAP's default); 0: start at the input
    /// resolution (VLFeat's default; about 3.5x faster at 640x360 and about half the keypoints).
    pub first_octave: i32,
    /// Contrast threshold (OpenCV's default 0.04).
    pub contrast_threshold: f64,
}

impl Default for SiftSettings {
    fn default() -> Self {
        Self { first_octave: -1, contrast_threshold: 0.04 }
    }
}

impl SiftSettings {
    /// Checks the values.
    pub fn validate(&self) -> Result<()> {
        if !matches!(self.first_octave, -1 | 0) {
            return Err(input(format!("SIFT first octave must be -1 or 0, got {}", self.first_octave)));
        }
        if !(self.contrast_threshold > 0.0 && self.contrast_threshold < 1.0) {
            return Err(input(format!("SIFT contrast threshold must be in (0, 1), got {}", self.contrast_threshold)));
        }
        Ok(())
    }

    /// The metadata value.
    pub fn to_json(&self) -> String {
        serde_json::json!({ "first_octave": self.first_octave, "contrast_threshold": self.contrast_threshold }).to_string()
    }

    /// Parses the metadata value (`what` names it in errors).
    pub fn from_json(s: &str, what: &str) -> Result<Self> {
        let v: serde_json::Value = serde_json::from_str(s).map_err(|e| input(format!("{what}: not JSON: {e}")))?;
        let first_octave = v
            .get("first_octave")
            .and_then(|x| x.as_i64())
            .ok_or_else(|| input(format!("{what}: field `first_octave` missing or not an integer")))?;
        let contrast_threshold = v
            .get("contrast_threshold")
            .and_then(|x| x.as_f64())
            .ok_or_else(|| input(format!("{what}: field `contrast_threshold` missing or not a number")))?;
        let out = Self { first_octave: first_octave as i32, contrast_threshold };
        out.validate().map_err(|e| input(format!("{what}: {e}")))?;
        Ok(out)
    }
}

/// KSI settings (the defaults are the matching experiment's).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KsiOptions {
    /// Compute enriched descriptors.
    pub enabled: bool,
    /// Classes whose instances enrich (trunk + building).
    pub classes: ClassSet,
    /// Mask encoder.
    pub encoder: RandomProjectionConfig,
    /// Float fusion.
    pub enrich: EnrichOptions,
    /// Keypoint-to-instance tolerance (2 px), also used for the point labels.
    pub assign: AssignOptions,
    /// Seed of the sign code (ORB).
    pub sign_code_seed: u64,
}

impl Default for KsiOptions {
    fn default() -> Self {
        Self {
            enabled: true,
            classes: ClassSet::default(),
            encoder: RandomProjectionConfig { smoothing: ksi_semantic::DEFAULT_SMOOTHING, ..RandomProjectionConfig::default() },
            enrich: EnrichOptions::default(),
            assign: AssignOptions { radius: 2 },
            sign_code_seed: 0x5349_474E,
        }
    }
}

/// One image's features.
#[derive(Debug, Clone)]
pub struct ImageFeatures {
    /// Keypoints (input-image pixels, OpenCV centres).
    pub keypoints: Vec<Keypoint>,
    /// Plain descriptors (SIFT L2-normalised; ORB raw bytes).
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

/// Feature extractor with its mask encoder built once.
pub struct Extractor {
    kind: FeatureKind,
    max_keypoints: usize,
    sift: SiftSettings,
    ksi: KsiOptions,
    encoder: Option<RandomProjectionEncoder>,
    code: Option<SignCode>,
}

impl std::fmt::Debug for Extractor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Extractor").field("kind", &self.kind).field("max_keypoints", &self.max_keypoints).field("ksi", &self.ksi).finish()
    }
}

impl Extractor {
    /// Builds the extractor (and, with KSI, the random projection: ~2 M Gaussian draws).
    pub fn new(kind: FeatureKind, max_keypoints: usize, ksi: KsiOptions) -> Result<Self> {
        if max_keypoints == 0 {
            return Err(input("max_keypoints must be >= 1"));
        }
        let sem = |e| MapperError::Semantic { image: "(encoder)".into(), source: e };
        let (encoder, code) = if ksi.enabled {
            let enc = RandomProjectionEncoder::new(ksi.encoder).map_err(sem)?;
            let code = match kind {
                FeatureKind::Orb => Some(SignCode::new(ksi.encoder.dim, 256, ksi.sign_code_seed).map_err(sem)?),
                FeatureKind::Sift => None,
            };
            (Some(enc), code)
        } else {
            (None, None)
        };
        Ok(Self { kind, max_keypoints, sift: SiftSettings::default(), ksi, encoder, code })
    }

    /// Uses these SIFT settings (default: [`SiftSettings::default`]).
    pub fn with_sift(mut self, sift: SiftSettings) -> Result<Self> {
        sift.validate()?;
        self.sift = sift;
        Ok(self)
    }

    /// The SIFT settings.
    pub fn sift_settings(&self) -> SiftSettings {
        self.sift
    }

    /// Feature type.
    pub fn kind(&self) -> FeatureKind {
        self.kind
    }

    /// Whether enriched descriptors are computed.
    pub fn ksi_enabled(&self) -> bool {
        self.encoder.is_some()
    }

    /// The KSI parameters as stored in the map's metadata.
    pub fn ksi_params(&self) -> serde_json::Value {
        if !self.ksi_enabled() {
            return serde_json::json!({ "enabled": false });
        }
        let e = &self.ksi.enrich;
        serde_json::json!({
            "enabled": true,
            "classes": self.ksi.classes.classes().iter().map(|c| c.name()).collect::<Vec<_>>(),
            "alpha": e.alpha,
            "normalize_descriptor": e.normalize_descriptor,
            "normalize_embedding": e.normalize_embedding,
            "fusion": format!("{:?}", e.fusion).to_lowercase(),
            "assign_radius": self.ksi.assign.radius,
            "binary_fusion": "xor",
            "sign_code_seed": self.ksi.sign_code_seed,
        })
    }

    /// Identity of the mask encoder (empty without KSI).
    pub fn encoder_identity(&self) -> String {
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

    /// Extracts one image's features. `name` is used in errors.
    pub fn extract(&self, gray: &image::GrayImage, ann: Option<&ImageAnnotations>, name: &str) -> Result<ImageFeatures> {
        let feat = |e| MapperError::Features { image: name.to_string(), source: e };
        let sem_err = |e| MapperError::Semantic { image: name.to_string(), source: e };
        let (keypoints, raw_f32, raw_u8) = match self.kind {
            FeatureKind::Sift => {
                let opts = SiftOptions {
                    max_keypoints: self.max_keypoints,
                    upsample: self.sift.first_octave < 0,
                    contrast_threshold: self.sift.contrast_threshold,
                    ..SiftOptions::default()
                };
                let f = ksi_features::sift(gray, &opts).map_err(feat)?;
                (f.keypoints, f.descriptors, Vec::new())
            }
            FeatureKind::Orb => {
                let opts = OrbOptions { max_keypoints: self.max_keypoints, ..OrbOptions::default() };
                let f = ksi_features::orb(gray, &opts).map_err(feat)?;
                (f.keypoints, Vec::new(), f.descriptors)
            }
        };
        let dim = self.kind.dim();
        // Labels over every class (poles and pipes too), for the points' semantic answer.
        // Each mask is decoded once, into its bounding box, for both rasters and the encoder.
        let masks = match ann {
            Some(a) => a.masks_cropped()?,
            None => Vec::new(),
        };
        let labels = match ann {
            Some(a) if !a.instances.is_empty() => {
                let raster = InstanceRaster::from_raw(a.width, a.height, a.index_raster_of(&masks)?).map_err(sem_err)?;
                assign_keypoints(&raster, &keypoints, &self.ksi.assign)
                    .into_iter()
                    .map(|o| o.and_then(|k| a.instances.get(k as usize)).map(|i| (i.class, i.track_id)))
                    .collect()
            }
            _ => vec![None; keypoints.len()],
        };
        let sem = match (&self.encoder, ann) {
            (Some(enc), Some(a)) => {
                Some(SemanticImage::from_decoded(a, &masks, &self.ksi.classes, Overlap::FrontMost, enc).map_err(sem_err)?)
            }
            _ => None,
        };
        let (plain, enriched) = match self.kind {
            FeatureKind::Sift => {
                let mut unit = raw_f32.clone();
                unit.chunks_exact_mut(dim).for_each(l2_normalize);
                let enriched = if self.encoder.is_some() {
                    let (assign, emb, emb_dim) = match &sem {
                        Some(s) => (s.assign(&keypoints, &self.ksi.assign), &s.embeddings[..], s.dim),
                        None => (vec![None; keypoints.len()], &[][..], self.ksi.encoder.dim),
                    };
                    let out = ksi_semantic::enrich_float(&raw_f32, dim, &assign, emb, emb_dim, &self.ksi.enrich).map_err(sem_err)?;
                    Some(Descriptors::f32(self.ksi.enrich.output_dim(dim, emb_dim), out))
                } else {
                    None
                };
                (Descriptors::f32(dim, unit), enriched)
            }
            FeatureKind::Orb => {
                let enriched = match (&self.code, &sem) {
                    (Some(code), Some(s)) => {
                        let assign = s.assign(&keypoints, &self.ksi.assign);
                        let codes = code.codes(&s.embeddings).map_err(sem_err)?;
                        let out = ksi_semantic::enrich_binary(&raw_u8, dim, &assign, &codes, code.bits() / 8, BinaryFusion::Xor)
                            .map_err(sem_err)?;
                        Some(Descriptors::u8(dim, out))
                    }
                    (Some(_), None) => Some(Descriptors::u8(dim, raw_u8.clone())),
                    _ => None,
                };
                (Descriptors::u8(dim, raw_u8), enriched)
            }
        };
        Ok(ImageFeatures { keypoints, plain, enriched, labels })
    }
}

/// Converts to the map's keypoint record.
pub(crate) fn to_map_keypoint(k: &Keypoint) -> ksi_mapdb::Keypoint {
    ksi_mapdb::Keypoint { x: k.x, y: k.y, size: k.size, angle: k.angle }
}

/// Converts a stored keypoint back.
pub(crate) fn from_map_keypoint(k: &ksi_mapdb::Keypoint) -> Keypoint {
    Keypoint { x: k.x, y: k.y, size: k.size, angle: k.angle, response: 0.0 }
}

/// Matches two descriptor sets of the same kind with MNN + ratio.
pub(crate) fn match_descriptors(
    a: &Descriptors,
    b: &Descriptors,
    opts: &ksi_match::MatchOptions,
    what: &str,
) -> Result<ksi_match::Matches> {
    let err = |e| MapperError::Match { what: what.to_string(), source: e };
    match (a.as_f32(), b.as_f32(), a.as_u8(), b.as_u8()) {
        (Some(x), Some(y), _, _) => ksi_match::match_float(x, y, a.dim, opts).map_err(err),
        (_, _, Some(x), Some(y)) => ksi_match::match_binary(x, y, a.dim, opts).map_err(err),
        _ => Err(input(format!("matching {what}: float against binary descriptors"))),
    }
}
