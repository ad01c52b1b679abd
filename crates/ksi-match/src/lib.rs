//! Descriptor matching for the KSI suite: brute-force (mutual) nearest neighbours with Lowe's
//! ratio test.
//!
//! Takes two descriptor matrices of the same kind and width (row-major N x D `f32` compared with
//! L2, or N x B packed bytes compared with Hamming); gives [`Matches`]: index pairs
//! `(query row, train row)` in ascending query order with their distances (L2, not squared, for
//! float; bit count for binary).
//!
//! A match `(i, j)` is kept when `j` is the nearest train row of query `i`, the ratio test passes
//! (`d1 < ratio * d2` with `d2` the second-nearest distance of query `i`; always passes when the
//! train set has a single row, or when `ratio >= 1`), and, with [`MatchOptions::mutual`], `i` is
//! also the nearest query row of `j`. Ties go to the lower index.
//!
//! Both directions come out of one pass over the N x M distance matrix, which is never stored:
//! query rows are split into blocks processed in parallel with rayon, each block computes its
//! distance tile against a block of train rows, keeps best/second per query row and best per
//! train row, and the per-block train-row minima are merged at the end. Float tiles use
//! `||a - b||^2 = ||a||^2 + ||b||^2 - 2 a.b` with the dot products from `matrixmultiply`'s SGEMM
//! (runtime AVX/FMA dispatch), so descriptors need not be normalised. Binary tiles XOR and
//! popcount 64-bit words. This is hand-written because the crates that match descriptors
//! (kornia's SIFT/ORB matchers) are single-pass one-directional or guided matchers without a
//! mutual check over a shared distance pass.
//!
//! [`guided_match`] restricts the candidates to an epipolar band (COLMAP's guided matching).
//!
//! [`match_float_two_pass`] / [`match_binary_two_pass`] give the paper's homogeneous variant
//! (semantic keypoints against semantic ones, background against background) for the ablation.

use ksi_features::{BinaryFeatures, Descriptors, DescriptorsRef, Features};
use rayon::prelude::*;

mod binary;
mod float;
mod guided;
mod two_pass;

pub use guided::{GuidedMatches, guided_match, row_distance};
pub use two_pass::{match_binary_two_pass, match_float_two_pass};

/// Errors of matching: the inputs do not describe two compatible descriptor matrices.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MatchError {
    /// The two sets have different descriptor widths.
    #[error("descriptor width mismatch: query has {query}, train has {train}")]
    DimensionMismatch {
        /// Width of the query descriptors.
        query: usize,
        /// Width of the train descriptors.
        train: usize,
    },
    /// A buffer is not a whole number of rows.
    #[error("{which} descriptors: {len} values is not a multiple of the width {width}")]
    Ragged {
        /// `query` or `train`.
        which: &'static str,
        /// Buffer length.
        len: usize,
        /// Row width.
        width: usize,
    },
    /// Float and binary descriptors cannot be compared.
    #[error("cannot match {query} descriptors against {train} descriptors")]
    KindMismatch {
        /// Kind of the query set.
        query: &'static str,
        /// Kind of the train set.
        train: &'static str,
    },
    /// An option is out of range.
    #[error("match option {name}: {message}")]
    Option {
        /// Option name.
        name: &'static str,
        /// What is wrong.
        message: String,
    },
    /// More rows than `u32` indices can address.
    #[error("{which} set has {rows} rows, more than u32 indices allow")]
    TooMany {
        /// `query` or `train`.
        which: &'static str,
        /// Row count.
        rows: usize,
    },
}

/// Matching options.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatchOptions {
    /// Lowe ratio: keep a match only if `best < ratio * second_best` (distances, not squared).
    /// `>= 1` disables the test. Default 0.8.
    pub ratio: f32,
    /// Keep only mutual nearest neighbours. Default true.
    pub mutual: bool,
    /// Drop matches farther than this (L2 for float, bits for binary). Default none.
    pub max_distance: Option<f32>,
}

impl Default for MatchOptions {
    fn default() -> Self {
        Self { ratio: 0.8, mutual: true, max_distance: None }
    }
}

impl MatchOptions {
    pub(crate) fn validate(&self) -> Result<(), MatchError> {
        if self.ratio.is_nan() || self.ratio <= 0.0 {
            return Err(MatchError::Option { name: "ratio", message: format!("must be > 0, got {}", self.ratio) });
        }
        if let Some(d) = self.max_distance
            && (d.is_nan() || d < 0.0)
        {
            return Err(MatchError::Option { name: "max_distance", message: format!("must be >= 0, got {d}") });
        }
        Ok(())
    }
}

/// Matches between a query set and a train set.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Matches {
    /// `(query row, train row)`, ascending by query row.
    pub pairs: Vec<(u32, u32)>,
    /// Distance of each pair (L2 for float descriptors, Hamming bits for binary).
    pub distances: Vec<f32>,
}

impl Matches {
    /// Number of matches.
    pub fn len(&self) -> usize {
        self.pairs.len()
    }
    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.pairs.is_empty()
    }
}

/// Per-query nearest/second-nearest and per-train nearest, as squared L2 (float) or bits
/// (binary), from one pass over the distance matrix.
pub(crate) struct Nearest {
    /// Nearest train row per query row (`u32::MAX` when the train set is empty).
    pub best: Vec<u32>,
    /// Distance to it.
    pub d1: Vec<f32>,
    /// Distance to the second nearest (infinity if none).
    pub d2: Vec<f32>,
    /// Nearest query row per train row.
    pub col_best: Vec<u32>,
}

/// One query block's partial result: rows are final, train-row minima are block-local.
pub(crate) struct BlockResult {
    pub best: Vec<u32>,
    pub d1: Vec<f32>,
    pub d2: Vec<f32>,
    pub col_d: Vec<f32>,
    pub col_best: Vec<u32>,
}

impl BlockResult {
    pub(crate) fn new(rows: usize, cols: usize) -> Self {
        Self {
            best: vec![u32::MAX; rows],
            d1: vec![f32::INFINITY; rows],
            d2: vec![f32::INFINITY; rows],
            col_d: vec![f32::INFINITY; cols],
            col_best: vec![u32::MAX; cols],
        }
    }

    /// Feeds the distances between block row `r` (global query row `q`) and train rows
    /// `j0..j0 + dists.len()`. The row minimum runs in registers; the train-row minima are a
    /// branch-free select the compiler vectorises.
    #[inline(always)]
    pub(crate) fn push_row(&mut self, r: usize, q: u32, j0: usize, dists: &[f32]) {
        let (mut d1, mut d2, mut best) = (self.d1[r], self.d2[r], self.best[r]);
        for (c, &d) in dists.iter().enumerate() {
            if d < d2 {
                if d < d1 {
                    d2 = d1;
                    d1 = d;
                    best = (j0 + c) as u32;
                } else {
                    d2 = d;
                }
            }
        }
        (self.d1[r], self.d2[r], self.best[r]) = (d1, d2, best);
        let n = dists.len();
        let cols = self.col_d[j0..j0 + n].iter_mut().zip(self.col_best[j0..j0 + n].iter_mut());
        for ((cd, cb), &d) in cols.zip(dists) {
            let better = d < *cd;
            *cd = if better { d } else { *cd };
            *cb = if better { q } else { *cb };
        }
    }
}

/// Runs `block` over query blocks of `rows_per_block` rows in parallel and merges the results.
pub(crate) fn run_blocks<F>(n_query: usize, n_train: usize, rows_per_block: usize, block: F) -> Nearest
where
    F: Fn(usize, usize) -> BlockResult + Sync,
{
    let starts: Vec<usize> = (0..n_query).step_by(rows_per_block.max(1)).collect();
    let parts: Vec<BlockResult> = starts.par_iter().map(|&s| block(s, (s + rows_per_block).min(n_query))).collect();
    let mut out = Nearest {
        best: Vec::with_capacity(n_query),
        d1: Vec::with_capacity(n_query),
        d2: Vec::with_capacity(n_query),
        col_best: vec![u32::MAX; n_train],
    };
    let mut col_d = vec![f32::INFINITY; n_train];
    // Blocks are in ascending query order and the comparison is strict, so ties keep the lowest
    // query index, exactly as a sequential scan would.
    for p in parts {
        out.best.extend_from_slice(&p.best);
        out.d1.extend_from_slice(&p.d1);
        out.d2.extend_from_slice(&p.d2);
        for ((cd, cb), (&pd, &pb)) in col_d.iter_mut().zip(out.col_best.iter_mut()).zip(p.col_d.iter().zip(&p.col_best)) {
            if pd < *cd {
                *cd = pd;
                *cb = pb;
            }
        }
    }
    out
}

/// Applies ratio, mutual and distance filters. `to_distance` maps the stored distance (squared
/// L2 or bits) to the reported one; `ratio` compares reported distances.
fn select(nn: &Nearest, opts: &MatchOptions, to_distance: impl Fn(f32) -> f32) -> Matches {
    let mut m = Matches::default();
    for (i, &j) in nn.best.iter().enumerate() {
        if j == u32::MAX {
            continue;
        }
        let d1 = to_distance(nn.d1[i]);
        // Distances are never NaN here, so `>=` is the negation of the ratio test's `<`.
        if opts.ratio < 1.0 && nn.d2[i].is_finite() && d1 >= opts.ratio * to_distance(nn.d2[i]) {
            continue;
        }
        if opts.mutual && nn.col_best[j as usize] != i as u32 {
            continue;
        }
        if opts.max_distance.is_some_and(|t| d1 > t) {
            continue;
        }
        m.pairs.push((i as u32, j));
        m.distances.push(d1);
    }
    m
}

fn rows(which: &'static str, len: usize, width: usize) -> Result<usize, MatchError> {
    if width == 0 {
        return if len == 0 { Ok(0) } else { Err(MatchError::Ragged { which, len, width }) };
    }
    if !len.is_multiple_of(width) {
        return Err(MatchError::Ragged { which, len, width });
    }
    let n = len / width;
    if n >= u32::MAX as usize {
        return Err(MatchError::TooMany { which, rows: n });
    }
    Ok(n)
}

/// Matches row-major float descriptors (`query`: N x dim, `train`: M x dim) with L2 distance.
///
/// `dim` is shared; use [`match_descriptors`] to check two widths against each other.
pub fn match_float(query: &[f32], train: &[f32], dim: usize, opts: &MatchOptions) -> Result<Matches, MatchError> {
    opts.validate()?;
    let n = rows("query", query.len(), dim)?;
    let m = rows("train", train.len(), dim)?;
    if n == 0 || m == 0 {
        return Ok(Matches::default());
    }
    let nn = float::nearest(query, train, dim, n, m);
    Ok(select(&nn, opts, |d2| d2.max(0.0).sqrt()))
}

/// Matches row-major packed binary descriptors (`query`: N x bytes, `train`: M x bytes) with
/// Hamming distance.
pub fn match_binary(query: &[u8], train: &[u8], bytes: usize, opts: &MatchOptions) -> Result<Matches, MatchError> {
    opts.validate()?;
    let n = rows("query", query.len(), bytes)?;
    let m = rows("train", train.len(), bytes)?;
    if n == 0 || m == 0 {
        return Ok(Matches::default());
    }
    let nn = binary::nearest(query, train, bytes, n, m);
    Ok(select(&nn, opts, |d| d))
}

/// Shared checks of [`match_descriptors`] for (buffer length, width) of both sides: a width
/// mismatch is an error unless one side is empty (an empty set may carry any width); an empty
/// side gives `Some(no matches)` after validating each side against its own width.
fn empty_or_mismatch(query: (usize, usize), train: (usize, usize), opts: &MatchOptions) -> Result<Option<Matches>, MatchError> {
    let ((ql, a), (tl, b)) = (query, train);
    if ql == 0 || tl == 0 {
        opts.validate()?;
        rows("query", ql, a)?;
        rows("train", tl, b)?;
        return Ok(Some(Matches::default()));
    }
    if a != b {
        return Err(MatchError::DimensionMismatch { query: a, train: b });
    }
    Ok(None)
}

/// Matches two descriptor matrices of the same kind and width.
pub fn match_descriptors(query: DescriptorsRef<'_>, train: DescriptorsRef<'_>, opts: &MatchOptions) -> Result<Matches, MatchError> {
    match (query, train) {
        (DescriptorsRef::Float { dim: a, data: q }, DescriptorsRef::Float { dim: b, data: t }) => {
            if let Some(m) = empty_or_mismatch((q.len(), a), (t.len(), b), opts)? {
                return Ok(m);
            }
            match_float(q, t, a, opts)
        }
        (DescriptorsRef::Binary { bytes: a, data: q }, DescriptorsRef::Binary { bytes: b, data: t }) => {
            if let Some(m) = empty_or_mismatch((q.len(), a), (t.len(), b), opts)? {
                return Ok(m);
            }
            match_binary(q, t, a, opts)
        }
        (q, t) => Err(MatchError::KindMismatch { query: kind(&q), train: kind(&t) }),
    }
}

fn kind(d: &DescriptorsRef<'_>) -> &'static str {
    match d {
        DescriptorsRef::Float { .. } => "float",
        DescriptorsRef::Binary { .. } => "binary",
    }
}

/// Matches two owned descriptor matrices (the one float/binary dispatch of the suite).
pub fn match_pair(query: &Descriptors, train: &Descriptors, opts: &MatchOptions) -> Result<Matches, MatchError> {
    match_descriptors(query.view(), train.view(), opts)
}

/// Matches two float feature sets (e.g. SIFT, or KSI-enriched SIFT).
pub fn match_features(query: &Features, train: &Features, opts: &MatchOptions) -> Result<Matches, MatchError> {
    match_descriptors(query.descriptors_ref(), train.descriptors_ref(), opts)
}

/// Matches two binary feature sets (e.g. ORB).
pub fn match_binary_features(query: &BinaryFeatures, train: &BinaryFeatures, opts: &MatchOptions) -> Result<Matches, MatchError> {
    match_descriptors(query.descriptors_ref(), train.descriptors_ref(), opts)
}

#[cfg(test)]
mod tests;
