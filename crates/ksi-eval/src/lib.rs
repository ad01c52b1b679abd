//! Evaluation of KSI, the top layer: everything scored against ground truth lives here, and no
//! pipeline crate depends on it (it depends on `ksi-mapper` for the localiser's results).
//!
//! An application crate: its functions are called by the `ksi` binaries and return
//! `anyhow::Result` with the context of each failure (file, session, pair); the pipeline
//! crates below keep thiserror errors.
//!
//! - The matching-accuracy experiment of the paper ([`eval_matching`], [`eval_baselines`]).
//! - Relative pose ([`pose`]), embedding stability ([`embedding_stability`]).
//! - Label propagation scored against GT ([`propagation`], `ksi data propagate`).
//! - Map points scored against GT depth per class ([`map`], `ksi eval map`).
//! - A segmentation model's mask AP per class against GT masks ([`masks`], `ksi eval masks`).
//! - Localisation scored against GT ([`loc`]), the world description ([`world`]), the HTML
//!   report ([`html`]) and the figures ([`plot`], plotters).
//!
//! The matching experiment takes session folders (one per month) with instance annotations
//! (synthetic GT: exact masks with track ids), and where available GT depth and poses; gives an
//! [`EvalReport`] with, per configuration (row) and month (column group), over the pairs of the
//! [`PairRule`] (consecutive frames by default; by GT pose at fixed baselines, or across
//! months against March):
//! - (a) instance accuracy, the paper's metric: the share of matches between semantic keypoints
//!   (assigned to a trunk/building instance by [`ksi_semantic::assign_keypoints`], radius 2)
//!   whose two instances have the same `track_id`;
//! - (b) precision: the share of matches whose reprojection error is below 3 px, lifting the
//!   keypoint of frame A with A's GT depth and moving it with the GT poses
//!   (`p_B = cam_from_world_B * world_from_camera_A * unproject(kp_A, z)`); matches without
//!   depth are excluded from (b) and counted;
//! - (a') with pairs by pose also: the same numerator over every match whose first keypoint is
//!   on an instance (matches to background count as wrong);
//! - match counts and the match-domain table (semantic/background on either side).
//!
//! Rows ([`ConfigSpec::paper`]): SIFT + MNN, SIFT + MNN + KSI (random-projection encoder, a = 1,
//! KN on, SN off, add), ORB + MNN (Hamming), ORB + MNN + KSI (XOR sign code); more via
//! [`EvalOptions::with_variants`]: alpha, KN/SN and concatenation ablations, the trained mask
//! encoder (`AE`, any [`ksi_semantic::MaskEncoder`] given as [`EvalOptions::trained_encoder`],
//! e.g. the ONNX encoder of `ksi train-encoder`) next to the random projection (`RP`), and the
//! paper's homogeneous two-pass matching (semantic against semantic, background against
//! background). Each image is decoded, described (once per descriptor type)
//! and its masks encoded once; enrichment runs once per image and configuration.

mod config;
pub mod html;
pub mod loc;
pub mod map;
pub mod masks;
pub mod pairing;
pub mod plot;
pub mod pose;
pub mod propagation;
mod report;
mod run;
mod score;
mod stability;
pub mod world;

pub use config::{ConfigSpec, Descriptor, EncoderKind, EvalOptions, Ksi, SharedEncoder, Variants};
pub use ksi_semantic::DEFAULT_SMOOTHING;
pub use pairing::{BaselineRule, CrossMonthRule, PairRule};
pub use report::{BaselineReport, CURVE_PNG, ConfigRow, EvalReport, MonthResult, Settings};
pub use run::{Pipeline, eval_baselines, eval_matching, eval_matching_cmd, eval_matching_cmd_with};
pub use score::{MatchCounts, PairGeometry, Side, reprojection_error, score_matches};
pub use stability::{Pairing, StabilityRow, embedding_stability, embedding_stability_paired, pose_pairs, stability_markdown};

#[cfg(test)]
mod tests;
