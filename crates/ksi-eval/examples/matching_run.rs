//! The matching experiment on a small real run: March and September, 20 frames each at 0.5 m
//! spacing in the default synthetic world; the paper's four rows plus alpha 0.5 / 2 and the
//! KN/SN, concat and ORB-append variants; then a diagnostic of how stable the mask embeddings
//! of one physical object are between consecutive frames.
//!
//! `cargo run --release -p ksi-eval --example matching_run -- [world_dir] [out_dir] [--ratio R]
//! [--two-pass] [--alphas 0.5,2] [--quick] [--max-frames 20]`
//! (defaults `target/ksi-eval-world` and `target/ksi-eval-out`, ratio 0.8; the world (default
//! config, or `--quick`: 1 m spacing; March + September, at most `--max-frames` frames) is
//! generated when `world_dir/march/session.json` is missing). The trained-encoder rows:
//! `ksi eval matching --encoder`, or the `eval_run` example of `ksi-encoder`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use ksi_eval::{EvalOptions, Variants, eval_matching_cmd_with};
use ksi_semantic::{ClassSet, RandomProjectionConfig, RandomProjectionEncoder, SemanticImage};

fn main() -> Result<()> {
    let mut pos = Vec::new();
    let mut ratio = 0.8f32;
    let (mut quick, mut max_frames, mut two_pass, mut alphas) = (false, 20usize, false, vec![0.5f32, 2.0]);
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--ratio" => ratio = args.next().context("--ratio needs a value")?.parse().context("--ratio")?,
            "--quick" => quick = true,
            "--max-frames" => max_frames = args.next().context("--max-frames needs a value")?.parse().context("--max-frames")?,
            "--two-pass" => two_pass = true,
            "--alphas" => {
                alphas = args
                    .next()
                    .context("--alphas needs values")?
                    .split(',')
                    .map(str::parse)
                    .collect::<Result<_, _>>()
                    .context("--alphas")?
            }
            _ => pos.push(a),
        }
    }
    let world = PathBuf::from(pos.first().cloned().unwrap_or_else(|| "target/ksi-eval-world".into()));
    let out = PathBuf::from(pos.get(1).cloned().unwrap_or_else(|| "target/ksi-eval-out".into()));
    if !world.join("march/session.json").exists() || !world.join("september/session.json").exists() {
        let base = if quick { ksi_sim::SimConfig::quick() } else { ksi_sim::SimConfig::default() };
        let cfg = ksi_sim::SimConfig { months: vec![ksi_sim::Month::March, ksi_sim::Month::September], max_frames, ..base };
        let t = std::time::Instant::now();
        ksi_sim::write_world(&cfg, &world, true).context("generating the world")?;
        eprintln!("world generated in {:.1} s", t.elapsed().as_secs_f64());
    }
    let mut opts = EvalOptions { progress: true, ..EvalOptions::default() }.with_variants(&Variants {
        alphas,
        normalisation: true,
        concat: true,
        orb_append: true,
        two_pass,
        ..Variants::default()
    });
    opts.matching.ratio = ratio;
    let sessions = [world.join("march"), world.join("september")];
    let t = std::time::Instant::now();
    let md = eval_matching_cmd_with(&sessions, Some(&out), &opts)?;
    eprintln!("evaluated in {:.1} s; wrote {}/matching.md and matching.json", t.elapsed().as_secs_f64(), out.display());
    println!("{md}");
    for s in &sessions {
        embedding_stability(s)?;
    }
    Ok(())
}

fn cos(a: &[f32], b: &[f32]) -> f64 {
    let (mut ab, mut aa, mut bb) = (0f64, 0f64, 0f64);
    for (x, y) in a.iter().zip(b) {
        ab += (*x * *y) as f64;
        aa += (*x * *x) as f64;
        bb += (*y * *y) as f64;
    }
    ab / (aa.sqrt() * bb.sqrt()).max(1e-12)
}

/// Mean cosine and norms of embeddings of the same track / different tracks in consecutive frames.
fn embedding_stability(path: &Path) -> Result<()> {
    let s = ksi_core::Session::open(path)?;
    let enc = RandomProjectionEncoder::new(RandomProjectionConfig::default())?;
    let sem: Vec<SemanticImage> = (0..s.len())
        .map(|i| -> Result<SemanticImage> {
            let a = s.read_annotations(i)?.context("annotations")?;
            Ok(SemanticImage::from_annotations(&a, &ClassSet::default(), &enc)?)
        })
        .collect::<Result<_>>()?;
    let (mut same, mut diff, mut norms, mut dist_same) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for w in sem.windows(2) {
        for (ka, ia) in w[0].instances.iter().enumerate() {
            let ea = w[0].embedding(ka);
            norms.push(ea.iter().map(|x| (x * x) as f64).sum::<f64>().sqrt());
            for (kb, ib) in w[1].instances.iter().enumerate() {
                let eb = w[1].embedding(kb);
                let c = cos(ea, eb);
                if ia.track_id == ib.track_id {
                    same.push(c);
                    dist_same.push(ea.iter().zip(eb).map(|(x, y)| ((x - y) * (x - y)) as f64).sum::<f64>().sqrt());
                } else {
                    diff.push(c);
                }
            }
        }
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let mut sorted = same.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted.get(sorted.len() / 2).copied().unwrap_or(f64::NAN);
    println!(
        "- {}: RP embeddings, consecutive frames: same object cos mean {:.3} (median {median:.3}, n {}), ||e_A - e_B|| mean {:.3}; \
         different objects cos mean {:.3} (n {}); ||e|| mean {:.3}",
        s.meta.name,
        mean(&same),
        same.len(),
        mean(&dist_same),
        mean(&diff),
        diff.len(),
        mean(&norms)
    );
    Ok(())
}
