//! Small runnable programs of the KSI library API, one per stage (`src/bin/`):
//! - `simulate`: a tiny synthetic session (ksi-sim) and what it holds;
//! - `enrich`: SIFT keypoints of one frame (ksi-features) and their KSI descriptors
//!   (ksi-semantic);
//! - `export_coco`: a session as a COCO dataset, validated (ksi-dataset);
//! - `build_map`: a map database from a session with poses (ksi-mapper);
//! - `localise`: one image of a second drive localised against that map (ksi-mapper).
//!
//! Run one with `cargo run --release -p ksi-examples --bin NAME [OUT_DIR]`; each writes only
//! under `OUT_DIR` (default `examples-out/NAME`) and takes a few seconds. This library holds the
//! one helper they share: the tiny world they all start from.

use std::path::{Path, PathBuf};

use ksi_sim::{Month, SimConfig};

/// The output folder of example `name`: the first command-line argument, else
/// `examples-out/<name>`.
pub fn out_dir(name: &str) -> PathBuf {
    std::env::args_os().nth(1).map(PathBuf::from).unwrap_or_else(|| Path::new("examples-out").join(name))
}

/// A tiny synthetic world: 320x180 frames, `frames` of them per month, `spacing` metres apart
/// along the first alley, default seed. Returns the session folder of each month, in order.
pub fn tiny_world(out: &Path, months: &[Month], frames: usize, spacing: f64) -> anyhow::Result<Vec<PathBuf>> {
    let config = SimConfig {
        months: months.to_vec(),
        width: 320,
        height: 180,
        loop_length: 24.0,
        frame_spacing: spacing,
        max_frames: frames,
        ..SimConfig::default()
    };
    let summary = ksi_sim::write_world(&config, out, false)?;
    Ok(summary.sessions.into_iter().map(|(_, dir, _)| dir).collect())
}
