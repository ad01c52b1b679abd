//! Panels: menu bar, tools, instance list, dataset panel, filmstrip and status bar. Each pushes
//! the [`Action`]s its widgets ask for.

use super::*;

impl AnnotatorApp {
    pub(super) fn menu_bar(&mut self, ui: &mut Ui, actions: &mut Vec<Action>) {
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

    pub(super) fn tools_panel(&mut self, ui: &mut Ui, actions: &mut Vec<Action>) {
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
        let l = ui.label("model min score");
        ui.add(egui::Slider::new(&mut self.min_score, 0.0..=1.0).fixed_decimals(2)).labelled_by(l.id);
        let r = ui.add_enabled(self.prelabeler.is_some(), egui::Button::new("Pre-label with model (Ctrl+M)"));
        if r.on_disabled_hover_text("Needs a model: start with `ksi-annotate --model yolo-seg.onnx <session>`").clicked() {
            actions.push(Action::PreLabel);
        }
        if ui.button("Shortcuts (F1)").clicked() {
            actions.push(Action::Help);
        }
    }

    pub(super) fn instances_panel(&mut self, ui: &mut Ui, actions: &mut Vec<Action>) {
        let ann = self.doc.annotations();
        ui.heading(format!("Instances ({})", ann.instances.len()));
        let mut order = self.doc.draw_order();
        order.reverse(); // front first
        let row_h = 24.0;
        let list_h = (ui.available_height() - 260.0).max(120.0);
        egui::ScrollArea::both().id_salt("ksi-instance-list").max_height(list_h).auto_shrink([false, true]).show_rows(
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
                        match inst.score {
                            Some(sc) => ui.label(format!("{src} {sc:.2}/{rev}")),
                            None => ui.label(format!("{src}/{rev}")),
                        };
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

    pub(super) fn dataset_panel(&mut self, ui: &mut Ui, actions: &mut Vec<Action>) {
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

    pub(super) fn filmstrip(&mut self, ui: &mut Ui, actions: &mut Vec<Action>) {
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

    pub(super) fn status_bar(&mut self, ui: &mut Ui, actions: &mut Vec<Action>) {
        ui.horizontal(|ui| {
            let (text, colour) = match (self.unreadable.is_some(), self.autosave.state()) {
                (true, _) => ("not saving (file unreadable; edits in the journal)".to_string(), Color32::from_rgb(255, 80, 80)),
                (_, SaveState::JournalOnly(_)) => {
                    ("NOT SAVED: file changed by another program".to_string(), Color32::from_rgb(255, 80, 80))
                }
                (_, SaveState::Clean) => ("saved".to_string(), Color32::from_rgb(110, 200, 110)),
                (_, SaveState::Dirty) => ("unsaved changes (autosave on)".to_string(), Color32::from_rgb(230, 200, 80)),
                (_, SaveState::Saving) => ("saving...".to_string(), Color32::from_rgb(230, 200, 80)),
                (_, SaveState::Failed(_)) => ("SAVE FAILED".to_string(), Color32::from_rgb(255, 80, 80)),
            };
            ui.colored_label(colour, text);
            if self.external_conflict() {
                if ui.button("merge theirs + mine").on_hover_text("three-way merge with the file on disk").clicked() {
                    actions.push(Action::Resolve(Resolution::Merge));
                }
                if ui.button("take theirs").on_hover_text("drop my unsaved edits (Ctrl+Z brings them back)").clicked() {
                    actions.push(Action::Resolve(Resolution::Theirs));
                }
                if ui.button("keep mine").on_hover_text("overwrite the other program's write").clicked() {
                    actions.push(Action::Resolve(Resolution::Mine));
                }
            }
            ui.separator();
            ui.label(format!("zoom {:.0}%", self.view.zoom * 100.0));
            if let Some((c, r)) = self.hover_px {
                ui.label(format!("px ({c}, {r})"));
            }
            ui.label(format!("drawn {} culled {}", self.last_paint.drawn, self.last_paint.culled));
            let empty = self.doc.annotations().empty_detections.len();
            if empty > 0 {
                ui.label(format!("{empty} model detection(s) without a mask (dashed boxes)"))
                    .on_hover_text("Their masks vanished at the image's size; draw the object to label it.");
            }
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
}
