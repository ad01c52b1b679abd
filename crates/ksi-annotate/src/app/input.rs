//! Input: keyboard shortcuts, the canvas (image, overlays) and pointer input per tool.

use super::*;

impl AnnotatorApp {
    pub(super) fn keyboard(&mut self, ui: &mut Ui, actions: &mut Vec<Action>) {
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

    pub(super) fn canvas(&mut self, ui: &mut Ui) {
        let rect = ui.available_rect_before_wrap();
        let resp = ui.allocate_rect(rect, Sense::click_and_drag());
        resp.widget_info(|| WidgetInfo::labeled(Role::Canvas, true, "Image canvas"));
        let (w, h) = (self.doc.annotations().width, self.doc.annotations().height);
        // Refit while the user has not zoomed or panned: the side panels settle their width over
        // the first passes, and the opening fit must use the canvas that is left.
        if self.fit_pending || (!self.view_touched && self.canvas_rect.size() != rect.size()) {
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

    pub(super) fn canvas_input(&mut self, ui: &mut Ui, resp: &egui::Response, order: &[u32]) {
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
            self.view_touched = true;
        }
        // Pan.
        if resp.dragged_by(PointerButton::Middle) || (space && resp.dragged_by(PointerButton::Primary)) {
            let d = resp.drag_delta();
            self.view = self.view.pan_by([d.x as f64, d.y as f64]);
            self.view_touched = true;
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
            Tool::Brush | Tool::Eraser => self.brush_input(resp, primary_down, pointer, w, h, &to_img),
        }
    }

    /// Brush and eraser: a press starts a stroke (one undo step) on the selected instance, or on
    /// a new one; every frame paints the capsule from the last pointer position.
    fn brush_input(
        &mut self,
        resp: &egui::Response,
        primary_down: bool,
        pointer: Option<Pos2>,
        w: u32,
        h: u32,
        to_img: &dyn Fn(Pos2) -> [f64; 2],
    ) {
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
                        // The brush paints raster masks: a polygon instance is converted first, as
                        // its own undo step and with a message (it used to lose its polygons
                        // silently).
                        if let Some(id) = target
                            && self.doc.instance(id).is_some_and(|i| i.rle.is_none() && !i.polygons.is_empty())
                        {
                            self.apply(Action::ToRaster(id));
                        }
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

    pub(super) fn select_input(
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
                // A click just outside the selected polygon, within the edge tolerance, keeps the
                // selection: it may be the first click of a double-click that inserts a vertex.
                let hit = hit_at(self, p);
                let near_edge =
                    sel_inst.as_ref().is_some_and(|(_, i)| !i.polygons.is_empty() && polyops::nearest_edge(i, ip, tol).is_some());
                if hit.is_some() || !near_edge {
                    self.selected = hit;
                }
            }
        }
        let _ = ui;
    }

    pub(super) fn paint_tool_feedback(&self, ui: &Ui, painter: &egui::Painter) {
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
