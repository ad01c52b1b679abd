//! `ksi bench`: timing of the pipeline stages, reported as median and mean per item.

use std::time::Instant;

use anyhow::Result;
use ksi_sim::{MonthScene, SimConfig, World};

/// Median and mean of a list of durations in milliseconds.
pub fn stats(ms: &mut [f64]) -> (f64, f64) {
    let n = ms.len().max(1);
    let med = ksi_core::stats::median(ms).unwrap_or(0.0);
    (med, ms.iter().sum::<f64>() / n as f64)
}

/// CPU time of the whole process (all threads), seconds.
pub fn process_cpu_s() -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes one timespec into the valid pointer we pass.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut ts) };
    if rc != 0 {
        return f64::NAN;
    }
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

/// Times rendering (RGB + instance raster + depth) and annotation building per frame, wall and
/// CPU time (all threads), median over the frames; `world_version` 1 or 2, `supersample` 1 or 2.
pub fn sim(frames: usize, months: &[ksi_sim::Month], world_version: u32, supersample: u32) -> Result<()> {
    let config = SimConfig { world_version, supersample, ..SimConfig::default() };
    config.validate().map_err(|e| anyhow::anyhow!(e))?;
    let t = Instant::now();
    let world = World::build(&config);
    println!("world v{world_version} build: {:.1} ms ({} objects)", t.elapsed().as_secs_f64() * 1e3, world.objects.len());
    println!("threads: {}, {}x{}, supersample {}", rayon::current_num_threads(), config.width, config.height, config.supersample);
    println!(
        "| month | frames | month setup ms | render ms (median) | render CPU ms (median) | render ms (mean) | + masks ms (median) | + PNG encode ms (median) |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for &m in months {
        let t = Instant::now();
        let scene = MonthScene::new(&world, m);
        let setup = t.elapsed().as_secs_f64() * 1e3;
        let path = ksi_sim::path::month_path(&config, m);
        let step = (path.len() / frames.max(1)).max(1);
        let (mut r, mut cpu, mut a, mut e) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for (i, f) in path.iter().step_by(step).take(frames).enumerate() {
            let (t0, c0) = (Instant::now(), process_cpu_s());
            let out = scene.render_at(&f.world_from_camera, i as u64, i as f32 * 0.5);
            let (t1, c1) = (Instant::now(), process_cpu_s());
            cpu.push((c1 - c0) * 1e3);
            let ann = scene.annotations(&out, "images/x.png");
            let t2 = Instant::now();
            let mut buf = Vec::new();
            let img = image::RgbImage::from_raw(out.width, out.height, out.rgb.clone()).ok_or_else(|| anyhow::anyhow!("bad buffer"))?;
            img.write_to(&mut std::io::Cursor::new(&mut buf), image::ImageFormat::Png)?;
            let t3 = Instant::now();
            std::hint::black_box((ann, buf));
            r.push((t1 - t0).as_secs_f64() * 1e3);
            a.push((t2 - t0).as_secs_f64() * 1e3);
            e.push((t3 - t0).as_secs_f64() * 1e3);
        }
        let (rm, rmean) = stats(&mut r);
        let (cm, _) = stats(&mut cpu);
        let (am, _) = stats(&mut a);
        let (em, _) = stats(&mut e);
        println!("| {} | {} | {setup:.0} | {rm:.1} | {cm:.1} | {rmean:.1} | {am:.1} | {em:.1} |", m.name(), r.len());
    }
    Ok(())
}

/// SIFT keypoints per frame of a session and the share on trunk/building masks (the sim's
/// texture bar: >= 500 keypoints per frame, >= 15% on trunks/buildings in March).
pub fn keypoints(session: &std::path::Path, every: usize) -> Result<()> {
    use ksi_core::{Class, Session};
    let s = Session::open(session)?;
    let (mut counts, mut shares, mut times) = (Vec::new(), Vec::new(), Vec::new());
    let (mut total, mut on) = (0usize, 0usize);
    let mut worst = Vec::new();
    for i in (0..s.len()).step_by(every.max(1)) {
        let gray = image::DynamicImage::ImageRgb8(s.read_image(i)?).to_luma8();
        let t = Instant::now();
        let f = ksi_features::sift(&gray, &ksi_features::SiftOptions::default())?;
        times.push(t.elapsed().as_secs_f64() * 1e3);
        let Some(ann) = s.read_annotations(i)? else { continue };
        let raster = ann.index_raster()?;
        let w = ann.width as i64;
        let n_on = f
            .keypoints
            .iter()
            .filter(|k| {
                let (c, r) = (k.x.round() as i64, k.y.round() as i64);
                if c < 0 || r < 0 || c >= w || r >= ann.height as i64 {
                    return false;
                }
                let idx = raster[(r * w + c) as usize];
                idx > 0 && matches!(ann.instances[idx as usize - 1].class, Class::Trunk | Class::Building)
            })
            .count();
        total += f.len();
        on += n_on;
        worst.push((f.len(), i, n_on));
        counts.push(f.len() as f64);
        shares.push(n_on as f64 / f.len().max(1) as f64);
    }
    let n = counts.len();
    worst.sort();
    let worst: Vec<String> = worst.iter().take(5).map(|(c, i, o)| format!("frame {i}: {c} kp, {o} on masks")).collect();
    let min_count = counts.iter().copied().fold(f64::INFINITY, f64::min);
    let min_share = shares.iter().copied().fold(f64::INFINITY, f64::min);
    let (med_count, _) = stats(&mut counts);
    let (med_share, _) = stats(&mut shares);
    let (med_t, _) = stats(&mut times);
    println!(
        "{}: {n} frames (every {every}): SIFT keypoints min {min_count:.0}, median {med_count:.0}; on trunk/building masks: overall {:.1}%, median frame {:.1}%, worst frame {:.1}%; SIFT {med_t:.0} ms/frame (median); fewest: {}",
        session.display(),
        100.0 * on as f64 / total.max(1) as f64,
        100.0 * med_share,
        100.0 * min_share,
        worst.join("; ")
    );
    Ok(())
}
