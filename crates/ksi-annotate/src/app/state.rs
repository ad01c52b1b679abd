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

    pub(super) fn load_frame(&mut self, frame: usize) {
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
        if self.write_blocked.is_some() {
            return Ok(());
        }
        self.flush()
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
}

/// The frame's annotations: the newer of file and journal, or a new empty document. Returns a
/// note when the journal was taken, and a reason to block writes when the file exists but cannot
/// be read (so autosave never overwrites it).
pub(super) fn load_annotations(session: &Session, frame: usize) -> (ImageAnnotations, Option<String>, Option<String>) {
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

pub(super) fn default_export_dir(session: &Session, yolo: bool) -> String {
    let root = session.root();
    let name = root.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "session".into());
    let parent = root.parent().unwrap_or(root);
    parent.join(format!("{name}-{}", if yolo { "yolo" } else { "coco" })).display().to_string()
}
