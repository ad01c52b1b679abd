//! The one matching entry point: mutual nearest neighbours with the ratio test (float L2 or
//! binary Hamming, `ksi-match`) or a LightGlue-style ONNX matcher (`ksi_onnx::lightglue`).
//!
//! Takes two images' keypoints, descriptors and image sizes ([`MatchSide`]); gives
//! `ksi_match::Matches` (`(row of A, row of B)` ascending by A; distances are L2 / bits for MNN
//! and `1 - score` for LightGlue, so smaller is better for both).

use std::path::Path;
use std::sync::Arc;

use ksi_features::{Descriptors, Features, Keypoint};
use ksi_match::{MatchOptions, Matches};
use ksi_onnx::lightglue::{MatcherOptions, OnnxMatcher};

use crate::{ExtractError, Result, input};

/// Which matcher (for options and CLI flags).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MatcherKind {
    /// Mutual nearest neighbour + ratio test.
    Mnn,
    /// A LightGlue ONNX model.
    Lightglue,
}

impl MatcherKind {
    /// `mnn` or `lightglue`.
    pub fn name(self) -> &'static str {
        match self {
            MatcherKind::Mnn => "mnn",
            MatcherKind::Lightglue => "lightglue",
        }
    }
    /// Parses [`MatcherKind::name`].
    pub fn from_name(s: &str) -> Option<Self> {
        match s {
            "mnn" => Some(MatcherKind::Mnn),
            "lightglue" => Some(MatcherKind::Lightglue),
            _ => None,
        }
    }
}

/// One side of a match: keypoints, their descriptors (row k for keypoint k) and the image size.
#[derive(Debug, Clone, Copy)]
pub struct MatchSide<'a> {
    /// Keypoints (pixels), used by LightGlue.
    pub keypoints: &'a [Keypoint],
    /// Descriptors.
    pub descriptors: &'a Descriptors,
    /// Image (width, height), used by LightGlue to normalise keypoints.
    pub size: (u32, u32),
}

/// A matcher.
#[derive(Debug, Clone)]
pub enum Matcher {
    /// Brute-force mutual nearest neighbours with Lowe's ratio test.
    Mnn(MatchOptions),
    /// A LightGlue-style model (float descriptors of the model's width).
    LightGlue(Arc<OnnxMatcher>),
}

impl Default for Matcher {
    fn default() -> Self {
        Matcher::Mnn(MatchOptions::default())
    }
}

impl Matcher {
    /// `kind` with `mnn` options, loading `model` for LightGlue (error if it is missing).
    pub fn new(kind: MatcherKind, mnn: MatchOptions, model: Option<&Path>) -> Result<Self> {
        match (kind, model) {
            (MatcherKind::Mnn, _) => Ok(Matcher::Mnn(mnn)),
            (MatcherKind::Lightglue, Some(p)) => Ok(Matcher::LightGlue(Arc::new(
                OnnxMatcher::load(p, MatcherOptions::default())
                    .map_err(|e| ExtractError::Onnx { image: format!("{} (model)", p.display()), source: e })?,
            ))),
            (MatcherKind::Lightglue, None) => Err(input("--matcher lightglue needs the model's path (--matcher-model)")),
        }
    }

    /// Which kind this is.
    pub fn kind(&self) -> MatcherKind {
        match self {
            Matcher::Mnn(_) => MatcherKind::Mnn,
            Matcher::LightGlue(_) => MatcherKind::Lightglue,
        }
    }

    /// Matches `a` against `b`; `what` names the pair in errors.
    pub fn match_pair(&self, a: MatchSide<'_>, b: MatchSide<'_>, what: &str) -> Result<Matches> {
        let err = |e| ExtractError::Match { what: what.to_string(), source: e };
        match self {
            Matcher::Mnn(opts) => ksi_match::match_pair(a.descriptors, b.descriptors, opts).map_err(err),
            Matcher::LightGlue(m) => {
                if a.keypoints.is_empty() || b.keypoints.is_empty() {
                    return Ok(Matches::default());
                }
                let side = |s: &MatchSide<'_>| -> Result<Features> {
                    let d = s.descriptors.as_f32().ok_or_else(|| input(format!("matching {what}: LightGlue needs float descriptors")))?;
                    Ok(Features { keypoints: s.keypoints.to_vec(), descriptors: d.to_vec(), dim: s.descriptors.dim() })
                };
                let (fa, fb) = (side(&a)?, side(&b)?);
                let scored = m
                    .match_features(&fa, a.size, &fb, b.size)
                    .map_err(|e| ExtractError::Onnx { image: format!("matching {what}"), source: e })?;
                Ok(scored.matches)
            }
        }
    }
}
