//! Experiment configurations (one table row each) and the options of a run.

use ksi_features::{OrbOptions, SiftOptions};
use ksi_match::MatchOptions;
use ksi_semantic::{AssignOptions, BinaryFusion, ClassSet, EnrichOptions, Fusion, RandomProjectionConfig};
use serde::Serialize;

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
    /// Table label.
    pub fn label(&self) -> String {
        match self {
            Ksi::Off => "-".into(),
            Ksi::Float(o) => format!(
                "RP, a={}, KN {}, SN {}, {}",
                o.alpha,
                on_off(o.normalize_descriptor),
                on_off(o.normalize_embedding),
                match o.fusion {
                    Fusion::Add => "add",
                    Fusion::Concat => "concat",
                }
            ),
            Ksi::Binary(f) => format!(
                "RP sign code, {}",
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
}

impl ConfigSpec {
    /// Plain SIFT.
    pub fn sift() -> Self {
        Self { descriptor: Descriptor::Sift, ksi: Ksi::Off }
    }
    /// SIFT with the paper's KSI (a = 1, KN on, SN off, add) or `opts`.
    pub fn sift_ksi(opts: EnrichOptions) -> Self {
        Self { descriptor: Descriptor::Sift, ksi: Ksi::Float(opts) }
    }
    /// Plain ORB.
    pub fn orb() -> Self {
        Self { descriptor: Descriptor::Orb, ksi: Ksi::Off }
    }
    /// ORB with sign-code enrichment.
    pub fn orb_ksi(fusion: BinaryFusion) -> Self {
        Self { descriptor: Descriptor::Orb, ksi: Ksi::Binary(fusion) }
    }
    /// Whether the configuration enriches.
    pub fn uses_ksi(&self) -> bool {
        self.ksi != Ksi::Off
    }
    /// Row name, e.g. `SIFT + MNN + KSI (RP, a=1, KN on, SN off, add)`.
    pub fn name(&self) -> String {
        match self.ksi {
            Ksi::Off => format!("{} + MNN", self.descriptor.label()),
            _ => format!("{} + MNN + KSI ({})", self.descriptor.label(), self.ksi.label()),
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
}

/// Blur radius (grid cells) of the random-projection encoder used by default in the experiment.
pub const DEFAULT_SMOOTHING: usize = 16;

/// Options of [`crate::eval_matching`].
#[derive(Debug, Clone)]
pub struct EvalOptions {
    /// Use at most this many frames per session (0 = all).
    pub frames_limit: usize,
    /// Pair frame `i` with frame `i + pair_step` (1 = consecutive frames).
    pub pair_step: usize,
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
    /// Mask encoder.
    pub encoder: RandomProjectionConfig,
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
}

impl Default for EvalOptions {
    fn default() -> Self {
        Self {
            frames_limit: 0,
            pair_step: 1,
            configs: ConfigSpec::paper(),
            sift: SiftOptions { max_keypoints: 2000, ..SiftOptions::default() },
            orb: OrbOptions { max_keypoints: 2000, ..OrbOptions::default() },
            matching: MatchOptions { ratio: 0.8, mutual: true, max_distance: None },
            assign: AssignOptions { radius: 2 },
            classes: ClassSet::default(),
            // Blurred input (16 cells = 80 px at 640 wide): measured on the default world, the
            // unblurred projection gives the same trunk unrelated embeddings in consecutive
            // frames and KSI then loses matches; with the blur it gains (see the README).
            encoder: RandomProjectionConfig { smoothing: DEFAULT_SMOOTHING, ..RandomProjectionConfig::default() },
            sign_code_seed: 0x5349_474E,
            reprojection_threshold_px: 3.0,
            require_geometry: false,
            progress: false,
            window: 8,
        }
    }
}

impl EvalOptions {
    /// Appends the variant rows (kept in a stable order after the paper rows of their descriptor).
    pub fn with_variants(mut self, v: &Variants) -> Self {
        let base = EnrichOptions::default();
        let mut sift_extra = Vec::new();
        for &a in &v.alphas {
            let c = ConfigSpec::sift_ksi(EnrichOptions { alpha: a, ..base });
            if !self.configs.contains(&c) && !sift_extra.contains(&c) {
                sift_extra.push(c);
            }
        }
        if v.normalisation {
            sift_extra.push(ConfigSpec::sift_ksi(EnrichOptions { normalize_descriptor: false, ..base }));
            sift_extra.push(ConfigSpec::sift_ksi(EnrichOptions { normalize_embedding: true, ..base }));
            sift_extra.push(ConfigSpec::sift_ksi(EnrichOptions { normalize_descriptor: false, normalize_embedding: true, ..base }));
        }
        if v.concat {
            sift_extra.push(ConfigSpec::sift_ksi(EnrichOptions { fusion: Fusion::Concat, ..base }));
        }
        let mut orb_extra = Vec::new();
        if v.orb_append {
            orb_extra.push(ConfigSpec::orb_ksi(BinaryFusion::Append));
        }
        let last_sift = self.configs.iter().rposition(|c| c.descriptor == Descriptor::Sift).map_or(0, |i| i + 1);
        let tail = self.configs.split_off(last_sift);
        self.configs.extend(sift_extra);
        self.configs.extend(tail);
        self.configs.extend(orb_extra);
        self
    }
}
