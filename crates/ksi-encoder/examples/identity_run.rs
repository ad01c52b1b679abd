//! The identity-encoder experiment without the CLI binary (same library calls as
//! `ksi sim` and `ksi train-encoder --objective identity`):
//!
//! - `identity_run world <out_dir> [--seed 11] [--frames 120] [--spacing 0.5] [--months march,...]`
//!   writes a synthetic world (default: the five months);
//! - `identity_run train <out.onnx> [--input mask-crop] [--steps 600] [--pairs 8] [--tracks auto]
//!   [--max-frames 0] [--channels 32,64,128] [--seed 0] <session>...` trains and prints the report.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use ksi_encoder::{
    AutoencoderConfig, IdentityDataOptions, IdentityOptions, InputVariant, Objective, TrackSource, TrainEncoderOptions, TrainOptions,
    TrainOutcome, train_encoder,
};

fn main() -> Result<()> {
    let mut args = std::env::args().skip(1);
    let cmd = args.next().context("usage: identity_run world|train ...")?;
    let out = PathBuf::from(args.next().context("output path")?);
    let rest: Vec<String> = args.collect();
    let mut it = rest.iter();
    let mut positional = Vec::new();
    let mut opt = std::collections::HashMap::new();
    while let Some(a) = it.next() {
        if let Some(k) = a.strip_prefix("--") {
            opt.insert(k.to_string(), it.next().with_context(|| format!("--{k} needs a value"))?.clone());
        } else {
            positional.push(PathBuf::from(a));
        }
    }
    let get = |k: &str, d: &str| opt.get(k).cloned().unwrap_or_else(|| d.to_string());
    match cmd.as_str() {
        "world" => {
            let months = get("months", "march,april,may,june,september")
                .split(',')
                .map(|m| ksi_sim::Month::parse(m).with_context(|| format!("month {m}")))
                .collect::<Result<Vec<_>>>()?;
            let cfg = ksi_sim::SimConfig {
                seed: get("seed", "11").parse()?,
                max_frames: get("frames", "120").parse()?,
                frame_spacing: get("spacing", "0.5").parse()?,
                months,
                ..ksi_sim::SimConfig::default()
            };
            let t = std::time::Instant::now();
            ksi_sim::write_world(&cfg, &out, true).context("writing the world")?;
            eprintln!("world {} in {:.1} s", out.display(), t.elapsed().as_secs_f64());
        }
        "train" => {
            if positional.is_empty() {
                bail!("no session given");
            }
            let channels: Vec<usize> = get("channels", "32,64,128").split(',').map(str::parse).collect::<Result<_, _>>()?;
            let input = InputVariant::parse(&get("input", "mask-crop"))?;
            let opts = TrainEncoderOptions {
                objective: Objective::Identity,
                train: TrainOptions {
                    model: AutoencoderConfig {
                        dim: get("dim", "128").parse()?,
                        channels: channels.try_into().map_err(|_| anyhow::anyhow!("--channels a,b,c"))?,
                        input,
                    },
                    seed: get("seed", "0").parse()?,
                    progress: true,
                    ..TrainOptions::default()
                },
                identity_data: IdentityDataOptions {
                    tracks: TrackSource::parse(&get("tracks", "auto"))?,
                    max_frames: get("max-frames", "0").parse()?,
                    ..IdentityDataOptions::default()
                },
                identity: IdentityOptions {
                    steps: get("steps", "600").parse()?,
                    pairs_per_step: get("pairs", "8").parse()?,
                    lr: get("lr", "0.001").parse()?,
                    temperature: get("temperature", "0.1").parse()?,
                    ..IdentityOptions::default()
                },
                ..TrainEncoderOptions::default()
            };
            let wall = std::time::Instant::now();
            let cpu0 = cpu_seconds();
            let (outcome, meta) = train_encoder(&positional, &out, &opts)?;
            let TrainOutcome::Identity(r) = outcome else { bail!("expected the identity objective") };
            println!(
                "{}: {} instances, pairs {}, tracks {} {}; {} steps in {:.1} s (training loop); loss {} -> {}; train rank-1 {:.1} %, \
                 same {:.3} other {:.3}, SIFT match {} -> a = {}",
                input.name(),
                r.instances,
                meta.get("ksi.frame_pairs").unwrap_or("?"),
                meta.get("ksi.track_source").unwrap_or("?"),
                meta.get("ksi.association").unwrap_or(""),
                r.step_losses.len(),
                r.seconds,
                meta.get("ksi.first_loss").unwrap_or("?"),
                meta.get("ksi.final_loss").unwrap_or("?"),
                100.0 * r.rank1,
                r.same_l2_median,
                r.other_l2_median,
                meta.get("ksi.descriptor_match_l2_median").unwrap_or("?"),
                meta.get("ksi.fusion_weight").unwrap_or("?"),
            );
            println!("total (data + training + export): wall {:.1} s, CPU {:.1} s", wall.elapsed().as_secs_f64(), cpu_seconds() - cpu0);
        }
        _ => bail!("unknown command {cmd} (world, train)"),
    }
    Ok(())
}

/// User + system CPU seconds of this process so far (Linux `/proc/self/stat`; 0 elsewhere).
fn cpu_seconds() -> f64 {
    let Ok(s) = std::fs::read_to_string("/proc/self/stat") else { return 0.0 };
    // Fields after the command name (which is in parentheses and may contain spaces).
    let Some(rest) = s.rsplit_once(')').map(|(_, r)| r) else { return 0.0 };
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    // utime and stime are fields 14 and 15 of the whole line: 12 and 13 after the name.
    (ticks(11) + ticks(12)) / 100.0
}
