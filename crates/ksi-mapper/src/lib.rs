//! The KSI mapper and localiser: `ksi-map build march/` and `ksi-loc query september/`.
//!
//! Build ([`build_map`], in the six [`stages`]) takes a session with GT poses (and annotations, or another
//! [`MaskSource`]) and gives a map database (`ksi-mapdb`): per image its keypoints with plain and
//! KSI-enriched descriptors; image pairs from the poses (k nearest camera centres, viewing angle
//! below 30 deg); matches verified against the known relative pose (Sampson distance); tracks by
//! union-find; points triangulated from the known poses (`ksi_geom::triangulate_track`) with
//! angle and reprojection filters, each labelled with the class and track id of the instance its
//! keypoints lie on; and a bag-of-words vocabulary for retrieval.
//!
//! Query ([`localise_session`]) takes a session and a map and gives one [`QueryResult`] per
//! frame: retrieval of the top-k map images (by a pose prior via kiddo, or by the global
//! descriptor), 2D-3D correspondences by matching against the retrieved images' keypoints that
//! carry 3D points, `ksi_geom::pnp_ransac`, an explicit status (never a fallback pose), and the
//! semantic answer (the trunk next to the camera). The results carry no GT: scoring them, the
//! localisation table and the HTML report are `ksi-eval`'s (the evaluation layer on top).
//!
//! Written here: the pipeline glue, pairs, union-find tracks and the k-means vocabulary (a few
//! dozen lines; no maintained crate offers k-means over f32 rows without pulling in ndarray and
//! BLAS).
//! Wrapped: features + KSI and the matcher choice (`ksi-extract`), guided matching (`ksi-match`), the k-d
//! tree (`kiddo`), triangulation and PnP (`ksi-geom`), SQLite (`ksi-mapdb`).

mod build;
pub mod complete;
pub mod ground;
mod masks;
mod pairs;
pub mod place;
mod query;
mod sequence;
pub mod stages;
mod tracks;
mod vocab;

pub use build::{BuildOptions, BuildStats, build_map};
pub use complete::CompletionOptions;
pub use ksi_extract::{ExtractOptions, Extractor, FeatureKind, ImageFeatures, KsiOptions, Matcher, MatcherKind, SiftSettings};
pub use ksi_geom::TriangulationOptions;
pub use masks::{AnnotationMasks, MaskSource, NoMasks};
pub use pairs::{PairOptions, pairs_from_poses};
pub use place::{Retrieval, layout_descriptor};
pub use query::{
    Hypothesis, LocalisedMap, Prior, QueryOptions, QueryResult, QueryStages, QueryStatus, SemanticAnswer, localise_each, localise_frame,
    localise_session, localise_with, localised_poses, query_log, trunk_positions,
};
pub use sequence::{SequenceNote, SequenceOptions, localise_sequence};
pub use tracks::UnionFind;
pub use vocab::{VocabOptions, global_descriptor, learn_vocabulary, vlad};

/// Errors of the mapper and localiser; each names the input at fault.
#[derive(Debug, thiserror::Error)]
pub enum MapperError {
    /// Session or file input.
    #[error(transparent)]
    Core(#[from] ksi_core::CoreError),
    /// The map database.
    #[error(transparent)]
    Map(#[from] ksi_mapdb::MapError),
    /// Feature extraction, KSI or a learned model failed on an image.
    #[error(transparent)]
    Extract(#[from] ksi_extract::ExtractError),
    /// Matching failed.
    #[error("matching {what}: {source}")]
    Match {
        /// Which images.
        what: String,
        /// Why.
        source: ksi_match::MatchError,
    },
    /// A geometric solver failed where the caller needs it to succeed.
    #[error("{what}: {source}")]
    Geom {
        /// What was being solved.
        what: String,
        /// Why.
        source: ksi_geom::GeomError,
    },
    /// The input cannot be used (missing poses, options out of range, map built differently, ...).
    #[error("{0}")]
    Input(String),
    /// Writing an output file.
    #[error("{path}: {message}")]
    Output {
        /// The file.
        path: String,
        /// Why.
        message: String,
    },
}

/// Result alias of this crate.
pub type Result<T, E = MapperError> = std::result::Result<T, E>;

pub(crate) fn input(msg: impl Into<String>) -> MapperError {
    MapperError::Input(msg.into())
}
