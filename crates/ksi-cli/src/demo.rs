//! `ksi demo`: the main job on the embedded synthetic default. At this stage it generates a small
//! two-month world (March and September), validates it, prints a summary, and runs the
//! matching-accuracy experiment with and without KSI (`demo-out/matching.md`); the mapping and
//! localisation stages extend it.

use std::path::Path;

use anyhow::Result;
use ksi_core::{Class, Session};
use ksi_sim::SimConfig;

/// Runs the demo into `out`.
pub fn run(out: &Path, seed: u64) -> Result<()> {
    let config = SimConfig { seed, ..SimConfig::quick() };
    println!(
        "generating a quick synthetic world (seed {seed}, {} m loop, {} months) in {}",
        config.loop_length,
        config.months.len(),
        out.display()
    );
    let t = std::time::Instant::now();
    let summary = ksi_sim::write_world(&config, out, true)?;
    println!("generated in {:.1} s", t.elapsed().as_secs_f64());
    println!();
    println!("| session | frames | instances | trunk | building | pole | pipe | vehicle | robot | mean trunk px |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for (month, dir, _) in &summary.sessions {
        let s = Session::open(dir)?;
        let report = s.validate_files()?;
        let mut per = [0usize; 6];
        let (mut trunk_px, mut trunk_n) = (0u64, 0u64);
        for i in 0..s.len() {
            if let Some(a) = s.read_annotations(i)? {
                for inst in &a.instances {
                    per[inst.class.index()] += 1;
                    if inst.class == Class::Trunk {
                        trunk_px += inst.area.unwrap_or(0);
                        trunk_n += 1;
                    }
                }
            }
        }
        println!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {:.0} |",
            month.name(),
            report.frames,
            report.instances,
            per[Class::Trunk.index()],
            per[Class::Building.index()],
            per[Class::Pole.index()],
            per[Class::Pipe.index()],
            per[Class::Vehicle.index()],
            per[Class::Robot.index()],
            trunk_px as f64 / trunk_n.max(1) as f64
        );
    }
    println!();
    println!("sessions validated against schemas/session.schema.json and schemas/annotations.schema.json");
    println!();
    println!("matching accuracy on consecutive frames, with and without KSI (random-projection mask encoder):");
    let sessions: Vec<std::path::PathBuf> = summary.sessions.iter().map(|(_, d, _)| d.clone()).collect();
    let t = std::time::Instant::now();
    let md = ksi_eval::eval_matching_cmd(&sessions, Some(out), 0)?;
    println!("{md}");
    println!("(evaluated in {:.1} s; tables written to {})", t.elapsed().as_secs_f64(), out.join("matching.md").display());
    Ok(())
}
