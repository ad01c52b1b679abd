//! `ksi train-encoder` and the trained-encoder options of `ksi eval matching` (`--encoder`).
//!
//! A thin shell over `ksi_encoder` (hand-written argument handling only; the work is the
//! library's): collects the sessions' instance masks, trains the paper's autoencoder with
//! candle, writes the encoder as ONNX atomically, and prints the loss curve and what it wrote.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use ksi_core::Class;
use ksi_encoder::{AutoencoderConfig, ClassSet, OnnxMaskEncoder, TrainEncoderOptions, TrainOptions, train_encoder};
use ksi_eval::SharedEncoder;

/// Arguments of `ksi train-encoder`.
#[derive(Debug, Clone, clap::Args)]
pub struct TrainEncoderArgs {
    /// Session folders whose instance masks are trained on.
    #[arg(required = true)]
    pub sessions: Vec<PathBuf>,
    /// Output ONNX file (the encoder half: `mask` [N,1,128,128] -> `embedding` [N,D]).
    #[arg(long)]
    pub out: PathBuf,
    /// Embedding length D; equal to the descriptor width for additive fusion (128 SIFT, 256 SuperPoint).
    #[arg(long, default_value_t = 128)]
    pub dim: usize,
    /// Channels of the three encoder convolutions (the paper: 32,64,128).
    #[arg(long, value_delimiter = ',', default_value = "32,64,128")]
    pub channels: Vec<usize>,
    /// Passes over the masks.
    #[arg(long, default_value_t = 10)]
    pub epochs: usize,
    /// Masks per Adam step.
    #[arg(long, default_value_t = 32)]
    pub batch: usize,
    /// Adam learning rate.
    #[arg(long, default_value_t = 1e-3)]
    pub lr: f64,
    /// Seed of the initial weights, the batch order and the mask subset.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Train on a seeded subset of at most this many masks (0 = all).
    #[arg(long, default_value_t = 4000)]
    pub max_masks: usize,
    /// Stop after this many Adam steps in total (0 = epochs x batches).
    #[arg(long, default_value_t = 0)]
    pub max_steps: usize,
    /// Classes whose masks are used.
    #[arg(long, value_delimiter = ',', default_value = "trunk,building")]
    pub classes: Vec<String>,
}

/// Parses class names (`trunk,building`) into a [`ClassSet`]; an unknown name is an error
/// listing the known ones.
pub fn parse_classes(names: &[String]) -> Result<ClassSet> {
    let mut classes = Vec::new();
    for n in names.iter().filter(|n| !n.trim().is_empty()) {
        let c: Class = n.parse().map_err(|e: String| anyhow::anyhow!("--classes: {e}"))?;
        classes.push(c);
    }
    if classes.is_empty() {
        bail!("--classes: no class given");
    }
    Ok(ClassSet::of(&classes))
}

impl TrainEncoderArgs {
    /// The library options these arguments stand for.
    pub fn options(&self) -> Result<TrainEncoderOptions> {
        let channels: [usize; 3] =
            self.channels.as_slice().try_into().map_err(|_| anyhow::anyhow!("--channels needs three values, got {:?}", self.channels))?;
        Ok(TrainEncoderOptions {
            train: TrainOptions {
                model: AutoencoderConfig { dim: self.dim, channels },
                epochs: self.epochs,
                batch: self.batch,
                lr: self.lr,
                seed: self.seed,
                max_steps: self.max_steps,
                progress: true,
            },
            max_masks: self.max_masks,
            classes: parse_classes(&self.classes)?,
        })
    }
}

/// Runs `ksi train-encoder`; returns the summary to print.
pub fn train_encoder_cmd(args: &TrainEncoderArgs) -> Result<String> {
    let opts = args.options()?;
    if args.out.is_dir() {
        bail!("--out {}: is a directory, expected an .onnx file path", args.out.display());
    }
    let (report, meta) = train_encoder(&args.sessions, &args.out, &opts).context("ksi train-encoder")?;
    let mut s = format!(
        "trained on {} masks ({} available) of {} in {:.1} s, {} steps\n",
        report.masks,
        meta.get("ksi.masks_available").unwrap_or("?"),
        meta.get("ksi.classes").unwrap_or("?"),
        report.seconds,
        report.step_losses.len()
    );
    for (e, l) in report.epoch_losses.iter().enumerate() {
        s.push_str(&format!("epoch {:>3}: mean BCE {l:.5}\n", e + 1));
    }
    s.push_str(&format!(
        "wrote {} (D = {}, embedding norm median {})",
        args.out.display(),
        opts.train.model.dim,
        meta.get("ksi.embedding_norm_median").unwrap_or("?")
    ));
    Ok(s)
}

/// Loads an ONNX mask encoder for `ksi eval matching --encoder`.
pub fn load_trained_encoder(path: &Path) -> Result<SharedEncoder> {
    let enc = OnnxMaskEncoder::load(path).with_context(|| format!("--encoder {}", path.display()))?;
    Ok(SharedEncoder(Arc::new(enc)))
}

/// The embedding-stability table of `ksi eval matching --encoder` (RP and the trained encoder
/// on the same frames as the experiment); also written to `<out>/stability.json` with `out`.
pub fn stability_section(sessions: &[PathBuf], opts: &ksi_eval::EvalOptions, out: Option<&Path>) -> Result<String> {
    let rp = ksi_semantic::RandomProjectionEncoder::new(opts.encoder).context("random-projection encoder")?;
    let rp_dyn: &dyn ksi_semantic::MaskEncoder = &rp;
    let mut encoders: Vec<(&str, &dyn ksi_semantic::MaskEncoder)> = vec![("RP", rp_dyn)];
    if let Some(t) = &opts.trained_encoder {
        encoders.push(("AE", t.0.as_ref()));
    }
    let rows = ksi_eval::embedding_stability(sessions, &encoders, &opts.classes, opts.frames_limit)?;
    if let Some(dir) = out {
        let path = dir.join("stability.json");
        let text = serde_json::to_string_pretty(&rows)?;
        ksi_core::io::write_atomic(&path, text.as_bytes()).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(ksi_eval::stability_markdown(&rows))
}
