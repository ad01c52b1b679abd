//! YOLO-seg post-processing: against ultralytics' own predictions on the committed fixture, on a
//! hand-built model whose detections follow from its constant outputs, and `ksi segment`'s
//! merge rules on a session.

use std::path::{Path, PathBuf};

use image::RgbImage;
use ksi_core::annotation::{Review, Source};
use ksi_core::{Camera, Class, ImageAnnotations, Instance, Mask, Session, SessionMeta};
use ksi_onnx::graph::{Dim, Elem, GraphBuilder, attr_int};
use ksi_onnx::segment::{MergeMode, segment_image, segment_session};
use ksi_onnx::yolo::{YoloOptions, YoloSeg};
use ksi_onnx::{OnnxError, OnnxModel};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/yolo").join(name)
}

fn box_iou(a: [f32; 4], b: [f32; 4]) -> f32 {
    let iw = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let ih = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = iw * ih;
    inter / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter)
}

/// A YOLO-seg-shaped model on a 64x64 input whose outputs are the given constants.
fn constant_yolo(names: &str, det: &[f32], n: usize, nc: usize) -> Vec<u8> {
    let mut g = GraphBuilder::new("yolo-constant");
    g.input("images", Elem::F32, &[1.into(), 3.into(), 64.into(), 64.into()]);
    let mean = g.op("ReduceMean", &["images"], vec![attr_int("keepdims", 0)]);
    let zero = g.constant_f32(&[1], vec![0.0]);
    let z = g.op("Mul", &[&mean, &zero], vec![]);
    let c = (4 + nc + 1) as i64;
    let det_c = g.constant_f32(&[1, c, n as i64], det.to_vec());
    let protos = g.constant_f32(&[1, 1, 16, 16], vec![1.0; 256]);
    g.node("Add", &[&z, &det_c], &["output0"], vec![]);
    g.node("Add", &[&z, &protos], &["output1"], vec![]);
    g.output("output0", Elem::F32, &[Dim::Fixed(1), Dim::Fixed(c), Dim::Fixed(n as i64)]);
    g.output("output1", Elem::F32, &[1.into(), 1.into(), 16.into(), 16.into()]);
    g.metadata("names", names).metadata("imgsz", "[64, 64]");
    g.to_bytes()
}

/// Four anchors (columns): cx, cy, w, h, trunk, building, mask coefficient.
fn anchors() -> Vec<f32> {
    let cols: [[f32; 7]; 4] = [
        [20.0, 32.0, 16.0, 16.0, 0.9, 0.05, 1.0], // kept
        [21.0, 32.0, 16.0, 16.0, 0.8, 0.05, 1.0], // IoU 0.88 with the first, same class: suppressed
        [48.0, 32.0, 8.0, 8.0, 0.1, 0.6, 1.0],    // kept
        [4.0, 24.0, 8.0, 8.0, 0.1, 0.5, -1.0],    // negative coefficient: empty mask, dropped
    ];
    let n = cols.len();
    let mut det = vec![0f32; 7 * n];
    for (i, c) in cols.iter().enumerate() {
        for (k, v) in c.iter().enumerate() {
            det[k * n + i] = *v;
        }
    }
    det
}

#[test]
fn yolo_rejects_unexpected_models() {
    let e = YoloSeg::from_model(OnnxModel::from_bytes(&constant_yolo("{0: 'trunk', 1: 'person'}", &anchors(), 4, 2), "p.onnx").unwrap())
        .unwrap_err();
    assert!(matches!(e, OnnxError::Metadata { .. }), "{e}");
    assert!(e.to_string().contains("person") && e.to_string().contains("p.onnx"), "{e}");
    // Three names but the detections carry 4 + 2 + 1 channels.
    let e = YoloSeg::from_model(
        OnnxModel::from_bytes(&constant_yolo("{0: 'trunk', 1: 'building', 2: 'pole'}", &anchors(), 4, 2), "n.onnx").unwrap(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("output0") && e.to_string().contains("[1, 7, 4]"), "{e}");
    let e = YoloSeg::from_model(OnnxModel::from_bytes(&constant_yolo("trunk, building", &anchors(), 4, 2), "b.onnx").unwrap()).unwrap_err();
    assert!(e.to_string().contains("names"), "{e}");
    let e = YoloSeg::load(Path::new("/no/such/yolo.onnx")).unwrap_err();
    assert!(e.to_string().contains("/no/such/yolo.onnx"), "{e}");
}

#[test]
fn a_foreign_class_model_through_a_class_map_gives_the_same_detections() {
    use ksi_onnx::yolo::ClassMap;
    let img = RgbImage::new(128, 64);
    let suite =
        YoloSeg::from_model(OnnxModel::from_bytes(&constant_yolo("{0: 'trunk', 1: 'building'}", &anchors(), 4, 2), "s").unwrap()).unwrap();
    let bytes = constant_yolo("{0: 'cordon', 1: 'shed'}", &anchors(), 4, 2);
    // Unmapped: both foreign names in the error, with the flag to use.
    let e = YoloSeg::from_model(OnnxModel::from_bytes(&bytes, "f.onnx").unwrap()).unwrap_err().to_string();
    assert!(e.contains("0 `cordon`") && e.contains("1 `shed`") && e.contains("--class-map"), "{e}");
    let map = ClassMap::parse("cordon=trunk,shed=building").unwrap();
    let foreign = YoloSeg::from_model_with_map(OnnxModel::from_bytes(&bytes, "f.onnx").unwrap(), &map).unwrap();
    assert_eq!(foreign.model_class_names(), &["cordon".to_string(), "shed".to_string()]);
    assert_eq!(foreign.predict(&img).unwrap(), suite.predict(&img).unwrap(), "relabelled, otherwise the model's own detections");
    // `shed=-` drops that class after NMS: the trunk detections stay exactly the same.
    let drop =
        YoloSeg::from_model_with_map(OnnxModel::from_bytes(&bytes, "f.onnx").unwrap(), &ClassMap::parse("cordon=trunk,shed=-").unwrap())
            .unwrap();
    let kept: Vec<_> = suite.predict(&img).unwrap().into_iter().filter(|d| d.class == Class::Trunk).collect();
    assert!(!kept.is_empty());
    assert_eq!(drop.predict(&img).unwrap(), kept);
}

fn session_with(img: &RgbImage, dir: &Path) -> Session {
    let (w, h) = img.dimensions();
    std::fs::create_dir_all(dir.join("images")).unwrap();
    img.save(dir.join("images/000000.png")).unwrap();
    let cam = Camera::pinhole(w, h, 300.0, 300.0, w as f64 / 2.0, h as f64 / 2.0);
    let mut meta = SessionMeta::new(
        "seg",
        cam,
        ksi_core::session::SessionSource { kind: "images".into(), uri: None, generator: None, seed: None, description: None },
    );
    meta.frames.push(ksi_core::session::Frame { timestamp: 0.0, image: "images/000000.png".into(), depth: None });
    Session::create(dir, meta).unwrap()
}

#[test]
fn segment_session_merges_without_clobbering_human_work() {
    let tmp = tempfile::tempdir().unwrap();
    let yolo =
        YoloSeg::from_model(OnnxModel::from_bytes(&constant_yolo("{0: 'trunk', 1: 'building'}", &anchors(), 4, 2), "c").unwrap()).unwrap();
    let img = RgbImage::new(128, 64);
    let session = session_with(&img, tmp.path());
    // Existing: a manual pole, an untouched old prediction, an accepted old prediction.
    let mut small = Mask::new(128, 64);
    small.set(3, 3, true);
    let mut a = ImageAnnotations::new("images/000000.png", 128, 64);
    a.instances.push(Instance::from_mask(1, Class::Pole, None, Source::Manual, &small));
    a.instances.push(Instance::from_mask(2, Class::Trunk, None, Source::Model, &small));
    let mut accepted = Instance::from_mask(7, Class::Building, None, Source::Model, &small);
    accepted.review = Review::Accepted;
    a.instances.push(accepted);
    session.write_annotations(0, &a).unwrap();

    let r = segment_session(tmp.path(), &yolo, MergeMode::Merge, false).unwrap();
    assert_eq!((r.images, r.predicted, r.kept, r.replaced), (1, 2, 2, 1));
    let merged = session.read_annotations(0).unwrap().unwrap();
    let ids: Vec<(u32, Source)> = merged.instances.iter().map(|i| (i.id, i.source)).collect();
    assert_eq!(ids, vec![(1, Source::Manual), (7, Source::Model), (8, Source::Model), (9, Source::Model)]);
    assert_eq!(merged.instances[2].score, Some(0.9));
    assert_eq!(merged.instances[2].review, Review::Pending);
    assert_eq!(merged.instances[2].area, Some(32 * 32));

    // Running again replaces only its own untouched predictions.
    let r = segment_session(tmp.path(), &yolo, MergeMode::Merge, false).unwrap();
    assert_eq!((r.kept, r.replaced), (2, 2));
    assert_eq!(session.read_annotations(0).unwrap().unwrap().instances.len(), 4);

    // Issue 18 item 1: a person corrects prediction #8's class (the annotator makes an edited
    // prediction `manual`); re-running keeps it and does not add the model's version again.
    let mut edited = session.read_annotations(0).unwrap().unwrap();
    let k = edited.instances.iter().position(|i| i.id == 8).unwrap();
    edited.instances[k].source = Source::Manual;
    edited.instances[k].class = Class::Pole;
    session.write_annotations(0, &edited).unwrap();
    let r = segment_session(tmp.path(), &yolo, MergeMode::Merge, false).unwrap();
    assert_eq!((r.kept, r.replaced, r.duplicates, r.predicted), (3, 1, 1, 1), "{r:?}");
    let again = session.read_annotations(0).unwrap().unwrap();
    assert_eq!(again.instances.len(), 4);
    assert!(again.instances.iter().any(|i| i.id == 8 && i.class == Class::Pole && i.source == Source::Manual));

    let r = segment_session(tmp.path(), &yolo, MergeMode::Overwrite, false).unwrap();
    assert_eq!(r.replaced, 4);
    let over = session.read_annotations(0).unwrap().unwrap();
    assert_eq!(over.instances.len(), 2);
    assert!(over.instances.iter().all(|i| i.source == Source::Model));

    // segment_image alone.
    let one = segment_image(&yolo, &img).unwrap();
    assert_eq!((one.width, one.height, one.instances.len()), (128, 64, 2));
}

#[test]
fn segment_session_rejects_annotations_of_the_wrong_size() {
    let tmp = tempfile::tempdir().unwrap();
    let yolo =
        YoloSeg::from_model(OnnxModel::from_bytes(&constant_yolo("{0: 'trunk', 1: 'building'}", &anchors(), 4, 2), "c").unwrap()).unwrap();
    session_with(&RgbImage::new(128, 64), tmp.path());
    // A hand-edited annotation file whose mask is 64x32 while the image is 128x64.
    let mut a = ImageAnnotations::new("images/000000.png", 128, 64);
    let mut inst = Instance::from_mask(1, Class::Pole, None, Source::Manual, &Mask::new(64, 32));
    inst.bbox = None;
    a.instances.push(inst);
    std::fs::create_dir_all(tmp.path().join("annotations")).unwrap();
    std::fs::write(tmp.path().join("annotations/000000.json"), serde_json::to_vec(&a).unwrap()).unwrap();
    let e = segment_session(tmp.path(), &yolo, MergeMode::Merge, false).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("000000.json") && msg.contains("rle.size"), "{msg}");
}

/// Runs from several threads at once share the model's session pool (more than one session on
/// tract) and give exactly the detections of one run after another.
#[test]
fn concurrent_predictions_equal_sequential_ones() {
    let yolo = YoloSeg::load(&fixture("model.onnx")).unwrap();
    let img = ksi_core::image_io::read_rgb(&fixture("image.png")).unwrap();
    let flipped = image::imageops::flip_horizontal(&img);
    let want = [yolo.predict(&img).unwrap(), yolo.predict(&flipped).unwrap()];
    assert!(!want[0].is_empty() && want[0] != want[1]);
    std::thread::scope(|s| {
        let runs: Vec<_> = (0..4)
            .map(|t| {
                let (yolo, img, flipped) = (&yolo, &img, &flipped);
                s.spawn(move || (0..2).map(|k| yolo.predict(if (t + k) % 2 == 0 { img } else { flipped }).unwrap()).collect::<Vec<_>>())
            })
            .collect();
        for (t, r) in runs.into_iter().enumerate() {
            for (k, got) in r.join().expect("thread").iter().enumerate() {
                assert!(*got == want[(t + k) % 2], "thread {t} run {k} differs from the sequential run");
            }
        }
    });
}

#[test]
fn fixture_matches_ultralytics_predictions() {
    let yolo = YoloSeg::load(&fixture("model.onnx")).unwrap();
    assert_eq!(yolo.class_names(), &Class::ALL.map(Some));
    let img = ksi_core::image_io::read_rgb(&fixture("image.png")).unwrap();
    let expected: serde_json::Value = serde_json::from_slice(&std::fs::read(fixture("expected.json")).unwrap()).unwrap();
    let want = expected["detections"].as_array().unwrap();
    assert!(want.len() >= 10, "fixture has too few detections to mean anything");
    let got = yolo.predict(&img).unwrap();
    assert_eq!(got.len(), want.len(), "detection count");
    let mut used = vec![false; got.len()];
    let mut worst_box = 1.0f32;
    let mut worst_mask = 1.0f64;
    for (k, w) in want.iter().enumerate() {
        let class = Class::from_name(w["class"].as_str().unwrap()).unwrap();
        let b: Vec<f32> = w["bbox"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap() as f32).collect();
        let wb = [b[0], b[1], b[2], b[3]];
        let rle = ksi_core::mask::CocoRle {
            size: [w["mask"]["size"][0].as_u64().unwrap() as u32, w["mask"]["size"][1].as_u64().unwrap() as u32],
            counts: w["mask"]["counts"].as_str().unwrap().to_string(),
        };
        let wm = rle.decode().unwrap();
        let score = w["score"].as_f64().unwrap() as f32;
        // The unused prediction of the same class with the closest score. A random-init model
        // predicts many identical full-image boxes of one class (e.g. four `robot` boxes
        // [0, 0, 640, 360] scoring 0.69 ... 0.31), so box IoU alone cannot pair them.
        let best = got
            .iter()
            .enumerate()
            .filter(|(i, g)| !used[*i] && g.class == class)
            .min_by(|a, b| (a.1.score - score).abs().total_cmp(&(b.1.score - score).abs()))
            .map(|(i, _)| i)
            .unwrap_or_else(|| panic!("expected detection {k} ({class}) has no prediction"));
        used[best] = true;
        let iou = box_iou(got[best].bbox, wb);
        assert!(iou > 0.99, "detection {k} ({class}): box IoU {iou}: {:?} vs {wb:?}", got[best].bbox);
        assert!((got[best].score - score).abs() < 1e-3, "detection {k}: score {} vs {score}", got[best].score);
        let miou = got[best].mask.iou(&wm).unwrap();
        assert!(miou > 0.95, "detection {k} ({class}): mask IoU {miou}");
        worst_box = worst_box.min(iou);
        worst_mask = worst_mask.min(miou);
    }
    eprintln!("{} detections, worst box IoU {worst_box:.5}, worst mask IoU {worst_mask:.5} ({})", got.len(), OnnxModel::backend());
}

#[test]
fn hand_built_model_gives_the_derived_detections() {
    let m = OnnxModel::from_bytes(&constant_yolo("{0: 'trunk', 1: 'building'}", &anchors(), 4, 2), "const-yolo").unwrap();
    let yolo = YoloSeg::from_model(m).unwrap();
    assert_eq!(yolo.class_names(), &[Some(Class::Trunk), Some(Class::Building)]);
    // 128x64 into 64x64: gain 0.5, content 64x32, 16 rows of padding on top.
    let got = yolo.predict(&RgbImage::new(128, 64)).unwrap();
    assert_eq!(got.len(), 2, "{got:?}");
    assert_eq!((got[0].class, got[0].score), (Class::Trunk, 0.9));
    // Letterbox box (12, 24, 28, 40) -> original ((12 - 0) / 0.5, (24 - 16) / 0.5, ...).
    assert_eq!(got[0].bbox, [24.0, 16.0, 56.0, 48.0]);
    // The mask covers letterbox columns 12..28, rows 24..40, i.e. original 24..56 x 16..48
    // (bilinear x2 of a binary mask thresholded at 0.5 keeps the edges in place).
    let mut want = Mask::new(128, 64);
    for y in 16..48 {
        for x in 24..56 {
            want.set(x, y, true);
        }
    }
    assert_eq!(got[0].mask, want);
    assert_eq!((got[1].class, got[1].score), (Class::Building, 0.6));
    assert_eq!(got[1].bbox, [88.0, 24.0, 104.0, 40.0]);
    assert_eq!(got[1].mask.area(), 16 * 16);
    assert_eq!(got[1].mask.bbox(), Some([88.0, 24.0, 16.0, 16.0]));

    // Options: a higher conf keeps only the trunk, a class filter only the building.
    let strict = YoloSeg::from_model(OnnxModel::from_bytes(&constant_yolo("{0: 'trunk', 1: 'building'}", &anchors(), 4, 2), "c").unwrap())
        .unwrap()
        .with_options(YoloOptions { conf: 0.7, ..Default::default() });
    assert_eq!(strict.predict(&RgbImage::new(128, 64)).unwrap().len(), 1);
    let only = YoloSeg::from_model(OnnxModel::from_bytes(&constant_yolo("{0: 'trunk', 1: 'building'}", &anchors(), 4, 2), "c").unwrap())
        .unwrap()
        .with_options(YoloOptions { classes: Some(vec![Class::Building]), ..Default::default() });
    let b = only.predict(&RgbImage::new(128, 64)).unwrap();
    assert_eq!(b.len(), 1);
    assert_eq!(b[0].class, Class::Building);
    // A lower IoU threshold does not revive the suppressed anchor; a higher one does.
    let loose = YoloSeg::from_model(OnnxModel::from_bytes(&constant_yolo("{0: 'trunk', 1: 'building'}", &anchors(), 4, 2), "c").unwrap())
        .unwrap()
        .with_options(YoloOptions { iou: 0.95, ..Default::default() });
    assert_eq!(loose.predict(&RgbImage::new(128, 64)).unwrap().len(), 3);
}
