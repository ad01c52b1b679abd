//! Times the whole per-image KSI step with the paper's encoder ([`ksi_encoder::bench::ksi_step`];
//! the same as `ksi bench ksi`):
//! `cargo run --release -p ksi-encoder --example ksi_step_bench -- [--encoder enc.onnx] [--reps 21]`
//! (without --encoder: the paper's architecture with seeded random weights, D = 128).

use anyhow::{Context, Result};
use ksi_encoder::bench::{KsiStepSizes, ksi_step};

fn main() -> Result<()> {
    let mut args = std::env::args().skip(1);
    let (mut path, mut sizes) = (None, KsiStepSizes::default());
    while let Some(a) = args.next() {
        match a.as_str() {
            "--encoder" => path = Some(std::path::PathBuf::from(args.next().context("--encoder needs a file")?)),
            "--reps" => sizes.reps = args.next().context("--reps needs a value")?.parse().context("--reps")?,
            other => anyhow::bail!("unknown argument {other}"),
        }
    }
    println!("{}", ksi_step(path.as_deref(), sizes)?);
    Ok(())
}
