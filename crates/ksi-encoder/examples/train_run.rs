//! `ksi train-encoder` as an example (same library call), generating the world first if needed:
//! `cargo run --release -p ksi-encoder --example train_run -- <world_dir> --out enc.onnx [--quick]
//! [--epochs 10] [--batch 32] [--lr 1e-3] [--max-masks 4000] [--seed 0] [--max-frames N]`.
//! Trains on every month session of the world (`<world_dir>/<month>/session.json`).

use std::path::PathBuf;

use anyhow::{Context, Result};
use ksi_encoder::{TrainEncoderOptions, TrainOptions, train_encoder};

fn main() -> Result<()> {
    let mut args = std::env::args().skip(1);
    let (mut world, mut out, mut quick, mut max_frames) = (None, PathBuf::from("encoder.onnx"), false, 0usize);
    let mut opts =
        TrainEncoderOptions { train: TrainOptions { progress: true, ..TrainOptions::default() }, ..TrainEncoderOptions::default() };
    while let Some(a) = args.next() {
        let mut val = |name: &str| args.next().with_context(|| format!("{name} needs a value"));
        match a.as_str() {
            "--out" => out = PathBuf::from(val("--out")?),
            "--quick" => quick = true,
            "--epochs" => opts.train.epochs = val("--epochs")?.parse()?,
            "--batch" => opts.train.batch = val("--batch")?.parse()?,
            "--lr" => opts.train.lr = val("--lr")?.parse()?,
            "--seed" => opts.train.seed = val("--seed")?.parse()?,
            "--dim" => opts.train.model.dim = val("--dim")?.parse()?,
            "--max-masks" => opts.max_masks = val("--max-masks")?.parse()?,
            "--max-frames" => max_frames = val("--max-frames")?.parse()?,
            _ => world = Some(PathBuf::from(a)),
        }
    }
    let world = world.context("usage: train_run <world_dir> --out enc.onnx [...]")?;
    let base = if quick { ksi_sim::SimConfig::quick() } else { ksi_sim::SimConfig::default() };
    let cfg = ksi_sim::SimConfig { max_frames: if max_frames > 0 { max_frames } else { base.max_frames }, ..base };
    let sessions: Vec<PathBuf> = cfg.months.iter().map(|m| world.join(m.name())).collect();
    if !sessions.iter().all(|s| s.join("session.json").exists()) {
        let t = std::time::Instant::now();
        ksi_sim::write_world(&cfg, &world, true).context("generating the world")?;
        eprintln!("world generated in {:.1} s", t.elapsed().as_secs_f64());
    }
    let (outcome, meta) = train_encoder(&sessions, &out, &opts)?;
    let ksi_encoder::TrainOutcome::Reconstruction(report) = outcome else { anyhow::bail!("expected the reconstruction objective") };
    println!(
        "trained on {} masks ({} available) in {:.1} s, {} steps",
        report.masks,
        meta.get("ksi.masks_available").unwrap_or("?"),
        report.seconds,
        report.step_losses.len()
    );
    for (e, l) in report.epoch_losses.iter().enumerate() {
        println!("epoch {:>3}: mean BCE {l:.5}", e + 1);
    }
    println!("wrote {} (embedding norm median {})", out.display(), meta.get("ksi.embedding_norm_median").unwrap_or("?"));
    Ok(())
}
