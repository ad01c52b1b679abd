//! The document: one image's annotations plus editing state.
//!
//! Every edit goes through one transaction: the edit either succeeds completely or leaves the
//! document untouched (errors are returned, never half-applied). A successful edit that changes
//! something pushes one [`Command`] onto the undo stack: the before/after snapshots (with their
//! positions in `instances`) of exactly the instances it touched, plus the image status if that
//! changed. Undo puts the "before" snapshots back at their positions, redo the "after" ones, so an
//! undo sequence restores the original annotations exactly (the same serialised bytes). The stack
//! is bounded ([`Doc::with_depth`]); a new edit clears the redo stack.
//!
//! Edits between [`Doc::begin_group`] and [`Doc::end_group`] become one undo step (a brush stroke
//! made of many dabs, a drag of a vertex).
//!
//! Masks: an instance with an RLE is a raster instance (the RLE is authoritative); one without is
//! a polygon instance. Vertex and hole edits need a polygon instance; the brush converts a polygon
//! instance to a raster one on its first dab (polygons dropped, RLE kept). `bbox` and `area` are
//! recomputed from the raster after every mask edit. Vertices are clamped into the image
//! rectangle `[0, width] x [0, height]`.
//!
//! Locked instances refuse every edit with [`EditError::Locked`] except unlocking and
//! hiding/showing.

use std::collections::{HashMap, HashSet, VecDeque};

use ksi_core::Class;
use ksi_core::ImageAnnotations;
use ksi_core::Instance;
use ksi_core::annotation::{ImageStatus, Review, Source};
use ksi_core::mask::{Mask, Polygon, rasterize_polygons};

use crate::error::{EditError, Result};
pub use crate::polyops::{RingRef, VertexRef};

/// Default undo depth.
pub const DEFAULT_UNDO_DEPTH: usize = 200;

#[derive(Debug, Clone)]
struct Change {
    id: u32,
    before: Option<(usize, Instance)>,
    after: Option<(usize, Instance)>,
}

/// One undo step.
#[derive(Debug, Clone)]
struct Command {
    status: Option<(ImageStatus, ImageStatus)>,
    changes: Vec<Change>,
}

#[derive(Debug, Clone)]
struct Snapshot {
    status: ImageStatus,
    instances: Vec<Instance>,
}

/// A polygon being drawn (not yet an instance, not part of the undo history).
#[derive(Debug, Clone, PartialEq)]
pub struct Draft {
    /// Class the instance will get.
    pub class: Class,
    /// Vertices placed so far (continuous convention).
    pub vertices: Vec<[f64; 2]>,
}

/// One image's annotations being edited.
#[derive(Debug, Clone)]
pub struct Doc {
    ann: ImageAnnotations,
    undo: VecDeque<Command>,
    redo: Vec<Command>,
    depth: usize,
    group: Option<Snapshot>,
    revision: u64,
    draft: Option<Draft>,
}

impl Doc {
    /// A document over `ann` with the default undo depth.
    pub fn new(ann: ImageAnnotations) -> Self {
        Self::with_depth(ann, DEFAULT_UNDO_DEPTH)
    }

    /// A document keeping at most `depth` (>= 1) undo steps.
    pub fn with_depth(ann: ImageAnnotations, depth: usize) -> Self {
        Self { ann, undo: VecDeque::new(), redo: Vec::new(), depth: depth.max(1), group: None, revision: 0, draft: None }
    }

    /// The annotations as they are now.
    pub fn annotations(&self) -> &ImageAnnotations {
        &self.ann
    }

    /// Consumes the document, returning the annotations.
    pub fn into_annotations(self) -> ImageAnnotations {
        self.ann
    }

    /// Increases by one on every change (edit, undo, redo); compare it to know whether to autosave.
    pub fn revision(&self) -> u64 {
        self.revision
    }

    /// Number of steps that can be undone.
    pub fn undo_len(&self) -> usize {
        self.undo.len()
    }

    /// Number of steps that can be redone.
    pub fn redo_len(&self) -> usize {
        self.redo.len()
    }

    /// The instance with `id`.
    pub fn instance(&self, id: u32) -> Option<&Instance> {
        self.ann.instances.iter().find(|i| i.id == id)
    }

    /// Instance ids in draw order (back to front: `z_order`, then position).
    pub fn draw_order(&self) -> Vec<u32> {
        draw_order(&self.ann.instances).into_iter().map(|k| self.ann.instances[k].id).collect()
    }

    /// The front-most visible instance covering pixel `(col, row)` (for click selection).
    pub fn instance_at(&self, col: u32, row: u32) -> Option<u32> {
        let (w, h) = (self.ann.width, self.ann.height);
        draw_order(&self.ann.instances).into_iter().rev().map(|k| &self.ann.instances[k]).find_map(|inst| {
            // Cheap box test first: decoding every mask of a busy frame on each click is slow.
            let (x, y) = (col as f64 + 0.5, row as f64 + 0.5);
            if inst.bbox.is_some_and(|b| x < b[0] || y < b[1] || x > b[0] + b[2] || y > b[1] + b[3]) {
                return None;
            }
            let m = (!inst.hidden).then(|| inst.mask(w, h).ok()).flatten()?;
            m.get(col as i64, row as i64).then_some(inst.id)
        })
    }

    // ---------------------------------------------------------------- undo / redo

    /// Starts an edit group: edits until [`Doc::end_group`] become one undo step. Nested calls are
    /// ignored (the outermost group wins).
    pub fn begin_group(&mut self) {
        if self.group.is_none() {
            self.group = Some(self.snapshot());
        }
    }

    /// Ends the edit group, pushing its net change (if any) as one undo step.
    pub fn end_group(&mut self) {
        if let Some(start) = self.group.take()
            && let Some(cmd) = diff(&start, &self.ann)
        {
            self.push(cmd);
        }
    }

    /// Whether an edit group is open.
    pub fn in_group(&self) -> bool {
        self.group.is_some()
    }

    /// Undoes the last step; false if there is none. Closes an open group first.
    pub fn undo(&mut self) -> bool {
        self.end_group();
        let Some(cmd) = self.undo.pop_back() else { return false };
        apply(&mut self.ann, &cmd, false);
        self.redo.push(cmd);
        self.revision += 1;
        true
    }

    /// Redoes the last undone step; false if there is none.
    pub fn redo(&mut self) -> bool {
        self.end_group();
        let Some(cmd) = self.redo.pop() else { return false };
        apply(&mut self.ann, &cmd, true);
        self.undo.push_back(cmd);
        self.revision += 1;
        true
    }

    fn push(&mut self, cmd: Command) {
        self.undo.push_back(cmd);
        while self.undo.len() > self.depth {
            self.undo.pop_front();
        }
        self.redo.clear();
    }

    fn snapshot(&self) -> Snapshot {
        Snapshot { status: self.ann.status, instances: self.ann.instances.clone() }
    }

    /// Runs one edit atomically and records it.
    fn transact<T>(&mut self, f: impl FnOnce(&mut ImageAnnotations) -> Result<T>) -> Result<T> {
        let before = self.snapshot();
        match f(&mut self.ann) {
            Ok(v) => {
                if self.group.is_some() {
                    if before.status != self.ann.status || before.instances != self.ann.instances {
                        self.revision += 1;
                        self.redo.clear();
                    }
                } else if let Some(cmd) = diff(&before, &self.ann) {
                    self.push(cmd);
                    self.revision += 1;
                }
                Ok(v)
            }
            Err(e) => {
                self.ann.status = before.status;
                self.ann.instances = before.instances;
                Err(e)
            }
        }
    }

    /// Runs an edit on one unlocked instance.
    fn edit_instance<T>(&mut self, id: u32, f: impl FnOnce(&mut Instance, u32, u32) -> Result<T>) -> Result<T> {
        self.transact(|ann| {
            let (w, h) = (ann.width, ann.height);
            let inst = find_mut(ann, id)?;
            if inst.locked {
                return Err(EditError::Locked(id));
            }
            let (class, rle, polygons) = (inst.class, inst.rle.clone(), inst.polygons.clone());
            let v = f(inst, w, h)?;
            // A person changed what a model or the propagation proposed: it is their work now,
            // so re-running `ksi segment` or pre-labelling keeps it.
            if (inst.class != class || inst.rle != rle || inst.polygons != polygons)
                && inst.review == Review::Pending
                && matches!(inst.source, Source::Model | Source::Propagated)
            {
                inst.source = Source::Manual;
            }
            Ok(v)
        })
    }

    // ---------------------------------------------------------------- drawing a polygon

    /// Starts drawing a polygon of `class` (replaces any unfinished one).
    pub fn begin_polygon(&mut self, class: Class) {
        self.draft = Some(Draft { class, vertices: Vec::new() });
    }

    /// The polygon being drawn.
    pub fn draft(&self) -> Option<&Draft> {
        self.draft.as_ref()
    }

    /// Adds a vertex to the polygon being drawn.
    pub fn draft_push(&mut self, p: [f64; 2]) -> Result<()> {
        let (w, h) = (self.ann.width, self.ann.height);
        let d = self.draft.as_mut().ok_or_else(|| EditError::Invalid("no polygon is being drawn".into()))?;
        d.vertices.push(clamp_point(p, w, h)?);
        Ok(())
    }

    /// Removes the last vertex of the polygon being drawn (returns it).
    pub fn draft_pop(&mut self) -> Option<[f64; 2]> {
        self.draft.as_mut()?.vertices.pop()
    }

    /// Abandons the polygon being drawn.
    pub fn cancel_polygon(&mut self) {
        self.draft = None;
    }

    /// Closes the polygon being drawn into a new instance (one undo step); returns its id. Fails
    /// (keeping the draft) with fewer than 3 vertices.
    pub fn close_polygon(&mut self) -> Result<u32> {
        let d = self.draft.clone().ok_or_else(|| EditError::Invalid("no polygon is being drawn".into()))?;
        let id = self.add_polygon_instance(d.class, vec![Polygon { outer: d.vertices, holes: vec![] }])?;
        self.draft = None;
        Ok(id)
    }

    // ---------------------------------------------------------------- instance edits

    /// Adds a manual polygon instance (parts with holes, continuous convention); returns its id.
    pub fn add_polygon_instance(&mut self, class: Class, polygons: Vec<Polygon>) -> Result<u32> {
        self.transact(|ann| {
            let (w, h) = (ann.width, ann.height);
            if polygons.is_empty() {
                return Err(EditError::Invalid("an instance needs at least one polygon".into()));
            }
            let mut polygons = polygons;
            for p in &mut polygons {
                check_ring(0, &mut p.outer, w, h)?;
                for hole in &mut p.holes {
                    check_ring(0, hole, w, h)?;
                }
            }
            let id = next_id(ann);
            let mut inst = Instance::from_mask(id, class, None, Source::Manual, &Mask::new(w, h));
            inst.rle = None;
            inst.polygons = polygons;
            inst.z_order = ann.instances.iter().map(|i| i.z_order).max().unwrap_or(0).max(0);
            update_stats(&mut inst, w, h)?;
            ann.instances.push(inst);
            Ok(id)
        })
    }

    /// Moves a vertex of a polygon instance.
    pub fn move_vertex(&mut self, id: u32, v: VertexRef, to: [f64; 2]) -> Result<()> {
        self.edit_instance(id, |inst, w, h| {
            let to = clamp_point(to, w, h)?;
            let ring = ring_mut(inst, v.part, v.ring)?;
            let n = ring.len();
            *ring.get_mut(v.index).ok_or_else(|| EditError::geometry(id, format!("vertex {} of {n}", v.index)))? = to;
            update_stats(inst, w, h)
        })
    }

    /// Inserts a vertex before `v.index` (`v.index == len` appends).
    pub fn insert_vertex(&mut self, id: u32, v: VertexRef, at: [f64; 2]) -> Result<()> {
        self.edit_instance(id, |inst, w, h| {
            let at = clamp_point(at, w, h)?;
            let ring = ring_mut(inst, v.part, v.ring)?;
            if v.index > ring.len() {
                return Err(EditError::geometry(id, format!("insert position {} of {}", v.index, ring.len())));
            }
            ring.insert(v.index, at);
            update_stats(inst, w, h)
        })
    }

    /// Deletes a vertex; refused when the ring would keep fewer than 3 vertices.
    pub fn delete_vertex(&mut self, id: u32, v: VertexRef) -> Result<()> {
        self.edit_instance(id, |inst, w, h| {
            let ring = ring_mut(inst, v.part, v.ring)?;
            if v.index >= ring.len() {
                return Err(EditError::geometry(id, format!("vertex {} of {}", v.index, ring.len())));
            }
            if ring.len() <= 3 {
                return Err(EditError::geometry(id, "a ring keeps at least 3 vertices (delete the hole or instance instead)"));
            }
            ring.remove(v.index);
            update_stats(inst, w, h)
        })
    }

    /// Adds a hole ring to part `part` of a polygon instance; returns the hole index.
    pub fn add_hole(&mut self, id: u32, part: usize, ring: Vec<[f64; 2]>) -> Result<usize> {
        self.edit_instance(id, |inst, w, h| {
            let mut ring = ring;
            check_ring(id, &mut ring, w, h)?;
            polygon_mut(inst, part)?.holes.push(ring);
            let k = inst.polygons[part].holes.len() - 1;
            update_stats(inst, w, h)?;
            Ok(k)
        })
    }

    /// Deletes hole `hole` of part `part`.
    pub fn delete_hole(&mut self, id: u32, part: usize, hole: usize) -> Result<()> {
        self.edit_instance(id, |inst, w, h| {
            let p = polygon_mut(inst, part)?;
            if hole >= p.holes.len() {
                return Err(EditError::geometry(id, format!("hole {hole} of {}", p.holes.len())));
            }
            p.holes.remove(hole);
            update_stats(inst, w, h)
        })
    }

    /// Deletes an instance.
    pub fn delete_instance(&mut self, id: u32) -> Result<()> {
        self.transact(|ann| {
            let k = position(ann, id)?;
            if ann.instances[k].locked {
                return Err(EditError::Locked(id));
            }
            ann.instances.remove(k);
            Ok(())
        })
    }

    /// Changes an instance's class.
    pub fn set_class(&mut self, id: u32, class: Class) -> Result<()> {
        self.edit_instance(id, |inst, _, _| {
            inst.class = class;
            Ok(())
        })
    }

    /// Sets (or clears) an instance's track id.
    pub fn set_track_id(&mut self, id: u32, track_id: Option<u64>) -> Result<()> {
        self.edit_instance(id, |inst, _, _| {
            inst.track_id = track_id;
            Ok(())
        })
    }

    /// Sets an instance's review state.
    pub fn set_review(&mut self, id: u32, review: Review) -> Result<()> {
        self.edit_instance(id, |inst, _, _| {
            inst.review = review;
            Ok(())
        })
    }

    /// Hides or shows an instance (allowed on locked instances).
    pub fn set_hidden(&mut self, id: u32, hidden: bool) -> Result<()> {
        self.transact(|ann| {
            find_mut(ann, id)?.hidden = hidden;
            Ok(())
        })
    }

    /// Locks or unlocks an instance.
    pub fn set_locked(&mut self, id: u32, locked: bool) -> Result<()> {
        self.transact(|ann| {
            find_mut(ann, id)?.locked = locked;
            Ok(())
        })
    }

    /// Sets the image's review status.
    pub fn set_status(&mut self, status: ImageStatus) -> Result<()> {
        self.transact(|ann| {
            ann.status = status;
            Ok(())
        })
    }

    /// Brings an instance in front of the next instance in draw order (its `z_order` becomes that
    /// one's plus 1, so it also passes instances sharing that `z_order`); no change if it is
    /// already in front. Only the instance itself changes (neighbours may be locked).
    pub fn z_up(&mut self, id: u32) -> Result<()> {
        self.z_step(id, true)
    }

    /// Sends an instance behind the previous instance in draw order (its `z_order` minus 1).
    pub fn z_down(&mut self, id: u32) -> Result<()> {
        self.z_step(id, false)
    }

    fn z_step(&mut self, id: u32, up: bool) -> Result<()> {
        self.transact(|ann| {
            let k = position(ann, id)?;
            if ann.instances[k].locked {
                return Err(EditError::Locked(id));
            }
            let order = draw_order(&ann.instances);
            let at = order.iter().position(|&j| j == k).unwrap_or(0);
            let neighbour = if up { order.get(at + 1) } else { at.checked_sub(1).and_then(|a| order.get(a)) };
            if let Some(&n) = neighbour {
                let nz = ann.instances[n].z_order;
                ann.instances[k].z_order = if up { nz.saturating_add(1) } else { nz.saturating_sub(1) };
            }
            Ok(())
        })
    }

    /// Copies instances of the previous frame (`ids`, or all when `None`) into this image as new
    /// instances: same class, track id, mask and z-order, `source: propagated`, review pending,
    /// no score, unlocked and visible. Instances already here are skipped: by track id, or (without
    /// one) a mask IoU >= [`crate::merge::SAME_OBJECT_IOU`], so copying twice
    /// never duplicates.
    /// One undo step; returns the new ids.
    pub fn copy_from_previous(&mut self, prev: &ImageAnnotations, ids: Option<&[u32]>) -> Result<Vec<u32>> {
        self.transact(|ann| {
            if (prev.width, prev.height) != (ann.width, ann.height) {
                return Err(EditError::Invalid(format!(
                    "previous frame is {}x{} but this image is {}x{}",
                    prev.width, prev.height, ann.width, ann.height
                )));
            }
            let mut tracks: HashSet<u64> = ann.instances.iter().filter_map(|i| i.track_id).collect();
            let mut out = Vec::new();
            for src in &prev.instances {
                if ids.is_some_and(|ids| !ids.contains(&src.id)) {
                    continue;
                }
                if let Some(t) = src.track_id
                    && !tracks.insert(t)
                {
                    continue;
                }
                // Untracked: the same object already here (an earlier copy, a propagation)?
                if src.track_id.is_none() && crate::merge::same_object(ann, src, crate::merge::SAME_OBJECT_IOU).is_some() {
                    continue;
                }
                let mut inst = src.clone();
                inst.id = next_id(ann);
                inst.source = Source::Propagated;
                inst.review = Review::Pending;
                inst.score = None;
                inst.locked = false;
                inst.hidden = false;
                out.push(inst.id);
                ann.instances.push(inst);
            }
            if let Some(ids) = ids
                && let Some(missing) = ids.iter().find(|&&i| !prev.instances.iter().any(|p| p.id == i))
            {
                return Err(EditError::Invalid(format!("the previous frame has no instance {missing}")));
            }
            Ok(out)
        })
    }

    // ---------------------------------------------------------------- brush

    /// Paints (or with `erase`, erases) a disc of `radius` pixels centred at image point `centre`
    /// (continuous convention): every pixel whose centre lies within the disc. Converts a polygon
    /// instance to a raster one on first use. One undo step, unless inside a group.
    pub fn paint(&mut self, id: u32, centre: [f64; 2], radius: f64, erase: bool) -> Result<()> {
        if !(radius.is_finite() && radius >= 0.0 && centre[0].is_finite() && centre[1].is_finite()) {
            return Err(EditError::Invalid(format!("bad brush: centre {centre:?}, radius {radius}")));
        }
        self.edit_instance(id, |inst, w, h| {
            refuse_polygons(inst)?;
            let mut m = inst.mask(w, h)?;
            let before = m.clone();
            let r2 = radius * radius;
            let c0 = (centre[0] - radius - 0.5).floor().max(0.0) as i64;
            let c1 = (centre[0] + radius - 0.5).ceil().min(w as f64 - 1.0) as i64;
            let r0 = (centre[1] - radius - 0.5).floor().max(0.0) as i64;
            let r1 = (centre[1] + radius - 0.5).ceil().min(h as f64 - 1.0) as i64;
            for row in r0..=r1 {
                for col in c0..=c1 {
                    let (dx, dy) = (col as f64 + 0.5 - centre[0], row as f64 + 0.5 - centre[1]);
                    if dx * dx + dy * dy <= r2 {
                        m.set(col, row, !erase);
                    }
                }
            }
            if m == before && inst.rle.is_some() {
                return Ok(());
            }
            inst.rle = Some(m.to_rle());
            inst.polygons.clear();
            inst.bbox = m.bbox();
            inst.area = Some(m.area());
            Ok(())
        })
    }
}

/// Editing operations the annotator's tools need beyond single-vertex edits: new raster
/// instances (brush, model), moving a whole instance, brush strokes, holes on either kind of
/// instance, accepting pending instances.
impl Doc {
    /// Adds a raster instance with `mask` (RLE), e.g. the first dab of a brush stroke or a model
    /// prediction (`source`, `score`); returns its id. Put in front of every other instance.
    pub fn add_mask_instance(&mut self, class: Class, source: Source, score: Option<f32>, mask: &Mask) -> Result<u32> {
        self.transact(|ann| {
            if (mask.width(), mask.height()) != (ann.width, ann.height) {
                return Err(EditError::Invalid(format!(
                    "mask is {}x{} but the image is {}x{}",
                    mask.width(),
                    mask.height(),
                    ann.width,
                    ann.height
                )));
            }
            let id = next_id(ann);
            let mut inst = Instance::from_mask(id, class, None, source, mask);
            inst.score = score;
            inst.z_order = ann.instances.iter().map(|i| i.z_order).max().unwrap_or(0).max(0);
            ann.instances.push(inst);
            Ok(id)
        })
    }

    /// Moves a whole instance by `delta` image pixels. Polygon vertices move exactly (then are
    /// clamped into the image); a raster mask moves by the rounded delta (pixels pushed out of the
    /// image are lost).
    pub fn translate(&mut self, id: u32, delta: [f64; 2]) -> Result<()> {
        if !(delta[0].is_finite() && delta[1].is_finite()) {
            return Err(EditError::Invalid(format!("move by {delta:?} is not finite")));
        }
        self.edit_instance(id, |inst, w, h| {
            if inst.rle.is_some() {
                let (dx, dy) = (delta[0].round() as i64, delta[1].round() as i64);
                if dx == 0 && dy == 0 {
                    return Ok(());
                }
                let m = inst.mask(w, h)?;
                let mut out = Mask::new(w, h);
                for row in 0..h as i64 {
                    for col in 0..w as i64 {
                        if m.get(col, row) {
                            out.set(col + dx, row + dy, true);
                        }
                    }
                }
                inst.rle = Some(out.to_rle());
                inst.bbox = out.bbox();
                inst.area = Some(out.area());
                return Ok(());
            }
            for p in &mut inst.polygons {
                for ring in std::iter::once(&mut p.outer).chain(p.holes.iter_mut()) {
                    for v in ring.iter_mut() {
                        *v = clamp_point([v[0] + delta[0], v[1] + delta[1]], w, h)?;
                    }
                }
            }
            update_stats(inst, w, h)
        })
    }

    /// Paints (or erases) a stroke segment: every pixel whose centre lies within `radius` of the
    /// segment `from`-`to` (a capsule; `from == to` is a disc, like [`Doc::paint`]). One mask
    /// decode/encode per call, so a GUI calls it once per frame with the pointer's motion.
    pub fn paint_line(&mut self, id: u32, from: [f64; 2], to: [f64; 2], radius: f64, erase: bool) -> Result<()> {
        let finite = from.iter().chain(&to).all(|v| v.is_finite());
        if !(radius.is_finite() && radius >= 0.0 && finite) {
            return Err(EditError::Invalid(format!("bad brush stroke: {from:?} -> {to:?}, radius {radius}")));
        }
        self.edit_instance(id, |inst, w, h| {
            refuse_polygons(inst)?;
            let mut m = inst.mask(w, h)?;
            let changed = stamp_capsule(&mut m, from, to, radius, !erase);
            if !changed && inst.rle.is_some() {
                return Ok(());
            }
            inst.rle = Some(m.to_rle());
            inst.polygons.clear();
            inst.bbox = m.bbox();
            inst.area = Some(m.area());
            Ok(())
        })
    }

    /// The hole tool: removes the area of `ring` from instance `id`. On a polygon instance the
    /// ring becomes a hole of the part whose outer ring contains the ring's centroid (part 0 if
    /// none does); on a raster instance the filled ring is cleared from the mask.
    pub fn subtract_ring(&mut self, id: u32, ring: Vec<[f64; 2]>) -> Result<()> {
        self.edit_instance(id, |inst, w, h| {
            let mut ring = ring;
            check_ring(id, &mut ring, w, h)?;
            if inst.rle.is_some() {
                let mut m = inst.mask(w, h)?;
                let cut = Polygon { outer: ring, holes: vec![] }.rasterize(w, h);
                m.subtract(&cut)?;
                inst.rle = Some(m.to_rle());
                inst.bbox = m.bbox();
                inst.area = Some(m.area());
                return Ok(());
            }
            if inst.polygons.is_empty() {
                return Err(EditError::geometry(id, "has no polygon to cut a hole into"));
            }
            let c = crate::polyops::centroid(&ring);
            let part = inst.polygons.iter().position(|p| crate::polyops::point_in_ring(c, &p.outer)).unwrap_or(0);
            inst.polygons[part].holes.push(ring);
            update_stats(inst, w, h)
        })
    }

    /// Accepts every pending instance that came from propagation or a model (review becomes
    /// `accepted`; `source` keeps the provenance). One undo step; returns how many changed.
    pub fn accept_pending(&mut self) -> Result<usize> {
        self.transact(|ann| {
            let mut n = 0;
            for inst in &mut ann.instances {
                if !inst.locked && inst.review == Review::Pending && matches!(inst.source, Source::Propagated | Source::Model) {
                    inst.review = Review::Accepted;
                    n += 1;
                }
            }
            Ok(n)
        })
    }

    /// Gives every instance without a track id a new one, `first`, `first + 1`, ... (so
    /// propagation can follow it and later merges recognise it). One undo step; returns the
    /// number assigned.
    pub fn assign_missing_track_ids(&mut self, first: u64) -> Result<usize> {
        self.transact(|ann| {
            let mut n = 0;
            for (id, inst) in (first..).zip(ann.instances.iter_mut().filter(|i| i.track_id.is_none())) {
                inst.track_id = Some(id);
                n += 1;
            }
            Ok(n)
        })
    }

    /// Converts a polygon instance to a raster one (its filled polygons become its RLE; the
    /// polygons are dropped). One undo step; false if it already is a raster instance.
    pub fn to_raster(&mut self, id: u32) -> Result<bool> {
        self.transact(|ann| {
            let (w, h) = (ann.width, ann.height);
            let inst = find_mut(ann, id)?;
            if inst.locked {
                return Err(EditError::Locked(id));
            }
            if inst.rle.is_some() {
                return Ok(false);
            }
            let m = inst.mask(w, h)?;
            inst.rle = Some(m.to_rle());
            inst.polygons.clear();
            inst.bbox = m.bbox();
            inst.area = Some(m.area());
            Ok(true)
        })
    }

    /// Replaces the whole annotations' instances and status (a merge with the file on disk, a
    /// reload). One undo step; size and image name must match.
    pub fn replace_annotations(&mut self, new: &ImageAnnotations) -> Result<()> {
        self.transact(|ann| {
            if (new.width, new.height) != (ann.width, ann.height) {
                return Err(EditError::Invalid(format!(
                    "annotations are {}x{} but the image is {}x{}",
                    new.width, new.height, ann.width, ann.height
                )));
            }
            ann.instances = new.instances.clone();
            ann.status = new.status;
            Ok(())
        })
    }

    /// Instances waiting for acceptance (propagated or model, review pending).
    pub fn pending_count(&self) -> usize {
        self.ann.instances.iter().filter(|i| i.review == Review::Pending && matches!(i.source, Source::Propagated | Source::Model)).count()
    }
}

/// Sets pixels whose centre is within `radius` of segment `a`-`b` to `value`; true if any changed.
pub(crate) fn stamp_capsule(m: &mut Mask, a: [f64; 2], b: [f64; 2], radius: f64, value: bool) -> bool {
    let (w, h) = (m.width() as f64, m.height() as f64);
    let c0 = (a[0].min(b[0]) - radius - 0.5).floor().max(0.0) as i64;
    let c1 = (a[0].max(b[0]) + radius - 0.5).ceil().min(w - 1.0) as i64;
    let r0 = (a[1].min(b[1]) - radius - 0.5).floor().max(0.0) as i64;
    let r1 = (a[1].max(b[1]) + radius - 0.5).ceil().min(h - 1.0) as i64;
    let r2 = radius * radius;
    let mut changed = false;
    for row in r0..=r1 {
        for col in c0..=c1 {
            let p = [col as f64 + 0.5, row as f64 + 0.5];
            if crate::polyops::segment_distance2(p, a, b) <= r2 && m.get(col, row) != value {
                m.set(col, row, value);
                changed = true;
            }
        }
    }
    changed
}

/// The brush works on raster instances only (see [`Doc::to_raster`]).
fn refuse_polygons(inst: &Instance) -> Result<()> {
    if inst.rle.is_none() && !inst.polygons.is_empty() {
        return Err(EditError::geometry(inst.id, "is a polygon instance: convert it to a raster mask first (Doc::to_raster)"));
    }
    Ok(())
}

fn draw_order(instances: &[Instance]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..instances.len()).collect();
    order.sort_by_key(|&k| (instances[k].z_order, k));
    order
}

fn next_id(ann: &ImageAnnotations) -> u32 {
    ann.instances.iter().map(|i| i.id).max().unwrap_or(0) + 1
}

fn position(ann: &ImageAnnotations, id: u32) -> Result<usize> {
    ann.instances.iter().position(|i| i.id == id).ok_or(EditError::NoInstance(id))
}

fn find_mut(ann: &mut ImageAnnotations, id: u32) -> Result<&mut Instance> {
    ann.instances.iter_mut().find(|i| i.id == id).ok_or(EditError::NoInstance(id))
}

fn polygon_mut(inst: &mut Instance, part: usize) -> Result<&mut Polygon> {
    let id = inst.id;
    if inst.rle.is_some() {
        return Err(EditError::geometry(id, "is a raster (RLE) instance; polygon edits need a polygon instance"));
    }
    let n = inst.polygons.len();
    inst.polygons.get_mut(part).ok_or_else(|| EditError::geometry(id, format!("part {part} of {n}")))
}

fn ring_mut(inst: &mut Instance, part: usize, ring: RingRef) -> Result<&mut Vec<[f64; 2]>> {
    let id = inst.id;
    let p = polygon_mut(inst, part)?;
    match ring {
        RingRef::Outer => Ok(&mut p.outer),
        RingRef::Hole(k) => {
            let n = p.holes.len();
            p.holes.get_mut(k).ok_or_else(|| EditError::geometry(id, format!("hole {k} of {n}")))
        }
    }
}

fn clamp_point(p: [f64; 2], w: u32, h: u32) -> Result<[f64; 2]> {
    if !(p[0].is_finite() && p[1].is_finite()) {
        return Err(EditError::Invalid(format!("vertex {p:?} is not finite")));
    }
    Ok([p[0].clamp(0.0, w as f64), p[1].clamp(0.0, h as f64)])
}

fn check_ring(id: u32, ring: &mut [[f64; 2]], w: u32, h: u32) -> Result<()> {
    if ring.len() < 3 {
        return Err(EditError::geometry(id, format!("a ring needs at least 3 vertices, got {}", ring.len())));
    }
    for p in ring.iter_mut() {
        *p = clamp_point(*p, w, h)?;
    }
    Ok(())
}

/// Recomputes bbox and area of a polygon instance from its raster.
fn update_stats(inst: &mut Instance, w: u32, h: u32) -> Result<()> {
    let m = match &inst.rle {
        Some(_) => inst.mask(w, h)?,
        None => rasterize_polygons(&inst.polygons, w, h),
    };
    inst.bbox = m.bbox();
    inst.area = Some(m.area());
    Ok(())
}

/// The command taking `before` to `after`, `None` when nothing changed.
fn diff(before: &Snapshot, after: &ImageAnnotations) -> Option<Command> {
    let index = |v: &[Instance]| -> HashMap<u32, usize> { v.iter().enumerate().map(|(k, i)| (i.id, k)).collect() };
    let (bi, ai) = (index(&before.instances), index(&after.instances));
    let mut ids: Vec<u32> = bi.keys().chain(ai.keys()).copied().collect::<HashSet<_>>().into_iter().collect();
    ids.sort_unstable();
    let mut changes = Vec::new();
    for id in ids {
        let b = bi.get(&id).map(|&k| (k, &before.instances[k]));
        let a = ai.get(&id).map(|&k| (k, &after.instances[k]));
        let same = match (b, a) {
            (Some((_, x)), Some((_, y))) => x == y,
            _ => false,
        };
        if !same {
            changes.push(Change { id, before: b.map(|(k, i)| (k, i.clone())), after: a.map(|(k, i)| (k, i.clone())) });
        }
    }
    let status = (before.status != after.status).then_some((before.status, after.status));
    (status.is_some() || !changes.is_empty()).then_some(Command { status, changes })
}

/// Applies a command forwards (redo) or backwards (undo). Edits never reorder untouched
/// instances, so removing the touched ones and re-inserting the target snapshots in ascending
/// position rebuilds the target vector exactly.
fn apply(ann: &mut ImageAnnotations, cmd: &Command, forward: bool) {
    let ids: HashSet<u32> = cmd.changes.iter().map(|c| c.id).collect();
    ann.instances.retain(|i| !ids.contains(&i.id));
    let mut targets: Vec<&(usize, Instance)> =
        cmd.changes.iter().filter_map(|c| if forward { c.after.as_ref() } else { c.before.as_ref() }).collect();
    targets.sort_by_key(|t| t.0);
    for (k, inst) in targets {
        let k = (*k).min(ann.instances.len());
        ann.instances.insert(k, inst.clone());
    }
    if let Some((b, a)) = cmd.status {
        ann.status = if forward { a } else { b };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(x0: f64, y0: f64, x1: f64, y1: f64) -> Vec<[f64; 2]> {
        vec![[x0, y0], [x1, y0], [x1, y1], [x0, y1]]
    }

    fn base() -> ImageAnnotations {
        let mut a = ImageAnnotations::new("images/000001.png", 40, 30);
        let mut m = Mask::new(40, 30);
        for r in 5..20 {
            for c in 2..6 {
                m.set(c, r, true);
            }
        }
        a.instances.push(Instance::from_mask(3, Class::Trunk, Some(11), Source::Synthetic, &m));
        let mut p = Instance::from_mask(7, Class::Pole, Some(12), Source::Model, &Mask::new(40, 30));
        p.rle = None;
        p.score = Some(0.9);
        p.polygons = vec![Polygon { outer: square(20.0, 2.0, 30.0, 28.0), holes: vec![] }];
        update_stats(&mut p, 40, 30).expect("stats");
        a.instances.push(p);
        a.status = ImageStatus::Annotated;
        a
    }

    fn bytes(a: &ImageAnnotations) -> Vec<u8> {
        serde_json::to_vec_pretty(a).expect("json")
    }

    fn outer(index: usize) -> VertexRef {
        VertexRef { part: 0, ring: RingRef::Outer, index }
    }

    #[test]
    fn mixed_edits_undo_to_original_bytes_and_redo_to_final() {
        let orig = base();
        let mut d = Doc::new(orig.clone());
        let before_edits = bytes(d.annotations());
        assert_eq!(before_edits, bytes(&orig));

        let new =
            d.add_polygon_instance(Class::Building, vec![Polygon { outer: square(8.0, 8.0, 18.0, 18.0), holes: vec![] }]).expect("add");
        d.insert_vertex(new, outer(1), [13.0, 4.0]).expect("insert");
        d.move_vertex(new, outer(0), [7.0, 9.0]).expect("move");
        d.add_hole(new, 0, square(10.0, 10.0, 12.0, 12.0)).expect("hole");
        d.delete_vertex(new, outer(2)).expect("delete vertex");
        d.set_class(7, Class::Pipe).expect("class");
        d.set_track_id(3, Some(99)).expect("track");
        d.z_up(3).expect("z");
        // Instance 7 is a polygon instance: the brush needs it converted first (issue 18).
        d.to_raster(7).expect("to raster");
        d.paint(7, [22.0, 10.0], 3.0, true).expect("erase");
        d.begin_group();
        for k in 0..5 {
            d.paint(3, [4.0 + k as f64, 22.0], 2.0, false).expect("paint");
        }
        d.end_group();
        d.set_hidden(new, true).expect("hide");
        d.set_locked(3, true).expect("lock");
        d.set_status(ImageStatus::Reviewed).expect("status");
        d.delete_instance(7).expect("delete");
        let steps = d.undo_len();
        // 14 edits plus the explicit raster conversion of #7.
        assert_eq!(steps, 15);
        let fin = bytes(d.annotations());
        let parsed: ImageAnnotations = serde_json::from_slice(&fin).expect("parse");
        parsed.check(std::path::Path::new("x.json")).expect("consistent");

        let mut revs = vec![d.revision()];
        while d.undo() {
            revs.push(d.revision());
        }
        assert_eq!(bytes(d.annotations()), bytes(&orig));
        assert_eq!(d.redo_len(), steps);
        while d.redo() {}
        assert_eq!(bytes(d.annotations()), fin);
        // Half-way undo, new edit clears redo.
        for _ in 0..4 {
            d.undo();
        }
        d.set_class(new, Class::Vehicle).expect("class");
        assert_eq!(d.redo_len(), 0);
        assert!(!d.redo());
        while d.undo() {}
        assert_eq!(bytes(d.annotations()), bytes(&orig));
    }

    #[test]
    fn draft_closes_into_polygon_instance() {
        let mut d = Doc::new(ImageAnnotations::new("images/a.png", 20, 20));
        assert!(d.close_polygon().is_err());
        d.begin_polygon(Class::Trunk);
        d.draft_push([2.0, 2.0]).expect("p");
        d.draft_push([10.0, 2.0]).expect("p");
        assert!(matches!(d.close_polygon(), Err(EditError::Geometry { .. })));
        assert_eq!(d.draft().map(|x| x.vertices.len()), Some(2), "failed close keeps the draft");
        d.draft_push([10.0, 50.0]).expect("clamped");
        d.draft_push([2.0, 10.0]).expect("p");
        assert_eq!(d.draft_pop(), Some([2.0, 10.0]));
        d.draft_push([2.0, 20.0]).expect("p");
        let id = d.close_polygon().expect("close");
        assert!(d.draft().is_none());
        let inst = d.instance(id).expect("inst");
        assert_eq!(inst.polygons[0].outer[2], [10.0, 20.0]);
        assert_eq!(inst.area, Some(8 * 18));
        assert_eq!(inst.bbox, Some([2.0, 2.0, 8.0, 18.0]));
        assert_eq!(inst.source, Source::Manual);
        assert!(d.undo());
        assert!(d.annotations().instances.is_empty());
    }

    #[test]
    fn locked_instances_refuse_edits_and_failures_change_nothing() {
        let mut d = Doc::new(base());
        d.set_locked(7, true).expect("lock");
        let snap = bytes(d.annotations());
        let (rev, n) = (d.revision(), d.undo_len());
        assert!(matches!(d.move_vertex(7, outer(0), [1.0, 1.0]), Err(EditError::Locked(7))));
        assert!(matches!(d.delete_instance(7), Err(EditError::Locked(7))));
        assert!(matches!(d.set_class(7, Class::Pipe), Err(EditError::Locked(7))));
        assert!(matches!(d.paint(7, [25.0, 5.0], 2.0, false), Err(EditError::Locked(7))));
        assert!(matches!(d.z_up(7), Err(EditError::Locked(7))));
        assert!(matches!(d.set_class(1234, Class::Pipe), Err(EditError::NoInstance(1234))));
        assert!(matches!(d.delete_vertex(7, outer(0)), Err(EditError::Locked(7))));
        d.set_locked(7, false).expect("unlock");
        assert!(matches!(d.delete_hole(7, 0, 0), Err(EditError::Geometry { .. })), "no hole");
        assert!(matches!(d.add_hole(7, 1, vec![[1.0, 1.0]; 3]), Err(EditError::Geometry { .. })), "no part 1");
        assert!(matches!(d.move_vertex(7, outer(9), [1.0, 1.0]), Err(EditError::Geometry { .. })));
        assert!(matches!(d.move_vertex(3, outer(0), [1.0, 1.0]), Err(EditError::Geometry { .. })), "raster instance");
        assert!(matches!(d.paint(7, [f64::NAN, 1.0], 2.0, false), Err(EditError::Invalid(_))));
        d.set_locked(7, true).expect("lock");
        assert_eq!(bytes(d.annotations()), snap);
        assert_eq!((d.revision(), d.undo_len()), (rev + 2, n + 2));
    }

    #[test]
    fn brush_needs_an_explicit_raster_conversion_and_updates_stats() {
        let mut d = Doc::new(base());
        let area0 = d.instance(7).and_then(|i| i.area).expect("area");
        assert_eq!(area0, 10 * 26);
        // Issue 18 item 5: a dab on a polygon instance used to drop its polygons silently.
        assert!(d.paint(7, [20.0, 15.0], 2.0, false).is_err());
        assert!(d.paint_line(7, [20.0, 15.0], [21.0, 15.0], 2.0, false).is_err());
        assert_eq!(bytes(d.annotations()), bytes(&base()));
        assert!(d.to_raster(7).expect("convert"));
        assert!(!d.to_raster(7).expect("already raster"));
        assert_eq!(d.instance(7).and_then(|i| i.area), Some(area0));
        d.paint(7, [20.0, 15.0], 2.0, false).expect("paint");
        let inst = d.instance(7).expect("inst");
        assert!(inst.polygons.is_empty() && inst.rle.is_some());
        let m = inst.mask(40, 30).expect("mask");
        // Disc of radius 2 at a pixel corner: the 12 pixel centres within 2; 6 are left of x = 20.
        assert_eq!(m.area(), area0 + 6);
        assert_eq!(inst.area, Some(m.area()));
        assert_eq!(inst.bbox, m.bbox());
        assert!(m.get(18, 14) && !m.get(17, 14));
        // A dab that changes nothing is not an undo step.
        let n = d.undo_len();
        d.paint(7, [25.0, 15.0], 1.0, false).expect("no-op");
        assert_eq!(d.undo_len(), n);
        // Erase everything: empty mask, no bbox.
        d.begin_group();
        for y in 0..30 {
            for x in 0..40 {
                d.paint(7, [x as f64 + 0.5, y as f64 + 0.5], 1.0, true).expect("erase");
            }
        }
        d.end_group();
        let inst = d.instance(7).expect("inst");
        assert_eq!((inst.area, inst.bbox), (Some(0), None));
        assert_eq!(d.undo_len(), n + 1);
        d.undo();
        d.undo();
        assert!(d.instance(7).is_some_and(|i| i.rle.is_some()), "the conversion is its own step");
        d.undo();
        assert_eq!(bytes(d.annotations()), bytes(&base()));
    }

    #[test]
    fn editing_a_pending_prediction_makes_it_manual() {
        let mut ann = base();
        for i in &mut ann.instances {
            i.source = Source::Model;
            i.review = Review::Pending;
            i.score = Some(0.9);
        }
        let mut d = Doc::new(ann);
        let ids = d.draw_order();
        d.set_hidden(ids[0], true).expect("hide");
        assert_eq!(d.instance(ids[0]).map(|i| i.source), Some(Source::Model), "hiding is not an edit of the object");
        d.set_class(ids[0], Class::Building).expect("class");
        let i = d.instance(ids[0]).expect("inst");
        assert_eq!((i.source, i.score), (Source::Manual, Some(0.9)));
        d.undo();
        assert_eq!(d.instance(ids[0]).map(|i| i.source), Some(Source::Model));
    }

    #[test]
    fn copying_the_previous_frame_twice_adds_nothing_the_second_time() {
        // Without track ids (issue 18 item 2: these were copied again on every C).
        let mut prev = base();
        for i in &mut prev.instances {
            i.track_id = None;
        }
        let mut ann = base();
        ann.instances.clear();
        let mut d = Doc::new(ann);
        let first = d.copy_from_previous(&prev, None).expect("copy");
        assert_eq!(first.len(), prev.instances.len());
        let again = d.copy_from_previous(&prev, None).expect("copy again");
        assert!(again.is_empty(), "duplicated {again:?}");
        assert_eq!(d.annotations().instances.len(), prev.instances.len());
    }

    #[test]
    fn z_order_and_hit_testing() {
        let mut d = Doc::new(base());
        let id = d.add_polygon_instance(Class::Vehicle, vec![Polygon { outer: square(0.0, 0.0, 40.0, 30.0), holes: vec![] }]).expect("add");
        assert_eq!(d.draw_order(), vec![3, 7, id]);
        assert_eq!(d.instance_at(3, 10), Some(id));
        // z_order = neighbour - 1: passes every instance sharing the neighbour's z_order.
        d.z_down(id).expect("down");
        assert_eq!(d.draw_order(), vec![id, 3, 7]);
        assert_eq!(d.instance_at(3, 10), Some(3));
        let n = d.undo_len();
        d.z_down(id).expect("already at the back");
        assert_eq!(d.undo_len(), n);
        d.z_up(id).expect("up");
        assert_eq!(d.draw_order(), vec![3, 7, id]);
        d.z_up(id).expect("already in front");
        assert_eq!(d.undo_len(), n + 1);
        d.z_up(3).expect("up");
        assert_eq!(d.draw_order(), vec![7, 3, id], "3 goes in front of 7 (z 1 ties with {id}, later wins)");
        d.z_down(id).expect("down");
        assert_eq!(d.draw_order(), vec![7, id, 3]);
        d.set_hidden(7, true).expect("hide");
        assert_eq!(d.instance_at(25, 10), Some(id));
    }

    #[test]
    fn copy_from_previous_frame() {
        let prev = base();
        let mut cur = ImageAnnotations::new("images/000002.png", 40, 30);
        let mut m = Mask::new(40, 30);
        m.set(1, 1, true);
        cur.instances.push(Instance::from_mask(1, Class::Trunk, Some(12), Source::Manual, &m));
        let mut d = Doc::new(cur.clone());
        let ids = d.copy_from_previous(&prev, None).expect("copy");
        assert_eq!(ids, vec![2], "track 12 already present");
        let inst = d.instance(2).expect("copied");
        assert_eq!((inst.track_id, inst.source, inst.review, inst.score), (Some(11), Source::Propagated, Review::Pending, None));
        assert_eq!(inst.rle, prev.instances[0].rle);
        assert_eq!(d.copy_from_previous(&prev, None).expect("again"), Vec::<u32>::new());
        assert!(d.copy_from_previous(&prev, Some(&[42])).is_err());
        assert!(d.copy_from_previous(&ImageAnnotations::new("x", 4, 4), None).is_err());
        d.undo();
        assert_eq!(d.annotations(), &cur);
    }

    #[test]
    fn undo_depth_is_bounded() {
        let mut d = Doc::with_depth(base(), 3);
        for c in [Class::Pipe, Class::Robot, Class::Building, Class::Vehicle, Class::Trunk] {
            d.set_class(3, c).expect("class");
        }
        assert_eq!(d.undo_len(), 3);
        while d.undo() {}
        assert_eq!(d.instance(3).map(|i| i.class), Some(Class::Robot));
    }
}

#[cfg(test)]
mod tool_tests {
    use super::*;

    fn doc() -> Doc {
        Doc::new(ImageAnnotations::new("images/a.png", 60, 40))
    }

    fn square(x0: f64, y0: f64, x1: f64, y1: f64) -> Vec<[f64; 2]> {
        vec![[x0, y0], [x1, y0], [x1, y1], [x0, y1]]
    }

    #[test]
    fn brush_stroke_capsule_new_instance_and_one_undo_step() {
        let mut d = doc();
        d.begin_group();
        let id = d.add_mask_instance(Class::Building, Source::Manual, None, &Mask::new(60, 40)).expect("new");
        d.paint_line(id, [10.0, 20.0], [30.0, 20.0], 3.0, false).expect("stroke");
        d.end_group();
        let inst = d.instance(id).expect("inst").clone();
        let m = inst.mask(60, 40).expect("mask");
        // Capsule: rows 17..=22 (pixel centres within 3 of y = 20) over columns 10..30, plus caps.
        assert!(m.get(20, 17) && m.get(20, 22) && !m.get(20, 16) && !m.get(20, 23));
        assert!(m.get(7, 19) && !m.get(6, 19), "left cap reaches x = 7");
        assert!(m.get(32, 19) && !m.get(33, 20), "right cap");
        assert_eq!(inst.area, Some(m.area()));
        assert_eq!(inst.bbox, m.bbox());
        assert_eq!(d.undo_len(), 1, "new instance + stroke = one step");
        // Erasing along the middle row splits it; a no-op erase is not a step.
        d.paint_line(id, [0.0, 19.5], [60.0, 19.5], 0.5, true).expect("erase");
        let m2 = d.instance(id).expect("inst").mask(60, 40).expect("mask");
        assert!(!m2.get(20, 19) && m2.get(20, 18) && m2.get(20, 20));
        let n = d.undo_len();
        d.paint_line(id, [0.0, 19.5], [60.0, 19.5], 0.5, true).expect("erase again");
        assert_eq!(d.undo_len(), n);
        assert!(d.paint_line(id, [f64::NAN, 0.0], [1.0, 1.0], 2.0, false).is_err());
        assert!(d.add_mask_instance(Class::Pole, Source::Model, Some(0.5), &Mask::new(10, 10)).is_err(), "size mismatch");
        while d.undo() {}
        assert!(d.annotations().instances.is_empty());
    }

    #[test]
    fn translate_polygon_and_raster() {
        let mut d = doc();
        let p = d.add_polygon_instance(Class::Pole, vec![Polygon { outer: square(10.0, 10.0, 20.0, 20.0), holes: vec![] }]).expect("add");
        d.translate(p, [2.0, -3.0]).expect("move");
        assert_eq!(d.instance(p).expect("p").polygons[0].outer[0], [12.0, 7.0]);
        assert_eq!(d.instance(p).expect("p").area, Some(100));
        // Clamped at the border.
        d.translate(p, [100.0, 0.0]).expect("move");
        assert_eq!(d.instance(p).expect("p").polygons[0].outer[1], [60.0, 7.0]);
        assert_eq!(d.instance(p).expect("p").area, Some(0), "squashed onto the right border");
        let mut m = Mask::new(60, 40);
        m.set(5, 5, true);
        m.set(6, 5, true);
        let r = d.add_mask_instance(Class::Robot, Source::Manual, None, &m).expect("raster");
        d.translate(r, [3.4, 1.6]).expect("move");
        let moved = d.instance(r).expect("r").mask(60, 40).expect("mask");
        assert!(moved.get(8, 7) && moved.get(9, 7) && moved.area() == 2, "moved by the rounded delta (3, 2)");
        let n = d.undo_len();
        d.translate(r, [0.2, -0.3]).expect("rounds to zero");
        assert_eq!(d.undo_len(), n, "no change, no step");
        d.translate(r, [-100.0, 0.0]).expect("off the image");
        assert_eq!(d.instance(r).expect("r").area, Some(0));
        assert!(d.translate(r, [f64::INFINITY, 0.0]).is_err());
    }

    #[test]
    fn hole_tool_on_polygon_and_raster_instances() {
        let mut d = doc();
        let p = d
            .add_polygon_instance(
                Class::Building,
                vec![
                    Polygon { outer: square(0.0, 0.0, 20.0, 20.0), holes: vec![] },
                    Polygon { outer: square(30.0, 0.0, 50.0, 20.0), holes: vec![] },
                ],
            )
            .expect("add");
        d.subtract_ring(p, square(35.0, 5.0, 45.0, 15.0)).expect("hole");
        let inst = d.instance(p).expect("p");
        assert!(inst.polygons[0].holes.is_empty(), "the hole goes to the part that contains it");
        assert_eq!(inst.polygons[1].holes.len(), 1);
        assert_eq!(inst.area, Some(400 + 400 - 100));
        let mut m = Mask::new(60, 40);
        for r in 0..10 {
            for c in 0..10 {
                m.set(c, r, true);
            }
        }
        let r = d.add_mask_instance(Class::Trunk, Source::Manual, None, &m).expect("raster");
        d.subtract_ring(r, square(0.0, 0.0, 5.0, 10.0)).expect("cut");
        assert_eq!(d.instance(r).expect("r").area, Some(50));
        assert!(d.subtract_ring(r, vec![[1.0, 1.0], [2.0, 2.0]]).is_err(), "needs 3 vertices");
        d.set_locked(r, true).expect("lock");
        assert!(matches!(d.subtract_ring(r, square(0.0, 0.0, 5.0, 5.0)), Err(EditError::Locked(_))));
    }

    #[test]
    fn accept_pending_and_track_ids() {
        let mut d = doc();
        let mut m = Mask::new(60, 40);
        m.set(1, 1, true);
        let a = d.add_mask_instance(Class::Trunk, Source::Propagated, None, &m).expect("a");
        let b = d.add_mask_instance(Class::Pole, Source::Model, Some(0.8), &m).expect("b");
        let c = d.add_mask_instance(Class::Pole, Source::Manual, None, &m).expect("c");
        assert_eq!(d.pending_count(), 2);
        assert_eq!(d.instance(b).and_then(|i| i.score), Some(0.8));
        assert_eq!(d.accept_pending().expect("accept"), 2);
        assert_eq!(d.pending_count(), 0);
        assert_eq!(d.instance(a).map(|i| (i.review, i.source)), Some((Review::Accepted, Source::Propagated)));
        assert_eq!(d.instance(c).map(|i| i.review), Some(Review::Pending), "manual instances are not touched");
        d.undo();
        assert_eq!(d.pending_count(), 2);
        d.set_track_id(b, Some(7)).expect("track");
        assert_eq!(d.assign_missing_track_ids(100).expect("assign"), 2);
        let tracks: Vec<Option<u64>> = [a, b, c].iter().map(|&i| d.instance(i).and_then(|x| x.track_id)).collect();
        assert_eq!(tracks, vec![Some(100), Some(7), Some(101)]);
        assert_eq!(d.assign_missing_track_ids(200).expect("none left"), 0);
    }
}
