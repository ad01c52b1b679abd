//! Small ONNX models written from Rust for the tests (random or hand-set weights).

#![allow(dead_code)]

#[allow(unused_imports)] // `Dim` is used by some of the test binaries that share this module
use ksi_onnx::graph::{Dim, Elem, GraphBuilder, attr_int, attr_ints};

/// Deterministic pseudo-random numbers in [-1, 1).
pub fn rand_vec(n: usize, seed: u64) -> Vec<f32> {
    let mut s = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            ((s >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        })
        .collect()
}

/// `y = 2 x + 1` on `x: [1, n]` (dynamic n), with metadata.
pub fn affine_model() -> Vec<u8> {
    let mut g = GraphBuilder::new("affine");
    g.input("x", Elem::F32, &[1.into(), "n".into()]);
    let two = g.constant_f32(&[1], vec![2.0]);
    let one = g.constant_f32(&[1], vec![1.0]);
    let m = g.op("Mul", &["x", &two], vec![]);
    g.node("Add", &[&m, &one], &["y"], vec![]);
    g.output("y", Elem::F32, &[1.into(), "n".into()]);
    g.metadata("producer", "ksi-onnx tests").metadata("answer", "42");
    g.to_bytes()
}

/// SuperPoint heads: `image [1, 1, H, W]` -> `semi [1, 65, H/8, W/8]`, `desc [1, dim, H/8, W/8]`.
/// Cell channel `k < 64` sees only pixel `(k / 8, k % 8)` of its cell with weight 10; the dustbin
/// has bias 6, so an isolated pixel of intensity 1.0 / 0.6 / 0.3 gets probability 0.98 / 0.46 / 0.04
/// and a dark cell 0.002 per pixel (below SuperPoint's 0.005 threshold).
pub fn superpoint_heads_model(dim: usize, seed: u64) -> Vec<u8> {
    let mut g = GraphBuilder::new("superpoint-heads");
    g.input("image", Elem::F32, &[1.into(), 1.into(), "h".into(), "w".into()]);
    let mut w = vec![0f32; 65 * 64];
    for k in 0..64 {
        w[k * 64 + k] = 10.0;
    }
    let mut b = vec![0f32; 65];
    b[64] = 6.0;
    g.init_f32("w_semi", &[65, 1, 8, 8], w);
    g.init_f32("b_semi", &[65], b);
    g.init_f32("w_desc", &[dim as i64, 1, 8, 8], rand_vec(dim * 64, seed));
    g.init_f32("b_desc", &[dim as i64], rand_vec(dim, seed + 1));
    let conv =
        || vec![attr_ints("kernel_shape", &[8, 8]), attr_ints("strides", &[8, 8]), attr_ints("pads", &[0, 0, 0, 0]), attr_int("group", 1)];
    g.node("Conv", &["image", "w_semi", "b_semi"], &["semi"], conv());
    g.node("Conv", &["image", "w_desc", "b_desc"], &["desc"], conv());
    g.output("semi", Elem::F32, &[1.into(), 65.into(), "hc".into(), "wc".into()]);
    g.output("desc", Elem::F32, &[1.into(), (dim as i64).into(), "hc".into(), "wc".into()]);
    g.to_bytes()
}

/// A sparse (LightGlue-ONNX style) extractor on a fixed `[1, 1, h, w]` input: the `k` brightest
/// pixels are the keypoints (`int64 [1, k, 2]`, x then y), their values the scores `[1, k]`, and the
/// descriptors `[1, k, dim]` are `[x, y, 1] . W` with `W` given (`3 x dim`, row-major).
pub fn sparse_model(h: usize, w: usize, k: usize, weights: &[f32], dim: usize) -> Vec<u8> {
    let mut g = GraphBuilder::new("sparse-extractor");
    g.input("image", Elem::F32, &[1.into(), 1.into(), (h as i64).into(), (w as i64).into()]);
    let shape = g.constant_i64(&[2], vec![1, (h * w) as i64]);
    let flat = g.op("Reshape", &["image", &shape], vec![]);
    let kk = g.constant_i64(&[1], vec![k as i64]);
    g.node("TopK", &[&flat, &kk], &["scores", "idx"], vec![attr_int("axis", 1), attr_int("largest", 1), attr_int("sorted", 1)]);
    let wi = g.constant_i64(&[1], vec![w as i64]);
    let y = g.op("Div", &["idx", &wi], vec![]);
    let yw = g.op("Mul", &[&y, &wi], vec![]);
    let x = g.op("Sub", &["idx", &yw], vec![]);
    let ax = g.constant_i64(&[1], vec![2]);
    let xu = g.op("Unsqueeze", &[&x, &ax], vec![]);
    let yu = g.op("Unsqueeze", &[&y, &ax], vec![]);
    g.node("Concat", &[&xu, &yu], &["keypoints"], vec![attr_int("axis", 2)]);
    let kf = g.op("Cast", &["keypoints"], vec![attr_int("to", 1)]);
    let ones = g.constant_f32(&[1, k as i64, 1], vec![1.0; k]);
    let xy1 = g.op("Concat", &[&kf, &ones], vec![attr_int("axis", 2)]);
    let wname = g.constant_f32(&[3, dim as i64], weights.to_vec());
    g.node("MatMul", &[&xy1, &wname], &["descriptors"], vec![]);
    g.output("keypoints", Elem::I64, &[1.into(), (k as i64).into(), 2.into()]);
    g.output("scores", Elem::F32, &[1.into(), (k as i64).into()]);
    g.output("descriptors", Elem::F32, &[1.into(), (k as i64).into(), (dim as i64).into()]);
    g.to_bytes()
}

/// Which outputs a LightGlue-style test model has.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GlueLayout {
    /// `matches [S, 2]` + `mscores [S]`.
    Pairs,
    /// `matches0 [1, M]` + `mscores0 [1, M]`.
    PerQuery,
}

/// A LightGlue-shaped matcher: similarity `desc0 . desc1^T - lambda ||k0 - k1||^2` scaled by
/// `temp`, dual softmax `P`, mutual maxima of `P` above `threshold`.
pub fn glue_model(dim: usize, lambda: f32, temp: f32, threshold: f32, layout: GlueLayout) -> Vec<u8> {
    let mut g = GraphBuilder::new("glue");
    g.input("kpts0", Elem::F32, &[1.into(), "m".into(), 2.into()]);
    g.input("kpts1", Elem::F32, &[1.into(), "n".into(), 2.into()]);
    g.input("desc0", Elem::F32, &[1.into(), "m".into(), (dim as i64).into()]);
    g.input("desc1", Elem::F32, &[1.into(), "n".into(), (dim as i64).into()]);
    let perm = vec![attr_ints("perm", &[0, 2, 1])];
    let d1t = g.op("Transpose", &["desc1"], perm.clone());
    let dd = g.op("MatMul", &["desc0", &d1t], vec![]);
    let k1t = g.op("Transpose", &["kpts1"], perm.clone());
    let cross = g.op("MatMul", &["kpts0", &k1t], vec![]);
    let ax2 = g.constant_i64(&[1], vec![2]);
    let sq0 = g.op("Mul", &["kpts0", "kpts0"], vec![]);
    let n0 = g.op("ReduceSum", &[&sq0, &ax2], vec![attr_int("keepdims", 1)]);
    let sq1 = g.op("Mul", &["kpts1", "kpts1"], vec![]);
    let n1 = g.op("ReduceSum", &[&sq1, &ax2], vec![attr_int("keepdims", 1)]);
    let n1t = g.op("Transpose", &[&n1], perm);
    let two = g.constant_f32(&[1], vec![2.0]);
    let c2 = g.op("Mul", &[&cross, &two], vec![]);
    let s01 = g.op("Add", &[&n0, &n1t], vec![]);
    let dist2 = g.op("Sub", &[&s01, &c2], vec![]);
    let lam = g.constant_f32(&[1], vec![lambda]);
    let pen = g.op("Mul", &[&dist2, &lam], vec![]);
    let sim0 = g.op("Sub", &[&dd, &pen], vec![]);
    let t = g.constant_f32(&[1], vec![temp]);
    let sim = g.op("Mul", &[&sim0, &t], vec![]);
    let sr = g.op("Softmax", &[&sim], vec![attr_int("axis", 2)]);
    let sc = g.op("Softmax", &[&sim], vec![attr_int("axis", 1)]);
    let p = g.op("Mul", &[&sr, &sc], vec![]);
    let rmax = g.op("ReduceMax", &[&p], vec![attr_ints("axes", &[2]), attr_int("keepdims", 1)]);
    let cmax = g.op("ReduceMax", &[&p], vec![attr_ints("axes", &[1]), attr_int("keepdims", 1)]);
    let is_r = g.op("Equal", &[&p, &rmax], vec![]);
    let is_c = g.op("Equal", &[&p, &cmax], vec![]);
    let thr = g.constant_f32(&[1], vec![threshold]);
    let big = g.op("Greater", &[&p, &thr], vec![]);
    let mutual = g.op("And", &[&is_r, &is_c], vec![]);
    let mask = g.op("And", &[&mutual, &big], vec![]);
    match layout {
        GlueLayout::Pairs => {
            let ax0 = g.constant_i64(&[1], vec![0]);
            let m2 = g.op("Squeeze", &[&mask, &ax0], vec![]);
            let nz = g.op("NonZero", &[&m2], vec![]);
            g.node("Transpose", &[&nz], &["matches"], vec![attr_ints("perm", &[1, 0])]);
            let p2 = g.op("Squeeze", &[&p, &ax0], vec![]);
            g.node("GatherND", &[&p2, "matches"], &["mscores"], vec![]);
            g.output("matches", Elem::I64, &["s".into(), 2.into()]);
            g.output("mscores", Elem::F32, &["s".into()]);
        }
        GlueLayout::PerQuery => {
            let arg = g.op("ArgMax", &[&p], vec![attr_int("axis", 2), attr_int("keepdims", 0)]);
            let any = g.op("Cast", &[&mask], vec![attr_int("to", 1)]);
            let anyr = g.op("ReduceMax", &[&any], vec![attr_ints("axes", &[2]), attr_int("keepdims", 0)]);
            let half = g.constant_f32(&[1], vec![0.5]);
            let has = g.op("Greater", &[&anyr, &half], vec![]);
            let minus = g.constant_i64(&[1], vec![-1]);
            g.node("Where", &[&has, &arg, &minus], &["matches0"], vec![]);
            let pr = g.op("ReduceMax", &[&p], vec![attr_ints("axes", &[2]), attr_int("keepdims", 0)]);
            g.node("Mul", &[&pr, &anyr], &["mscores0"], vec![]);
            g.output("matches0", Elem::I64, &[1.into(), "m".into()]);
            g.output("mscores0", Elem::F32, &[1.into(), "m".into()]);
        }
    }
    g.to_bytes()
}

/// The same matcher computed directly: `(i, j, score)` ascending by `i`.
pub fn glue_reference(
    k0: &[f32],
    k1: &[f32],
    d0: &[f32],
    d1: &[f32],
    dim: usize,
    lambda: f32,
    temp: f32,
    threshold: f32,
) -> Vec<(u32, u32, f32)> {
    let (m, n) = (k0.len() / 2, k1.len() / 2);
    let mut sim = vec![0f64; m * n];
    for i in 0..m {
        for j in 0..n {
            let dot: f64 = (0..dim).map(|c| d0[i * dim + c] as f64 * d1[j * dim + c] as f64).sum();
            let dx = (k0[2 * i] - k1[2 * j]) as f64;
            let dy = (k0[2 * i + 1] - k1[2 * j + 1]) as f64;
            sim[i * n + j] = (dot - lambda as f64 * (dx * dx + dy * dy)) * temp as f64;
        }
    }
    let mut p = vec![0f64; m * n];
    for i in 0..m {
        for j in 0..n {
            let rmax = (0..n).map(|jj| sim[i * n + jj]).fold(f64::MIN, f64::max);
            let rz: f64 = (0..n).map(|jj| (sim[i * n + jj] - rmax).exp()).sum();
            let cmax = (0..m).map(|ii| sim[ii * n + j]).fold(f64::MIN, f64::max);
            let cz: f64 = (0..m).map(|ii| (sim[ii * n + j] - cmax).exp()).sum();
            p[i * n + j] = (sim[i * n + j] - rmax).exp() / rz * (sim[i * n + j] - cmax).exp() / cz;
        }
    }
    let mut out = Vec::new();
    for i in 0..m {
        for j in 0..n {
            let v = p[i * n + j];
            let row_best = (0..n).all(|jj| p[i * n + jj] <= v);
            let col_best = (0..m).all(|ii| p[ii * n + j] <= v);
            if row_best && col_best && v > threshold as f64 {
                out.push((i as u32, j as u32, v as f32));
            }
        }
    }
    out
}
