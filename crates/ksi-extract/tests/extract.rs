//! The one extractor on every feature kind, and the one matcher (MNN and a LightGlue-shaped
//! model), on a small synthetic frame and on the small ONNX models ksi-onnx's tests build.

#[path = "../../ksi-onnx/tests/common/mod.rs"]
mod common;

use std::path::Path;

use common::{GlueLayout, glue_model, superpoint_heads_model};
use image::RgbImage;
use ksi_extract::{ExtractOptions, Extractor, FeatureKind, MatchSide, Matcher, MatcherKind};
use ksi_features::DType;
use ksi_match::MatchOptions;

/// Frame 0 and 1 of a small March world, with their annotations.
fn frames(dir: &Path) -> (ksi_core::Session, Vec<(RgbImage, Option<ksi_core::ImageAnnotations>)>) {
    let cfg = ksi_sim::SimConfig {
        months: vec![ksi_sim::Month::March],
        width: 320,
        height: 180,
        loop_length: 24.0,
        frame_spacing: 0.5,
        max_frames: 2,
        mcap: false,
        ..ksi_sim::SimConfig::default()
    };
    let w = ksi_sim::write_world(&cfg, dir, false).expect("world");
    let s = ksi_core::Session::open(&w.sessions[0].1).expect("session");
    let f = (0..2).map(|i| (s.read_image(i).expect("image"), s.read_annotations(i).expect("annotations"))).collect();
    (s, f)
}

#[test]
fn every_feature_kind_gives_plain_and_ksi_rows_for_every_keypoint() {
    let tmp = tempfile::tempdir().expect("tmp");
    let (_, frames) = frames(tmp.path());
    let model = tmp.path().join("sp.onnx");
    std::fs::write(&model, superpoint_heads_model(16, 3)).expect("write model");
    for kind in FeatureKind::ALL {
        let opts = ExtractOptions::new(kind, 300).with_model(kind.is_learned().then(|| model.clone()));
        let ex = Extractor::new(opts).unwrap_or_else(|e| panic!("{kind}: {e}"));
        let (rgb, ann) = &frames[0];
        let f = ex.extract(rgb, ann.as_ref(), "frame 0").unwrap_or_else(|e| panic!("{kind}: {e}"));
        let n = f.keypoints.len();
        assert!(n > 20 && n <= 300, "{kind}: {n} keypoints");
        assert_eq!(f.plain.rows(), n, "{kind}");
        assert_eq!(f.plain.dim(), ex.descriptor_dim(), "{kind}");
        assert_eq!(f.plain.dtype(), if kind == FeatureKind::Orb { DType::U8 } else { DType::F32 }, "{kind}");
        let e = f.enriched.as_ref().expect("KSI on by default");
        assert_eq!((e.rows(), e.dim()), (n, f.plain.dim()), "{kind}");
        assert_eq!(f.labels.len(), n);
        // Keypoints on trunks get a label and a different descriptor; background keeps its own.
        let on = f.labels.iter().filter(|l| l.is_some()).count();
        assert!(on > 0, "{kind}: no keypoint on an instance");
        if let (Some(p), Some(q)) = (f.plain.as_f32(), e.as_f32()) {
            assert!(p.iter().all(|v| v.is_finite()) && q.iter().all(|v| v.is_finite()));
            assert_ne!(p, q, "{kind}: KSI changed nothing");
        }
        // Without masks KSI leaves float rows equal to the plain ones (up to normalisation).
        let bare = ex.extract(rgb, None, "frame 0").expect("no masks");
        assert!(bare.labels.iter().all(Option::is_none));
    }
    assert!(Extractor::new(ExtractOptions::new(FeatureKind::Aliked, 100)).is_err(), "a learned kind without a model is an error");
}

#[test]
fn lightglue_and_mnn_are_choices_of_the_one_matcher() {
    let tmp = tempfile::tempdir().expect("tmp");
    let (s, frames) = frames(tmp.path());
    let ex_model = tmp.path().join("sp.onnx");
    std::fs::write(&ex_model, superpoint_heads_model(16, 3)).expect("write");
    let glue = tmp.path().join("glue.onnx");
    // Mutual maxima of the dual softmax, no score threshold: over a few hundred keypoints the
    // test model's probabilities stay below 0.05 (measured: 0 matches at 0.05).
    std::fs::write(&glue, glue_model(16, 0.0, 10.0, 0.0, GlueLayout::Pairs)).expect("write");
    let ex = Extractor::new(ExtractOptions::new(FeatureKind::Aliked, 300).with_model(Some(ex_model)).with_ksi(false)).expect("extractor");
    let f: Vec<_> = frames.iter().map(|(rgb, ann)| ex.extract(rgb, ann.as_ref(), "frame").expect("extract")).collect();
    let size = (s.camera().width, s.camera().height);
    let side = |k: usize| MatchSide { keypoints: &f[k].keypoints, descriptors: &f[k].plain, size };
    let mnn = Matcher::new(MatcherKind::Mnn, MatchOptions::default(), None).expect("mnn");
    let lg = Matcher::new(MatcherKind::Lightglue, MatchOptions::default(), Some(&glue)).expect("lightglue");
    assert_eq!(lg.kind(), MatcherKind::Lightglue);
    let a = mnn.match_pair(side(0), side(1), "0-1").expect("mnn");
    let b = lg.match_pair(side(0), side(1), "0-1").expect("lightglue");
    assert!(!b.is_empty(), "the glue model matches consecutive frames");
    // Self-matching with LightGlue's dual softmax and no keypoint term: mostly the identity
    // (rows with equal descriptors, e.g. on flat sky, may pair with a twin).
    let own = lg.match_pair(side(0), side(0), "0-0").expect("self");
    let identity = own.pairs.iter().filter(|(i, j)| i == j).count();
    assert!(identity * 2 > own.len() && identity > 0, "{identity} of {} self matches are the identity", own.len());
    assert!(b.distances.iter().all(|d| (0.0..=1.0).contains(d)), "LightGlue distances are 1 - score");
    assert!(a.pairs.iter().all(|&(i, j)| (i as usize) < f[0].keypoints.len() && (j as usize) < f[1].keypoints.len()));
    // Binary descriptors are refused by LightGlue with an error naming the pair.
    let orb = Extractor::new(ExtractOptions::new(FeatureKind::Orb, 200).with_ksi(false)).expect("orb");
    let o = orb.extract(&frames[0].0, None, "frame 0").expect("orb");
    let os = MatchSide { keypoints: &o.keypoints, descriptors: &o.plain, size };
    let e = lg.match_pair(os, os, "orb pair").expect_err("binary");
    assert!(e.to_string().contains("orb pair"), "{e}");
    assert!(Matcher::new(MatcherKind::Lightglue, MatchOptions::default(), None).is_err());
}

/// The tiny random-init ALIKED / DISK exports of ksi-onnx's tests (tools/export_features_onnx.py --tiny).
fn learned_fixture(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../ksi-onnx/tests/fixtures/learned").join(name)
}

#[test]
fn aliked_and_disk_exports_run_with_the_models_own_detection_options() {
    // On the fixture image the one extractor gives the PyTorch reference's keypoints (ALIKED's DKD
    // with threshold 0.2, radius 2, border 2 from the model's metadata, descriptors from its SDDH
    // head), not those of the crate's SuperPoint defaults.
    let rgb = image::open(learned_fixture("aliked-tiny.png")).expect("fixture image").to_rgb8();
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(learned_fixture("aliked-tiny.reference.json")).expect("reference")).expect("json");
    let want: Vec<(f32, f32)> = r["keypoints"]
        .as_array()
        .expect("keypoints")
        .iter()
        .map(|p| (p[0].as_f64().unwrap_or(f64::NAN) as f32, p[1].as_f64().unwrap_or(f64::NAN) as f32))
        .collect();
    let opts = ExtractOptions::new(FeatureKind::Aliked, 2048).with_model(Some(learned_fixture("aliked-tiny.onnx"))).with_ksi(false);
    let ex = Extractor::new(opts.clone()).expect("aliked");
    let f = ex.local(&rgb, "aliked-tiny.png").expect("extract");
    assert_eq!(f.keypoints.len(), want.len());
    assert_eq!(f.raw.dim(), 16, "the SDDH head's width");
    let far = want.iter().filter(|&&(x, y)| !f.keypoints.iter().any(|k| (k.x - x).abs() < 1e-3 && (k.y - y).abs() < 1e-3)).count();
    assert_eq!(far, 0, "{far} of {} reference keypoints not found", want.len());
    // The same model with the options as given (SuperPoint defaults: window NMS 4, border 4,
    // threshold 0.005) finds another set; the budget is honoured either way.
    let mut given = opts.clone();
    given.learned.model_defaults = false;
    let g = Extractor::new(given).expect("aliked").local(&rgb, "aliked-tiny.png").expect("extract");
    assert_ne!(g.keypoints.len(), want.len());
    let budget =
        Extractor::new(ExtractOptions::new(FeatureKind::Aliked, 50).with_model(Some(learned_fixture("aliked-tiny.onnx")))).expect("aliked");
    assert_eq!(budget.local(&rgb, "x").expect("extract").keypoints.len(), 50);

    // DISK with KSI on a generated frame: enriched rows as wide as DISK's descriptors.
    let tmp = tempfile::tempdir().expect("tmp");
    let (_, frames) = frames(tmp.path());
    let disk =
        Extractor::new(ExtractOptions::new(FeatureKind::Disk, 300).with_model(Some(learned_fixture("disk-tiny.onnx")))).expect("disk");
    let (rgb, ann) = &frames[0];
    let d = disk.extract(rgb, ann.as_ref(), "frame 0").expect("disk");
    let e = d.enriched.as_ref().expect("KSI");
    assert!(!d.keypoints.is_empty() && d.keypoints.len() <= 300);
    assert_eq!((e.rows(), e.dim()), (d.keypoints.len(), 8));

    // A DISK export asked for as ALIKED is refused, naming the model.
    let e = Extractor::new(ExtractOptions::new(FeatureKind::Aliked, 300).with_model(Some(learned_fixture("disk-tiny.onnx"))))
        .expect_err("wrong kind");
    assert!(e.to_string().contains("disk-tiny") && e.to_string().contains("aliked"), "{e}");
}
