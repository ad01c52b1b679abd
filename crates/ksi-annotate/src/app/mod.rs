//! The annotator window: panels, canvas input, keyboard shortcuts, background jobs.
//!
//! This file only maps egui input to calls on [`ksi_annotate_core`] (the document, autosave,
//! navigation, propagation) and draws their state; every edit and its undo lives in the core
//! crate. Every button, menu entry and key press becomes an [`Action`], applied in one place.
//!
//! - `state`: accessors, frame loading / leaving, saving, image and autosave polling.
//! - `actions`: [`Action`] and the one place where actions are applied.
//! - `jobs`: background work (propagation, export) and its polling.
//! - `panels`: menu bar, tool / instance / dataset panels, filmstrip, status bar.
//! - `input`: keyboard shortcuts, canvas drawing and pointer input per tool.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, mpsc};
use std::time::{Duration, Instant};

use anyhow::{Context as _, bail};
use egui::{Color32, Key, Modifiers, PointerButton, Pos2, Rect, Role, Sense, Stroke, TextureHandle, TextureOptions, Ui, WidgetInfo, vec2};
use ksi_annotate_core::stats::{DatasetStats, FrameSummary, scan};
use ksi_annotate_core::{
    Autosave, AutosavePaths, Doc, EditError, ForwardStep, PropagateOptions, RecoverySource, SaveState, ScreenFromImage, VertexRef, nav,
    polyops,
};
use ksi_core::annotation::{ImageStatus, Review, Source};
use ksi_core::{Class, ImageAnnotations, Mask, Session};

use crate::canvas::{OverlayCache, PaintStats, box_to_screen, to_screen};
use crate::loader::Loader;
use crate::prelabel::PreLabeler;
use crate::shortcuts::SHORTCUTS;

/// Screen distance (points) within which a click hits a vertex or edge, or closes a polygon.
const HIT_TOLERANCE: f64 = 8.0;
/// Frames kept as textures around the current one (decoded ahead of time).
const TEXTURE_WINDOW: usize = 3;

mod actions;
mod input;
mod jobs;
mod panels;
mod state;

pub use actions::{Action, Resolution};
use jobs::Job;
use state::default_export_dir;

/// Editing tools.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tool {
    /// Select, move, edit vertices.
    Select,
    /// Draw a new polygon instance.
    Polygon,
    /// Cut a polygon out of the selected instance.
    Hole,
    /// Paint the mask.
    Brush,
    /// Erase from the mask.
    Eraser,
}

impl Tool {
    /// All tools, in toolbar order.
    pub const ALL: [Tool; 5] = [Tool::Select, Tool::Polygon, Tool::Hole, Tool::Brush, Tool::Eraser];

    /// Toolbar label with its shortcut.
    pub fn label(self) -> &'static str {
        match self {
            Tool::Select => "Select / move (V)",
            Tool::Polygon => "Polygon (P)",
            Tool::Hole => "Hole (H)",
            Tool::Brush => "Brush (B)",
            Tool::Eraser => "Eraser (E)",
        }
    }
}

enum Drag {
    Pan,
    Vertex { id: u32, v: VertexRef },
    Move { id: u32, last: [f64; 2] },
    Brush { id: u32, last: [f64; 2] },
}

/// A frame left for another one: its document (with its undo history), autosave and merge
/// base, taken back when the frame is opened again and its file has not been changed by another
/// program meanwhile.
struct Parked {
    doc: Doc,
    autosave: Autosave,
    base: ImageAnnotations,
    entry_revision: u64,
    unreadable: Option<String>,
}

/// The class-mapping dialog: a model whose class names are not the suite's, and the user's
/// choice for each (`None`: drop the class).
struct ClassDialog {
    path: PathBuf,
    names: Vec<String>,
    choice: Vec<Option<Class>>,
    why: String,
}

/// Frames whose documents are kept (the farthest from the open frame is dropped first).
const PARKED_FRAMES: usize = 32;

/// The annotator application state (one open session, one open frame).
pub struct AnnotatorApp {
    session: Session,
    sessions: Vec<PathBuf>,
    session_idx: usize,
    frame: usize,
    doc: Doc,
    autosave: Autosave,
    /// The frame's file cannot be read (why): edits go to the journal only, never over it.
    unreadable: Option<String>,
    /// The annotations as loaded or last saved (the base of a merge with another program's write).
    base: ImageAnnotations,
    /// Frames visited before, with their undo history (see [`Parked`]).
    parked: HashMap<usize, Parked>,
    /// Last check of the open frame's file for writes by other programs.
    disk_checked: Instant,
    entry_revision: u64,
    summary_revision: u64,
    view: ScreenFromImage,
    fit_pending: bool,
    canvas_rect: Rect,
    tool: Tool,
    class: Class,
    radius: f64,
    selected: Option<u32>,
    drag: Option<Drag>,
    /// The user zoomed or panned: keep the view when the canvas is resized.
    view_touched: bool,
    /// Pre-label: predictions below this score are not added.
    min_score: f32,
    /// Open when the model's classes need a mapping.
    class_dialog: Option<ClassDialog>,
    loader: Loader,
    textures: HashMap<usize, TextureHandle>,
    requested: Vec<usize>,
    image_errors: HashMap<usize, String>,
    overlay: OverlayCache,
    frames: Vec<FrameSummary>,
    stats_rx: Option<mpsc::Receiver<Vec<FrameSummary>>>,
    stats: DatasetStats,
    show_help: bool,
    prop_steps: usize,
    jobs: Vec<Job>,
    export_dir: String,
    export_yolo: bool,
    message: String,
    error: Option<String>,
    prelabeler: Option<Box<dyn PreLabeler>>,
    last_paint: PaintStats,
    hover_px: Option<(u32, u32)>,
    opened_at: Instant,
    first_image_after: Option<Duration>,
    close_warned: bool,
    scroll_filmstrip: bool,
    block_on_image: bool,
}

/// The session folders under `path`: `path` itself if it holds `session.json`, else its
/// sub-folders that do (a dataset folder), sorted.
pub fn find_sessions(path: &Path) -> anyhow::Result<Vec<PathBuf>> {
    if path.join(ksi_core::session::SESSION_FILE).is_file() {
        return Ok(vec![path.to_path_buf()]);
    }
    let rd = std::fs::read_dir(path).with_context(|| format!("{}: cannot read the folder", path.display()))?;
    let mut out: Vec<PathBuf> =
        rd.filter_map(|e| e.ok()).map(|e| e.path()).filter(|p| p.join(ksi_core::session::SESSION_FILE).is_file()).collect();
    out.sort();
    if out.is_empty() && ksi_dataset::images::has_images(path) {
        // A plain image folder: it becomes a session in place (session.json + annotations/).
        let s = ksi_dataset::images::session_in_place(path)?;
        eprintln!("{}: a plain image folder; wrote session.json for its {} images", path.display(), s.len());
        return Ok(vec![path.to_path_buf()]);
    }
    if out.is_empty() {
        bail!(
            "{}: no session.json or images here, nor sessions in its sub-folders (make one with `ksi sim --quick --out DIR` or `ksi data import`)",
            path.display()
        );
    }
    Ok(out)
}

impl AnnotatorApp {
    /// Opens a session folder, or the first session of a dataset folder, at its first unlabelled
    /// frame (frame 0 if all are labelled).
    pub fn open(path: &Path) -> anyhow::Result<Self> {
        let sessions = find_sessions(path)?;
        let session = Session::open(&sessions[0]).with_context(|| format!("opening session {}", sessions[0].display()))?;
        if session.is_empty() {
            bail!("{}: the session has no frames", sessions[0].display());
        }
        Ok(Self::from_session(session, sessions, 0))
    }

    fn from_session(session: Session, sessions: Vec<PathBuf>, session_idx: usize) -> Self {
        let n = session.len();
        let export_dir = default_export_dir(&session, false);
        let placeholder = ImageAnnotations::new("", 1, 1);
        let mut app = Self {
            autosave: Autosave::new(AutosavePaths::for_frame(&session, 0)),
            session,
            sessions,
            session_idx,
            frame: 0,
            doc: Doc::new(placeholder),
            unreadable: None,
            base: ImageAnnotations::new("", 1, 1),
            parked: HashMap::new(),
            disk_checked: Instant::now(),
            entry_revision: 0,
            summary_revision: 0,
            view: ScreenFromImage::IDENTITY,
            fit_pending: true,
            canvas_rect: Rect::NOTHING,
            tool: Tool::Polygon,
            class: Class::Trunk,
            radius: 12.0,
            selected: None,
            drag: None,
            view_touched: false,
            min_score: 0.25,
            class_dialog: None,
            loader: Loader::new(),
            textures: HashMap::new(),
            requested: Vec::new(),
            image_errors: HashMap::new(),
            overlay: OverlayCache::default(),
            frames: vec![FrameSummary::default(); n],
            stats_rx: None,
            stats: DatasetStats::default(),
            show_help: false,
            prop_steps: 5,
            jobs: Vec::new(),
            export_dir,
            export_yolo: false,
            message: String::new(),
            error: None,
            prelabeler: None,
            last_paint: PaintStats::default(),
            hover_px: None,
            opened_at: Instant::now(),
            first_image_after: None,
            close_warned: false,
            scroll_filmstrip: true,
            block_on_image: false,
        };
        let start = nav::next_unlabelled(&app.session, None).ok().flatten().unwrap_or(0);
        app.load_frame(start);
        app.start_scan();
        app
    }

    /// Gives the app a model for "Pre-label" (enables the action).
    pub fn with_prelabeler(mut self, p: Box<dyn PreLabeler>) -> Self {
        self.prelabeler = Some(p);
        self
    }

    /// Opens the class-mapping dialog for the model at `path` whose class `names` are not all
    /// the suite's (`why`: the loading error, naming them). Classes with a suite name are
    /// preselected; the others start as "drop".
    pub fn ask_class_map(&mut self, path: &Path, names: Vec<String>, why: String) {
        let choice = names.iter().map(|n| Class::from_name(n)).collect();
        self.class_dialog = Some(ClassDialog { path: path.to_path_buf(), names, choice, why });
    }

    /// Whether the class-mapping dialog is open.
    pub fn class_dialog_open(&self) -> bool {
        self.class_dialog.is_some()
    }

    /// Loads the dialog's model with its current mapping (the dialog's "Load model" button).
    pub fn load_mapped_model(&mut self) -> Result<(), String> {
        let Some(d) = &self.class_dialog else { return Err("no model waits for a class map".into()) };
        let text: Vec<String> = d.names.iter().zip(&d.choice).map(|(n, c)| format!("{n}={}", c.map_or("-", |c| c.name()))).collect();
        let map = ksi_onnx::yolo::ClassMap::parse(&text.join(",")).map_err(|e| e.to_string())?;
        let p = crate::prelabel::YoloPreLabeler::load_with_map(&d.path, &map)?;
        self.message = format!("model loaded with the class map {}", map.to_text());
        self.prelabeler = Some(Box::new(p));
        self.class_dialog = None;
        Ok(())
    }

    /// The class-mapping dialog (see [`AnnotatorApp::ask_class_map`]).
    fn class_dialog_window(&mut self, ctx: &egui::Context) {
        let Some(d) = &mut self.class_dialog else { return };
        let mut load = false;
        let mut cancel = false;
        egui::Window::new("Map the model's classes").collapsible(false).default_width(460.0).show(ctx, |ui| {
            ui.label(&d.why);
            ui.separator();
            egui::Grid::new("ksi-class-map").num_columns(2).show(ui, |ui| {
                for (k, n) in d.names.iter().enumerate() {
                    ui.label(n);
                    let text = d.choice[k].map_or("drop", |c| c.name());
                    egui::ComboBox::new(("ksi-map", k), format!("suite class for {n}")).selected_text(text).show_ui(ui, |ui| {
                        ui.selectable_value(&mut d.choice[k], None, "drop");
                        for c in Class::ALL {
                            ui.selectable_value(&mut d.choice[k], Some(c), c.name());
                        }
                    });
                    ui.end_row();
                }
            });
            ui.horizontal(|ui| {
                load = ui.button("Load model").clicked();
                cancel = ui.button("Cancel").clicked();
            });
        });
        if load && let Err(e) = self.load_mapped_model() {
            self.error = Some(e);
        }
        if cancel {
            self.class_dialog = None;
            self.message = "no model: pre-labelling is off".into();
        }
    }

    /// Tab / Shift+Tab select the next / previous instance (as in CVAT) instead of moving the
    /// keyboard focus through the menus; in a text field they keep their usual meaning. Runs
    /// before any widget is laid out, so egui's focus step is cancelled in the same pass.
    fn take_tab(&mut self, ctx: &egui::Context, actions: &mut Vec<Action>) {
        if ctx.text_edit_focused() {
            return;
        }
        // Shift+Tab first: `consume_key(NONE, Tab)` would also take it (extra Shift is ignored).
        let (next, prev) = ctx.input_mut(|i| {
            let prev = i.consume_key(Modifiers::SHIFT, Key::Tab);
            (!prev && i.consume_key(Modifiers::NONE, Key::Tab), prev)
        });
        if next || prev {
            ctx.memory_mut(|m| {
                m.move_focus(egui::FocusDirection::None);
                if let Some(id) = m.focused() {
                    m.surrender_focus(id);
                }
            });
            actions.push(if next { Action::SelectNext } else { Action::SelectPrev });
        }
    }

    /// Draws the whole window and handles its input.
    pub fn ui(&mut self, ui: &mut Ui) {
        let ctx = ui.ctx().clone();
        self.loader.set_context(&ctx);
        self.poll_images(&ctx);
        if self.block_on_image {
            let t0 = Instant::now();
            while !self.image_ready() && !self.image_errors.contains_key(&self.frame) && t0.elapsed() < Duration::from_secs(10) {
                std::thread::sleep(Duration::from_millis(5));
                self.poll_images(&ctx);
            }
        }
        self.poll_jobs();
        let mut actions = Vec::new();
        self.take_tab(&ctx, &mut actions);
        egui::Panel::top("ksi-menu").show(ui, |ui| self.menu_bar(ui, &mut actions));
        egui::Panel::bottom("ksi-status").show(ui, |ui| self.status_bar(ui, &mut actions));
        egui::Panel::bottom("ksi-filmstrip").resizable(false).show(ui, |ui| self.filmstrip(ui, &mut actions));
        egui::Panel::left("ksi-tools").resizable(false).default_size(190.0).show(ui, |ui| self.tools_panel(ui, &mut actions));
        egui::Panel::right("ksi-instances")
            .default_size(400.0)
            .size_range(300.0..=480.0)
            .show(ui, |ui| self.instances_panel(ui, &mut actions));
        egui::CentralPanel::no_frame().show(ui, |ui| self.canvas(ui));
        if self.show_help {
            let mut open = true;
            egui::Window::new("Keyboard shortcuts").open(&mut open).collapsible(false).default_width(560.0).show(&ctx, |ui| {
                egui::ScrollArea::vertical().max_height(520.0).show(ui, |ui| {
                    egui::Grid::new("ksi-help-grid").striped(true).num_columns(2).show(ui, |ui| {
                        for (k, what) in SHORTCUTS {
                            ui.strong(*k);
                            ui.label(*what);
                            ui.end_row();
                        }
                    });
                });
            });
            if !open {
                self.show_help = false;
            }
        }
        self.class_dialog_window(&ctx);
        self.keyboard(ui, &mut actions);
        for a in actions {
            self.apply(a);
        }
        self.autosave_tick(&ctx);
        if ctx.input(|i| i.viewport().close_requested()) {
            let r = self.leave_frame();
            if r.is_err() && !self.close_warned {
                self.close_warned = true;
                ctx.send_viewport_cmd(egui::ViewportCommand::CancelClose);
            }
        }
        if self.busy() {
            ctx.request_repaint_after(Duration::from_millis(100));
        }
    }
}

impl eframe::App for AnnotatorApp {
    fn ui(&mut self, ui: &mut Ui, _frame: &mut eframe::Frame) {
        AnnotatorApp::ui(self, ui);
    }

    fn on_exit(&mut self, _gl: Option<&eframe::glow::Context>) {
        if let Err(e) = self.leave_frame() {
            eprintln!("ksi-annotate: {e} (the recovery journal keeps the edits; they are recovered on the next start)");
        }
    }
}
