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
            Action::Next
            | Action::Prev
            | Action::NextUnlabelled
            | Action::NextUnreviewed
            | Action::Goto(_)
            | Action::OpenSession(_) => self.apply_nav(a)?,
            Action::Fit => self.fit_pending = true,
            Action::Help => self.show_help = !self.show_help,
            Action::Export => self.start_export()?,
        }
        Ok(())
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
            _ => {}
        }
        Ok(())
    }

    /// Next frame after the current one matching `pred` (on the scanned summaries; scans the
    /// files if the background scan has not finished).
    pub(super) fn find_next(&self, pred: impl Fn(&FrameSummary) -> bool) -> Option<usize> {
        if self.stats_rx.is_some() {
            let s = &self.session;
            return (self.frame + 1..s.len()).find(|&i| {
                let st = nav::frame_status(s, i).ok().flatten();
                pred(&FrameSummary { status: st, ..Default::default() })
            });
        }
        (self.frame + 1..self.frames.len()).find(|&i| pred(&self.frames[i]))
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

    pub(super) fn prelabel(&mut self) -> Result<(), String> {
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
}
