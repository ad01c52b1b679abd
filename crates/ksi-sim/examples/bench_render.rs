//! Render time per frame without building the whole CLI (the same measurement as `ksi bench sim`,
//! which needs the `ksi` binary): median wall and process CPU time (all threads) of
//! `MonthScene::render_at` over frames spread along each month's path.
//! `cargo run --release -p ksi-sim --example bench_render -- [FRAMES] [WORLD_VERSION] [SEED] [SUPERSAMPLE]`

use std::time::Instant;

use ksi_sim::{Month, MonthScene, SimConfig, World};

fn process_cpu_s() -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes one timespec into the valid pointer we pass.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut ts) };
    if rc != 0 {
        return f64::NAN;
    }
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

fn median(v: &mut [f64]) -> f64 {
    ksi_core::stats::median(v).unwrap_or(f64::NAN)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let frames: usize = args.first().map(|s| s.parse()).transpose()?.unwrap_or(20);
    let world_version: u32 = args.get(1).map(|s| s.parse()).transpose()?.unwrap_or(2);
    let seed: u64 = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(11);
    let supersample: u32 = args.get(3).map(|s| s.parse()).transpose()?.unwrap_or(2);
    let config = SimConfig { seed, world_version, supersample, ..SimConfig::default() };
    config.validate()?;
    let world = World::build(&config);
    println!(
        "world v{world_version}, seed {seed}, {}x{}, supersample {supersample}, threads {}",
        config.width,
        config.height,
        rayon::current_num_threads()
    );
    println!("| month | frames | setup ms | render wall ms (median) | render CPU ms (median) |");
    println!("|---|---|---|---|---|");
    for m in [Month::March, Month::June, Month::September] {
        let t = Instant::now();
        let scene = MonthScene::new(&world, m);
        let setup = t.elapsed().as_secs_f64() * 1e3;
        let path = ksi_sim::path::month_path(&config, m);
        let step = (path.len() / frames.max(1)).max(1);
        let (mut wall, mut cpu) = (Vec::new(), Vec::new());
        for (i, f) in path.iter().step_by(step).take(frames).enumerate() {
            let (t0, c0) = (Instant::now(), process_cpu_s());
            let out = scene.render_at(&f.world_from_camera, i as u64, i as f32 * 0.5);
            wall.push(t0.elapsed().as_secs_f64() * 1e3);
            cpu.push((process_cpu_s() - c0) * 1e3);
            std::hint::black_box(out);
        }
        println!("| {} | {} | {setup:.0} | {:.1} | {:.1} |", m.name(), wall.len(), median(&mut wall), median(&mut cpu));
    }
    Ok(())
}
