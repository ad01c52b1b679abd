//! `ksi pipeline` end to end on a tiny robot-like recording and a tiny random-init YOLO-seg
//! model: every stage's output is checked, the ground truth is out of reach while the pipeline
//! runs (moved away, and only the recordings are in the input folder), and the evaluation
//! against it afterwards (`ksi eval masks`, `ksi eval loc`) runs on the pipeline's output.

use std::path::{Path, PathBuf};
use std::process::Command;

use ksi_sim::{Month, SimConfig};

fn ksi(args: &[&std::ffi::OsStr]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_ksi")).args(args).output().expect("run ksi");
    (out.status.success(), String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
}

fn model() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/yolo/model.onnx")
}

fn os<S: AsRef<std::ffi::OsStr> + ?Sized>(s: &S) -> &std::ffi::OsStr {
    s.as_ref()
}

#[test]
fn pipeline_runs_every_stage_without_ground_truth() {
    let tmp = tempfile::tempdir().expect("tmp");
    let gt = tmp.path().join("gt");
    let cfg = SimConfig {
        months: vec![Month::March, Month::September],
        width: 320,
        height: 180,
        loop_length: 24.0,
        frame_spacing: 0.5,
        max_frames: 10,
        mcap: true,
        bag: true,
        ..SimConfig::default()
    };
    ksi_sim::write_world(&cfg, &gt, false).expect("world");
    // Only the recordings go into the input folder; the GT folder is moved away while the
    // pipeline runs, so no path to it resolves. March comes as ROS 2 MCAP, September as a ROS 1
    // bag: both containers go through every stage.
    let rec = tmp.path().join("recordings");
    std::fs::create_dir_all(&rec).expect("mkdir");
    for f in ["march.mcap", "september.bag"] {
        std::fs::copy(gt.join(f), rec.join(f)).expect("copy");
    }
    let hidden = tmp.path().join("hidden");
    std::fs::rename(&gt, &hidden).expect("hide GT");
    let out = tmp.path().join("run");
    let (ok, stdout, stderr) =
        ksi(&[os("pipeline"), os(&rec), os("--map-month"), os("march"), os("--model"), os(&model()), os("--out"), os(&out), os("--quiet")]);
    std::fs::rename(&hidden, &gt).expect("restore GT");
    assert!(ok, "pipeline failed:\n{stdout}\n{stderr}");

    // Stage 1: sessions with the recording's poses, GNSS and wheel odometry.
    for m in ["march", "september"] {
        let s = ksi_core::Session::open(out.join("sessions").join(m)).expect("ingested session");
        let g = ksi_core::Session::open(gt.join(m)).expect("gt session");
        assert_eq!(s.len(), g.len(), "{m}: every frame ingested");
        assert_eq!(s.meta.month.as_deref(), Some(m));
        assert_eq!(s.meta.source.kind, if m == "march" { "mcap" } else { "rosbag" }, "{m}: the container it came from");
        assert!(s.read_gnss().expect("gnss").is_some_and(|f| !f.is_empty()), "{m}: gnss.csv");
        assert!(s.read_odometry().expect("odometry").is_some(), "{m}: odometry.tum");
        // Stage 2: every frame pre-labelled by the model (an annotation file per frame, model instances only).
        for i in 0..s.len() {
            let a = s.read_annotations(i).expect("read").unwrap_or_else(|| panic!("{m} frame {i}: no annotation file"));
            assert!(a.instances.iter().all(|x| x.source == ksi_core::annotation::Source::Model && x.score.is_some()));
        }
    }
    // Stage 3: the map.
    let (ok, info, err) = Command::new(env!("CARGO_BIN_EXE_ksi-map"))
        .arg("check")
        .arg(out.join("map.sqlite"))
        .output()
        .map(|o| (o.status.success(), String::from_utf8_lossy(&o.stdout).into_owned(), String::from_utf8_lossy(&o.stderr).into_owned()))
        .expect("ksi-map check");
    assert!(ok, "map check: {info}\n{err}");
    assert!(out.join("map-plain.sqlite").exists(), "the plain baseline's own map");
    // Stage 4: one log line per September frame, a table, a poses file.
    let log = std::fs::read_to_string(out.join("loc/september.jsonl")).expect("log");
    assert_eq!(log.lines().count(), 10, "{log}");
    assert!(out.join("loc/september.md").exists() && out.join("loc/september.tum").exists());
    assert_eq!(std::fs::read_to_string(out.join("loc/september-plain.jsonl")).expect("plain log").lines().count(), 10);
    // The report and its record of inputs: the two recordings and the model, nothing else.
    let report: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("pipeline.json")).expect("json")).expect("parse");
    let inputs: Vec<String> =
        report["inputs"].as_array().expect("inputs").iter().map(|i| i["path"].as_str().expect("path").into()).collect();
    assert_eq!(inputs.len(), 3, "{inputs:?}");
    assert!(inputs.iter().all(|p| p.starts_with(rec.to_str().expect("utf8")) || p.ends_with("model.onnx")), "{inputs:?}");
    let stages: Vec<String> = report["stages"]
        .as_array()
        .expect("stages")
        .iter()
        .map(|s| format!("{}/{}", s["stage"].as_str().expect("stage"), s["item"].as_str().expect("item")))
        .collect();
    assert_eq!(
        stages,
        [
            "ingest/march",
            "segment/march",
            "ingest/september",
            "segment/september",
            "map/march",
            "map-plain/march",
            "localise/september",
            "localise-plain/september"
        ],
        "{stages:?}"
    );
    assert!(report["stages"].as_array().expect("stages").iter().all(|s| s["wall_s"].as_f64().is_some_and(|w| w > 0.0)));
    let md = std::fs::read_to_string(out.join("report.md")).expect("report.md");
    assert!(md.contains("## Stages") && md.contains("localise/september"), "{md}");
    // Without a model: plain descriptors only, no segmentation, no second map, bag of words; and
    // keyframes 0.9 m apart (about every other frame), so the sessions' frames are not the GT's.
    let plain_out = tmp.path().join("run-plain");
    let (ok, stdout, stderr) =
        ksi(&[os("pipeline"), os(&rec), os("--out"), os(&plain_out), os("--min-distance"), os("0.9"), os("--quiet")]);
    assert!(ok, "{stdout}\n{stderr}");
    let thinned = ksi_core::Session::open(plain_out.join("sessions/september")).expect("session");
    assert!(thinned.len() >= 4 && thinned.len() <= 7, "{} keyframes of 10", thinned.len());
    // Scored against GT by time stamp, not by frame name or index.
    let plain_log = plain_out.join("loc/september.jsonl");
    let (ok, table, err) = ksi(&[os("eval"), os("loc"), os(&gt.join("september")), os("--log"), os(&plain_log)]);
    assert!(ok && table.contains("september"), "{table}\n{err}");
    let (ok, depth, err) = ksi(&[os("eval"), os("map"), os(&gt.join("march")), os("--map"), os(&plain_out.join("map.sqlite"))]);
    assert!(ok && depth.contains("| all | "), "{depth}\n{err}");
    // The exact-mask reference runs on the same keyframes, cut from the GT sessions.
    let (ok, eval, err) = ksi(&[os("eval"), os("pipeline"), os(&plain_out), os("--gt"), os(&gt), os("--exact"), os("--quiet")]);
    assert!(ok && eval.contains("| september | exact | single frame |"), "{eval}\n{err}");
    let cut = ksi_core::Session::open(plain_out.join("eval-exact/sessions/september")).expect("GT keyframes");
    let stamps = |s: &ksi_core::Session| s.meta.frames.iter().map(|f| f.timestamp).collect::<Vec<_>>();
    assert_eq!(stamps(&cut), stamps(&thinned), "the run's keyframes");
    assert!(cut.read_annotations(0).expect("read").is_some_and(|a| !a.instances.is_empty()), "with the exact masks");
    let exact_log = std::fs::read_to_string(plain_out.join("eval-exact/loc/september.jsonl")).expect("log");
    assert_eq!(exact_log.lines().count(), thinned.len());
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(plain_out.join("pipeline.json")).expect("json")).expect("parse");
    let st: Vec<&str> = r["stages"].as_array().expect("stages").iter().map(|s| s["stage"].as_str().expect("stage")).collect();
    assert_eq!(st, ["ingest", "ingest", "map", "localise"], "{r}");
    assert_eq!(r["ksi"], serde_json::json!(false));
    assert!(!plain_out.join("map-plain.sqlite").exists() && !plain_out.join("sessions/march/annotations").exists());
    let md = std::fs::read_to_string(plain_out.join("report.md")).expect("report.md");
    assert!(md.contains("bag-of-words retrieval"), "{md}");
    // A second run into the same folder is refused: it never mixes runs.
    let (ok, _, err) = ksi(&[os("pipeline"), os(&rec), os("--out"), os(&out), os("--quiet")]);
    assert!(!ok && err.contains("not empty"), "{err}");

    // The evaluation afterwards, against the kept-aside GT.
    let (ok, masks, err) = ksi(&[os("eval"), os("masks"), os(&gt.join("march")), os(&out.join("sessions/march"))]);
    assert!(ok && masks.contains("**all** (10 frames)"), "{masks}\n{err}");
    let (ksi_log, plain_log, gt_sep) = (out.join("loc/september.jsonl"), out.join("loc/september-plain.jsonl"), gt.join("september"));
    let (ok, table, err) = ksi(&[os("eval"), os("loc"), os(&gt_sep), os("--log"), os(&ksi_log), os("--log"), os(&plain_log)]);
    assert!(ok && table.contains("september-plain"), "{table}\n{err}");
    // All of it in one command, with the exact-mask reference run beside the predicted masks.
    let (ok, eval, err) = ksi(&[os("eval"), os("pipeline"), os(&out), os("--gt"), os(&gt), os("--exact"), os("--quiet")]);
    assert!(ok, "{eval}\n{err}");
    for want in ["mask AP", "Map points against GT depth", "| september | predicted | sequence |", "| september | exact | single frame |"] {
        assert!(eval.contains(want), "`{want}` missing:\n{eval}");
    }
    let ev: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("eval.json")).expect("eval.json")).expect("parse");
    assert_eq!(ev["gain"].as_array().expect("gain").len(), 4, "{ev}");
    assert!(out.join("eval-exact/map.sqlite").exists() && out.join("eval-exact/loc/september-plain.jsonl").exists());
}

#[test]
fn pipeline_names_a_missing_map_month() {
    let tmp = tempfile::tempdir().expect("tmp");
    let rec = tmp.path().join("r");
    std::fs::create_dir_all(&rec).expect("mkdir");
    let (ok, _, err) = ksi(&[os("pipeline"), os(&rec), os("--out"), os(&tmp.path().join("o"))]);
    assert!(!ok && err.contains("no .mcap or .bag") && !err.contains("panicked"), "{err}");
    std::fs::write(rec.join("june.mcap"), b"x").expect("write");
    let (ok, _, err) = ksi(&[os("pipeline"), os(&rec), os("--map-month"), os("march"), os("--out"), os(&tmp.path().join("o"))]);
    assert!(!ok && err.contains("--map-month march") && err.contains("june"), "{err}");
}
