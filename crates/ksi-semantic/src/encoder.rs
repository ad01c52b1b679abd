//! Mask encoders: instance mask in, fixed-length embedding out.
//!
//! Takes a binary [`Mask`] of the full image; gives a `dim()`-long `f32` embedding (not
//! normalised). [`MaskEncoder`] is the interface: the training-free
//! [`RandomProjectionEncoder`] implements it here, and a trained convolutional autoencoder (the
//! paper's, run through ONNX) will implement it in another crate; both see the mask through
//! [`downsample_area`] at [`ENCODER_SIDE`] x [`ENCODER_SIDE`], and `encode_batch` lets a network
//! run all masks of an image in one call.
//!
//! The random projection is hand-written: it is a fixed matrix-vector product over the few
//! nonzero cells of a downsampled mask, which no crate offers in this sparse form.

use ksi_core::Mask;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::{Result, SemanticError};

/// Side of the square grid masks are resampled to before encoding (the paper's 128 x 128).
pub const ENCODER_SIDE: u32 = 128;

/// Turns an instance mask into an embedding.
///
/// Implementations must be deterministic (same mask, same embedding) and return exactly
/// [`dim`](MaskEncoder::dim) values. Errors are for encoders that can fail at run time (a model
/// that rejects its input); they must never panic on a mask of any size.
pub trait MaskEncoder: Send + Sync {
    /// Embedding length D.
    fn dim(&self) -> usize;
    /// Short name for error messages and logs.
    fn name(&self) -> String;
    /// Embedding of one mask.
    fn encode(&self, mask: &Mask) -> Result<Vec<f32>>;
    /// Embeddings of several masks as one row-major `masks.len()` x D buffer. The default calls
    /// [`encode`](MaskEncoder::encode) per mask; network encoders override it to batch.
    fn encode_batch(&self, masks: &[&Mask]) -> Result<Vec<f32>> {
        let mut out = Vec::with_capacity(masks.len() * self.dim());
        for m in masks {
            let e = self.encode(m)?;
            if e.len() != self.dim() {
                return Err(SemanticError::Encoder {
                    encoder: self.name(),
                    message: format!("returned {} values, dim() is {}", e.len(), self.dim()),
                });
            }
            out.extend_from_slice(&e);
        }
        Ok(out)
    }
}

/// Area (box) resampling of a mask to `out_w` x `out_h`: each output cell holds the fraction of
/// its area covered by the mask, in 0..=1, row-major. Exact for any ratio (source pixels that
/// straddle cell borders are split by overlap), so it also upsamples masks smaller than the grid.
pub fn downsample_area(mask: &Mask, out_w: u32, out_h: u32) -> Result<Vec<f32>> {
    let (w, h) = (mask.width() as usize, mask.height() as usize);
    let (ow, oh) = (out_w as usize, out_h as usize);
    if w == 0 || h == 0 {
        return Err(SemanticError::Shape { what: "mask to resample: pixels".into(), expected: 1, got: 0 });
    }
    if ow == 0 || oh == 0 {
        return Err(SemanticError::Option { name: "downsample size", message: format!("{out_w}x{out_h} is empty") });
    }
    let xs = spans(w, ow);
    let ys = spans(h, oh);
    let data = mask.as_raw();
    let mut out = vec![0f32; ow * oh];
    let mut row_profile = vec![0f32; ow];
    for y in 0..h {
        let row = &data[y * w..(y + 1) * w];
        // OR-fold (not `any`) so the empty-row check vectorises: most rows miss the mask.
        if row.iter().fold(0u8, |a, &v| a | v) == 0 {
            continue;
        }
        row_profile.iter_mut().for_each(|v| *v = 0.0);
        for (x, &v) in row.iter().enumerate() {
            if v != 0 {
                for &(t, ov) in &xs.0[xs.1[x]..xs.1[x + 1]] {
                    row_profile[t as usize] += ov;
                }
            }
        }
        for &(t, ov) in &ys.0[ys.1[y]..ys.1[y + 1]] {
            let dst = &mut out[t as usize * ow..(t as usize + 1) * ow];
            for (d, &p) in dst.iter_mut().zip(&row_profile) {
                *d += ov * p;
            }
        }
    }
    Ok(out)
}

/// For each source index, the output cells it overlaps with the overlap as a fraction of the
/// cell size: flat `(cell, weight)` list plus offsets (CSR layout).
fn spans(n: usize, out: usize) -> (Vec<(u32, f32)>, Vec<usize>) {
    let mut list = Vec::with_capacity(n * 2);
    let mut offsets = Vec::with_capacity(n + 1);
    offsets.push(0);
    // In output units source pixel i covers [i * s, (i + 1) * s), s = out / n; cell t is [t, t+1).
    let s = out as f64 / n as f64;
    for i in 0..n {
        let (a, b) = (i as f64 * s, (i + 1) as f64 * s);
        let mut t = a.floor() as usize;
        while (t as f64) < b && t < out {
            let ov = (b.min(t as f64 + 1.0) - a.max(t as f64)).max(0.0);
            if ov > 0.0 {
                list.push((t as u32, ov as f32));
            }
            t += 1;
        }
        offsets.push(list.len());
    }
    (list, offsets)
}

/// Parameters of [`RandomProjectionEncoder`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RandomProjectionConfig {
    /// Embedding length D (128 matches SIFT, so embeddings can be added). Default 128.
    pub dim: usize,
    /// Seed of the projection matrix; equal seeds give identical encoders. Default 0x4B5349.
    pub seed: u64,
    /// Mask coverage (fraction of the image) whose embedding has norm ~1. Default 0.03 (a
    /// typical trunk close to the camera). See [`RandomProjectionEncoder`].
    pub reference_coverage: f32,
    /// Box-blur radius, in grid cells, applied to the coverage grid before projecting (0 = none).
    /// A random projection is not smooth in the mask's position: a trunk shifted by a few cells
    /// gets a nearly unrelated embedding. Blurring first makes the embeddings of slightly moved
    /// masks correlated (at the price of separating neighbouring instances less). The blurred
    /// grid is rescaled to the original grid's L2 norm, so `reference_coverage` keeps its meaning.
    pub smoothing: usize,
}

impl Default for RandomProjectionConfig {
    fn default() -> Self {
        Self { dim: 128, seed: 0x4B5349, reference_coverage: 0.03, smoothing: 0 }
    }
}

/// Separable box blur of a square `side` x `side` grid with radius `r`, rescaled to keep the L2
/// norm of the input.
fn blur_keep_norm(grid: &[f32], side: usize, r: usize) -> Vec<f32> {
    if r == 0 || grid.is_empty() {
        return grid.to_vec();
    }
    let pass = |src: &[f32], horizontal: bool| -> Vec<f32> {
        let mut out = vec![0f32; src.len()];
        for a in 0..side {
            // Running sum along one line (row if horizontal, column otherwise).
            let at = |b: usize| if horizontal { a * side + b } else { b * side + a };
            let mut sum = 0f32;
            for b in 0..=r.min(side - 1) {
                sum += src[at(b)];
            }
            for b in 0..side {
                out[at(b)] = sum / (2 * r + 1) as f32;
                if b + r + 1 < side {
                    sum += src[at(b + r + 1)];
                }
                if b >= r {
                    sum -= src[at(b - r)];
                }
            }
        }
        out
    };
    let blurred = pass(&pass(grid, true), false);
    let n0: f32 = grid.iter().map(|v| v * v).sum::<f32>().sqrt();
    let n1: f32 = blurred.iter().map(|v| v * v).sum::<f32>().sqrt();
    if n1 <= 0.0 {
        return blurred;
    }
    blurred.into_iter().map(|v| v * n0 / n1).collect()
}

/// Training-free baseline encoder: the mask is area-resampled to 128 x 128 coverage values `x`
/// (see [`downsample_area`]) and projected with a fixed Gaussian matrix `R` (D x 16384, entries
/// N(0, s^2), seeded ChaCha8 + Box-Muller, so identical on every platform).
///
/// Scale: `E ||R x||^2 = D s^2 ||x||^2`; with `s^2 = 1 / (D * A)`, `A = reference_coverage *
/// 16384` cells, a mask covering a fraction `f` of the image has `||x||^2 ~ 16384 f` and so an
/// embedding norm of about `sqrt(f / reference_coverage)`: ~1 for a trunk covering 3 % of the
/// image, ~0.5 for one covering 0.75 %, ~2.6 for a building covering 20 %. A fixed scale (rather
/// than normalising each embedding) keeps the paper's un-normalised fusion meaningful: larger
/// masks pull their keypoints harder. The projection preserves distances between masks
/// (Johnson-Lindenstrauss): the same mask gives the same embedding, overlapping masks give
/// correlated ones, disjoint masks nearly orthogonal ones.
///
/// `R` is stored cell-major (16384 x D) and only cells with nonzero coverage are visited, so
/// encoding costs one pass over the mask plus `nonzero cells x D` multiply-adds.
#[derive(Clone)]
pub struct RandomProjectionEncoder {
    config: RandomProjectionConfig,
    /// Cell-major projection: row `c` holds the D weights of grid cell `c`.
    weights: Vec<f32>,
}

impl std::fmt::Debug for RandomProjectionEncoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "RandomProjectionEncoder({:?})", self.config)
    }
}

impl RandomProjectionEncoder {
    /// Builds the projection (~2 M Gaussian draws for D = 128, in parallel; build once and reuse).
    pub fn new(config: RandomProjectionConfig) -> Result<Self> {
        if config.dim == 0 || config.dim > 4096 {
            return Err(SemanticError::Option { name: "dim", message: format!("must be in 1..=4096, got {}", config.dim) });
        }
        if !(config.reference_coverage > 0.0 && config.reference_coverage <= 1.0) {
            return Err(SemanticError::Option {
                name: "reference_coverage",
                message: format!("must be in (0, 1], got {}", config.reference_coverage),
            });
        }
        let cells = (ENCODER_SIDE * ENCODER_SIDE) as usize;
        let sigma = 1.0 / (config.dim as f64 * config.reference_coverage as f64 * cells as f64).sqrt();
        // Generated in parallel: chunk k of CHUNK cells uses ChaCha8 stream k of the seed, so the
        // matrix does not depend on the thread count.
        const CHUNK: usize = 512;
        let mut weights = vec![0f32; cells * config.dim];
        weights.par_chunks_mut(CHUNK * config.dim).enumerate().for_each(|(k, w)| {
            let g = gaussian_stream(config.seed, k as u64, w.len(), sigma);
            w.copy_from_slice(&g);
        });
        Ok(Self { config, weights })
    }

    /// The configuration it was built with.
    pub fn config(&self) -> &RandomProjectionConfig {
        &self.config
    }

    /// Embedding of an already resampled 128 x 128 coverage grid.
    pub fn encode_grid(&self, grid: &[f32]) -> Result<Vec<f32>> {
        let cells = (ENCODER_SIDE * ENCODER_SIDE) as usize;
        if grid.len() != cells {
            return Err(SemanticError::Shape { what: "coverage grid: cells".into(), expected: cells, got: grid.len() });
        }
        let d = self.config.dim;
        let mut e = vec![0f32; d];
        for (c, &x) in grid.iter().enumerate() {
            if x != 0.0 {
                let w = &self.weights[c * d..(c + 1) * d];
                for (o, &wi) in e.iter_mut().zip(w) {
                    *o += x * wi;
                }
            }
        }
        Ok(e)
    }
}

impl MaskEncoder for RandomProjectionEncoder {
    fn dim(&self) -> usize {
        self.config.dim
    }
    fn name(&self) -> String {
        if self.config.smoothing > 0 {
            return format!(
                "random-projection(dim {}, seed {:#x}, blur {} cells)",
                self.config.dim, self.config.seed, self.config.smoothing
            );
        }
        format!("random-projection(dim {}, seed {:#x})", self.config.dim, self.config.seed)
    }
    fn encode(&self, mask: &Mask) -> Result<Vec<f32>> {
        let grid = downsample_area(mask, ENCODER_SIDE, ENCODER_SIDE)?;
        if self.config.smoothing > 0 {
            return self.encode_grid(&blur_keep_norm(&grid, ENCODER_SIDE as usize, self.config.smoothing));
        }
        self.encode_grid(&grid)
    }
    /// Masks are encoded in parallel (rayon); the output order is the input order.
    fn encode_batch(&self, masks: &[&Mask]) -> Result<Vec<f32>> {
        let rows: Vec<Vec<f32>> = masks.par_iter().map(|m| self.encode(m)).collect::<Result<_>>()?;
        Ok(rows.concat())
    }
}

/// `n` draws of N(0, sigma^2) from a seeded ChaCha8 stream (Box-Muller, both outputs used).
pub(crate) fn gaussian(seed: u64, n: usize, sigma: f64) -> Vec<f32> {
    gaussian_stream(seed, 0, n, sigma)
}

/// Like [`gaussian`], from ChaCha8 stream `stream` of `seed`.
pub(crate) fn gaussian_stream(seed: u64, stream: u64, n: usize, sigma: f64) -> Vec<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream);
    let mut out = Vec::with_capacity(n + 1);
    while out.len() < n {
        // u1 in (0, 1] so ln(u1) is finite.
        let u1 = 1.0 - rng.random::<f64>();
        let u2 = rng.random::<f64>();
        let r = (-2.0 * u1.ln()).sqrt() * sigma;
        let t = std::f64::consts::TAU * u2;
        out.push((r * t.cos()) as f32);
        out.push((r * t.sin()) as f32);
    }
    out.truncate(n);
    out
}
