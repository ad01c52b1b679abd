//! Known-answer tests: permuted noisy copies match back, filters behave, bad input is an error.

use super::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_unit(rng: &mut ChaCha8Rng, n: usize, dim: usize) -> Vec<f32> {
    let mut v: Vec<f32> = (0..n * dim).map(|_| rng.random::<f32>() - 0.5).collect();
    for r in v.chunks_exact_mut(dim) {
        let s = r.iter().map(|x| x * x).sum::<f32>().sqrt();
        r.iter_mut().for_each(|x| *x /= s);
    }
    v
}

/// A random permutation (Fisher-Yates).
fn permutation(rng: &mut ChaCha8Rng, n: usize) -> Vec<usize> {
    let mut p: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        let j = rng.random_range(0..=i);
        p.swap(i, j);
    }
    p
}

/// Naive reference: nearest/second per query and per train, squared L2.
fn naive(q: &[f32], t: &[f32], dim: usize, opts: &MatchOptions) -> Matches {
    let d = |a: &[f32], b: &[f32]| a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f32>().sqrt();
    let (n, m) = (q.len() / dim, t.len() / dim);
    let mut out = Matches::default();
    for i in 0..n {
        let a = &q[i * dim..(i + 1) * dim];
        let mut ds: Vec<(f32, usize)> = (0..m).map(|j| (d(a, &t[j * dim..(j + 1) * dim]), j)).collect();
        ds.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
        let (d1, j) = ds[0];
        if ds.len() > 1 && opts.ratio < 1.0 && d1 >= opts.ratio * ds[1].0 {
            continue;
        }
        let b = &t[j * dim..(j + 1) * dim];
        let back = (0..n).min_by(|&x, &y| d(&q[x * dim..(x + 1) * dim], b).total_cmp(&d(&q[y * dim..(y + 1) * dim], b))).unwrap_or(0);
        if opts.mutual && back != i {
            continue;
        }
        out.pairs.push((i as u32, j as u32));
        out.distances.push(d1);
    }
    out
}

#[test]
fn permuted_noisy_float_copy_matches_back_exactly() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for &(n, dim) in &[(700usize, 128usize), (300, 64), (5, 3)] {
        let a = random_unit(&mut rng, n, dim);
        let perm = permutation(&mut rng, n);
        // b[k] = a[perm[k]] + small noise.
        let mut b = vec![0f32; n * dim];
        for (k, &p) in perm.iter().enumerate() {
            for c in 0..dim {
                b[k * dim + c] = a[p * dim + c] + (rng.random::<f32>() - 0.5) * 0.01;
            }
        }
        let m = match_float(&a, &b, dim, &MatchOptions::default()).expect("match");
        assert_eq!(m.len(), n, "n={n} dim={dim}");
        let mut inv = vec![0usize; n];
        for (k, &p) in perm.iter().enumerate() {
            inv[p] = k;
        }
        for (&(i, j), &d) in m.pairs.iter().zip(&m.distances) {
            assert_eq!(inv[i as usize], j as usize);
            assert!(d < 0.01 * (dim as f32).sqrt(), "distance {d}");
        }
    }
}

#[test]
fn float_matches_equal_naive_reference() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    // Unrelated random sets: many non-mutual and ambiguous cases; sizes straddle block edges.
    let (dim, n, m) = (32, 150, 300);
    let a = random_unit(&mut rng, n, dim);
    let b = random_unit(&mut rng, m, dim);
    for opts in [
        MatchOptions::default(),
        MatchOptions { ratio: 1.0, mutual: true, max_distance: None },
        MatchOptions { ratio: 0.9, mutual: false, max_distance: None },
    ] {
        let fast = match_float(&a, &b, dim, &opts).expect("match");
        let slow = naive(&a, &b, dim, &opts);
        assert_eq!(fast.pairs, slow.pairs, "{opts:?}");
        for (x, y) in fast.distances.iter().zip(&slow.distances) {
            assert!((x - y).abs() < 1e-4, "{x} vs {y}");
        }
    }
}

#[test]
fn permuted_binary_copy_with_bit_flips_matches_back() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let (n, bytes) = (500, 32);
    let a: Vec<u8> = (0..n * bytes).map(|_| rng.random()).collect();
    let perm = permutation(&mut rng, n);
    let mut b = vec![0u8; n * bytes];
    for (k, &p) in perm.iter().enumerate() {
        b[k * bytes..(k + 1) * bytes].copy_from_slice(&a[p * bytes..(p + 1) * bytes]);
        // Flip 10 random bits (of 256): random pairs are ~128 bits apart.
        for _ in 0..10 {
            let bit = rng.random_range(0..bytes * 8);
            b[k * bytes + bit / 8] ^= 1 << (bit % 8);
        }
    }
    let m = match_binary(&a, &b, bytes, &MatchOptions::default()).expect("match");
    assert_eq!(m.len(), n);
    for (&(i, j), &d) in m.pairs.iter().zip(&m.distances) {
        assert_eq!(perm[j as usize], i as usize);
        assert!(d <= 10.0 && d == d.round(), "distance {d}");
    }
    // Odd widths (not a multiple of 8 bytes) work too.
    let m = match_binary(&a[..50 * 5], &a[..50 * 5], 5, &MatchOptions { ratio: 1.0, ..MatchOptions::default() }).expect("match");
    assert!(m.pairs.iter().all(|&(i, j)| i == j) && m.distances.iter().all(|&d| d == 0.0));
}

#[test]
fn known_hamming_distances() {
    // Query 0 = 0x00.., query 1 = 0xff..; train 0 differs from q0 by 3 bits, train 1 from q1 by 1.
    let q = [vec![0u8; 8], vec![0xffu8; 8]].concat();
    let mut t = [vec![0u8; 8], vec![0xffu8; 8]].concat();
    t[0] = 0b0000_0111;
    t[15] = 0b0111_1111;
    let m = match_binary(&q, &t, 8, &MatchOptions::default()).expect("match");
    assert_eq!(m.pairs, vec![(0, 0), (1, 1)]);
    assert_eq!(m.distances, vec![3.0, 1.0]);
}

#[test]
fn ratio_and_mutual_filters() {
    // Train has two identical rows: the nearest is ambiguous, the ratio test must reject it.
    let q = vec![1.0f32, 0.0, 0.0, 1.0];
    let t = vec![1.0f32, 0.0, 1.0, 0.0, 0.0, 1.0];
    let m = match_float(&q, &t, 2, &MatchOptions::default()).expect("match");
    assert_eq!(m.pairs, vec![(1, 2)]);
    // Without the ratio test the tie goes to the lower index.
    let m = match_float(&q, &t, 2, &MatchOptions { ratio: 1.0, ..MatchOptions::default() }).expect("match");
    assert_eq!(m.pairs, vec![(0, 0), (1, 2)]);
    // Two queries near the same train row: only the closer one is mutual.
    let q = vec![0.0f32, 0.0, 0.1, 0.0];
    let t = vec![0.09f32, 0.0, 5.0, 5.0];
    let mutual = match_float(&q, &t, 2, &MatchOptions { ratio: 1.0, ..MatchOptions::default() }).expect("match");
    assert_eq!(mutual.pairs, vec![(1, 0)]);
    let one_way = match_float(&q, &t, 2, &MatchOptions { ratio: 1.0, mutual: false, max_distance: None }).expect("match");
    assert_eq!(one_way.pairs, vec![(0, 0), (1, 0)]);
    let capped = match_float(&q, &t, 2, &MatchOptions { ratio: 1.0, mutual: false, max_distance: Some(0.05) }).expect("match");
    assert_eq!(capped.pairs, vec![(1, 0)]);
    // A single train row has no second neighbour: the ratio test passes.
    let m = match_float(&[0.0, 0.0], &[3.0, 4.0], 2, &MatchOptions::default()).expect("match");
    assert_eq!(m.pairs, vec![(0, 0)]);
    assert!((m.distances[0] - 5.0).abs() < 1e-6);
}

#[test]
fn empty_sets_and_bad_input() {
    let o = MatchOptions::default();
    assert!(match_float(&[], &[1.0, 2.0], 2, &o).expect("empty").is_empty());
    assert!(match_float(&[1.0, 2.0], &[], 2, &o).expect("empty").is_empty());
    assert!(match_binary(&[], &[], 32, &o).expect("empty").is_empty());
    assert!(match_features(&Features::default(), &Features::default(), &o).expect("empty").is_empty());
    assert!(
        match_binary_features(&BinaryFeatures::default(), &BinaryFeatures { bytes: 32, ..Default::default() }, &o)
            .expect("empty")
            .is_empty()
    );
    let e = match_float(&[1.0, 2.0, 3.0], &[1.0, 2.0], 2, &o).expect_err("ragged");
    assert!(e.to_string().contains("query descriptors: 3 values"), "{e}");
    let a = Features { keypoints: vec![], descriptors: vec![0.0; 4], dim: 4 };
    let b = Features { keypoints: vec![], descriptors: vec![0.0; 6], dim: 3 };
    assert_eq!(match_features(&a, &b, &o), Err(MatchError::DimensionMismatch { query: 4, train: 3 }));
    let e = match_descriptors(a.descriptors_ref(), ksi_features::DescriptorsRef::Binary { bytes: 4, data: &[0; 4] }, &o).expect_err("kind");
    assert!(matches!(e, MatchError::KindMismatch { .. }));
    assert!(match_float(&[1.0], &[1.0], 1, &MatchOptions { ratio: 0.0, ..o }).is_err());
    assert!(match_float(&[1.0], &[1.0], 1, &MatchOptions { ratio: f32::NAN, ..o }).is_err());
    assert!(match_float(&[1.0], &[1.0], 0, &o).is_err());
}

#[test]
fn two_pass_matches_only_within_the_same_domain() {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let (n, dim) = (60, 16);
    let a = random_unit(&mut rng, n, dim);
    // B = A with small noise, so one pass would match every row i to i.
    let b: Vec<f32> = a.iter().map(|x| x + (rng.random::<f32>() - 0.5) * 0.01).collect();
    let opts = MatchOptions { ratio: 1.0, mutual: true, max_distance: None };
    let one = match_float(&a, &b, dim, &opts).expect("one pass");
    assert_eq!(one.len(), n);
    // Rows 0..20 semantic in A; in B the semantic rows are 10..30, so rows 0..10 and 20..30 can
    // only find their copy across domains, which two-pass forbids.
    let sa: Vec<bool> = (0..n).map(|i| i < 20).collect();
    let sb: Vec<bool> = (0..n).map(|i| (10..30).contains(&i)).collect();
    let two = match_float_two_pass(&a, &b, dim, &sa, &sb, &opts).expect("two pass");
    assert!(two.pairs.windows(2).all(|w| w[0].0 < w[1].0), "ascending query order");
    for &(i, j) in &two.pairs {
        assert_eq!(sa[i as usize], sb[j as usize], "match {i}-{j} crosses domains");
    }
    // Rows that keep their copy in the same domain still match it.
    for i in (10..20).chain(30..n) {
        assert!(two.pairs.contains(&(i as u32, i as u32)), "row {i} lost its match");
    }
    for (&(i, j), &d) in two.pairs.iter().zip(&two.distances) {
        let r = a[i as usize * dim..(i as usize + 1) * dim].iter().zip(&b[j as usize * dim..(j as usize + 1) * dim]);
        let want = r.map(|(x, y)| (x - y) * (x - y)).sum::<f32>().sqrt();
        assert!((d - want).abs() < 1e-4);
    }
    // All background: identical to one pass.
    let none = vec![false; n];
    assert_eq!(match_float_two_pass(&a, &b, dim, &none, &none, &opts).expect("bg"), one);
    // Binary: same rule.
    let qa: Vec<u8> = (0..n * 32).map(|_| rng.random()).collect();
    let bm = match_binary_two_pass(&qa, &qa, 32, &sa, &sb, &opts).expect("binary");
    assert!(bm.pairs.iter().all(|&(i, j)| sa[i as usize] == sb[j as usize]));
    assert!(bm.pairs.contains(&(15, 15)) && !bm.pairs.contains(&(5, 5)));
    // Flag lengths are checked.
    let e = match_float_two_pass(&a, &b, dim, &sa[..10], &sb, &opts).expect_err("short flags");
    assert!(e.to_string().contains("query_semantic"), "{e}");
}
