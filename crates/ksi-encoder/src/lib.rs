//! The KSI mask autoencoder: train it on sessions' instance masks, export its encoder to ONNX,
//! and run any ONNX mask encoder as a [`ksi_semantic::MaskEncoder`].
//!
//! Takes session folders with instance annotations; gives an ONNX file (`mask` `[N,C,S,S]`
//! -> `embedding` `[N,D]`) whose metadata records what produced it, and [`OnnxMaskEncoder`], the
//! inference path that loads it (or a PyTorch export of the same layout) through
//! `ksi_onnx::OnnxModel`. Two objectives ([`Objective`]): the paper's reconstruction and the
//! identity objective (same instance near, neighbours far). Stages, each usable alone:
//! 1. [`collect_masks`]: masks of the chosen classes as 128 x 128 coverage grids ([`MaskSet`]);
//!    or [`collect_identity`]: instances with track ids (annotations or temporal
//!    association, [`associate`]) grouped into frame pairs ([`IdentitySet`]), for one of the
//!    [`InputVariant`]s;
//! 2. [`train`]: the paper's autoencoder ([`Autoencoder`], [`AutoencoderConfig`]) trained with a
//!    BCE reconstruction loss and Adam ([`TrainOptions`], [`TrainReport`]); or
//!    [`train_identity`]: the encoder trained with a symmetric InfoNCE loss over frame pairs,
//!    and the fusion weight derived from the data ([`IdentityReport`]);
//! 3. [`encoder_onnx`] / [`write_encoder_onnx`]: the encoder half as ONNX;
//! 4. [`OnnxMaskEncoder`]: embeddings at inference time.
//!
//! Training wraps candle (candle-core + candle-nn, CPU, default features), the well-kept pure-Rust
//! tensor library with autograd; the ONNX protobuf is written with hand-declared prost structs
//! (only the fields a feed-forward graph needs) so the trainer depends on no inference engine.

pub mod associate;
pub mod bench;
mod data;
mod export;
mod identity;
mod input;
mod model;
mod onnx_encoder;
pub mod onnx_pb;
mod train;

use std::path::{Path, PathBuf};

pub use data::{MaskSet, collect_masks};
pub use export::{
    ExportMetadata, INPUT_NAME, NORM_EPS, OUTPUT_NAME, PRODUCER, encoder_onnx, encoder_onnx_scaled, utc_now_iso, write_encoder_onnx,
};
pub use identity::{
    AssociationCheck, FramePair, IdentityDataOptions, IdentityFrame, IdentityOptions, IdentityReport, IdentitySet, TrackSource,
    collect_identity, descriptor_match_median, fusion_weight, identity_statistics, train_identity,
};
pub use input::{CROP_SIDE, GreyFrame, InputVariant, prepare_input, prepare_into};
pub use model::{Autoencoder, AutoencoderConfig, SIDE};
pub use onnx_encoder::OnnxMaskEncoder;
pub use train::{TrainOptions, TrainReport, train, train_model};

pub use ksi_semantic::ClassSet;

/// Errors of this crate; each names the input at fault.
#[derive(Debug, thiserror::Error)]
pub enum EncoderError {
    /// Reading a session or an annotation failed.
    #[error("{context}: {message}")]
    Data {
        /// Session, frame or file.
        context: String,
        /// What went wrong.
        message: String,
    },
    /// No mask of the chosen classes in the sessions.
    #[error("no {classes} masks in {sessions:?}: nothing to train on")]
    NoMasks {
        /// Session folders searched.
        sessions: Vec<String>,
        /// Classes asked for.
        classes: String,
    },
    /// An option is out of range.
    #[error("option {name}: {message}")]
    Option {
        /// Option name.
        name: &'static str,
        /// What is wrong.
        message: String,
    },
    /// A buffer does not have the required size.
    #[error("{what}: expected {expected}, got {got}")]
    Shape {
        /// Which input.
        what: String,
        /// Required value.
        expected: usize,
        /// Value found.
        got: usize,
    },
    /// The loss became NaN or infinite.
    #[error("training diverged at step {step} (loss {loss}); try a smaller --lr")]
    Diverged {
        /// Step index.
        step: usize,
        /// Loss value.
        loss: f32,
    },
    /// A tensor operation failed.
    #[error("candle: {0}")]
    Candle(#[from] candle_core::Error),
    /// A model does not have the mask-encoder layout.
    #[error("mask encoder {model}: {message}")]
    Model {
        /// Model path or label.
        model: String,
        /// What is wrong.
        message: String,
    },
    /// Loading or running an ONNX model failed.
    #[error(transparent)]
    Onnx(#[from] ksi_onnx::OnnxError),
    /// Mask resampling failed.
    #[error(transparent)]
    Semantic(#[from] ksi_semantic::SemanticError),
}

/// Result alias of this crate.
pub type Result<T, E = EncoderError> = std::result::Result<T, E>;

/// What the encoder is trained for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Objective {
    /// The paper's: reconstruct the full-image mask (BCE), faithful row.
    #[default]
    Reconstruction,
    /// The same instance near across frames and months, its neighbours far (InfoNCE).
    Identity,
}

impl Objective {
    /// Parses `reconstruction` or `identity`.
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "reconstruction" => Ok(Self::Reconstruction),
            "identity" => Ok(Self::Identity),
            _ => Err(EncoderError::Option { name: "objective", message: format!("unknown `{s}` (reconstruction, identity)") }),
        }
    }
    /// Name on the command line and in the metadata.
    pub fn name(self) -> &'static str {
        match self {
            Self::Reconstruction => "reconstruction",
            Self::Identity => "identity",
        }
    }
}

/// Options of [`train_encoder`] (the `ksi train-encoder` command).
#[derive(Debug, Clone)]
pub struct TrainEncoderOptions {
    /// The objective (reconstruction by default, the paper's).
    pub objective: Objective,
    /// Reconstruction training options (model sizes, epochs, batch, lr, seed, progress); the
    /// model sizes, seed and progress are also used by the identity objective.
    pub train: TrainOptions,
    /// Keep at most this many masks (0 = all), chosen with `train.seed` (reconstruction).
    pub max_masks: usize,
    /// Classes whose masks are used (default trunk + building).
    pub classes: ClassSet,
    /// Identity objective: data (input variant, track source, pairs).
    pub identity_data: IdentityDataOptions,
    /// Identity objective: steps, pairs per step, lr, temperature.
    pub identity: IdentityOptions,
}

impl Default for TrainEncoderOptions {
    fn default() -> Self {
        Self {
            objective: Objective::Reconstruction,
            train: TrainOptions::default(),
            max_masks: 4000,
            classes: ClassSet::default(),
            identity_data: IdentityDataOptions::default(),
            identity: IdentityOptions::default(),
        }
    }
}

/// What [`train_encoder`] did, per objective.
#[derive(Debug, Clone)]
pub enum TrainOutcome {
    /// The paper's autoencoder.
    Reconstruction(TrainReport),
    /// The identity encoder, with its data set's summary.
    Identity(IdentityReport),
}

/// Collects the data from `sessions`, trains with `opts.objective`, writes the encoder to `out`
/// (ONNX, atomically) and returns the report and the metadata written.
pub fn train_encoder(sessions: &[PathBuf], out: &Path, opts: &TrainEncoderOptions) -> Result<(TrainOutcome, ExportMetadata)> {
    match opts.objective {
        Objective::Reconstruction => {
            if opts.train.model.input != InputVariant::FullMask {
                return Err(EncoderError::Option {
                    name: "input",
                    message: "the reconstruction objective (the paper's) trains on the full-image mask only".into(),
                });
            }
            let data = collect_masks(sessions, &opts.classes, opts.max_masks, opts.train.seed, opts.train.progress)?;
            let (model, report) = train(&data, &opts.train)?;
            let meta = metadata(&model, &data, &report, opts);
            write_encoder_onnx(out, &model, &meta, None)?;
            Ok((TrainOutcome::Reconstruction(report), meta))
        }
        Objective::Identity => {
            let dopts = IdentityDataOptions {
                input: opts.train.model.input,
                classes: opts.classes,
                progress: opts.train.progress,
                ..opts.identity_data.clone()
            };
            let data = collect_identity(sessions, &dopts)?;
            let iopts =
                IdentityOptions { model: opts.train.model, seed: opts.train.seed, progress: opts.train.progress, ..opts.identity.clone() };
            let (model, report) = train_identity(&data, &iopts)?;
            let a = report.fusion_weight.ok_or_else(|| EncoderError::Data {
                context: data.sessions.join(","),
                message: "no SIFT matches between consecutive frames of the first session: cannot derive the fusion weight".into(),
            })?;
            let meta = identity_metadata(&model, &data, &report, &iopts, a);
            write_encoder_onnx(out, &model, &meta, Some(a))?;
            Ok((TrainOutcome::Identity(report), meta))
        }
    }
}

/// The metadata recorded in an exported identity encoder.
pub fn identity_metadata(
    model: &Autoencoder,
    data: &IdentitySet,
    report: &IdentityReport,
    opts: &IdentityOptions,
    a: f32,
) -> ExportMetadata {
    let mut m = ExportMetadata::default();
    let cfg = model.config();
    let f = |x: f64| format!("{x:.4}");
    m.set("producer", format!("{PRODUCER} {} (ksi train-encoder --objective identity)", env!("CARGO_PKG_VERSION")))
        .set("ksi.tool_version", env!("CARGO_PKG_VERSION"))
        .set("ksi.date", utc_now_iso())
        .set("ksi.objective", "identity")
        .set("ksi.architecture", format!("{} (encoder only; output L2-normalised, times ksi.fusion_weight)", cfg.describe()))
        .set("ksi.dim", cfg.dim)
        .set("ksi.input_variant", cfg.input.name())
        .set("ksi.input", cfg.input.describe())
        .set(
            "ksi.loss",
            "symmetric InfoNCE per frame pair: each shared instance of A against all instances of B (and B against A), cosine / temperature",
        )
        .set("ksi.temperature", opts.temperature)
        .set("ksi.steps", report.step_losses.len())
        .set("ksi.pairs_per_step", opts.pairs_per_step)
        .set("ksi.lr", opts.lr)
        .set("ksi.seed", opts.seed)
        .set("ksi.final_loss", format!("{:.6}", report.step_losses.iter().rev().take(20).sum::<f32>() / report.step_losses.len().clamp(1, 20) as f32))
        .set("ksi.first_loss", format!("{:.6}", report.step_losses.first().copied().unwrap_or(f32::NAN)))
        .set("ksi.train_seconds", format!("{:.1}", report.seconds))
        .set("ksi.instances", data.instances())
        .set("ksi.frame_pairs", format!("{} ({} within sessions, {} across)", data.pairs.len(), data.pair_counts.0, data.pair_counts.1))
        .set("ksi.track_source", data.track_source)
        .set("ksi.sessions", data.sessions.join(","))
        .set("ksi.train_rank1", f(report.rank1))
        .set("ksi.same_l2_median", f(report.same_l2_median))
        .set("ksi.other_l2_median", f(report.other_l2_median))
        .set("ksi.descriptor_match_l2_median", data.descriptor_match_l2_median.map_or("?".into(), f))
        .set("ksi.fusion_weight", format!("{a:.4}"))
        .set(
            "ksi.fusion_weight_rule",
            "a = descriptor_match_l2_median / sqrt(same_l2_median * other_l2_median), clamped to 0.05..4; applied in the graph: fuse with a = 1, SN off",
        )
        .set("ksi.embedding_norm_median", format!("{a:.4}"));
    if let Some(c) = data.association_check {
        m.set(
            "ksi.association",
            format!("{} links, precision {:.3}, recall {:.3} against annotation track ids", c.links, c.precision(), c.recall()),
        );
    }
    m
}

/// The metadata recorded in an exported encoder.
pub fn metadata(model: &Autoencoder, data: &MaskSet, report: &TrainReport, opts: &TrainEncoderOptions) -> ExportMetadata {
    let mut m = ExportMetadata::default();
    let t = &opts.train;
    m.set("producer", format!("{PRODUCER} {} (ksi train-encoder)", env!("CARGO_PKG_VERSION")))
        .set("ksi.tool_version", env!("CARGO_PKG_VERSION"))
        .set("ksi.date", utc_now_iso())
        .set("ksi.architecture", model.config().describe())
        .set("ksi.dim", model.config().dim)
        .set("ksi.objective", "reconstruction")
        .set("ksi.input_variant", model.config().input.name())
        .set("ksi.input", model.config().input.describe())
        .set("ksi.loss", "mean binary cross-entropy of the sigmoid reconstruction")
        .set("ksi.epochs", report.epoch_losses.len())
        .set("ksi.steps", report.step_losses.len())
        .set("ksi.batch", t.batch)
        .set("ksi.lr", t.lr)
        .set("ksi.seed", t.seed)
        .set("ksi.final_loss", format!("{:.6}", report.final_loss()))
        .set("ksi.epoch_losses", report.epoch_losses.iter().map(|l| format!("{l:.6}")).collect::<Vec<_>>().join(","))
        .set("ksi.train_seconds", format!("{:.1}", report.seconds))
        .set("ksi.masks", data.len())
        .set("ksi.masks_available", data.available)
        .set("ksi.classes", opts.classes.classes().iter().map(|c| c.name()).collect::<Vec<_>>().join(","))
        .set("ksi.sessions", data.sessions.join(","));
    if let Ok(e) = model.embed(&data.grids[..data.len().min(256) * MaskSet::CELLS]) {
        let d = model.config().dim;
        let mut norms: Vec<f32> = e.chunks_exact(d).map(|r| r.iter().map(|x| x * x).sum::<f32>().sqrt()).collect();
        norms.sort_by(f32::total_cmp);
        if let Some(med) = norms.get(norms.len() / 2) {
            m.set("ksi.embedding_norm_median", format!("{med:.4}"));
        }
    }
    m
}

#[cfg(test)]
mod identity_tests;
#[cfg(test)]
mod tests;
