//! 2-D affine and similarity maps between images: least-squares fits, a small RANSAC for each
//! (3-point affine, 2-point similarity; fixed seed, least-squares refit on the inliers), and the
//! map algebra (apply, invert, compose, singular values).
//!
//! Takes point correspondences `src[i] -> dst[i]` in pixels; gives an [`Affine2`] and its inlier
//! indices. Used by the annotator's label propagation (one map per instance from SIFT matches).
//! Written here rather than taken from kornia/nalgebra because the systems are 3x3 and the loop
//! needs the annotator's exact sampling (deterministic per instance seed).

/// 2x3 affine map `[a b c; d e f]`: `x' = a x + b y + c`, `y' = d x + e y + f`.
pub type Affine2 = [f64; 6];

/// The identity map.
pub const IDENTITY: Affine2 = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0];

/// RANSAC parameters of [`ransac_affine`] and [`ransac_similarity`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ransac2dOptions {
    /// Inlier threshold, pixels (distance between the mapped `src` and `dst`).
    pub inlier_threshold: f64,
    /// Iterations (at least one).
    pub iterations: usize,
}

/// `m` applied to `p`.
pub fn apply(m: &Affine2, p: [f64; 2]) -> [f64; 2] {
    [m[0] * p[0] + m[1] * p[1] + m[2], m[3] * p[0] + m[4] * p[1] + m[5]]
}

/// The inverse map, `None` when `m` is (nearly) singular.
pub fn invert(m: &Affine2) -> Option<Affine2> {
    let det = m[0] * m[4] - m[1] * m[3];
    if det.abs() < 1e-9 || !det.is_finite() {
        return None;
    }
    let (a, b, d, e) = (m[4] / det, -m[1] / det, -m[3] / det, m[0] / det);
    Some([a, b, -(a * m[2] + b * m[5]), d, e, -(d * m[2] + e * m[5])])
}

/// `a` after `b`: `x -> a(b(x))`.
pub fn compose(a: &Affine2, b: &Affine2) -> Affine2 {
    [
        a[0] * b[0] + a[1] * b[3],
        a[0] * b[1] + a[1] * b[4],
        a[0] * b[2] + a[1] * b[5] + a[2],
        a[3] * b[0] + a[4] * b[3],
        a[3] * b[1] + a[4] * b[4],
        a[3] * b[2] + a[4] * b[5] + a[5],
    ]
}

/// Solves the 3x3 system `m x = r` by Cramer's rule.
fn solve3(m: [[f64; 3]; 3], r: [f64; 3]) -> Option<[f64; 3]> {
    let det = |m: [[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(m);
    let scale = m.iter().flatten().fold(0.0f64, |a, v| a.max(v.abs())).max(1e-12);
    if !d.is_finite() || d.abs() < 1e-10 * scale.powi(3) {
        return None;
    }
    let mut out = [0.0; 3];
    for (k, o) in out.iter_mut().enumerate() {
        let mut mk = m;
        for i in 0..3 {
            mk[i][k] = r[i];
        }
        *o = det(mk) / d;
    }
    Some(out)
}

/// Least-squares affine through `(src, dst)` pairs (>= 3, not collinear). Centred for conditioning.
pub fn fit_affine(src: &[[f64; 2]], dst: &[[f64; 2]]) -> Option<Affine2> {
    let n = src.len() as f64;
    let (mut cx, mut cy) = (0.0, 0.0);
    for p in src {
        cx += p[0];
        cy += p[1];
    }
    cx /= n;
    cy /= n;
    let mut ata = [[0.0; 3]; 3];
    let (mut bx, mut by) = ([0.0; 3], [0.0; 3]);
    for (p, q) in src.iter().zip(dst) {
        let row = [p[0] - cx, p[1] - cy, 1.0];
        for i in 0..3 {
            for j in 0..3 {
                ata[i][j] += row[i] * row[j];
            }
            bx[i] += row[i] * q[0];
            by[i] += row[i] * q[1];
        }
    }
    let x = solve3(ata, bx)?;
    let y = solve3(ata, by)?;
    // Undo the centring: x' = a (x - cx) + b (y - cy) + c.
    Some([x[0], x[1], x[2] - x[0] * cx - x[1] * cy, y[0], y[1], y[2] - y[0] * cx - y[1] * cy])
}

/// Singular values of the 2x2 linear part.
pub fn singular_values(m: &Affine2) -> (f64, f64) {
    let (a, b, c, d) = (m[0], m[1], m[3], m[4]);
    let s1 = a * a + b * b + c * c + d * d;
    let s2 = ((a * a + b * b - c * c - d * d).powi(2) + 4.0 * (a * c + b * d).powi(2)).sqrt();
    (((s1 + s2) / 2.0).max(0.0).sqrt(), ((s1 - s2) / 2.0).max(0.0).sqrt())
}

/// SplitMix64, enough for sampling.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

fn inliers(m: &Affine2, src: &[[f64; 2]], dst: &[[f64; 2]], thr2: f64) -> Vec<usize> {
    (0..src.len())
        .filter(|&i| {
            let p = apply(m, src[i]);
            let (dx, dy) = (p[0] - dst[i][0], p[1] - dst[i][1]);
            dx * dx + dy * dy <= thr2
        })
        .collect()
}

/// RANSAC affine: best model and its inlier indices (after two least-squares refits).
pub fn ransac_affine(src: &[[f64; 2]], dst: &[[f64; 2]], opts: &Ransac2dOptions, seed: u64) -> Option<(Affine2, Vec<usize>)> {
    let n = src.len();
    if n < 3 {
        return None;
    }
    let thr2 = opts.inlier_threshold * opts.inlier_threshold;
    let mut rng = Rng(seed);
    let mut best: Option<(Affine2, Vec<usize>)> = None;
    for _ in 0..opts.iterations.max(1) {
        let i = rng.below(n);
        let mut j = rng.below(n);
        let mut k = rng.below(n);
        if n > 3 {
            while j == i {
                j = rng.below(n);
            }
            while k == i || k == j {
                k = rng.below(n);
            }
        } else {
            (j, k) = (1, 2);
        }
        let (s, d) = ([src[i], src[j], src[k]], [dst[i], dst[j], dst[k]]);
        // Reject nearly collinear samples (triangle area below 2 px^2).
        let area = ((s[1][0] - s[0][0]) * (s[2][1] - s[0][1]) - (s[2][0] - s[0][0]) * (s[1][1] - s[0][1])).abs() / 2.0;
        if area < 2.0 {
            if n == 3 {
                break;
            }
            continue;
        }
        let Some(m) = fit_affine(&s, &d) else { continue };
        let inl = inliers(&m, src, dst, thr2);
        if best.as_ref().is_none_or(|(_, b)| inl.len() > b.len()) {
            let all = inl.len() == n;
            best = Some((m, inl));
            if all {
                break;
            }
        }
        if n == 3 {
            break;
        }
    }
    let (mut m, mut inl) = best?;
    for _ in 0..2 {
        if inl.len() < 3 {
            break;
        }
        let s: Vec<_> = inl.iter().map(|&i| src[i]).collect();
        let d: Vec<_> = inl.iter().map(|&i| dst[i]).collect();
        let Some(r) = fit_affine(&s, &d) else { break };
        let ri = inliers(&r, src, dst, thr2);
        if ri.len() < inl.len() {
            break;
        }
        (m, inl) = (r, ri);
    }
    Some((m, inl))
}

/// Least-squares similarity `x' = a x - b y + tx, y' = b x + a y + ty` as an affine.
pub fn fit_similarity(src: &[[f64; 2]], dst: &[[f64; 2]]) -> Option<Affine2> {
    let n = src.len() as f64;
    let c = |v: &[[f64; 2]], k: usize| v.iter().map(|p| p[k]).sum::<f64>() / n;
    let (sx, sy, dx, dy) = (c(src, 0), c(src, 1), c(dst, 0), c(dst, 1));
    let (mut num_a, mut num_b, mut den) = (0.0, 0.0, 0.0);
    for (p, q) in src.iter().zip(dst) {
        let (px, py, qx, qy) = (p[0] - sx, p[1] - sy, q[0] - dx, q[1] - dy);
        num_a += px * qx + py * qy;
        num_b += px * qy - py * qx;
        den += px * px + py * py;
    }
    if den < 1e-6 {
        return None;
    }
    let (a, b) = (num_a / den, num_b / den);
    Some([a, -b, dx - a * sx + b * sy, b, a, dy - b * sx - a * sy])
}

/// RANSAC similarity (2-point samples), refitted on the inliers.
pub fn ransac_similarity(src: &[[f64; 2]], dst: &[[f64; 2]], opts: &Ransac2dOptions, seed: u64) -> Option<(Affine2, Vec<usize>)> {
    let n = src.len();
    if n < 2 {
        return None;
    }
    let thr2 = opts.inlier_threshold * opts.inlier_threshold;
    let mut rng = Rng(seed ^ 0x5151);
    let mut best: Option<(Affine2, Vec<usize>)> = None;
    let iters = if n <= 8 { n * (n - 1) / 2 } else { opts.iterations.max(1) };
    let mut pairs_seen = 0;
    'outer: for i in 0..n {
        for j in i + 1..n {
            if pairs_seen >= iters {
                break 'outer;
            }
            pairs_seen += 1;
            let (i, j) = if n <= 8 {
                (i, j)
            } else {
                let a = rng.below(n);
                let mut b = rng.below(n);
                while b == a {
                    b = rng.below(n);
                }
                (a, b)
            };
            let Some(m) = fit_similarity(&[src[i], src[j]], &[dst[i], dst[j]]) else { continue };
            let inl = inliers(&m, src, dst, thr2);
            if best.as_ref().is_none_or(|(_, b)| inl.len() > b.len()) {
                best = Some((m, inl));
            }
        }
    }
    let (m, inl) = best?;
    let s: Vec<_> = inl.iter().map(|&i| src[i]).collect();
    let d: Vec<_> = inl.iter().map(|&i| dst[i]).collect();
    Some((fit_similarity(&s, &d).unwrap_or(m), inl))
}

#[cfg(test)]
mod tests {
    use super::*;

    const OPTS: Ransac2dOptions = Ransac2dOptions { inlier_threshold: 3.0, iterations: 300 };

    #[test]
    fn affine_fit_and_inverse() {
        let m: Affine2 = [1.1, 0.1, 5.0, -0.05, 0.9, -3.0];
        let src: Vec<[f64; 2]> = (0..20).map(|i| [(i * 7 % 13) as f64 * 5.0, (i * 3 % 11) as f64 * 4.0]).collect();
        let mut dst: Vec<[f64; 2]> = src.iter().map(|p| apply(&m, *p)).collect();
        dst[3] = [500.0, 500.0];
        dst[9] = [-50.0, 10.0];
        let (f, inl) = ransac_affine(&src, &dst, &OPTS, 1).expect("fit");
        assert_eq!(inl.len(), 18);
        for k in 0..6 {
            assert!((f[k] - m[k]).abs() < 1e-6, "{f:?}");
        }
        let inv = invert(&m).expect("inv");
        let p = apply(&inv, apply(&m, [3.0, 4.0]));
        assert!((p[0] - 3.0).abs() < 1e-9 && (p[1] - 4.0).abs() < 1e-9);
        let (s1, s2) = singular_values(&[2.0, 0.0, 0.0, 0.0, 0.5, 0.0]);
        assert!((s1 - 2.0).abs() < 1e-12 && (s2 - 0.5).abs() < 1e-12);
    }

    #[test]
    fn composition_applies_the_right_map_first() {
        let a: Affine2 = [1.1, 0.1, 5.0, -0.05, 0.9, -3.0];
        let b: Affine2 = [0.8, -0.2, 1.0, 0.3, 1.2, 7.0];
        let p = [3.0, -4.0];
        let (x, y) = (apply(&compose(&a, &b), p), apply(&a, apply(&b, p)));
        assert!((x[0] - y[0]).abs() < 1e-12 && (x[1] - y[1]).abs() < 1e-12, "{x:?} {y:?}");
        assert_eq!(compose(&a, &IDENTITY), a);
    }

    #[test]
    fn similarity_fit() {
        let (sc, th) = (1.2f64, 0.1f64);
        let m: Affine2 = [sc * th.cos(), -sc * th.sin(), 4.0, sc * th.sin(), sc * th.cos(), -2.0];
        let src = vec![[10.0, 10.0], [30.0, 12.0], [15.0, 40.0], [50.0, 50.0]];
        let mut dst: Vec<[f64; 2]> = src.iter().map(|p| apply(&m, *p)).collect();
        dst[3] = [0.0, 0.0];
        let (f, inl) = ransac_similarity(&src, &dst, &OPTS, 3).expect("fit");
        assert_eq!(inl, vec![0, 1, 2]);
        for k in 0..6 {
            assert!((f[k] - m[k]).abs() < 1e-6, "{f:?}");
        }
    }

    #[test]
    fn collinear_samples_give_no_affine() {
        let src = vec![[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]];
        assert!(ransac_affine(&src, &src, &OPTS, 7).is_none());
        assert!(solve3([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 0.0, 1.0]], [1.0, 2.0, 3.0]).is_none());
    }
}
