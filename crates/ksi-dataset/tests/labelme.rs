//! Issue 18: labelme JSON export/import (pixel-exact round trip, labelme's own shape types,
//! errors that name file and shape) and plain image folders of mixed sizes (import, COCO and
//! YOLO export with each image's own size).

use std::collections::HashMap;
use std::io::Cursor;
use std::path::{Path, PathBuf};

use base64::Engine as _;
use ksi_core::annotation::{ImageStatus, Instance, Review, Source};
use ksi_core::mask::Polygon;
use ksi_core::session::{Frame, SessionMeta, SessionSource};
use ksi_core::{Camera, Class, ImageAnnotations, Mask, Session};
use ksi_dataset::*;

fn write_png(path: &Path, w: u32, h: u32) {
    let rgb: Vec<u8> = (0..w * h * 3).map(|i| (i * 7 % 251) as u8).collect();
    ksi_core::image_io::write_rgb(path, w, h, &rgb, 90).expect("write image");
}

fn poly(outer: &[[f64; 2]]) -> Polygon {
    Polygon { outer: outer.to_vec(), holes: Vec::new() }
}

fn polygon_instance(id: u32, class: Class, track: Option<u64>, polys: Vec<Polygon>, w: u32, h: u32) -> Instance {
    let mask = ksi_core::mask::rasterize_polygons(&polys, w, h);
    let mut inst = Instance::from_mask(id, class, track, Source::Manual, &mask);
    inst.rle = None;
    inst.polygons = polys;
    inst.review = Review::Accepted;
    inst
}

fn raster_instance(id: u32, class: Class, track: Option<u64>, mask: &Mask) -> Instance {
    let mut inst = Instance::from_mask(id, class, track, Source::Manual, mask);
    inst.review = Review::Accepted;
    inst
}

/// A session of two frames of different sizes (64x48 and 40x30) with every kind of instance the
/// labelme export distinguishes.
fn mixed_session(dir: &Path) -> PathBuf {
    let root = dir.join("hand");
    std::fs::create_dir_all(root.join("images")).expect("mkdir");
    write_png(&root.join("images/a.png"), 64, 48);
    write_png(&root.join("images/b.png"), 40, 30);
    let cam = Camera::pinhole(64, 48, 64.0, 64.0, 32.0, 24.0);
    let mut meta =
        SessionMeta::new("hand", cam, SessionSource { kind: "images".into(), uri: None, generator: None, seed: None, description: None });
    meta.push_frame_sized(Frame { timestamp: 0.0, image: "images/a.png".into(), depth: None }, 64, 48);
    meta.push_frame_sized(Frame { timestamp: 1.0, image: "images/b.png".into(), depth: None }, 40, 30);
    let s = Session::create(&root, meta).expect("session");
    assert_eq!(s.frame_size(1), (40, 30));

    let (w, h) = (64, 48);
    let mut a = ImageAnnotations::new("images/a.png", w, h);
    a.status = ImageStatus::Annotated;
    // Non-integer vertices: the fill is the continuous-convention one.
    a.instances.push(polygon_instance(1, Class::Trunk, Some(5), vec![poly(&[[3.3, 2.7], [14.6, 4.1], [9.2, 20.8]])], w, h));
    // Two parts with a track id: two polygon shapes of one group.
    a.instances.push(polygon_instance(
        2,
        Class::Pole,
        Some(7),
        vec![poly(&[[20.0, 2.0], [24.0, 2.0], [24.0, 18.0], [20.0, 18.0]]), poly(&[[27.5, 2.5], [30.5, 2.5], [29.0, 9.5]])],
        w,
        h,
    ));
    // A raster blob without holes (no track): its traced outline.
    let mut blob = Mask::new(w, h);
    for (c, r) in [(40, 5), (41, 5), (41, 6), (42, 6), (42, 7), (43, 7), (40, 6), (44, 8), (43, 8)] {
        blob.set(c, r, true);
    }
    a.instances.push(raster_instance(3, Class::Building, None, &blob));
    // A polygon with a hole: one mask shape.
    let holed = Polygon {
        outer: vec![[2.0, 26.0], [22.0, 26.0], [22.0, 44.0], [2.0, 44.0]],
        holes: vec![vec![[8.0, 30.0], [14.0, 30.0], [11.0, 38.0]]],
    };
    a.instances.push(polygon_instance(4, Class::Pipe, Some(9), vec![holed], w, h));
    // Two raster parts without a track id: one mask shape (no group to join them).
    let mut two = Mask::new(w, h);
    for c in 30..34 {
        two.set(c, 30, true);
        two.set(c + 10, 40, true);
    }
    a.instances.push(raster_instance(5, Class::Vehicle, None, &two));
    // In front (z-order) of the trunk, overlapping it.
    let mut front = polygon_instance(6, Class::Robot, Some(11), vec![poly(&[[8.0, 8.0], [16.0, 8.0], [16.0, 16.0], [8.0, 16.0]])], w, h);
    front.z_order = 3;
    a.instances.push(front);
    s.write_annotations(0, &a).expect("ann a");

    let mut b = ImageAnnotations::new("images/b.png", 40, 30);
    b.status = ImageStatus::Annotated;
    b.instances.push(polygon_instance(1, Class::Trunk, Some(5), vec![poly(&[[1.0, 1.0], [38.5, 3.0], [20.0, 28.7]])], 40, 30));
    s.write_annotations(1, &b).expect("ann b");
    root
}

/// Per frame image name: (class, track id, mask) of every instance in drawing order.
type Masks = Vec<(Class, Option<u64>, Mask)>;

fn masks_of(session: &Path) -> HashMap<String, Masks> {
    let s = Session::open(session).expect("open");
    let mut out = HashMap::new();
    for i in 0..s.len() {
        let Some(a) = s.read_annotations(i).expect("read") else { continue };
        let mut insts: Vec<&Instance> = a.instances.iter().collect();
        insts.sort_by_key(|x| x.z_order);
        let (w, h) = s.frame_size(i);
        out.insert(s.meta.frames[i].stem(), insts.iter().map(|x| (x.class, x.track_id, x.mask(w, h).expect("mask"))).collect());
    }
    out
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(p).expect("read")).expect("json")
}

#[test]
fn labelme_round_trip_is_pixel_exact_and_keeps_each_frames_size() {
    let tmp = tempfile::tempdir().expect("tmp");
    let session = mixed_session(tmp.path());
    let out = tmp.path().join("lm");
    let summary = export_cmd("labelme", std::slice::from_ref(&session), &out, &ExportOptions::default(), None).expect("export");
    assert!(summary.contains("labelme export"), "{summary}");

    // Files as labelme writes them: JSON beside its image, relative imagePath, no imageData.
    let a = json(&out.join("hand_a.json"));
    assert_eq!(a["version"], "5.5.0");
    assert_eq!(a["imagePath"], "hand_a.png");
    assert!(a["imageData"].is_null());
    assert_eq!((a["imageWidth"].as_u64(), a["imageHeight"].as_u64()), (Some(64), Some(48)));
    assert!(out.join("hand_a.png").is_file() && out.join("hand_b.png").is_file());
    let b = json(&out.join("hand_b.json"));
    assert_eq!((b["imageWidth"].as_u64(), b["imageHeight"].as_u64()), (Some(40), Some(30)), "frame b's own size");
    let shapes = a["shapes"].as_array().expect("shapes");
    let kinds: Vec<(&str, &str, Option<i64>)> = shapes
        .iter()
        .map(|s| (s["label"].as_str().unwrap_or(""), s["shape_type"].as_str().unwrap_or(""), s["group_id"].as_i64()))
        .collect();
    assert_eq!(
        kinds,
        [
            ("trunk", "polygon", Some(5)),
            ("pole", "polygon", Some(7)),
            ("pole", "polygon", Some(7)),
            ("building", "polygon", None),
            ("pipe", "mask", Some(9)),
            ("vehicle", "mask", None),
            ("robot", "polygon", Some(11)), // front-most last
        ]
    );
    // Polygon vertices are the session's, unchanged.
    assert_eq!(shapes[0]["points"], serde_json::json!([[3.3, 2.7], [14.6, 4.1], [9.2, 20.8]]));
    // The mask shape's box is inclusive pixels and its PNG covers exactly that box.
    let pipe = &shapes[4];
    assert_eq!(pipe["points"], serde_json::json!([[2.0, 26.0], [21.0, 43.0]]));
    let png = base64::engine::general_purpose::STANDARD.decode(pipe["mask"].as_str().expect("mask")).expect("b64");
    let img = image::load_from_memory(&png).expect("png").to_luma8();
    assert_eq!(img.dimensions(), (20, 18));
    assert_eq!(img.get_pixel(11 - 2, 33 - 26)[0], 0, "the hole is background in the PNG");
    assert_eq!(img.get_pixel(0, 0)[0], 255);
    assert!(validate_cmd("labelme", &out).is_ok());

    let back = tmp.path().join("back");
    let text = import_cmd("labelme", &out, &back, None).expect("import");
    assert!(text.contains("imported 2 images, 7 instances"), "{text}");
    let s = Session::open(&back).expect("open back");
    assert_eq!((s.frame_size(0), s.frame_size(1)), ((64, 48), (40, 30)), "one session, each frame its own size");
    s.validate_files().expect("valid session");
    let (orig, got) = (masks_of(&session), masks_of(&back));
    for (stem, want) in &orig {
        let have = &got[&format!("hand_{stem}")];
        assert_eq!(have.len(), want.len(), "{stem}: instance count");
        for (k, (x, y)) in have.iter().zip(want).enumerate() {
            assert_eq!((x.0, x.1), (y.0, y.1), "{stem} instance {k}: class and track id");
            assert!(x.2 == y.2, "{stem} instance {k}: mask differs ({:?} vs {:?})", x.2, y.2);
        }
    }
    // Polygon instances come back as polygons with the same vertices (editable in the annotator).
    let a_back = s.read_annotations(0).expect("read").expect("file");
    assert!(a_back.instances[0].rle.is_none());
    assert_eq!(a_back.instances[0].polygons[0].outer, vec![[3.3, 2.7], [14.6, 4.1], [9.2, 20.8]]);
}

#[test]
fn labelme_round_trip_of_a_synthetic_session_gives_the_same_masks() {
    let tmp = tempfile::tempdir().expect("tmp");
    let cfg = ksi_sim::SimConfig {
        seed: 3,
        width: 160,
        height: 90,
        depth: false,
        max_frames: 4,
        months: vec![ksi_sim::Month::March],
        ..ksi_sim::SimConfig::quick()
    };
    ksi_sim::write_world(&cfg, tmp.path(), false).expect("sim");
    let march = tmp.path().join("march");
    let out = tmp.path().join("lm");
    let sum = export_labelme(&[march.as_path()], &out, &ExportOptions::default()).expect("export");
    assert!(sum.instances > 10, "{sum}");
    let back = tmp.path().join("back");
    import_labelme(&out, &back, &LabelmeImportOptions::default()).expect("import");
    let (orig, got) = (masks_of(&march), masks_of(&back));
    assert_eq!(orig.len(), got.len());
    let name = Session::open(&march).expect("open").meta.name;
    for (stem, want) in &orig {
        let have = &got[&format!("{name}_{stem}")];
        let want: Vec<(Class, &Mask)> = want.iter().filter(|m| m.2.area() > 0).map(|m| (m.0, &m.2)).collect();
        let have: Vec<(Class, &Mask)> = have.iter().map(|m| (m.0, &m.2)).collect();
        assert_eq!(have.len(), want.len(), "{stem}");
        assert!(have == want, "{stem}: masks differ after the labelme round trip");
    }
}

fn b64_png(img: image::GrayImage) -> String {
    let mut png = Vec::new();
    image::DynamicImage::ImageLuma8(img).write_to(&mut Cursor::new(&mut png), image::ImageFormat::Png).expect("png");
    base64::engine::general_purpose::STANDARD.encode(png)
}

#[test]
fn labelme_import_reads_labelmes_own_shapes_groups_and_class_map() {
    let tmp = tempfile::tempdir().expect("tmp");
    let dir = tmp.path().join("lm");
    std::fs::create_dir_all(dir.join("more")).expect("mkdir");
    write_png(&dir.join("one.png"), 32, 24);
    write_png(&dir.join("unlabelled.png"), 20, 10);
    // A 4x3 mask crop at (5, 6) with its top-left pixel off.
    let crop = image::GrayImage::from_fn(4, 3, |c, r| image::Luma([if (c, r) == (0, 0) { 0 } else { 1 }]));
    let lm = serde_json::json!({
        "version": "5.4.1", "flags": {}, "imagePath": "one.png", "imageData": null, "imageHeight": 24, "imageWidth": 32,
        "shapes": [
            {"label": "Trunk", "points": [[2, 3], [10, 8]], "group_id": null, "shape_type": "rectangle", "flags": {}},
            {"label": "cordon", "points": [[12, 1], [15, 1], [15, 4]], "group_id": 4, "shape_type": "polygon", "flags": {}},
            {"label": "cordon", "points": [[20, 1], [23, 1], [23, 4], [20, 4]], "group_id": 4, "shape_type": "polygon", "flags": {}},
            {"label": "grass", "points": [[0, 0], [5, 0], [5, 5]], "group_id": null, "shape_type": "polygon", "flags": {}},
            {"label": "pole", "points": [[25, 12], [25, 16]], "group_id": null, "shape_type": "circle", "flags": {}},
            {"label": "pipe", "points": [[5, 6], [8, 8]], "group_id": 2, "shape_type": "mask", "flags": {}, "mask": b64_png(crop)},
            {"label": "pipe", "points": [[1, 20], [30, 20]], "group_id": null, "shape_type": "line", "flags": {}}
        ]
    });
    std::fs::write(dir.join("one.json"), serde_json::to_vec(&lm).expect("json")).expect("write");
    // An image embedded as imageData whose file is gone, in a sub-folder.
    let mut embedded = Vec::new();
    image::DynamicImage::ImageRgb8(image::RgbImage::new(12, 8))
        .write_to(&mut Cursor::new(&mut embedded), image::ImageFormat::Png)
        .expect("png");
    let lm2 = serde_json::json!({
        "version": "5.4.1", "flags": {}, "imagePath": "gone.png", "imageHeight": 8, "imageWidth": 12,
        "imageData": base64::engine::general_purpose::STANDARD.encode(&embedded),
        "shapes": [{"label": "robot", "points": [[1, 1], [6, 1], [6, 6]], "group_id": null, "shape_type": "polygon", "flags": {"iscrowd": true}}]
    });
    std::fs::write(dir.join("more/two.json"), serde_json::to_vec(&lm2).expect("json")).expect("write");

    let out = tmp.path().join("s");
    let text = import_cmd_with_map("labelme", &dir, &out, None, "cordon=trunk,grass=-").expect("import");
    assert!(text.contains("imported 3 images, 5 instances"), "{text}");
    assert!(text.contains("a `line` shape has no area") && text.contains("dropped 1 shapes by the class map"), "{text}");
    assert!(text.contains("1 images without annotations"), "{text}");
    let s = Session::open(&out).expect("open");
    let stems: Vec<String> = s.meta.frames.iter().map(|f| f.stem()).collect();
    assert_eq!(stems, ["more_two", "one", "unlabelled"]);
    assert_eq!(s.frame_size(0), (12, 8));
    assert_eq!(s.frame_size(2), (20, 10));
    assert!(s.read_annotations(2).expect("read").is_none(), "an image without a JSON is an unlabelled frame");
    let two = s.read_annotations(0).expect("read").expect("two");
    assert!(two.instances[0].iscrowd && two.instances[0].class == Class::Robot);
    let a = s.read_annotations(1).expect("read").expect("one");
    let m = |k: usize| a.instances[k].mask(32, 24).expect("mask");
    assert_eq!((a.instances[0].class, m(0).area(), m(0).bbox()), (Class::Trunk, 40, Some([2.0, 3.0, 8.0, 5.0])), "rectangle");
    assert_eq!((a.instances[1].class, a.instances[1].track_id, a.instances[1].polygons.len()), (Class::Trunk, Some(4), 2), "grouped");
    let tri = ksi_core::mask::rasterize_polygons(&[poly(&[[12.0, 1.0], [15.0, 1.0], [15.0, 4.0]])], 32, 24).area();
    assert_eq!(m(1).area(), tri + 9, "the union of the group's two polygons");
    let circle = m(2);
    assert_eq!(a.instances[2].class, Class::Pole);
    assert!(circle.get(25, 14) && circle.area() > 40 && circle.area() < 55, "circle of radius 4: {}", circle.area());
    let pipe = m(3);
    assert_eq!((pipe.area(), pipe.get(5, 6), pipe.get(6, 6), pipe.get(8, 8), a.instances[3].track_id), (11, false, true, true, Some(2)));
    assert!(a.instances[3].polygons.is_empty() && a.instances[3].rle.is_some(), "a mask shape makes a raster instance");
}

#[test]
fn labelme_import_errors_name_the_file_and_the_shape() {
    let tmp = tempfile::tempdir().expect("tmp");
    let case = |name: &str, image: Option<(u32, u32)>, body: serde_json::Value| -> String {
        let dir = tmp.path().join(name);
        std::fs::create_dir_all(&dir).expect("mkdir");
        if let Some((w, h)) = image {
            write_png(&dir.join("x.png"), w, h);
        }
        std::fs::write(dir.join("x.json"), serde_json::to_vec(&body).expect("json")).expect("write");
        let e = import_cmd_with_map("labelme", &dir, &tmp.path().join(format!("{name}-out")), None, "").expect_err(name).to_string();
        assert!(e.contains("x.json"), "{name}: the file is named: {e}");
        assert!(!tmp.path().join(format!("{name}-out")).join("session.json").exists(), "{name}: nothing written");
        e
    };
    let file = |shapes: serde_json::Value| serde_json::json!({"imagePath": "x.png", "imageHeight": 10, "imageWidth": 16, "shapes": shapes});
    let tri = serde_json::json!([[1, 1], [5, 1], [5, 5]]);
    let e =
        case("unknown", Some((16, 10)), file(serde_json::json!([{"label": "trunk", "points": tri}, {"label": "cordon", "points": tri}])));
    assert!(e.contains("shapes[1]") && e.contains("`cordon`") && e.contains("--class-map"), "{e}");
    let e = case(
        "two-points",
        Some((16, 10)),
        file(serde_json::json!([{"label": "trunk", "points": [[1, 1], [5, 5]], "shape_type": "polygon"}])),
    );
    assert!(e.contains("shapes[0]") && e.contains("at least 3"), "{e}");
    let e = case("missing", None, file(serde_json::json!([])));
    assert!(e.contains("missing") && e.contains("x.png"), "{e}");
    let e = case("size", Some((20, 10)), file(serde_json::json!([])));
    assert!(e.contains("20x10") && e.contains("16x10"), "{e}");
    let crop = image::GrayImage::new(3, 3);
    let e = case(
        "mask",
        Some((16, 10)),
        file(serde_json::json!([{"label": "pipe", "points": [[1, 1], [4, 4]], "shape_type": "mask", "mask": b64_png(crop)}])),
    );
    assert!(e.contains("shapes[0]") && e.contains("3x3") && e.contains("4x4"), "{e}");
    let e = case("kind", Some((16, 10)), file(serde_json::json!([{"label": "pipe", "points": tri, "shape_type": "blob"}])));
    assert!(e.contains("shapes[0]") && e.contains("`blob`"), "{e}");
    let e = case(
        "outside",
        Some((16, 10)),
        serde_json::json!({"imagePath": "../../etc/x.png", "imageHeight": 10, "imageWidth": 16, "shapes": []}),
    );
    assert!(e.contains("imagePath"), "{e}");
    let dir = tmp.path().join("syntax");
    std::fs::create_dir_all(&dir).expect("mkdir");
    std::fs::write(dir.join("x.json"), b"{\"imagePath\": \"x.png\",\n \"shapes\": [}").expect("write");
    let e = import_cmd("labelme", &dir, &tmp.path().join("syntax-out"), None).expect_err("syntax").to_string();
    assert!(e.contains("x.json:2:"), "line and column: {e}");
    assert!(import_cmd_with_map("labelme", &dir, &tmp.path().join("o"), None, "cordon").is_err(), "bad --class-map");
    assert!(
        import_cmd_with_map("coco", &dir, &tmp.path().join("o"), None, "a=trunk").expect_err("map on coco").to_string().contains("labelme")
    );
}

#[test]
fn labelme_export_refuses_a_non_empty_out_and_overwrites_atomically() {
    let tmp = tempfile::tempdir().expect("tmp");
    let session = mixed_session(tmp.path());
    let out = tmp.path().join("lm");
    std::fs::create_dir_all(&out).expect("mkdir");
    std::fs::write(out.join("old.txt"), b"x").expect("write");
    let e =
        export_cmd("labelme", std::slice::from_ref(&session), &out, &ExportOptions::default(), None).expect_err("non-empty").to_string();
    assert!(e.contains("--overwrite"), "{e}");
    let opts = ExportOptions { overwrite: true, link: LinkMode::Hard, ..ExportOptions::default() };
    export_cmd("labelme", &[session], &out, &opts, None).expect("overwrite");
    assert!(!out.join("old.txt").exists() && out.join("hand_a.json").is_file());
}

#[test]
fn a_plain_folder_of_mixed_size_images_imports_and_exports_with_each_images_size() {
    let tmp = tempfile::tempdir().expect("tmp");
    let dir = tmp.path().join("photos");
    std::fs::create_dir_all(dir.join("sub")).expect("mkdir");
    write_png(&dir.join("a.png"), 64, 48);
    ksi_core::image_io::write_rgb(&dir.join("b.jpg"), 40, 30, &vec![90; 40 * 30 * 3], 90).expect("jpg");
    write_png(&dir.join("sub/c.png"), 50, 70);
    std::fs::write(dir.join("notes.txt"), b"not an image").expect("write");
    let out = tmp.path().join("s");
    let text = import_cmd("images", &dir, &out, None).expect("import images");
    assert!(text.contains("imported 3 images, 0 instances") && text.contains("3 images without annotations"), "{text}");
    let s = Session::open(&out).expect("open");
    assert_eq!(s.meta.source.kind, "images");
    assert_eq!((0..3).map(|i| s.frame_size(i)).collect::<Vec<_>>(), [(64, 48), (40, 30), (50, 70)]);
    s.validate(true).expect("every frame checks against its own size");
    assert!(s.require_one_size().expect_err("mixed").to_string().contains("annotation and export only"));
    // session.json carries the size only where it differs from the camera's.
    let meta = json(&out.join("session.json"));
    assert!(meta["frames"][0].get("width").is_none());
    assert_eq!((meta["frames"][2]["width"].as_u64(), meta["frames"][2]["height"].as_u64()), (Some(50), Some(70)));
    // An annotation of the wrong size is refused, one of the frame's size accepted.
    assert!(s.write_annotations(1, &ImageAnnotations::new("images/b.jpg", 64, 48)).is_err());
    for (i, (w, h)) in [(1usize, (40u32, 30u32)), (2, (50, 70))] {
        let mut a = ImageAnnotations::new(s.meta.frames[i].image.clone(), w, h);
        a.status = ImageStatus::Annotated;
        a.instances.push(polygon_instance(
            1,
            Class::Trunk,
            Some(1),
            vec![poly(&[[2.0, 2.0], [20.0, 2.0], [20.0, 20.0], [2.0, 20.0]])],
            w,
            h,
        ));
        s.write_annotations(i, &a).expect("write");
    }
    let coco = tmp.path().join("coco");
    export_coco(&[out.as_path()], &coco, &ExportOptions::default()).expect("coco");
    let c = json(&coco.join("annotations.json"));
    let sizes: Vec<(u64, u64)> = c["images"]
        .as_array()
        .expect("images")
        .iter()
        .map(|i| (i["width"].as_u64().unwrap_or(0), i["height"].as_u64().unwrap_or(0)))
        .collect();
    assert_eq!(sizes, [(40, 30), (50, 70)], "COCO records each image's own size");
    assert_eq!(c["annotations"][1]["area"].as_f64(), Some(324.0));
    let yolo = tmp.path().join("yolo");
    let opts = ExportOptions::default();
    export_yolo(&[out.as_path()], &yolo, &opts, &SplitRule::All(Split::Train)).expect("yolo");
    let labels: Vec<PathBuf> = ["b", "sub_c"].iter().map(|n| yolo.join(format!("labels/train/s_{n}.txt"))).collect();
    for (p, (w, h)) in labels.iter().zip([(40.0, 30.0), (50.0, 70.0)]) {
        let line = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        let v: Vec<f64> = line.split_whitespace().skip(1).map(|x| x.parse().expect("num")).collect();
        let xs: Vec<f64> = v.iter().step_by(2).map(|x| x * w).collect();
        let ys: Vec<f64> = v.iter().skip(1).step_by(2).map(|y| y * h).collect();
        let (x0, x1) = (xs.iter().cloned().fold(f64::MAX, f64::min), xs.iter().cloned().fold(0.0, f64::max));
        let (y0, y1) = (ys.iter().cloned().fold(f64::MAX, f64::min), ys.iter().cloned().fold(0.0, f64::max));
        assert!(
            (x0 - 2.0).abs() < 1e-3 && (x1 - 20.0).abs() < 1e-3 && (y0 - 2.0).abs() < 1e-3 && (y1 - 20.0).abs() < 1e-3,
            "{}: {line}",
            p.display()
        );
    }
    assert!(validate_cmd("yolo", &yolo).is_ok());
}

#[test]
fn a_plain_image_folder_becomes_a_session_in_place() {
    let tmp = tempfile::tempdir().expect("tmp");
    let dir = tmp.path().join("photos");
    std::fs::create_dir_all(dir.join("sub")).expect("mkdir");
    write_png(&dir.join("a.png"), 64, 48);
    write_png(&dir.join("sub/c.png"), 50, 70);
    assert!(ksi_dataset::images::has_images(&dir));
    let s = ksi_dataset::images::session_in_place(&dir).expect("in place");
    assert_eq!(s.meta.frames.iter().map(|f| f.image.as_str()).collect::<Vec<_>>(), ["a.png", "sub/c.png"]);
    let s = Session::open(&dir).expect("reopen");
    assert_eq!(s.frame_size(1), (50, 70));
    s.validate_files().expect("valid");
    assert!(ksi_dataset::images::session_in_place(&dir).expect_err("twice").to_string().contains("already a session"));
    // Colliding stems and labelme folders are refused with the command to use instead.
    let dup = tmp.path().join("dup");
    std::fs::create_dir_all(dup.join("x")).expect("mkdir");
    write_png(&dup.join("a.png"), 8, 8);
    write_png(&dup.join("x/a.png"), 8, 8);
    let e = ksi_dataset::images::session_in_place(&dup).expect_err("stems").to_string();
    assert!(e.contains("same file stem") && e.contains("--format images"), "{e}");
    std::fs::remove_file(dup.join("x/a.png")).expect("rm");
    std::fs::write(dup.join("a.json"), b"{}").expect("json");
    assert!(ksi_dataset::images::session_in_place(&dup).expect_err("labelme").to_string().contains("--format labelme"));
}

/// labelme's own loader (`LabelFile`) and rasteriser (`shapes_to_label`) on our export, when
/// `KSI_LABELME_PYTHON` names a Python with `labelme` installed (tools/check_labelme.py).
#[test]
fn labelmes_own_loader_reads_the_export() {
    let Ok(py) = std::env::var("KSI_LABELME_PYTHON") else {
        eprintln!("skipped the labelme cross-check: set KSI_LABELME_PYTHON to a Python with `pip install labelme`");
        return;
    };
    let tmp = tempfile::tempdir().expect("tmp");
    let session = mixed_session(tmp.path());
    let out = tmp.path().join("lm");
    export_labelme(&[session.as_path()], &out, &ExportOptions::default()).expect("export");
    let masks = tmp.path().join("masks");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tools/check_labelme.py");
    let o = std::process::Command::new(py).arg(script).arg(&out).arg("--masks").arg(&masks).output().expect("run check_labelme.py");
    let text = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    eprintln!("{text}");
    assert!(o.status.success() && text.contains("loaded 2/2 files"), "check_labelme.py failed:\n{text}");
    // labelme's instance raster against ours (same instance order: first shape of each).
    let orig = masks_of(&session);
    for stem in ["a", "b"] {
        let ins = image::open(masks.join(format!("hand_{stem}.png"))).expect("png").to_luma16();
        let want = &orig[stem];
        let mut ours = vec![0u16; ins.len()];
        for (k, (_, _, m)) in want.iter().enumerate() {
            for (i, v) in m.as_raw().iter().enumerate() {
                if *v != 0 {
                    ours[i] = k as u16 + 1;
                }
            }
        }
        for k in 1..=want.len() as u16 {
            let (a, b): (Vec<bool>, Vec<bool>) = ours.iter().zip(ins.as_raw()).map(|(o, l)| (*o == k, *l == k)).unzip();
            let inter = a.iter().zip(&b).filter(|(x, y)| **x && **y).count() as f64;
            let union = a.iter().zip(&b).filter(|(x, y)| **x || **y).count() as f64;
            let iou = inter / union.max(1.0);
            let mask_shape = stem == "a" && matches!(k, 4 | 5); // the holed pipe and the two-part vehicle
            eprintln!("{stem} instance {k}: IoU {iou:.3} with labelme's raster{}", if mask_shape { " (mask shape)" } else { "" });
            if mask_shape {
                assert!(a == b, "{stem} instance {k}: labelme's mask-shape pixels differ from ours");
            } else {
                // labelme's PIL fill samples pixel (c, r) at (c, r), not at its centre, and draws
                // the outline too: its polygons are shifted by up to half a pixel and about a
                // pixel larger. Nearly all of our pixels are this instance's (or a later one's), and
                // nearly all of labelme's lie within 2 px of ours (a sharp tip may reach further).
                let lost = ours.iter().zip(ins.as_raw()).filter(|(o, l)| **o == k && **l < k).count();
                let area = a.iter().filter(|x| **x).count();
                let own = &want[k as usize - 1].2;
                let (w, h) = (own.width() as i64, own.height() as i64);
                let far = (0..w * h)
                    .filter(|&i| b[i as usize])
                    .filter(|&i| !(-2..=2).any(|dy| (-2..=2).any(|dx| own.get(i % w + dx, i / w + dy))))
                    .count();
                eprintln!("  {lost} of our {area} pixels are not labelme's; {far} of labelme's are more than 2 px from ours");
                assert!(
                    lost * 20 <= area && far * 20 <= area,
                    "{stem} instance {k}: {lost} of our {area} pixels not labelme's, {far} beyond 2 px"
                );
            }
        }
    }
}
