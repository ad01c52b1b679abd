//! Embedding stability of ONNX mask encoders (and the random projection) on sessions with
//! track ids and GT poses: consecutive frames, a 1 m baseline, and the first session against
//! each later one by pose.
//!
//! `cargo run --release -p ksi-encoder --example stability_run -- [--frames N] [--baseline 1]
//! [--radius 0.5] [--encoder LABEL=enc.onnx]... <session>...`

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use ksi_encoder::OnnxMaskEncoder;
use ksi_eval::{Pairing, embedding_stability_paired, stability_markdown};
use ksi_semantic::{ClassSet, MaskEncoder, RandomProjectionConfig, RandomProjectionEncoder};

fn main() -> Result<()> {
    let mut args = std::env::args().skip(1);
    let (mut frames, mut baseline, mut radius) = (0usize, 1.0f64, 0.5f64);
    let mut encoders: Vec<(String, OnnxMaskEncoder)> = Vec::new();
    let mut sessions: Vec<PathBuf> = Vec::new();
    while let Some(a) = args.next() {
        match a.as_str() {
            "--frames" => frames = args.next().context("--frames N")?.parse()?,
            "--baseline" => baseline = args.next().context("--baseline M")?.parse()?,
            "--radius" => radius = args.next().context("--radius M")?.parse()?,
            "--encoder" => {
                let v = args.next().context("--encoder LABEL=FILE")?;
                let (label, path) = v.split_once('=').context("--encoder LABEL=FILE")?;
                encoders.push((label.to_string(), OnnxMaskEncoder::load(path.as_ref()).with_context(|| format!("--encoder {path}"))?));
            }
            s if s.starts_with("--") => bail!("unknown option {s}"),
            s => sessions.push(PathBuf::from(s)),
        }
    }
    if sessions.is_empty() {
        bail!("usage: stability_run [--frames N] [--encoder LABEL=FILE]... <session>...");
    }
    let rp = RandomProjectionEncoder::new(RandomProjectionConfig::default())?;
    let rp_blur = RandomProjectionEncoder::new(RandomProjectionConfig { smoothing: 16, ..RandomProjectionConfig::default() })?;
    let mut list: Vec<(&str, &dyn MaskEncoder)> = vec![("RP", &rp), ("RP blur 16", &rp_blur)];
    for (l, e) in &encoders {
        list.push((l.as_str(), e));
    }
    let t = std::time::Instant::now();
    let rows = embedding_stability_paired(
        &sessions,
        &list,
        &ClassSet::default(),
        frames,
        &[Pairing::Consecutive, Pairing::Baseline(baseline), Pairing::CrossSession(radius)],
    )?;
    println!("{}", stability_markdown(&rows));
    eprintln!("{:.1} s", t.elapsed().as_secs_f64());
    Ok(())
}
