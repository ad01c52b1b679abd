//! End-to-end: a synthetic world exports to COCO and YOLO, passes the validators and re-imports
//! with the same instances; malformed inputs give clear errors.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ksi_core::{Class, Mask, Session};
use ksi_dataset::coco::{self, Segmentation};
use ksi_dataset::*;

struct World {
    _dir: tempfile::TempDir,
    session: PathBuf,
}

fn world() -> &'static World {
    static W: OnceLock<World> = OnceLock::new();
    W.get_or_init(|| {
        let dir = tempfile::tempdir().expect("tmp");
        let cfg = ksi_sim::SimConfig { max_frames: 3, months: vec![ksi_sim::Month::March], ..ksi_sim::SimConfig::quick() };
        ksi_sim::write_world(&cfg, dir.path(), false).expect("sim");
        let session = dir.path().join("march");
        World { _dir: dir, session }
    })
}

/// (output base name, original masks with classes) of every annotated frame.
fn originals(session: &Path) -> HashMap<String, Vec<(Class, Mask)>> {
    let s = Session::open(session).expect("open");
    let (w, h) = (s.camera().width, s.camera().height);
    let mut out = HashMap::new();
    for i in 0..s.len() {
        let Some(a) = s.read_annotations(i).expect("ann") else {
            continue;
        };
        let v: Vec<(Class, Mask)> =
            a.instances.iter().map(|inst| (inst.class, inst.mask(w, h).expect("mask"))).filter(|(_, m)| m.area() > 0).collect();
        out.insert(format!("{}_{}", s.meta.name, s.meta.frames[i].stem()), v);
    }
    out
}

fn per_class(m: &HashMap<String, Vec<(Class, Mask)>>) -> [usize; 6] {
    let mut c = [0; 6];
    for v in m.values() {
        for (k, _) in v {
            c[k.index()] += 1;
        }
    }
    c
}

/// Imported masks keyed by the original base name (the imported stem ends with it).
fn imported(session: &Path, keys: &[String]) -> HashMap<String, Vec<(Class, Mask)>> {
    let s = Session::open(session).expect("open imported");
    s.validate_files().expect("imported session validates");
    let (w, h) = (s.camera().width, s.camera().height);
    let mut out = HashMap::new();
    for i in 0..s.len() {
        let stem = s.meta.frames[i].stem();
        let key = keys.iter().find(|k| stem.ends_with(k.as_str())).unwrap_or_else(|| panic!("no original for {stem}")).clone();
        let a = s.read_annotations(i).expect("ann").expect("imported annotations");
        assert!(a.instances.iter().all(|x| x.source == ksi_core::annotation::Source::Import));
        out.insert(key, a.instances.iter().map(|inst| (inst.class, inst.mask(w, h).expect("mask"))).collect());
    }
    out
}

#[test]
fn coco_round_trip() {
    let w = world();
    let tmp = tempfile::tempdir().expect("tmp");
    let out = tmp.path().join("coco");
    let summary = export_coco(&[&w.session], &out, &ExportOptions::default()).expect("export");
    eprintln!("{summary}");
    let json = out.join(coco::COCO_FILE);
    let report = validate_coco(&json).expect("validate");
    assert!(report.is_ok(), "{report}");
    eprintln!("{report}");

    let orig = originals(&w.session);
    let keys: Vec<String> = orig.keys().cloned().collect();
    let sess = tmp.path().join("imported");
    let imp = import_coco(&json, &out.join("images"), &sess, &ImportOptions::default()).expect("import");
    eprintln!("{imp}");
    assert_eq!(imp.per_class, per_class(&orig));
    assert_eq!(summary.per_class, per_class(&orig));
    let back = imported(&sess, &keys);

    // Which form each annotation took, in export order.
    let ds = coco::read_coco(&json).expect("read");
    let names: HashMap<u64, String> = ds.images.iter().map(|i| (i.id, i.file_name.trim_end_matches(".png").to_string())).collect();
    let mut forms: HashMap<String, Vec<bool>> = HashMap::new();
    for a in &ds.annotations {
        let is_poly = matches!(a.segmentation, Some(Segmentation::Polygons(_)));
        forms.entry(names[&a.image_id].clone()).or_default().push(is_poly);
    }
    let (mut rle_min, mut poly_min, mut tiny, mut npoly, mut nrle) = (1.0f64, 1.0f64, 0, 0, 0);
    for (k, o) in &orig {
        let b = &back[k];
        assert_eq!(o.len(), b.len(), "{k}");
        for (j, ((c0, m0), (c1, m1))) in o.iter().zip(b).enumerate() {
            assert_eq!(c0, c1);
            let iou = m0.iou(m1).expect("iou");
            if forms[k][j] {
                npoly += 1;
                if m0.area() < 30 {
                    tiny += 1;
                } else {
                    poly_min = poly_min.min(iou);
                }
            } else {
                nrle += 1;
                rle_min = rle_min.min(iou);
            }
        }
    }
    eprintln!("COCO round trip: {nrle} RLE (min IoU {rle_min:.6}), {npoly} polygon (min IoU {poly_min:.6}, {tiny} tiny < 30 px excluded)");
    assert!(nrle > 0 && npoly > 0, "expected both forms in a synthetic world");
    assert!(rle_min > 0.99, "{rle_min}");
    assert!(poly_min > 0.9, "{poly_min}");
    // Stats of the import equal the export's counts.
    let st = summary_of(&sess);
    for c in Class::ALL {
        assert_eq!(st.class_total(c).instances, imp.per_class[c.index()]);
    }
}

fn summary_of(p: &Path) -> Stats {
    ksi_dataset::summary(&[p]).expect("stats")
}

#[test]
fn yolo_round_trip() {
    let w = world();
    let tmp = tempfile::tempdir().expect("tmp");
    let out = tmp.path().join("yolo");
    let split = SplitRule::Custom(std::sync::Arc::new(|_s: &str, stem: &str| match stem.bytes().last().unwrap_or(b'0') % 3 {
        0 => Split::Train,
        1 => Split::Val,
        _ => Split::Test,
    }));
    let summary = export_yolo(&[&w.session], &out, &ExportOptions::default(), &split).expect("export");
    eprintln!("{summary}");
    let report = validate_yolo(&out).expect("validate");
    assert!(report.is_ok(), "{report}");
    let yaml = std::fs::read_to_string(out.join("data.yaml")).expect("yaml");
    assert!(yaml.contains("names:\n  0: building\n  1: pipe"), "{yaml}");
    assert!(summary.splits.iter().all(|&n| n > 0), "{:?}", summary.splits);

    let orig = originals(&w.session);
    let keys: Vec<String> = orig.keys().cloned().collect();
    let sess = tmp.path().join("imported");
    let imp = import_yolo(&out, &sess).expect("import");
    assert_eq!(imp.per_class, per_class(&orig));
    let back = imported(&sess, &keys);
    let (mut min_iou, mut tiny, mut n, mut sum) = (1.0f64, 0, 0, 0.0);
    for (k, o) in &orig {
        let b = &back[k];
        assert_eq!(o.len(), b.len(), "{k}");
        for ((c0, m0), (c1, m1)) in o.iter().zip(b) {
            assert_eq!(c0, c1);
            let iou = m0.iou(m1).expect("iou");
            n += 1;
            sum += iou;
            if m0.area() < 30 {
                tiny += 1;
            } else {
                min_iou = min_iou.min(iou);
            }
        }
    }
    eprintln!("YOLO round trip: {n} instances, mean IoU {:.6}, min IoU {min_iou:.6} ({tiny} tiny < 30 px excluded)", sum / n as f64);
    assert!(min_iou > 0.9, "{min_iou}");
}

fn write(p: &Path, s: &str) {
    std::fs::write(p, s).expect("write");
}

/// A tiny COCO dataset with one 8x6 PNG.
fn tiny_coco(dir: &Path, json: &str) -> PathBuf {
    std::fs::create_dir_all(dir.join("images")).expect("mkdir");
    ksi_core::image_io::write_rgb(&dir.join("images/a.png"), 8, 6, &[0u8; 8 * 6 * 3], 90).expect("png");
    let p = dir.join("ann.json");
    write(&p, json);
    p
}

#[test]
fn coco_import_accepts_roboflow_and_both_rle_forms() {
    let tmp = tempfile::tempdir().expect("tmp");
    // 2x2 square at (2,1): column-major runs in a 6-high image.
    let counts = "[13, 2, 4, 2, 27]";
    let json = format!(
        r#"{{"images": [{{"id": 0, "file_name": "a.png", "width": 8, "height": 6}}],
  "categories": [{{"id": 0, "name": "vineyard-abc", "supercategory": "none"}},
                 {{"id": 1, "name": "Trunk", "supercategory": "vineyard-abc"}},
                 {{"id": 2, "name": "POLE", "supercategory": "vineyard-abc"}}],
  "annotations": [
    {{"id": 0, "image_id": 0, "category_id": 1, "iscrowd": 0, "area": 4, "bbox": [2,1,2,2],
      "segmentation": {{"size": [6, 8], "counts": {counts}}}}},
    {{"id": 1, "image_id": 0, "category_id": 2, "iscrowd": 0, "area": 4,
      "segmentation": [[5, 1, 7, 1, 7, 3, 5, 3]]}},
    {{"id": 2, "image_id": 0, "category_id": 2, "iscrowd": 0,
      "segmentation": {{"size": [6, 8], "counts": "{}"}}}}]}}"#,
        Mask::from_rle_counts(&[13, 2, 4, 2, 27], 8, 6).expect("m").to_rle().counts
    );
    let p = tiny_coco(tmp.path(), &json);
    let s = import_coco(&p, &tmp.path().join("images"), &tmp.path().join("s"), &ImportOptions::default()).expect("import");
    assert_eq!(s.per_class[Class::Trunk.index()], 1);
    assert_eq!(s.per_class[Class::Pole.index()], 2);
    assert_eq!(s.ignored_categories, vec!["vineyard-abc".to_string()]);
    let sess = Session::open(tmp.path().join("s")).expect("open");
    assert_eq!(sess.camera().fx, 8.0);
    let a = sess.read_annotations(0).expect("r").expect("some");
    assert_eq!(a.instances[0].area, Some(4));
    assert_eq!(a.instances[0].bbox, Some([2.0, 1.0, 2.0, 2.0]));
    assert_eq!(a.instances[1].area, Some(4));
}

#[test]
fn coco_import_errors_are_clear() {
    let tmp = tempfile::tempdir().expect("tmp");
    let cats = r#""categories": [{"id": 1, "name": "trunk"}]"#;
    let case = |name: &str, json: &str| -> String {
        let d = tmp.path().join(name);
        let p = tiny_coco(&d, json);
        import_coco(&p, &d.join("images"), &d.join("out"), &ImportOptions::default()).expect_err(name).to_string()
    };
    let e = case("dotdot", &format!(r#"{{"images": [{{"id": 1, "file_name": "../a.png", "width": 8, "height": 6}}], {cats}}}"#));
    assert!(e.contains("images[0]") && e.contains("`..`"), "{e}");
    let e = case("abs", &format!(r#"{{"images": [{{"id": 1, "file_name": "/etc/a.png", "width": 8, "height": 6}}], {cats}}}"#));
    assert!(e.contains("absolute"), "{e}");
    let e = case("badjson", "{\"images\": [\n  {\"id\": 1,, }\n]}");
    assert!(e.contains(":2:") && e.contains("malformed JSON"), "{e}");
    let e = case(
        "unknowncat",
        r#"{"images": [{"id": 1, "file_name": "a.png", "width": 8, "height": 6}],
            "categories": [{"id": 1, "name": "tree"}],
            "annotations": [{"id": 1, "image_id": 1, "category_id": 1, "segmentation": [[0,0,2,0,2,2]]}]}"#,
    );
    assert!(e.contains("`tree`") && e.contains("not a KSI class"), "{e}");
    let e = case(
        "truncated",
        &format!(
            r#"{{"images": [{{"id": 1, "file_name": "a.png", "width": 8, "height": 6}}], {cats},
            "annotations": [{{"id": 7, "image_id": 1, "category_id": 1, "segmentation": {{"size": [6, 8], "counts": "=1"}}}}]}}"#
        ),
    );
    assert!(e.contains("annotations[0] (id 7).segmentation") && e.contains("RLE"), "{e}");
    let e = case(
        "truncated_list",
        &format!(
            r#"{{"images": [{{"id": 1, "file_name": "a.png", "width": 8, "height": 6}}], {cats},
            "annotations": [{{"id": 7, "image_id": 1, "category_id": 1, "segmentation": {{"size": [6, 8], "counts": [13, 2]}}}}]}}"#
        ),
    );
    assert!(e.contains("counts list") && e.contains("sum to 15"), "{e}");
    let e = case("huge", &format!(r#"{{"images": [{{"id": 1, "file_name": "a.png", "width": 100000, "height": 6}}], {cats}}}"#));
    assert!(e.contains("100000x6"), "{e}");
}

#[test]
fn validators_catch_broken_files() {
    let w = world();
    let tmp = tempfile::tempdir().expect("tmp");
    // COCO: area, bbox, duplicate id, crowd.
    let out = tmp.path().join("coco");
    export_coco(&[&w.session], &out, &ExportOptions::default()).expect("export");
    let json = out.join(coco::COCO_FILE);
    let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).expect("read")).expect("json");
    v["annotations"][0]["area"] = serde_json::json!(1);
    v["annotations"][1]["bbox"] = serde_json::json!([0, 0, 1, 1]);
    v["annotations"][2]["id"] = v["annotations"][3]["id"].clone();
    v["annotations"][4]["iscrowd"] = serde_json::json!(2); // crowd (1) with RLE is valid now
    v["annotations"][5]["category_id"] = serde_json::json!(9);
    std::fs::write(&json, serde_json::to_vec(&v).expect("ser")).expect("w");
    let r = validate_coco(&json).expect("validate").to_string();
    for needle in ["area 1 but", "bbox [0.0, 0.0, 1.0, 1.0]", "duplicate annotation id", "iscrowd is 2", "unknown category_id 9"] {
        assert!(r.contains(needle), "missing `{needle}` in {r}");
    }

    // YOLO: one label file with every kind of bad row.
    let out = tmp.path().join("yolo");
    export_yolo(&[&w.session], &out, &ExportOptions::default(), &SplitRule::All(Split::Train)).expect("export");
    let label = std::fs::read_dir(out.join("labels/train")).expect("ls").next().expect("one").expect("entry").path();
    let good = std::fs::read_to_string(&label).expect("read");
    let first = good.lines().next().expect("row").to_string();
    let bad = format!(
        "{first}\n{first}\n0 0.1 0.1 0.2 0.2 1.2 0.3\n0 0.1 -0.1 0.2 0.2 0.3 0.3\n0 0.1 0.1 0.2 0.2 0.3\n0 0.1 0.1 0.2 0.2\n7 0.1 0.1 0.2 0.2 0.3 0.3\n0 0.1 0.1 0.2 0.2 0.3 0.1 0.5\n"
    );
    write(&label, &bad);
    write(&out.join("labels/train/orphan.txt"), "");
    let r = validate_yolo(&out).expect("validate").to_string();
    for needle in [
        "duplicate row",
        "1.2 is outside [0, 1]",
        "-0.1 is outside [0, 1]",
        "odd number of coordinates",
        "a box row",
        "class id 7",
        "label file without an image",
    ] {
        assert!(r.contains(needle), "missing `{needle}` in {r}");
    }
}

#[test]
fn cli_helpers_print_summaries() {
    let w = world();
    let tmp = tempfile::tempdir().expect("tmp");
    let opts = ExportOptions::default();
    let s = export_cmd("yolo", std::slice::from_ref(&w.session), &tmp.path().join("y"), &opts, None).expect("export");
    assert!(s.contains("yolo validation") && s.contains("OK"), "{s}");
    let s = import_cmd("yolo", &tmp.path().join("y"), &tmp.path().join("s"), None).expect("import");
    assert!(s.contains("imported 3 images"), "{s}");
    let s = stats_cmd(std::slice::from_ref(&w.session)).expect("stats");
    assert!(s.contains("march") && s.contains("trunk"), "{s}");
    assert!(export_cmd("voc", std::slice::from_ref(&w.session), &tmp.path().join("v"), &opts, None).is_err());
    assert!(import_cmd("yolo", &tmp.path().join("y"), &tmp.path().join("s"), None).is_err(), "no clobber");
}

#[test]
fn simplification_reduces_vertices_and_keeps_iou() {
    use ksi_dataset::contour;
    let w = world();
    let orig = originals(&w.session);
    let (mut v0, mut v5, mut worst, mut n) = (0usize, 0usize, 1.0f64, 0);
    for masks in orig.values() {
        for (_, m) in masks {
            let rings = contour::trace(m);
            if !rings.holes.is_empty() || m.area() < 30 {
                continue;
            }
            n += 1;
            v0 += rings.vertices();
            let polys: Vec<Vec<f64>> =
                rings.outers.iter().map(|r| contour::simplify_ring(r, 0.5).iter().flat_map(|p| [p[0], p[1]]).collect()).collect();
            v5 += polys.iter().map(|p| p.len() / 2).sum::<usize>();
            let d = coco::decode_segmentation(&Segmentation::Polygons(polys), m.width(), m.height()).expect("decode");
            worst = worst.min(d.iou(m).expect("iou"));
        }
    }
    eprintln!("simplify 0.5 px: {n} masks, {v0} -> {v5} vertices, worst pycocotools-fill IoU {worst:.6}");
    assert!(v5 < v0, "{v5} vs {v0}");
    assert!(worst > 0.9, "{worst}");
}

#[test]
fn panoptic_export_matches_the_front_most_instances() {
    let w = world();
    let tmp = tempfile::tempdir().expect("tmp");
    let out = tmp.path().join("pan");
    let summary = export_panoptic(&[&w.session], &out, &ExportOptions::default()).expect("export");
    let json = out.join(panoptic::PANOPTIC_FILE);
    let report = validate_panoptic(&json).expect("validate");
    assert!(report.is_ok(), "{report}");
    assert!(summary.instances > 0);
    let ds: panoptic::PanopticDataset = serde_json::from_slice(&std::fs::read(&json).expect("read")).expect("parse");
    assert!(ds.categories.iter().all(|c| c.isthing == 1));
    // Every pixel's category equals the class of the front-most instance of the session's own annotations.
    let s = Session::open(&w.session).expect("open");
    let mut checked = 0;
    for (i, frame) in s.meta.frames.iter().enumerate() {
        let Some(a) = s.read_annotations(i).expect("ann") else { continue };
        let raster = a.index_raster().expect("raster");
        let rec = ds.annotations.iter().find(|r| r.file_name.ends_with(&format!("{}.png", frame.stem()))).expect("record for frame");
        let cat_of: HashMap<u32, u64> = rec.segments_info.iter().map(|s| (s.id, s.category_id)).collect();
        let png = image::open(out.join(panoptic::PANOPTIC_DIR).join(&rec.file_name)).expect("png").to_rgb8();
        for (k, p) in png.pixels().enumerate() {
            let id = panoptic::rgb_to_id(p.0);
            let want = match raster[k] {
                0 => None,
                j => Some(a.instances[j as usize - 1].class.index() as u64 + 1),
            };
            assert_eq!(if id == 0 { None } else { Some(cat_of[&id]) }, want, "pixel {k} of {}", rec.file_name);
            checked += 1;
        }
    }
    assert!(checked > 0);
    // A segment whose area disagrees with its PNG is reported.
    let mut broken = ds.clone();
    broken.annotations[0].segments_info[0].area += 1;
    std::fs::write(&json, serde_json::to_vec(&broken).expect("json")).expect("write");
    let r = validate_panoptic(&json).expect("validate");
    assert!(!r.is_ok() && r.to_string().contains("area"), "{r}");
}
