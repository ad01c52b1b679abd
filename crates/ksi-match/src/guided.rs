//! Guided matching (COLMAP's): nearest neighbours searched only among the candidates close to a
//! known epipolar geometry.
//!
//! Takes two keypoint sets with their descriptors (float or binary, same width) and a
//! fundamental matrix `F` (pixels of A to epipolar lines in B); gives the one-way ratio-test
//! passes and the kept `(row of A, row of B)` pairs. For each keypoint of A its nearest and
//! second-nearest descriptor among B's keypoints within `max_px` (Sampson distance) of its
//! epipolar line; kept when the ratio test passes and, with [`MatchOptions::mutual`], A's
//! keypoint is also the nearest of B's among A's candidates for it. On the vineyard the repeated
//! trunk texture makes an unguided ratio test reject most correct matches; restricting the
//! candidates to the epipolar band keeps them.

use ksi_features::Descriptors;
use nalgebra::{Matrix3, Point2, Vector3};

use crate::{MatchError, MatchOptions};

/// Distance between row `i` of `a` and row `j` of `b`: L2 for floats, Hamming bits for bytes.
pub fn row_distance(a: &Descriptors, i: usize, b: &Descriptors, j: usize) -> f32 {
    match (a.row_f32(i), b.row_f32(j), a.row_u8(i), b.row_u8(j)) {
        (Some(x), Some(y), _, _) => x.iter().zip(y).map(|(p, q)| (p - q) * (p - q)).sum::<f32>().sqrt(),
        (_, _, Some(x), Some(y)) => x.iter().zip(y).map(|(p, q)| (p ^ q).count_ones()).sum::<u32>() as f32,
        _ => f32::INFINITY,
    }
}

/// Result of [`guided_match`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GuidedMatches {
    /// Keypoints of A whose nearest in-band neighbour passed the ratio (and distance) test,
    /// before the mutual check.
    pub one_way: usize,
    /// Kept `(row of A, row of B)` pairs, ascending by A.
    pub pairs: Vec<(u32, u32)>,
}

/// Guided matching of `(ka, da)` against `(kb, db)` under `f` (see the module doc).
pub fn guided_match(
    ka: &[Point2<f64>],
    da: &Descriptors,
    kb: &[Point2<f64>],
    db: &Descriptors,
    f: &Matrix3<f64>,
    max_px: f64,
    opts: &MatchOptions,
) -> Result<GuidedMatches, MatchError> {
    opts.validate()?;
    if da.dtype() != db.dtype() {
        let kind = |d: &Descriptors| if d.as_f32().is_some() { "float" } else { "binary" };
        return Err(MatchError::KindMismatch { query: kind(da), train: kind(db) });
    }
    if da.dim() != db.dim() {
        return Err(MatchError::DimensionMismatch { query: da.dim(), train: db.dim() });
    }
    let (na, nb) = (da.rows(), db.rows());
    if na != ka.len() {
        return Err(MatchError::Ragged { which: "query", len: na, width: ka.len() });
    }
    if nb != kb.len() {
        return Err(MatchError::Ragged { which: "train", len: nb, width: kb.len() });
    }
    let lines_a: Vec<Vector3<f64>> = ka.iter().map(|p| f * Vector3::new(p.x, p.y, 1.0)).collect();
    let lines_b: Vec<Vector3<f64>> = kb.iter().map(|p| f.transpose() * Vector3::new(p.x, p.y, 1.0)).collect();
    let max2 = max_px * max_px;
    // Best of each B keypoint over A (for the mutual check): (distance, index).
    let mut best_b = vec![(f32::INFINITY, u32::MAX); nb];
    let mut best_a = vec![(f32::INFINITY, f32::INFINITY, u32::MAX); na];
    for i in 0..na {
        let l = lines_a[i];
        let la2 = l.x * l.x + l.y * l.y;
        for j in 0..nb {
            let x2 = Vector3::new(kb[j].x, kb[j].y, 1.0);
            let num = x2.dot(&l);
            let lb = lines_b[j];
            let den = la2 + lb.x * lb.x + lb.y * lb.y;
            if den <= 0.0 || num * num > max2 * den {
                continue;
            }
            let d = row_distance(da, i, db, j);
            let e = &mut best_a[i];
            if d < e.0 {
                *e = (d, e.0, j as u32);
            } else if d < e.1 {
                e.1 = d;
            }
            if d < best_b[j].0 {
                best_b[j] = (d, i as u32);
            }
        }
    }
    let mut out = GuidedMatches::default();
    for (i, &(d1, d2, j)) in best_a.iter().enumerate() {
        if j == u32::MAX {
            continue;
        }
        if opts.ratio < 1.0 && d2.is_finite() && d1 >= opts.ratio * d2 {
            continue;
        }
        if opts.max_distance.is_some_and(|m| d1 > m) {
            continue;
        }
        out.one_way += 1;
        if opts.mutual && best_b[j as usize].1 != i as u32 {
            continue;
        }
        out.pairs.push((i as u32, j));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A pure sideways translation by 1 (normalised units, K = I): epipolar lines are the rows.
    fn sideways() -> Matrix3<f64> {
        // E = [t]x R with t = (1, 0, 0), R = I.
        Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0)
    }

    #[test]
    fn guided_matching_keeps_true_matches_that_a_look_alike_off_the_epipolar_line_hides() {
        let f = sideways();
        let ka: Vec<Point2<f64>> = (0..4).map(|k| Point2::new(10.0 * k as f64, 50.0 * k as f64)).collect();
        let mut kb: Vec<Point2<f64>> = ka.iter().map(|p| Point2::new(p.x - 3.0, p.y)).collect();
        // B gets, for each point, a twin with the same descriptor 40 px below (a repeated trunk).
        let twins: Vec<Point2<f64>> = kb.iter().map(|p| Point2::new(p.x, p.y + 40.0)).collect();
        kb.extend(twins);
        let dim = 8;
        let row = |k: usize| (0..dim).map(|d| if d == k { 1.0f32 } else { 0.0 }).collect::<Vec<f32>>();
        let da = Descriptors::float(dim, (0..4).flat_map(row).collect()).expect("4 rows");
        let db = Descriptors::float(dim, (0..8).flat_map(|k| row(k % 4)).collect()).expect("8 rows");
        let opts = MatchOptions { ratio: 0.8, mutual: true, max_distance: None };
        let unguided = crate::match_descriptors(da.view(), db.view(), &opts).expect("match");
        assert!(unguided.pairs.is_empty(), "every query has two equal candidates: {:?}", unguided.pairs);
        let m = guided_match(&ka, &da, &kb, &db, &f, 2.0, &opts).expect("guided");
        assert_eq!(m.one_way, 4);
        assert_eq!(m.pairs, vec![(0, 0), (1, 1), (2, 2), (3, 3)]);
        // Binary rows work the same way.
        let ba = Descriptors::binary(1, vec![1, 2, 4, 8]).expect("4 rows");
        let bb = Descriptors::binary(1, vec![1, 2, 4, 8, 1, 2, 4, 8]).expect("8 rows");
        assert_eq!(guided_match(&ka, &ba, &kb, &bb, &f, 2.0, &opts).expect("binary").pairs.len(), 4);
        // Mismatched inputs are errors, not panics.
        assert!(guided_match(&ka[..3], &da, &kb, &db, &f, 2.0, &opts).is_err());
        assert!(guided_match(&ka, &da, &kb, &bb, &f, 2.0, &opts).is_err(), "float against binary");
    }
}
