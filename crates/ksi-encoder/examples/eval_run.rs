//! `ksi eval matching --encoder` as an example (same library calls): the matching experiment
//! with the random projection (RP) and a trained ONNX mask encoder (AE), every ablation row.
//!
//! `cargo run --release -p ksi-encoder --example eval_run -- <out_dir> --encoder enc.onnx
//! [--two-pass] [--alphas 0.5,2] [--frames N] [--ratio 0.8] <session>...`

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result};
use ksi_eval::{EvalOptions, SharedEncoder, Variants, eval_matching_cmd_with};

fn main() -> Result<()> {
    let mut args = std::env::args().skip(1);
    let (mut out, mut encoder, mut two_pass, mut alphas, mut frames, mut ratio, mut sessions) =
        (None, None, false, vec![0.5f32, 2.0], 0usize, 0.8f32, Vec::new());
    while let Some(a) = args.next() {
        match a.as_str() {
            "--encoder" => encoder = Some(PathBuf::from(args.next().context("--encoder needs a file")?)),
            "--two-pass" => two_pass = true,
            "--alphas" => alphas = args.next().context("--alphas")?.split(',').map(str::parse).collect::<Result<_, _>>()?,
            "--frames" => frames = args.next().context("--frames")?.parse()?,
            "--ratio" => ratio = args.next().context("--ratio")?.parse()?,
            _ if out.is_none() => out = Some(PathBuf::from(a)),
            _ => sessions.push(PathBuf::from(a)),
        }
    }
    let out = out.context("usage: eval_run <out_dir> --encoder enc.onnx <session>...")?;
    let path = encoder.context("--encoder is required")?;
    let enc = ksi_encoder::OnnxMaskEncoder::load(&path).with_context(|| format!("loading {}", path.display()))?;
    let mut opts =
        EvalOptions { frames_limit: frames, progress: true, trained_encoder: Some(SharedEncoder(Arc::new(enc))), ..EvalOptions::default() }
            .with_variants(&Variants { alphas, normalisation: true, concat: true, orb_append: true, trained: true, two_pass });
    opts.matching.ratio = ratio;
    let t = std::time::Instant::now();
    let md = eval_matching_cmd_with(&sessions, Some(&out), &opts)?;
    eprintln!("evaluated in {:.1} s; wrote {}/matching.md and matching.json", t.elapsed().as_secs_f64(), out.display());
    println!("{md}");
    Ok(())
}
