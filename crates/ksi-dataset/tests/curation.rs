//! Scene-level splits and near-duplicate detection on a small synthetic world (the stats chart is
//! ksi-eval's, tested there).

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ksi_core::Session;
use ksi_dataset::*;

struct World {
    _dir: tempfile::TempDir,
    march: PathBuf,
    september: PathBuf,
    /// A copy of March without poses, frame 1's image replaced by frame 0's.
    no_poses: PathBuf,
}

fn world() -> &'static World {
    static W: OnceLock<World> = OnceLock::new();
    W.get_or_init(|| {
        let dir = tempfile::tempdir().expect("tmp");
        let cfg = ksi_sim::SimConfig { width: 128, height: 72, depth: false, ..ksi_sim::SimConfig::quick() };
        ksi_sim::write_world(&cfg, dir.path(), false).expect("sim");
        let march = dir.path().join("march");
        let no_poses = dir.path().join("march-noposes");
        copy_dir(&march, &no_poses);
        std::fs::remove_file(no_poses.join("poses.tum")).expect("rm poses");
        let mut s = Session::open(&no_poses).expect("open copy");
        s.meta.name = "march-noposes".into();
        s.save().expect("save");
        std::fs::copy(s.image_path(0), s.image_path(1)).expect("dup image");
        World { march, september: dir.path().join("september"), no_poses, _dir: dir }
    })
}

fn copy_dir(src: &Path, dst: &Path) {
    std::fs::create_dir_all(dst).expect("mkdir");
    for e in std::fs::read_dir(src).expect("read_dir") {
        let p = e.expect("entry").path();
        let d = dst.join(p.file_name().expect("name"));
        if p.is_dir() { copy_dir(&p, &d) } else { std::fs::copy(&p, &d).map(|_| ()).expect("copy") }
    }
}

fn sessions(w: &World) -> Vec<&Path> {
    vec![w.march.as_path(), w.september.as_path(), w.no_poses.as_path()]
}

#[test]
fn scenes_are_ground_cells_and_never_straddle_splits() {
    let w = world();
    let opts = SplitOptions::default();
    let plan = split(&sessions(w), &opts).expect("split");
    eprintln!("{plan}");
    // Every frame in exactly one scene; a pose scene is one ground cell; a run scene is short.
    let mut seen = HashSet::new();
    for sc in &plan.scenes {
        for f in &sc.frames {
            assert!(seen.insert((f.session.clone(), f.stem.clone())), "frame {} in two scenes", f.stem);
            if sc.by_pose {
                let p = f.position.expect("pose scene frames have positions");
                let cell = format!("cell:{}:{}", (p[0] / opts.scene_size_m).floor() as i64, (p[1] / opts.scene_size_m).floor() as i64);
                assert_eq!(cell, sc.key);
            }
        }
        if !sc.by_pose {
            assert!(sc.frames.len() <= opts.scene_frames);
        }
    }
    let total: usize = sessions(w).iter().map(|p| Session::open(p).expect("open").len()).sum();
    assert_eq!(seen.len(), total);
    assert!(plan.scenes.iter().any(|s| s.by_pose) && plan.scenes.iter().any(|s| !s.by_pose));
    // Exporting with the plan's rule puts every scene's kept frames in its split folder.
    let tmp = tempfile::tempdir().expect("tmp");
    let out = tmp.path().join("yolo");
    export_yolo(&[&w.march], &out, &ExportOptions::default(), &plan.rule()).expect("export");
    let mut where_: HashMap<String, &str> = HashMap::new();
    for sp in ["train", "val", "test"] {
        for e in std::fs::read_dir(out.join("labels").join(sp)).expect("labels") {
            let name = e.expect("e").path().file_stem().expect("stem").to_string_lossy().into_owned();
            where_.insert(name, sp);
        }
    }
    for sc in &plan.scenes {
        for f in sc.frames.iter().filter(|f| f.session == "march") {
            let got = where_.get(&format!("march_{}", f.stem)).copied();
            if f.buffer {
                assert_eq!(got, None, "buffer frame {} exported", f.stem);
            } else if let Some(sp) = got {
                assert_eq!(sp, sc.split.name());
            }
        }
    }
}

#[test]
fn same_seed_same_plan_and_json_round_trip() {
    let w = world();
    let opts = SplitOptions { seed: 42, ..SplitOptions::default() };
    let a = split(&sessions(w), &opts).expect("a");
    let b = split(&sessions(w), &opts).expect("b");
    assert_eq!(a, b);
    let tmp = tempfile::tempdir().expect("tmp");
    let p = tmp.path().join("plan.json");
    a.write(&p).expect("write");
    assert_eq!(SplitPlan::read(&p).expect("read"), a);
    let cmd_opts = SplitOptions { seed: 42, ratios: [0.6, 0.2, 0.2], ..SplitOptions::default() };
    let text = split_cmd(std::slice::from_ref(&w.march), &tmp.path().join("cmd.json"), &cmd_opts).expect("cmd");
    assert!(text.contains("march: train"), "{text}");
    // Different seeds give some different assignment (over a few seeds).
    let differs = (0..8u64).any(|s| split(&sessions(w), &SplitOptions { seed: s, ..opts.clone() }).expect("s").scenes != a.scenes);
    assert!(differs);
}

#[test]
fn ratios_within_one_scene() {
    let w = world();
    for by in [SplitBy::Scene, SplitBy::Sequence] {
        for (seed, ratios, size) in [(0, [0.7, 0.2, 0.1], 5.0), (3, [0.5, 0.5, 0.0], 2.0), (9, [0.6, 0.2, 0.2], 3.0)] {
            let opts = SplitOptions { seed, ratios, by, scene_size_m: size, scene_frames: 3, ..SplitOptions::default() };
            let plan = split(&sessions(w), &opts).expect("split");
            let n: usize = plan.assigned.iter().sum();
            let max = plan.max_scene_frames();
            for k in 0..3 {
                let target = plan.ratios[k] * n as f64;
                assert!(
                    (plan.assigned[k] as f64 - target).abs() <= max as f64 + 1e-9,
                    "{by:?}: {:?} vs {:?} (scene {max})",
                    plan.assigned,
                    plan.ratios
                );
            }
        }
    }
    // By month: every month entirely in one split.
    let plan = split(&sessions(w), &SplitOptions { by: SplitBy::Month, ..SplitOptions::default() }).expect("month");
    for c in plan.counts.values() {
        assert_eq!(c.iter().filter(|&&x| x > 0).count(), 1, "{c:?}");
    }
    assert!(split(&sessions(w), &SplitOptions { ratios: [0.0, 0.0, 0.0], ..SplitOptions::default() }).is_err());
}

#[test]
fn near_duplicates_by_hash_and_pose() {
    let w = world();
    let pairs = near_duplicates(&sessions(w), &NearDupOptions::default()).expect("dups");
    for (a, b, r) in &pairs {
        eprintln!("{a} {b} {r}");
    }
    // The two identical images are flagged by hash.
    assert!(
        pairs
            .iter()
            .any(|(a, b, r)| a.session == "march-noposes" && (a.index, b.index) == (0, 1) && matches!(r, DupReason::Hash { bits: 0 }))
    );
    // No pose pair 6 frames (6 m) apart.
    assert!(!pairs.iter().any(|(a, b, _)| a.session == b.session && b.index.abs_diff(a.index) == 6));
    // Hashes of distinct frames 6 m apart differ by more than the threshold.
    let s = Session::open(&w.march).expect("open");
    let th = NearDupOptions::default().hash_threshold;
    for i in 0..s.len().saturating_sub(6) {
        let (h0, h1) = (dhash(&s.read_image(i).expect("i")), dhash(&s.read_image(i + 6).expect("j")));
        assert!((h0 ^ h1).count_ones() > th, "frames {i} and {} hash alike", i + 6);
    }
    // Pose duplicates: a huge distance and angle tolerance flags everything within a session.
    let loose = NearDupOptions { max_distance_m: 1e9, max_angle_deg: 180.0, hash_threshold: 0 };
    let n = s.len();
    let p = near_duplicates(&[&w.march], &loose).expect("loose");
    assert_eq!(p.len(), n * (n - 1) / 2);
    assert!(dups_cmd(std::slice::from_ref(&w.no_poses)).expect("cmd").contains("image hash: 0 of 64"));
}
