//! Times the whole per-image KSI step with the paper's encoder, on a 1280x720 image with 20
//! trunk-like masks and 2000 keypoints (128-D descriptors): resampling the 20 masks to
//! 128x128, encoding them in one ONNX batch (through `ksi_onnx`, whichever backend is built),
//! painting the instance raster, assigning keypoints (2 px) and fusing. Each mask is encoded
//! once. Also times the candle forward pass of the same encoder, for reference.
//!
//! `cargo run --release -p ksi-encoder --example ksi_step_bench -- [--encoder enc.onnx] [--reps 21]`
//! (without --encoder: the paper's architecture with seeded random weights, D = 128).

use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use ksi_core::Mask;
use ksi_encoder::{Autoencoder, AutoencoderConfig, ExportMetadata, OnnxMaskEncoder, encoder_onnx};
use ksi_features::Keypoint;
use ksi_semantic::{AssignOptions, EnrichOptions, InstanceRaster, MaskEncoder, assign_keypoints, downsample_area, enrich_float};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

fn median(reps: usize, mut f: impl FnMut()) -> Duration {
    let mut t: Vec<Duration> = (0..reps.max(1))
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed()
        })
        .collect();
    t.sort();
    t[t.len() / 2]
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn main() -> Result<()> {
    let mut args = std::env::args().skip(1);
    let (mut path, mut reps) = (None, 21usize);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--encoder" => path = Some(args.next().context("--encoder needs a file")?),
            "--reps" => reps = args.next().context("--reps needs a value")?.parse().context("--reps")?,
            other => anyhow::bail!("unknown argument {other}"),
        }
    }
    let (width, height, n_masks, n_kp) = (1280u32, 720u32, 20usize, 2000usize);
    let model = Autoencoder::new(AutoencoderConfig::default(), 0)?;
    let enc = match &path {
        Some(p) => OnnxMaskEncoder::load(std::path::Path::new(p))?,
        None => OnnxMaskEncoder::from_bytes(&encoder_onnx(&model, &ExportMetadata::default())?, "paper-architecture (random weights)")?,
    };
    let dim = enc.dim();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let masks: Vec<Mask> = (0..n_masks)
        .map(|_| {
            let (cx, cy) = (rng.random_range(0.0..width as f32), rng.random_range(0.0..height as f32));
            let (rx, ry) = (rng.random_range(8.0..40.0f32), rng.random_range(40.0..200.0f32));
            let mut m = Mask::new(width, height);
            for y in (cy - ry).max(0.0) as u32..((cy + ry) as u32).min(height) {
                for x in (cx - rx).max(0.0) as u32..((cx + rx) as u32).min(width) {
                    let (u, v) = ((x as f32 - cx) / rx, (y as f32 - cy) / ry);
                    if u * u + v * v <= 1.0 {
                        m.set(x as i64, y as i64, true);
                    }
                }
            }
            m
        })
        .collect();
    let refs: Vec<&Mask> = masks.iter().collect();
    let kps: Vec<Keypoint> = (0..n_kp)
        .map(|_| Keypoint {
            x: rng.random_range(0.0..width as f32),
            y: rng.random_range(0.0..height as f32),
            size: 4.0,
            angle: 0.0,
            response: 1.0,
        })
        .collect();
    let desc: Vec<f32> = (0..n_kp * dim).map(|_| rng.random::<f32>()).collect();

    let mut grids = Vec::new();
    let t_resample = median(reps, || {
        let g: Vec<Vec<f32>> = refs.par_iter().map(|m| downsample_area(m, 128, 128).unwrap_or_default()).collect();
        grids = g.concat();
    });
    let mut emb = Vec::new();
    let t_onnx = median(reps, || emb = enc.encode_grids(&grids).unwrap_or_default());
    let t_candle = median(reps.min(5), || {
        let _ = model.embed(&grids);
    });
    let mut raster = InstanceRaster::empty(width, height);
    let t_raster = median(reps, || {
        raster = InstanceRaster::empty(width, height);
        for (k, m) in masks.iter().enumerate() {
            for (o, &v) in raster.as_raw_mut().iter_mut().zip(m.as_raw()) {
                if v != 0 {
                    *o = k as u32 + 1;
                }
            }
        }
    });
    let mut a = Vec::new();
    let t_assign = median(reps, || a = assign_keypoints(&raster, &kps, &AssignOptions::default()));
    let on = a.iter().filter(|x| x.is_some()).count();
    let mut out = Vec::new();
    let t_fuse = median(reps, || out = enrich_float(&desc, dim, &a, &emb, dim, &EnrichOptions::default()).unwrap_or_default());
    // The whole step as one call chain, as the experiment and the mapper run it.
    let t_whole = median(reps, || {
        let e = enc.encode_batch(&refs).unwrap_or_default();
        let mut r = InstanceRaster::empty(width, height);
        for (k, m) in masks.iter().enumerate() {
            for (o, &v) in r.as_raw_mut().iter_mut().zip(m.as_raw()) {
                if v != 0 {
                    *o = k as u32 + 1;
                }
            }
        }
        let a = assign_keypoints(&r, &kps, &AssignOptions::default());
        out = enrich_float(&desc, dim, &a, &e, dim, &EnrichOptions::default()).unwrap_or_default();
    });
    assert_eq!(out.len(), n_kp * dim);
    println!(
        "KSI step: {width}x{height}, {n_masks} masks, {n_kp} keypoints ({on} on a mask), D = {dim}, backend {}, {} threads, median of {reps}",
        ksi_onnx::OnnxModel::backend(),
        rayon::current_num_threads()
    );
    println!("  encoder: {}", enc.name());
    println!("  resample 20 masks to 128x128:   {:8.3} ms", ms(t_resample));
    println!("  encode 20 masks (ONNX, 1 batch): {:8.3} ms", ms(t_onnx));
    println!("  encode 20 masks (candle, ref.):  {:8.3} ms", ms(t_candle));
    println!("  paint instance raster:          {:8.3} ms", ms(t_raster));
    println!("  assignment (r = 2):             {:8.3} ms", ms(t_assign));
    println!("  fusion (add):                   {:8.3} ms", ms(t_fuse));
    println!("  assignment + fusion:            {:8.3} ms   (target <= 2 ms)", ms(t_assign) + ms(t_fuse));
    println!("  whole KSI step:                 {:8.3} ms   (target <= 40 ms)", ms(t_whole));
    Ok(())
}
