//! Mask encoders: instance mask in, fixed-length embedding out.
//!
//! Takes a binary [`Mask`] of the full image, or a [`CroppedMask`] (the mask within its bounding
//! box, which is what the map builder decodes); gives a `dim()`-long `f32` embedding (not
//! normalised). [`MaskEncoder`] is the interface: the training-free
//! [`RandomProjectionEncoder`] implements it here, and a trained convolutional autoencoder (the
//! paper's, run through ONNX) will implement it in another crate; both see the mask through
//! [`downsample_area`] at [`ENCODER_SIDE`] x [`ENCODER_SIDE`], and `encode_batch` lets a network
//! run all masks of an image in one call.
//!
//! The random projection is hand-written: it is a fixed matrix-vector product over the few
//! nonzero cells of a downsampled mask, which no crate offers in this sparse form.

use ksi_core::{CroppedMask, Mask};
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
    /// [`encode_batch`](MaskEncoder::encode_batch) of masks decoded into their bounding boxes.
    /// The default expands each to the full image; encoders that resample with
    /// [`downsample_area_cropped`] override it and never touch the full frame.
    fn encode_cropped_batch(&self, masks: &[&CroppedMask]) -> Result<Vec<f32>> {
        let full: Vec<Mask> = masks.iter().map(|m| m.to_full()).collect();
        self.encode_batch(&full.iter().collect::<Vec<_>>())
    }
    /// Whether the encoder reads the image around each mask (then callers should use
    /// [`encode_cropped_batch_with_image`](MaskEncoder::encode_cropped_batch_with_image)).
    /// Default false: mask-only encoders.
    fn uses_image(&self) -> bool {
        false
    }
    /// [`encode_cropped_batch`](MaskEncoder::encode_cropped_batch) with the grey image the masks
    /// were drawn on, as `(width, height, row-major pixels)` of the masks' full frame. The
    /// default ignores the image; encoders with [`uses_image`](MaskEncoder::uses_image) fail
    /// clearly without one.
    fn encode_cropped_batch_with_image(&self, masks: &[&CroppedMask], image: Option<(u32, u32, &[u8])>) -> Result<Vec<f32>> {
        let _ = image;
        self.encode_cropped_batch(masks)
    }
}

/// Area (box) resampling of a mask to `out_w` x `out_h`: each output cell holds the fraction of
/// its area covered by the mask, in 0..=1, row-major. Exact for any ratio (source pixels that
/// straddle cell borders are split by overlap), so it also upsamples masks smaller than the grid.
pub fn downsample_area(mask: &Mask, out_w: u32, out_h: u32) -> Result<Vec<f32>> {
    let (w, h) = (mask.width(), mask.height());
    if w == 0 || h == 0 {
        return Err(SemanticError::Shape { what: "mask to resample: pixels".into(), expected: 1, got: 0 });
    }
    Ok(downsample_area_cropped(&CroppedMask::from_mask(mask), out_w, out_h)?.0)
}

/// Cells of a coverage grid that can be nonzero: columns `x0..x1`, rows `y0..y1` (empty when
/// `x0 == x1`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GridSupport {
    /// First column.
    pub x0: usize,
    /// One past the last column.
    pub x1: usize,
    /// First row.
    pub y0: usize,
    /// One past the last row.
    pub y1: usize,
}

/// [`downsample_area`] of a mask decoded into its bounding box: the same grid, bit for bit, and
/// the grid cells the crop touches (every other cell is 0). Only the crop's pixels are read.
pub fn downsample_area_cropped(mask: &CroppedMask, out_w: u32, out_h: u32) -> Result<(Vec<f32>, GridSupport)> {
    let (w, h) = (mask.full_width as usize, mask.full_height as usize);
    let (ow, oh) = (out_w as usize, out_h as usize);
    if w == 0 || h == 0 {
        return Err(SemanticError::Shape { what: "mask to resample: pixels".into(), expected: 1, got: 0 });
    }
    if ow == 0 || oh == 0 {
        return Err(SemanticError::Option { name: "downsample size", message: format!("{out_w}x{out_h} is empty") });
    }
    let mut out = vec![0f32; ow * oh];
    let (cw, ch) = (mask.mask.width() as usize, mask.mask.height() as usize);
    if cw == 0 || ch == 0 {
        return Ok((out, GridSupport { x0: 0, x1: 0, y0: 0, y1: 0 }));
    }
    let (x0, y0) = (mask.x0 as usize, mask.y0 as usize);
    let xs = spans(w, ow);
    let ys = spans(h, oh);
    // Output columns and rows the crop overlaps. Cells outside would only ever get `+= 0.0`,
    // which leaves them (and, inside, the order of the nonzero terms) as the full scan has them.
    let tx0 = xs.0[xs.1[x0]..xs.1[x0 + 1]].first().map_or(0, |&(t, _)| t as usize);
    let tx1 = xs.0[xs.1[x0 + cw - 1]..xs.1[x0 + cw]].last().map_or(0, |&(t, _)| t as usize + 1);
    let ty0 = ys.0[ys.1[y0]..ys.1[y0 + 1]].first().map_or(0, |&(t, _)| t as usize);
    let ty1 = ys.0[ys.1[y0 + ch - 1]..ys.1[y0 + ch]].last().map_or(0, |&(t, _)| t as usize + 1);
    let data = mask.mask.as_raw();
    let mut row_profile = vec![0f32; ow];
    for r in 0..ch {
        let row = &data[r * cw..(r + 1) * cw];
        // OR-fold (not `any`) so the empty-row check vectorises.
        if row.iter().fold(0u8, |a, &v| a | v) == 0 {
            continue;
        }
        row_profile[tx0..tx1].iter_mut().for_each(|v| *v = 0.0);
        for (c, &v) in row.iter().enumerate() {
            if v != 0 {
                let x = x0 + c;
                for &(t, ov) in &xs.0[xs.1[x]..xs.1[x + 1]] {
                    row_profile[t as usize] += ov;
                }
            }
        }
        let y = y0 + r;
        for &(t, ov) in &ys.0[ys.1[y]..ys.1[y + 1]] {
            let dst = &mut out[t as usize * ow + tx0..t as usize * ow + tx1];
            for (d, &p) in dst.iter_mut().zip(&row_profile[tx0..tx1]) {
                *d += ov * p;
            }
        }
    }
    Ok((out, GridSupport { x0: tx0, x1: tx1, y0: ty0, y1: ty1 }))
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

/// Blur radius (grid cells) of the random-projection encoder used by the pipeline and the
/// experiments (16 cells = 80 px at 640 wide; see [`RandomProjectionConfig::smoothing`]).
pub const DEFAULT_SMOOTHING: usize = 16;

/// Separable box blur of a square `side` x `side` grid with radius `r`, rescaled to keep the L2
/// norm of the input: the definition the smoothing encoder computes in factored form (kept as the
/// tests' reference).
#[cfg(test)]
pub(crate) fn blur_keep_norm(grid: &[f32], side: usize, r: usize) -> Vec<f32> {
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
/// encoding costs one pass over the mask's bounding box plus `nonzero cells x D` multiply-adds.
///
/// With `smoothing` r > 0 the embedding is `R (B x) * ||x|| / ||B x||`, B the box blur. Because
/// B is linear and symmetric, `R B x = (R B) x`: the blurred projection `R B` (each of R's D
/// planes box-filtered once, when the encoder is built) is applied to the *unblurred* grid, so
/// only the mask's own cells are visited rather than the blur's much larger support (a trunk a
/// few cells wide spreads over 2r + 1 = 33 cells with the default r = 16). `||B x||` is computed
/// on the support grown by r. Same values as blurring first, up to float rounding.
#[derive(Clone)]
pub struct RandomProjectionEncoder {
    config: RandomProjectionConfig,
    /// Cell-major projection: row `c` holds the D weights of grid cell `c`.
    weights: Vec<f32>,
    /// Cell-major `R B` (empty without smoothing).
    blurred: Vec<f32>,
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
        let blurred = if config.smoothing > 0 {
            box_filter_planes(&weights, ENCODER_SIDE as usize, config.dim, config.smoothing)
        } else {
            Vec::new()
        };
        Ok(Self { config, weights, blurred })
    }

    /// Embedding of a mask decoded into its bounding box (same as [`MaskEncoder::encode`] of the
    /// full mask).
    pub fn encode_cropped(&self, mask: &CroppedMask) -> Result<Vec<f32>> {
        let (grid, support) = downsample_area_cropped(mask, ENCODER_SIDE, ENCODER_SIDE)?;
        let d = self.config.dim;
        let mut e = vec![0f32; d];
        let side = ENCODER_SIDE as usize;
        let weights = if self.config.smoothing > 0 { &self.blurred } else { &self.weights };
        for y in support.y0..support.y1 {
            for x in support.x0..support.x1 {
                let c = y * side + x;
                let v = grid[c];
                if v != 0.0 {
                    for (o, &wi) in e.iter_mut().zip(&weights[c * d..(c + 1) * d]) {
                        *o += v * wi;
                    }
                }
            }
        }
        if self.config.smoothing > 0 {
            let n0: f32 = grid.iter().map(|v| v * v).sum::<f32>().sqrt();
            let n1 = blurred_norm(&grid, side, support, self.config.smoothing);
            if n1 <= 0.0 {
                return Ok(vec![0.0; d]);
            }
            let scale = n0 / n1;
            e.iter_mut().for_each(|v| *v *= scale);
        }
        Ok(e)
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
        if mask.width() == 0 || mask.height() == 0 {
            return Err(SemanticError::Shape { what: "mask to resample: pixels".into(), expected: 1, got: 0 });
        }
        self.encode_cropped(&CroppedMask::from_mask(mask))
    }
    /// Masks are encoded in parallel (rayon); the output order is the input order.
    fn encode_batch(&self, masks: &[&Mask]) -> Result<Vec<f32>> {
        let rows: Vec<Vec<f32>> = masks.par_iter().map(|m| self.encode(m)).collect::<Result<_>>()?;
        Ok(rows.concat())
    }
    /// Like `encode_batch`, reading only each mask's bounding box.
    fn encode_cropped_batch(&self, masks: &[&CroppedMask]) -> Result<Vec<f32>> {
        let rows: Vec<Vec<f32>> = masks.par_iter().map(|m| self.encode_cropped(m)).collect::<Result<_>>()?;
        Ok(rows.concat())
    }
}

/// Box filter (radius `r`, zero padding, divisor `(2r + 1)^2`: the blur of
/// [`RandomProjectionConfig::smoothing`]) applied to each of the `d` planes of a cell-major
/// `side` x `side` x `d` array; running sums in f64, one pass per axis.
fn box_filter_planes(src: &[f32], side: usize, d: usize, r: usize) -> Vec<f32> {
    let row_len = side * d;
    let norm = 1.0 / ((2 * r + 1) * (2 * r + 1)) as f64;
    // Horizontal: within each grid row, cell x gets the sum of cells x - r ..= x + r.
    let mut h = vec![0f64; src.len()];
    h.par_chunks_mut(row_len).zip(src.par_chunks(row_len)).for_each(|(out, row)| {
        let mut sum = vec![0f64; d];
        for x in 0..=r.min(side - 1) {
            sum.iter_mut().zip(&row[x * d..(x + 1) * d]).for_each(|(s, &v)| *s += v as f64);
        }
        for x in 0..side {
            out[x * d..(x + 1) * d].copy_from_slice(&sum);
            if x + r + 1 < side {
                sum.iter_mut().zip(&row[(x + r + 1) * d..(x + r + 2) * d]).for_each(|(s, &v)| *s += v as f64);
            }
            if x >= r {
                sum.iter_mut().zip(&row[(x - r) * d..(x - r + 1) * d]).for_each(|(s, &v)| *s -= v as f64);
            }
        }
    });
    // Vertical: grid row y gets the sum of rows y - r ..= y + r.
    let mut out = vec![0f32; src.len()];
    let mut sum = vec![0f64; row_len];
    for y in 0..=r.min(side - 1) {
        sum.iter_mut().zip(&h[y * row_len..(y + 1) * row_len]).for_each(|(s, &v)| *s += v);
    }
    for y in 0..side {
        out[y * row_len..(y + 1) * row_len].iter_mut().zip(&sum).for_each(|(o, &v)| *o = (v * norm) as f32);
        if y + r + 1 < side {
            sum.iter_mut().zip(&h[(y + r + 1) * row_len..(y + r + 2) * row_len]).for_each(|(s, &v)| *s += v);
        }
        if y >= r {
            sum.iter_mut().zip(&h[(y - r) * row_len..(y - r + 1) * row_len]).for_each(|(s, &v)| *s -= v);
        }
    }
    out
}

/// `||B x||` for a `side` x `side` grid whose nonzero cells lie in `support`, B the box blur of
/// radius `r` (zero padding, divisor `(2r + 1)^2`); only the support grown by `r` is visited.
fn blurred_norm(grid: &[f32], side: usize, support: GridSupport, r: usize) -> f32 {
    if support.x0 >= support.x1 || support.y0 >= support.y1 {
        return 0.0;
    }
    let (bx0, bx1) = (support.x0.saturating_sub(r), (support.x1 + r).min(side));
    let (by0, by1) = (support.y0.saturating_sub(r), (support.y1 + r).min(side));
    let bw = bx1 - bx0;
    // Horizontal box sums of the support's rows, over the grown columns.
    let rows = support.y1 - support.y0;
    let mut hsum = vec![0f64; rows * bw];
    for (k, y) in (support.y0..support.y1).enumerate() {
        let row = &grid[y * side..(y + 1) * side];
        let mut prefix = vec![0f64; side + 1];
        for x in support.x0..support.x1 {
            prefix[x + 1] = prefix[x] + row[x] as f64;
        }
        for x in support.x1..side {
            prefix[x + 1] = prefix[x];
        }
        for (j, x) in (bx0..bx1).enumerate() {
            let (a, b) = (x.saturating_sub(r).max(support.x0), (x + r + 1).min(support.x1));
            hsum[k * bw + j] = if a < b { prefix[b] - prefix[a] } else { 0.0 };
        }
    }
    // Vertical box sums of those, over the grown rows.
    let norm = 1.0 / ((2 * r + 1) * (2 * r + 1)) as f64;
    let mut total = 0f64;
    for y in by0..by1 {
        let (a, b) = (y.saturating_sub(r).max(support.y0), (y + r + 1).min(support.y1));
        if a >= b {
            continue;
        }
        for j in 0..bw {
            let v: f64 = (a..b).map(|yy| hsum[(yy - support.y0) * bw + j]).sum::<f64>() * norm;
            total += v * v;
        }
    }
    total.sqrt() as f32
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
