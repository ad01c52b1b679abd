//! Micro benchmark of the per-image KSI work (no criterion: a plain `Instant` loop).
//!
//! Takes sizes; gives a human-readable report. Synthetic inputs: `masks` ellipses (trunk-like,
//! tall and thin) in a `width` x `height` image, `keypoints` uniform random keypoints with
//! random 128-D descriptors. Run it in a release build, e.g. via
//! `cargo run --release -p ksi-semantic --example ksi_bench`.

use std::fmt::Write as _;
use std::time::Instant;

use ksi_core::Mask;
use ksi_features::Keypoint;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::{
    AssignOptions, EnrichOptions, InstanceRaster, MaskEncoder, RandomProjectionConfig, RandomProjectionEncoder, assign_keypoints,
    enrich_float,
};

/// `n` trunk-like ellipses (half-widths 8-40 px, half-heights 40-200 px) at random centres: the
/// masks of the KSI benchmarks.
pub fn synthetic_masks(rng: &mut ChaCha8Rng, n: usize, width: u32, height: u32) -> Vec<Mask> {
    (0..n)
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
        .collect()
}

/// `n` keypoints at uniformly random positions (the KSI benchmarks' keypoints).
pub fn random_keypoints(rng: &mut ChaCha8Rng, n: usize, width: u32, height: u32) -> Vec<Keypoint> {
    (0..n)
        .map(|_| Keypoint {
            x: rng.random_range(0.0..width as f32),
            y: rng.random_range(0.0..height as f32),
            size: 4.0,
            angle: 0.0,
            response: 1.0,
        })
        .collect()
}

/// Times assignment, fusion and mask encoding; returns one line per stage (median of `reps`).
pub fn bench_assign_fuse(keypoints: usize, width: u32, height: u32, masks: usize, reps: usize) -> String {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mask_list = synthetic_masks(&mut rng, masks, width, height);
    let mut raster = InstanceRaster::empty(width, height);
    for (k, m) in mask_list.iter().enumerate() {
        let Some([bx, by, bw, bh]) = m.bbox() else { continue };
        for y in by as u32..(by + bh) as u32 {
            for x in bx as u32..(bx + bw) as u32 {
                if m.get(x as i64, y as i64) {
                    raster.as_raw_mut()[(y * width + x) as usize] = k as u32 + 1;
                }
            }
        }
    }
    let kps = random_keypoints(&mut rng, keypoints, width, height);
    let desc: Vec<f32> = (0..keypoints * 128).map(|_| rng.random::<f32>()).collect();

    let t = Instant::now();
    let enc = match RandomProjectionEncoder::new(RandomProjectionConfig::default()) {
        Ok(e) => e,
        Err(e) => return format!("encoder: {e}"),
    };
    let build = t.elapsed();
    let refs: Vec<&Mask> = mask_list.iter().collect();
    let mut emb = Vec::new();
    let enc_t = median(reps, || {
        emb = enc.encode_batch(&refs).unwrap_or_default();
    });
    let mut a = Vec::new();
    let assign_t = median(reps, || {
        a = assign_keypoints(&raster, &kps, &AssignOptions::default());
    });
    let on = a.iter().filter(|x| x.is_some()).count();
    let mut out = Vec::new();
    let fuse_t = median(reps, || {
        out = enrich_float(&desc, 128, &a, &emb, 128, &EnrichOptions::default()).unwrap_or_default();
    });
    let mut s = String::new();
    let _ =
        writeln!(s, "KSI per image: {keypoints} keypoints, {width}x{height}, {masks} masks ({on} keypoints on a mask), median of {reps}");
    let _ = writeln!(s, "  assignment (r = 2):        {:8.3} ms", ms(assign_t));
    let _ = writeln!(s, "  fusion (add, 128-D):       {:8.3} ms", ms(fuse_t));
    let _ = writeln!(s, "  assignment + fusion:       {:8.3} ms", ms(assign_t) + ms(fuse_t));
    let _ = writeln!(s, "  encode {masks} masks (128x128 RP): {:8.3} ms", ms(enc_t));
    let _ = writeln!(s, "  build encoder (once):      {:8.3} ms", ms(build));
    s
}

fn ms(d: std::time::Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// Median wall time of `reps` (at least 1) runs of `f`.
pub fn median(reps: usize, f: impl FnMut()) -> std::time::Duration {
    std::time::Duration::from_secs_f64(ksi_core::stats::median_time(reps, f))
}
