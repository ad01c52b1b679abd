//! Times mutual-nearest-neighbour matching (float and binary) and KSI assignment + fusion:
//! `cargo run --release -p ksi-match --example match_bench`.

use ksi_match::{MatchOptions, match_binary, match_float};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Median wall time of `reps` runs, milliseconds.
fn median(reps: usize, f: impl FnMut()) -> f64 {
    ksi_semantic::bench::median(reps, f).as_secs_f64() * 1e3
}

fn main() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let (n, dim) = (2000, 128);
    // SIFT-like: non-negative, unit length.
    let mut a: Vec<f32> = (0..n * dim).map(|_| rng.random::<f32>()).collect();
    for r in a.chunks_exact_mut(dim) {
        let s = r.iter().map(|x| x * x).sum::<f32>().sqrt();
        r.iter_mut().for_each(|x| *x /= s);
    }
    let b: Vec<f32> = a.iter().map(|x| x + (rng.random::<f32>() - 0.5) * 0.02).collect();
    let opts = MatchOptions::default();
    let mut found = 0;
    let t = median(21, || found = match_float(&a, &b, dim, &opts).map(|m| m.len()).unwrap_or(0));
    println!("MNN + ratio, float {n} x {n} x {dim} (L2, {} threads): {t:8.3} ms ({found} matches)", rayon::current_num_threads());
    let qa: Vec<u8> = (0..n * 32).map(|_| rng.random()).collect();
    let qb: Vec<u8> = qa.iter().map(|&x| if rng.random::<f32>() < 0.05 { x ^ 1 } else { x }).collect();
    let t = median(21, || found = match_binary(&qa, &qb, 32, &opts).map(|m| m.len()).unwrap_or(0));
    println!("MNN + ratio, binary {n} x {n} x 256 bit (Hamming):   {t:8.3} ms ({found} matches)");
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("pool");
    let t1 = pool.install(|| median(11, || found = match_float(&a, &b, dim, &opts).map(|m| m.len()).unwrap_or(0)));
    println!("MNN + ratio, float, 1 thread:                        {t1:8.3} ms");
    let t1 = pool.install(|| median(11, || found = match_binary(&qa, &qb, 32, &opts).map(|m| m.len()).unwrap_or(0)));
    println!("MNN + ratio, binary, 1 thread:                       {t1:8.3} ms");
    print!("{}", ksi_semantic::bench::bench_assign_fuse(2000, 1280, 720, 20, 51));
}
