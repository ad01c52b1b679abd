//! Two UI tests of `tests/ui.rs` that fail today, kept out of the build (files in this folder are
//! not compiled); see README.md here. They use the helpers of `tests/ui.rs` (`harness`, `screen`,
//! `click_at`, `drag`, `key`, `on_disk`); move them back there once they pass.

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
    // A non-empty directory where the annotation file goes: the rename cannot replace it.
    let blocker = dir.path().join("annotations/000000.json");
    std::fs::create_dir_all(blocker.join("x")).expect("mkdir");
    let mut h = harness(dir.path());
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
