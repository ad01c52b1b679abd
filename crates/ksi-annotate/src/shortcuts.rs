//! The keyboard shortcuts, in one table: the help overlay (F1 / ?) lists it and
//! `docs/readme-annotate.md` copies it, so the three never disagree.

/// `(keys, action)` for every shortcut, grouped as in the help overlay.
pub const SHORTCUTS: &[(&str, &str)] = &[
    ("V", "Select / move tool: click an instance to select, drag it to move; drag a vertex of a selected polygon"),
    ("P", "Polygon tool: click vertices; Enter or click the first vertex closes; Esc cancels"),
    ("H", "Hole tool: draw a polygon that is cut out of the selected instance"),
    (
        "B",
        "Brush tool: paint the selected instance's mask (a new instance when none is selected; a polygon instance is first converted to a mask, its own undo step)",
    ),
    ("E", "Eraser tool: erase from the selected instance's mask"),
    ("[ / ]", "Brush radius smaller / larger"),
    ("Backspace", "While drawing: remove the last vertex; otherwise delete the selected instance (like Delete)"),
    ("Double-click / Ctrl+click on an edge", "Insert a vertex (select tool, selected polygon; within 8 px of the edge)"),
    ("Right-click / Alt+click on a vertex", "Delete the vertex (select tool, selected polygon)"),
    ("1 .. 6", "Class building, pipe, pole, robot, trunk, vehicle (selected instance and new ones)"),
    ("Delete", "Delete the selected instance"),
    ("Tab / Shift+Tab", "Select the next / previous instance (wraps)"),
    ("Esc", "Cancel the polygon being drawn, else clear the selection"),
    ("L", "Lock / unlock the selected instance"),
    ("Ctrl+H", "Hide / show the selected instance"),
    ("Ctrl+Up / Ctrl+Down", "Selected instance one step to the front / back (z-order)"),
    ("C", "Copy the previous frame's instances into this frame (objects already here are skipped)"),
    ("G", "Propagate this frame's instances to the next N frames"),
    ("Y", "Accept the propagated / model instances of this frame"),
    (
        "Ctrl+M",
        "Pre-label the frame with the YOLO-seg model in the background (start with --model FILE.onnx); replaces only untouched predictions, never duplicates",
    ),
    ("Ctrl+Z", "Undo"),
    ("Ctrl+Shift+Z / Ctrl+Y", "Redo"),
    ("Ctrl+S", "Save now (autosave is on: a few seconds after an edit, on frame change and on exit)"),
    ("Right / PageDown", "Next frame"),
    ("Left / PageUp", "Previous frame"),
    ("U", "Next unlabelled frame (no file or status todo; wraps to the start)"),
    ("R", "Next unreviewed frame (status annotated; wraps to the start)"),
    ("Ctrl+1 .. Ctrl+4", "Frame status todo / annotated / reviewed / rejected"),
    ("Mouse wheel / Ctrl+wheel", "Zoom about the cursor"),
    ("Middle drag / Space+drag", "Pan"),
    ("F", "Fit the image in the window"),
    ("F1 / ?", "Show / hide this help"),
];
