//! Writes a world like `ksi sim` without building the whole CLI:
//! `cargo run --release -p ksi-sim --example gen_world -- OUT [sim.toml]` (KEY=VALUE overrides
//! in TOML syntax may follow, e.g. `seed=11 max_frames=40`).

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(out) = args.first() else {
        return Err("usage: gen_world OUT [KEY=VALUE ...]".into());
    };
    let text: String = args[1..].iter().map(|kv| format!("{kv}\n")).collect();
    let cfg = ksi_sim::SimConfig::from_toml(&text)?;
    cfg.validate()?;
    let t = std::time::Instant::now();
    let s = ksi_sim::write_world(&cfg, std::path::Path::new(out), true)?;
    for (m, dir, n) in &s.sessions {
        println!("{:>10}: {n} frames -> {}", m.name(), dir.display());
    }
    println!("done in {:.1} s", t.elapsed().as_secs_f64());
    Ok(())
}
