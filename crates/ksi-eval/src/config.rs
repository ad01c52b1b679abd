//! Experiment configurations (one table row each) and the options of a run.

use std::sync::Arc;

use ksi_features::{OrbOptions, SiftOptions};
use ksi_match::MatchOptions;
use ksi_semantic::{AssignOptions, BinaryFusion, ClassSet, EnrichOptions, Fusion, MaskEncoder, Overlap, RandomProjectionConfig};
use serde::Serialize;

use crate::pairing::PairRule;

/// Which mask encoder a KSI row uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub enum EncoderKind {
    /// The training-free random projection ([`EvalOptions::encoder`]). Label `RP`.
    #[default]
    RandomProjection,
    /// The trained encoder given in [`EvalOptions::trained_encoder`]. Label `AE`.
    Trained,
}

impl EncoderKind {
    /// Table label.
    pub fn label(self) -> &'static str {
        match self {
            EncoderKind::RandomProjection => "RP",
            EncoderKind::Trained => "AE",
        }
    }
}

/// A mask encoder shared by the rows and threads of a run (e.g. `ksi_encoder::OnnxMaskEncoder`).
#[derive(Clone)]
pub struct SharedEncoder(pub Arc<dyn MaskEncoder>);

impl std::fmt::Debug for SharedEncoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "SharedEncoder({})", self.0.name())
    }
}

/// Which local descriptor a configuration uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Descriptor {
    /// SIFT, 128-D float, L2 distance.
    Sift,
    /// ORB, 256-bit binary, Hamming distance.
    Orb,
}

impl Descriptor {
    /// Table label.
    pub fn label(self) -> &'static str {
        match self {
            Descriptor::Sift => "SIFT",
            Descriptor::Orb => "ORB",
        }
    }
}

/// Whether and how descriptors are enriched with the mask embedding.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Ksi {
    /// Plain descriptors (float ones L2-normalised, which changes neither ratio test nor MNN).
    Off,
    /// Float enrichment `L2(KN(d) + a * SN(e))` (or concatenation).
    Float(EnrichOptions),
    /// Binary enrichment with the embedding's sign code.
    Binary(BinaryFusion),
}

impl Ksi {
    /// Table label (with the random-projection encoder).
    pub fn label(&self) -> String {
        self.label_with(EncoderKind::RandomProjection)
    }
    /// Table label with `encoder`'s name.
    pub fn label_with(&self, encoder: EncoderKind) -> String {
        let e = encoder.label();
        match self {
            Ksi::Off => "-".into(),
            Ksi::Float(o) => format!(
                "{e}, a={}, KN {}, SN {}, {}",
                o.alpha,
                on_off(o.normalize_descriptor),
                on_off(o.normalize_embedding),
                match o.fusion {
                    Fusion::Add => "add",
                    Fusion::Concat => "concat",
                }
            ),
            Ksi::Binary(f) => format!(
                "{e} sign code, {}",
                match f {
                    BinaryFusion::Xor => "XOR",
                    BinaryFusion::Append => "append",
                }
            ),
        }
    }
}

fn on_off(b: bool) -> &'static str {
    if b { "on" } else { "off" }
}

/// One configuration: one row of the tables.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigSpec {
    /// Descriptor.
    pub descriptor: Descriptor,
    /// Enrichment.
    pub ksi: Ksi,
    /// Mask encoder of the enrichment (ignored without KSI).
    pub encoder: EncoderKind,
    /// The paper's homogeneous variant: semantic keypoints matched only against semantic ones
    /// and background against background, in two passes (default: one heterogeneous pass).
    pub two_pass: bool,
}

impl ConfigSpec {
    /// Plain SIFT.
    pub fn sift() -> Self {
        Self { descriptor: Descriptor::Sift, ksi: Ksi::Off, encoder: EncoderKind::default(), two_pass: false }
    }
    /// SIFT with the paper's KSI (a = 1, KN on, SN off, add) or `opts`.
    pub fn sift_ksi(opts: EnrichOptions) -> Self {
        Self { ksi: Ksi::Float(opts), ..Self::sift() }
    }
    /// Plain ORB.
    pub fn orb() -> Self {
        Self { descriptor: Descriptor::Orb, ..Self::sift() }
    }
    /// ORB with sign-code enrichment.
    pub fn orb_ksi(fusion: BinaryFusion) -> Self {
        Self { ksi: Ksi::Binary(fusion), ..Self::orb() }
    }
    /// The same row with another mask encoder.
    pub fn with_encoder(self, encoder: EncoderKind) -> Self {
        Self { encoder, ..self }
    }
    /// The same row matched in two homogeneous passes.
    pub fn two_pass(self) -> Self {
        Self { two_pass: true, ..self }
    }
    /// Whether the configuration enriches.
    pub fn uses_ksi(&self) -> bool {
        self.ksi != Ksi::Off
    }
    /// Whether the configuration needs the trained encoder.
    pub fn uses_trained(&self) -> bool {
        self.uses_ksi() && self.encoder == EncoderKind::Trained
    }
    /// Matcher label: `MNN` or `MNN 2-pass`.
    pub fn matcher_label(&self) -> &'static str {
        if self.two_pass { "MNN 2-pass" } else { "MNN" }
    }
    /// Row name, e.g. `SIFT + MNN + KSI (RP, a=1, KN on, SN off, add)`.
    pub fn name(&self) -> String {
        match self.ksi {
            Ksi::Off => format!("{} + {}", self.descriptor.label(), self.matcher_label()),
            _ => format!("{} + {} + KSI ({})", self.descriptor.label(), self.matcher_label(), self.ksi.label_with(self.encoder)),
        }
    }
    /// The paper's four rows: SIFT and ORB, each without and with KSI.
    pub fn paper() -> Vec<Self> {
        vec![Self::sift(), Self::sift_ksi(EnrichOptions::default()), Self::orb(), Self::orb_ksi(BinaryFusion::Xor)]
    }
}

/// What to vary beyond the paper's four rows (see [`EvalOptions::with_variants`]).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Variants {
    /// Extra alpha values for SIFT + KSI (KN on, SN off, add); 1 is already in the paper rows.
    pub alphas: Vec<f32>,
    /// Add the KN/SN ablation rows (KN off; SN on; both) at a = 1.
    pub normalisation: bool,
    /// Add concatenation instead of addition at a = 1.
    pub concat: bool,
    /// Add ORB with the sign code appended instead of XORed.
    pub orb_append: bool,
    /// Add the trained-encoder (AE) rows: SIFT and ORB with KSI, and every variant above also
    /// with the trained encoder. Needs [`EvalOptions::trained_encoder`].
    pub trained: bool,
    /// Add the homogeneous two-pass rows: SIFT and ORB without KSI and with the paper's KSI
    /// (per encoder).
    pub two_pass: bool,
}

/// Options of [`crate::eval_matching`].
#[derive(Debug, Clone)]
pub struct EvalOptions {
    /// Use at most this many frames per session (0 = all).
    pub frames_limit: usize,
    /// Which frames are paired (default: consecutive frames).
    pub pairing: PairRule,
    /// The rows.
    pub configs: Vec<ConfigSpec>,
    /// SIFT options (default: at most 2000 keypoints).
    pub sift: SiftOptions,
    /// ORB options (default: at most 2000 keypoints).
    pub orb: OrbOptions,
    /// Matcher: MNN with ratio 0.8 (both descriptor kinds).
    pub matching: MatchOptions,
    /// Keypoint-to-instance assignment (radius 2).
    pub assign: AssignOptions,
    /// Semantic classes (trunk + building).
    pub classes: ClassSet,
    /// The random-projection mask encoder (rows with [`EncoderKind::RandomProjection`]).
    pub encoder: RandomProjectionConfig,
    /// The trained mask encoder (rows with [`EncoderKind::Trained`]), e.g. an
    /// `ksi_encoder::OnnxMaskEncoder`.
    pub trained_encoder: Option<SharedEncoder>,
    /// Which instance owns a pixel where masks overlap.
    pub overlap: Overlap,
    /// Seed of the sign-code hyperplanes for binary enrichment.
    pub sign_code_seed: u64,
    /// A match is correct for (b) when its reprojection error is below this, pixels.
    pub reprojection_threshold_px: f64,
    /// Fail (instead of excluding (b) with a note) when a session has no poses or no depth.
    pub require_geometry: bool,
    /// Show a progress bar on stderr.
    pub progress: bool,
    /// Frames decoded and described at once per session (bounds memory; >= 2).
    pub window: usize,
    /// The float rows' features and the matcher (default SIFT and MNN).
    pub pipeline: crate::run::Pipeline,
}

impl Default for EvalOptions {
    fn default() -> Self {
        Self {
            frames_limit: 0,
            pairing: PairRule::default(),
            configs: ConfigSpec::paper(),
            sift: SiftOptions { max_keypoints: 2000, ..SiftOptions::default() },
            orb: OrbOptions { max_keypoints: 2000, ..OrbOptions::default() },
            matching: MatchOptions { ratio: 0.8, mutual: true, max_distance: None },
            assign: AssignOptions { radius: 2 },
            classes: ClassSet::default(),
            // Blurred input (16 cells = 80 px at 640 wide): measured on the default world, the
            // unblurred projection gives the same trunk unrelated embeddings in consecutive
            // frames and KSI then loses matches; with the blur it gains (see the README).
            encoder: RandomProjectionConfig { smoothing: ksi_semantic::DEFAULT_SMOOTHING, ..RandomProjectionConfig::default() },
            trained_encoder: None,
            overlap: Overlap::FrontMost,
            sign_code_seed: 0x5349_474E,
            reprojection_threshold_px: 3.0,
            require_geometry: false,
            progress: false,
            window: 8,
            pipeline: crate::run::Pipeline::default(),
        }
    }
}

impl EvalOptions {
    /// Appends the variant rows (kept in a stable order after the paper rows of their descriptor).
    pub fn with_variants(mut self, v: &Variants) -> Self {
        let base = EnrichOptions::default();
        let encoders: &[EncoderKind] =
            if v.trained { &[EncoderKind::RandomProjection, EncoderKind::Trained] } else { &[EncoderKind::RandomProjection] };
        let mut sift_extra = Vec::new();
        let mut orb_extra = Vec::new();
        fn push(list: &mut Vec<ConfigSpec>, existing: &[ConfigSpec], c: ConfigSpec) {
            if !existing.contains(&c) && !list.contains(&c) {
                list.push(c);
            }
        }
        if v.two_pass {
            push(&mut sift_extra, &self.configs, ConfigSpec::sift().two_pass());
            push(&mut orb_extra, &self.configs, ConfigSpec::orb().two_pass());
        }
        for &e in encoders {
            let sift = |o: EnrichOptions| ConfigSpec::sift_ksi(o).with_encoder(e);
            push(&mut sift_extra, &self.configs, sift(base));
            push(&mut orb_extra, &self.configs, ConfigSpec::orb_ksi(BinaryFusion::Xor).with_encoder(e));
            for &a in &v.alphas {
                push(&mut sift_extra, &self.configs, sift(EnrichOptions { alpha: a, ..base }));
            }
            if v.normalisation {
                push(&mut sift_extra, &self.configs, sift(EnrichOptions { normalize_descriptor: false, ..base }));
                push(&mut sift_extra, &self.configs, sift(EnrichOptions { normalize_embedding: true, ..base }));
                push(
                    &mut sift_extra,
                    &self.configs,
                    sift(EnrichOptions { normalize_descriptor: false, normalize_embedding: true, ..base }),
                );
            }
            if v.concat {
                push(&mut sift_extra, &self.configs, sift(EnrichOptions { fusion: Fusion::Concat, ..base }));
            }
            if v.orb_append {
                push(&mut orb_extra, &self.configs, ConfigSpec::orb_ksi(BinaryFusion::Append).with_encoder(e));
            }
            if v.two_pass {
                push(&mut sift_extra, &self.configs, sift(base).two_pass());
                push(&mut orb_extra, &self.configs, ConfigSpec::orb_ksi(BinaryFusion::Xor).with_encoder(e).two_pass());
            }
        }
        let last_sift = self.configs.iter().rposition(|c| c.descriptor == Descriptor::Sift).map_or(0, |i| i + 1);
        let tail = self.configs.split_off(last_sift);
        self.configs.extend(sift_extra);
        self.configs.extend(tail);
        self.configs.extend(orb_extra);
        self
    }
}
