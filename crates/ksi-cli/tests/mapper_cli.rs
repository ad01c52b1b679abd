//! The mapper's command-line shells end to end on a tiny generated world: `ksi-map build|info|
//! check`, `ksi-loc query` (per-query log, TUM of localised queries only, the table with and
//! without KSI), `ksi eval pose`, and the demo's library entry point with its report files.

use std::path::{Path, PathBuf};
use std::process::Command;

use ksi_sim::{Month, SimConfig};

fn tiny(frames: usize) -> SimConfig {
    SimConfig {
        months: vec![Month::March, Month::September],
        width: 320,
        height: 180,
        loop_length: 24.0,
        frame_spacing: 0.5,
        max_frames: frames,
        mcap: false,
        ..SimConfig::default()
    }
}

fn world(dir: &Path, frames: usize) -> (PathBuf, PathBuf) {
    ksi_sim::write_world(&tiny(frames), dir, false).expect("world");
    (dir.join("march"), dir.join("september"))
}

fn run(bin: &str, args: &[&std::ffi::OsStr]) -> (bool, String, String) {
    let out = Command::new(bin).args(args).output().expect("run");
    (out.status.success(), String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
}

#[test]
fn ksi_map_build_then_ksi_loc_query() {
    let tmp = tempfile::tempdir().expect("tmp");
    let (march, september) = world(tmp.path(), 10);
    let map = tmp.path().join("m.sqlite");
    let os = |s: &str| std::ffi::OsString::from(s);
    let (ok, out, err) = run(
        env!("CARGO_BIN_EXE_ksi-map"),
        &[&os("build"), march.as_os_str(), &os("--map"), map.as_os_str(), &os("--max-keypoints"), &os("1000"), &os("--quiet")],
    );
    assert!(ok, "{err}");
    for key in ["images          10", "stage times:", "triangulate", "images/s", "KiB/image"] {
        assert!(out.contains(key), "build output lacks `{key}`:\n{out}");
    }
    // Building again into the same file without --resume is refused, naming the flag.
    let (ok, _, err) =
        run(env!("CARGO_BIN_EXE_ksi-map"), &[&os("build"), march.as_os_str(), &os("--map"), map.as_os_str(), &os("--quiet")]);
    assert!(!ok && err.contains("--resume") && !err.contains("panicked"), "{err}");
    let (ok, out, err) = run(env!("CARGO_BIN_EXE_ksi-map"), &[&os("info"), map.as_os_str()]);
    assert!(ok, "{err}");
    assert!(out.contains("build state    complete") && out.contains("trunk") && out.contains("instances"), "{out}");
    let (ok, _, err) = run(env!("CARGO_BIN_EXE_ksi-map"), &[&os("check"), map.as_os_str()]);
    assert!(ok, "{err}");

    let poses = tmp.path().join("sept.tum");
    let table = tmp.path().join("table.md");
    let (ok, out, err) = run(
        env!("CARGO_BIN_EXE_ksi-loc"),
        &[
            &os("query"),
            september.as_os_str(),
            &os("--map"),
            map.as_os_str(),
            &os("--out"),
            poses.as_os_str(),
            &os("--prior"),
            &os("gps"),
            &os("--compare"),
            &os("--table"),
            table.as_os_str(),
            &os("--max-keypoints"),
            &os("1000"),
            &os("--quiet"),
        ],
    );
    assert!(ok, "{err}");
    let log = std::fs::read_to_string(tmp.path().join("sept.jsonl")).expect("per-query log next to --out");
    let lines: Vec<serde_json::Value> = log.lines().map(|l| serde_json::from_str(l).expect("json line")).collect();
    assert_eq!(lines.len(), 10);
    let localised = lines.iter().filter(|l| l["status"] == "localised").count();
    for l in &lines {
        for key in ["retrieved", "inliers", "time_ms", "matches"] {
            assert!(l.get(key).is_some(), "{l}");
        }
        // Never a fallback pose: a failed query has no pose and a reason.
        if l["status"] == "failed" {
            assert!(l["pose"].is_null() && l["reason"].is_string(), "{l}");
        }
    }
    let tum = ksi_core::pose::read_tum(&poses).expect("tum");
    assert_eq!(tum.len(), localised, "the TUM file holds the localised queries only");
    // (How many localise at 320x180 is not asserted here: cross-season SIFT is at chance level at
    // that size; ksi-mapper's e2e test checks accuracy at 640x360.)
    let md = std::fs::read_to_string(&table).expect("table");
    assert!(md.contains("| plain, GPS prior 1 m | all | 10 |") && md.contains("| KSI, GPS prior 1 m | all | 10 |"), "{md}");
    assert!(md.contains("R@0.5m") && md.contains("median t (m)"), "{md}");
    assert!(out.contains("retrieved [") && out.contains(&format!("{localised}/10 queries localised")), "{out}");
    // ksi eval loc scores the finished run from its log: the same KSI row as ksi-loc's table (the
    // log's stem names the configuration), and a log of another session is refused by name.
    let log_path = tmp.path().join("sept.jsonl");
    let (ok, eval_md, err) =
        run(env!("CARGO_BIN_EXE_ksi"), &[&os("eval"), &os("loc"), september.as_os_str(), &os("--log"), log_path.as_os_str()]);
    assert!(ok, "{err}");
    let row = |t: &str, label: &str| {
        t.lines().find(|l| l.starts_with(&format!("| {label} | all |"))).map(|l| l.split_once(" | all |").map(|p| p.1.to_string()))
    };
    assert_eq!(row(&eval_md, "sept"), row(&md, "KSI, GPS prior 1 m"), "{eval_md}\n{md}");
    let (ok, _, err) = run(env!("CARGO_BIN_EXE_ksi"), &[&os("eval"), &os("loc"), march.as_os_str(), &os("--log"), log_path.as_os_str()]);
    assert!(!ok && err.contains("sept.jsonl") && err.contains("another session"), "{err}");
    // Given both months, the log is scored against its own (September's) session.
    let (ok, both_md, err) = run(
        env!("CARGO_BIN_EXE_ksi"),
        &[&os("eval"), &os("loc"), march.as_os_str(), september.as_os_str(), &os("--log"), log_path.as_os_str()],
    );
    assert!(ok, "{err}");
    assert_eq!(row(&both_md, "sept"), row(&md, "KSI, GPS prior 1 m"), "{both_md}");

    // ksi eval pose on the same world: trajectories and RPE/APE with and without KSI.
    let pose_dir = tmp.path().join("pose");
    let (ok, out, err) = run(
        env!("CARGO_BIN_EXE_ksi"),
        &[&os("eval"), &os("pose"), march.as_os_str(), september.as_os_str(), &os("--out"), pose_dir.as_os_str(), &os("--quiet")],
    );
    assert!(ok, "{err}");
    assert!(out.contains("RPE") && out.contains("APE") && out.contains("KSI") && out.contains("September"), "{out}");
    assert_eq!(ksi_core::pose::read_tum(&pose_dir.join("march_sift_ksi.tum")).expect("tum").len(), 10);
    assert!(pose_dir.join("september_sift.tum").exists() && pose_dir.join("pose.json").exists());
}

#[test]
fn the_demo_writes_its_tables_and_report() {
    let tmp = tempfile::tempdir().expect("tmp");
    // 640x360: at 320x180 September does not localise against March (see ksi-mapper's e2e test).
    let sim = SimConfig { width: 640, height: 360, ..tiny(8) };
    let opts = ksi_cli::demo::DemoOptions { sim, max_keypoints: 2000, progress: false };
    let s = ksi_cli::demo::run_with(tmp.path(), &opts).expect("demo");
    // Four localisation configurations, each with an `all` row of 8 queries.
    assert_eq!(s.runs.len(), 4);
    for (label, _, n) in &s.runs {
        assert_eq!(*n, 8);
        assert!(s.localisation_md.contains(&format!("| {label} | all | 8 |")), "{label}:\n{}", s.localisation_md);
    }
    assert!(s.runs.iter().any(|r| r.1 * 2 >= r.2), "no configuration localised half the queries: {:?}", s.runs);
    assert!(s.pose_md.contains("RPE") && s.pose_md.contains("APE") && s.pose_md.contains("September"), "{}", s.pose_md);
    assert!(s.matching_md.contains("KSI"), "{}", s.matching_md);
    assert_eq!(s.builds.len(), 2);
    assert!(s.builds.iter().all(|b| b.1.images == 8 && b.1.points > 0), "{:?}", s.builds);
    let html = std::fs::read_to_string(tmp.path().join("report.html")).expect("report");
    for key in ["<table>", "trajectory.png", "recall.png", "matches.png", "SIFT + KSI, GPS prior 1 m", "RPE"] {
        assert!(html.contains(key), "report.html lacks {key}");
    }
    for (png, w) in [("trajectory.png", 900), ("recall.png", 700), ("matches.png", 1280)] {
        let img = image::open(tmp.path().join(png)).unwrap_or_else(|e| panic!("{png}: {e}"));
        assert_eq!(img.width(), w, "{png}");
    }
    assert!(tmp.path().join("localisation.md").exists() && tmp.path().join("localisation.json").exists());
    assert!(tmp.path().join("pose").join("pose.md").exists());
    assert_eq!(s.report_files.len(), 4);
}

/// `ksi-loc query` never loses finished queries: the log is streamed, a killed run resumes with
/// `--resume` to the same poses as an uninterrupted one, bad output paths and KSI without masks
/// are refused before any query runs.
#[test]
fn ksi_loc_streams_resumes_and_checks_its_inputs_first() {
    let tmp = tempfile::tempdir().expect("tmp");
    let (march, september) = world(tmp.path(), 10);
    let map = tmp.path().join("m.sqlite");
    let os = |s: &str| std::ffi::OsString::from(s);
    let (ok, _, err) = run(
        env!("CARGO_BIN_EXE_ksi-map"),
        &[&os("build"), march.as_os_str(), &os("--map"), map.as_os_str(), &os("--max-keypoints"), &os("800"), &os("--quiet")],
    );
    assert!(ok, "{err}");
    let query = |out: &Path, extra: &[&str]| {
        let mut args = vec![os("query"), september.clone().into_os_string(), os("--map"), map.clone().into_os_string()];
        args.extend([os("--out"), out.as_os_str().to_owned(), os("--prior"), os("gps"), os("--max-keypoints"), os("800"), os("--quiet")]);
        args.extend(extra.iter().map(|s| os(s)));
        args
    };
    let refs = |v: &[std::ffi::OsString]| v.iter().map(|s| s.as_os_str().to_owned()).collect::<Vec<_>>();

    // An --out below a regular file fails at once, naming the flag, and writes no log.
    let blocker = tmp.path().join("file");
    std::fs::write(&blocker, b"x").expect("write");
    let bad = blocker.join("p.tum");
    let args = refs(&query(&bad, &[]));
    let (ok, _, err) = run(env!("CARGO_BIN_EXE_ksi-loc"), &args.iter().map(|s| s.as_os_str()).collect::<Vec<_>>());
    assert!(!ok && err.contains("--out") && !err.contains("panicked"), "{err}");

    // KSI on a session without masks is an error that says what to do.
    let bare = tmp.path().join("bare");
    std::fs::create_dir_all(&bare).expect("mkdir");
    for entry in std::fs::read_dir(&september).expect("ls") {
        let p = entry.expect("entry").path();
        if p.is_file() {
            std::fs::copy(&p, bare.join(p.file_name().expect("name"))).expect("copy");
        }
    }
    let (ok, _, err) = run(
        env!("CARGO_BIN_EXE_ksi-loc"),
        &[
            &os("query"),
            bare.as_os_str(),
            &os("--map"),
            map.as_os_str(),
            &os("--out"),
            tmp.path().join("bare.tum").as_os_str(),
            &os("--quiet"),
        ],
    );
    assert!(!ok && err.contains("--no-ksi") && err.contains("ksi segment"), "{err}");

    // The uninterrupted run.
    let full = tmp.path().join("full.tum");
    let args = refs(&query(&full, &[]));
    let (ok, _, err) = run(env!("CARGO_BIN_EXE_ksi-loc"), &args.iter().map(|s| s.as_os_str()).collect::<Vec<_>>());
    assert!(ok, "{err}");
    let full_log = std::fs::read_to_string(tmp.path().join("full.jsonl")).expect("log");
    assert_eq!(full_log.lines().count(), 10);
    let want = ksi_core::pose::read_tum(&full).expect("tum");
    let same = |got: &[ksi_core::StampedPose]| {
        assert_eq!(got.len(), want.len(), "localised queries differ");
        for (a, b) in got.iter().zip(&want) {
            let d = (a.world_from_camera.translation.vector - b.world_from_camera.translation.vector).norm();
            let r = a.world_from_camera.rotation.angle_to(&b.world_from_camera.rotation);
            assert!((a.timestamp - b.timestamp).abs() < 1e-9 && d < 1e-9 && r < 1e-9, "{} vs {}: {d} m {r} rad", a.timestamp, b.timestamp);
        }
    };

    // A run cut short: four complete lines and half of the fifth, as a kill -9 leaves them.
    let cut = tmp.path().join("cut.tum");
    let lines: Vec<&str> = full_log.lines().collect();
    let mut partial = lines[..4].join("\n");
    partial.push('\n');
    partial.push_str(&lines[4][..lines[4].len() / 2]);
    std::fs::write(tmp.path().join("cut.jsonl"), partial).expect("write");
    let args = refs(&query(&cut, &["--resume"]));
    let (ok, out, err) = run(env!("CARGO_BIN_EXE_ksi-loc"), &args.iter().map(|s| s.as_os_str()).collect::<Vec<_>>());
    assert!(ok, "{err}");
    assert!(out.contains("resumed: 4 queries kept") && out.contains("1 cut-off line dropped"), "{out}");
    same(&ksi_core::pose::read_tum(&cut).expect("tum"));
    assert_eq!(std::fs::read_to_string(tmp.path().join("cut.jsonl")).expect("log").lines().count(), 10);

    // A real kill -9 once the log has two lines, then --resume.
    let killed = tmp.path().join("killed.tum");
    let args = refs(&query(&killed, &[]));
    let mut child = Command::new(env!("CARGO_BIN_EXE_ksi-loc")).args(&args).spawn().expect("spawn");
    let klog = tmp.path().join("killed.jsonl");
    let t0 = std::time::Instant::now();
    loop {
        let n = std::fs::read_to_string(&klog).map(|s| s.lines().count()).unwrap_or(0);
        if n >= 2 || child.try_wait().expect("wait").is_some() || t0.elapsed().as_secs() > 120 {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let _ = child.kill(); // SIGKILL; harmless if it already finished
    let _ = child.wait();
    let args = refs(&query(&killed, &["--resume"]));
    let (ok, out, err) = run(env!("CARGO_BIN_EXE_ksi-loc"), &args.iter().map(|s| s.as_os_str()).collect::<Vec<_>>());
    assert!(ok, "{err}");
    assert!(out.contains("resumed: "), "{out}");
    same(&ksi_core::pose::read_tum(&killed).expect("tum"));
    // A log of another session is refused by --resume.
    let other = tmp.path().join("other.jsonl");
    std::fs::write(&other, full_log.replace("images/", "imgs/")).expect("write");
    let mut args = refs(&query(&tmp.path().join("other.tum"), &["--resume"]));
    args.extend([os("--log"), other.into_os_string()]);
    let (ok, _, err) = run(env!("CARGO_BIN_EXE_ksi-loc"), &args.iter().map(|s| s.as_os_str()).collect::<Vec<_>>());
    assert!(!ok && err.contains("another session"), "{err}");

    // Sequence mode: needs odometry.tum (named when missing), adds a sequence row to the table,
    // and a resumed sequence run (from its own log, cut) gives the same poses.
    std::fs::remove_file(bare.join("odometry.tum")).expect("rm odometry");
    let (ok, _, err) = run(
        env!("CARGO_BIN_EXE_ksi-loc"),
        &[&os("query"), bare.as_os_str(), &os("--map"), map.as_os_str(), &os("--no-ksi"), &os("--sequence"), &os("--quiet")],
    );
    assert!(!ok && err.contains("odometry.tum") && err.contains("--sequence"), "{err}");
    // The session's own GNSS as the prior: named when missing, used when there.
    std::fs::remove_file(bare.join("gnss.csv")).expect("rm gnss");
    let (ok, _, err) = run(
        env!("CARGO_BIN_EXE_ksi-loc"),
        &[&os("query"), bare.as_os_str(), &os("--map"), map.as_os_str(), &os("--no-ksi"), &os("--prior"), &os("gnss"), &os("--quiet")],
    );
    assert!(!ok && err.contains("gnss.csv") && err.contains("--prior gnss"), "{err}");
    let mut args = vec![os("query"), september.clone().into_os_string(), os("--map"), map.clone().into_os_string()];
    args.extend([os("--prior"), os("gnss"), os("--max-keypoints"), os("800"), os("--quiet"), os("--log")]);
    args.push(tmp.path().join("gnss.jsonl").into_os_string());
    let (ok, out, err) = run(env!("CARGO_BIN_EXE_ksi-loc"), &args.iter().map(|s| s.as_os_str()).collect::<Vec<_>>());
    assert!(ok && out.contains("session GNSS prior | all | 10 |"), "{err}{out}");
    let seq = tmp.path().join("seq.tum");
    let args = refs(&query(&seq, &["--sequence"]));
    let (ok, out, err) = run(env!("CARGO_BIN_EXE_ksi-loc"), &args.iter().map(|s| s.as_os_str()).collect::<Vec<_>>());
    assert!(ok, "{err}");
    assert!(out.contains("GPS prior 1 m, sequence | all | 10 |") && out.contains("[sequence: "), "{out}");
    let seq_log = std::fs::read_to_string(tmp.path().join("seq.jsonl")).expect("log");
    let seq_lines: Vec<&str> = seq_log.lines().collect();
    std::fs::write(tmp.path().join("seqcut.jsonl"), format!("{}\n", seq_lines[..6].join("\n"))).expect("write");
    let seqcut = tmp.path().join("seqcut.tum");
    let args = refs(&query(&seqcut, &["--sequence", "--resume"]));
    let (ok, out, err) = run(env!("CARGO_BIN_EXE_ksi-loc"), &args.iter().map(|s| s.as_os_str()).collect::<Vec<_>>());
    assert!(ok && out.contains("resumed: 6 queries kept"), "{err}{out}");
    let (a, b) = (ksi_core::pose::read_tum(&seq).expect("tum"), ksi_core::pose::read_tum(&seqcut).expect("tum"));
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert!((x.world_from_camera.translation.vector - y.world_from_camera.translation.vector).norm() < 1e-9);
    }
}

/// A trained mask encoder (here an untrained one of the identity layout) replaces the random
/// projection in the map and the queries: the map records it, a query must give the same one,
/// and an encoder that reads the image is refused clearly.
#[test]
fn ksi_map_and_ksi_loc_use_a_trained_mask_encoder() {
    use ksi_encoder::{Autoencoder, AutoencoderConfig, ExportMetadata, InputVariant, write_encoder_onnx};
    let tmp = tempfile::tempdir().expect("tmp");
    let (march, september) = world(tmp.path(), 6);
    let os = |s: &str| std::ffi::OsString::from(s);
    let enc = |input: InputVariant, name: &str| {
        let model = Autoencoder::new(AutoencoderConfig { dim: 128, channels: [8, 16, 32], input }, 3).expect("model");
        let path = tmp.path().join(name);
        let meta = ExportMetadata(vec![("ksi.input_variant".into(), input.name().into())]);
        write_encoder_onnx(&path, &model, &meta, Some(0.4)).expect("write");
        path
    };
    let crop = enc(InputVariant::MaskCrop, "crop.onnx");
    let map = tmp.path().join("m.sqlite");
    let (ok, _, err) = run(
        env!("CARGO_BIN_EXE_ksi-map"),
        &[
            &os("build"),
            march.as_os_str(),
            &os("--map"),
            map.as_os_str(),
            &os("--encoder"),
            crop.as_os_str(),
            &os("--max-keypoints"),
            &os("800"),
            &os("--quiet"),
        ],
    );
    assert!(ok, "{err}");
    let db = ksi_mapdb::MapDb::open_read_only(&map).expect("map");
    assert!(db.meta().encoder.starts_with("trained ") && db.meta().encoder.contains("crop.onnx"), "{}", db.meta().encoder);
    drop(db);
    let q = |extra: &[&std::ffi::OsStr]| {
        let mut a: Vec<&std::ffi::OsStr> =
            vec![std::ffi::OsStr::new("query"), september.as_os_str(), std::ffi::OsStr::new("--map"), map.as_os_str()];
        a.extend([
            std::ffi::OsStr::new("--prior"),
            std::ffi::OsStr::new("gps"),
            std::ffi::OsStr::new("--quiet"),
            std::ffi::OsStr::new("--log"),
        ]);
        a.push(tmp.path().join("q.jsonl").into_os_string().leak());
        a.extend_from_slice(extra);
        run(env!("CARGO_BIN_EXE_ksi-loc"), &a)
    };
    let (ok, out, err) = q(&[std::ffi::OsStr::new("--encoder"), crop.as_os_str()]);
    assert!(ok && out.contains("queries localised"), "{err}{out}");
    // Without the map's encoder the KSI descriptors would not be comparable: refused.
    let (ok, _, err) = q(&[]);
    assert!(!ok && err.contains("mask encoder") && err.contains("--encoder"), "{err}");
    // The plain descriptors need no encoder.
    let (ok, _, err) = q(&[std::ffi::OsStr::new("--no-ksi")]);
    assert!(ok, "{err}");
    // An encoder that needs the image is refused before any work.
    let img = enc(InputVariant::MaskImageCrop, "img.onnx");
    let (ok, _, err) = run(
        env!("CARGO_BIN_EXE_ksi-map"),
        &[
            &os("build"),
            march.as_os_str(),
            &os("--map"),
            tmp.path().join("m2.sqlite").as_os_str(),
            &os("--encoder"),
            img.as_os_str(),
            &os("--quiet"),
        ],
    );
    assert!(!ok && err.contains("mask-image-crop") && !err.contains("panicked"), "{err}");
}
