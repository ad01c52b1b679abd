//! Issue 17: the dataset commands fail loudly on bad input, write clean, movable outputs and
//! split leak-free. Every test builds its own fresh synthetic world (seed 11, March +
//! September) and copies sessions before damaging them.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ksi_core::{Class, Session};
use ksi_dataset::*;

struct World {
    /// Keeps the world folder alive for the whole test binary.
    #[allow(dead_code)]
    dir: tempfile::TempDir,
    march: PathBuf,
    september: PathBuf,
}

fn world() -> &'static World {
    static W: OnceLock<World> = OnceLock::new();
    W.get_or_init(|| {
        let dir = tempfile::tempdir().expect("tmp");
        let cfg = ksi_sim::SimConfig { seed: 11, width: 160, height: 90, depth: false, max_frames: 20, ..ksi_sim::SimConfig::quick() };
        ksi_sim::write_world(&cfg, dir.path(), false).expect("sim");
        World { march: dir.path().join("march"), september: dir.path().join("september"), dir }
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

/// A private copy of March (so a test may damage it).
fn march_copy(tmp: &Path) -> PathBuf {
    let d = tmp.join("march");
    copy_dir(&world().march, &d);
    d
}

fn count_files(dir: &Path, ext: &str) -> usize {
    let mut n = 0;
    if let Ok(rd) = std::fs::read_dir(dir) {
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                n += count_files(&p, ext);
            } else if p.extension().is_some_and(|x| x == ext) {
                n += 1;
            }
        }
    }
    n
}

// 1. Exit codes and input validation.
#[test]
fn export_refuses_damaged_input_frames_by_name_unless_skip_invalid() {
    let tmp = tempfile::tempdir().expect("tmp");
    let m = march_copy(tmp.path());
    let s = Session::open(&m).expect("open");
    std::fs::write(s.image_path(3), b"").expect("truncate"); // `: > 000003.png`
    image::RgbImage::new(10, 10).save(s.image_path(5)).expect("wrong size");
    let names = [s.meta.frames[3].image.clone(), s.meta.frames[5].image.clone()];
    for format in ["coco", "yolo", "panoptic"] {
        let out = tmp.path().join(format!("out-{format}"));
        let err = export_cmd(format, std::slice::from_ref(&m), &out, &ExportOptions::default(), None).expect_err("must fail");
        let text = err.to_string();
        assert!(text.contains(&names[0]) && text.contains(&names[1]), "{format}: {text}");
        assert!(text.contains("10x10 but session.json says 160x90"), "{text}");
        assert!(!out.exists(), "{format}: nothing written on failure");
        let opts = ExportOptions { skip_invalid: true, ..ExportOptions::default() };
        let ok = export_cmd(format, std::slice::from_ref(&m), &out, &opts, None).expect("skip invalid");
        assert!(ok.contains("2 invalid input frames left out") && ok.contains(&names[1]), "{ok}");
        assert!(ok.contains(": OK"), "output validated: {ok}");
    }
}

// 2. Copies by default, links only when asked.
#[cfg(unix)]
#[test]
fn exports_copy_images_by_default_and_link_only_when_asked() {
    use std::os::unix::fs::MetadataExt;
    let tmp = tempfile::tempdir().expect("tmp");
    let m = march_copy(tmp.path());
    let s = Session::open(&m).expect("open");
    let src = s.image_path(0);
    let before = std::fs::read(&src).expect("read");
    let out = tmp.path().join("coco");
    export_coco(&[&m], &out, &ExportOptions::default()).expect("export");
    let exported = out.join("images").join(format!("march_{}.png", s.meta.frames[0].stem()));
    assert_ne!(std::fs::metadata(&exported).expect("meta").ino(), std::fs::metadata(&src).expect("meta").ino());
    std::fs::write(&exported, b"edited in place").expect("edit");
    assert_eq!(std::fs::read(&src).expect("read"), before, "editing an export must not change the session");
    let hard = tmp.path().join("hard");
    export_coco(&[&m], &hard, &ExportOptions { link: LinkMode::Hard, ..Default::default() }).expect("hard");
    let h = hard.join("images").join(format!("march_{}.png", s.meta.frames[0].stem()));
    assert_eq!(std::fs::metadata(&h).expect("meta").ino(), std::fs::metadata(&src).expect("meta").ino());
    let sym = tmp.path().join("sym");
    export_coco(&[&m], &sym, &ExportOptions { link: LinkMode::Sym, ..Default::default() }).expect("sym");
    let l = sym.join("images").join(format!("march_{}.png", s.meta.frames[0].stem()));
    assert!(std::fs::symlink_metadata(&l).expect("meta").file_type().is_symlink());
    assert!(LinkMode::parse("bogus").is_err());
}

// 3. Clean outputs: non-empty --out refused, --overwrite replaces atomically.
#[test]
fn non_empty_out_is_refused_and_overwrite_replaces_the_whole_dataset() {
    let w = world();
    let tmp = tempfile::tempdir().expect("tmp");
    let out = tmp.path().join("yolo");
    let both = export_yolo(&[&w.march, &w.september], &out, &ExportOptions::default(), &SplitRule::All(Split::Train)).expect("both");
    let err = export_yolo(&[&w.march], &out, &ExportOptions::default(), &SplitRule::All(Split::Train)).expect_err("not empty");
    assert!(err.to_string().contains("--overwrite"), "{err}");
    let opts = ExportOptions { overwrite: true, ..Default::default() };
    let march = export_yolo(&[&w.march], &out, &opts, &SplitRule::All(Split::Train)).expect("overwrite");
    assert!(both.images > march.images);
    assert_eq!(validate_yolo(&out).expect("validate").images, march.images, "no image of the old export may remain");
    assert_eq!(count_files(&out.join("labels"), "txt"), march.images);
    // A failing re-export leaves the previous dataset whole, and no staging folder behind.
    let bad = march_copy(tmp.path());
    std::fs::write(Session::open(&bad).expect("open").image_path(0), b"").expect("truncate");
    assert!(export_yolo(&[&bad], &out, &opts, &SplitRule::All(Split::Train)).is_err());
    assert_eq!(validate_yolo(&out).expect("validate").images, march.images);
    let leftovers: Vec<_> =
        std::fs::read_dir(tmp.path()).expect("ls").flatten().filter(|e| e.file_name().to_string_lossy().starts_with('.')).collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

// 4. Movable: no absolute path in data.yaml; a moved dataset validates and imports.
#[test]
fn moved_exports_still_validate_import_and_pass_the_python_tools() {
    let w = world();
    let tmp = tempfile::tempdir().expect("tmp");
    let (yolo, coco) = (tmp.path().join("a/yolo"), tmp.path().join("a/coco"));
    export_yolo(&[&w.march, &w.september], &yolo, &ExportOptions::default(), &SplitRule::default()).expect("yolo");
    export_coco(&[&w.march], &coco, &ExportOptions::default()).expect("coco");
    let yaml = std::fs::read_to_string(yolo.join("data.yaml")).expect("yaml");
    assert!(!yaml.lines().any(|l| l.starts_with("path:")), "{yaml}");
    std::fs::rename(tmp.path().join("a"), tmp.path().join("moved")).expect("move");
    let (yolo, coco) = (tmp.path().join("moved/yolo"), tmp.path().join("moved/coco"));
    let r = validate_yolo(&yolo).expect("validate");
    assert!(r.is_ok(), "{r}");
    assert!(validate_coco(&coco.join("annotations.json")).expect("coco").is_ok());
    import_yolo(&yolo, &tmp.path().join("back")).expect("import moved");
    // pycocotools + ultralytics on the moved folders, when a Python with them is given.
    match std::env::var("KSI_DATASET_PYTHON") {
        Ok(py) => {
            let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tools/check_exports.py");
            let o = std::process::Command::new(py)
                .arg(script)
                .arg("--coco")
                .arg(coco.join("annotations.json"))
                .arg("--yolo")
                .arg(&yolo)
                .current_dir(tmp.path())
                .output()
                .expect("run check_exports.py");
            let text = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
            eprintln!("{text}");
            assert!(o.status.success(), "check_exports.py failed:\n{text}");
        }
        Err(_) => eprintln!("skipped the Python cross-check: set KSI_DATASET_PYTHON to a Python with pycocotools (and ultralytics)"),
    }
}

/// Camera centre per exported YOLO name (`<session>_<stem>`).
fn centres(sessions: &[&Path]) -> HashMap<String, [f64; 3]> {
    let mut m = HashMap::new();
    for dir in sessions {
        let s = Session::open(dir).expect("open");
        let p = s.read_poses().expect("poses").expect("poses");
        for (i, f) in s.meta.frames.iter().enumerate() {
            let t = p[i].world_from_camera.translation.vector;
            m.insert(format!("{}_{}", s.meta.name, f.stem()), [t.x, t.y, t.z]);
        }
    }
    m
}

fn split_of_files(out: &Path) -> HashMap<String, Split> {
    let mut m = HashMap::new();
    for sp in Split::ALL {
        for e in std::fs::read_dir(out.join("labels").join(sp.name())).expect("labels").flatten() {
            m.insert(e.path().file_stem().expect("stem").to_string_lossy().into_owned(), sp);
        }
    }
    m
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

// 5. Splits: the default export split is the scene plan, across months, with the buffer.
#[test]
fn default_yolo_split_keeps_the_buffer_across_months_and_uses_plans() {
    let w = world();
    let tmp = tempfile::tempdir().expect("tmp");
    let sessions = [w.march.as_path(), w.september.as_path()];
    let out = tmp.path().join("yolo");
    let summary = export_yolo(&sessions, &out, &ExportOptions::default(), &SplitRule::default()).expect("export");
    eprintln!("{summary}");
    let c = centres(&sessions);
    let where_ = split_of_files(&out);
    assert!(where_.values().any(|s| *s == Split::Val) && where_.values().any(|s| *s == Split::Test), "{summary}");
    let buffer = SplitOptions::default().buffer_m;
    let mut nearest = f64::INFINITY;
    for (a, sa) in &where_ {
        for (b, sb) in &where_ {
            if sa != sb {
                nearest = nearest.min(dist(c[a], c[b]));
            }
        }
    }
    assert!(nearest >= buffer, "frames of different splits {nearest:.2} m apart (buffer {buffer} m)");
    assert!(summary.to_string().contains("nearest frame of another split"), "{summary}");
    // `ksi data split` writes the plan; `export --split plan.json` follows it exactly.
    let plan_path = tmp.path().join("plan.json");
    let text =
        split_cmd(&[w.march.clone(), w.september.clone()], &plan_path, &SplitOptions { seed: 5, ..Default::default() }).expect("split");
    assert!(text.contains("train: nearest frame of another split"), "{text}");
    let plan = SplitPlan::read(&plan_path).expect("read");
    let out2 = tmp.path().join("yolo2");
    export_cmd("yolo", &[w.march.clone(), w.september.clone()], &out2, &ExportOptions::default(), Some(&plan_path))
        .expect("export with plan");
    let got = split_of_files(&out2);
    for sc in &plan.scenes {
        for f in &sc.frames {
            let name = format!("{}_{}", f.session, f.stem);
            let want = (!f.buffer).then_some(sc.split);
            if Session::open(if f.session == "march" { &w.march } else { &w.september }).is_ok() {
                assert_eq!(got.get(&name).copied(), want, "{name}");
            }
        }
    }
}

#[test]
fn scenes_group_places_across_months_and_ratios_hold_within_one_scene() {
    let w = world();
    let sessions = [w.march.as_path(), w.september.as_path()];
    for seed in [0u64, 3, 11] {
        let plan = split(&sessions, &SplitOptions { seed, ..SplitOptions::default() }).expect("split");
        let n: usize = plan.assigned.iter().sum();
        let max = plan.max_scene_frames() as f64;
        for k in 0..3 {
            assert!((plan.assigned[k] as f64 - plan.ratios[k] * n as f64).abs() <= max, "seed {seed}: {plan}");
        }
        assert!(plan.assigned[2] > 0, "0.7/0.2/0.1 must give a test split: {plan}");
        // A scene is a place: some scene holds frames of both months.
        assert!(plan.scenes.iter().any(|s| s.frames.iter().any(|f| f.month == "march") && s.frames.iter().any(|f| f.month == "september")));
        // Nearest cross-split distance respects the buffer.
        for d in plan.nearest_m.iter().flatten() {
            assert!(*d >= plan.buffer_m, "{plan}");
        }
    }
}

// 7/8. COCO import: symlinks out of the root, CVAT / Datumaro layouts, --images, shapes, crowd,
// mixed sizes.
fn write(p: &Path, s: &str) {
    std::fs::create_dir_all(p.parent().expect("parent")).expect("mkdir");
    std::fs::write(p, s).expect("write");
}

fn png(p: &Path, w: u32, h: u32) {
    std::fs::create_dir_all(p.parent().expect("parent")).expect("mkdir");
    image::RgbImage::from_pixel(w, h, image::Rgb([9, 9, 9])).save(p).expect("png");
}

const CATS: &str = r#"[{"id":1,"name":"trunk"},{"id":2,"name":"pole"}]"#;

#[cfg(unix)]
#[test]
fn coco_import_refuses_symlinks_out_of_the_dataset() {
    let tmp = tempfile::tempdir().expect("tmp");
    let outside = tmp.path().join("secret.png");
    png(&outside, 8, 8);
    let ds = tmp.path().join("ds");
    std::fs::create_dir_all(ds.join("images")).expect("mkdir");
    std::os::unix::fs::symlink(&outside, ds.join("images/a.png")).expect("symlink");
    write(
        &ds.join("annotations.json"),
        &format!(r#"{{"images":[{{"id":1,"file_name":"a.png","width":8,"height":8}}],"annotations":[],"categories":{CATS}}}"#),
    );
    let err = import_cmd("coco", &ds.join("annotations.json"), &tmp.path().join("s"), None).expect_err("symlink out");
    assert!(err.to_string().contains("outside the dataset folder"), "{err}");
    assert!(!tmp.path().join("s").join("images").exists());
    // Same for YOLO.
    let y = tmp.path().join("y");
    std::fs::create_dir_all(y.join("images/train")).expect("mkdir");
    std::os::unix::fs::symlink(&outside, y.join("images/train/a.png")).expect("symlink");
    write(&y.join("labels/train/a.txt"), "");
    write(&y.join("data.yaml"), "train: images/train\nval: images/train\nnames:\n  0: trunk\n");
    let err = import_yolo(&y, &tmp.path().join("s2")).expect_err("symlink out");
    assert!(err.to_string().contains("outside the dataset folder"), "{err}");
}

#[test]
fn coco_import_reads_cvat_and_datumaro_layouts_skips_shapes_and_keeps_crowd() {
    let tmp = tempfile::tempdir().expect("tmp");
    // CVAT "COCO 1.0": annotations/instances_default.json beside images/; a rectangle with
    // `segmentation: []`, a polyline of 2 points, a polygon and a crowd RLE; two image sizes.
    let cvat = tmp.path().join("cvat");
    png(&cvat.join("images/a.png"), 20, 10);
    png(&cvat.join("images/b.png"), 30, 12);
    let rle = ksi_core::Mask::from_rle_counts(&[20, 30, 150], 20, 10).expect("mask").to_rle();
    write(
        &cvat.join("annotations/instances_default.json"),
        &format!(
            r#"{{"images":[{{"id":1,"file_name":"a.png","width":20,"height":10}},{{"id":2,"file_name":"b.png","width":30,"height":12}}],
            "annotations":[
              {{"id":1,"image_id":1,"category_id":1,"segmentation":[],"bbox":[1,1,4,4],"area":16,"iscrowd":0}},
              {{"id":2,"image_id":1,"category_id":1,"segmentation":[[1,1,5,5]],"area":0,"iscrowd":0}},
              {{"id":3,"image_id":1,"category_id":2,"segmentation":[[2,2,8,2,8,8,2,8]],"area":36,"iscrowd":0}},
              {{"id":4,"image_id":1,"category_id":1,"segmentation":{{"size":[10,20],"counts":"{}"}},"area":30,"iscrowd":1}},
              {{"id":5,"image_id":2,"category_id":2,"segmentation":[[1,1,9,1,9,9]],"area":32,"iscrowd":0}}],
            "categories":{CATS}}}"#,
            rle.counts
        ),
    );
    let session = tmp.path().join("imported");
    let text = import_cmd("coco", &cvat, &session, None).expect("cvat folder");
    eprintln!("{text}");
    assert!(text.contains("skipped 2 annotations") && text.contains("annotations[0] (id 1)") && text.contains("1 crowd"), "{text}");
    let s = Session::open(&session).expect("open");
    assert_eq!((s.camera().width, s.camera().height), (20, 10));
    let a = s.read_annotations(0).expect("read").expect("ann");
    assert_eq!(a.instances.len(), 2);
    let crowd: Vec<_> = a.instances.iter().filter(|i| i.iscrowd).collect();
    assert_eq!(crowd.len(), 1);
    assert_eq!(crowd[0].class, Class::Trunk);
    // The other size went to its own session beside it.
    let other = tmp.path().join("imported-30x12");
    assert_eq!(Session::open(&other).expect("other size").len(), 1);
    // Crowd goes back out as crowd RLE, and the export validates.
    let out = tmp.path().join("coco");
    let sum = export_coco(&[&session], &out, &ExportOptions::default()).expect("export");
    assert_eq!(sum.crowd, 1);
    let ds = coco::read_coco(&out.join("annotations.json")).expect("read");
    let c: Vec<_> = ds.annotations.iter().filter(|a| a.iscrowd == 1).collect();
    assert_eq!(c.len(), 1);
    assert!(matches!(c[0].segmentation, Some(coco::Segmentation::Rle(_))));
    // Datumaro: annotations/instances_train.json + images/train/, and --images DIR.
    let dm = tmp.path().join("datumaro");
    png(&dm.join("images/train/a.png"), 20, 10);
    write(
        &dm.join("annotations/instances_train.json"),
        &format!(r#"{{"images":[{{"id":1,"file_name":"a.png","width":20,"height":10}}],"annotations":[],"categories":{CATS}}}"#),
    );
    import_cmd("coco", &dm, &tmp.path().join("dm-session"), None).expect("datumaro");
    let elsewhere = tmp.path().join("pics");
    png(&elsewhere.join("a.png"), 20, 10);
    let json = tmp.path().join("only.json");
    write(&json, &format!(r#"{{"images":[{{"id":1,"file_name":"a.png","width":20,"height":10}}],"annotations":[],"categories":{CATS}}}"#));
    import_cmd("coco", &json, &tmp.path().join("img-session"), Some(&elsewhere)).expect("--images");
    // An import never mixes into a non-empty folder.
    let err = import_cmd("coco", &json, &tmp.path().join("img-session"), Some(&elsewhere)).expect_err("not empty");
    assert!(err.to_string().contains("not empty"), "{err}");
}

// 11. Smaller items.
#[test]
fn yolo_validate_accepts_datasets_without_test_or_path() {
    let tmp = tempfile::tempdir().expect("tmp");
    let y = tmp.path().join("y");
    png(&y.join("images/train/a.png"), 16, 16);
    write(&y.join("labels/train/a.txt"), "4 0.1 0.1 0.5 0.1 0.5 0.5\n");
    let names: String = Class::ALL.iter().map(|c| format!("  {}: {}\n", c.index(), c.name())).collect();
    write(&y.join("data.yaml"), &format!("train: images/train\nval: images/train\nnames:\n{names}"));
    let r = validate_yolo(&y).expect("validate");
    assert!(r.is_ok(), "{r}");
    // A `path` that leads elsewhere is what breaks ultralytics: reported.
    write(&y.join("data.yaml"), &format!("path: /nonexistent/elsewhere\ntrain: images/train\nval: images/train\nnames:\n{names}"));
    assert!(!validate_yolo(&y).expect("validate").is_ok());
}

#[test]
fn io_errors_name_the_file_once() {
    let tmp = tempfile::tempdir().expect("tmp");
    let err = coco::read_coco(tmp.path()).expect_err("a directory");
    let text = err.to_string();
    assert!(text.contains(&tmp.path().display().to_string()), "{text}");
    assert!(std::error::Error::source(&err).is_none(), "the io error is in the message; chaining it would print it twice");
}
