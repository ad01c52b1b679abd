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
    Autosave, AutosavePaths, Doc, ForwardStep, PropagateOptions, RecoverySource, SaveState, ScreenFromImage, VertexRef, nav, polyops,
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

pub use actions::Action;
use jobs::Job;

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

/// The annotator application state (one open session, one open frame).
pub struct AnnotatorApp {
    session: Session,
    sessions: Vec<PathBuf>,
    session_idx: usize,
    frame: usize,
    doc: Doc,
    autosave: Autosave,
    /// Autosave disabled for this frame (its file exists but cannot be read: never overwrite it).
    write_blocked: Option<String>,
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
    if out.is_empty() {
        bail!(
            "{}: no session.json here or in its sub-folders (make one with `ksi sim --quick --out DIR` or `ksi data import`)",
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
            write_blocked: None,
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
        egui::Panel::top("ksi-menu").show(ui, |ui| self.menu_bar(ui, &mut actions));
        egui::Panel::bottom("ksi-status").show(ui, |ui| self.status_bar(ui));
        egui::Panel::bottom("ksi-filmstrip").resizable(false).show(ui, |ui| self.filmstrip(ui, &mut actions));
        egui::Panel::left("ksi-tools").resizable(false).default_size(190.0).show(ui, |ui| self.tools_panel(ui, &mut actions));
        egui::Panel::right("ksi-instances").default_size(380.0).show(ui, |ui| self.instances_panel(ui, &mut actions));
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
