//! Headless interaction tests of the annotator window (egui_kittest, no GPU): real pointer and
//! key events go through the whole UI, and the assertions read the document and the JSON files
//! on disk. The default accessibility check (every input widget has a name) stays on: it runs
//! after every `Harness::run`.

use std::path::Path;
use std::time::Duration;

use egui::{Event, Key, Modifiers, PointerButton, Pos2, vec2};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use ksi_annotate::bench::synthetic_session;
use ksi_annotate::canvas::to_screen;
use ksi_annotate::{AnnotatorApp, Tool};
use ksi_annotate_core::SaveState;
use ksi_core::annotation::{ImageStatus, Source};
use ksi_core::{Class, ImageAnnotations};

fn harness(dir: &Path) -> Harness<'static, AnnotatorApp> {
    harness_with_step(dir, 0.25)
}

/// The harness runs one frame per queued event, each `step_dt` seconds of egui time (kittest's
/// default is 0.25 s): a double-click needs its two releases within egui's 0.3 s.
fn harness_with_step(dir: &Path, step_dt: f32) -> Harness<'static, AnnotatorApp> {
    let app = AnnotatorApp::open(dir).expect("open");
    let mut h = Harness::builder()
        .with_size(vec2(1500.0, 950.0))
        .with_step_dt(step_dt)
        // Images are decoded (and neighbours prefetched) on a worker thread, and each decoded
        // image requests a repaint: how many steps the UI needs to settle depends on thread timing.
        .with_max_steps(64)
        .build_ui_state(|ui, app: &mut AnnotatorApp| app.ui(ui), app);
    h.run();
    h
}

fn screen(h: &Harness<'_, AnnotatorApp>, p: [f64; 2]) -> Pos2 {
    to_screen(&h.state().screen_from_image(), p)
}

/// A click at `p` with `modifiers` held: egui reads the held modifiers from `ModifiersChanged`
/// events (as winit sends them before the click), not from the button event, so they are pressed
/// before the click's frame and released after it.
fn click_at(h: &mut Harness<'_, AnnotatorApp>, p: Pos2, modifiers: Modifiers) {
    if modifiers != Modifiers::NONE {
        h.event(Event::ModifiersChanged(modifiers));
    }
    h.event(Event::PointerMoved(p));
    h.event(Event::PointerButton { pos: p, button: PointerButton::Primary, pressed: true, modifiers });
    h.event(Event::PointerButton { pos: p, button: PointerButton::Primary, pressed: false, modifiers });
    h.run();
    if modifiers != Modifiers::NONE {
        h.event(Event::ModifiersChanged(Modifiers::NONE));
        h.run();
    }
}

/// Two clicks at one place, queued together (one frame per event: a harness from
/// [`harness_with_step`] with a short step keeps them within egui's double-click delay).
fn double_click_at(h: &mut Harness<'_, AnnotatorApp>, p: Pos2) {
    h.event(Event::PointerMoved(p));
    for _ in 0..2 {
        h.event(Event::PointerButton { pos: p, button: PointerButton::Primary, pressed: true, modifiers: Modifiers::NONE });
        h.event(Event::PointerButton { pos: p, button: PointerButton::Primary, pressed: false, modifiers: Modifiers::NONE });
    }
    h.run();
}

fn drag(h: &mut Harness<'_, AnnotatorApp>, path: &[Pos2]) {
    h.event(Event::PointerMoved(path[0]));
    h.event(Event::PointerButton { pos: path[0], button: PointerButton::Primary, pressed: true, modifiers: Modifiers::NONE });
    for p in &path[1..] {
        h.event(Event::PointerMoved(*p));
    }
    let last = *path.last().expect("path");
    h.event(Event::PointerButton { pos: last, button: PointerButton::Primary, pressed: false, modifiers: Modifiers::NONE });
    h.run();
}

fn key(h: &mut Harness<'_, AnnotatorApp>, modifiers: Modifiers, k: Key) {
    h.key_press_modifiers(modifiers, k);
    h.run();
}

/// Ctrl+M, then waits for the background pre-labelling (the status-bar spinner keeps the UI
/// repainting while it runs, so the harness is stepped, not settled, until it is done).
fn prelabel_and_wait(h: &mut Harness<'_, AnnotatorApp>) {
    h.key_press_modifiers(Modifiers::COMMAND, Key::M);
    h.run_steps(2);
    assert!(h.state_mut().wait_for_jobs(Duration::from_secs(60)), "pre-label finished");
    h.run();
}

fn on_disk(dir: &Path, frame: usize) -> serde_json::Value {
    let p = dir.join(format!("annotations/{frame:06}.json"));
    let bytes = std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    ImageAnnotations::read(&p).expect("valid annotation file");
    serde_json::from_slice(&bytes).expect("json")
}

#[test]
fn draw_polygon_change_class_undo_redo_save() {
    let dir = tempfile::tempdir().expect("tmp");
    synthetic_session(dir.path(), 3, 320, 240, 0, false).expect("session");
    let mut h = harness(dir.path());
    assert_eq!(h.state().frame(), 0);
    key(&mut h, Modifiers::NONE, Key::P);
    assert_eq!(h.state().tool(), Tool::Polygon);
    let pts = [[60.0, 40.0], [200.0, 50.0], [180.0, 200.0], [70.0, 180.0]];
    for p in pts {
        let s = screen(&h, p);
        click_at(&mut h, s, Modifiers::NONE);
    }
    assert_eq!(h.state().doc().draft().map(|d| d.vertices.len()), Some(4));
    assert!(h.state().doc().annotations().instances.is_empty(), "not closed yet");
    // Close by clicking the first vertex.
    let first = screen(&h, pts[0]);
    click_at(&mut h, first, Modifiers::NONE);
    let ann = h.state().doc().annotations().clone();
    assert_eq!(ann.instances.len(), 1);
    let inst = &ann.instances[0];
    assert_eq!((inst.class, inst.source, inst.rle.is_none()), (Class::Trunk, Source::Manual, true));
    let outer = &inst.polygons[0].outer;
    assert_eq!(outer.len(), 4);
    for (a, b) in outer.iter().zip(pts) {
        assert!((a[0] - b[0]).abs() < 0.05 && (a[1] - b[1]).abs() < 0.05, "{a:?} vs {b:?}");
    }
    assert_eq!(h.state().selected(), Some(inst.id), "a closed polygon is selected");

    // Change class with key 2 (pipe).
    key(&mut h, Modifiers::NONE, Key::Num2);
    assert_eq!(h.state().doc().instance(inst.id).map(|i| i.class), Some(Class::Pipe));
    // Undo, redo (both bindings).
    key(&mut h, Modifiers::COMMAND, Key::Z);
    assert_eq!(h.state().doc().instance(inst.id).map(|i| i.class), Some(Class::Trunk));
    key(&mut h, Modifiers::COMMAND | Modifiers::SHIFT, Key::Z);
    assert_eq!(h.state().doc().instance(inst.id).map(|i| i.class), Some(Class::Pipe));
    key(&mut h, Modifiers::COMMAND, Key::Z);
    key(&mut h, Modifiers::COMMAND, Key::Z);
    assert!(h.state().doc().annotations().instances.is_empty(), "undo of the polygon itself");
    key(&mut h, Modifiers::COMMAND, Key::Y);
    key(&mut h, Modifiers::COMMAND, Key::Y);
    assert_eq!(h.state().doc().instance(inst.id).map(|i| i.class), Some(Class::Pipe));

    // Save and read the JSON back.
    assert!(!dir.path().join("annotations/000000.json").exists() || h.state().save_state() != &SaveState::Clean);
    key(&mut h, Modifiers::COMMAND, Key::S);
    assert_eq!(h.state().save_state(), &SaveState::Clean);
    let v = on_disk(dir.path(), 0);
    let insts = v["instances"].as_array().expect("instances");
    assert_eq!(insts.len(), 1);
    assert_eq!(insts[0]["class"], "pipe");
    assert_eq!(insts[0]["source"], "manual");
    assert_eq!(insts[0]["polygons"][0]["outer"].as_array().map(|a| a.len()), Some(4));
    // Shoelace area of the quadrilateral: 18200 px (rasterised: within a pixel row of the outline).
    assert!(insts[0]["area"].as_u64().is_some_and(|a| (17_700..=18_700).contains(&a)), "{}", insts[0]["area"]);
    assert!(!dir.path().join("annotations/.000000.autosave.json").exists(), "journal removed after the save");
}

#[test]
fn brush_stroke_is_one_undo_step_and_eraser_and_hole_cut() {
    let dir = tempfile::tempdir().expect("tmp");
    synthetic_session(dir.path(), 2, 320, 240, 0, false).expect("session");
    let mut h = harness(dir.path());
    key(&mut h, Modifiers::NONE, Key::Num1); // building
    key(&mut h, Modifiers::NONE, Key::B);
    let path: Vec<Pos2> = (0..12).map(|k| screen(&h, [60.0 + 10.0 * k as f64, 120.0])).collect();
    drag(&mut h, &path);
    let ann = h.state().doc().annotations().clone();
    assert_eq!(ann.instances.len(), 1, "one stroke, one new instance");
    let inst = ann.instances[0].clone();
    assert_eq!((inst.class, inst.rle.is_some()), (Class::Building, true));
    let area = inst.area.expect("area");
    let r = h.state().radius();
    // A capsule 110 px long with radius r, minus rounding.
    let expect = 110.0 * 2.0 * r + std::f64::consts::PI * r * r;
    assert!((area as f64 - expect).abs() < 0.1 * expect, "area {area}, expected about {expect:.0}");
    assert_eq!(h.state().doc().undo_len(), 1, "the stroke is one undo step");

    // Radius keys.
    key(&mut h, Modifiers::NONE, Key::CloseBracket);
    assert!(h.state().radius() > r);
    key(&mut h, Modifiers::NONE, Key::OpenBracket);
    assert!((h.state().radius() - r).abs() < 1e-9);

    // Erase a dab in the middle of the stroke.
    key(&mut h, Modifiers::NONE, Key::E);
    let mid = screen(&h, [115.0, 120.0]);
    drag(&mut h, &[mid, mid + vec2(1.0, 0.0)]);
    let a2 = h.state().doc().instance(inst.id).and_then(|i| i.area).expect("area");
    assert!(a2 < area, "erased: {a2} < {area}");

    // Hole: cut a triangle out of the selected raster instance.
    key(&mut h, Modifiers::NONE, Key::H);
    for p in [[65.0, 112.0], [80.0, 112.0], [72.0, 128.0]] {
        let s = screen(&h, p);
        click_at(&mut h, s, Modifiers::NONE);
    }
    key(&mut h, Modifiers::NONE, Key::Enter);
    let a3 = h.state().doc().instance(inst.id).and_then(|i| i.area).expect("area");
    assert!(a3 < a2, "hole cut: {a3} < {a2}");
    assert_eq!(h.state().doc().undo_len(), 3);
    key(&mut h, Modifiers::COMMAND, Key::Z);
    key(&mut h, Modifiers::COMMAND, Key::Z);
    assert_eq!(h.state().doc().instance(inst.id).and_then(|i| i.area), Some(area));
}

#[test]
fn frame_change_saves_marks_annotated_and_navigation_jumps() {
    let dir = tempfile::tempdir().expect("tmp");
    let s = synthetic_session(dir.path(), 4, 320, 240, 2, true).expect("session");
    // Frames 0 and 2 are labelled, 1 and 3 not.
    std::fs::remove_file(s.annotation_path(1)).expect("rm");
    std::fs::remove_file(s.annotation_path(3)).expect("rm");
    let mut h = harness(dir.path());
    assert_eq!(h.state().frame(), 1, "opens at the first unlabelled frame");
    key(&mut h, Modifiers::NONE, Key::B);
    let p = screen(&h, [100.0, 100.0]);
    drag(&mut h, &[p, p + vec2(20.0, 0.0)]);
    key(&mut h, Modifiers::NONE, Key::ArrowRight);
    assert_eq!(h.state().frame(), 2);
    let v = on_disk(dir.path(), 1);
    assert_eq!(v["status"], "annotated", "an edited todo frame becomes annotated when left");
    assert_eq!(v["instances"].as_array().map(|a| a.len()), Some(1));
    key(&mut h, Modifiers::NONE, Key::ArrowLeft);
    assert_eq!(h.state().frame(), 1);
    key(&mut h, Modifiers::NONE, Key::U);
    assert_eq!(h.state().frame(), 3, "next unlabelled");
    // Frame status keys, then the next unreviewed from the start.
    key(&mut h, Modifiers::COMMAND, Key::Num3);
    assert_eq!(h.state().doc().annotations().status, ImageStatus::Reviewed);
    h.state_mut().apply(ksi_annotate::Action::Goto(0));
    h.run();
    key(&mut h, Modifiers::NONE, Key::R);
    assert_eq!(h.state().frame(), 1, "frame 1 is annotated, not reviewed");
    assert!(h.state_mut().wait_for_jobs(Duration::from_secs(10)));
}

#[test]
fn journal_is_recovered_on_restart() {
    let dir = tempfile::tempdir().expect("tmp");
    let s = synthetic_session(dir.path(), 1, 320, 240, 3, true).expect("session");
    let mut newer = ksi_annotate::bench::synthetic_annotations(&s, 0, 5);
    newer.instances[4].class = Class::Robot;
    std::thread::sleep(Duration::from_millis(20));
    ksi_core::io::write_atomic(&dir.path().join("annotations/.000000.autosave.json"), &serde_json::to_vec(&newer).expect("json"))
        .expect("journal");
    let mut h = harness(dir.path());
    assert_eq!(h.state().doc().annotations(), &newer, "the newer journal wins");
    assert!(h.state().message().contains("recovered"), "{}", h.state().message());
    assert_ne!(h.state().save_state(), &SaveState::Clean, "recovered edits are not on disk yet");
    key(&mut h, Modifiers::COMMAND, Key::S);
    assert_eq!(on_disk(dir.path(), 0)["instances"].as_array().map(|a| a.len()), Some(5));
}

#[test]
fn help_overlay_lists_shortcuts_and_prelabel_is_disabled() {
    let dir = tempfile::tempdir().expect("tmp");
    synthetic_session(dir.path(), 1, 320, 240, 0, false).expect("session");
    let mut h = harness(dir.path());
    assert!(h.query_by_label("Keyboard shortcuts").is_none());
    key(&mut h, Modifiers::NONE, Key::F1);
    let _ = h.get_by_label("Keyboard shortcuts");
    for (k, _) in ksi_annotate::shortcuts::SHORTCUTS {
        assert!(h.query_all_by_label(k).next().is_some(), "help lists {k}");
    }
    key(&mut h, Modifiers::NONE, Key::F1);
    assert!(h.query_by_label("Keyboard shortcuts").is_none());
    // Pre-label without a model: the shortcut reports why, nothing changes.
    key(&mut h, Modifiers::COMMAND, Key::M);
    assert!(h.state().error().is_some_and(|e| e.contains("needs a segmentation model")), "{:?}", h.state().error());
    assert!(h.state().doc().annotations().instances.is_empty());
}

#[test]
fn export_coco_from_the_dataset_panel() {
    let dir = tempfile::tempdir().expect("tmp");
    synthetic_session(dir.path(), 3, 320, 240, 4, true).expect("session");
    let out = dir.path().join("export-coco");
    let mut h = harness(dir.path());
    h.state_mut().set_export_dir(&out, false);
    h.run();
    h.get_by_label("Export").click();
    // The status bar shows a spinner while the export runs: step, do not wait to settle.
    h.run_steps(2);
    assert!(h.state_mut().wait_for_jobs(Duration::from_secs(15)), "export finished");
    h.run();
    assert!(h.state().error().is_none(), "{:?}", h.state().error());
    let coco: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("annotations.json")).expect("coco file")).expect("json");
    assert_eq!(coco["images"].as_array().map(|a| a.len()), Some(3));
    assert_eq!(coco["annotations"].as_array().map(|a| a.len()), Some(12));
    // Per-class counts of the dataset panel.
    let st = h.state().stats();
    assert_eq!((st.frames, st.per_class.iter().sum::<u64>()), (3, 12));
}

/// A YOLO-seg-shaped ONNX model on a 64x64 input whose outputs are constants: two boxes
/// (trunk, building) survive NMS, as in ksi-onnx's own tests.
fn constant_yolo() -> Vec<u8> {
    constant_yolo_named("{0: 'trunk', 1: 'building'}")
}

/// [`constant_yolo`] with other class names.
fn constant_yolo_named(names: &str) -> Vec<u8> {
    use ksi_onnx::graph::{Dim, Elem, GraphBuilder, attr_int};
    let cols: [[f32; 7]; 3] =
        [[20.0, 32.0, 16.0, 16.0, 0.9, 0.05, 1.0], [21.0, 32.0, 16.0, 16.0, 0.8, 0.05, 1.0], [48.0, 32.0, 8.0, 8.0, 0.1, 0.6, 1.0]];
    let n = cols.len();
    let mut det = vec![0f32; 7 * n];
    for (i, c) in cols.iter().enumerate() {
        for (k, v) in c.iter().enumerate() {
            det[k * n + i] = *v;
        }
    }
    let mut g = GraphBuilder::new("yolo-constant");
    g.input("images", Elem::F32, &[1.into(), 3.into(), 64.into(), 64.into()]);
    let mean = g.op("ReduceMean", &["images"], vec![attr_int("keepdims", 0)]);
    let zero = g.constant_f32(&[1], vec![0.0]);
    let z = g.op("Mul", &[&mean, &zero], vec![]);
    let det_c = g.constant_f32(&[1, 7, n as i64], det);
    let protos = g.constant_f32(&[1, 1, 16, 16], vec![1.0; 256]);
    g.node("Add", &[&z, &det_c], &["output0"], vec![]);
    g.node("Add", &[&z, &protos], &["output1"], vec![]);
    g.output("output0", Elem::F32, &[Dim::Fixed(1), Dim::Fixed(7), Dim::Fixed(n as i64)]);
    g.output("output1", Elem::F32, &[1.into(), 1.into(), 16.into(), 16.into()]);
    g.metadata("names", names).metadata("imgsz", "[64, 64]");
    g.to_bytes()
}

#[test]
fn prelabel_with_a_yolo_seg_model_adds_pending_model_instances() {
    let dir = tempfile::tempdir().expect("tmp");
    synthetic_session(dir.path(), 1, 320, 240, 0, false).expect("session");
    let model = dir.path().join("yolo.onnx");
    std::fs::write(&model, constant_yolo()).expect("model");
    let labeler = ksi_annotate::YoloPreLabeler::load(&model).expect("load the model");
    let app = AnnotatorApp::open(dir.path()).expect("open").with_prelabeler(Box::new(labeler));
    let mut h = Harness::builder()
        .with_size(vec2(1500.0, 950.0))
        // Images are decoded (and neighbours prefetched) on a worker thread, and each decoded
        // image requests a repaint: how many steps the UI needs to settle depends on thread timing.
        .with_max_steps(64)
        .build_ui_state(|ui, app: &mut AnnotatorApp| app.ui(ui), app);
    h.run();
    // Pre-labelling runs in the background (the window stays responsive).
    prelabel_and_wait(&mut h);
    assert!(h.state().error().is_none(), "{:?}", h.state().error());
    let ann = h.state().doc().annotations().clone();
    assert!(!ann.instances.is_empty(), "the model's detections become instances");
    // Issue 18 item 2: Ctrl+M again replaces its own untouched predictions, never duplicates.
    prelabel_and_wait(&mut h);
    assert_eq!(h.state().doc().annotations(), &ann, "{}", h.state().message());
    assert_eq!(h.state().doc().undo_len(), 1, "the same predictions again change nothing");
    for i in &ann.instances {
        assert_eq!((i.source, i.review), (Source::Model, ksi_core::annotation::Review::Pending), "{i:?}");
        assert!(i.score.is_some_and(|s| s > 0.25) && i.area.is_some_and(|a| a > 0), "{i:?}");
    }
    assert!(ann.instances.iter().any(|i| i.class == Class::Trunk), "the trunk box survives NMS");
    assert_eq!(h.state().doc().undo_len(), 1, "one pre-label, one undo step");
    // Accept with Y: review accepted, source kept.
    key(&mut h, Modifiers::NONE, Key::Y);
    assert!(
        h.state()
            .doc()
            .annotations()
            .instances
            .iter()
            .all(|i| i.review == ksi_core::annotation::Review::Accepted && i.source == Source::Model)
    );
    key(&mut h, Modifiers::COMMAND, Key::Z);
    key(&mut h, Modifiers::COMMAND, Key::Z);
    assert!(h.state().doc().annotations().instances.is_empty());
    // A broken model file: a clear error naming it.
    std::fs::write(&model, b"not onnx").expect("write");
    let e = ksi_annotate::YoloPreLabeler::load(&model).err().expect("error");
    assert!(e.contains("yolo.onnx"), "{e}");
}

#[test]
fn select_tool_drags_vertices_inserts_and_deletes() {
    let dir = tempfile::tempdir().expect("tmp");
    synthetic_session(dir.path(), 1, 320, 240, 0, false).expect("session");
    let mut h = harness(dir.path());
    for p in [[50.0, 50.0], [150.0, 50.0], [150.0, 150.0], [50.0, 150.0]] {
        let s = screen(&h, p);
        click_at(&mut h, s, Modifiers::NONE);
    }
    key(&mut h, Modifiers::NONE, Key::Enter);
    let id = h.state().selected().expect("selected");
    key(&mut h, Modifiers::NONE, Key::V);
    // Drag vertex 2 from (150, 150) to (190, 170).
    let path: Vec<Pos2> = (0..=8).map(|k| screen(&h, [150.0 + 5.0 * k as f64, 150.0 + 2.5 * k as f64])).collect();
    drag(&mut h, &path);
    let v = h.state().doc().instance(id).map(|i| i.polygons[0].outer[2]).expect("vertex");
    assert!((v[0] - 190.0).abs() < 0.1 && (v[1] - 170.0).abs() < 0.1, "{v:?}");
    assert_eq!(h.state().doc().undo_len(), 2, "the vertex drag is one undo step");
    // Ctrl+click on the top edge inserts a vertex there.
    let e = screen(&h, [100.0, 50.5]);
    click_at(&mut h, e, Modifiers::COMMAND);
    let outer = h.state().doc().instance(id).map(|i| i.polygons[0].outer.clone()).expect("ring");
    assert_eq!(outer.len(), 5);
    assert!((outer[1][0] - 100.0).abs() < 0.1 && (outer[1][1] - 50.0).abs() < 0.1, "{outer:?}");
    // Alt+click on it deletes it again.
    let e = screen(&h, outer[1]);
    click_at(&mut h, e, Modifiers::ALT);
    assert_eq!(h.state().doc().instance(id).map(|i| i.polygons[0].outer.len()), Some(4));
    // Drag the body: moves the whole polygon.
    let path: Vec<Pos2> = (0..=5).map(|k| screen(&h, [100.0 + 4.0 * k as f64, 100.0])).collect();
    drag(&mut h, &path);
    let v0 = h.state().doc().instance(id).map(|i| i.polygons[0].outer[0]).expect("vertex");
    assert!((v0[0] - 70.0).abs() < 0.1 && (v0[1] - 50.0).abs() < 0.1, "{v0:?}");
    // Delete removes it; Escape clears the selection first.
    key(&mut h, Modifiers::NONE, Key::Delete);
    assert!(h.state().doc().annotations().instances.is_empty());
}

#[test]
fn failed_save_stays_visible_and_dirty_until_it_works() {
    let dir = tempfile::tempdir().expect("tmp");
    synthetic_session(dir.path(), 1, 320, 240, 0, false).expect("session");
    let mut h = harness(dir.path());
    // After the frame is open, a non-empty directory takes the annotation file's place: the
    // rename of the temporary file cannot replace it, so every save fails.
    let blocker = dir.path().join("annotations/000000.json");
    let _ = std::fs::remove_file(&blocker);
    std::fs::create_dir_all(blocker.join("x")).expect("mkdir");
    key(&mut h, Modifiers::NONE, Key::B);
    let p = screen(&h, [100.0, 100.0]);
    drag(&mut h, &[p, p + vec2(5.0, 0.0)]);
    key(&mut h, Modifiers::COMMAND, Key::S);
    assert!(matches!(h.state().save_state(), SaveState::Failed(_)), "{:?}", h.state().save_state());
    assert!(h.state().error().is_some_and(|e| e.contains("save failed")), "{:?}", h.state().error());
    let _ = h.query_by_label_contains("save failed").expect("the error is shown in the status bar");
    // The journal has the edits.
    assert!(dir.path().join("annotations/.000000.autosave.json").exists());
    std::fs::remove_dir_all(&blocker).expect("rm");
    key(&mut h, Modifiers::COMMAND, Key::S);
    assert_eq!(h.state().save_state(), &SaveState::Clean);
    assert!(h.state().error().is_none());
    assert_eq!(on_disk(dir.path(), 0)["instances"].as_array().map(|a| a.len()), Some(1));
}

#[test]
fn an_unreadable_annotation_file_is_never_overwritten() {
    let dir = tempfile::tempdir().expect("tmp");
    synthetic_session(dir.path(), 1, 320, 240, 0, false).expect("session");
    let file = dir.path().join("annotations/000000.json");
    std::fs::create_dir_all(file.parent().expect("parent")).expect("mkdir");
    std::fs::write(&file, b"{ not json").expect("corrupt");
    let mut h = harness(dir.path());
    assert!(h.state().error().is_some_and(|e| e.contains("000000.json")), "{:?}", h.state().error());
    let _ = h.query_by_label_contains("file unreadable; edits in the journal").expect("the status bar says the frame is not saved");
    key(&mut h, Modifiers::NONE, Key::B);
    let p = screen(&h, [100.0, 100.0]);
    drag(&mut h, &[p, p + vec2(5.0, 0.0)]);
    key(&mut h, Modifiers::COMMAND, Key::S);
    assert!(h.state().error().is_some_and(|e| e.contains("not saving")), "{:?}", h.state().error());
    assert_eq!(std::fs::read(&file).expect("read"), b"{ not json", "the unreadable file is left as it was");
    // Issue 18 item 4: the edits are not lost: they are in the journal, and the user is told.
    let journal = dir.path().join("annotations/.000000.autosave.json");
    let j = ImageAnnotations::read(&journal).expect("the journal holds the edits");
    assert_eq!(j.instances.len(), 1);
    assert!(h.state().error().is_some_and(|e| e.contains("journal")), "{:?}", h.state().error());
    // Leaving the frame is allowed (the edits are safe) and coming back shows them again.
    assert!(matches!(h.state().save_state(), SaveState::JournalOnly(_)), "{:?}", h.state().save_state());
}

/// Two frames; frame 0 labelled with `n` instances without track ids, frame 1 unlabelled.
fn untracked_session(dir: &Path, n: usize) -> ksi_core::Session {
    let s = synthetic_session(dir, 3, 320, 240, n, true).expect("session");
    let mut a = s.read_annotations(0).expect("read").expect("frame 0");
    for i in &mut a.instances {
        i.track_id = None;
    }
    s.write_annotations(0, &a).expect("write");
    std::fs::remove_file(s.annotation_path(1)).expect("rm");
    std::fs::remove_file(s.annotation_path(2)).expect("rm");
    s
}

#[test]
fn copy_previous_twice_then_propagate_never_duplicates() {
    let dir = tempfile::tempdir().expect("tmp");
    untracked_session(dir.path(), 2);
    let mut h = harness(dir.path());
    assert_eq!(h.state().frame(), 1);
    key(&mut h, Modifiers::NONE, Key::C);
    assert_eq!(h.state().doc().annotations().instances.len(), 2);
    key(&mut h, Modifiers::NONE, Key::C);
    assert_eq!(h.state().doc().annotations().instances.len(), 2, "C twice: {}", h.state().message());
    // G from frame 0 into frame 1, which holds the untracked copies.
    key(&mut h, Modifiers::NONE, Key::ArrowLeft);
    assert_eq!(h.state().frame(), 0);
    h.state_mut().apply(ksi_annotate::Action::Propagate);
    assert!(h.state_mut().wait_for_jobs(Duration::from_secs(120)), "propagation finished");
    h.run();
    assert!(h.state().error().is_none(), "{:?}", h.state().error());
    let f1 = ImageAnnotations::read(&dir.path().join("annotations/000001.json")).expect("frame 1");
    assert_eq!(f1.instances.len(), 2, "G after C: {}", h.state().message());
}

#[test]
fn undo_history_survives_a_frame_change() {
    let dir = tempfile::tempdir().expect("tmp");
    synthetic_session(dir.path(), 3, 320, 240, 0, false).expect("session");
    let mut h = harness(dir.path());
    key(&mut h, Modifiers::NONE, Key::B);
    let p = screen(&h, [100.0, 100.0]);
    drag(&mut h, &[p, p + vec2(20.0, 0.0)]);
    assert_eq!(h.state().doc().undo_len(), 1);
    key(&mut h, Modifiers::NONE, Key::ArrowRight);
    key(&mut h, Modifiers::NONE, Key::ArrowLeft);
    assert_eq!(h.state().frame(), 0);
    assert!(h.state().doc().undo_len() >= 1, "the frame's undo history is back");
    key(&mut h, Modifiers::COMMAND, Key::Z);
    key(&mut h, Modifiers::COMMAND, Key::Z);
    assert!(h.state().doc().annotations().instances.is_empty(), "the stroke is undone after coming back");
}

#[test]
fn brush_on_a_polygon_converts_it_explicitly() {
    let dir = tempfile::tempdir().expect("tmp");
    synthetic_session(dir.path(), 1, 320, 240, 0, false).expect("session");
    let mut h = harness(dir.path());
    for p in [[50.0, 50.0], [150.0, 50.0], [150.0, 150.0], [50.0, 150.0]] {
        let s = screen(&h, p);
        click_at(&mut h, s, Modifiers::NONE);
    }
    key(&mut h, Modifiers::NONE, Key::Enter);
    let id = h.state().selected().expect("selected");
    key(&mut h, Modifiers::NONE, Key::B);
    let p = screen(&h, [150.0, 100.0]);
    drag(&mut h, &[p, p + vec2(4.0, 0.0)]);
    assert!(h.state().message().contains("converted"), "{}", h.state().message());
    assert_eq!(h.state().doc().undo_len(), 3, "polygon, conversion, stroke");
    key(&mut h, Modifiers::COMMAND, Key::Z);
    assert!(h.state().doc().instance(id).is_some_and(|i| i.rle.is_some()), "undo of the stroke keeps the conversion");
    key(&mut h, Modifiers::COMMAND, Key::Z);
    assert!(h.state().doc().instance(id).is_some_and(|i| i.rle.is_none() && i.polygons.len() == 1), "the polygon is back");
}

#[test]
fn a_write_by_another_program_is_detected_and_merged() {
    let dir = tempfile::tempdir().expect("tmp");
    let s = synthetic_session(dir.path(), 1, 320, 240, 2, true).expect("session");
    let mut h = harness(dir.path());
    assert_eq!(h.state().doc().annotations().instances.len(), 2);
    // My edit: a brush stroke (a new instance; the autosave may or may not have written it yet).
    key(&mut h, Modifiers::NONE, Key::Escape);
    key(&mut h, Modifiers::NONE, Key::B);
    let p = screen(&h, [20.0, 220.0]);
    drag(&mut h, &[p, p + vec2(10.0, 0.0)]);
    // Another program (say `ksi segment`) adds an instance to the file as it is now.
    let mut theirs = s.read_annotations(0).expect("read").expect("file");
    let mut extra = theirs.instances[0].clone();
    extra.id = 40;
    extra.track_id = Some(99);
    extra.class = Class::Vehicle;
    extra.source = Source::Model;
    theirs.instances.push(extra);
    s.write_annotations(0, &theirs).expect("write");
    let written = std::fs::read(s.annotation_path(0)).expect("read");
    // Then I edit again (a second dab on my stroke's instance, still selected) and save.
    let p2 = screen(&h, [34.0, 220.0]);
    drag(&mut h, &[p2, p2 + vec2(2.0, 0.0)]);
    key(&mut h, Modifiers::COMMAND, Key::S);
    assert!(matches!(h.state().save_state(), SaveState::JournalOnly(_)), "{:?}", h.state().save_state());
    assert_eq!(std::fs::read(s.annotation_path(0)).expect("read"), written, "their write is not overwritten");
    assert!(h.state().external_conflict());
    let _ = h.get_by_label("merge theirs + mine");
    h.state_mut().apply(ksi_annotate::Action::Resolve(ksi_annotate::Resolution::Merge));
    h.run();
    assert_eq!(h.state().save_state(), &SaveState::Clean, "{:?}", h.state().error());
    let merged = ImageAnnotations::read(&s.annotation_path(0)).expect("merged file");
    assert_eq!(
        merged.instances.len(),
        4,
        "theirs 3 + my stroke: {:?}",
        merged.instances.iter().map(|i| (i.id, i.class)).collect::<Vec<_>>()
    );
    assert!(merged.instances.iter().any(|i| i.class == Class::Vehicle));
}

#[test]
fn tab_selects_instances_and_double_click_near_an_edge_inserts_a_vertex() {
    let dir = tempfile::tempdir().expect("tmp");
    synthetic_session(dir.path(), 1, 320, 240, 0, false).expect("session");
    let mut h = harness_with_step(dir.path(), 1.0 / 60.0);
    for p in [[50.0, 50.0], [150.0, 50.0], [150.0, 150.0], [50.0, 150.0]] {
        let s = screen(&h, p);
        click_at(&mut h, s, Modifiers::NONE);
    }
    key(&mut h, Modifiers::NONE, Key::Enter);
    for p in [[200.0, 60.0], [260.0, 60.0], [260.0, 120.0]] {
        let s = screen(&h, p);
        click_at(&mut h, s, Modifiers::NONE);
    }
    key(&mut h, Modifiers::NONE, Key::Enter);
    let (a, b) = (1, 2);
    assert_eq!(h.state().selected(), Some(b));
    key(&mut h, Modifiers::NONE, Key::Tab);
    assert_eq!(h.state().selected(), Some(a), "Tab selects the next instance (wrapping)");
    key(&mut h, Modifiers::NONE, Key::Tab);
    assert_eq!(h.state().selected(), Some(b));
    key(&mut h, Modifiers::SHIFT, Key::Tab);
    assert_eq!(h.state().selected(), Some(a));
    // Keys still reach the app (the focus did not go to the menus): V switches the tool.
    key(&mut h, Modifiers::NONE, Key::V);
    assert_eq!(h.state().tool(), Tool::Select);
    // Double-click 3 screen points outside the top edge of #1 (within the 8 px tolerance).
    let q = screen(&h, [100.0, 50.0]) - vec2(0.0, 3.0);
    click_at(&mut h, q, Modifiers::NONE);
    assert_eq!(h.state().selected(), Some(a), "a click just outside the edge keeps the selection");
    assert_eq!(h.state().doc().instance(a).map(|i| i.polygons[0].outer.len()), Some(4), "a single click inserts nothing");
    // Half a second later (over egui's double-click delay), a double-click.
    for _ in 0..30 {
        h.step();
    }
    double_click_at(&mut h, q);
    assert_eq!(h.state().selected(), Some(a), "still selected");
    assert_eq!(h.state().doc().instance(a).map(|i| i.polygons[0].outer.len()), Some(5), "a vertex was inserted");
}

#[test]
fn next_unlabelled_and_unreviewed_wrap_around() {
    let dir = tempfile::tempdir().expect("tmp");
    let s = synthetic_session(dir.path(), 4, 320, 240, 2, true).expect("session");
    std::fs::remove_file(s.annotation_path(0)).expect("rm");
    let mut h = harness(dir.path());
    assert_eq!(h.state().frame(), 0);
    h.state_mut().apply(ksi_annotate::Action::Goto(2));
    h.run();
    key(&mut h, Modifiers::NONE, Key::U);
    assert_eq!(h.state().frame(), 0, "wraps to the unlabelled frame 0: {}", h.state().message());
    h.state_mut().apply(ksi_annotate::Action::Goto(3));
    h.run();
    key(&mut h, Modifiers::NONE, Key::R);
    assert_eq!(h.state().frame(), 1, "wraps to the first annotated frame: {}", h.state().message());
}

#[test]
fn a_model_with_foreign_classes_opens_the_class_map_dialog() {
    let dir = tempfile::tempdir().expect("tmp");
    synthetic_session(dir.path(), 1, 320, 240, 0, false).expect("session");
    let model = dir.path().join("foreign.onnx");
    std::fs::write(&model, constant_yolo_named("{0: 'trunk', 1: 'shed'}")).expect("model");
    let e = ksi_annotate::YoloPreLabeler::load(&model).err().expect("unmapped class");
    assert!(e.contains("`shed`") && e.contains("--class-map"), "{e}");
    let names = ksi_annotate::YoloPreLabeler::model_class_names(&model).expect("names");
    assert_eq!(names, vec!["trunk".to_string(), "shed".to_string()]);
    let mut h = harness(dir.path());
    h.state_mut().ask_class_map(&model, names, e);
    h.run();
    let _ = h.get_by_label("Map the model's classes");
    // Defaults: `trunk` keeps its class, `shed` is dropped.
    h.state_mut().load_mapped_model().expect("load with the map");
    h.run();
    assert!(!h.state().class_dialog_open());
    assert!(h.state().message().contains("trunk=trunk,shed=-"), "{}", h.state().message());
    prelabel_and_wait(&mut h);
    let ann = h.state().doc().annotations();
    assert!(!ann.instances.is_empty() && ann.instances.iter().all(|i| i.class == Class::Trunk), "{:?}", ann.instances);
}

/// A model detection whose mask vanished at the image's size is kept in the file with its box
/// and score, drawn as a dashed box with its class and score, and counted in the status bar; it
/// survives a save untouched and is not an instance.
#[test]
fn empty_mask_detections_are_shown_as_dashed_boxes_and_kept() {
    let dir = tempfile::tempdir().expect("tmp");
    let s = synthetic_session(dir.path(), 1, 320, 240, 2, true).expect("session");
    let mut a = s.read_annotations(0).expect("read").expect("annotations");
    a.empty_detections.push(ksi_core::annotation::EmptyDetection { class: Class::Pipe, score: 0.41, model_box: [40.0, 50.0, 30.0, 3.0] });
    s.write_annotations(0, &a).expect("write");
    let mut h = harness(dir.path());
    assert_eq!(h.state().last_paint().empty_boxes, 1, "{:?}", h.state().last_paint());
    let _ = h.get_by_label("1 model detection(s) without a mask (dashed boxes)");
    assert_eq!(h.state().doc().annotations().instances.len(), 2, "not an instance");
    key(&mut h, Modifiers::COMMAND, Key::S);
    let disk = on_disk(dir.path(), 0);
    assert_eq!(disk["empty_detections"][0]["class"], "pipe", "{disk}");
    assert_eq!(disk["empty_detections"][0]["model_box"], serde_json::json!([40.0, 50.0, 30.0, 3.0]));
}
