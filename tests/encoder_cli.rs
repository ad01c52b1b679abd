//! `ksi train-encoder` and `ksi eval matching --encoder` as a user runs them, and their errors.

use std::process::Command;

fn ksi() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ksi"))
}

#[test]
fn train_encoder_then_evaluate_with_it() {
    let dir = tempfile::tempdir().expect("tempdir");
    let w = dir.path().join("w");
    let sim = ksi().args(["sim", "--quick", "--months", "march", "--frames", "3", "--out"]).arg(&w).output().expect("run");
    assert!(sim.status.success(), "{}", String::from_utf8_lossy(&sim.stderr));
    let enc = dir.path().join("enc.onnx");
    // A narrow model (same layers) keeps the test fast; D = 128 to fuse with SIFT.
    let t = ksi()
        .arg("train-encoder")
        .arg(w.join("march"))
        .args(["--channels", "4,8,8", "--epochs", "2", "--batch", "8", "--out"])
        .arg(&enc)
        .output()
        .expect("run");
    let stdout = String::from_utf8_lossy(&t.stdout);
    assert!(t.status.success(), "{}", String::from_utf8_lossy(&t.stderr));
    assert!(stdout.contains("epoch   2: mean BCE"), "{stdout}");
    assert!(enc.is_file());
    let out = dir.path().join("eval");
    let e = ksi().args(["eval", "matching"]).arg(w.join("march")).arg("--encoder").arg(&enc).arg("--out").arg(&out).output().expect("run");
    let md = String::from_utf8_lossy(&e.stdout);
    assert!(e.status.success(), "{}", String::from_utf8_lossy(&e.stderr));
    assert!(md.contains("SIFT + MNN + KSI (AE"), "{md}");
    assert!(md.contains("ORB + MNN + KSI (AE sign code"), "{md}");
    assert!(md.contains("Embedding stability") && md.contains("| AE | march |"), "{md}");
    assert!(out.join("matching.json").is_file() && out.join("stability.json").is_file());
}

#[test]
fn encoder_commands_name_bad_inputs() {
    let dir = tempfile::tempdir().expect("tempdir");
    let missing = dir.path().join("no-such-session");
    let t = ksi().arg("train-encoder").arg(&missing).arg("--out").arg(dir.path().join("e.onnx")).output().expect("run");
    let err = String::from_utf8_lossy(&t.stderr);
    assert!(!t.status.success());
    assert!(err.contains("no-such-session") && !err.contains("panicked"), "{err}");
    let t = ksi().arg("train-encoder").arg(&missing).args(["--classes", "tree", "--out", "e.onnx"]).output().expect("run");
    let err = String::from_utf8_lossy(&t.stderr);
    assert!(!t.status.success() && err.contains("tree"), "{err}");
    let t = ksi().arg("train-encoder").arg(&missing).args(["--channels", "4,8", "--out", "e.onnx"]).output().expect("run");
    assert!(!t.status.success() && String::from_utf8_lossy(&t.stderr).contains("--channels"));
    let bad = dir.path().join("bad.onnx");
    std::fs::write(&bad, b"not a model").expect("write");
    let e = ksi().args(["eval", "matching"]).arg(&missing).arg("--encoder").arg(&bad).output().expect("run");
    let err = String::from_utf8_lossy(&e.stderr);
    assert!(!e.status.success() && err.contains("bad.onnx") && !err.contains("panicked"), "{err}");
}
