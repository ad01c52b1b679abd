//! End-to-end checks of the synthetic vineyard: the tests generate small worlds and read them
//! back through the session format, so they fail if the sim's geometry, poses, masks or depth
//! disagree with each other.
#![allow(clippy::needless_range_loop)] // indices address several parallel arrays

use std::collections::HashMap;
use std::path::Path;

use ksi_core::{Class, Session};
use ksi_sim::{Month, SimConfig, World};
use nalgebra::{Point3, Vector3};

fn quick(months: Vec<Month>, frames: usize) -> SimConfig {
    SimConfig { months, max_frames: frames, ..SimConfig::quick() }
}

#[test]
fn poses_follow_the_loop() {
    let cfg = SimConfig::default();
    for month in [Month::March, Month::September] {
        let frames = ksi_sim::path::month_path(&cfg, month);
        let (x1, x2) = (cfg.row_spacing * 0.5, cfg.row_spacing * 1.5);
        // Alley 1 forward, turn, alley 2 back, turn, alley 1 forward again.
        let mut seq: Vec<u8> = frames.iter().map(|f| f.alley).collect();
        seq.dedup();
        assert_eq!(seq, vec![1, 0, 2, 0, 1], "{month}: {seq:?}");
        let mut length = 0.0;
        for (k, f) in frames.iter().enumerate() {
            let c = f.world_from_camera.translation.vector;
            let fwd = f.world_from_camera.rotation * Vector3::z();
            assert!((c.z - cfg.camera_height).abs() < 0.03, "camera height {}", c.z);
            match f.alley {
                1 => {
                    assert!((c.x - x1).abs() < 0.5, "alley 1 x {}", c.x);
                    assert!(fwd.y > 0.9, "alley 1 camera looks along +y: {fwd:?}");
                }
                2 => {
                    assert!((c.x - x2).abs() < 0.5, "alley 2 x {}", c.x);
                    assert!(fwd.y < -0.9, "alley 2 camera looks along -y: {fwd:?}");
                }
                _ => assert!(c.y > cfg.row_length || c.y < 0.0, "turns happen in the headlands, y {}", c.y),
            }
            if k > 0 {
                let d = (f.world_from_base.translation.vector - frames[k - 1].world_from_base.translation.vector).norm();
                assert!(d > 0.4 && d < 0.6, "frame spacing {d}");
                length += d;
                assert!(f.timestamp > frames[k - 1].timestamp);
            }
        }
        assert!((140.0..=160.0).contains(&length), "loop length {length}");
    }
    // No later month repeats a March viewpoint exactly.
    let march = ksi_sim::path::month_path(&cfg, Month::March);
    let sept = ksi_sim::path::month_path(&cfg, Month::September);
    let closest = sept
        .iter()
        .map(|s| {
            march
                .iter()
                .map(|m| (s.world_from_camera.translation.vector - m.world_from_camera.translation.vector).norm())
                .fold(f64::INFINITY, f64::min)
        })
        .fold(f64::INFINITY, f64::min);
    assert!(closest > 1e-3, "a September frame repeats a March position ({closest} m)");
}

/// Projects every vertex of every trunk; where the point is visible (depth agrees), it must land
/// on that trunk's mask. Also checks that depth equals the ground-plane intersection on ground.
#[test]
fn trunk_points_project_into_their_masks_and_depth_agrees() {
    let dir = tempfile::tempdir().expect("tmp");
    let cfg = quick(vec![Month::March, Month::June], 4);
    ksi_sim::write_world(&cfg, dir.path(), false).expect("sim");
    // The world can be rebuilt from the sim.toml written next to the sessions.
    let text = std::fs::read_to_string(dir.path().join("sim.toml")).expect("sim.toml");
    let cfg2 = SimConfig::from_toml(&text).expect("toml");
    assert_eq!(cfg2, cfg);
    let world = World::build(&cfg2);
    for month in ["march", "june"] {
        let s = Session::open(dir.path().join(month)).expect("open");
        s.validate_files().expect("valid");
        let poses = s.read_poses().expect("poses").expect("has poses");
        let cam = s.camera().clone();
        let (mut tested, mut inside, mut ground_checked) = (0usize, 0usize, 0usize);
        for i in 0..s.len() {
            let ann = s.read_annotations(i).expect("ann").expect("has annotations");
            let depth = s.read_depth(i).expect("depth").expect("has depth");
            let masks: HashMap<u64, ksi_core::Mask> =
                ann.instances.iter().map(|inst| (inst.track_id.expect("track"), inst.mask(cam.width, cam.height).expect("mask"))).collect();
            let cam_from_world = poses[i].world_from_camera.inverse();
            for obj in world.objects.iter().filter(|o| o.class == Some(Class::Trunk)) {
                for p in &obj.mesh.pos {
                    let pc = cam_from_world * Point3::new(p.x as f64, p.y as f64, p.z as f64);
                    let Some(px) = cam.project(&pc) else { continue };
                    let (col, row) = (px.x.round() as i64, px.y.round() as i64);
                    let Some(z) = depth.metres(col, row) else { continue };
                    if (z - pc.z).abs() > 0.01 || pc.z > 20.0 {
                        continue; // occluded (or too far for a meaningful pixel test)
                    }
                    tested += 1;
                    let m = &masks.get(&obj.track_id);
                    let hit = m.is_some_and(|m| (-1..=1).any(|dy| (-1..=1).any(|dx| m.get(col + dx, row + dy))));
                    inside += hit as usize;
                }
            }
            // Ground pixels: depth is the ray / z=0 plane intersection.
            let raster = ann.index_raster().expect("raster");
            let wfc = poses[i].world_from_camera;
            for row in ((cam.height / 2 + 20)..cam.height).step_by(17) {
                for col in (0..cam.width).step_by(23) {
                    if raster[(row * cam.width + col) as usize] != 0 {
                        continue;
                    }
                    let Some(z) = depth.metres(col as i64, row as i64) else { continue };
                    let ray = wfc.rotation * cam.ray(col as f64, row as f64);
                    let c = wfc.translation.vector;
                    if ray.z >= 0.0 {
                        continue;
                    }
                    let t = -c.z / ray.z;
                    let p = c + ray * z;
                    // Either the ground (z = 0 at depth t) or something standing on it in front.
                    if (z - t).abs() < 0.005 + 0.0006 * t {
                        ground_checked += 1;
                    } else {
                        assert!(z < t && p.z > -0.01, "{month} frame {i} ({col},{row}): depth {z} behind the ground {t}");
                    }
                }
            }
        }
        assert!(tested > 500, "{month}: only {tested} visible trunk points");
        let share = inside as f64 / tested as f64;
        assert!(share > 0.98, "{month}: {inside}/{tested} visible trunk points land in their masks");
        assert!(ground_checked > 100, "{month}: {ground_checked} ground pixels matched the plane");
    }
}

fn dir_bytes(root: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).expect("ls") {
            let p = e.expect("entry").path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push((p.strip_prefix(root).expect("prefix").display().to_string(), std::fs::read(&p).expect("read")));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn same_seed_gives_identical_bytes() {
    let (a, b, c) = (tempfile::tempdir().expect("a"), tempfile::tempdir().expect("b"), tempfile::tempdir().expect("c"));
    let cfg = SimConfig { mcap: true, ..quick(vec![Month::May], 2) };
    ksi_sim::write_world(&cfg, a.path(), false).expect("a");
    ksi_sim::write_world(&cfg, b.path(), false).expect("b");
    let (fa, fb) = (dir_bytes(a.path()), dir_bytes(b.path()));
    assert!(fa.len() >= 8, "{} files", fa.len());
    assert_eq!(fa.iter().map(|f| &f.0).collect::<Vec<_>>(), fb.iter().map(|f| &f.0).collect::<Vec<_>>());
    for (x, y) in fa.iter().zip(&fb) {
        assert!(x.1 == y.1, "{} differs between two runs with the same seed", x.0);
    }
    ksi_sim::write_world(&SimConfig { seed: cfg.seed + 1, ..cfg }, c.path(), false).expect("c");
    let fc = dir_bytes(c.path());
    let img = |f: &[(String, Vec<u8>)]| f.iter().find(|x| x.0.ends_with("images/000000.png")).map(|x| x.1.clone());
    assert_ne!(img(&fa), img(&fc), "a different seed gives a different world");
}

#[test]
fn mcap_recording_matches_the_session() {
    let dir = tempfile::tempdir().expect("tmp");
    let cfg = SimConfig { mcap: true, ..quick(vec![Month::April], 3) };
    ksi_sim::write_world(&cfg, dir.path(), false).expect("sim");
    let summary = ksi_record::summarize(&dir.path().join("april.mcap")).expect("mcap");
    let s = Session::open(dir.path().join("april")).expect("session");
    for topic in [
        ksi_record::session_writer::topics::COLOR_RAW,
        ksi_record::session_writer::topics::COLOR_INFO,
        ksi_record::session_writer::topics::DEPTH_RAW,
        ksi_record::session_writer::topics::ODOMETRY_FUSED,
        ksi_record::session_writer::topics::WHEEL_ODOMETRY,
        ksi_record::session_writer::topics::TF,
    ] {
        let ch = summary.channel(topic).unwrap_or_else(|| panic!("no channel {topic}"));
        assert_eq!(ch.message_count as usize, s.len(), "{topic}");
    }
    // A robot-like recording: no ground-truth pose topic, and one GNSS fix per line of gnss.csv
    // (dropouts have none).
    assert!(summary.channel(ksi_record::session_writer::topics::ODOMETRY_GT).is_none(), "GT must stay out of the recording");
    let fixes = s.read_gnss().expect("gnss").expect("gnss.csv");
    let gps = summary.channel(ksi_record::session_writer::topics::GPS_FIX).expect("gps channel");
    assert_eq!(gps.message_count as usize, fixes.len());
}

#[test]
fn classes_and_months_look_right() {
    let dir = tempfile::tempdir().expect("tmp");
    let cfg = quick(vec![Month::March, Month::September], 3);
    ksi_sim::write_world(&cfg, dir.path(), false).expect("sim");
    let green = |p: &[u8]| p[1] as i32 > p[0] as i32 + 8 && p[1] as i32 > p[2] as i32 + 8;
    let mut share = Vec::new();
    for m in ["march", "september"] {
        let s = Session::open(dir.path().join(m)).expect("open");
        let img = s.read_image(0).expect("img");
        let n = img.pixels().filter(|p| green(&p.0)).count();
        share.push(n as f64 / (img.width() * img.height()) as f64);
        let ann = s.read_annotations(0).expect("ann").expect("some");
        assert!(ann.instances.iter().any(|i| i.class == Class::Trunk), "{m}: no trunk instance");
        assert!(ann.instances.iter().any(|i| i.class == Class::Pole), "{m}: no pole instance");
        assert!(ann.instances.iter().any(|i| i.class == Class::Pipe), "{m}: no pipe instance");
    }
    assert!(share[1] > share[0] + 0.1, "September must be much greener than March: {share:?}");
}
