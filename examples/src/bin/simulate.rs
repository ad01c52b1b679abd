//! A tiny synthetic session with ksi-sim, read back with ksi-core.
//!
//! In: nothing (the default seed). Out: `OUT/march/` (RGB, instance masks with track ids, depth,
//! GT poses) and `OUT/world.json`; prints what the session holds.

use ksi_core::Session;
use ksi_sim::{Month, SimConfig};

fn main() -> anyhow::Result<()> {
    let out = ksi_examples::out_dir("simulate");
    // Four 320x180 frames 0.5 m apart along the first alley in March.
    let config = SimConfig {
        months: vec![Month::March],
        width: 320,
        height: 180,
        loop_length: 24.0,
        frame_spacing: 0.5,
        max_frames: 4,
        ..SimConfig::default()
    };
    let summary = ksi_sim::write_world(&config, &out, false)?;
    for (month, dir, frames) in &summary.sessions {
        println!("{}: {frames} frames in {}", month.name(), dir.display());
    }

    // Every tool reads the same session folder; `validate(true)` also decodes every file.
    let session = Session::open(out.join("march"))?;
    let report = session.validate(true)?;
    println!("validated: {} frames, {} annotation files, {} instances", report.frames, report.annotations, report.instances);
    let poses = session.read_poses()?.unwrap_or_default();
    if let (Some(first), Some(ann)) = (poses.first(), session.read_annotations(0)?) {
        let t = first.world_from_camera.translation.vector;
        println!("frame 0: camera at ({:.2}, {:.2}, {:.2}) m, {} instances", t.x, t.y, t.z, ann.instances.len());
        for class in ksi_core::Class::ALL {
            let n = ann.instances.iter().filter(|i| i.class == class).count();
            if n > 0 {
                println!("  {:<9} {n}", class.name());
            }
        }
    }
    Ok(())
}
