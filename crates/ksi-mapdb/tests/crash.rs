//! Crash safety: a writer killed with SIGKILL mid-build leaves a sound map in which every image
//! is complete (all-or-nothing per image), and the build can resume.

mod common;

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use common::*;
use ksi_mapdb::*;

const CHILD_ENV: &str = "KSI_MAPDB_CRASH_CHILD_DB";
const N_KP: usize = 4000;
const DIM: usize = 128;

/// Image `k`'s content: fixed buffers with `k` in the first element, so the child spends its time
/// inside `add_image` (encoding and the transaction), not generating data. About 4 MB per image,
/// more than SQLite's page cache, so pages spill into the WAL before the commit frame is written.
fn content(k: u32, base: &(Vec<Keypoint>, Vec<f32>, Vec<f32>)) -> (Vec<Keypoint>, Descriptors, Descriptors) {
    let (mut kps, mut plain, mut enr) = base.clone();
    kps[0].x = k as f32;
    plain[0] = k as f32;
    enr[0] = -(k as f32);
    (kps, Descriptors::float(DIM, plain).expect("descriptors"), Descriptors::float(DIM, enr).expect("descriptors"))
}

fn base() -> (Vec<Keypoint>, Vec<f32>, Vec<f32>) {
    (keypoints(N_KP, 1), floats(N_KP * DIM, 2), floats(N_KP * DIM, 3))
}

/// Not a test on its own: when the parent re-runs this binary with `CHILD_ENV` set, this writes
/// images into the map until it is killed, skipping those already there (as `--resume` does).
/// It prints `start K` just before and `done K` just after each `add_image`.
#[test]
fn crash_child_writer() {
    let Ok(path) = std::env::var(CHILD_ENV) else {
        return;
    };
    let mut db = MapDb::open(&path).expect("child open");
    let cam = CameraId(1);
    let base = base();
    for k in 0.. {
        let name = format!("images/{k:06}.png");
        if db.has_image(&name).expect("has") {
            continue;
        }
        let (kps, plain, enr) = content(k, &base);
        println!("start {k}");
        db.add_image(&image(&name, cam, k as usize), &kps, &plain, Some(&enr)).expect("child add");
        println!("done {k}");
    }
}

enum Event {
    Start(usize, Instant),
    Done(usize, Instant),
}

#[test]
fn killed_writer_leaves_complete_images_only() {
    let dir = tempfile::tempdir().expect("tmp");
    let path = dir.path().join("crash.map.db");
    {
        let db = MapDb::create(&path, &meta(DIM)).expect("create");
        db.add_camera(&camera()).expect("camera");
    }
    let exe = std::env::current_exe().expect("exe");
    let base = base();
    let rounds = 5;
    let mut killed_inside = 0;
    for round in 0..rounds {
        let mut child = Command::new(&exe)
            .args(["crash_child_writer", "--exact", "--nocapture", "--test-threads=1"])
            .env(CHILD_ENV, &path)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("spawn child");
        let (tx, rx) = mpsc::channel();
        let stdout = child.stdout.take().expect("stdout");
        let reader = std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                let ev = match line.split_once(' ') {
                    Some(("start", k)) => k.parse().map(|k| Event::Start(k, Instant::now())),
                    Some(("done", k)) => k.parse().map(|k| Event::Done(k, Instant::now())),
                    _ => continue,
                };
                if let Ok(ev) = ev
                    && tx.send(ev).is_err()
                {
                    break;
                }
            }
        });
        // Watch three images commit and time them, then kill the child at a fraction of that
        // time after it starts the next one: inside add_image (its transaction), or at the latest
        // just after its commit.
        let mut started: Option<(usize, Instant)> = None;
        let mut took = Vec::new();
        let mut last_started: usize;
        let deadline = Instant::now() + Duration::from_secs(120);
        loop {
            let ev = rx.recv_timeout(deadline.saturating_duration_since(Instant::now())).unwrap_or_else(|_| {
                panic!("the child writer exited or stalled: {:?}", child.try_wait());
            });
            match ev {
                Event::Start(k, t) => {
                    last_started = k;
                    if took.len() >= 3 {
                        let mean = took.iter().sum::<Duration>() / took.len() as u32;
                        let wait = mean.mul_f64((round + 1) as f64 / (rounds + 2) as f64);
                        std::thread::sleep(wait.saturating_sub(t.elapsed()));
                        break;
                    }
                    started = Some((k, t));
                }
                Event::Done(k, t) => {
                    if let Some((s, t0)) = started.take()
                        && s == k
                    {
                        took.push(t - t0);
                    }
                }
            }
        }
        child.kill().expect("kill -9"); // SIGKILL on unix
        let status = child.wait().expect("wait");
        assert!(!status.success(), "the child should have been killed, not finished: {status:?}");
        reader.join().expect("reader");
        let in_flight = last_started;
        let finished = rx.try_iter().any(|ev| matches!(ev, Event::Done(k, _) if k == in_flight));

        let db = MapDb::open(&path).expect("reopen after kill");
        assert_eq!(db_integrity(&path), "ok");
        let report = db.check().expect("check");
        assert!(report.is_ok(), "round {round}: {report}");
        let images = db.images().expect("images");
        for (k, img) in images.iter().enumerate() {
            assert_eq!(img.record.name, format!("images/{k:06}.png"), "images are committed in order, no gaps");
            let (kps, plain, enr) = content(k as u32, &base);
            assert_eq!(kp_bits(&db.keypoints(img.id).expect("kps")), kp_bits(&kps), "image {k}: keypoints complete");
            let p = db.descriptors(img.id, false).expect("plain").expect("plain present");
            assert_eq!(bits(p.as_f32().expect("f32")), bits(plain.as_f32().expect("f32")), "image {k}: plain complete");
            let e = db.descriptors(img.id, true).expect("enr").expect("enriched present");
            assert_eq!(bits(e.as_f32().expect("f32")), bits(enr.as_f32().expect("f32")), "image {k}: enriched complete");
        }
        let present = images.len() > in_flight;
        assert!(images.len() <= in_flight + 1, "nothing beyond the image in flight");
        if finished {
            assert!(present, "round {round}: image {in_flight} reported done but is missing");
        } else if !present {
            killed_inside += 1;
        }
        eprintln!(
            "round {round}: killed during image {in_flight} (add_image returned: {finished}; committed: {present}); {} images",
            images.len()
        );
        db.close().expect("close");
    }
    assert!(killed_inside >= 1, "no kill landed inside add_image in {rounds} rounds");
}

fn db_integrity(path: &std::path::Path) -> String {
    let c = rusqlite::Connection::open(path).expect("raw");
    c.query_row("PRAGMA integrity_check", [], |r| r.get(0)).expect("integrity")
}
