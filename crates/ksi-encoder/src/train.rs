//! Training the autoencoder on a [`MaskSet`] with Adam and the BCE reconstruction loss.
//!
//! Takes masks and [`TrainOptions`]; gives the trained [`Autoencoder`] and a [`TrainReport`]
//! (loss per step and per epoch, time). Mini-batches are drawn from a seeded shuffle per epoch,
//! so a run is reproducible for a given seed and thread count. Wraps candle (autograd, Adam).

use std::time::Instant;

use candle_core::{Device, Tensor};
use candle_nn::{AdamW, Optimizer, ParamsAdamW};
use indicatif::ProgressBar;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use crate::InputVariant;
use crate::model::{Autoencoder, AutoencoderConfig, SIDE};
use crate::{EncoderError, MaskSet, Result};

/// Options of [`train`].
#[derive(Debug, Clone, PartialEq)]
pub struct TrainOptions {
    /// Model sizes (embedding length D, channels).
    pub model: AutoencoderConfig,
    /// Passes over the data. Default 10.
    pub epochs: usize,
    /// Masks per step. Default 32.
    pub batch: usize,
    /// Adam learning rate. Default 1e-3.
    pub lr: f64,
    /// Seed of the initial weights and of the batch order. Default 0.
    pub seed: u64,
    /// Stop after this many steps in total (0 = no limit; for tests and quick looks).
    pub max_steps: usize,
    /// Show a progress bar with the loss on stderr.
    pub progress: bool,
}

impl Default for TrainOptions {
    fn default() -> Self {
        Self { model: AutoencoderConfig::default(), epochs: 10, batch: 32, lr: 1e-3, seed: 0, max_steps: 0, progress: false }
    }
}

/// What a training run did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TrainReport {
    /// Loss of every step (mean BCE of the batch, before the update).
    pub step_losses: Vec<f32>,
    /// Mean step loss of every epoch.
    pub epoch_losses: Vec<f32>,
    /// Masks trained on.
    pub masks: usize,
    /// Wall time, seconds.
    pub seconds: f64,
}

impl TrainReport {
    /// Loss of the last epoch (NaN if none ran).
    pub fn final_loss(&self) -> f32 {
        self.epoch_losses.last().copied().unwrap_or(f32::NAN)
    }
}

/// Trains a new autoencoder (initialised with `opts.seed`) on `data`.
pub fn train(data: &MaskSet, opts: &TrainOptions) -> Result<(Autoencoder, TrainReport)> {
    let model = Autoencoder::new(opts.model, opts.seed)?;
    let report = train_model(&model, data, opts)?;
    Ok((model, report))
}

/// Trains `model` in place on `data`.
pub fn train_model(model: &Autoencoder, data: &MaskSet, opts: &TrainOptions) -> Result<TrainReport> {
    if data.is_empty() {
        return Err(EncoderError::Option { name: "masks", message: "no masks to train on".into() });
    }
    if model.config().input != InputVariant::FullMask {
        return Err(EncoderError::Option {
            name: "input",
            message: "reconstruction trains on the full-image mask (128 x 128 grids) only".into(),
        });
    }
    if opts.batch == 0 {
        return Err(EncoderError::Option { name: "batch", message: "must be at least 1".into() });
    }
    if opts.epochs == 0 {
        return Err(EncoderError::Option { name: "epochs", message: "must be at least 1".into() });
    }
    if !(opts.lr > 0.0 && opts.lr.is_finite()) {
        return Err(EncoderError::Option { name: "lr", message: format!("must be positive and finite, got {}", opts.lr) });
    }
    let t0 = Instant::now();
    let n = data.len();
    let per_epoch = n.div_ceil(opts.batch);
    let total = if opts.max_steps > 0 { (per_epoch * opts.epochs).min(opts.max_steps) } else { per_epoch * opts.epochs };
    let params = ParamsAdamW { lr: opts.lr, beta1: 0.9, beta2: 0.999, eps: 1e-8, weight_decay: 0.0 };
    let mut adam = AdamW::new(model.vars(), params)?;
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed ^ 0x4241_5443);
    let pb = if opts.progress { ProgressBar::new(total as u64) } else { ProgressBar::hidden() };
    pb.set_style(ksi_core::progress::style("steps"));
    let mut report = TrainReport { masks: n, ..TrainReport::default() };
    let mut order: Vec<usize> = (0..n).collect();
    let mut batch = Vec::with_capacity(opts.batch * MaskSet::CELLS);
    'epochs: for epoch in 0..opts.epochs {
        order.shuffle(&mut rng);
        let (mut sum, mut steps) = (0f64, 0usize);
        for chunk in order.chunks(opts.batch) {
            if report.step_losses.len() >= total {
                if steps > 0 {
                    report.epoch_losses.push((sum / steps as f64) as f32);
                }
                break 'epochs;
            }
            batch.clear();
            for &k in chunk {
                batch.extend_from_slice(data.grid(k));
            }
            let x = Tensor::from_slice(&batch, (chunk.len(), 1, SIDE, SIDE), &Device::Cpu)?;
            let loss = model.loss(&x)?;
            adam.backward_step(&loss)?;
            let l = loss.to_scalar::<f32>()?;
            if !l.is_finite() {
                return Err(EncoderError::Diverged { step: report.step_losses.len(), loss: l });
            }
            report.step_losses.push(l);
            sum += l as f64;
            steps += 1;
            pb.inc(1);
            pb.set_message(format!("epoch {}/{} loss {l:.5}", epoch + 1, opts.epochs));
        }
        report.epoch_losses.push((sum / steps.max(1) as f64) as f32);
        pb.println(format!("epoch {:>3}: mean loss {:.5}", epoch + 1, sum / steps.max(1) as f64));
    }
    pb.finish_and_clear();
    report.seconds = t0.elapsed().as_secs_f64();
    Ok(report)
}
