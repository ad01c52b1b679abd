//! The matching experiment on a small real run: March and September, 20 frames each at 0.5 m
//! spacing in the default synthetic world; the paper's four rows plus alpha 0.5 / 2 and the
//! KN/SN, concat and ORB-append variants.
//!
//! `cargo run --release -p ksi-eval --example matching_run -- [world_dir] [out_dir]`
//! (defaults `target/ksi-eval-world` and `target/ksi-eval-out`; the world is generated when
//! `world_dir/march/session.json` is missing).

use std::path::PathBuf;

use anyhow::{Context, Result};
use ksi_eval::{EvalOptions, Variants, eval_matching_cmd_with};

fn main() -> Result<()> {
    let mut args = std::env::args().skip(1);
    let world = PathBuf::from(args.next().unwrap_or_else(|| "target/ksi-eval-world".into()));
    let out = PathBuf::from(args.next().unwrap_or_else(|| "target/ksi-eval-out".into()));
    if !world.join("march/session.json").exists() || !world.join("september/session.json").exists() {
        let cfg = ksi_sim::SimConfig {
            months: vec![ksi_sim::Month::March, ksi_sim::Month::September],
            max_frames: 20,
            ..ksi_sim::SimConfig::default()
        };
        let t = std::time::Instant::now();
        ksi_sim::write_world(&cfg, &world, true).context("generating the world")?;
        eprintln!("world generated in {:.1} s", t.elapsed().as_secs_f64());
    }
    let opts = EvalOptions { progress: true, ..EvalOptions::default() }.with_variants(&Variants {
        alphas: vec![0.5, 2.0],
        normalisation: true,
        concat: true,
        orb_append: true,
    });
    let t = std::time::Instant::now();
    let md = eval_matching_cmd_with(&[world.join("march"), world.join("september")], Some(&out), &opts)?;
    eprintln!("evaluated in {:.1} s; wrote {}/matching.md and matching.json", t.elapsed().as_secs_f64(), out.display());
    println!("{md}");
    Ok(())
}
