//! Painting the image and the instance overlays.
//!
//! Each instance gets one cached overlay: its mask cropped to the bounding box as an RGBA
//! texture in the class colour (built with [`ksi_annotate_core::raster::instance_crop`]), plus
//! its polygon rings. A cache entry is rebuilt only when the instance changes (the entry keeps the
//! instance it was built from and compares it), so a frame with 200 instances uploads nothing
//! and draws 200 textured quads and outlines. Instances whose box is off screen are culled. The
//! only transform used is [`ScreenFromImage`] (image pixels, continuous convention -> egui
//! screen points).

use std::collections::HashMap;

use egui::{Color32, Pos2, Rect, Shape, Stroke, TextureHandle, TextureOptions, pos2};
use ksi_annotate_core::ScreenFromImage;
use ksi_annotate_core::raster::{Crop, instance_crop};
use ksi_core::{ImageAnnotations, Instance};

/// Overlay alpha of an unselected instance (0..255).
pub const FILL_ALPHA: u8 = 100;

struct Overlay {
    built_from: Instance,
    crop: Option<Crop>,
    texture: Option<TextureHandle>,
}

/// Per-instance overlay textures, rebuilt on change only.
#[derive(Default)]
pub struct OverlayCache {
    entries: HashMap<u32, Overlay>,
    /// Overlays rebuilt since the cache was created (for tests and the benchmark).
    pub rebuilds: u64,
}

/// What one paint call drew.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PaintStats {
    /// Instances drawn.
    pub drawn: usize,
    /// Instances skipped because they are off screen.
    pub culled: usize,
    /// The model's empty-mask detections drawn (dashed boxes with class and score).
    pub empty_boxes: usize,
}

/// A dashed rectangle outline.
fn dashed_rect(painter: &egui::Painter, r: Rect, stroke: Stroke) {
    let pts = [r.left_top(), r.right_top(), r.right_bottom(), r.left_bottom(), r.left_top()];
    painter.extend(Shape::dashed_line(&pts, stroke, 6.0, 4.0));
}

/// Converts an image point to a screen position.
pub fn to_screen(t: &ScreenFromImage, p: [f64; 2]) -> Pos2 {
    let s = t.apply(p);
    pos2(s[0] as f32, s[1] as f32)
}

/// Screen rectangle of an image-space box `[x, y, w, h]`.
pub fn box_to_screen(t: &ScreenFromImage, b: [f64; 4]) -> Rect {
    Rect::from_two_pos(to_screen(t, [b[0], b[1]]), to_screen(t, [b[0] + b[2], b[1] + b[3]]))
}

/// The class colour of an instance.
pub fn class_colour(inst: &Instance) -> Color32 {
    let [r, g, b] = inst.class.colour();
    Color32::from_rgb(r, g, b)
}

impl OverlayCache {
    /// Drops every overlay (frame change).
    pub fn clear(&mut self) {
        self.entries.clear();
    }

    /// Brings the cache in line with `ann`: removes overlays of deleted instances and rebuilds
    /// those whose instance changed.
    pub fn sync(&mut self, ctx: &egui::Context, ann: &ImageAnnotations) {
        self.entries.retain(|id, _| ann.instances.iter().any(|i| i.id == *id));
        for inst in &ann.instances {
            if self.entries.get(&inst.id).is_some_and(|o| o.built_from == *inst) {
                continue;
            }
            let crop = instance_crop(inst, ann.width, ann.height).ok().flatten();
            let texture = crop.as_ref().map(|c| {
                let [r, g, b] = inst.class.colour();
                let (w, h) = (c.mask.width() as usize, c.mask.height() as usize);
                let mut pixels = Vec::with_capacity(w * h);
                let on = Color32::from_rgba_unmultiplied(r, g, b, FILL_ALPHA);
                for &v in c.mask.as_raw() {
                    pixels.push(if v != 0 { on } else { Color32::TRANSPARENT });
                }
                let img = egui::ColorImage::new([w, h], pixels);
                ctx.load_texture(format!("ksi-overlay-{}", inst.id), img, TextureOptions::NEAREST)
            });
            self.rebuilds += 1;
            self.entries.insert(inst.id, Overlay { built_from: inst.clone(), crop, texture });
        }
    }

    /// Front-most visible instance covering image pixel `(col, row)`, using the cached crops
    /// (no mask decode on click).
    pub fn hit(&self, ann: &ImageAnnotations, order: &[u32], col: u32, row: u32) -> Option<u32> {
        order.iter().rev().copied().find(|id| {
            let visible = ann.instances.iter().any(|i| i.id == *id && !i.hidden);
            visible && self.entries.get(id).and_then(|o| o.crop.as_ref()).is_some_and(|c| c.contains(col, row))
        })
    }

    /// Paints the overlays of `ann` in draw `order` inside `clip` (screen), the selected instance
    /// highlighted, with its vertex handles when it is a polygon.
    pub fn paint(
        &self,
        painter: &egui::Painter,
        screen_from_image: &ScreenFromImage,
        ann: &ImageAnnotations,
        order: &[u32],
        selected: Option<u32>,
    ) -> PaintStats {
        let clip = painter.clip_rect();
        let mut stats = PaintStats::default();
        let by_id: HashMap<u32, &Instance> = ann.instances.iter().map(|i| (i.id, i)).collect();
        let full_uv = Rect::from_min_max(pos2(0.0, 0.0), pos2(1.0, 1.0));
        for id in order {
            let (Some(inst), Some(o)) = (by_id.get(id), self.entries.get(id)) else { continue };
            if inst.hidden {
                continue;
            }
            let Some(c) = &o.crop else { continue };
            let b = [c.x0 as f64, c.y0 as f64, c.mask.width() as f64, c.mask.height() as f64];
            let rect = box_to_screen(screen_from_image, b);
            if !clip.intersects(rect) {
                stats.culled += 1;
                continue;
            }
            stats.drawn += 1;
            let sel = selected == Some(*id);
            let colour = class_colour(inst);
            if let Some(t) = &o.texture {
                let tint = if sel { Color32::from_white_alpha(255) } else { Color32::from_white_alpha(200) };
                painter.image(t.id(), rect, full_uv, tint);
            }
            let stroke = Stroke::new(if sel { 2.5 } else { 1.2 }, if sel { Color32::WHITE } else { colour });
            // The selected prediction also shows the box the model predicted.
            if sel && let Some(mb) = inst.model_box {
                dashed_rect(painter, box_to_screen(screen_from_image, mb), Stroke::new(1.0, Color32::WHITE));
            }
            if inst.polygons.is_empty() {
                if sel {
                    painter.rect_stroke(rect, 0.0, stroke, egui::StrokeKind::Outside);
                }
            } else {
                for (_, _, ring) in ksi_annotate_core::polyops::rings(inst) {
                    let pts: Vec<Pos2> = ring.iter().map(|p| to_screen(screen_from_image, *p)).collect();
                    painter.add(Shape::closed_line(pts, stroke));
                }
                if sel {
                    for (_, _, ring) in ksi_annotate_core::polyops::rings(inst) {
                        for p in ring {
                            let s = to_screen(screen_from_image, *p);
                            painter.rect_filled(Rect::from_center_size(s, egui::vec2(7.0, 7.0)), 1.0, Color32::WHITE);
                            painter.rect_stroke(
                                Rect::from_center_size(s, egui::vec2(7.0, 7.0)),
                                1.0,
                                Stroke::new(1.0, colour),
                                egui::StrokeKind::Inside,
                            );
                        }
                    }
                }
            }
        }
        // Detections whose mask vanished at the image's size: their box and score, dashed.
        for d in &ann.empty_detections {
            let rect = box_to_screen(screen_from_image, d.model_box);
            if !clip.intersects(rect.expand(12.0)) {
                continue;
            }
            let [r, g, b] = d.class.colour();
            let colour = Color32::from_rgb(r, g, b);
            dashed_rect(painter, rect, Stroke::new(1.2, colour));
            painter.text(
                rect.left_top(),
                egui::Align2::LEFT_BOTTOM,
                format!("{} {:.2} (no mask)", d.class.name(), d.score),
                egui::FontId::proportional(11.0),
                colour,
            );
            stats.empty_boxes += 1;
        }
        stats
    }
}
