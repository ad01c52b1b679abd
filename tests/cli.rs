//! The command line as a user runs it: `ksi sim`, `ksi validate`, and clear errors on bad input.

use std::process::Command;

fn ksi() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ksi"))
}

#[test]
fn sim_then_validate() {
    let dir = tempfile::tempdir().expect("tmp");
    let out = ksi()
        .args(["sim", "--quick", "--months", "march,sep", "--frames", "2", "--seed", "3", "--out"])
        .arg(dir.path())
        .output()
        .expect("run");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("march: 2 frames") && text.contains("september: 2 frames"), "{text}");
    let v = ksi().arg("validate").arg(dir.path().join("march")).arg(dir.path().join("september")).output().expect("run");
    assert!(v.status.success(), "{}", String::from_utf8_lossy(&v.stderr));
    assert!(String::from_utf8_lossy(&v.stdout).contains("ok (2 frames, 2 depth, 2 annotation files"));
}

#[test]
fn bad_input_gets_a_clear_error_not_a_panic() {
    let dir = tempfile::tempdir().expect("tmp");
    let bad_month = ksi().args(["sim", "--months", "smarch", "--out"]).arg(dir.path()).output().expect("run");
    assert!(!bad_month.status.success());
    assert!(String::from_utf8_lossy(&bad_month.stderr).contains("unknown month `smarch`"));

    let cfg = dir.path().join("sim.toml");
    std::fs::write(&cfg, "rows = 2\n").expect("write");
    let bad_cfg = ksi().args(["sim", "--config"]).arg(&cfg).arg("--out").arg(dir.path()).output().expect("run");
    let err = String::from_utf8_lossy(&bad_cfg.stderr);
    assert!(!bad_cfg.status.success() && err.contains("`rows`"), "{err}");

    let missing = ksi().arg("validate").arg(dir.path().join("nope")).output().expect("run");
    let err = String::from_utf8_lossy(&missing.stderr);
    assert!(!missing.status.success() && err.contains("session.json"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}
