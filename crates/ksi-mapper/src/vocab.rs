//! Bag-of-visual-words retrieval: a k-means vocabulary learned from the map's plain descriptors
//! and each image's L2-normalised tf-idf histogram as its global descriptor; and VLAD over the
//! same words ([`vlad`]: per word the sum of the residuals of the descriptors assigned to it,
//! signed square root, per-word and global L2 normalisation; Jégou et al. 2010, Arandjelović and
//! Zisserman 2013), a far richer descriptor of the same features.
//!
//! Hand-written (Lloyd's k-means with SGEMM distance tiles from `matrixmultiply`): the k-means
//! crates either pull in ndarray + BLAS or work on f64 points one at a time. Binary descriptors
//! are unpacked to one 0/1 float per bit, so one code path serves SIFT and ORB.

use ksi_mapdb::{Descriptors, Vocabulary};
use rand::seq::index::sample;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use rayon::prelude::*;

use crate::{Result, input};

/// Vocabulary options.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VocabOptions {
    /// Number of words (default 128).
    pub k: usize,
    /// Lloyd iterations (default 10).
    pub iterations: usize,
    /// Descriptors sampled for learning (default 20000).
    pub sample: usize,
    /// Sampling seed.
    pub seed: u64,
}

impl Default for VocabOptions {
    fn default() -> Self {
        Self { k: 128, iterations: 10, sample: 20000, seed: 0x564F_4341 }
    }
}

/// Descriptor rows as floats (bits unpacked for binary descriptors), and the row width.
fn as_float_rows(d: &Descriptors) -> (Vec<f32>, usize) {
    match (d.as_f32(), d.as_u8()) {
        (Some(v), _) => (v.to_vec(), d.dim()),
        (_, Some(b)) => (b.iter().flat_map(|&byte| (0..8).map(move |k| ((byte >> k) & 1) as f32)).collect(), d.dim() * 8),
        _ => (Vec::new(), d.dim()),
    }
}

/// Nearest centre of each row.
fn assign(rows: &[f32], dim: usize, centres: &[f32], k: usize) -> Vec<u32> {
    let norms: Vec<f32> = centres.chunks_exact(dim).map(|c| c.iter().map(|v| v * v).sum()).collect();
    const BLOCK: usize = 512;
    rows.par_chunks(BLOCK * dim)
        .flat_map_iter(|block| {
            let n = block.len() / dim;
            let mut dots = vec![0f32; n * k];
            // SAFETY: the slices hold exactly n x dim, k x dim and n x k values with the
            // strides given (row-major A, C^T read column-wise, row-major output).
            unsafe {
                matrixmultiply::sgemm(
                    n,
                    dim,
                    k,
                    1.0,
                    block.as_ptr(),
                    dim as isize,
                    1,
                    centres.as_ptr(),
                    1,
                    dim as isize,
                    0.0,
                    dots.as_mut_ptr(),
                    k as isize,
                    1,
                );
            }
            (0..n)
                .map(|r| {
                    let row = &dots[r * k..(r + 1) * k];
                    let mut best = (f32::INFINITY, 0u32);
                    for (j, &d) in row.iter().enumerate() {
                        let dist = norms[j] - 2.0 * d;
                        if dist < best.0 {
                            best = (dist, j as u32);
                        }
                    }
                    best.1
                })
                .collect::<Vec<_>>()
        })
        .collect()
}

/// Learns the vocabulary from the map images' plain descriptors and returns it with each
/// image's global descriptor (same order as `images`).
pub fn learn_vocabulary(images: &[&Descriptors], opts: &VocabOptions) -> Result<(Vocabulary, Vec<Vec<f32>>)> {
    if opts.k == 0 || opts.iterations == 0 || opts.sample == 0 {
        return Err(input(format!("vocabulary options must be >= 1: {opts:?}")));
    }
    let per_image: Vec<(Vec<f32>, usize)> = images.par_iter().map(|d| as_float_rows(d)).collect();
    let dim = per_image.first().map(|p| p.1).unwrap_or(0);
    let all: Vec<f32> = per_image.iter().flat_map(|p| p.0.iter().copied()).collect();
    let n = all.len().checked_div(dim).unwrap_or(0);
    if n == 0 {
        return Err(input("cannot learn a vocabulary: the map has no descriptors"));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let m = opts.sample.min(n);
    let idx = sample(&mut rng, n, m).into_vec();
    let train: Vec<f32> = idx.iter().flat_map(|&i| all[i * dim..(i + 1) * dim].iter().copied()).collect();
    let k = opts.k.min(m);
    let init = sample(&mut rng, m, k).into_vec();
    let mut centres: Vec<f32> = init.iter().flat_map(|&i| train[i * dim..(i + 1) * dim].iter().copied()).collect();
    for _ in 0..opts.iterations {
        let a = assign(&train, dim, &centres, k);
        let mut sums = vec![0f64; k * dim];
        let mut counts = vec![0usize; k];
        for (r, &w) in a.iter().enumerate() {
            counts[w as usize] += 1;
            for (s, v) in sums[w as usize * dim..(w as usize + 1) * dim].iter_mut().zip(&train[r * dim..(r + 1) * dim]) {
                *s += *v as f64;
            }
        }
        for j in 0..k {
            if counts[j] == 0 {
                // Empty word: reseed from a random training row.
                let r = sample(&mut rng, m, 1).index(0);
                centres[j * dim..(j + 1) * dim].copy_from_slice(&train[r * dim..(r + 1) * dim]);
            } else {
                for (c, s) in centres[j * dim..(j + 1) * dim].iter_mut().zip(&sums[j * dim..(j + 1) * dim]) {
                    *c = (*s / counts[j] as f64) as f32;
                }
            }
        }
    }
    // Term frequencies per image, then smoothed idf (1 + ln((1 + N) / (1 + n_w))).
    let tfs: Vec<Vec<f32>> = per_image
        .par_iter()
        .map(|(rows, _)| {
            let mut h = vec![0f32; k];
            for w in assign(rows, dim, &centres, k) {
                h[w as usize] += 1.0;
            }
            h
        })
        .collect();
    let nimg = tfs.len() as f32;
    let idf: Vec<f32> = (0..k).map(|w| 1.0 + ((1.0 + nimg) / (1.0 + tfs.iter().filter(|h| h[w] > 0.0).count() as f32)).ln()).collect();
    let vocab = Vocabulary { k, dim, centres, idf };
    let globals = tfs.into_iter().map(|h| weigh(&vocab, h)).collect();
    Ok((vocab, globals))
}

fn weigh(vocab: &Vocabulary, mut h: Vec<f32>) -> Vec<f32> {
    for (v, w) in h.iter_mut().zip(&vocab.idf) {
        *v *= w;
    }
    ksi_semantic::l2_normalize(&mut h);
    h
}

/// The global descriptor (L2-normalised tf-idf histogram) of one image's plain descriptors.
pub fn global_descriptor(vocab: &Vocabulary, d: &Descriptors) -> Vec<f32> {
    let (rows, dim) = as_float_rows(d);
    let mut h = vec![0f32; vocab.k];
    if dim == vocab.dim {
        for w in assign(&rows, dim, &vocab.centres, vocab.k) {
            h[w as usize] += 1.0;
        }
    }
    weigh(vocab, h)
}

/// VLAD of one image's plain descriptors over the vocabulary's words: `k x dim` values, L2-normalised
/// (all zero when the descriptors do not fit the vocabulary).
pub fn vlad(vocab: &Vocabulary, d: &Descriptors) -> Vec<f32> {
    let (rows, dim) = as_float_rows(d);
    let (k, vd) = (vocab.k, vocab.dim);
    let mut v = vec![0f32; k * vd];
    if dim != vd || rows.is_empty() {
        return v;
    }
    for (r, w) in assign(&rows, dim, &vocab.centres, k).into_iter().enumerate() {
        let w = w as usize;
        let (acc, centre, row) = (&mut v[w * vd..(w + 1) * vd], &vocab.centres[w * vd..(w + 1) * vd], &rows[r * dim..(r + 1) * dim]);
        for ((a, c), x) in acc.iter_mut().zip(centre).zip(row) {
            *a += x - c;
        }
    }
    for x in &mut v {
        *x = x.signum() * x.abs().sqrt();
    }
    for block in v.chunks_exact_mut(vd) {
        ksi_semantic::l2_normalize(block);
    }
    ksi_semantic::l2_normalize(&mut v);
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kmeans_separates_clusters_and_retrieves_the_same_image() {
        // Three images whose descriptors come from disjoint clusters.
        let dim = 8;
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        use rand::Rng;
        let image = |centre: usize, rng: &mut ChaCha8Rng| {
            let mut v = Vec::new();
            for _ in 0..200 {
                for d in 0..dim {
                    v.push(if d == centre { 1.0 } else { 0.0 } + rng.random_range(-0.05f32..0.05));
                }
            }
            Descriptors::float(dim, v).expect("whole rows")
        };
        let imgs = [image(0, &mut rng), image(3, &mut rng), image(6, &mut rng)];
        let (vocab, globals) =
            learn_vocabulary(&imgs.iter().collect::<Vec<_>>(), &VocabOptions { k: 6, ..Default::default() }).expect("vocab");
        assert_eq!(vocab.k, 6);
        let q = global_descriptor(&vocab, &image(3, &mut rng));
        let sims: Vec<f32> = globals.iter().map(|g| g.iter().zip(&q).map(|(a, b)| a * b).sum()).collect();
        assert!(sims[1] > 0.9 && sims[0] < 0.1 && sims[2] < 0.1, "{sims:?}");
    }

    #[test]
    fn vlad_describes_where_descriptors_sit_within_their_words() {
        use rand::Rng;
        // Two words; image X's descriptors sit right of both centres, image Y's above them.
        let vocab = Vocabulary { k: 2, dim: 2, centres: vec![0.0, 0.0, 10.0, 10.0], idf: vec![1.0, 1.0] };
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut image = |dx: f32, dy: f32| {
            let mut v = Vec::new();
            for k in 0..40 {
                let c = if k % 2 == 0 { 0.0 } else { 10.0 };
                v.extend([c + dx + rng.random_range(-0.2f32..0.2), c + dy + rng.random_range(-0.2f32..0.2)]);
            }
            Descriptors::float(2, v).expect("rows")
        };
        let (x, y, x2) = (vlad(&vocab, &image(1.0, 0.0)), vlad(&vocab, &image(0.0, 1.0)), vlad(&vocab, &image(1.0, 0.0)));
        let dot = |a: &[f32], b: &[f32]| a.iter().zip(b).map(|(p, q)| p * q).sum::<f32>();
        assert_eq!(x.len(), 4);
        assert!((dot(&x, &x) - 1.0).abs() < 1e-5, "unit length");
        assert!(dot(&x, &x2) > 0.95 && dot(&x, &y) < 0.3, "{} {}", dot(&x, &x2), dot(&x, &y));
        // Bag of words cannot tell them apart: both fill the two words equally.
        let (bx, by) = (global_descriptor(&vocab, &image(1.0, 0.0)), global_descriptor(&vocab, &image(0.0, 1.0)));
        assert!(dot(&bx, &by) > 0.99);
        // Descriptors of another width give the zero vector, not a panic.
        assert!(vlad(&vocab, &Descriptors::float(4, vec![0.5; 8]).expect("rows")).iter().all(|&v| v == 0.0));
    }
}
