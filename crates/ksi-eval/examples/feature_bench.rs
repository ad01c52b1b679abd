//! Times the per-image stages of the matching experiment on a session's real frames: SIFT and
//! ORB extraction (2000 keypoints max, as in the experiment), MNN + ratio matching of
//! consecutive frames (SIFT L2 and ORB Hamming, up to 2k x 2k), in this process's rayon pool.
//! `tools/bench_opencv.py` runs it and times OpenCV on the same images in the same run.
//!
//! `cargo run --release -p ksi-eval --example feature_bench -- <session> [--frames N] [--json]`
//! (`--json`: one JSON object on the last line of stdout with every timing and the image paths).

use std::time::Instant;

use anyhow::{Context, Result};
use ksi_core::Session;
use ksi_match::{MatchOptions, match_binary, match_float};

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() { f64::NAN } else { v[v.len() / 2] }
}

fn main() -> Result<()> {
    let mut args = std::env::args().skip(1);
    let (mut session, mut frames, mut json) = (None, 10usize, false);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--frames" => frames = args.next().context("--frames needs a value")?.parse().context("--frames")?,
            "--json" => json = true,
            _ => session = Some(a),
        }
    }
    let session = session.context("usage: feature_bench <session> [--frames N] [--json]")?;
    let s = Session::open(&session).with_context(|| format!("opening {session}"))?;
    let n = s.len().min(frames.max(2));
    let sift_opts = ksi_features::SiftOptions { max_keypoints: 2000, ..Default::default() };
    let orb_opts = ksi_features::OrbOptions { max_keypoints: 2000, ..Default::default() };
    let (mut t_sift, mut t_orb, mut t_mf, mut t_mb) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut n_sift, mut n_orb, mut n_mf, mut n_mb) = (0usize, 0usize, 0usize, 0usize);
    let mut prev: Option<(ksi_features::Features, ksi_features::BinaryFeatures)> = None;
    let mut paths = Vec::new();
    let opts = MatchOptions::default();
    let (w, h) = (s.camera().width, s.camera().height);
    for i in 0..n {
        paths.push(s.image_path(i).display().to_string());
        let gray = image::DynamicImage::ImageRgb8(s.read_image(i)?).to_luma8();
        let t = Instant::now();
        let f = ksi_features::sift(&gray, &sift_opts)?;
        t_sift.push(t.elapsed().as_secs_f64() * 1e3);
        let t = Instant::now();
        let o = ksi_features::orb(&gray, &orb_opts)?;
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
    let pairs = n - 1;
    let r = serde_json::json!({
        "session": session,
        "image_size": [w, h],
        "frames": n,
        "threads": rayon::current_num_threads(),
        "sift_ms": median(&mut t_sift), "sift_keypoints_mean": n_sift as f64 / n as f64,
        "orb_ms": median(&mut t_orb), "orb_keypoints_mean": n_orb as f64 / n as f64,
        "mnn_l2_ms": median(&mut t_mf), "mnn_l2_matches_mean": n_mf as f64 / pairs as f64,
        "mnn_hamming_ms": median(&mut t_mb), "mnn_hamming_matches_mean": n_mb as f64 / pairs as f64,
        "images": paths,
    });
    println!("ksi (Rust) on {n} frames of {session} ({w}x{h}, {} threads), medians:", rayon::current_num_threads());
    println!(
        "  SIFT extract (max 2000):   {:8.2} ms/image ({:.0} keypoints)",
        r["sift_ms"].as_f64().unwrap_or(f64::NAN),
        n_sift as f64 / n as f64
    );
    println!(
        "  ORB extract (max 2000):    {:8.2} ms/image ({:.0} keypoints)",
        r["orb_ms"].as_f64().unwrap_or(f64::NAN),
        n_orb as f64 / n as f64
    );
    println!(
        "  MNN + ratio 0.8, SIFT L2:  {:8.2} ms/pair ({:.0} matches)",
        r["mnn_l2_ms"].as_f64().unwrap_or(f64::NAN),
        n_mf as f64 / pairs as f64
    );
    println!(
        "  MNN + ratio 0.8, ORB Ham.: {:8.2} ms/pair ({:.0} matches)",
        r["mnn_hamming_ms"].as_f64().unwrap_or(f64::NAN),
        n_mb as f64 / pairs as f64
    );
    if json {
        println!("{r}");
    }
    Ok(())
}
