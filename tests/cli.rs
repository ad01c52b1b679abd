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

    // A truncated image is found by decoding, not just by its header.
    let sim =
        ksi().args(["sim", "--quick", "--months", "march", "--frames", "2", "--out"]).arg(dir.path().join("w")).output().expect("run");
    assert!(sim.status.success());
    let img = dir.path().join("w/march/images/000001.png");
    let bytes = std::fs::read(&img).expect("read");
    std::fs::write(&img, &bytes[..bytes.len() / 2]).expect("truncate");
    let v = ksi().arg("validate").arg(dir.path().join("w/march")).output().expect("run");
    let err = String::from_utf8_lossy(&v.stderr);
    assert!(!v.status.success() && err.contains("images/000001.png"), "{err}");

    let missing = ksi().arg("validate").arg(dir.path().join("nope")).output().expect("run");
    let err = String::from_utf8_lossy(&missing.stderr);
    assert!(!missing.status.success() && err.contains("session.json"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn sim_mcap_ingests_back_to_an_equivalent_session() {
    let dir = tempfile::tempdir().expect("tmp");
    let out =
        ksi().args(["sim", "--quick", "--months", "march", "--frames", "3", "--mcap", "--out"]).arg(dir.path()).output().expect("run");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let info = ksi().args(["data", "info"]).arg(dir.path().join("march.mcap")).output().expect("run");
    let text = String::from_utf8_lossy(&info.stdout);
    assert!(info.status.success() && text.contains("/camera/color/image_raw"), "{text}");
    let ing = ksi()
        .args(["data", "ingest"])
        .arg(dir.path().join("march.mcap"))
        .arg("--out")
        .arg(dir.path().join("ingested"))
        .output()
        .expect("run");
    assert!(ing.status.success(), "{}", String::from_utf8_lossy(&ing.stderr));
    let a = ksi_core::Session::open(dir.path().join("march")).expect("sim session");
    let b = ksi_core::Session::open(dir.path().join("ingested")).expect("ingested session");
    assert_eq!(a.len(), b.len());
    assert_eq!(a.camera().width, b.camera().width);
    assert!((a.camera().fx - b.camera().fx).abs() < 1e-9);
    let (pa, pb) = (a.read_poses().expect("a").expect("a"), b.read_poses().expect("b").expect("b"));
    for i in 0..a.len() {
        assert_eq!(a.read_image(i).expect("a").into_raw(), b.read_image(i).expect("b").into_raw(), "frame {i} pixels");
        // The recording carries the robot's RTK-GNSS/INS pose (a few cm of noise), not GT.
        let d = (pa[i].world_from_camera.translation.vector - pb[i].world_from_camera.translation.vector).norm();
        assert!(d > 1e-6 && d < 0.2, "frame {i}: the recording's pose is {d} m from GT");
        assert_eq!(a.read_depth(i).expect("a"), b.read_depth(i).expect("b"), "frame {i} depth");
    }
    // Wheel odometry and GNSS come back as odometry.tum and gnss.csv (via the recording's datum).
    let (oa, ob) = (a.read_odometry().expect("a").expect("a odo"), b.read_odometry().expect("b").expect("b odo"));
    for (x, y) in oa.iter().zip(&ob) {
        let d = (x.world_from_camera.translation.vector - y.world_from_camera.translation.vector).norm();
        assert!(d < 1e-6 && x.world_from_camera.rotation.angle_to(&y.world_from_camera.rotation) < 1e-6, "odometry off by {d}");
    }
    let (ga, gb) = (a.read_gnss().expect("a").expect("a gnss"), b.read_gnss().expect("b").expect("b gnss"));
    assert_eq!(ga.len(), gb.len());
    for (x, y) in ga.iter().zip(&gb) {
        assert!((x.timestamp - y.timestamp).abs() < 1e-6);
        let d = ((x.xyz[0] - y.xyz[0]).powi(2) + (x.xyz[1] - y.xyz[1]).powi(2) + (x.xyz[2] - y.xyz[2]).powi(2)).sqrt();
        assert!(d < 1e-3 && (x.sigma_m - y.sigma_m).abs() < 1e-3, "fix at {} off by {d} m", x.timestamp);
    }
}

#[test]
fn ksi_map_names_bad_files() {
    let dir = tempfile::tempdir().expect("tmp");
    let junk = dir.path().join("junk.sqlite");
    std::fs::write(&junk, b"definitely not sqlite").expect("write");
    let out = Command::new(env!("CARGO_BIN_EXE_ksi-map")).arg("info").arg(&junk).output().expect("run");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("junk.sqlite") && !err.contains("panicked"), "{err}");
    // A session folder that does not exist: a clear error naming it, exit status 1, no panic.
    let missing = dir.path().join("no-such-session");
    let build = Command::new(env!("CARGO_BIN_EXE_ksi-map"))
        .arg("build")
        .arg(&missing)
        .arg("--map")
        .arg(dir.path().join("m.sqlite"))
        .output()
        .expect("run");
    let err = String::from_utf8_lossy(&build.stderr);
    assert_eq!(build.status.code(), Some(1), "{err}");
    assert!(err.contains("no-such-session") && !err.contains("panicked"), "{err}");
}
