//! KSI (keypoint semantic integration): enrich keypoint descriptors with an embedding of the
//! instance mask they lie on.
//!
//! Takes an image's instance annotations (or an instance-id raster), its keypoints and their
//! descriptors; gives enriched descriptors of the same layout (one contiguous N x D' buffer).
//! The stages, each usable on its own:
//! 1. [`SemanticImage::from_annotations`]: keep the instances of the chosen classes
//!    ([`ClassSet`], default trunk + building), paint them into an [`InstanceRaster`] (overlaps:
//!    front-most or most confident, [`Overlap`]) and encode each mask once with a
//!    [`MaskEncoder`] (training-free baseline: [`RandomProjectionEncoder`]; the trained
//!    autoencoder is `ksi_encoder::OnnxMaskEncoder`);
//!    [`SemanticImage::from_annotations_multi`] encodes with several encoders at once.
//! 2. [`assign_keypoints`]: the instance each keypoint lies on, with a 2-pixel tolerance.
//! 3. [`enrich_float`] / [`enrich_binary`]: pure functions fusing descriptor and embedding.
//!
//! Everything here is hand-written: the fusion rule is the paper's own, and assignment is a
//! small-window raster lookup that no imaging crate offers in this form.

mod assign;
mod encoder;
mod enrich;
mod raster;
mod semantic_image;

pub mod bench;

pub use assign::{AssignOptions, assign_keypoints};
pub use encoder::DEFAULT_SMOOTHING;
pub use encoder::{
    ENCODER_SIDE, GridSupport, MaskEncoder, RandomProjectionConfig, RandomProjectionEncoder, downsample_area, downsample_area_cropped,
};
pub use enrich::{BinaryFusion, EnrichOptions, Fusion, SignCode, enrich_binary, enrich_float, l2_normalize};
pub use raster::{ClassSet, InstanceRaster};
pub use semantic_image::{Overlap, SemanticImage, SemanticInstance};

/// Errors of the semantic stage; each names the input at fault.
#[derive(Debug, thiserror::Error)]
pub enum SemanticError {
    /// Reading or decoding an annotation failed.
    #[error(transparent)]
    Core(#[from] ksi_core::CoreError),
    /// A raster buffer does not match its stated size.
    #[error("instance raster: {len} values for {width}x{height} pixels")]
    RasterSize {
        /// Buffer length.
        len: usize,
        /// Stated width.
        width: u32,
        /// Stated height.
        height: u32,
    },
    /// Two inputs that must agree in size do not.
    #[error("{what}: expected {expected}, got {got}")]
    Shape {
        /// Which input and quantity.
        what: String,
        /// Required value.
        expected: usize,
        /// Value found.
        got: usize,
    },
    /// A keypoint is assigned to an instance that has no embedding.
    #[error("keypoint {keypoint} is assigned to instance {instance}, but only {instances} embeddings were given")]
    UnknownInstance {
        /// Keypoint row.
        keypoint: usize,
        /// Instance index.
        instance: u32,
        /// Number of embeddings.
        instances: usize,
    },
    /// An option is out of range.
    #[error("option {name}: {message}")]
    Option {
        /// Option name.
        name: &'static str,
        /// What is wrong.
        message: String,
    },
    /// A mask encoder failed.
    #[error("mask encoder {encoder}: {message}")]
    Encoder {
        /// Encoder name.
        encoder: String,
        /// What went wrong.
        message: String,
    },
}

/// Result alias of this crate.
pub type Result<T, E = SemanticError> = std::result::Result<T, E>;

#[cfg(test)]
mod tests;
