//! No texture repeat shorter than the world: the ground along an alley is scanned for its best
//! shifted self-match. World v1's soil clods (Perlin, 256 cells at 22 per metre) repeat every
//! 11.6 m, which the scan must find; world v2's ground must not match itself at any shift.

use ksi_sim::mesh::V3;
use ksi_sim::{Month, MonthScene, SimConfig, World};

const STEP: f32 = 0.01;

/// Luminance of the ground albedo on a strip along alley 1: `nx` columns across, one row per cm.
fn strip(cfg: &SimConfig, month: Month, nx: usize) -> (Vec<f32>, usize) {
    let world = World::build(cfg);
    let scene = MonthScene::new(&world, month);
    let ny = (cfg.row_length as f32 / STEP) as usize;
    let x0 = cfg.row_spacing as f32 * 0.5 - 0.3;
    let mut v = Vec::with_capacity(nx * ny);
    for j in 0..ny {
        for i in 0..nx {
            let c = scene.shader.ground_albedo(&V3::new(x0 + i as f32 * 0.05, j as f32 * STEP, 0.0));
            v.push(0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]);
        }
    }
    (v, ny)
}

/// Best Pearson correlation between the strip and itself shifted by `s` rows, over shifts from
/// `min_shift` metres to the row length minus 10 m (so at least 10 m overlap): (shift m, r).
fn best_self_match(v: &[f32], nx: usize, ny: usize, min_shift: f32) -> (f32, f32) {
    let mut best = (0.0f32, f32::NEG_INFINITY);
    let (lo, hi) = ((min_shift / STEP) as usize, ny.saturating_sub((10.0 / STEP) as usize));
    for s in lo..hi {
        let n = (ny - s) * nx;
        let (a, b) = (&v[..n], &v[s * nx..s * nx + n]);
        let (ma, mb) = (a.iter().sum::<f32>() / n as f32, b.iter().sum::<f32>() / n as f32);
        let (mut sab, mut saa, mut sbb) = (0f64, 0f64, 0f64);
        for (x, y) in a.iter().zip(b) {
            let (dx, dy) = ((x - ma) as f64, (y - mb) as f64);
            sab += dx * dy;
            saa += dx * dx;
            sbb += dy * dy;
        }
        let r = (sab / (saa * sbb).sqrt().max(1e-12)) as f32;
        if r > best.1 {
            best = (s as f32 * STEP, r);
        }
    }
    best
}

#[test]
fn the_v2_ground_does_not_repeat_along_a_row_and_the_scan_finds_the_v1_period() {
    // March: bare tilled soil, where the clods dominate (and v1's period was found).
    let base = SimConfig { seed: 11, world_version: 2, row_length: 40.0, ..SimConfig::default() };
    let v1 = SimConfig { world_version: 1, ..base.clone() };
    let (a, ny) = strip(&v1, Month::March, 4);
    let (s1, r1) = best_self_match(&a, 4, ny, 0.5);
    eprintln!("v1: best self-match at {s1:.2} m, r = {r1:.3}");
    // A multiple of a v1 Perlin period: 256 cells at 22 (clods) or 9 (fine soil) per metre.
    let periodic = [22.0f32, 9.0].iter().any(|k| {
        let p = 256.0 / k;
        let m = (s1 / p).round();
        m >= 1.0 && (s1 - m * p).abs() < 0.05
    });
    assert!(periodic, "v1 best shift {s1} m (r {r1}) is no Perlin period");
    assert!(r1 > 0.3, "v1 repeat found with r = {r1}");
    for month in [Month::March, Month::September] {
        let (b, ny) = strip(&base, month, 4);
        let (s2, r2) = best_self_match(&b, 4, ny, 0.5);
        eprintln!("v2 {month}: best self-match at {s2:.2} m, r = {r2:.3}");
        assert!(r2 < 0.2 && r2 < r1 * 0.5, "v2 {month}: the ground matches itself shifted by {s2} m (r = {r2})");
    }
}
