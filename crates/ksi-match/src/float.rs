//! Float distance tiles: squared L2 from SGEMM dot products and precomputed row norms.

use crate::{BlockResult, Nearest, run_blocks};

/// Query rows per parallel block.
const QB: usize = 64;
/// Train rows per tile (a 64 x 256 f32 tile is 64 KiB).
const TB: usize = 256;

/// Squared row norms.
fn norms(x: &[f32], dim: usize) -> Vec<f32> {
    x.chunks_exact(dim).map(|r| r.iter().map(|v| v * v).sum()).collect()
}

pub(crate) fn nearest(query: &[f32], train: &[f32], dim: usize, n: usize, m: usize) -> Nearest {
    let nq = norms(query, dim);
    let nt = norms(train, dim);
    run_blocks(n, m, QB, |s, e| {
        let rows = e - s;
        let mut res = BlockResult::new(rows, m);
        let mut tile = vec![0f32; rows * TB];
        let a = &query[s * dim..e * dim];
        for t0 in (0..m).step_by(TB) {
            let t1 = (t0 + TB).min(m);
            let cols = t1 - t0;
            let b = &train[t0 * dim..t1 * dim];
            // tile[r * cols + c] = a_r . b_c  (A: rows x dim row-major; B^T: dim x cols).
            // SAFETY: the strides describe exactly the slices above: A is rows x dim with row
            // stride dim, B^T is dim x cols read from the cols x dim row-major B (row stride 1,
            // column stride dim), C is rows x cols with row stride cols and lies within `tile`.
            unsafe {
                matrixmultiply::sgemm(
                    rows,
                    dim,
                    cols,
                    1.0,
                    a.as_ptr(),
                    dim as isize,
                    1,
                    b.as_ptr(),
                    1,
                    dim as isize,
                    0.0,
                    tile.as_mut_ptr(),
                    cols as isize,
                    1,
                );
            }
            for r in 0..rows {
                let na = nq[s + r];
                let row = &mut tile[r * cols..(r + 1) * cols];
                for (d, &nb) in row.iter_mut().zip(&nt[t0..t1]) {
                    *d = (na + nb - 2.0 * *d).max(0.0);
                }
                res.push_row(r, (s + r) as u32, t0, row);
            }
        }
        res
    })
}
