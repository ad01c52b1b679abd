//! `ksi bench`: timing of the pipeline stages, reported as median and mean per item.

use std::time::Instant;

use anyhow::Result;
use ksi_sim::{MonthScene, SimConfig, World};

/// Median and mean of a list of durations in milliseconds.
pub fn stats(ms: &mut [f64]) -> (f64, f64) {
    ms.sort_by(|a, b| a.total_cmp(b));
    let n = ms.len().max(1);
    let med = if ms.is_empty() { 0.0 } else { ms[ms.len() / 2] };
    (med, ms.iter().sum::<f64>() / n as f64)
}

/// Times rendering (RGB + instance raster + depth) and annotation building per frame.
pub fn sim(frames: usize, months: &[ksi_sim::Month]) -> Result<()> {
    let config = SimConfig::default();
    let t = Instant::now();
    let world = World::build(&config);
    println!(
        "world build: {:.1} ms ({} objects)",
        t.elapsed().as_secs_f64() * 1e3,
        world.objects.len()
    );
    println!("threads: {}", rayon::current_num_threads());
    println!(
        "| month | frames | render ms (median) | render ms (mean) | + masks ms (median) | + PNG encode ms (median) |"
    );
    println!("|---|---|---|---|---|---|");
    for &m in months {
        let scene = MonthScene::new(&world, m);
        let path = ksi_sim::path::month_path(&config, m);
        let step = (path.len() / frames.max(1)).max(1);
        let (mut r, mut a, mut e) = (Vec::new(), Vec::new(), Vec::new());
        for (i, f) in path.iter().step_by(step).take(frames).enumerate() {
            let t0 = Instant::now();
            let out = scene.render(&f.world_from_camera, i as u64);
            let t1 = Instant::now();
            let ann = scene.annotations(&out, "images/x.png");
            let t2 = Instant::now();
            let mut buf = Vec::new();
            let img = image::RgbImage::from_raw(out.width, out.height, out.rgb.clone())
                .ok_or_else(|| anyhow::anyhow!("bad buffer"))?;
            img.write_to(&mut std::io::Cursor::new(&mut buf), image::ImageFormat::Png)?;
            let t3 = Instant::now();
            std::hint::black_box((ann, buf));
            r.push((t1 - t0).as_secs_f64() * 1e3);
            a.push((t2 - t0).as_secs_f64() * 1e3);
            e.push((t3 - t0).as_secs_f64() * 1e3);
        }
        let (rm, rmean) = stats(&mut r);
        let (am, _) = stats(&mut a);
        let (em, _) = stats(&mut e);
        println!(
            "| {} | {} | {rm:.1} | {rmean:.1} | {am:.1} | {em:.1} |",
            m.name(),
            r.len()
        );
    }
    Ok(())
}
