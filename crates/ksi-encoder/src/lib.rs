//! The KSI mask autoencoder: train it on sessions' instance masks, export its encoder to ONNX,
//! and run any ONNX mask encoder as a [`ksi_semantic::MaskEncoder`].
//!
//! Takes session folders with instance annotations; gives an ONNX file (`mask` `[N,1,128,128]`
//! -> `embedding` `[N,D]`) whose metadata records what produced it, and [`OnnxMaskEncoder`], the
//! inference path that loads it (or a PyTorch export of the same layout) through
//! `ksi_onnx::OnnxModel`. Stages, each usable alone:
//! 1. [`collect_masks`]: masks of the chosen classes as 128 x 128 coverage grids ([`MaskSet`]);
//! 2. [`train`]: the paper's autoencoder ([`Autoencoder`], [`AutoencoderConfig`]) trained with a
//!    BCE reconstruction loss and Adam ([`TrainOptions`], [`TrainReport`]);
//! 3. [`encoder_onnx`] / [`write_encoder_onnx`]: the encoder half as ONNX;
//! 4. [`OnnxMaskEncoder`]: embeddings at inference time.
//!
//! Training wraps candle (candle-core + candle-nn, CPU, default features), the well-kept pure-Rust
//! tensor library with autograd; the ONNX protobuf is written with hand-declared prost structs
//! (only the fields a feed-forward graph needs) so the trainer depends on no inference engine.

pub mod bench;
mod data;
mod export;
mod model;
mod onnx_encoder;
pub mod onnx_pb;
mod train;

use std::path::{Path, PathBuf};

pub use data::{MaskSet, collect_masks};
pub use export::{ExportMetadata, INPUT_NAME, OUTPUT_NAME, PRODUCER, encoder_onnx, utc_now_iso, write_encoder_onnx};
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

/// Options of [`train_encoder`] (the `ksi train-encoder` command).
#[derive(Debug, Clone)]
pub struct TrainEncoderOptions {
    /// Training options (model sizes, epochs, batch, lr, seed, progress).
    pub train: TrainOptions,
    /// Keep at most this many masks (0 = all), chosen with `train.seed`.
    pub max_masks: usize,
    /// Classes whose masks are used (default trunk + building).
    pub classes: ClassSet,
}

impl Default for TrainEncoderOptions {
    fn default() -> Self {
        Self { train: TrainOptions::default(), max_masks: 4000, classes: ClassSet::default() }
    }
}

/// Collects masks from `sessions`, trains, writes the encoder to `out` (ONNX, atomically) and
/// returns the report and the metadata written.
pub fn train_encoder(sessions: &[PathBuf], out: &Path, opts: &TrainEncoderOptions) -> Result<(TrainReport, ExportMetadata)> {
    let data = collect_masks(sessions, &opts.classes, opts.max_masks, opts.train.seed, opts.train.progress)?;
    let (model, report) = train(&data, &opts.train)?;
    let meta = metadata(&model, &data, &report, opts);
    write_encoder_onnx(out, &model, &meta)?;
    Ok((report, meta))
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
        .set("ksi.input", "full-image instance mask, area coverage resampled to 128x128, values 0..1")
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
mod tests;
