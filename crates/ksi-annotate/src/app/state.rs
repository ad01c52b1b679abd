//! Application state: accessors, frame loading and leaving, saving, image and autosave polling.

use super::*;

impl AnnotatorApp {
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

    /// Saves the open frame now (end of stroke, flush of the autosave). Journal-only (the file
    /// is unreadable, or another program changed it): the journal is written and the error says
    /// so.
    pub fn flush(&mut self) -> Result<(), String> {
        self.doc.end_group();
        self.autosave.sync_revision(self.doc.revision(), Instant::now());
        if self.autosave.is_clean() {
            return Ok(());
        }
        match self.autosave.flush(Instant::now(), self.doc.annotations()) {
            Ok(()) => {
                self.base = self.doc.annotations().clone();
                self.frames[self.frame] = FrameSummary::of(self.doc.annotations());
                self.refresh_stats();
                if self.error.as_deref().is_some_and(|e| e.starts_with("save failed")) {
                    self.error = None;
                }
                Ok(())
            }
            Err(e @ EditError::JournalOnly { .. }) => {
                let msg = format!("frame {}: {e}", self.frame);
                self.error = Some(msg.clone());
                Err(msg)
            }
            Err(e) => {
                let msg = format!("save failed: {e}");
                self.error = Some(msg.clone());
                Err(msg)
            }
        }
    }

    /// Whether another program changed the open frame's file while it had unsaved edits (the
    /// status bar offers merge / theirs / mine).
    pub fn external_conflict(&self) -> bool {
        self.unreadable.is_none() && self.autosave.held().is_some()
    }

    // ------------------------------------------------------------------ frames

    pub(super) fn load_frame(&mut self, frame: usize) {
        let old_size = (self.doc.annotations().width, self.doc.annotations().height);
        let now = Instant::now();
        let parked = self.parked.remove(&frame).filter(|p| p.autosave.held().is_some() || !p.autosave.changed_on_disk());
        if let Some(p) = parked {
            self.doc = p.doc;
            self.autosave = p.autosave;
            self.base = p.base;
            self.entry_revision = p.entry_revision;
            self.unreadable = p.unreadable;
            self.autosave.sync_revision(self.doc.revision(), now);
        } else {
            let (ann, note, unreadable) = load_annotations(&self.session, frame);
            self.base = ann.clone();
            self.doc = Doc::new(ann);
            self.autosave = Autosave::new(AutosavePaths::for_frame(&self.session, frame));
            if let Err(e) = self.autosave.track_file() {
                self.error = Some(e.to_string());
            }
            self.autosave.sync_revision(self.doc.revision(), now);
            if let Some(n) = note {
                // Recovered from the journal: not on disk as the annotation file yet.
                self.autosave.edit(now);
                self.message = n;
            }
            if let Some(b) = &unreadable {
                self.autosave.hold(b.clone());
                self.error = Some(b.clone());
            }
            self.unreadable = unreadable;
            self.entry_revision = self.doc.revision();
        }
        self.frame = frame;
        self.disk_checked = now;
        self.summary_revision = u64::MAX;
        self.selected = None;
        self.drag = None;
        self.overlay.clear();
        let size = (self.doc.annotations().width, self.doc.annotations().height);
        if size != old_size {
            self.fit_pending = true;
        }
        self.scroll_filmstrip = true;
        self.request_images();
    }

    /// Keeps the open frame's document (and undo history) for when it is opened again.
    pub(super) fn park_frame(&mut self) {
        let placeholder = Doc::new(ImageAnnotations::new("", self.doc.annotations().width, self.doc.annotations().height));
        let paths = AutosavePaths::for_frame(&self.session, self.frame);
        let p = Parked {
            doc: std::mem::replace(&mut self.doc, placeholder),
            autosave: std::mem::replace(&mut self.autosave, Autosave::new(paths)),
            base: std::mem::replace(&mut self.base, ImageAnnotations::new("", 1, 1)),
            entry_revision: self.entry_revision,
            unreadable: self.unreadable.take(),
        };
        self.parked.insert(self.frame, p);
        while self.parked.len() > PARKED_FRAMES {
            let f = self.frame;
            let Some(&far) = self.parked.keys().max_by_key(|k| k.abs_diff(f)) else { break };
            self.parked.remove(&far);
        }
    }

    /// The open frame's file changed on disk while the document has no unsaved edits: take the
    /// new content (one undo step), so that the next save cannot overwrite it.
    pub(super) fn reload_if_changed(&mut self, now: Instant) {
        if now.saturating_duration_since(self.disk_checked) < Duration::from_secs(2) {
            return;
        }
        self.disk_checked = now;
        if !self.autosave.is_clean() || self.doc.in_group() || !self.autosave.changed_on_disk() {
            return;
        }
        // Unreadable or removed: nothing to take; the next save stops (journal-only) and says so.
        let Ok(Some(theirs)) = self.session.read_annotations(self.frame) else { return };
        if (theirs.width, theirs.height) != (self.doc.annotations().width, self.doc.annotations().height) {
            return;
        }
        if let Err(e) = self.doc.replace_annotations(&theirs) {
            self.error = Some(e.to_string());
            return;
        }
        self.base = theirs;
        self.autosave = Autosave::new(AutosavePaths::for_frame(&self.session, self.frame));
        let _ = self.autosave.track_file();
        self.autosave.sync_revision(self.doc.revision(), now);
        self.overlay.clear();
        self.fix_selection();
        self.message = format!("frame {}: reloaded, another program changed its file (Ctrl+Z goes back)", self.frame);
    }

    pub(super) fn request_images(&mut self) {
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

    pub(super) fn goto(&mut self, frame: usize) -> Result<(), String> {
        if frame >= self.session.len() {
            return Err(format!("frame {frame} is out of range (the session has {} frames)", self.session.len()));
        }
        if frame == self.frame {
            return Ok(());
        }
        self.leave_frame()?;
        self.park_frame();
        self.load_frame(frame);
        Ok(())
    }

    /// Before switching frames: ends strokes, marks an edited `todo` frame `annotated`, saves.
    pub(super) fn leave_frame(&mut self) -> Result<(), String> {
        self.doc.end_group();
        self.doc.cancel_polygon();
        self.drag = None;
        let a = self.doc.annotations();
        if self.doc.revision() != self.entry_revision && a.status == ImageStatus::Todo && !a.instances.is_empty() {
            let _ = self.doc.set_status(ImageStatus::Annotated);
        }
        match self.flush() {
            // Journal-only: the edits are safe in the journal; the frame can be left.
            Err(_) if self.autosave.held().is_some() => Ok(()),
            r => r,
        }
    }

    pub(super) fn start_scan(&mut self) {
        let (tx, rx) = mpsc::channel();
        let s = self.session.clone();
        std::thread::spawn(move || {
            let _ = tx.send(scan(&s));
        });
        self.stats_rx = Some(rx);
    }

    pub(super) fn refresh_stats(&mut self) {
        self.stats = DatasetStats::from_frames(&self.frames);
    }

    pub(super) fn poll_images(&mut self, ctx: &egui::Context) {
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

    pub(super) fn autosave_tick(&mut self, ctx: &egui::Context) {
        let now = Instant::now();
        if self.doc.revision() != self.summary_revision {
            self.summary_revision = self.doc.revision();
            if self.frame < self.frames.len() {
                self.frames[self.frame] = FrameSummary::of(self.doc.annotations());
                self.refresh_stats();
            }
        }
        self.reload_if_changed(now);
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
                Err(e @ EditError::JournalOnly { .. }) => self.error = Some(format!("frame {}: {e}", self.frame)),
                Err(e) => self.error = Some(format!("save failed: {e}")),
            }
        }
        if let SaveState::JournalOnly(why) = self.autosave.state()
            && self.error.is_none()
        {
            self.error = Some(format!("frame {}: not saved ({why}); the edits are kept in the recovery journal", self.frame));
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
}

/// The frame's annotations: the newer of file and journal, or a new empty document. Returns a
/// note when the journal was taken, and why the file must not be written when it exists but
/// cannot be read (the edits then go to the journal only, and the journal's content, if any, is
/// what is shown).
pub(super) fn load_annotations(session: &Session, frame: usize) -> (ImageAnnotations, Option<String>, Option<String>) {
    let size = session.frame_size(frame);
    let empty = || ImageAnnotations::new(session.meta.frames[frame].image.clone(), size.0, size.1);
    let path = session.annotation_path(frame);
    let unreadable = path.exists().then(|| session.read_annotations(frame)).and_then(|r| match r {
        Err(e) => Some(e.to_string()),
        Ok(Some(a)) if (a.width, a.height) != size => Some(format!("{}: size differs from the frame's image", path.display())),
        Ok(_) => None,
    });
    let unreadable = unreadable
        .map(|why| format!("{why} - not saving over it: fix or remove the file; edits here are kept in the recovery journal only"));
    match ksi_annotate_core::recover_with_source(session, frame) {
        Some((a, RecoverySource::Journal)) => {
            (a, Some(format!("frame {frame}: recovered unsaved edits from the autosave journal")), unreadable)
        }
        Some((a, RecoverySource::File)) => (a, None, unreadable),
        None => (empty(), None, unreadable),
    }
}

pub(super) fn default_export_dir(session: &Session, yolo: bool) -> String {
    let root = session.root();
    let name = root.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "session".into());
    let parent = root.parent().unwrap_or(root);
    parent.join(format!("{name}-{}", if yolo { "yolo" } else { "coco" })).display().to_string()
}
