//! `ksi segment` as a user runs it: pre-labels a synthetic session with the committed
//! ultralytics YOLO-seg fixture, keeps the session's own annotations, and fails clearly on bad
//! arguments.

use std::path::Path;
use std::process::Command;

fn ksi() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ksi"))
}

fn fixture_model() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/yolo/model.onnx")
}

fn sources(ann: &Path) -> (usize, usize) {
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(ann).expect("annotation file")).expect("json");
    let inst = v["instances"].as_array().expect("instances");
    let model = inst.iter().filter(|i| i["source"] == "model").count();
    (model, inst.len() - model)
}

#[test]
fn segment_prelabels_a_session_and_keeps_its_annotations() {
    let dir = tempfile::tempdir().expect("tmp");
    let sim =
        ksi().args(["sim", "--quick", "--months", "march", "--frames", "1", "--seed", "5", "--out"]).arg(dir.path()).output().expect("run");
    assert!(sim.status.success(), "{}", String::from_utf8_lossy(&sim.stderr));
    let session = dir.path().join("march");
    let ann = std::fs::read_dir(session.join("annotations")).expect("annotations").next().expect("one file").expect("entry").path();
    let (model_before, own_before) = sources(&ann);
    assert_eq!(model_before, 0);
    assert!(own_before > 0, "the synthetic session has ground-truth instances");

    let out = ksi().arg("segment").arg(&session).arg("--model").arg(fixture_model()).output().expect("run");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    // "<session>: 1 images, N instances predicted, K existing kept, 0 replaced"
    let predicted: usize = text
        .split(", ")
        .find_map(|p| p.strip_suffix(" instances predicted"))
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no prediction count in `{text}`"));
    assert!(predicted > 0, "the fixture model predicts instances on vineyard frames: {text}");
    assert!(text.contains(&format!("{own_before} existing kept")), "{text}");
    let (model_after, own_after) = sources(&ann);
    assert_eq!((model_after, own_after), (predicted, own_before));

    // A second run replaces its own untouched predictions and keeps the rest.
    let again = ksi().arg("segment").arg(&session).arg("--model").arg(fixture_model()).arg("--classes").arg("trunk").output().expect("run");
    assert!(again.status.success(), "{}", String::from_utf8_lossy(&again.stderr));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&ann).unwrap()).unwrap();
    let classes: Vec<&str> =
        v["instances"].as_array().unwrap().iter().filter(|i| i["source"] == "model").map(|i| i["class"].as_str().unwrap()).collect();
    assert!(!classes.is_empty() && classes.iter().all(|c| *c == "trunk"), "{classes:?}");
}

#[test]
fn segment_bad_arguments_get_clear_errors() {
    let dir = tempfile::tempdir().expect("tmp");
    let missing = ksi().arg("segment").arg(dir.path()).args(["--model", "/nonexistent/yolo.onnx"]).output().expect("run");
    assert!(!missing.status.success());
    let err = String::from_utf8_lossy(&missing.stderr);
    assert!(err.contains("/nonexistent/yolo.onnx") && !err.contains("panicked"), "{err}");

    let bad_class =
        ksi().arg("segment").arg(dir.path()).arg("--model").arg(fixture_model()).args(["--classes", "grape"]).output().expect("run");
    assert!(!bad_class.status.success());
    let err = String::from_utf8_lossy(&bad_class.stderr);
    assert!(err.contains("`grape` is not a class") && !err.contains("panicked"), "{err}");

    let not_a_session = ksi().arg("segment").arg(dir.path()).arg("--model").arg(fixture_model()).output().expect("run");
    assert!(!not_a_session.status.success());
    let err = String::from_utf8_lossy(&not_a_session.stderr);
    assert!(err.contains("session.json") && !err.contains("panicked"), "{err}");
}
