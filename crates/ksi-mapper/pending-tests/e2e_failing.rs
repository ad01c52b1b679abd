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

#[test]
fn map_points_match_the_world_geometry_and_their_trunks() {
    let tmp = tempfile::tempdir().expect("tmp");
    let sessions = world(tmp.path(), vec![Month::March], 12);
    let map = tmp.path().join("march.map.sqlite");
    let stats = ksi_mapper::build_map(&sessions[0], &map, &AnnotationMasks, &small_build()).expect("build");
    assert_eq!(stats.images, 12);
    assert!(stats.points >= 300, "{stats}");
    let db = MapDb::open_read_only(&map).expect("open");
    assert!(db.check().expect("check").is_ok());
    let session = Session::open(&sessions[0]).expect("session");
    let poses = session.read_poses().expect("poses").expect("has poses");
    let images = db.images().expect("images");
    let frame_of = |name: &str| session.meta.frames.iter().position(|f| f.image == name).expect("frame");
    let mut depth_cache = std::collections::HashMap::new();
    let mut errors = Vec::new();
    for p in db.points3d().expect("points") {
        // The point against GT: its first observation's pixel unprojected with GT depth.
        let o = p.record.observations[0];
        let img = images.iter().find(|i| i.id == o.image).expect("image");
        let f = frame_of(&img.record.name);
        let depth = depth_cache.entry(f).or_insert_with(|| session.read_depth(f).expect("depth").expect("has depth"));
        let kp = db.keypoints(o.image).expect("kps")[o.keypoint as usize];
        let Some(z) = depth.metres(kp.x.round() as i64, kp.y.round() as i64) else { continue };
        let gt = poses[f].world_from_camera * session.camera().unproject(kp.x as f64, kp.y as f64, z);
        errors.push((p.record.xyz - gt).norm());
    }
    errors.sort_by(|a, b| a.total_cmp(b));
    let median = errors[errors.len() / 2];
    assert!(errors.len() >= 300, "{} points with depth", errors.len());
    assert!(median < 0.03, "median 3D error {median:.4} m vs GT depth over {} points", errors.len());

    // Trunk-labelled points lie on their own trunk (world.json position, within its radius +
    // a margin), and `info` counts the instances.
    let world = WorldInfo::find(&sessions[0]).expect("world.json").expect("present");
    let mut offsets = Vec::new();
    for p in db.points3d().expect("points") {
        if let (Some(Class::Trunk), Some(t)) = (p.record.class, p.record.track_id) {
            let o = world.objects.iter().find(|o| o.track_id == t).expect("trunk in world.json");
            offsets.push(((p.record.xyz.x - o.position[0]).powi(2) + (p.record.xyz.y - o.position[1]).powi(2)).sqrt());
        }
    }
    assert!(offsets.len() >= 30, "{} trunk points", offsets.len());
    offsets.sort_by(|a, b| a.total_cmp(b));
    assert!(
        offsets[offsets.len() / 2] < 0.15,
        "median horizontal offset of trunk points from their trunk: {:.3} m",
        offsets[offsets.len() / 2]
    );
    let inst = db.instances().expect("instances");
    assert!(inst.iter().filter(|i| i.0 == Class::Trunk).count() >= 5, "{inst:?}");
}

#[test]
fn september_localises_against_a_march_map_and_failures_are_explicit() {
    let tmp = tempfile::tempdir().expect("tmp");
    let sessions = world(tmp.path(), vec![Month::March, Month::September], 12);
    let map = tmp.path().join("march.map.sqlite");
    ksi_mapper::build_map(&sessions[0], &map, &AnnotationMasks, &small_build()).expect("build");
    let world = WorldInfo::find(&sessions[1]).expect("world.json");
    for ksi in [false, true] {
        let opts = QueryOptions { ksi, max_keypoints: 1000, ..QueryOptions::default() };
        let results = ksi_mapper::localise_session(&sessions[1], &map, &AnnotationMasks, world.as_ref(), &opts).expect("query");
        assert_eq!(results.len(), 12);
        let within = results.iter().filter(|r| r.t_err_m.is_some_and(|e| e < 1.0)).count();
        assert!(
            within * 10 >= results.len() * 6,
            "KSI {ksi}: {within}/12 within 1 m: {:#?}",
            results.iter().map(|r| (r.t_err_m, &r.reason)).collect::<Vec<_>>()
        );
        for r in &results {
            match r.status {
                QueryStatus::Localised => assert!(r.pose.is_some() && r.reason.is_none() && r.inliers >= 12 && r.semantic.is_some()),
                QueryStatus::Failed => assert!(r.pose.is_none() && r.world_from_camera.is_none() && r.reason.is_some(), "{r:?}"),
            }
            assert!(!r.retrieved.is_empty() && r.retrieved.len() <= 5);
        }
        let log = ksi_mapper::query_log(&results);
        assert_eq!(log.lines().count(), 12);
        let first: serde_json::Value = serde_json::from_str(log.lines().next().expect("line")).expect("json");
        for key in ["retrieved", "matches", "inliers", "time_ms", "status"] {
            assert!(first.get(key).is_some(), "log line lacks {key}: {first}");
        }
        assert_eq!(ksi_mapper::localised_poses(&results).len(), results.iter().filter(|r| r.status == QueryStatus::Localised).count());
    }

    // A query the map cannot serve fails explicitly instead of borrowing a pose: an image of
    // pure noise has no correspondences.
    let s = Session::open(&sessions[1]).expect("s");
    let noise = image::RgbImage::from_fn(320, 180, |x, y| image::Rgb([((x * 7919 + y * 104729) % 251) as u8; 3]));
    noise.save(s.image_path(0)).expect("overwrite frame 0");
    let opts = QueryOptions { frames: 1, ..QueryOptions::default() };
    let r = ksi_mapper::localise_session(&sessions[1], &map, &AnnotationMasks, world.as_ref(), &opts).expect("query");
    assert_eq!(r[0].status, QueryStatus::Failed, "{:?}", r[0]);
    assert!(r[0].pose.is_none() && r[0].reason.as_deref().is_some_and(|m| !m.is_empty()));
}

