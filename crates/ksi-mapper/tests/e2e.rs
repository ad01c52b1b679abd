//! End-to-end tests of the mapper and localiser on small synthetic worlds that each test
//! generates: map points agree with the world geometry (GT depth) and carry the right trunk;
//! September localises against a March map and failures are explicit; a build killed with
//! SIGKILL (in a child process) resumes into a sound map; corrupt and old-version maps give
//! clear errors.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use ksi_core::{Class, Session};
use ksi_mapdb::MapDb;
use ksi_mapper::world::WorldInfo;
use ksi_mapper::{AnnotationMasks, BuildOptions, QueryOptions, QueryStatus};
use ksi_sim::{Month, SimConfig};

/// A small world: 320x180, frames 0.5 m apart along the first alley.
fn world(dir: &Path, months: Vec<Month>, frames: usize) -> Vec<PathBuf> {
    let cfg = SimConfig {
        months,
        width: 320,
        height: 180,
        loop_length: 24.0,
        frame_spacing: 0.5,
        max_frames: frames,
        mcap: false,
        ..SimConfig::default()
    };
    let s = ksi_sim::write_world(&cfg, dir, false).expect("world");
    s.sessions.into_iter().map(|(_, d, _)| d).collect()
}

fn small_build() -> BuildOptions {
    BuildOptions { max_keypoints: 1000, ..BuildOptions::default() }
}

fn map_count(path: &Path) -> usize {
    MapDb::open_read_only(path).map(|db| db.images().map(|i| i.len()).unwrap_or(0)).unwrap_or(0)
}

/// Not a test on its own: when `KSI_MAPPER_CHILD_BUILD` names a session, builds its map into
/// `KSI_MAPPER_CHILD_MAP` (the parent kills this process mid-build).
#[test]
fn child_build() {
    let (Ok(session), Ok(map)) = (std::env::var("KSI_MAPPER_CHILD_BUILD"), std::env::var("KSI_MAPPER_CHILD_MAP")) else {
        return;
    };
    let resume = std::env::var("KSI_MAPPER_CHILD_RESUME").is_ok();
    ksi_mapper::build_map(Path::new(&session), Path::new(&map), &AnnotationMasks, &BuildOptions { resume, ..small_build() })
        .expect("child build");
}

#[test]
fn a_killed_build_resumes_and_the_map_checks() {
    let tmp = tempfile::tempdir().expect("tmp");
    let sessions = world(tmp.path(), vec![Month::March], 16);
    let map = tmp.path().join("m.sqlite");
    let exe = std::env::current_exe().expect("exe");
    let mut child = Command::new(&exe)
        .args(["--exact", "child_build", "--nocapture"])
        .env("KSI_MAPPER_CHILD_BUILD", &sessions[0])
        .env("KSI_MAPPER_CHILD_MAP", &map)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn");
    let t = std::time::Instant::now();
    let mut killed_at = None;
    while t.elapsed().as_secs() < 60 {
        if let Some(st) = child.try_wait().expect("wait") {
            panic!("the build finished ({st:?}) before it could be killed");
        }
        let n = map_count(&map);
        if n >= 3 {
            child.kill().expect("kill -9"); // SIGKILL on unix
            child.wait().expect("reap");
            killed_at = Some(n);
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let killed_at = killed_at.expect("the build never committed 3 images");
    let partial = map_count(&map);
    assert!(partial >= killed_at && partial < 16, "killed with {partial} of 16 images");
    // The interrupted map is sound, says it is unfinished, and the localiser refuses it.
    {
        let db = MapDb::open_read_only(&map).expect("open after kill");
        let report = db.check().expect("check");
        assert!(report.is_ok(), "{report}");
        assert_eq!(db.metadata("build_state").expect("state").as_deref(), Some("features"));
    }
    let e = ksi_mapper::localise_session(&sessions[0], &map, &AnnotationMasks, None, &QueryOptions::default()).expect_err("unfinished");
    assert!(e.to_string().contains("--resume"), "{e}");
    // Without resume the existing file is refused.
    let e = ksi_mapper::build_map(&sessions[0], &map, &AnnotationMasks, &small_build()).expect_err("exists");
    assert!(e.to_string().contains("--resume"), "{e}");
    // Different options are refused too.
    let other = BuildOptions { resume: true, max_keypoints: 500, ..small_build() };
    let e = ksi_mapper::build_map(&sessions[0], &map, &AnnotationMasks, &other).expect_err("other options");
    assert!(e.to_string().contains("same options"), "{e}");
    let stats =
        ksi_mapper::build_map(&sessions[0], &map, &AnnotationMasks, &BuildOptions { resume: true, ..small_build() }).expect("resume");
    assert_eq!((stats.images, stats.resumed_images), (16, partial));
    let db = MapDb::open_read_only(&map).expect("open");
    let report = db.check().expect("check");
    assert!(report.is_ok(), "{report}");
    assert_eq!(db.images().expect("images").len(), 16);
    assert!(db.info().expect("info").points > 100);
    assert_eq!(db.metadata("build_state").expect("state").as_deref(), Some("complete"));
}

#[test]
fn corrupt_and_old_version_maps_give_clear_errors() {
    let tmp = tempfile::tempdir().expect("tmp");
    let sessions = world(tmp.path(), vec![Month::March], 4);
    let map = tmp.path().join("m.sqlite");
    ksi_mapper::build_map(&sessions[0], &map, &AnnotationMasks, &small_build()).expect("build");
    let loc = |m: &Path| {
        ksi_mapper::localise_session(&sessions[0], m, &AnnotationMasks, None, &QueryOptions::default()).expect_err("bad map").to_string()
    };
    // Not a database at all.
    let junk = tmp.path().join("junk.sqlite");
    std::fs::write(&junk, b"definitely not sqlite, just some bytes here").expect("w");
    let e = loc(&junk);
    assert!(e.contains("junk.sqlite") && e.contains("not a KSI map database"), "{e}");
    // A schema-version-1 map (user_version is the big-endian u32 at byte 60 of the header).
    let mut bytes = std::fs::read(&map).expect("read");
    let old = tmp.path().join("old.sqlite");
    bytes[60..64].copy_from_slice(&1u32.to_be_bytes());
    std::fs::write(&old, &bytes).expect("w");
    let e = loc(&old);
    assert!(e.contains("old.sqlite") && e.contains("schema version 1") && e.contains("rebuild"), "{e}");
    // A truncated map: the error names the file and says it is damaged.
    let bytes = std::fs::read(&map).expect("read");
    let cut = tmp.path().join("cut.sqlite");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).expect("w");
    let e = loc(&cut);
    assert!(e.contains("cut.sqlite") && (e.contains("corrupt") || e.contains("malformed")), "{e}");
}
