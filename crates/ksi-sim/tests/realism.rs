//! Realism of world v2 against real vineyard photos: runs `tools/realism.py --check september`
//! (SIFT keypoints per MP, gradient, saturation and value within 25 % of the real photos, power
//! spectrum slope within 0.3) on a freshly generated September session.
//!
//! Needs `KSI_REALISM_PYTHON` (a Python with opencv-python-headless and numpy) and the reference
//! photos (`KSI_REALISM_REFERENCE`, default `../shared/reference/vineyard` beside the repo; they
//! are not shipped). Without either the test says so and passes without checking.

use std::path::PathBuf;
use std::process::Command;

use ksi_sim::{Month, SimConfig};

#[test]
fn september_frames_look_like_the_real_photos() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let Ok(python) = std::env::var("KSI_REALISM_PYTHON") else {
        eprintln!("SKIPPED: KSI_REALISM_PYTHON is not set (a Python with opencv-python-headless and numpy)");
        return;
    };
    let reference = std::env::var("KSI_REALISM_REFERENCE").map(PathBuf::from).unwrap_or_else(|_| root.join("../shared/reference/vineyard"));
    if !reference.is_dir() {
        eprintln!("SKIPPED: no reference photos at {} (set KSI_REALISM_REFERENCE)", reference.display());
        return;
    }
    let dir = tempfile::tempdir().expect("tmp");
    // Seed 11, frames spread over alley 1 and the turn (not the default seed 7).
    let cfg = SimConfig {
        seed: 11,
        world_version: 2,
        months: vec![Month::September],
        frame_spacing: 2.5,
        max_frames: 10,
        depth: false,
        ..SimConfig::default()
    };
    ksi_sim::write_world(&cfg, dir.path(), false).expect("sim");
    let out = Command::new(&python)
        .arg(root.join("tools/realism.py"))
        .arg("--reference")
        .arg(&reference)
        .arg(dir.path().join("september"))
        .args(["--check", "september"])
        .output()
        .expect("run tools/realism.py");
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    eprintln!("{text}");
    assert!(out.status.success(), "tools/realism.py --check september failed:\n{text}");
}
