//! `ksi bench features | match | ksi`: timing of the perception stages (plain `Instant` loops,
//! medians; hand-written so the same numbers come out of the command line without criterion).
//!
//! - `features`: SIFT and ORB extraction (at most 2000 keypoints, as in the experiment) on a
//!   session's real frames, and MNN + ratio 0.8 matching of consecutive frames (SIFT L2, ORB
//!   Hamming). `--json` adds one JSON line with every timing and the image paths, which
//!   `tools/bench_opencv.py` reads to time OpenCV on exactly those images in the same run.
//! - `match`: MNN + ratio on 2000 x 2000 synthetic descriptors (128-D float, 256-bit binary),
//!   with the rayon pool and with one thread.
//! - `ksi`: the per-image KSI step with the paper's encoder (`ksi_encoder::bench::ksi_step`) and
//!   the random-projection baseline (`ksi_semantic::bench::bench_assign_fuse`).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use ksi_core::Session;
use ksi_match::{MatchOptions, match_binary, match_float};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Arguments of `ksi bench features`.
#[derive(Debug, Clone, clap::Args)]
pub struct FeaturesArgs {
    /// Session folder.
    pub session: PathBuf,
    /// Frames timed (the first N; at least 2).
    #[arg(long, default_value_t = 10)]
    pub frames: usize,
    /// Print one JSON object with every timing on the last line.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `ksi bench match`.
#[derive(Debug, Clone, clap::Args)]
pub struct MatchArgs {
    /// Descriptors per side.
    #[arg(long, default_value_t = 2000)]
    pub n: usize,
    /// Timed repetitions.
    #[arg(long, default_value_t = 21)]
    pub reps: usize,
}

/// Arguments of `ksi bench ksi`.
#[derive(Debug, Clone, clap::Args)]
pub struct KsiArgs {
    /// A mask encoder ONNX file (default: the paper's architecture with random weights, D = 128).
    #[arg(long)]
    pub encoder: Option<PathBuf>,
    /// Timed repetitions.
    #[arg(long, default_value_t = 21)]
    pub reps: usize,
}

fn median_or_nan(v: &mut [f64]) -> f64 {
    ksi_core::stats::median(v).unwrap_or(f64::NAN)
}

fn median_of(reps: usize, f: impl FnMut()) -> f64 {
    ksi_core::stats::median_time(reps, f) * 1e3
}

/// `ksi bench features`: the report text (and the JSON line with `json`).
pub fn features(session: &Path, frames: usize, json: bool) -> Result<String> {
    let s = Session::open(session).with_context(|| format!("opening {}", session.display()))?;
    if s.len() < 2 {
        anyhow::bail!("{}: needs at least 2 frames, has {}", session.display(), s.len());
    }
    let n = s.len().min(frames.max(2));
    let sift_opts = ksi_features::SiftOptions { max_keypoints: 2000, ..Default::default() };
    let orb_opts = ksi_features::OrbOptions { max_keypoints: 2000, ..Default::default() };
    let (mut t_sift, mut t_orb, mut t_mf, mut t_mb) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut n_sift, mut n_orb, mut n_mf, mut n_mb) = (0usize, 0usize, 0usize, 0usize);
    let mut prev: Option<(ksi_features::Features, ksi_features::BinaryFeatures)> = None;
    let mut paths = Vec::new();
    let opts = MatchOptions { ratio: 0.8, mutual: true, max_distance: None };
    let (w, h) = (s.camera().width, s.camera().height);
    for i in 0..n {
        let ctx = || format!("{}: frame {i}", session.display());
        paths.push(s.image_path(i).display().to_string());
        let gray = image::DynamicImage::ImageRgb8(s.read_image(i).with_context(ctx)?).to_luma8();
        let t = Instant::now();
        let f = ksi_features::sift(&gray, &sift_opts).with_context(ctx)?;
        t_sift.push(t.elapsed().as_secs_f64() * 1e3);
        let t = Instant::now();
        let o = ksi_features::orb(&gray, &orb_opts).with_context(ctx)?;
        t_orb.push(t.elapsed().as_secs_f64() * 1e3);
        n_sift += f.len();
        n_orb += o.len();
        if let Some((pf, po)) = &prev {
            let t = Instant::now();
            n_mf += match_float(&pf.descriptors, &f.descriptors, f.dim, &opts)?.len();
            t_mf.push(t.elapsed().as_secs_f64() * 1e3);
            let t = Instant::now();
            n_mb += match_binary(&po.descriptors, &o.descriptors, o.bytes, &opts)?.len();
            t_mb.push(t.elapsed().as_secs_f64() * 1e3);
        }
        prev = Some((f, o));
    }
    let pairs = (n - 1) as f64;
    let (sift_ms, orb_ms, mnn_l2_ms, mnn_hamming_ms) =
        (median_or_nan(&mut t_sift), median_or_nan(&mut t_orb), median_or_nan(&mut t_mf), median_or_nan(&mut t_mb));
    let threads = rayon::current_num_threads();
    let mut out = String::new();
    let _ = writeln!(out, "ksi (Rust) on {n} frames of {} ({w}x{h}, {threads} threads), medians:", session.display());
    let _ = writeln!(out, "  SIFT extract (max 2000):   {sift_ms:8.2} ms/image ({:.0} keypoints)", n_sift as f64 / n as f64);
    let _ = writeln!(out, "  ORB extract (max 2000):    {orb_ms:8.2} ms/image ({:.0} keypoints)", n_orb as f64 / n as f64);
    let _ = writeln!(out, "  MNN + ratio 0.8, SIFT L2:  {mnn_l2_ms:8.2} ms/pair ({:.0} matches)", n_mf as f64 / pairs);
    let _ = write!(out, "  MNN + ratio 0.8, ORB Ham.: {mnn_hamming_ms:8.2} ms/pair ({:.0} matches)", n_mb as f64 / pairs);
    if json {
        let r = serde_json::json!({
            "session": session.display().to_string(),
            "image_size": [w, h],
            "frames": n,
            "threads": threads,
            "sift_ms": sift_ms, "sift_keypoints_mean": n_sift as f64 / n as f64,
            "orb_ms": orb_ms, "orb_keypoints_mean": n_orb as f64 / n as f64,
            "mnn_l2_ms": mnn_l2_ms, "mnn_l2_matches_mean": n_mf as f64 / pairs,
            "mnn_hamming_ms": mnn_hamming_ms, "mnn_hamming_matches_mean": n_mb as f64 / pairs,
            "images": paths,
        });
        let _ = write!(out, "\n{r}");
    }
    Ok(out)
}

/// `ksi bench match`: MNN + ratio 0.8 on `n` x `n` synthetic descriptors.
pub fn matching(n: usize, reps: usize) -> Result<String> {
    if n < 2 {
        anyhow::bail!("--n must be at least 2, got {n}");
    }
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let dim = 128;
    // SIFT-like: non-negative, unit length; the second set is a slightly perturbed copy.
    let mut a: Vec<f32> = (0..n * dim).map(|_| rng.random::<f32>()).collect();
    for r in a.chunks_exact_mut(dim) {
        let s = r.iter().map(|x| x * x).sum::<f32>().sqrt();
        r.iter_mut().for_each(|x| *x /= s);
    }
    let b: Vec<f32> = a.iter().map(|x| x + (rng.random::<f32>() - 0.5) * 0.02).collect();
    let qa: Vec<u8> = (0..n * 32).map(|_| rng.random()).collect();
    let qb: Vec<u8> = qa.iter().map(|&x| if rng.random::<f32>() < 0.05 { x ^ 1 } else { x }).collect();
    let opts = MatchOptions { ratio: 0.8, mutual: true, max_distance: None };
    let (mut found_f, mut found_b) = (0, 0);
    let tf = median_of(reps, || found_f = match_float(&a, &b, dim, &opts).map_or(0, |m| m.len()));
    let tb = median_of(reps, || found_b = match_binary(&qa, &qb, 32, &opts).map_or(0, |m| m.len()));
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    let tf1 = pool.install(|| median_of(reps.div_ceil(2), || drop(match_float(&a, &b, dim, &opts))));
    let tb1 = pool.install(|| median_of(reps.div_ceil(2), || drop(match_binary(&qa, &qb, 32, &opts))));
    let threads = rayon::current_num_threads();
    let mut out = String::new();
    let _ = writeln!(out, "MNN + ratio 0.8, {n} x {n}, median of {reps}:");
    let _ = writeln!(out, "  float 128-D (L2), {threads} threads:     {tf:8.3} ms ({found_f} matches)");
    let _ = writeln!(out, "  float 128-D (L2), 1 thread:        {tf1:8.3} ms");
    let _ = writeln!(out, "  binary 256-bit (Hamming), {threads} thr.: {tb:8.3} ms ({found_b} matches)");
    let _ = write!(out, "  binary 256-bit (Hamming), 1 thread:{tb1:8.3} ms");
    Ok(out)
}

/// `ksi bench ksi`: the KSI step with the paper's encoder, and the random-projection encoder.
pub fn ksi(encoder: Option<&Path>, reps: usize) -> Result<String> {
    let sizes = ksi_encoder::bench::KsiStepSizes { reps, ..Default::default() };
    let t = ksi_encoder::bench::ksi_step(encoder, sizes)?;
    let rp = ksi_semantic::bench::bench_assign_fuse(sizes.keypoints, sizes.width, sizes.height, sizes.masks, reps);
    Ok(format!("{t}\nrandom-projection baseline:\n{}", rp.trim_end()))
}

/// Prints a report (or passes the error on).
pub fn print(report: Result<String>) -> Result<()> {
    println!("{}", report?);
    Ok(())
}
