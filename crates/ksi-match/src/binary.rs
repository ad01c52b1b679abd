//! Binary distance tiles: XOR + popcount over rows packed into 64-bit words.

use crate::{BlockResult, Nearest, run_blocks};

/// Query rows per parallel block.
const QB: usize = 64;

/// Packs N rows of `bytes` bytes into N rows of `words` little-endian u64 (zero padded).
fn pack(x: &[u8], bytes: usize, words: usize) -> Vec<u64> {
    let mut out = vec![0u64; x.len() / bytes * words];
    for (row, dst) in x.chunks_exact(bytes).zip(out.chunks_exact_mut(words)) {
        for (w, chunk) in dst.iter_mut().zip(row.chunks(8)) {
            let mut b = [0u8; 8];
            b[..chunk.len()].copy_from_slice(chunk);
            *w = u64::from_le_bytes(b);
        }
    }
    out
}

/// Train rows per tile.
const TB: usize = 256;

#[inline(always)]
fn scan<const W: usize>(q: &[u64], t: &[u64], words: usize, s: usize, e: usize, m: usize) -> BlockResult {
    let w = if W == 0 { words } else { W };
    let mut res = BlockResult::new(e - s, m);
    let mut dists = [0f32; TB];
    for t0 in (0..m).step_by(TB) {
        let t1 = (t0 + TB).min(m);
        let tile = &t[t0 * w..t1 * w];
        for (r, qi) in (s..e).enumerate() {
            let a = &q[qi * w..(qi + 1) * w];
            for (d, b) in dists.iter_mut().zip(tile.chunks_exact(w)) {
                let mut h = 0u32;
                for k in 0..w {
                    h += (a[k] ^ b[k]).count_ones();
                }
                *d = h as f32;
            }
            res.push_row(r, qi as u32, t0, &dists[..t1 - t0]);
        }
    }
    res
}

// Inlined into the popcnt-enabled caller so `count_ones` compiles to `popcnt` there.
#[inline(always)]
fn scan_dispatch(q: &[u64], t: &[u64], words: usize, s: usize, e: usize, m: usize) -> BlockResult {
    match words {
        4 => scan::<4>(q, t, words, s, e, m),
        8 => scan::<8>(q, t, words, s, e, m),
        _ => scan::<0>(q, t, words, s, e, m),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "popcnt")]
fn scan_popcnt(q: &[u64], t: &[u64], words: usize, s: usize, e: usize, m: usize) -> BlockResult {
    scan_dispatch(q, t, words, s, e, m)
}

pub(crate) fn nearest(query: &[u8], train: &[u8], bytes: usize, n: usize, m: usize) -> Nearest {
    let words = bytes.div_ceil(8);
    let q = pack(query, bytes, words);
    let t = pack(train, bytes, words);
    #[cfg(target_arch = "x86_64")]
    let fast = std::arch::is_x86_feature_detected!("popcnt");
    run_blocks(n, m, QB, |s, e| {
        #[cfg(target_arch = "x86_64")]
        if fast {
            // SAFETY: the CPU supports popcnt (checked above).
            return unsafe { scan_popcnt(&q, &t, words, s, e, m) };
        }
        scan_dispatch(&q, &t, words, s, e, m)
    })
}
