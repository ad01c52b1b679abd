//! The paper's homogeneous two-pass matching, for the ablation against the default single
//! heterogeneous pass.
//!
//! Takes two descriptor matrices and, per row, whether the keypoint is semantic (assigned to a
//! trunk/building instance); gives [`Matches`] where semantic rows were matched only against
//! semantic rows (pass 1) and background rows only against background rows (pass 2), each pass
//! with the full [`MatchOptions`] (ratio test and mutual check within its own subset), merged
//! in ascending query order with the original row indices.

use crate::{MatchError, MatchOptions, Matches, match_binary, match_float};

fn check_flags(which: &'static str, flags: &[bool], rows: usize) -> Result<(), MatchError> {
    if flags.len() != rows {
        return Err(MatchError::Option { name: which, message: format!("{} flags for {rows} descriptor rows", flags.len()) });
    }
    Ok(())
}

fn rows_of(which: &'static str, len: usize, width: usize) -> Result<usize, MatchError> {
    if width == 0 || !len.is_multiple_of(width) {
        return Err(MatchError::Ragged { which, len, width });
    }
    Ok(len / width)
}

/// Rows of `data` (width `w`) whose flag equals `want`, and their original indices.
fn subset<T: Copy>(data: &[T], w: usize, flags: &[bool], want: bool) -> (Vec<T>, Vec<u32>) {
    let mut out = Vec::new();
    let mut idx = Vec::new();
    for (k, (row, &f)) in data.chunks_exact(w).zip(flags).enumerate() {
        if f == want {
            out.extend_from_slice(row);
            idx.push(k as u32);
        }
    }
    (out, idx)
}

fn two_pass<T: Copy>(
    query: &[T],
    train: &[T],
    width: usize,
    query_semantic: &[bool],
    train_semantic: &[bool],
    matcher: impl Fn(&[T], &[T]) -> Result<Matches, MatchError>,
) -> Result<Matches, MatchError> {
    let (n, m) = (rows_of("query", query.len(), width)?, rows_of("train", train.len(), width)?);
    check_flags("query_semantic", query_semantic, n)?;
    check_flags("train_semantic", train_semantic, m)?;
    let mut merged: Vec<(u32, u32, f32)> = Vec::new();
    for want in [true, false] {
        let (q, qi) = subset(query, width, query_semantic, want);
        let (t, ti) = subset(train, width, train_semantic, want);
        if qi.is_empty() || ti.is_empty() {
            continue;
        }
        let r = matcher(&q, &t)?;
        merged.extend(r.pairs.iter().zip(&r.distances).map(|(&(i, j), &d)| (qi[i as usize], ti[j as usize], d)));
    }
    merged.sort_unstable_by_key(|x| x.0);
    Ok(Matches { pairs: merged.iter().map(|x| (x.0, x.1)).collect(), distances: merged.iter().map(|x| x.2).collect() })
}

/// Two-pass matching of float descriptors (L2).
pub fn match_float_two_pass(
    query: &[f32],
    train: &[f32],
    dim: usize,
    query_semantic: &[bool],
    train_semantic: &[bool],
    opts: &MatchOptions,
) -> Result<Matches, MatchError> {
    two_pass(query, train, dim, query_semantic, train_semantic, |q, t| match_float(q, t, dim, opts))
}

/// Two-pass matching of packed binary descriptors (Hamming).
pub fn match_binary_two_pass(
    query: &[u8],
    train: &[u8],
    bytes: usize,
    query_semantic: &[bool],
    train_semantic: &[bool],
    opts: &MatchOptions,
) -> Result<Matches, MatchError> {
    two_pass(query, train, bytes, query_semantic, train_semantic, |q, t| match_binary(q, t, bytes, opts))
}
