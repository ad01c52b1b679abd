//! The KSI extraction step, once for the whole suite: the mapper, the localiser and the
//! evaluation all describe images through it.
//!
//! Takes an RGB image and (optionally) its instance masks ([`ksi_core::ImageAnnotations`]);
//! gives [`ImageFeatures`]: keypoints (input pixels, OpenCV centres), plain descriptors, the
//! KSI-enriched descriptors of the same rows and the instance each keypoint lies on. One options
//! type, [`ExtractOptions`], covers every feature kind ([`FeatureKind`]): SIFT and ORB
//! (`ksi-features`) and the learned ONNX extractors (ALIKED, DISK, XFeat-style, through
//! `ksi_onnx::extractor`). Float/binary dispatch happens here and nowhere else:
//! [`enrich`] is the one caller of `ksi_semantic::enrich_float` / the binary sign code outside
//! `ksi-semantic`, and [`Matcher`] is the one matching entry point (mutual nearest neighbour
//! with ratio test, or a LightGlue ONNX model).
//!
//! Plain float descriptors are L2-normalised (the baseline the experiment compares with); KSI
//! is `d' = L2(L2(d) + e)` for float descriptors and `d XOR code(e)` for binary ones.

mod extractor;
mod matcher;
mod options;

pub use extractor::{Extractor, ImageFeatures, KsiFusion, LocalFeatures, enrich, instance_labels, plain_descriptors};
pub use matcher::{MatchSide, Matcher, MatcherKind};
pub use options::{ExtractOptions, FeatureKind, KsiOptions, LearnedOptions, SharedEncoder, SiftSettings};

/// Errors of extraction and matching; each names the image or pair at fault.
#[derive(Debug, thiserror::Error)]
pub enum ExtractError {
    /// Reading or decoding an input (annotations, masks).
    #[error(transparent)]
    Core(#[from] ksi_core::CoreError),
    /// SIFT / ORB failed, or a descriptor matrix has the wrong shape.
    #[error("{image}: features: {source}")]
    Features {
        /// The image.
        image: String,
        /// Why.
        source: ksi_features::FeatureError,
    },
    /// A learned model failed (loading or running).
    #[error("{image}: {source}")]
    Onnx {
        /// The image (or `(model)` while loading).
        image: String,
        /// Why.
        source: ksi_onnx::OnnxError,
    },
    /// KSI enrichment failed.
    #[error("{image}: KSI: {source}")]
    Semantic {
        /// The image.
        image: String,
        /// Why.
        source: ksi_semantic::SemanticError,
    },
    /// Matching failed.
    #[error("matching {what}: {source}")]
    Match {
        /// Which images.
        what: String,
        /// Why.
        source: ksi_match::MatchError,
    },
    /// Options out of range or inputs that do not fit together.
    #[error("{0}")]
    Input(String),
}

/// Result alias of this crate.
pub type Result<T, E = ExtractError> = std::result::Result<T, E>;

pub(crate) fn input(msg: impl Into<String>) -> ExtractError {
    ExtractError::Input(msg.into())
}
