//! Evaluation of KSI: the matching-accuracy experiment of the paper.
//!
//! Takes session folders (one per month) with instance annotations (synthetic GT: exact masks
//! with track ids), and where available GT depth and poses; gives an [`EvalReport`] with, per
//! configuration (row) and month (column group), over pairs of consecutive frames:
//! - (a) instance accuracy, the paper's metric: the share of matches between semantic keypoints
//!   (assigned to a trunk/building instance by [`ksi_semantic::assign_keypoints`], radius 2)
//!   whose two instances have the same `track_id`;
//! - (b) precision: the share of matches whose reprojection error is below 3 px, lifting the
//!   keypoint of frame A with A's GT depth and moving it with the GT poses
//!   (`p_B = cam_from_world_B * world_from_camera_A * unproject(kp_A, z)`); matches without
//!   depth are excluded from (b) and counted;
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
pub mod pose;
mod report;
mod run;
mod score;
mod stability;

pub use config::{ConfigSpec, DEFAULT_SMOOTHING, Descriptor, EncoderKind, EvalOptions, Ksi, SharedEncoder, Variants};
pub use report::{ConfigRow, EvalReport, MonthResult, Settings};
pub use run::{eval_matching, eval_matching_cmd, eval_matching_cmd_with};
pub use score::{MatchCounts, PairGeometry, Side, reprojection_error, score_matches};
pub use stability::{Pairing, StabilityRow, embedding_stability, embedding_stability_paired, pose_pairs, stability_markdown};

#[cfg(test)]
mod tests;
