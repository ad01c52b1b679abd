//! One test per map-build stage (`ksi_mapper::stages`): each stage reads its inputs from the map,
//! replaces its output there, and can be re-run; `build_map` with `from` re-runs from a stage.

use std::path::{Path, PathBuf};

use ksi_core::Session;
use ksi_extract::{ExtractOptions, Extractor, FeatureKind};
use ksi_mapdb::{BuildStage, MapDb, MapMeta};
use ksi_mapper::stages::{self, MatchStageOptions};
use ksi_mapper::{AnnotationMasks, BuildOptions, PairOptions, VocabOptions};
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
    ksi_sim::write_world(&cfg, dir, false).expect("world").sessions.remove(0).1
}

/// A map after the extract stage of `frames` frames (1000 SIFT keypoints, KSI on).
fn extracted(dir: &Path, frames: usize) -> (Session, MapDb) {
    let session = Session::open(world(dir, frames)).expect("session");
    let ex = Extractor::new(ExtractOptions::new(FeatureKind::Sift, 1000)).expect("extractor");
    let meta = MapMeta {
        feature_type: "sift".into(),
        descriptor_dim: 128,
        ksi_params: ex.ksi_params(),
        encoder: ex.encoder_identity(),
        tool_version: "test".into(),
        source_session: session.root().display().to_string(),
    };
    let mut db = MapDb::create(dir.join("m.sqlite"), &meta).expect("create");
    let cam = db.add_camera(session.camera()).expect("camera");
    let poses = session.read_poses().expect("poses").expect("present");
    let e = stages::extract(&mut db, &session, &AnnotationMasks, &ex, &poses[..frames], cam, false).expect("extract");
    assert_eq!((e.images, e.resumed), (frames, 0));
    (session, db)
}

#[test]
fn extract_stores_every_frame_with_labels_and_keeps_stored_images() {
    let tmp = tempfile::tempdir().expect("tmp");
    let (session, mut db) = extracted(tmp.path(), 4);
    let images = db.images().expect("images");
    assert_eq!(images.len(), 4);
    let mut labelled = 0;
    for s in &images {
        let n = s.num_keypoints;
        assert!(n > 100, "{n} keypoints");
        assert_eq!(db.descriptors(s.id, true).expect("read").expect("enriched").rows(), n);
        let info = db.keypoint_info(s.id).expect("read").expect("labels stored");
        assert_eq!(info.len(), n);
        labelled += info.iter().filter(|k| k.class.is_some()).count();
    }
    assert!(labelled > 0, "no keypoint lies on an instance");
    // Each image's semantic layout (retrieval without a prior) is stored beside it.
    let layouts = db.place_descriptors("layout").expect("layouts");
    assert_eq!(layouts.len(), 4);
    let (gc, gr) = ksi_mapper::place::LAYOUT_GRID;
    for (_, v) in &layouts {
        assert_eq!(v.len(), ksi_mapper::place::LAYOUT_CLASSES.len() * gc * gr);
        assert!((dot(v, v) - 1.0).abs() < 1e-4, "unit length");
    }
    let a = session.read_annotations(2).expect("read").expect("annotated");
    let own = ksi_mapper::layout_descriptor(&a).expect("layout");
    assert_eq!(layouts[2].1, own, "the stored layout is the frame's");
    // Re-running keeps the stored images (the resume path) and extracts only new frames.
    let ex = Extractor::new(ExtractOptions::new(FeatureKind::Sift, 1000)).expect("extractor");
    let poses = session.read_poses().expect("poses").expect("present");
    let again = stages::extract(&mut db, &session, &AnnotationMasks, &ex, &poses[..4], images[0].record.camera, false).expect("rerun");
    assert_eq!((again.images, again.resumed), (4, 4));
}

#[test]
fn pairs_are_stored_and_replaced() {
    let tmp = tempfile::tempdir().expect("tmp");
    let (_, mut db) = extracted(tmp.path(), 5);
    let n = stages::pairs(&mut db, &PairOptions { k: 1, ..PairOptions::default() }).expect("pairs");
    assert_eq!(db.pairs().expect("read").len(), n);
    assert!(n >= 4, "every image pairs with its neighbour: {n}");
    let wider = stages::pairs(&mut db, &PairOptions { k: 3, ..PairOptions::default() }).expect("pairs");
    assert!(wider > n);
    assert_eq!(db.pairs().expect("read").len(), wider, "re-running replaces the pairs");
}

#[test]
fn match_stage_stores_only_epipolar_consistent_matches() {
    let tmp = tempfile::tempdir().expect("tmp");
    let (session, mut db) = extracted(tmp.path(), 4);
    stages::pairs(&mut db, &PairOptions::default()).expect("pairs");
    let opts = MatchStageOptions::default();
    let (raw, verified) = stages::match_pairs(&mut db, session.camera(), &opts).expect("match");
    assert!(verified > 200 && verified <= raw, "{verified} of {raw}");
    let stored = db.matches().expect("read");
    assert_eq!(stored.len(), db.pairs().expect("pairs").len());
    assert_eq!(stored.iter().map(|m| m.matches.len()).sum::<usize>(), verified);
    // Every stored match is within the threshold of the GT epipolar geometry.
    let images = db.images().expect("images");
    let pose = |id| images.iter().find(|s| s.id == id).expect("image").record.world_from_camera;
    for m in &stored {
        let f = ksi_geom::fundamental_from_poses(session.camera(), &pose(m.image1), session.camera(), &pose(m.image2));
        let (ka, kb) = (db.keypoints(m.image1).expect("kps"), db.keypoints(m.image2).expect("kps"));
        for &(a, b) in &m.matches {
            let p = |k: &ksi_features::Keypoint| nalgebra::Point2::new(k.x as f64, k.y as f64);
            assert!(ksi_geom::sampson_px(&f, &p(&ka[a as usize]), &p(&kb[b as usize])) <= opts.max_epipolar_px);
        }
    }
    // A stricter threshold re-run replaces them: every stored match is inside the narrower band.
    // (It does not give fewer: the band also removes ratio-test competitors, measured 323 at
    // 0.5 px against 260 at 2 px.)
    let strict = MatchStageOptions { max_epipolar_px: 0.5, ..MatchStageOptions::default() };
    let (_, fewer) = stages::match_pairs(&mut db, session.camera(), &strict).expect("rerun");
    assert_ne!(fewer, verified, "the re-run replaced the matches");
    for m in &db.matches().expect("read") {
        let f = ksi_geom::fundamental_from_poses(session.camera(), &pose(m.image1), session.camera(), &pose(m.image2));
        let (ka, kb) = (db.keypoints(m.image1).expect("kps"), db.keypoints(m.image2).expect("kps"));
        for &(a, b) in &m.matches {
            let p = |k: &ksi_features::Keypoint| nalgebra::Point2::new(k.x as f64, k.y as f64);
            assert!(ksi_geom::sampson_px(&f, &p(&ka[a as usize]), &p(&kb[b as usize])) <= 0.5);
        }
    }
    assert_eq!(db.matches().expect("read").iter().map(|m| m.matches.len()).sum::<usize>(), fewer);
}

#[test]
fn tracks_join_matches_across_images_with_one_observation_per_image() {
    let tmp = tempfile::tempdir().expect("tmp");
    let (session, mut db) = extracted(tmp.path(), 4);
    stages::pairs(&mut db, &PairOptions::default()).expect("pairs");
    stages::match_pairs(&mut db, session.camera(), &MatchStageOptions::default()).expect("match");
    let n = stages::tracks(&mut db).expect("tracks");
    let tracks = db.tracks().expect("read");
    assert_eq!(tracks.len(), n);
    assert!(tracks.iter().any(|t| t.len() >= 3), "some track spans three images");
    for t in &tracks {
        let mut imgs: Vec<_> = t.iter().map(|o| o.image).collect();
        imgs.dedup();
        assert_eq!(imgs.len(), t.len(), "one observation per image: {t:?}");
    }
    // Every match's two keypoints end up in the same track (unless dropped as a second
    // observation in one image).
    let of: std::collections::HashMap<_, usize> =
        tracks.iter().enumerate().flat_map(|(k, t)| t.iter().map(move |o| ((o.image, o.keypoint), k))).collect();
    let m = db.matches().expect("matches");
    let of = &of;
    let together = m
        .iter()
        .flat_map(|p| p.matches.iter().map(move |&(a, b)| (of.get(&(p.image1, a)), of.get(&(p.image2, b)))))
        .filter(|(x, y)| x.is_some() && x == y)
        .count();
    let total: usize = m.iter().map(|p| p.matches.len()).sum();
    assert!(together * 10 >= total * 9, "{together} of {total} matches inside one track");
}

#[test]
fn triangulate_stores_labelled_points_and_a_rerun_replaces_them() {
    let tmp = tempfile::tempdir().expect("tmp");
    let (session, mut db) = extracted(tmp.path(), 6);
    stages::pairs(&mut db, &PairOptions::default()).expect("pairs");
    stages::match_pairs(&mut db, session.camera(), &MatchStageOptions::default()).expect("match");
    stages::tracks(&mut db).expect("tracks");
    let opts = ksi_geom::TriangulationOptions::default();
    let so = stages::TriangulateStageOptions { triangulation: opts, ground: None, completion: None, enriched: true, progress: false };
    let s = stages::triangulate(&mut db, session.camera(), &so).expect("triangulate");
    assert!(s.points > 100, "{s:?}");
    assert!(s.per_class.iter().any(|(c, n)| c == "trunk" && *n > 0), "{s:?}");
    assert_eq!(db.points3d().expect("points").len(), s.points);
    assert!(s.mean_reproj_px < opts.max_reproj_px);
    let again = stages::triangulate(&mut db, session.camera(), &so).expect("rerun");
    assert_eq!(again, s, "deterministic");
    assert_eq!(db.points3d().expect("points").len(), s.points, "a re-run replaces, not appends");
    // Completed tracks: longer on average, and a third view is asked of every point.
    let strict = ksi_geom::TriangulationOptions { min_views: 3, ..opts };
    let plain3 =
        stages::triangulate(&mut db, session.camera(), &stages::TriangulateStageOptions { triangulation: strict, ..so }).expect("3 views");
    let completed =
        stages::TriangulateStageOptions { triangulation: strict, completion: Some(ksi_mapper::CompletionOptions::default()), ..so };
    let done3 = stages::triangulate(&mut db, session.camera(), &completed).expect("completed");
    assert!(done3.points > plain3.points, "completion keeps more three-view points: {} vs {}", done3.points, plain3.points);
    assert!(db.points3d().expect("points").iter().all(|p| p.record.observations.len() >= 3));
    assert_eq!(stages::triangulate(&mut db, session.camera(), &completed).expect("again"), done3, "deterministic");
    assert!(db.check().expect("check").is_ok(), "no keypoint in two points");
    assert!(db.check().expect("check").is_ok());
}

#[test]
fn vocabulary_retrieves_each_image_by_its_own_descriptors() {
    let tmp = tempfile::tempdir().expect("tmp");
    let (_, mut db) = extracted(tmp.path(), 4);
    stages::vocabulary(&mut db, &VocabOptions { k: 32, ..VocabOptions::default() }).expect("vocabulary");
    let vocab = db.vocabulary().expect("read").expect("stored");
    assert_eq!(vocab.k, 32);
    let globals = db.global_descriptors().expect("globals");
    assert_eq!(globals.len(), 4);
    for (id, g) in &globals {
        let own = db.descriptors(*id, false).expect("read").expect("plain");
        let q = ksi_mapper::global_descriptor(&vocab, &own);
        let best = globals.iter().max_by(|a, b| dot(&a.1, &q).total_cmp(&dot(&b.1, &q))).expect("some");
        assert_eq!(best.0, *id, "image {id} retrieves itself ({:.3})", dot(g, &q));
    }
    // VLAD over the same words: k x dim values per image, and each image retrieves itself.
    let vlads = db.place_descriptors("vlad").expect("vlads");
    assert_eq!(vlads.len(), 4);
    for (id, v) in &vlads {
        assert_eq!(v.len(), vocab.k * vocab.dim);
        let q = ksi_mapper::vlad(&vocab, &db.descriptors(*id, false).expect("read").expect("plain"));
        let best = vlads.iter().max_by(|a, b| dot(&a.1, &q).total_cmp(&dot(&b.1, &q))).expect("some");
        assert_eq!(best.0, *id, "image {id} retrieves itself by VLAD");
    }
    // A descriptor of an unknown kind or for a missing image is refused by name.
    let e = db.set_place_descriptor(ksi_mapdb::ImageId(999), "vlad", &[1.0]).expect_err("no such image").to_string();
    assert!(e.contains("image 999"), "{e}");
    let e = db.set_place_descriptor(vlads[0].0, "netvlad", &[1.0]).expect_err("unknown kind").to_string();
    assert!(e.contains("netvlad"), "{e}");
}

fn dot(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[test]
fn build_from_a_stage_reruns_it_and_the_later_ones_only() {
    let tmp = tempfile::tempdir().expect("tmp");
    let session = world(tmp.path(), 6);
    let map = tmp.path().join("m.sqlite");
    let opts = BuildOptions { max_keypoints: 800, ..BuildOptions::default() };
    let first = ksi_mapper::build_map(&session, &map, &AnnotationMasks, &opts).expect("build");
    let names: Vec<&str> = first.stages.iter().map(|s| s.0.as_str()).collect();
    assert_eq!(names, ["extract", "pairs", "match", "tracks", "triangulate", "vocabulary"]);
    // Re-run from match with a stricter epipolar threshold: other verified matches, same images.
    let strict = BuildOptions { from: Some(BuildStage::Match), max_epipolar_px: 0.5, ..opts.clone() };
    let second = ksi_mapper::build_map(&session, &map, &AnnotationMasks, &strict).expect("from match");
    let names: Vec<&str> = second.stages.iter().map(|s| s.0.as_str()).collect();
    assert_eq!(names, ["match", "tracks", "triangulate", "vocabulary"]);
    assert_eq!((second.images, second.keypoints, second.pairs), (first.images, first.keypoints, first.pairs));
    assert_ne!(second.verified_matches, first.verified_matches, "the match stage ran again with the new threshold");
    let db = MapDb::open_read_only(&map).expect("open");
    assert!(db.build_record().expect("record").expect("present").is_complete());
    assert!(db.check().expect("check").is_ok());
    drop(db);
    // Different extraction options are refused, naming the map.
    let other = BuildOptions { from: Some(BuildStage::Match), max_keypoints: 500, ..opts.clone() };
    let e = ksi_mapper::build_map(&session, &map, &AnnotationMasks, &other).expect_err("other options");
    assert!(e.to_string().contains("m.sqlite"), "{e}");
    // --from on a missing map is an error.
    let e = ksi_mapper::build_map(&session, &tmp.path().join("none.sqlite"), &AnnotationMasks, &strict).expect_err("missing");
    assert!(e.to_string().contains("does not exist"), "{e}");
}

#[test]
fn a_session_of_mixed_image_sizes_is_refused_by_the_map_build_and_the_localiser() {
    let tmp = tempfile::tempdir().expect("tmp");
    let dir = world(tmp.path(), 3);
    let mut s = Session::open(&dir).expect("session");
    s.meta.set_frame_size(1, 160, 90);
    s.save().expect("save");
    let err = ksi_mapper::build_map(
        &dir,
        &tmp.path().join("x.sqlite"),
        &AnnotationMasks,
        &BuildOptions { progress: false, ..Default::default() },
    )
    .expect_err("mixed sizes");
    assert!(err.to_string().contains("frame 1") && err.to_string().contains("annotation and export only"), "{err}");
    let err =
        ksi_mapper::localise_session(&dir, &tmp.path().join("x.sqlite"), &AnnotationMasks, &Default::default()).expect_err("mixed sizes");
    assert!(err.to_string().contains("annotation and export only"), "{err}");
}
