//! The one options type of extraction: which features, how many, and the KSI settings.

use std::path::PathBuf;

use ksi_features::{OrbOptions, SiftOptions};
use ksi_semantic::{AssignOptions, ClassSet, EnrichOptions, RandomProjectionConfig};
use serde::Serialize;

use crate::{Result, input};

/// Local feature kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FeatureKind {
    /// SIFT, 128 f32 (plain rows L2-normalised).
    Sift,
    /// ORB, 32 bytes.
    Orb,
    /// ALIKED through an ONNX export (float rows, the model's width).
    Aliked,
    /// DISK through an ONNX export.
    Disk,
    /// XFeat-style (or any other LightGlue-ONNX-layout) extractor.
    Xfeat,
}

impl FeatureKind {
    /// Every kind, in CLI order.
    pub const ALL: [FeatureKind; 5] = [FeatureKind::Sift, FeatureKind::Orb, FeatureKind::Aliked, FeatureKind::Disk, FeatureKind::Xfeat];

    /// `sift`, `orb`, `aliked`, `disk`, `xfeat`.
    pub fn name(self) -> &'static str {
        match self {
            FeatureKind::Sift => "sift",
            FeatureKind::Orb => "orb",
            FeatureKind::Aliked => "aliked",
            FeatureKind::Disk => "disk",
            FeatureKind::Xfeat => "xfeat",
        }
    }
    /// Parses [`FeatureKind::name`].
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == s)
    }
    /// Whether the descriptors are packed bits (Hamming) rather than floats (L2).
    pub fn is_binary(self) -> bool {
        self == FeatureKind::Orb
    }
    /// Whether the kind runs an ONNX model (and needs [`LearnedOptions::model`]).
    pub fn is_learned(self) -> bool {
        matches!(self, FeatureKind::Aliked | FeatureKind::Disk | FeatureKind::Xfeat)
    }
    /// Descriptor row width when fixed by the kind (SIFT 128 floats, ORB 32 bytes); learned
    /// kinds take the model's.
    pub fn fixed_dim(self) -> Option<usize> {
        match self {
            FeatureKind::Sift => Some(128),
            FeatureKind::Orb => Some(32),
            _ => None,
        }
    }
}

impl std::fmt::Display for FeatureKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// SIFT settings a map stores so that its queries extract the same way.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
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
    /// Seed of the sign code (binary descriptors).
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

/// The learned extractor of [`FeatureKind::Aliked`] / `Disk` / `Xfeat`.
#[derive(Debug, Clone, PartialEq)]
pub struct LearnedOptions {
    /// The ONNX model (LightGlue-ONNX layouts, or the dense ALIKED / DISK exports of
    /// `tools/export_features_onnx.py`; see `ksi_onnx::extractor`).
    pub model: Option<PathBuf>,
    /// Detection options. With [`model_defaults`](Self::model_defaults) only `max_keypoints`
    /// is taken from here.
    pub extractor: ksi_onnx::extractor::ExtractorOptions,
    /// Take NMS radius, threshold, border and resize from the model's `ksi.*` metadata (the
    /// reference implementation's values, written by the export script: ALIKED threshold 0.2,
    /// radius 2, border 2; DISK threshold 0, window 5), [`ExtractorOptions::default`] for what a
    /// model does not say (models without metadata: the same as `extractor`'s defaults). On by
    /// default; off uses `extractor` as given.
    ///
    /// [`ExtractorOptions::default`]: ksi_onnx::extractor::ExtractorOptions
    pub model_defaults: bool,
}

impl Default for LearnedOptions {
    fn default() -> Self {
        Self { model: None, extractor: ksi_onnx::extractor::ExtractorOptions::default(), model_defaults: true }
    }
}

/// A trained mask encoder shared by the extractor's threads (e.g. `ksi_encoder::OnnxMaskEncoder`,
/// the identity encoder of `ksi train-encoder --objective identity`), in place of the default
/// random projection. Compared and shown by its [`MaskEncoder::name`](ksi_semantic::MaskEncoder::name).
#[derive(Clone)]
pub struct SharedEncoder(pub std::sync::Arc<dyn ksi_semantic::MaskEncoder + Send + Sync>);

impl std::fmt::Debug for SharedEncoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "SharedEncoder({})", self.0.name())
    }
}

impl PartialEq for SharedEncoder {
    fn eq(&self, other: &Self) -> bool {
        self.0.name() == other.0.name() && self.0.dim() == other.0.dim()
    }
}

/// Everything that decides how an image is described.
#[derive(Debug, Clone, PartialEq)]
pub struct ExtractOptions {
    /// Feature kind.
    pub kind: FeatureKind,
    /// SIFT detector settings.
    pub sift: SiftOptions,
    /// ORB detector settings.
    pub orb: OrbOptions,
    /// Learned extractor.
    pub learned: LearnedOptions,
    /// KSI.
    pub ksi: KsiOptions,
    /// A trained mask encoder instead of the random projection (KSI only).
    pub mask_encoder: Option<SharedEncoder>,
}

impl Default for ExtractOptions {
    fn default() -> Self {
        Self::new(FeatureKind::Sift, 2000)
    }
}

impl ExtractOptions {
    /// `kind` with at most `max_keypoints` keypoints (set for every detector), the detectors'
    /// defaults otherwise and the default KSI.
    pub fn new(kind: FeatureKind, max_keypoints: usize) -> Self {
        let learned = LearnedOptions {
            extractor: ksi_onnx::extractor::ExtractorOptions { max_keypoints, ..Default::default() },
            ..LearnedOptions::default()
        };
        Self {
            kind,
            sift: SiftOptions { max_keypoints, ..SiftOptions::default() },
            orb: OrbOptions { max_keypoints, ..OrbOptions::default() },
            learned,
            ksi: KsiOptions::default(),
            mask_encoder: None,
        }
    }

    /// The keypoint budget of the selected kind.
    pub fn max_keypoints(&self) -> usize {
        match self.kind {
            FeatureKind::Sift => self.sift.max_keypoints,
            FeatureKind::Orb => self.orb.max_keypoints,
            _ => self.learned.extractor.max_keypoints,
        }
    }

    /// With these SIFT settings.
    pub fn with_sift(mut self, s: SiftSettings) -> Self {
        self.sift.upsample = s.first_octave < 0;
        self.sift.contrast_threshold = s.contrast_threshold;
        self
    }

    /// The SIFT settings in effect.
    pub fn sift_settings(&self) -> SiftSettings {
        SiftSettings { first_octave: if self.sift.upsample { -1 } else { 0 }, contrast_threshold: self.sift.contrast_threshold }
    }

    /// With KSI on or off.
    pub fn with_ksi(mut self, enabled: bool) -> Self {
        self.ksi.enabled = enabled;
        self
    }

    /// With a trained mask encoder instead of the random projection.
    pub fn with_mask_encoder(mut self, encoder: Option<SharedEncoder>) -> Self {
        self.mask_encoder = encoder;
        self
    }

    /// With a learned model.
    pub fn with_model(mut self, model: Option<PathBuf>) -> Self {
        self.learned.model = model;
        self
    }

    /// Checks the options.
    pub fn validate(&self) -> Result<()> {
        if self.max_keypoints() == 0 {
            return Err(input("max_keypoints must be >= 1"));
        }
        self.sift_settings().validate()?;
        if self.kind.is_learned() && self.learned.model.is_none() {
            return Err(input(format!("features `{}` run an ONNX model: give its path (--extractor-model)", self.kind)));
        }
        Ok(())
    }
}
