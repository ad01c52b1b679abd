//! `ksi-annotate`: the KSI desktop annotator, an egui/eframe shell over
//! [`ksi_annotate_core`] (which holds the document, undo/redo, autosave, navigation and
//! propagation, all GUI-free and unit-tested).
//!
//! - [`app`]: [`AnnotatorApp`], the window (panels, canvas input, shortcuts, background jobs);
//!   every input becomes an [`Action`].
//! - [`canvas`]: overlay cache (one texture per instance, rebuilt on change) and painting with
//!   off-screen culling, through the named transform `ScreenFromImage`.
//! - [`loader`]: image decoding on a worker thread, neighbour prefetch.
//! - [`prelabel`]: the [`PreLabeler`] trait for model pre-labelling and its YOLO-seg ONNX
//!   implementation ([`YoloPreLabeler`], through `ksi-onnx`).
//! - [`shortcuts`]: the shortcut table (help overlay and README).
//! - [`bench`]: headless frame-time and startup measurements (`ksi-annotate --bench-frame`,
//!   `--bench-startup`).
//!
//! Wraps egui/eframe 0.37 (glow backend) rather than hand-writing a GUI: immediate mode keeps
//! the shell thin, and egui_kittest drives it headless in the tests.

pub mod app;
pub mod bench;
pub mod canvas;
pub mod loader;
pub mod prelabel;
pub mod shortcuts;

pub use app::{Action, AnnotatorApp, Resolution, Tool, find_sessions};
pub use prelabel::{PreLabeler, Prediction, YoloPreLabeler};

/// Opens the window on `path` (a session folder or a folder of sessions) and runs until it is
/// closed.
/// With `model`, "Pre-label" runs that YOLO-seg ONNX model, its classes mapped through
/// `class_map` (`model=suite,...`, `model=-` drops; see [`ksi_onnx::yolo::ClassMap`]).
pub fn run(path: &std::path::Path, model: Option<&std::path::Path>, class_map: &str) -> anyhow::Result<()> {
    let mut app = AnnotatorApp::open(path)?;
    if let Some(m) = model {
        let map = ksi_onnx::yolo::ClassMap::parse(class_map).map_err(|e| anyhow::anyhow!("--class-map: {e}"))?;
        match YoloPreLabeler::load_with_map(m, &map) {
            Ok(p) => app = app.with_prelabeler(Box::new(p)),
            // Classes the suite does not know: the window asks for the mapping.
            Err(e) => match YoloPreLabeler::model_class_names(m) {
                Ok(names) => app.ask_class_map(m, names, e),
                Err(_) => anyhow::bail!(e),
            },
        }
    }
    if std::env::var_os("EFRAME_SCREENSHOT_TO").is_some() {
        app.block_on_image(true);
        app.apply(Action::SelectNext);
    }
    let title = format!("ksi-annotate - {}", app.session().meta.name);
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default().with_inner_size([1600.0, 960.0]).with_title(title.clone()),
        ..Default::default()
    };
    eframe::run_native(&title, options, Box::new(|_cc| Ok(Box::new(app) as Box<dyn eframe::App>)))
        .map_err(|e| anyhow::anyhow!("window: {e}"))
}
