//! Runs every example program on its tiny world and checks what it printed, so an API change
//! that breaks an example, or makes it print nonsense, fails the test suite.

use std::path::Path;
use std::process::Command;

/// Runs the example binary `exe` with output folder `out`; returns its stdout.
fn run(exe: &str, out: &Path) -> String {
    let o = Command::new(exe).arg(out).output().unwrap_or_else(|e| panic!("{exe}: {e}"));
    let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(o.status.success(), "{exe} failed ({}):\n{stdout}\n{}", o.status, String::from_utf8_lossy(&o.stderr));
    stdout
}

/// The number right after `prefix` in `text`.
fn number_after(text: &str, prefix: &str) -> f64 {
    let rest = &text[text.find(prefix).unwrap_or_else(|| panic!("no {prefix:?} in:\n{text}")) + prefix.len()..];
    let n: String = rest.trim_start().chars().take_while(|c| c.is_ascii_digit() || *c == '.').collect();
    n.parse().unwrap_or_else(|_| panic!("no number after {prefix:?} in:\n{text}"))
}

#[test]
fn simulate_writes_a_valid_session() {
    let tmp = tempfile::tempdir().expect("tmp");
    let s = run(env!("CARGO_BIN_EXE_simulate"), tmp.path());
    assert!(s.contains("validated: 4 frames, 4 annotation files"), "{s}");
    assert!(number_after(&s, "trunk") >= 1.0, "{s}");
    assert!(tmp.path().join("march/session.json").is_file());
}

#[test]
fn enrich_moves_only_the_on_mask_descriptors() {
    let tmp = tempfile::tempdir().expect("tmp");
    let s = run(env!("CARGO_BIN_EXE_enrich"), tmp.path());
    assert!(number_after(&s, "keypoints,") >= 10.0, "{s}");
    assert!(number_after(&s, "descriptors by") > 0.01, "{s}");
    assert!(s.contains("background by at most 0.0e0"), "{s}");
}

#[test]
fn export_coco_validates() {
    let tmp = tempfile::tempdir().expect("tmp");
    let s = run(env!("CARGO_BIN_EXE_export_coco"), tmp.path());
    assert!(s.contains("exported 3 images"), "{s}");
    assert!(number_after(&s, "images,") >= 3.0, "{s}");
    assert!(tmp.path().join("coco/annotations.json").is_file());
}

#[test]
fn build_map_triangulates_points() {
    let tmp = tempfile::tempdir().expect("tmp");
    let s = run(env!("CARGO_BIN_EXE_build_map"), tmp.path());
    assert!(s.contains("images          8"), "{s}");
    assert!(number_after(&s, "\npoints") >= 100.0, "{s}"); // the line, not "keypoints"
    assert!(tmp.path().join("march.map.sqlite").is_file());
}

#[test]
fn localise_finds_the_second_drive_image() {
    let tmp = tempfile::tempdir().expect("tmp");
    let s = run(env!("CARGO_BIN_EXE_localise"), tmp.path());
    assert!(s.contains("Localised"), "{s}");
    assert!(number_after(&s, "localised") < 0.1, "{s}");
}
