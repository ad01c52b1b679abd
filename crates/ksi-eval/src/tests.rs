//! Hand-built checks of the scoring and end-to-end runs on a small synthetic world.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ksi_core::image_io::DepthImage;
use ksi_core::{Camera, Pose, Session};
use ksi_features::Keypoint;
use ksi_semantic::RandomProjectionConfig;
use nalgebra::{Isometry3, Translation3, UnitQuaternion};

use super::*;

fn kp(x: f32, y: f32) -> Keypoint {
    Keypoint { x, y, size: 4.0, angle: 0.0, response: 1.0 }
}

fn translation(x: f64, y: f64, z: f64) -> Pose {
    Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::identity())
}

/// 100 x 80 camera, f = 50, depth 2 m everywhere except pixel (10, 10). Camera B sits 0.5 m to
/// the right of A, so a point seen by A at u appears in B at u - 50 * 0.5 / 2 = u - 12.5.
fn tiny_geometry() -> (Camera, DepthImage) {
    let cam = Camera::pinhole(100, 80, 50.0, 50.0, 50.0, 40.0);
    let mut depth = DepthImage { width: 100, height: 80, mm: vec![2000; 100 * 80] };
    depth.mm[10 * 100 + 10] = 0;
    (cam, depth)
}

#[test]
fn scoring_on_a_hand_built_pair() {
    let (cam, depth) = tiny_geometry();
    let (pa, pb) = (translation(0.0, 0.0, 0.0), translation(0.5, 0.0, 0.0));
    let g = PairGeometry { camera: &cam, depth_a: &depth, world_from_camera_a: &pa, world_from_camera_b: &pb };
    let ka = [kp(30.0, 20.0), kp(60.0, 40.0), kp(70.0, 60.0), kp(10.0, 10.0), kp(80.0, 70.0)];
    // Correct, correct, 5 px off, anywhere (no depth in A), correct.
    let kb = [kp(17.5, 20.0), kp(47.5, 40.0), kp(62.5, 60.0), kp(0.0, 0.0), kp(67.5, 70.0)];
    // A: instance 0 = track 7, 1 = track 8, 2 = untracked. B: 0 = track 7, 1 = track 9.
    let (ia, ta) = ([Some(0), Some(1), None, Some(0), Some(2)], [Some(7), Some(8), None]);
    let (ib, tb) = ([Some(0), Some(1), Some(0), None, Some(0)], [Some(7), Some(9)]);
    let a = Side { keypoints: &ka, instance: &ia, tracks: &ta };
    let b = Side { keypoints: &kb, instance: &ib, tracks: &tb };
    let pairs = [(0, 0), (1, 1), (2, 2), (3, 3), (4, 4)];
    let c = score_matches(&a, &b, &pairs, Some(&g), 3.0);
    assert_eq!((c.pairs, c.matches), (1, 5));
    // Domains: (0,0), (1,1), (4,4) sem-sem; (2,2) bg-sem; (3,3) sem-bg.
    assert_eq!((c.sem_sem, c.sem_bg, c.bg_sem, c.bg_bg), (3, 1, 1, 0));
    // (a): (4,4) has an untracked instance and is not scored; (0,0) same track, (1,1) not.
    assert_eq!((c.sem_sem_tracked, c.sem_sem_same_track), (2, 1));
    assert_eq!(c.instance_accuracy(), Some(0.5));
    // (a'): every match whose A keypoint is on a tracked instance: (0,0), (1,1) and (3,3) (its
    // B keypoint is on background, which counts as wrong); (4,4) is untracked in A.
    assert_eq!(c.first_tracked, 3);
    assert_eq!(c.instance_accuracy_first(), Some(1.0 / 3.0));
    // (b): (3,3) has no depth; (0,0), (1,1), (4,4) within 3 px; (2,2) 5 px off.
    assert_eq!((c.with_depth, c.without_depth, c.precise), (4, 1, 3));
    assert_eq!(c.precision(), Some(0.75));
    assert_eq!((c.sem_sem_with_depth, c.sem_sem_precise), (3, 3));
    let e = reprojection_error(&g, &ka[2], &kb[2]).expect("depth");
    assert!((e - 5.0).abs() < 1e-4, "{e}");
    assert!(reprojection_error(&g, &ka[0], &kb[0]).expect("depth") < 1e-4);
    assert_eq!(reprojection_error(&g, &ka[3], &kb[3]), None);
    // Camera B 3 m ahead: the point (z = 2) is behind it, which counts as wrong, not excluded.
    let ahead = translation(0.0, 0.0, 3.0);
    let g2 = PairGeometry { world_from_camera_b: &ahead, ..g };
    assert_eq!(reprojection_error(&g2, &ka[0], &kb[0]), Some(f64::INFINITY));
    let c2 = score_matches(&a, &b, &pairs[..1], Some(&g2), 3.0);
    assert_eq!((c2.with_depth, c2.precise), (1, 0));
    // Without geometry every match is excluded from (b), and (b) is undefined.
    let c3 = score_matches(&a, &b, &pairs, None, 3.0);
    assert_eq!((c3.with_depth, c3.without_depth, c3.precision()), (0, 5, None));
    assert_eq!(c3.instance_accuracy(), Some(0.5));
    // Shares and accumulation.
    let sh = c.domain_shares();
    assert_eq!(sh, [Some(0.6), Some(0.2), Some(0.2), Some(0.0)]);
    let mut sum = c;
    sum.add(&c3);
    assert_eq!((sum.pairs, sum.matches, sum.without_depth, sum.precise), (2, 10, 6, 3));
    assert_eq!(MatchCounts::default().instance_accuracy(), None);
}

#[test]
fn variants_extend_the_paper_rows() {
    let o = EvalOptions::default();
    assert_eq!(o.configs.len(), 4);
    let names: Vec<String> = o.configs.iter().map(|c| c.name()).collect();
    assert_eq!(names[0], "SIFT + MNN");
    assert_eq!(names[1], "SIFT + MNN + KSI (RP, a=1, KN on, SN off, add)");
    assert_eq!(names[2], "ORB + MNN");
    assert_eq!(names[3], "ORB + MNN + KSI (RP sign code, XOR)");
    let v = o.with_variants(&Variants {
        alphas: vec![0.5, 1.0, 2.0],
        normalisation: true,
        concat: true,
        orb_append: true,
        ..Variants::default()
    });
    let d: Vec<Descriptor> = v.configs.iter().map(|c| c.descriptor).collect();
    // a = 1 is not duplicated; SIFT rows stay together before the ORB rows.
    assert_eq!(v.configs.len(), 4 + 2 + 3 + 1 + 1);
    assert!(d.windows(2).all(|w| !(w[0] == Descriptor::Orb && w[1] == Descriptor::Sift)));
}

/// One small world for all end-to-end tests: March and September, 3 frames each.
fn world() -> &'static Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = tempfile::tempdir().expect("tempdir");
        let cfg = ksi_sim::SimConfig {
            max_frames: 3,
            months: vec![ksi_sim::Month::March, ksi_sim::Month::September],
            ..ksi_sim::SimConfig::quick()
        };
        ksi_sim::write_world(&cfg, dir.path(), false).expect("world");
        dir
    })
    .path()
}

fn sessions() -> Vec<PathBuf> {
    vec![world().join("march"), world().join("september")]
}

fn in_unit(x: Option<f64>) -> bool {
    x.is_none_or(|v| (0.0..=1.0).contains(&v))
}

#[test]
fn synthetic_world_end_to_end() {
    let out = tempfile::tempdir().expect("out");
    let opts = EvalOptions::default();
    let report = eval_matching(&sessions(), &opts).expect("eval");
    assert_eq!(report.months.len(), 2);
    assert_eq!(report.months[0].label, "March");
    assert_eq!(report.months[1].label, "September");
    for m in &report.months {
        assert_eq!((m.frames, m.pairs), (3, 2));
        assert!(m.precision_available, "{:?}", m.notes);
        assert_eq!(m.counts.len(), report.configs.len());
        for (c, k) in m.counts.iter().enumerate() {
            let name = &report.configs[c].name;
            assert_eq!(k.pairs, 2);
            assert_eq!(k.sem_sem + k.sem_bg + k.bg_sem + k.bg_bg, k.matches, "{name}: domains must sum to the matches");
            assert_eq!(k.with_depth + k.without_depth, k.matches, "{name}");
            assert!(k.sem_sem_tracked <= k.sem_sem && k.sem_sem_same_track <= k.sem_sem_tracked);
            assert!(k.precise <= k.with_depth && k.sem_sem_precise <= k.sem_sem_with_depth);
            assert!(k.sem_sem_with_depth <= k.sem_sem);
            assert!(in_unit(k.instance_accuracy()) && in_unit(k.precision()) && in_unit(k.sem_sem_precision()), "{name}");
            assert!(k.domain_shares().iter().all(|s| in_unit(*s)));
            assert!(k.matches > 20, "{name} in {}: only {} matches", m.label, k.matches);
        }
        // Synthetic GT: every selected instance has a track id.
        assert!(m.counts.iter().all(|k| k.sem_sem_tracked == k.sem_sem));
    }
    // SIFT without KSI on consecutive frames is far above chance.
    let sift = &report.months[0].counts[0];
    assert!(sift.precision().expect("precision") > 0.3, "March SIFT precision {:?}", sift.precision());
    assert!(sift.sem_sem > 0, "no semantic-semantic SIFT matches");
    // Output files.
    report.write(out.path()).expect("write");
    let md = std::fs::read_to_string(out.path().join("matching.md")).expect("md");
    assert_eq!(md, report.to_markdown());
    assert!(md.contains("| SIFT | MNN (ratio 0.8, mutual), L2 | - |"), "{md}");
    assert!(md.contains("March (a)") && md.contains("September (b)") && md.contains("sem<->bg"));
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(out.path().join("matching.json")).expect("json")).expect("parse");
    assert_eq!(json["months"][0]["counts"][0]["matches"].as_u64(), Some(sift.matches));
    assert_eq!(json["months"][0]["metrics"][0]["precision"].as_f64(), sift.precision());
    assert_eq!(json["configs"].as_array().map(|a| a.len()), Some(4));
}

#[test]
fn windows_and_pair_steps_agree() {
    let one = vec![world().join("march")];
    // ORB only: cheap in debug builds, and the windowing does not depend on the descriptor.
    let base = EvalOptions { configs: vec![ConfigSpec::orb(), ConfigSpec::orb_ksi(Default::default())], ..EvalOptions::default() };
    let wide = eval_matching(&one, &base).expect("eval");
    let narrow = eval_matching(&one, &EvalOptions { window: 2, ..base.clone() }).expect("eval");
    assert_eq!(wide.months[0].counts, narrow.months[0].counts, "window size must not change the result");
    let step2 = eval_matching(&one, &EvalOptions { pairing: PairRule::Step(2), window: 2, ..base.clone() }).expect("eval");
    assert_eq!(step2.months[0].pairs, 1);
    assert_eq!(step2.months[0].counts[0].pairs, 1);
    let err = eval_matching(&one, &EvalOptions { frames_limit: 1, ..base }).expect_err("one frame");
    assert!(err.to_string().contains("at least 2"), "{err:#}");
}

/// Copies a session without depth and poses.
fn strip_geometry(src: &Path, dst: &Path) {
    std::fs::create_dir_all(dst.join("images")).expect("mkdir");
    std::fs::create_dir_all(dst.join("annotations")).expect("mkdir");
    for sub in ["images", "annotations"] {
        for e in std::fs::read_dir(src.join(sub)).expect("ls") {
            let e = e.expect("entry");
            std::fs::copy(e.path(), dst.join(sub).join(e.file_name())).expect("copy");
        }
    }
    let mut meta: serde_json::Value = serde_json::from_slice(&std::fs::read(src.join("session.json")).expect("read")).expect("json");
    for f in meta["frames"].as_array_mut().expect("frames") {
        f.as_object_mut().expect("frame").remove("depth");
    }
    std::fs::write(dst.join("session.json"), serde_json::to_vec_pretty(&meta).expect("ser")).expect("write");
}

#[test]
fn session_without_geometry_excludes_precision_or_fails_clearly() {
    let tmp = tempfile::tempdir().expect("tmp");
    let s = tmp.path().join("march-nogeo");
    strip_geometry(&world().join("march"), &s);
    let opts = EvalOptions { frames_limit: 2, configs: vec![ConfigSpec::orb()], ..EvalOptions::default() };
    let report = eval_matching(std::slice::from_ref(&s), &opts).expect("eval without geometry");
    let m = &report.months[0];
    assert!(!m.precision_available);
    assert!(m.notes.iter().any(|n| n.contains("precision (b) excluded") && n.contains("no poses.tum and no depth")), "{:?}", m.notes);
    let k = &m.counts[0];
    assert_eq!((k.with_depth, k.without_depth, k.precision()), (0, k.matches, None));
    assert!(k.instance_accuracy().is_some(), "(a) needs only annotations");
    let md = report.to_markdown();
    assert!(md.contains("| excluded |") && md.contains("precision (b) excluded"), "{md}");
    let json = report.to_json();
    assert!(json["months"][0]["metrics"][0]["precision"].is_null());
    let err = eval_matching(&[s], &EvalOptions { require_geometry: true, ..opts }).expect_err("must fail");
    let msg = format!("{err:#}");
    assert!(msg.contains("precision (b) needs GT depth and poses") && msg.contains("march-nogeo"), "{msg}");
}

#[test]
fn cmd_writes_files_and_returns_markdown() {
    let out = tempfile::tempdir().expect("out");
    let md = eval_matching_cmd(&[world().join("september")], Some(out.path()), 2).expect("cmd");
    assert!(md.starts_with("## Matching accuracy"));
    assert_eq!(std::fs::read_to_string(out.path().join("matching.md")).expect("md"), md);
    assert!(out.path().join("matching.json").exists());
    assert!(eval_matching_cmd(&[out.path().join("missing")], None, 2).is_err());
}

#[test]
fn trained_encoder_and_two_pass_rows() {
    let v = EvalOptions::default().with_variants(&Variants { trained: true, two_pass: true, normalisation: true, ..Variants::default() });
    let names: Vec<String> = v.configs.iter().map(|c| c.name()).collect();
    assert!(names.contains(&"SIFT + MNN + KSI (AE, a=1, KN on, SN off, add)".to_string()), "{names:?}");
    assert!(names.contains(&"SIFT + MNN 2-pass".to_string()), "{names:?}");
    assert!(names.contains(&"ORB + MNN 2-pass + KSI (AE sign code, XOR)".to_string()), "{names:?}");
    assert!(names.contains(&"SIFT + MNN + KSI (AE, a=1, KN off, SN on, add)".to_string()), "{names:?}");
    // 4 paper rows; SIFT: 2-pass, RP (3 KN/SN, 2-pass), AE (paper, 3 KN/SN, 2-pass); ORB: 2-pass, RP 2-pass, AE (paper, 2-pass).
    assert_eq!(v.configs.len(), 4 + 1 + 4 + 5 + 1 + 1 + 2);
    let mut unique = names.clone();
    unique.sort();
    unique.dedup();
    assert_eq!(unique.len(), names.len(), "duplicate rows");

    // ORB only (cheap in debug builds). The "trained" slot holds the same random projection as
    // RP, so its rows must reproduce the RP rows exactly: that checks the wiring.
    let one = vec![world().join("march")];
    let rp = RandomProjectionConfig { smoothing: ksi_semantic::DEFAULT_SMOOTHING, ..RandomProjectionConfig::default() };
    let same = SharedEncoder(std::sync::Arc::new(ksi_semantic::RandomProjectionEncoder::new(rp).expect("encoder")));
    let configs = vec![
        ConfigSpec::orb(),
        ConfigSpec::orb_ksi(Default::default()),
        ConfigSpec::orb_ksi(Default::default()).with_encoder(EncoderKind::Trained),
        ConfigSpec::orb().two_pass(),
        ConfigSpec::orb_ksi(Default::default()).with_encoder(EncoderKind::Trained).two_pass(),
    ];
    let opts = EvalOptions { configs: configs.clone(), trained_encoder: Some(same), ..EvalOptions::default() };
    let r = eval_matching(&one, &opts).expect("eval");
    let c = &r.months[0].counts;
    assert_eq!(c[1], c[2], "AE rows with the RP encoder must equal the RP rows");
    for k in [&c[3], &c[4]] {
        assert_eq!((k.sem_bg, k.bg_sem), (0, 0), "two-pass matches never cross domains");
        assert!(k.sem_sem > 0 && k.bg_bg > 0);
    }
    assert!(c[0].sem_bg + c[0].bg_sem > 0, "one pass does cross domains (else the check above is empty)");
    assert!(r.settings.encoder.contains("AE: random-projection"), "{}", r.settings.encoder);
    assert!(r.to_markdown().contains("ORB + MNN 2-pass + KSI (AE sign code, XOR)"));
    // AE rows without a trained encoder: a clear error.
    let err = eval_matching(&one, &EvalOptions { configs, ..EvalOptions::default() }).expect_err("no encoder");
    assert!(format!("{err:#}").contains("--encoder"), "{err:#}");
}

/// Encoder giving the mask centroid (in pixels / 100) and area share: position-stable for small
/// camera motion, distinct for distinct trunks.
struct CentroidEncoder;

impl ksi_semantic::MaskEncoder for CentroidEncoder {
    fn dim(&self) -> usize {
        2
    }
    fn name(&self) -> String {
        "centroid".into()
    }
    fn encode(&self, m: &ksi_core::Mask) -> ksi_semantic::Result<Vec<f32>> {
        let (mut sx, mut sy, mut n) = (0f64, 0f64, 0f64);
        for y in 0..m.height() {
            for x in 0..m.width() {
                if m.get(x as i64, y as i64) {
                    sx += x as f64;
                    sy += y as f64;
                    n += 1.0;
                }
            }
        }
        let n = n.max(1.0);
        Ok(vec![(sx / n / 100.0) as f32, (sy / n / 100.0) as f32])
    }
}

/// Encoder giving the same embedding for every mask.
struct ConstantEncoder;

impl ksi_semantic::MaskEncoder for ConstantEncoder {
    fn dim(&self) -> usize {
        3
    }
    fn name(&self) -> String {
        "constant".into()
    }
    fn encode(&self, _: &ksi_core::Mask) -> ksi_semantic::Result<Vec<f32>> {
        Ok(vec![1.0, 0.0, 0.0])
    }
}

#[test]
fn embedding_stability_separates_stable_from_useless_encoders() {
    let s = sessions();
    let (c, k): (&dyn ksi_semantic::MaskEncoder, &dyn ksi_semantic::MaskEncoder) = (&CentroidEncoder, &ConstantEncoder);
    let encoders: [(&str, &dyn ksi_semantic::MaskEncoder); 2] = [("centroid", c), ("constant", k)];
    let rows = embedding_stability(&s, &encoders, &ksi_semantic::ClassSet::default(), 0).expect("stability");
    assert_eq!(rows.len(), 4);
    for r in &rows {
        assert_eq!(r.pairs, 2, "{r:?}");
        assert!(r.samples > 0, "{r:?}");
    }
    let cen: Vec<_> = rows.iter().filter(|r| r.encoder == "centroid").collect();
    let con: Vec<_> = rows.iter().filter(|r| r.encoder == "constant").collect();
    // A constant embedding never ranks the own instance strictly first, and its distances are 0.
    assert!(con.iter().all(|r| r.rank1 == 0.0 && r.same_l2_median == 0.0 && (r.norm_median - 1.0).abs() < 1e-9), "{con:?}");
    // The centroid (px / 100 in a 640 x 360 image) changes between frames and ranks some own
    // instances first (at 1 m spacing a trunk often lands where its neighbour was, so no more
    // than that is certain).
    assert!(cen.iter().all(|r| r.rank1 > 0.0 && r.same_l2_median > 0.0 && r.norm_median > 0.0 && r.norm_median < 7.5), "{cen:?}");
    let md = stability_markdown(&rows);
    assert_eq!(md.lines().filter(|l| l.starts_with("| centroid") || l.starts_with("| constant")).count(), 4, "{md}");
}

/// March and April, 7 frames each, 0.5 m apart (320 x 180, cheap in debug builds).
fn pose_world() -> &'static Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = tempfile::tempdir().expect("tempdir");
        let cfg = ksi_sim::SimConfig {
            max_frames: 7,
            frame_spacing: 0.5,
            width: 320,
            height: 180,
            months: vec![ksi_sim::Month::March, ksi_sim::Month::April],
            ..ksi_sim::SimConfig::quick()
        };
        ksi_sim::write_world(&cfg, dir.path(), false).expect("world");
        dir
    })
    .path()
}

fn orb_rows() -> Vec<ConfigSpec> {
    vec![ConfigSpec::orb(), ConfigSpec::orb_ksi(Default::default())]
}

#[test]
fn baselines_pick_the_frames_at_that_distance() {
    let s = vec![pose_world().join("march"), pose_world().join("april")];
    let base = EvalOptions { configs: orb_rows(), ..EvalOptions::default() };
    // Frames are 0.5 m (+-5 %) apart: the 0.5 m baseline must pair consecutive frames and the
    // 1 m baseline frames two apart, so their counts equal the step rule's exactly.
    let rule = BaselineRule { baselines_m: vec![0.5, 1.0], tolerance_m: 0.2, max_angle_deg: 30.0 };
    let out = tempfile::tempdir().expect("out");
    let opts = EvalOptions { pairing: PairRule::Baselines(rule), ..base.clone() };
    let md = eval_matching_cmd_with(&s, Some(out.path()), &opts).expect("baselines");
    let b = eval_baselines(&s, &opts).expect("baselines");
    assert_eq!(b.reports.len(), 2);
    for (r, step) in b.reports.iter().zip([1usize, 2]) {
        let by_step = eval_matching(&s, &EvalOptions { pairing: PairRule::Step(step), ..base.clone() }).expect("step");
        for (m, month) in r.months.iter().enumerate() {
            assert_eq!(month.pairs, 7 - step, "{} at {:?} m", month.label, r.settings.baseline_m);
            assert_eq!(month.counts, by_step.months[m].counts, "{} at {:?} m", month.label, r.settings.baseline_m);
        }
    }
    // A tolerance too small for any frame: no pairs, said in the notes rather than a crash.
    let none = BaselineRule { baselines_m: vec![0.75], tolerance_m: 0.05, max_angle_deg: 30.0 };
    let r = eval_baselines(&s, &EvalOptions { pairing: PairRule::Baselines(none), ..base.clone() }).expect("empty");
    assert_eq!(r.reports[0].months[0].pairs, 0);
    assert!(r.reports[0].months[0].notes.iter().any(|n| n.contains("0 of 7 frames found a partner")), "{:?}", r.reports[0].months[0].notes);
    // eval_matching refuses the baseline rule (it gives several tables).
    assert!(eval_matching(&s, &opts).is_err());
    // Output: the curve table, the rule sentence, both denominators, files.
    assert!(md.contains("## Instance accuracy against the baseline") && md.contains("| 0.5 m |") && md.contains("| 1 m |"), "{md}");
    assert!(md.contains("+-0.2 m of the baseline") && md.contains("30 deg"), "{md}");
    assert!(md.contains("March (a')") && md.contains("## Matching accuracy (baseline 1 m)"), "{md}");
    assert_eq!(std::fs::read_to_string(out.path().join("matching.md")).expect("md"), md);
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(out.path().join("matching.json")).expect("json")).expect("parse");
    assert_eq!(json["baselines_m"], serde_json::json!([0.5, 1.0]));
    assert_eq!(json["reports"][1]["settings"]["baseline_m"], 1.0);
    let png = image::open(out.path().join(CURVE_PNG)).expect("png").to_rgb8();
    // Two panels side by side; the March line is drawn in the first palette colour.
    assert_eq!(png.dimensions(), (1120, 380));
    assert!(png.pixels().filter(|p| p.0 == [31, 119, 180]).count() > 50, "no March line in the curve");
    assert!(png.pixels().filter(|p| p.0 == [255, 127, 14]).count() > 50, "no April line in the curve");
}

/// Copies session `src` to `dst` as month `month` (same images, masks, depth and poses).
fn copy_as_month(src: &Path, dst: &Path, month: &str) {
    for sub in ["images", "annotations", "depth"] {
        if !src.join(sub).exists() {
            continue;
        }
        std::fs::create_dir_all(dst.join(sub)).expect("mkdir");
        for e in std::fs::read_dir(src.join(sub)).expect("ls") {
            let e = e.expect("entry");
            std::fs::copy(e.path(), dst.join(sub).join(e.file_name())).expect("copy");
        }
    }
    std::fs::copy(src.join("poses.tum"), dst.join("poses.tum")).expect("poses");
    let mut meta: serde_json::Value = serde_json::from_slice(&std::fs::read(src.join("session.json")).expect("read")).expect("json");
    meta["month"] = month.into();
    meta["name"] = month.into();
    std::fs::write(dst.join("session.json"), serde_json::to_vec_pretty(&meta).expect("ser")).expect("write");
}

#[test]
fn cross_month_pairs_each_frame_with_the_nearest_march_pose() {
    let tmp = tempfile::tempdir().expect("tmp");
    let march = pose_world().join("march");
    // A "June" that is March itself: every frame must be paired with its own twin (distance 0),
    // so every match is exact: (a), (a') over tracked first keypoints and (b) are all 100 %.
    let twin = tmp.path().join("june");
    copy_as_month(&march, &twin, "june");
    let opts = EvalOptions { configs: orb_rows(), pairing: PairRule::CrossMonth(CrossMonthRule::default()), ..EvalOptions::default() };
    let r = eval_matching(&[twin.clone(), march.clone(), pose_world().join("april")], &opts).expect("cross");
    assert_eq!(r.months.len(), 2, "March is the reference, not a column");
    assert_eq!(r.months[0].label, "June vs March");
    let k = &r.months[0].counts[0];
    assert_eq!(r.months[0].pairs, 7);
    assert!(k.matches > 50, "{k:?}");
    assert_eq!(k.precision(), Some(1.0), "identical frames: every match reprojects exactly ({k:?})");
    assert_eq!(k.instance_accuracy(), Some(1.0));
    // The real April: pairs only where a March camera is within 0.5 m and 30 deg (checked here
    // against the GT poses by brute force).
    let april = Session::open(pose_world().join("april")).expect("april");
    let (pa, pm) =
        (april.read_poses().expect("p").expect("poses"), Session::open(&march).expect("march").read_poses().expect("p").expect("poses"));
    let expected = pa
        .iter()
        .filter(|a| {
            pm.iter().any(|m| {
                (a.world_from_camera.translation.vector - m.world_from_camera.translation.vector).norm() <= 0.5
                    && pairing::viewing_angle_deg(&a.world_from_camera, &m.world_from_camera) <= 30.0
            })
        })
        .count();
    assert_eq!(r.months[1].pairs, expected);
    for m in &r.months {
        for k in &m.counts {
            // Denominators: (a) both keypoints on instances; (a') every match whose first
            // keypoint is on an instance, i.e. sem-sem plus sem-bg (synthetic GT: all tracked).
            assert_eq!(k.sem_sem_tracked, k.sem_sem);
            assert_eq!(k.first_tracked, k.sem_sem + k.sem_bg, "{}: {k:?}", m.label);
            assert!(k.instance_accuracy_first() <= k.instance_accuracy());
        }
    }
    let md = r.to_markdown();
    assert!(md.contains("## Matching accuracy (each month against March, by pose)"), "{md}");
    assert!(md.contains("June vs March (a')") && md.contains("within 0.5 m"), "{md}");
    // Without a March session: a clear error.
    let e = eval_matching(&[pose_world().join("april")], &opts).expect_err("no march");
    assert!(format!("{e:#}").contains("needs a March session"), "{e:#}");
}

#[test]
fn default_pairing_keeps_the_consecutive_table_layout() {
    let opts = EvalOptions { frames_limit: 2, configs: vec![ConfigSpec::orb()], ..EvalOptions::default() };
    let r = eval_matching(&[world().join("march")], &opts).expect("eval");
    let md = r.to_markdown();
    assert!(md.starts_with("## Matching accuracy (consecutive frames)\n"), "{md}");
    assert!(md.contains("| March (a) | March (b) | March n (sem-sem) |") && !md.contains("(a')"), "{md}");
    assert_eq!(r.settings.pair_step, 1);
}
