//! `ksi train-encoder` and the trained-encoder options of `ksi eval matching` (`--encoder`).
//!
//! A thin shell over `ksi_encoder` (hand-written argument handling only; the work is the
//! library's): collects the sessions' instance masks, trains the paper's autoencoder
//! (`--objective reconstruction`, the default) or the identity encoder (`--objective identity`)
//! with candle, writes the encoder as ONNX atomically, and prints the loss curve and what it
//! wrote.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use ksi_core::Class;
use ksi_encoder::{
    AutoencoderConfig, ClassSet, IdentityDataOptions, IdentityOptions, InputVariant, Objective, OnnxMaskEncoder, TrackSource,
    TrainEncoderOptions, TrainOptions, TrainOutcome, train_encoder,
};
use ksi_eval::SharedEncoder;

/// Arguments of `ksi train-encoder`.
#[derive(Debug, Clone, clap::Args)]
pub struct TrainEncoderArgs {
    /// Session folders whose instance masks are trained on.
    #[arg(required = true)]
    pub sessions: Vec<PathBuf>,
    /// Output ONNX file (the encoder half: `mask` [N,C,S,S] -> `embedding` [N,D]).
    #[arg(long)]
    pub out: PathBuf,
    /// `reconstruction` (the paper's autoencoder) or `identity` (same instance near across
    /// frames and months, neighbours far; InfoNCE over frame pairs).
    #[arg(long, default_value = "reconstruction")]
    pub objective: String,
    /// Network input: `full-mask` (the paper's), `mask-crop` (box crop + normalised box) or
    /// `mask-image-crop` (also the grey patch). Default: full-mask for reconstruction, mask-crop
    /// for identity.
    #[arg(long)]
    pub input: Option<String>,
    /// Identity: Adam steps.
    #[arg(long, default_value_t = 600)]
    pub steps: usize,
    /// Identity: frame pairs per Adam step.
    #[arg(long, default_value_t = 8)]
    pub pairs_per_step: usize,
    /// Identity: InfoNCE temperature.
    #[arg(long, default_value_t = 0.1)]
    pub temperature: f64,
    /// Identity: track ids from `auto` (annotations if present, else association),
    /// `annotations` or `association` (temporal association of consecutive frames).
    #[arg(long, default_value = "auto")]
    pub tracks: String,
    /// Identity: use at most this many frames of each session (0 = all).
    #[arg(long, default_value_t = 0)]
    pub max_frames: usize,
    /// Identity: largest camera-centre distance of a frame pair within a session, metres.
    #[arg(long, default_value_t = 2.0)]
    pub max_baseline: f64,
    /// Embedding length D; equal to the descriptor width for additive fusion (128 SIFT, 256 SuperPoint).
    #[arg(long, default_value_t = 128)]
    pub dim: usize,
    /// Channels of the three encoder convolutions (the paper: 32,64,128).
    #[arg(long, value_delimiter = ',', default_value = "32,64,128")]
    pub channels: Vec<usize>,
    /// Reconstruction: passes over the masks.
    #[arg(long, default_value_t = 10)]
    pub epochs: usize,
    /// Masks per Adam step.
    #[arg(long, default_value_t = 32)]
    pub batch: usize,
    /// Adam learning rate (both objectives).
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
        let objective = Objective::parse(&self.objective)?;
        let input = match (&self.input, objective) {
            (Some(v), _) => InputVariant::parse(v)?,
            (None, Objective::Reconstruction) => InputVariant::FullMask,
            (None, Objective::Identity) => InputVariant::MaskCrop,
        };
        Ok(TrainEncoderOptions {
            objective,
            identity_data: IdentityDataOptions {
                tracks: TrackSource::parse(&self.tracks)?,
                max_frames: self.max_frames,
                max_baseline_m: self.max_baseline,
                ..IdentityDataOptions::default()
            },
            identity: IdentityOptions {
                steps: self.steps,
                pairs_per_step: self.pairs_per_step,
                lr: self.lr,
                temperature: self.temperature,
                ..IdentityOptions::default()
            },
            train: TrainOptions {
                model: AutoencoderConfig { dim: self.dim, channels, input },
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
    let (outcome, meta) = train_encoder(&args.sessions, &args.out, &opts).context("ksi train-encoder")?;
    let report = match outcome {
        TrainOutcome::Reconstruction(r) => r,
        TrainOutcome::Identity(r) => {
            let g = |k: &str| meta.get(k).unwrap_or("?").to_string();
            return Ok(format!(
                "identity encoder ({}) on {} instances, {} frame pairs, tracks from {}{}
                 {} steps in {:.1} s, InfoNCE {} -> {} (mean of the last 20)
                 on the training pairs: rank-1 {:.1} %, unit-embedding L2 same {:.3} / nearest other {:.3}
                 fusion weight a = {} (SIFT match L2 median {} / sqrt(same x other)), applied in the graph
                 wrote {} (D = {})",
                g("ksi.input_variant"),
                r.instances,
                g("ksi.frame_pairs"),
                g("ksi.track_source"),
                meta.get("ksi.association").map(|a| format!(" ({a})")).unwrap_or_default(),
                r.step_losses.len(),
                r.seconds,
                g("ksi.first_loss"),
                g("ksi.final_loss"),
                100.0 * r.rank1,
                r.same_l2_median,
                r.other_l2_median,
                g("ksi.fusion_weight"),
                g("ksi.descriptor_match_l2_median"),
                args.out.display(),
                opts.train.model.dim
            ));
        }
    };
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
/// on the same frames as the experiment): consecutive frames, and when every session has GT
/// poses also a 1 m baseline and the first session against each later one by pose (0.5 m);
/// also written to `<out>/stability.json` with `out`.
pub fn stability_section(sessions: &[PathBuf], opts: &ksi_eval::EvalOptions, out: Option<&Path>) -> Result<String> {
    let rp = ksi_semantic::RandomProjectionEncoder::new(opts.encoder).context("random-projection encoder")?;
    let rp_dyn: &dyn ksi_semantic::MaskEncoder = &rp;
    let mut encoders: Vec<(&str, &dyn ksi_semantic::MaskEncoder)> = vec![("RP", rp_dyn)];
    if let Some(t) = &opts.trained_encoder {
        encoders.push(("AE", t.0.as_ref()));
    }
    let has_poses = sessions.iter().all(|p| ksi_core::Session::open(p).ok().and_then(|s| s.read_poses().ok().flatten()).is_some());
    let mut pairings = vec![ksi_eval::Pairing::Consecutive];
    if has_poses {
        pairings.extend([ksi_eval::Pairing::Baseline(1.0), ksi_eval::Pairing::CrossSession(0.5)]);
    }
    let rows = ksi_eval::embedding_stability_paired(sessions, &encoders, &opts.classes, opts.frames_limit, &pairings)?;
    if let Some(dir) = out {
        let path = dir.join("stability.json");
        let text = serde_json::to_string_pretty(&rows)?;
        ksi_core::io::write_atomic(&path, text.as_bytes()).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(ksi_eval::stability_markdown(&rows))
}
