//! `--features` with a learned ONNX extractor and `--matcher lightglue`, end to end through the
//! binaries (`ksi-map build`, `ksi-loc query`, `ksi eval matching`) on a tiny generated world,
//! with the small test models ksi-onnx's tests build (a SuperPoint-head extractor with random
//! descriptor filters and a LightGlue-shaped dual-softmax matcher).

#[path = "../../ksi-onnx/tests/common/mod.rs"]
mod common;

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::Command;

use ksi_sim::{Month, SimConfig};

fn world(dir: &Path, frames: usize) -> PathBuf {
    let cfg = SimConfig {
        months: vec![Month::March],
        width: 320,
        height: 180,
        loop_length: 24.0,
        frame_spacing: 0.5,
        max_frames: frames,
        mcap: false,
        ..SimConfig::default()
    };
    ksi_sim::write_world(&cfg, dir, false).expect("world");
    dir.join("march")
}

fn models(dir: &Path) -> (PathBuf, PathBuf) {
    let ex = dir.join("extractor.onnx");
    std::fs::write(&ex, common::superpoint_heads_model(16, 3)).expect("write extractor");
    let lg = dir.join("lightglue.onnx");
    // Mutual maxima of the dual softmax, no score threshold: over a few hundred keypoints the
    // test model's probabilities stay below 0.05 (measured: 0 matches at 0.05).
    std::fs::write(&lg, common::glue_model(16, 0.0, 10.0, 0.0, common::GlueLayout::Pairs)).expect("write matcher");
    (ex, lg)
}

fn run(bin: &str, args: &[OsString]) -> (bool, String, String) {
    let out = Command::new(bin).args(args).output().expect("run");
    (out.status.success(), String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
}

fn args(a: &[&dyn AsRef<std::ffi::OsStr>]) -> Vec<OsString> {
    a.iter().map(|s| s.as_ref().to_os_string()).collect()
}

#[test]
fn ksi_map_build_and_ksi_loc_query_with_learned_features() {
    let tmp = tempfile::tempdir().expect("tmp");
    let march = world(tmp.path(), 8);
    let (ex, _) = models(tmp.path());
    let map = tmp.path().join("aliked.sqlite");
    let (ok, out, err) = run(
        env!("CARGO_BIN_EXE_ksi-map"),
        &args(&[
            &"build",
            &march,
            &"--map",
            &map,
            &"--features",
            &"aliked",
            &"--extractor-model",
            &ex,
            &"--max-keypoints",
            &"500",
            &"--quiet",
        ]),
    );
    assert!(ok, "{err}");
    assert!(out.contains("images          8"), "{out}");
    let db = ksi_mapdb::MapDb::open_read_only(&map).expect("open");
    assert_eq!((db.meta().feature_type.as_str(), db.meta().descriptor_dim), ("aliked", 16));
    let rec = db.build_record().expect("record").expect("present");
    assert_eq!(rec.params.extractor_model.as_deref(), Some(ex.to_str().expect("utf-8")));
    let points = db.points3d().expect("points").len();
    assert!(points > 0, "learned features triangulate points");
    drop(db);
    // Queries extract with the map's model; without the model file the error names it.
    let (ok, out, err) = run(
        env!("CARGO_BIN_EXE_ksi-loc"),
        &args(&[
            &"query",
            &march,
            &"--map",
            &map,
            &"--prior",
            &"gps",
            &"--frames",
            &"3",
            &"--max-keypoints",
            &"500",
            &"--out",
            &tmp.path().join("q.tum"),
            &"--quiet",
        ]),
    );
    assert!(ok, "{err}");
    assert!(out.contains("localised") || out.contains("FAILED"), "{out}");
    // A learned kind without a model is refused before anything is written.
    let (ok, _, err) = run(
        env!("CARGO_BIN_EXE_ksi-map"),
        &args(&[&"build", &march, &"--map", &tmp.path().join("x.sqlite"), &"--features", &"disk", &"--quiet"]),
    );
    assert!(!ok && err.contains("--extractor-model") && !err.contains("panicked"), "{err}");
    assert!(!tmp.path().join("x.sqlite").exists());
}

#[test]
fn ksi_map_build_and_ksi_eval_matching_with_lightglue() {
    let tmp = tempfile::tempdir().expect("tmp");
    let march = world(tmp.path(), 6);
    let (ex, lg) = models(tmp.path());
    let map = tmp.path().join("lg.sqlite");
    let (ok, out, err) = run(
        env!("CARGO_BIN_EXE_ksi-map"),
        &args(&[
            &"build",
            &march,
            &"--map",
            &map,
            &"--features",
            &"aliked",
            &"--extractor-model",
            &ex,
            &"--matcher",
            &"lightglue",
            &"--matcher-model",
            &lg,
            &"--no-ksi",
            &"--max-keypoints",
            &"500",
            &"--quiet",
        ]),
    );
    assert!(ok, "{err}");
    let verified: usize = out
        .lines()
        .find_map(|l| l.strip_prefix("matches").and_then(|r| r.split(" raw, ").nth(1)).and_then(|v| v.split_whitespace().next()))
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no match line in:\n{out}"));
    assert!(verified > 0, "LightGlue matches survive the epipolar check:\n{out}");
    // `ksi eval matching` with the learned float rows and LightGlue: the rows say so.
    let out_dir = tmp.path().join("eval");
    let (ok, md, err) = run(
        env!("CARGO_BIN_EXE_ksi"),
        &args(&[
            &"eval",
            &"matching",
            &march,
            &"--out",
            &out_dir,
            &"--frames",
            &"4",
            &"--features",
            &"aliked",
            &"--extractor-model",
            &ex,
            &"--matcher",
            &"lightglue",
            &"--matcher-model",
            &lg,
        ]),
    );
    assert!(ok, "{err}");
    assert!(md.contains("ALIKED + LightGlue") && md.contains("ORB + MNN"), "{md}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("matching.json")).expect("matching.json")).expect("json");
    let rows = json["configs"].as_array().expect("configs");
    assert!(rows.iter().any(|r| r["matcher"] == "LightGlue (ONNX)"), "{json}");
    // --matcher lightglue without a model is a clear error.
    let (ok, _, err) =
        run(env!("CARGO_BIN_EXE_ksi"), &args(&[&"eval", &"matching", &march, &"--frames", &"3", &"--matcher", &"lightglue"]));
    assert!(!ok && err.contains("--matcher-model"), "{err}");
}
