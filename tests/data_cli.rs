//! Issue 17 as a user meets it on the command line: `ksi data export` exits non-zero on bad input
//! and names the file, and no command panics on a closed pipe.

use std::io::Read;
use std::process::{Command, Stdio};

fn ksi() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ksi"))
}

fn world(dir: &std::path::Path) {
    let sim = ksi()
        .args(["sim", "--quick", "--months", "march,september", "--frames", "20", "--size", "160x90", "--seed", "11", "--out"])
        .arg(dir)
        .output()
        .expect("run");
    assert!(sim.status.success(), "{}", String::from_utf8_lossy(&sim.stderr));
}

#[test]
fn export_exits_non_zero_and_names_the_damaged_image() {
    let dir = tempfile::tempdir().expect("tmp");
    world(dir.path());
    std::fs::write(dir.path().join("march/images/000003.png"), b"").expect("truncate");
    let out = ksi()
        .args(["data", "export", "--format", "coco"])
        .arg(dir.path().join("march"))
        .arg("--out")
        .arg(dir.path().join("coco"))
        .output()
        .expect("run");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "must exit non-zero: {err}");
    assert!(err.contains("images/000003.png") && err.contains("--skip-invalid"), "{err}");
    let ok = ksi()
        .args(["data", "export", "--format", "yolo", "--skip-invalid"])
        .arg(dir.path().join("march"))
        .arg(dir.path().join("september"))
        .arg("--out")
        .arg(dir.path().join("yolo"))
        .output()
        .expect("run");
    let text = String::from_utf8_lossy(&ok.stdout);
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    assert!(text.contains("images/000003.png") && text.contains("nearest frame of another split"), "{text}");
    // The same --out again is refused without --overwrite.
    let again = ksi()
        .args(["data", "export", "--format", "yolo", "--skip-invalid"])
        .arg(dir.path().join("march"))
        .arg("--out")
        .arg(dir.path().join("yolo"))
        .output()
        .expect("run");
    assert!(!again.status.success() && String::from_utf8_lossy(&again.stderr).contains("--overwrite"));
}

#[test]
fn a_closed_pipe_is_a_quiet_exit_not_a_panic() {
    let dir = tempfile::tempdir().expect("tmp");
    world(dir.path());
    // `ksi data stats ... | head -c 1`: the reader takes one byte and goes away.
    let mut child = ksi()
        .args(["data", "stats"])
        .arg(dir.path().join("march"))
        .arg(dir.path().join("september"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    drop(child.stdout.take());
    let mut err = String::new();
    child.stderr.take().expect("stderr").read_to_string(&mut err).expect("read");
    let status = child.wait().expect("wait");
    assert!(!err.contains("panicked"), "{err}");
    assert!(status.success(), "exit {status:?}: {err}");
}
