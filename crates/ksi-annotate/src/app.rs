//! The annotator window: panels, canvas input, keyboard shortcuts, background jobs.
//!
//! This file only maps egui input to calls on [`ksi_annotate_core`] (the document, autosave,
//! navigation, propagation) and draws their state; every edit and its undo lives in the core
//! crate. Every button, menu entry and key press becomes an [`Action`], applied in one place.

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

/// Everything a button, menu entry or shortcut can ask for.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Undo the last edit.
    Undo,
    /// Redo the last undone edit.
    Redo,
    /// Save now.
    Save,
    /// Switch tool.
    Tool(Tool),
    /// Multiply the brush radius.
    Radius(f64),
    /// Current class (and the selected instance's).
    Class(Class),
    /// Select an instance (or none).
    Select(Option<u32>),
    /// Select the next instance.
    SelectNext,
    /// Delete an instance.
    Delete(u32),
    /// Cancel the draft, else clear the selection.
    Escape,
    /// Close the polygon being drawn.
    ClosePolygon,
    /// Remove the draft's last vertex.
    PopVertex,
    /// Set an instance's class.
    SetClass(u32, Class),
    /// Hide or show.
    SetHidden(u32, bool),
    /// Lock or unlock.
    SetLocked(u32, bool),
    /// One step to the front.
    ZUp(u32),
    /// One step to the back.
    ZDown(u32),
    /// Accept one pending instance.
    AcceptInstance(u32),
    /// Accept every pending instance of the frame.
    AcceptAll,
    /// Copy the previous frame's instances.
    CopyPrevious,
    /// Propagate to the next N frames.
    Propagate,
    /// Model pre-label.
    PreLabel,
    /// Frame status.
    Status(ImageStatus),
    /// Next frame.
    Next,
    /// Previous frame.
    Prev,
    /// Next unlabelled frame.
    NextUnlabelled,
    /// Next unreviewed frame.
    NextUnreviewed,
    /// Open a frame.
    Goto(usize),
    /// Fit the image in the canvas.
    Fit,
    /// Toggle the help overlay.
    Help,
    /// Export the session (COCO or YOLO) into the chosen folder.
    Export,
    /// Open another session of the dataset folder.
    OpenSession(usize),
}

enum Drag {
    Pan,
    Vertex { id: u32, v: VertexRef },
    Move { id: u32, last: [f64; 2] },
    Brush { id: u32, last: [f64; 2] },
}

enum JobResult {
    Propagated(Result<Vec<ForwardStep>, String>, Vec<(usize, FrameSummary)>),
    Exported(Result<String, String>),
}

struct Job {
    label: String,
    progress: Arc<(AtomicUsize, AtomicUsize)>,
    rx: mpsc::Receiver<JobResult>,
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

    /// The open document.
    pub fn doc(&self) -> &Doc {
        &self.doc
    }

    /// The open session.
    pub fn session(&self) -> &Session {
        &self.session
    }

    /// Index of the open frame.
    pub fn frame(&self) -> usize {
        self.frame
    }

    /// Autosave state of the open frame.
    pub fn save_state(&self) -> &SaveState {
        self.autosave.state()
    }

    /// The error shown in the status bar, if any.
    pub fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    /// The status-bar message.
    pub fn message(&self) -> &str {
        &self.message
    }

    /// The selected instance.
    pub fn selected(&self) -> Option<u32> {
        self.selected
    }

    /// Current tool.
    pub fn tool(&self) -> Tool {
        self.tool
    }

    /// Current class.
    pub fn class(&self) -> Class {
        self.class
    }

    /// Brush radius in image pixels.
    pub fn radius(&self) -> f64 {
        self.radius
    }

    /// Image -> screen transform of the canvas.
    pub fn screen_from_image(&self) -> ScreenFromImage {
        self.view
    }

    /// The canvas rectangle (screen points) of the last frame.
    pub fn canvas_rect(&self) -> Rect {
        self.canvas_rect
    }

    /// Whether the open frame's image is decoded and uploaded.
    pub fn image_ready(&self) -> bool {
        self.textures.contains_key(&self.frame)
    }

    /// Time from [`AnnotatorApp::open`] to the first frame with its image on screen.
    pub fn first_image_after(&self) -> Option<Duration> {
        self.first_image_after
    }

    /// What the last canvas paint drew.
    pub fn last_paint(&self) -> PaintStats {
        self.last_paint
    }

    /// Overlay textures rebuilt so far.
    pub fn overlay_rebuilds(&self) -> u64 {
        self.overlay.rebuilds
    }

    /// Totals of the dataset panel.
    pub fn stats(&self) -> &DatasetStats {
        &self.stats
    }

    /// Whether a background job (propagation, export) is running.
    pub fn busy(&self) -> bool {
        !self.jobs.is_empty() || self.stats_rx.is_some()
    }

    /// Makes every UI pass wait (up to 10 s) until the open frame's image is decoded: for
    /// screenshots (`EFRAME_SCREENSHOT_TO`), which are taken on the second pass.
    pub fn block_on_image(&mut self, on: bool) {
        self.block_on_image = on;
    }

    /// Sets the export folder (the dataset panel's text field).
    pub fn set_export_dir(&mut self, dir: &Path, yolo: bool) {
        self.export_dir = dir.display().to_string();
        self.export_yolo = yolo;
    }

    /// Applies an action, as if its button or shortcut were used.
    pub fn apply(&mut self, a: Action) {
        let r = self.apply_inner(a);
        if let Err(e) = r {
            self.error = Some(e);
        }
    }

    /// Saves the open frame now (end of stroke, flush of the autosave).
    pub fn flush(&mut self) -> Result<(), String> {
        self.doc.end_group();
        if let Some(why) = &self.write_blocked {
            return Err(format!("not saving frame {}: {why}", self.frame));
        }
        self.autosave.sync_revision(self.doc.revision(), Instant::now());
        if self.autosave.is_clean() {
            return Ok(());
        }
        let r = self.autosave.flush(Instant::now(), self.doc.annotations()).map_err(|e| format!("save failed: {e}"));
        match &r {
            Ok(()) => {
                self.frames[self.frame] = FrameSummary::of(self.doc.annotations());
                self.refresh_stats();
                if self.error.as_deref().is_some_and(|e| e.starts_with("save failed")) {
                    self.error = None;
                }
            }
            Err(e) => self.error = Some(e.clone()),
        }
        r
    }

    // ------------------------------------------------------------------ frames

    fn load_frame(&mut self, frame: usize) {
        let (ann, note, blocked) = load_annotations(&self.session, frame);
        let image_size = (ann.width, ann.height);
        let old_size = (self.doc.annotations().width, self.doc.annotations().height);
        self.doc = Doc::new(ann);
        self.frame = frame;
        self.autosave = Autosave::new(AutosavePaths::for_frame(&self.session, frame));
        let now = Instant::now();
        self.autosave.sync_revision(self.doc.revision(), now);
        self.write_blocked = blocked.clone();
        if let Some(n) = note {
            // Recovered from the journal: not on disk as the annotation file yet.
            self.autosave.edit(now);
            self.message = n;
        }
        if let Some(b) = blocked {
            self.error = Some(b);
        }
        self.entry_revision = self.doc.revision();
        self.summary_revision = u64::MAX;
        self.selected = None;
        self.drag = None;
        self.overlay.clear();
        if image_size != old_size {
            self.fit_pending = true;
        }
        self.scroll_filmstrip = true;
        self.request_images();
    }

    fn request_images(&mut self) {
        let n = self.session.len();
        let f = self.frame;
        let mut want = vec![f];
        for d in 1..=TEXTURE_WINDOW {
            if f + d < n {
                want.push(f + d);
            }
            if d <= 1 && f >= d {
                want.push(f - d);
            }
        }
        self.textures.retain(|k, _| k.abs_diff(f) <= TEXTURE_WINDOW);
        self.loader.retain(&want);
        for (k, &i) in want.iter().enumerate() {
            if !self.textures.contains_key(&i) && !self.image_errors.contains_key(&i) {
                self.loader.request(i, self.session.image_path(i), k == 0);
            }
        }
        if want.iter().all(|i| !self.requested.contains(i)) {
            self.requested.clear();
        }
        self.requested.extend(want);
    }

    fn goto(&mut self, frame: usize) -> Result<(), String> {
        if frame >= self.session.len() {
            return Err(format!("frame {frame} is out of range (the session has {} frames)", self.session.len()));
        }
        if frame == self.frame {
            return Ok(());
        }
        self.leave_frame()?;
        self.load_frame(frame);
        Ok(())
    }

    /// Before switching frames: ends strokes, marks an edited `todo` frame `annotated`, saves.
    fn leave_frame(&mut self) -> Result<(), String> {
        self.doc.end_group();
        self.doc.cancel_polygon();
        self.drag = None;
        let a = self.doc.annotations();
        if self.doc.revision() != self.entry_revision && a.status == ImageStatus::Todo && !a.instances.is_empty() {
            let _ = self.doc.set_status(ImageStatus::Annotated);
        }
        if self.write_blocked.is_some() {
            return Ok(());
        }
        self.flush()
    }

    fn start_scan(&mut self) {
        let (tx, rx) = mpsc::channel();
        let s = self.session.clone();
        std::thread::spawn(move || {
            let _ = tx.send(scan(&s));
        });
        self.stats_rx = Some(rx);
    }

    fn refresh_stats(&mut self) {
        self.stats = DatasetStats::from_frames(&self.frames);
    }

    // ------------------------------------------------------------------ actions

    fn apply_inner(&mut self, a: Action) -> Result<(), String> {
        let e = |r: ksi_annotate_core::Result<()>| r.map_err(|e| e.to_string());
        match a {
            Action::Undo => {
                self.doc.cancel_polygon();
                if !self.doc.undo() {
                    self.message = "nothing to undo".into();
                }
                self.fix_selection();
            }
            Action::Redo => {
                if !self.doc.redo() {
                    self.message = "nothing to redo".into();
                }
                self.fix_selection();
            }
            Action::Save => {
                self.flush()?;
                self.message = format!("saved {}", self.autosave.paths().file.display());
            }
            Action::Tool(t) => {
                if t != self.tool {
                    self.doc.cancel_polygon();
                }
                self.tool = t;
            }
            Action::Radius(f) => self.radius = (self.radius * f).clamp(1.0, 500.0),
            Action::Class(c) => {
                self.class = c;
                if let Some(id) = self.selected {
                    e(self.doc.set_class(id, c))?;
                }
            }
            Action::Select(id) => self.selected = id,
            Action::SelectNext => {
                let order = self.doc.draw_order();
                self.selected = match self.selected.and_then(|s| order.iter().position(|&i| i == s)) {
                    Some(k) => order.get((k + 1) % order.len().max(1)).copied(),
                    None => order.first().copied(),
                };
            }
            Action::Delete(id) => {
                e(self.doc.delete_instance(id))?;
                if self.selected == Some(id) {
                    self.selected = None;
                }
            }
            Action::Escape => {
                if self.show_help {
                    self.show_help = false;
                } else if self.doc.draft().is_some() {
                    self.doc.cancel_polygon();
                } else {
                    self.selected = None;
                }
            }
            Action::ClosePolygon => self.close_draft()?,
            Action::PopVertex => {
                self.doc.draft_pop();
            }
            Action::SetClass(id, c) => e(self.doc.set_class(id, c))?,
            Action::SetHidden(id, h) => e(self.doc.set_hidden(id, h))?,
            Action::SetLocked(id, l) => e(self.doc.set_locked(id, l))?,
            Action::ZUp(id) => e(self.doc.z_up(id))?,
            Action::ZDown(id) => e(self.doc.z_down(id))?,
            Action::AcceptInstance(id) => e(self.doc.set_review(id, Review::Accepted))?,
            Action::AcceptAll => {
                let n = self.doc.accept_pending().map_err(|e| e.to_string())?;
                self.message = format!("accepted {n} instance(s)");
            }
            Action::CopyPrevious => {
                let Some(p) = nav::prev_frame(&self.session, self.frame) else { return Err("this is the first frame".into()) };
                let Some(prev) = ksi_annotate_core::recover(&self.session, p) else {
                    return Err(format!("frame {p} has no annotations to copy"));
                };
                let ids = self.doc.copy_from_previous(&prev, None).map_err(|e| e.to_string())?;
                self.message = format!("copied {} instance(s) from frame {p}", ids.len());
            }
            Action::Propagate => self.start_propagation()?,
            Action::PreLabel => self.prelabel()?,
            Action::Status(s) => e(self.doc.set_status(s))?,
            Action::Next => match nav::next_frame(&self.session, self.frame) {
                Some(f) => self.goto(f)?,
                None => self.message = "last frame".into(),
            },
            Action::Prev => match nav::prev_frame(&self.session, self.frame) {
                Some(f) => self.goto(f)?,
                None => self.message = "first frame".into(),
            },
            Action::NextUnlabelled => {
                self.flush()?;
                match self.find_next(|f| f.unlabelled()) {
                    Some(f) => self.goto(f)?,
                    None => self.message = "no unlabelled frame after this one".into(),
                }
            }
            Action::NextUnreviewed => {
                self.flush()?;
                match self.find_next(|f| f.status == Some(ImageStatus::Annotated)) {
                    Some(f) => self.goto(f)?,
                    None => self.message = "no unreviewed frame after this one".into(),
                }
            }
            Action::Goto(f) => self.goto(f)?,
            Action::Fit => self.fit_pending = true,
            Action::Help => self.show_help = !self.show_help,
            Action::Export => self.start_export()?,
            Action::OpenSession(k) => {
                if k != self.session_idx && k < self.sessions.len() {
                    self.leave_frame()?;
                    let s = Session::open(&self.sessions[k]).map_err(|e| e.to_string())?;
                    if s.is_empty() {
                        return Err(format!("{}: the session has no frames", self.sessions[k].display()));
                    }
                    let sessions = std::mem::take(&mut self.sessions);
                    let pre = self.prelabeler.take();
                    *self = Self::from_session(s, sessions, k);
                    self.prelabeler = pre;
                }
            }
        }
        Ok(())
    }

    /// Next frame after the current one matching `pred` (on the scanned summaries; scans the
    /// files if the background scan has not finished).
    fn find_next(&self, pred: impl Fn(&FrameSummary) -> bool) -> Option<usize> {
        if self.stats_rx.is_some() {
            let s = &self.session;
            return (self.frame + 1..s.len()).find(|&i| {
                let st = nav::frame_status(s, i).ok().flatten();
                pred(&FrameSummary { status: st, ..Default::default() })
            });
        }
        (self.frame + 1..self.frames.len()).find(|&i| pred(&self.frames[i]))
    }

    fn fix_selection(&mut self) {
        if self.selected.is_some_and(|id| self.doc.instance(id).is_none()) {
            self.selected = None;
        }
    }

    fn close_draft(&mut self) -> Result<(), String> {
        let Some(d) = self.doc.draft() else { return Ok(()) };
        if self.tool == Tool::Hole {
            let ring = d.vertices.clone();
            let Some(id) = self.selected else {
                return Err("the hole tool cuts into the selected instance: select one first (V, click)".into());
            };
            if ring.len() < 3 {
                return Err("a hole needs at least 3 vertices".into());
            }
            self.doc.subtract_ring(id, ring).map_err(|e| e.to_string())?;
            self.doc.cancel_polygon();
            self.message = format!("cut a hole into #{id}");
        } else {
            let id = self.doc.close_polygon().map_err(|e| e.to_string())?;
            self.selected = Some(id);
            self.message = format!("added #{id} ({})", self.class);
        }
        Ok(())
    }

    fn prelabel(&mut self) -> Result<(), String> {
        let Some(p) = self.prelabeler.as_mut() else {
            return Err("pre-labelling needs a segmentation model: start with `ksi-annotate --model yolo-seg.onnx <session>`".into());
        };
        let img = self.session.read_image(self.frame).map_err(|e| e.to_string())?;
        let preds = p.predict(&img)?;
        self.doc.begin_group();
        let mut n = 0;
        for pr in preds {
            if self.doc.add_mask_instance(pr.class, Source::Model, Some(pr.score), &pr.mask).is_ok() {
                n += 1;
            }
        }
        self.doc.end_group();
        self.message = format!("model added {n} instance(s), pending review");
        Ok(())
    }

    fn start_propagation(&mut self) -> Result<(), String> {
        if !self.jobs.is_empty() {
            return Err("a background job is still running".into());
        }
        if self.doc.annotations().instances.is_empty() {
            return Err("nothing to propagate: this frame has no instances".into());
        }
        if self.frame + 1 >= self.session.len() {
            return Err("this is the last frame".into());
        }
        // Tracks let the merge recognise instances already in the target frames.
        let first = self.stats.max_track.max(self.doc.annotations().instances.iter().filter_map(|i| i.track_id).max()).map_or(1, |t| t + 1);
        self.doc.assign_missing_track_ids(first).map_err(|e| e.to_string())?;
        self.flush()?;
        let session = self.session.clone();
        let start = self.doc.annotations().clone();
        let (from, steps) = (self.frame, self.prop_steps);
        let progress = Arc::new((AtomicUsize::new(0), AtomicUsize::new(steps)));
        let (tx, rx) = mpsc::channel();
        let p2 = progress.clone();
        std::thread::spawn(move || {
            let r = ksi_annotate_core::propagate_forward(&session, from, &start, steps, &PropagateOptions::default(), |d, t| {
                p2.0.store(d, Ordering::Relaxed);
                p2.1.store(t, Ordering::Relaxed);
            });
            let mut summaries = Vec::new();
            if let Ok(st) = &r {
                for s in st {
                    if let Some(a) = ksi_annotate_core::recover(&session, s.frame) {
                        summaries.push((s.frame, FrameSummary::of(&a)));
                    }
                }
            }
            let _ = tx.send(JobResult::Propagated(r.map_err(|e| e.to_string()), summaries));
        });
        self.jobs.push(Job { label: format!("propagating to {steps} frame(s)"), progress, rx });
        Ok(())
    }

    fn start_export(&mut self) -> Result<(), String> {
        if !self.jobs.is_empty() {
            return Err("a background job is still running".into());
        }
        if self.export_dir.trim().is_empty() {
            return Err("choose an export folder first".into());
        }
        self.flush()?;
        let out = PathBuf::from(self.export_dir.trim());
        let root = self.session.root().to_path_buf();
        let fmt = if self.export_yolo { "yolo" } else { "coco" };
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            let r = ksi_dataset::export_cmd(fmt, &[root], &out, &ksi_dataset::ExportOptions::default(), None).map_err(|e| e.to_string());
            let _ = tx.send(JobResult::Exported(r));
        });
        self.jobs.push(Job {
            label: format!("exporting {} to {}", fmt.to_uppercase(), self.export_dir.trim()),
            progress: Arc::new((AtomicUsize::new(0), AtomicUsize::new(0))),
            rx,
        });
        Ok(())
    }

    /// Waits for running background jobs to finish (tests, the benchmark).
    pub fn wait_for_jobs(&mut self, timeout: Duration) -> bool {
        let t0 = Instant::now();
        while self.busy() {
            self.poll_jobs();
            if t0.elapsed() > timeout {
                return false;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        true
    }

    fn poll_jobs(&mut self) {
        if let Some(rx) = &self.stats_rx
            && let Ok(mut frames) = rx.try_recv()
        {
            // The open frame's summary comes from the document (it may have unsaved edits).
            if self.frame < frames.len() {
                frames[self.frame] = FrameSummary::of(self.doc.annotations());
            }
            self.frames = frames;
            self.stats_rx = None;
            self.refresh_stats();
        }
        let mut done = Vec::new();
        for (k, j) in self.jobs.iter().enumerate() {
            match j.rx.try_recv() {
                Ok(r) => done.push((k, Some(r))),
                Err(mpsc::TryRecvError::Disconnected) => done.push((k, None)),
                Err(mpsc::TryRecvError::Empty) => {}
            }
        }
        for (k, r) in done.into_iter().rev() {
            let job = self.jobs.remove(k);
            match r {
                Some(JobResult::Propagated(Ok(steps), summaries)) => {
                    for (f, s) in summaries {
                        if f < self.frames.len() {
                            self.frames[f] = s;
                        }
                    }
                    self.refresh_stats();
                    let added: usize = steps.iter().map(|s| s.added).sum();
                    let last = steps.last().map_or(self.frame, |s| s.frame);
                    self.message = format!(
                        "propagated: {added} instance(s) added over frames {}..={last} (source: propagated, pending; accept with Y)",
                        self.frame + 1
                    );
                }
                Some(JobResult::Propagated(Err(e), _)) => self.error = Some(format!("propagation failed: {e}")),
                Some(JobResult::Exported(Ok(s))) => self.message = s.lines().next().unwrap_or("exported").to_string(),
                Some(JobResult::Exported(Err(e))) => self.error = Some(format!("export failed: {e}")),
                None => self.error = Some(format!("{} stopped unexpectedly", job.label)),
            }
        }
    }

    fn poll_images(&mut self, ctx: &egui::Context) {
        for d in self.loader.poll() {
            match d.image {
                Ok(img) => {
                    if d.frame.abs_diff(self.frame) <= TEXTURE_WINDOW {
                        let t = ctx.load_texture(format!("ksi-frame-{}", d.frame), img, TextureOptions::LINEAR);
                        self.textures.insert(d.frame, t);
                    }
                }
                Err(e) => {
                    self.image_errors.insert(d.frame, e);
                }
            }
        }
        if self.first_image_after.is_none() && self.image_ready() {
            self.first_image_after = Some(self.opened_at.elapsed());
        }
    }

    fn autosave_tick(&mut self, ctx: &egui::Context) {
        let now = Instant::now();
        if self.doc.revision() != self.summary_revision {
            self.summary_revision = self.doc.revision();
            if self.frame < self.frames.len() {
                self.frames[self.frame] = FrameSummary::of(self.doc.annotations());
                self.refresh_stats();
            }
        }
        if self.write_blocked.is_some() {
            return;
        }
        self.autosave.sync_revision(self.doc.revision(), now);
        if !self.doc.in_group()
            && let Some(r) = self.autosave.tick(now, self.doc.annotations())
        {
            match r {
                Ok(()) => {
                    if self.error.as_deref().is_some_and(|e| e.starts_with("save failed")) {
                        self.error = None;
                    }
                }
                Err(e) => self.error = Some(format!("save failed: {e}")),
            }
        }
        if let SaveState::Failed(e) = self.autosave.state()
            && self.error.is_none()
        {
            self.error = Some(format!("save failed: {e}"));
        }
        if !self.autosave.is_clean() {
            ctx.request_repaint_after(Duration::from_millis(250));
        }
    }

    // ------------------------------------------------------------------ UI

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

    fn menu_bar(&mut self, ui: &mut Ui, actions: &mut Vec<Action>) {
        egui::MenuBar::new().ui(ui, |ui| {
            ui.menu_button("File", |ui| {
                if ui.button("Save (Ctrl+S)").clicked() {
                    actions.push(Action::Save);
                }
                if ui.button("Export COCO / YOLO (dataset panel)").clicked() {
                    actions.push(Action::Export);
                }
                if self.sessions.len() > 1 {
                    ui.separator();
                    for (k, s) in self.sessions.iter().enumerate() {
                        let name = s.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
                        if ui.selectable_label(k == self.session_idx, format!("Session {name}")).clicked() {
                            actions.push(Action::OpenSession(k));
                        }
                    }
                }
                ui.separator();
                if ui.button("Quit").clicked() {
                    ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
                }
            });
            ui.menu_button("Edit", |ui| {
                if ui.add_enabled(self.doc.undo_len() > 0, egui::Button::new("Undo (Ctrl+Z)")).clicked() {
                    actions.push(Action::Undo);
                }
                if ui.add_enabled(self.doc.redo_len() > 0, egui::Button::new("Redo (Ctrl+Shift+Z)")).clicked() {
                    actions.push(Action::Redo);
                }
                if ui.add_enabled(self.selected.is_some(), egui::Button::new("Delete selected (Del)")).clicked()
                    && let Some(id) = self.selected
                {
                    actions.push(Action::Delete(id));
                }
                if ui.button("Copy previous frame (C)").clicked() {
                    actions.push(Action::CopyPrevious);
                }
                if ui.button("Accept pending (Y)").clicked() {
                    actions.push(Action::AcceptAll);
                }
            });
            ui.menu_button("Frame", |ui| {
                for (label, a) in [
                    ("Next (Right)", Action::Next),
                    ("Previous (Left)", Action::Prev),
                    ("Next unlabelled (U)", Action::NextUnlabelled),
                    ("Next unreviewed (R)", Action::NextUnreviewed),
                    ("Propagate to next N (G)", Action::Propagate),
                    ("Fit view (F)", Action::Fit),
                ] {
                    if ui.button(label).clicked() {
                        actions.push(a);
                    }
                }
            });
            ui.menu_button("Model", |ui| {
                let r = ui.add_enabled(self.prelabeler.is_some(), egui::Button::new("Pre-label frame (Ctrl+M)"));
                let r = r.on_disabled_hover_text("Needs a model: start with `ksi-annotate --model yolo-seg.onnx <session>`");
                if r.clicked() {
                    actions.push(Action::PreLabel);
                }
            });
            ui.menu_button("Help", |ui| {
                if ui.button("Keyboard shortcuts (F1 / ?)").clicked() {
                    actions.push(Action::Help);
                }
            });
            ui.separator();
            let name = &self.session.meta.name;
            let f = &self.session.meta.frames[self.frame];
            ui.label(format!("{name} | frame {}/{} | {}", self.frame + 1, self.session.len(), f.image));
        });
    }

    fn tools_panel(&mut self, ui: &mut Ui, actions: &mut Vec<Action>) {
        ui.heading("Tools");
        for t in Tool::ALL {
            if ui.selectable_label(self.tool == t, t.label()).clicked() {
                actions.push(Action::Tool(t));
            }
        }
        ui.add(egui::Slider::new(&mut self.radius, 1.0..=200.0).logarithmic(true).text("brush radius ([ ])"));
        ui.separator();
        ui.heading("Class");
        for (k, c) in Class::ALL.into_iter().enumerate() {
            let [r, g, b] = c.colour();
            let text = egui::RichText::new(format!("{} {}", k + 1, c.name())).color(Color32::from_rgb(r, g, b)).strong();
            if ui.selectable_label(self.class == c, text).clicked() {
                actions.push(Action::Class(c));
            }
        }
        ui.separator();
        ui.heading("Frame");
        let status = self.doc.annotations().status;
        for (s, label) in [
            (ImageStatus::Todo, "todo"),
            (ImageStatus::Annotated, "annotated"),
            (ImageStatus::Reviewed, "reviewed"),
            (ImageStatus::Rejected, "rejected"),
        ] {
            if ui.radio(status == s, label).clicked() {
                actions.push(Action::Status(s));
            }
        }
        ui.horizontal(|ui| {
            if ui.button("< Prev").clicked() {
                actions.push(Action::Prev);
            }
            if ui.button("Next >").clicked() {
                actions.push(Action::Next);
            }
        });
        if ui.button("Next unlabelled (U)").clicked() {
            actions.push(Action::NextUnlabelled);
        }
        if ui.button("Next unreviewed (R)").clicked() {
            actions.push(Action::NextUnreviewed);
        }
        if ui.button("Copy previous frame (C)").clicked() {
            actions.push(Action::CopyPrevious);
        }
        ui.separator();
        ui.heading("Propagation");
        ui.horizontal(|ui| {
            let l = ui.label("frames");
            ui.add(egui::DragValue::new(&mut self.prop_steps).range(1..=50)).labelled_by(l.id);
        });
        if ui.add_enabled(self.jobs.is_empty(), egui::Button::new(format!("Propagate to next {} (G)", self.prop_steps))).clicked() {
            actions.push(Action::Propagate);
        }
        let pending = self.doc.pending_count();
        if ui.add_enabled(pending > 0, egui::Button::new(format!("Accept {pending} pending (Y)"))).clicked() {
            actions.push(Action::AcceptAll);
        }
        ui.separator();
        let r = ui.add_enabled(self.prelabeler.is_some(), egui::Button::new("Pre-label with model (Ctrl+M)"));
        if r.on_disabled_hover_text("Needs a model: start with `ksi-annotate --model yolo-seg.onnx <session>`").clicked() {
            actions.push(Action::PreLabel);
        }
        if ui.button("Shortcuts (F1)").clicked() {
            actions.push(Action::Help);
        }
    }

    fn instances_panel(&mut self, ui: &mut Ui, actions: &mut Vec<Action>) {
        let ann = self.doc.annotations();
        ui.heading(format!("Instances ({})", ann.instances.len()));
        let mut order = self.doc.draw_order();
        order.reverse(); // front first
        let row_h = 24.0;
        let list_h = (ui.available_height() - 260.0).max(120.0);
        egui::ScrollArea::vertical().id_salt("ksi-instance-list").max_height(list_h).auto_shrink([false, true]).show_rows(
            ui,
            row_h,
            order.len(),
            |ui, range| {
                for &id in &order[range] {
                    let Some(inst) = self.doc.instance(id) else { continue };
                    ui.horizontal(|ui| {
                        let [r, g, b] = inst.class.colour();
                        let sel = self.selected == Some(id);
                        let text = egui::RichText::new(format!("#{id}")).color(Color32::from_rgb(r, g, b)).strong();
                        if ui.selectable_label(sel, text).on_hover_text("select").clicked() {
                            actions.push(Action::Select(Some(id)));
                        }
                        egui::ComboBox::new(("ksi-class", id), "class").width(78.0).selected_text(inst.class.name()).show_ui(ui, |ui| {
                            for c in Class::ALL {
                                if ui.selectable_label(inst.class == c, c.name()).clicked() && c != inst.class {
                                    actions.push(Action::SetClass(id, c));
                                }
                            }
                        });
                        ui.label(inst.track_id.map_or("track -".to_string(), |t| format!("track {t}")));
                        let mut vis = !inst.hidden;
                        if ui.checkbox(&mut vis, "visible").on_hover_text("visible").changed() {
                            actions.push(Action::SetHidden(id, !vis));
                        }
                        let mut lock = inst.locked;
                        if ui.checkbox(&mut lock, "lock").on_hover_text("locked").changed() {
                            actions.push(Action::SetLocked(id, lock));
                        }
                        if ui.small_button("up").on_hover_text("to front (z-order up)").clicked() {
                            actions.push(Action::ZUp(id));
                        }
                        if ui.small_button("down").on_hover_text("to back (z-order down)").clicked() {
                            actions.push(Action::ZDown(id));
                        }
                        let src = match inst.source {
                            Source::Manual => "manual",
                            Source::Model => "model",
                            Source::Propagated => "propagated",
                            Source::Synthetic => "synthetic",
                            Source::Import => "import",
                        };
                        let rev = match inst.review {
                            Review::Pending => "pending",
                            Review::Accepted => "accepted",
                            Review::Rejected => "rejected",
                        };
                        ui.label(format!("{src}/{rev}"));
                        if inst.review == Review::Pending
                            && matches!(inst.source, Source::Propagated | Source::Model)
                            && ui.small_button("accept").on_hover_text("accept").clicked()
                        {
                            actions.push(Action::AcceptInstance(id));
                        }
                        if ui.small_button("delete").on_hover_text("delete").clicked() {
                            actions.push(Action::Delete(id));
                        }
                    });
                }
            },
        );
        ui.separator();
        egui::CollapsingHeader::new("Dataset").default_open(true).show(ui, |ui| self.dataset_panel(ui, actions));
    }

    fn dataset_panel(&mut self, ui: &mut Ui, actions: &mut Vec<Action>) {
        let st = &self.stats;
        if self.stats_rx.is_some() {
            ui.label("scanning annotation files...");
        }
        ui.add(egui::ProgressBar::new(st.labelled_fraction() as f32).text(format!(
            "labelled {}/{}",
            st.frames - st.by_status[0],
            st.frames
        )));
        ui.add(
            egui::ProgressBar::new(st.reviewed_fraction() as f32)
                .text(format!("reviewed {} | rejected {}", st.by_status[2], st.by_status[3])),
        );
        egui::Grid::new("ksi-class-counts").num_columns(3).show(ui, |ui| {
            for (k, c) in Class::ALL.into_iter().enumerate() {
                let [r, g, b] = c.colour();
                ui.colored_label(Color32::from_rgb(r, g, b), "##");
                ui.label(c.name());
                ui.label(st.per_class[k].to_string());
                if k % 2 == 1 {
                    ui.end_row();
                }
            }
        });
        ui.label(format!(
            "{} pending propagated/model instance(s){}",
            st.pending,
            if st.errors > 0 { format!(", {} unreadable file(s)", st.errors) } else { String::new() }
        ));
        ui.horizontal(|ui| {
            ui.radio_value(&mut self.export_yolo, false, "COCO");
            ui.radio_value(&mut self.export_yolo, true, "YOLO");
        });
        ui.horizontal(|ui| {
            let l = ui.label("into");
            ui.add(egui::TextEdit::singleline(&mut self.export_dir).desired_width(260.0)).labelled_by(l.id);
        });
        if ui.add_enabled(self.jobs.is_empty(), egui::Button::new("Export")).clicked() {
            actions.push(Action::Export);
        }
    }

    fn filmstrip(&mut self, ui: &mut Ui, actions: &mut Vec<Action>) {
        let n = self.session.len();
        let cell = vec2(64.0, 44.0);
        let current = self.frame;
        let scroll = std::mem::take(&mut self.scroll_filmstrip);
        egui::ScrollArea::horizontal().id_salt("ksi-filmstrip").show_viewport(ui, |ui, viewport| {
            let (rect, resp) = ui.allocate_exact_size(vec2(cell.x * n as f32, cell.y), Sense::click());
            resp.widget_info(|| WidgetInfo::labeled(Role::Button, true, "Filmstrip: click a frame to open it"));
            let first = (viewport.min.x / cell.x).floor().max(0.0) as usize;
            let last = ((viewport.max.x / cell.x).ceil() as usize).min(n);
            let painter = ui.painter_at(rect);
            for i in first..last {
                let r = Rect::from_min_size(rect.min + vec2(i as f32 * cell.x, 0.0), cell).shrink(2.0);
                let fill = match self.frames.get(i).and_then(|f| f.status) {
                    None | Some(ImageStatus::Todo) => Color32::from_gray(60),
                    Some(ImageStatus::Annotated) => Color32::from_rgb(40, 90, 160),
                    Some(ImageStatus::Reviewed) => Color32::from_rgb(40, 140, 60),
                    Some(ImageStatus::Rejected) => Color32::from_rgb(150, 40, 40),
                };
                painter.rect_filled(r, 3.0, fill);
                if let Some(t) = self.textures.get(&i) {
                    painter.image(
                        t.id(),
                        r.shrink(3.0),
                        Rect::from_min_max(Pos2::ZERO, egui::pos2(1.0, 1.0)),
                        Color32::from_white_alpha(200),
                    );
                }
                if self.frames.get(i).is_some_and(|f| f.pending > 0) {
                    painter.circle_filled(r.right_top() + vec2(-6.0, 6.0), 4.0, Color32::YELLOW);
                }
                painter.text(
                    r.left_bottom() + vec2(3.0, -2.0),
                    egui::Align2::LEFT_BOTTOM,
                    i.to_string(),
                    egui::FontId::monospace(10.0),
                    Color32::WHITE,
                );
                if i == current {
                    painter.rect_stroke(r, 3.0, Stroke::new(2.0, Color32::WHITE), egui::StrokeKind::Outside);
                }
            }
            if scroll {
                let r = Rect::from_min_size(rect.min + vec2(current as f32 * cell.x, 0.0), cell);
                ui.scroll_to_rect(r, Some(egui::Align::Center));
            }
            if resp.clicked()
                && let Some(p) = resp.interact_pointer_pos()
            {
                let i = ((p.x - rect.min.x) / cell.x).floor() as usize;
                if i < n {
                    actions.push(Action::Goto(i));
                }
            }
        });
    }

    fn status_bar(&mut self, ui: &mut Ui) {
        ui.horizontal(|ui| {
            let (text, colour) = match (self.write_blocked.is_some(), self.autosave.state()) {
                (true, _) => ("not saving (file unreadable)".to_string(), Color32::from_rgb(255, 80, 80)),
                (_, SaveState::Clean) => ("saved".to_string(), Color32::from_rgb(110, 200, 110)),
                (_, SaveState::Dirty) => ("unsaved changes (autosave on)".to_string(), Color32::from_rgb(230, 200, 80)),
                (_, SaveState::Saving) => ("saving...".to_string(), Color32::from_rgb(230, 200, 80)),
                (_, SaveState::Failed(_)) => ("SAVE FAILED".to_string(), Color32::from_rgb(255, 80, 80)),
            };
            ui.colored_label(colour, text);
            ui.separator();
            ui.label(format!("zoom {:.0}%", self.view.zoom * 100.0));
            if let Some((c, r)) = self.hover_px {
                ui.label(format!("px ({c}, {r})"));
            }
            ui.label(format!("drawn {} culled {}", self.last_paint.drawn, self.last_paint.culled));
            ui.label(format!("undo {} redo {}", self.doc.undo_len(), self.doc.redo_len()));
            for j in &self.jobs {
                let (d, t) = (j.progress.0.load(Ordering::Relaxed), j.progress.1.load(Ordering::Relaxed));
                ui.add(egui::Spinner::new());
                ui.label(if t > 0 { format!("{} ({d}/{t})", j.label) } else { j.label.clone() });
            }
            ui.separator();
            if let Some(e) = &self.error {
                ui.colored_label(Color32::from_rgb(255, 90, 90), format!("! {e}"));
                if ui.small_button("dismiss").clicked() {
                    self.error = None;
                }
            } else {
                ui.label(&self.message);
            }
        });
    }

    fn keyboard(&mut self, ui: &mut Ui, actions: &mut Vec<Action>) {
        if ui.ctx().egui_wants_keyboard_input() {
            return;
        }
        let sel = self.selected;
        let drawing = self.doc.draft().is_some();
        let cmd = Modifiers::COMMAND;
        ui.input_mut(|i| {
            let mut key = |m: Modifiers, k: Key| i.consume_key(m, k);
            if key(cmd | Modifiers::SHIFT, Key::Z) || key(cmd, Key::Y) {
                actions.push(Action::Redo);
            }
            if key(cmd, Key::Z) {
                actions.push(Action::Undo);
            }
            if key(cmd, Key::S) {
                actions.push(Action::Save);
            }
            if key(cmd, Key::M) {
                actions.push(Action::PreLabel);
            }
            for (k, s) in [
                (Key::Num1, ImageStatus::Todo),
                (Key::Num2, ImageStatus::Annotated),
                (Key::Num3, ImageStatus::Reviewed),
                (Key::Num4, ImageStatus::Rejected),
            ] {
                if key(cmd, k) {
                    actions.push(Action::Status(s));
                }
            }
            if let Some(id) = sel {
                let inst_hidden = self.doc.instance(id).is_some_and(|i| i.hidden);
                let inst_locked = self.doc.instance(id).is_some_and(|i| i.locked);
                if key(cmd, Key::H) {
                    actions.push(Action::SetHidden(id, !inst_hidden));
                }
                if key(cmd, Key::ArrowUp) {
                    actions.push(Action::ZUp(id));
                }
                if key(cmd, Key::ArrowDown) {
                    actions.push(Action::ZDown(id));
                }
                if key(Modifiers::NONE, Key::L) {
                    actions.push(Action::SetLocked(id, !inst_locked));
                }
                if key(Modifiers::NONE, Key::Delete) || (!drawing && key(Modifiers::NONE, Key::Backspace)) {
                    actions.push(Action::Delete(id));
                }
            }
            let none = Modifiers::NONE;
            for (k, t) in
                [(Key::V, Tool::Select), (Key::P, Tool::Polygon), (Key::H, Tool::Hole), (Key::B, Tool::Brush), (Key::E, Tool::Eraser)]
            {
                if key(none, k) {
                    actions.push(Action::Tool(t));
                }
            }
            if key(none, Key::OpenBracket) {
                actions.push(Action::Radius(1.0 / 1.25));
            }
            if key(none, Key::CloseBracket) {
                actions.push(Action::Radius(1.25));
            }
            for (k, c) in [Key::Num1, Key::Num2, Key::Num3, Key::Num4, Key::Num5, Key::Num6].into_iter().zip(Class::ALL) {
                if key(none, k) {
                    actions.push(Action::Class(c));
                }
            }
            if key(none, Key::Enter) {
                actions.push(Action::ClosePolygon);
            }
            if drawing && key(none, Key::Backspace) {
                actions.push(Action::PopVertex);
            }
            if key(none, Key::Escape) {
                actions.push(Action::Escape);
            }
            if key(none, Key::Tab) {
                actions.push(Action::SelectNext);
            }
            let simple = [
                (Key::C, Action::CopyPrevious),
                (Key::G, Action::Propagate),
                (Key::Y, Action::AcceptAll),
                (Key::ArrowRight, Action::Next),
                (Key::PageDown, Action::Next),
                (Key::ArrowLeft, Action::Prev),
                (Key::PageUp, Action::Prev),
                (Key::U, Action::NextUnlabelled),
                (Key::R, Action::NextUnreviewed),
                (Key::F, Action::Fit),
                (Key::F1, Action::Help),
            ];
            for (k, a) in simple {
                if key(none, k) {
                    actions.push(a);
                }
            }
            if i.consume_key(Modifiers::SHIFT, Key::Questionmark) || i.consume_key(none, Key::Questionmark) {
                actions.push(Action::Help);
            }
        });
    }

    fn canvas(&mut self, ui: &mut Ui) {
        let rect = ui.available_rect_before_wrap();
        let resp = ui.allocate_rect(rect, Sense::click_and_drag());
        resp.widget_info(|| WidgetInfo::labeled(Role::Canvas, true, "Image canvas"));
        let (w, h) = (self.doc.annotations().width, self.doc.annotations().height);
        if self.fit_pending || self.canvas_rect.size() != rect.size() && self.canvas_rect == Rect::NOTHING {
            let fit = ScreenFromImage::fit([w as f64, h as f64], [rect.width() as f64, rect.height() as f64]);
            self.view = fit.pan_by([rect.min.x as f64, rect.min.y as f64]);
            self.fit_pending = false;
        }
        self.canvas_rect = rect;
        let painter = ui.painter_at(rect);
        painter.rect_filled(rect, 0.0, Color32::from_gray(24));
        let image_rect = box_to_screen(&self.view, [0.0, 0.0, w as f64, h as f64]);
        match self.textures.get(&self.frame) {
            Some(t) => {
                painter.image(t.id(), image_rect, Rect::from_min_max(Pos2::ZERO, egui::pos2(1.0, 1.0)), Color32::WHITE);
            }
            None => {
                painter.rect_filled(image_rect, 0.0, Color32::from_gray(45));
                let msg = self.image_errors.get(&self.frame).map_or("loading image...".to_string(), |e| format!("cannot load image: {e}"));
                painter.text(rect.center(), egui::Align2::CENTER_CENTER, msg, egui::FontId::proportional(16.0), Color32::LIGHT_GRAY);
            }
        }
        self.overlay.sync(ui.ctx(), self.doc.annotations());
        let order = self.doc.draw_order();
        self.last_paint = self.overlay.paint(&painter, &self.view, self.doc.annotations(), &order, self.selected);
        self.canvas_input(ui, &resp, &order);
        self.paint_tool_feedback(ui, &painter);
    }

    fn canvas_input(&mut self, ui: &mut Ui, resp: &egui::Response, order: &[u32]) {
        let image_from_screen = self.view.inverse();
        let to_img = |p: Pos2| image_from_screen.apply([p.x as f64, p.y as f64]);
        let (w, h) = (self.doc.annotations().width, self.doc.annotations().height);
        let hover = resp.hover_pos();
        self.hover_px = hover.and_then(|p| image_from_screen.pixel([p.x as f64, p.y as f64], w, h));
        let (scroll, zoom, space, modifiers, primary_down, press_origin, pointer) = ui.input(|i| {
            (
                i.smooth_scroll_delta.y,
                i.zoom_delta(),
                i.key_down(Key::Space),
                i.modifiers,
                i.pointer.primary_down(),
                i.pointer.press_origin(),
                i.pointer.interact_pos(),
            )
        });
        // Zoom about the cursor.
        if let Some(c) = hover
            && (scroll != 0.0 || zoom != 1.0)
        {
            let factor = zoom as f64 * (scroll as f64 * 0.0025).exp();
            self.view = self.view.zoom_about([c.x as f64, c.y as f64], factor);
        }
        // Pan.
        if resp.dragged_by(PointerButton::Middle) || (space && resp.dragged_by(PointerButton::Primary)) {
            let d = resp.drag_delta();
            self.view = self.view.pan_by([d.x as f64, d.y as f64]);
            if resp.dragged_by(PointerButton::Primary) {
                self.drag = Some(Drag::Pan);
            }
            return;
        }
        if matches!(self.drag, Some(Drag::Pan)) {
            if !primary_down {
                self.drag = None;
            }
            return;
        }
        let tol = image_from_screen.scale_len(HIT_TOLERANCE);
        match self.tool {
            Tool::Polygon | Tool::Hole => {
                if resp.clicked_by(PointerButton::Primary)
                    && let Some(p) = resp.interact_pointer_pos()
                {
                    if self.doc.draft().is_none() {
                        self.doc.begin_polygon(self.class);
                    }
                    let closes = self
                        .doc
                        .draft()
                        .is_some_and(|d| d.vertices.len() >= 3 && to_screen(&self.view, d.vertices[0]).distance(p) as f64 <= HIT_TOLERANCE);
                    if closes {
                        self.apply(Action::ClosePolygon);
                    } else if let Err(e) = self.doc.draft_push(to_img(p)) {
                        self.error = Some(e.to_string());
                    }
                }
            }
            Tool::Select => self.select_input(ui, resp, order, tol, modifiers, press_origin),
            Tool::Brush | Tool::Eraser => {
                let erase = self.tool == Tool::Eraser;
                let down = primary_down && (resp.is_pointer_button_down_on() || matches!(self.drag, Some(Drag::Brush { .. })));
                match (down, pointer) {
                    (true, Some(p)) => {
                        let ip = to_img(p);
                        let r = self.radius;
                        match self.drag {
                            Some(Drag::Brush { id, last }) => {
                                if last != ip
                                    && let Err(e) = self.doc.paint_line(id, last, ip, r, erase)
                                {
                                    self.error = Some(e.to_string());
                                }
                                self.drag = Some(Drag::Brush { id, last: ip });
                            }
                            _ => {
                                let target = self.selected.filter(|id| self.doc.instance(*id).is_some_and(|i| !i.locked));
                                self.doc.begin_group();
                                let id = match (target, erase) {
                                    (Some(id), _) => Some(id),
                                    (None, false) => match self.doc.add_mask_instance(self.class, Source::Manual, None, &Mask::new(w, h)) {
                                        Ok(id) => {
                                            self.selected = Some(id);
                                            Some(id)
                                        }
                                        Err(e) => {
                                            self.error = Some(e.to_string());
                                            None
                                        }
                                    },
                                    (None, true) => {
                                        self.message = "select an (unlocked) instance to erase from".into();
                                        None
                                    }
                                };
                                match id {
                                    Some(id) => {
                                        if let Err(e) = self.doc.paint_line(id, ip, ip, r, erase) {
                                            self.error = Some(e.to_string());
                                        }
                                        self.drag = Some(Drag::Brush { id, last: ip });
                                    }
                                    None => self.doc.end_group(),
                                }
                            }
                        }
                    }
                    _ => {
                        if matches!(self.drag, Some(Drag::Brush { .. })) {
                            self.doc.end_group();
                            self.drag = None;
                        }
                    }
                }
            }
        }
    }

    fn select_input(
        &mut self,
        ui: &mut Ui,
        resp: &egui::Response,
        order: &[u32],
        tol: f64,
        modifiers: Modifiers,
        press_origin: Option<Pos2>,
    ) {
        let image_from_screen = self.view.inverse();
        let to_img = |p: Pos2| image_from_screen.apply([p.x as f64, p.y as f64]);
        let (w, h) = (self.doc.annotations().width, self.doc.annotations().height);
        let hit_at = |app: &Self, p: Pos2| {
            image_from_screen.pixel([p.x as f64, p.y as f64], w, h).and_then(|(c, r)| app.overlay.hit(app.doc.annotations(), order, c, r))
        };
        if resp.drag_started_by(PointerButton::Primary)
            && let Some(o) = press_origin
        {
            let io = to_img(o);
            let vertex = self.selected.and_then(|id| {
                let inst = self.doc.instance(id)?;
                (!inst.locked).then(|| polyops::nearest_vertex(inst, io, tol)).flatten().map(|v| (id, v))
            });
            if let Some((id, v)) = vertex {
                self.doc.begin_group();
                self.drag = Some(Drag::Vertex { id, v });
            } else if let Some(id) = hit_at(self, o) {
                self.selected = Some(id);
                if self.doc.instance(id).is_some_and(|i| !i.locked) {
                    self.doc.begin_group();
                    self.drag = Some(Drag::Move { id, last: io });
                }
            }
        }
        if resp.dragged_by(PointerButton::Primary)
            && let Some(p) = resp.interact_pointer_pos()
        {
            let ip = to_img(p);
            match self.drag {
                Some(Drag::Vertex { id, v }) => {
                    if let Err(e) = self.doc.move_vertex(id, v, ip) {
                        self.error = Some(e.to_string());
                    }
                }
                Some(Drag::Move { id, last }) => {
                    let raster = self.doc.instance(id).is_some_and(|i| i.rle.is_some());
                    let mut d = [ip[0] - last[0], ip[1] - last[1]];
                    if raster {
                        d = [d[0].round(), d[1].round()];
                    }
                    if d != [0.0, 0.0] {
                        if let Err(e) = self.doc.translate(id, d) {
                            self.error = Some(e.to_string());
                        }
                        self.drag = Some(Drag::Move { id, last: [last[0] + d[0], last[1] + d[1]] });
                    }
                }
                _ => {}
            }
        }
        if resp.drag_stopped() && matches!(self.drag, Some(Drag::Vertex { .. } | Drag::Move { .. })) {
            self.doc.end_group();
            self.drag = None;
        }
        let clicked = resp.clicked_by(PointerButton::Primary);
        let right = resp.clicked_by(PointerButton::Secondary);
        if (clicked || right || resp.double_clicked())
            && let Some(p) = resp.interact_pointer_pos()
        {
            let ip = to_img(p);
            let sel_inst = self.selected.and_then(|id| self.doc.instance(id).map(|i| (id, i.clone())));
            if let Some((id, inst)) = &sel_inst
                && !inst.polygons.is_empty()
            {
                if (right || (clicked && modifiers.alt))
                    && let Some(v) = polyops::nearest_vertex(inst, ip, tol)
                {
                    if let Err(e) = self.doc.delete_vertex(*id, v) {
                        self.error = Some(e.to_string());
                    }
                    return;
                }
                if (resp.double_clicked() || (clicked && modifiers.command))
                    && polyops::nearest_vertex(inst, ip, tol).is_none()
                    && let Some((v, q)) = polyops::nearest_edge(inst, ip, tol)
                {
                    if let Err(e) = self.doc.insert_vertex(*id, v, q) {
                        self.error = Some(e.to_string());
                    }
                    return;
                }
            }
            if clicked {
                self.selected = hit_at(self, p);
            }
        }
        let _ = ui;
    }

    fn paint_tool_feedback(&self, ui: &Ui, painter: &egui::Painter) {
        let hover = ui.input(|i| i.pointer.hover_pos()).filter(|p| self.canvas_rect.contains(*p));
        if let Some(d) = self.doc.draft() {
            let colour = if self.tool == Tool::Hole { Color32::from_rgb(255, 80, 80) } else { Color32::WHITE };
            let pts: Vec<Pos2> = d.vertices.iter().map(|p| to_screen(&self.view, *p)).collect();
            if pts.len() >= 2 {
                painter.add(egui::Shape::line(pts.clone(), Stroke::new(2.0, colour)));
            }
            if let (Some(last), Some(hp)) = (pts.last(), hover) {
                painter.line_segment([*last, hp], Stroke::new(1.0, colour.gamma_multiply(0.6)));
            }
            for (k, p) in pts.iter().enumerate() {
                let closable = k == 0 && pts.len() >= 3 && hover.is_some_and(|h| h.distance(*p) as f64 <= HIT_TOLERANCE);
                painter.circle_filled(*p, if closable { 7.0 } else { 3.5 }, colour);
            }
        }
        if matches!(self.tool, Tool::Brush | Tool::Eraser)
            && let Some(hp) = hover
        {
            let r = self.view.scale_len(self.radius) as f32;
            let c = if self.tool == Tool::Eraser { Color32::from_rgb(255, 90, 90) } else { Color32::WHITE };
            painter.circle_stroke(hp, r, Stroke::new(1.5, c));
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

/// The frame's annotations: the newer of file and journal, or a new empty document. Returns a
/// note when the journal was taken, and a reason to block writes when the file exists but cannot
/// be read (so autosave never overwrites it).
fn load_annotations(session: &Session, frame: usize) -> (ImageAnnotations, Option<String>, Option<String>) {
    let cam = session.camera();
    let empty = || ImageAnnotations::new(session.meta.frames[frame].image.clone(), cam.width, cam.height);
    match ksi_annotate_core::recover_with_source(session, frame) {
        Some((a, RecoverySource::Journal)) => (a, Some(format!("frame {frame}: recovered unsaved edits from the autosave journal")), None),
        Some((a, RecoverySource::File)) => (a, None, None),
        None => {
            let path = session.annotation_path(frame);
            if path.exists() {
                let why = match session.read_annotations(frame) {
                    Err(e) => e.to_string(),
                    Ok(_) => format!("{}: size differs from the camera", path.display()),
                };
                (empty(), None, Some(format!("{why} - fix or remove the file; edits here are not saved")))
            } else {
                (empty(), None, None)
            }
        }
    }
}

fn default_export_dir(session: &Session, yolo: bool) -> String {
    let root = session.root();
    let name = root.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "session".into());
    let parent = root.parent().unwrap_or(root);
    parent.join(format!("{name}-{}", if yolo { "yolo" } else { "coco" })).display().to_string()
}
