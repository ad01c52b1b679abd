//! Actions: everything a button, menu entry or shortcut can ask for, applied in one place.

use super::*;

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
    /// Another program changed the open frame's file while it had unsaved edits: resolve.
    Resolve(Resolution),
    /// Select the previous instance.
    SelectPrev,
    /// Convert the selected polygon instance to a raster mask (for the brush).
    ToRaster(u32),
}

/// How to resolve a write by another program to the open frame's file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Resolution {
    /// Three-way merge ([`ksi_annotate_core::merge::merge_external`]).
    Merge,
    /// Take the file on disk (my edits stay in the undo history).
    Theirs,
    /// Keep my version and write it over the file.
    Mine,
}

impl AnnotatorApp {
    /// Applies an action, as if its button or shortcut were used.
    pub fn apply(&mut self, a: Action) {
        let r = self.apply_inner(a);
        if let Err(e) = r {
            self.error = Some(e);
        }
    }

    pub(super) fn apply_inner(&mut self, a: Action) -> Result<(), String> {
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
            Action::SelectNext | Action::SelectPrev => {
                let order = self.doc.draw_order();
                let n = order.len().max(1);
                let step = if a == Action::SelectNext { 1 } else { n - 1 };
                self.selected = match self.selected.and_then(|s| order.iter().position(|&i| i == s)) {
                    Some(k) => order.get((k + step) % n).copied(),
                    None if a == Action::SelectNext => order.first().copied(),
                    None => order.last().copied(),
                };
                if let Some(id) = self.selected {
                    self.message = format!("selected #{id}");
                }
            }
            Action::ToRaster(id) => {
                if self.doc.to_raster(id).map_err(|e| e.to_string())? {
                    self.message = format!("#{id} converted from polygons to a raster mask (Ctrl+Z undoes)");
                }
            }
            Action::Resolve(r) => self.resolve_external(r)?,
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
            Action::Next | Action::Prev | Action::NextUnlabelled | Action::NextUnreviewed | Action::Goto(_) | Action::OpenSession(_) => {
                self.apply_nav(a)?
            }
            Action::Fit => {
                self.fit_pending = true;
                self.view_touched = false;
            }
            Action::Help => self.show_help = !self.show_help,
            Action::Export => self.start_export()?,
        }
        Ok(())
    }

    /// Resolves a write by another program to the open frame's file (see [`Resolution`]).
    fn resolve_external(&mut self, r: Resolution) -> Result<(), String> {
        self.doc.end_group();
        let (w, h) = (self.doc.annotations().width, self.doc.annotations().height);
        let theirs = match self.session.read_annotations(self.frame).map_err(|e| e.to_string())? {
            Some(t) if (t.width, t.height) != (w, h) => {
                return Err(format!("frame {}: the file on disk is {}x{}, not {w}x{h}", self.frame, t.width, t.height));
            }
            Some(t) => t,
            None => ImageAnnotations::new(self.doc.annotations().image.clone(), w, h),
        };
        match r {
            Resolution::Merge => {
                let (merged, rep) = ksi_annotate_core::merge::merge_external(&self.base, self.doc.annotations(), &theirs);
                self.doc.replace_annotations(&merged).map_err(|e| e.to_string())?;
                self.message = format!(
                    "merged: {} instance(s) on disk, {} of my edits applied, {} deletion(s), {} conflict(s) kept as on disk",
                    rep.theirs, rep.mine_applied, rep.deleted, rep.conflicts
                );
            }
            Resolution::Theirs => {
                self.doc.replace_annotations(&theirs).map_err(|e| e.to_string())?;
                self.message = "took the file on disk (Ctrl+Z brings my edits back)".into();
            }
            Resolution::Mine => self.message = "kept my version: it replaces the file on disk".into(),
        }
        self.base = theirs;
        self.autosave.release(Instant::now()).map_err(|e| e.to_string())?;
        self.error = None;
        self.overlay.clear();
        self.fix_selection();
        self.flush()
    }

    /// Frame and session navigation.
    fn apply_nav(&mut self, a: Action) -> Result<(), String> {
        match a {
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
                    Some((f, wrapped)) => {
                        self.goto(f)?;
                        if wrapped {
                            self.message = format!("no unlabelled frame after this one: wrapped to frame {f}");
                        }
                    }
                    None => self.message = "no other unlabelled frame".into(),
                }
            }
            Action::NextUnreviewed => {
                self.flush()?;
                match self.find_next(|f| f.status == Some(ImageStatus::Annotated)) {
                    Some((f, wrapped)) => {
                        self.goto(f)?;
                        if wrapped {
                            self.message = format!("no unreviewed frame after this one: wrapped to frame {f}");
                        }
                    }
                    None => self.message = "no other unreviewed frame".into(),
                }
            }
            Action::Goto(f) => self.goto(f)?,
            Action::OpenSession(k) if k != self.session_idx && k < self.sessions.len() => {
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
            _ => {}
        }
        Ok(())
    }

    /// Next frame after the current one matching `pred`, wrapping around to the start (on the
    /// scanned summaries; reads the statuses from the files if the background scan has not
    /// finished). The flag tells whether it wrapped.
    pub(super) fn find_next(&self, pred: impl Fn(&FrameSummary) -> bool) -> Option<(usize, bool)> {
        let n = self.session.len();
        let matches = |i: usize| {
            if self.stats_rx.is_some() {
                let st = nav::frame_status(&self.session, i).ok().flatten();
                pred(&FrameSummary { status: st, ..Default::default() })
            } else {
                self.frames.get(i).is_some_and(&pred)
            }
        };
        (self.frame + 1..n).find(|&i| matches(i)).map(|i| (i, false)).or_else(|| (0..self.frame).find(|&i| matches(i)).map(|i| (i, true)))
    }

    pub(super) fn fix_selection(&mut self) {
        if self.selected.is_some_and(|id| self.doc.instance(id).is_none()) {
            self.selected = None;
        }
    }

    pub(super) fn close_draft(&mut self) -> Result<(), String> {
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

    /// Starts pre-labelling the open frame on a background thread (the model moves there and
    /// comes back with the predictions, see [`AnnotatorApp::apply_predictions`]).
    pub(super) fn prelabel(&mut self) -> Result<(), String> {
        if self.jobs.iter().any(|j| j.label.starts_with("pre-label")) {
            return Err("pre-labelling is already running".into());
        }
        let Some(mut p) = self.prelabeler.take() else {
            return Err("pre-labelling needs a segmentation model: start with `ksi-annotate --model yolo-seg.onnx <session>`".into());
        };
        let (session, frame) = (self.session.clone(), self.frame);
        let progress = Arc::new((AtomicUsize::new(0), AtomicUsize::new(0)));
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            let t0 = Instant::now();
            let r = session.read_image(frame).map_err(|e| e.to_string()).and_then(|img| p.predict(&img));
            let _ = tx.send(jobs::JobResult::PreLabelled { frame, predictions: r, labeler: p, took: t0.elapsed() });
        });
        self.jobs.push(Job { label: format!("pre-labelling frame {frame}"), progress, rx });
        Ok(())
    }

    /// Merges a model's predictions for `frame` into its document (the open one, or a parked
    /// one): predictions under the confidence slider are left out, untouched earlier predictions
    /// are replaced, and an object already labelled (mask IoU >= 0.5 with a kept instance) is not
    /// added again. One undo step.
    pub(super) fn apply_predictions(
        &mut self,
        frame: usize,
        preds: Vec<crate::prelabel::Prediction>,
        took: Duration,
    ) -> Result<(), String> {
        let min = self.min_score;
        let doc = if frame == self.frame {
            &mut self.doc
        } else if let Some(p) = self.parked.get_mut(&frame) {
            &mut p.doc
        } else {
            return Err(format!("frame {frame}: left before its predictions arrived; they were dropped"));
        };
        doc.end_group();
        let cur = doc.annotations().clone();
        let mut fresh = ImageAnnotations::new(cur.image.clone(), cur.width, cur.height);
        let below = preds.iter().filter(|p| p.score < min).count();
        for pr in preds.into_iter().filter(|p| p.score >= min) {
            match (pr.mask.area(), pr.model_box) {
                (0, Some(model_box)) => {
                    fresh.empty_detections.push(ksi_core::annotation::EmptyDetection { class: pr.class, score: pr.score, model_box })
                }
                (0, None) => {}
                _ => {
                    let id = fresh.instances.len() as u32 + 1;
                    fresh.instances.push(pr.into_instance(id));
                }
            }
        }
        let (merged, rep) =
            ksi_onnx::segment::merge_predictions(Some(cur), fresh, ksi_onnx::segment::MergeMode::Merge).map_err(|e| e.to_string())?;
        doc.replace_annotations(&merged).map_err(|e| e.to_string())?;
        if frame == self.frame {
            self.overlay.clear();
            self.fix_selection();
        }
        self.message = format!(
            "frame {frame}: model added {} instance(s) (pending review), replaced {} untouched, {} already labelled, {below} under score {min:.2} ({:.0} ms)",
            rep.predicted,
            rep.replaced,
            rep.duplicates,
            took.as_secs_f64() * 1e3
        );
        Ok(())
    }
}
