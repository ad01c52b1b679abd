//! Same-object tests and merges: what keeps copy-previous (C), propagation (G) and pre-labelling
//! from adding a second instance of an object that is already labelled, and the three-way merge
//! of a frame that another program changed while it was open.
//!
//! Takes annotations (instances with masks); gives "is this object already here" answers and
//! merged annotations. Two instances are the same object when they share a track id, or their
//! masks have an IoU of at least [`SAME_OBJECT_IOU`] (whatever their classes: a person may have
//! corrected one) (boxes are compared first, so a busy
//! frame costs one mask decode per overlapping pair only).

use ksi_core::{ImageAnnotations, Instance};

/// Mask IoU from which two instances are taken for the same object.
pub const SAME_OBJECT_IOU: f64 = 0.5;

/// Mask IoU of two instances of a `width` x `height` image (0 when a mask cannot be decoded or
/// the boxes do not overlap).
pub fn instance_iou(a: &Instance, b: &Instance, width: u32, height: u32) -> f64 {
    if let (Some(p), Some(q)) = (a.bbox, b.bbox)
        && (p[0] + p[2] <= q[0] || q[0] + q[2] <= p[0] || p[1] + p[3] <= q[1] || q[1] + q[3] <= p[1])
    {
        return 0.0;
    }
    let (Ok(ma), Ok(mb)) = (a.mask(width, height), b.mask(width, height)) else { return 0.0 };
    ma.iou(&mb).unwrap_or(0.0)
}

/// The id of an instance of `ann` that is the same object as `inst` (shared track id, or mask
/// IoU >= `min_iou`), if any.
pub fn same_object(ann: &ImageAnnotations, inst: &Instance, min_iou: f64) -> Option<u32> {
    if let Some(t) = inst.track_id
        && let Some(o) = ann.instances.iter().find(|o| o.track_id == Some(t))
    {
        return Some(o.id);
    }
    ann.instances.iter().find(|o| instance_iou(o, inst, ann.width, ann.height) >= min_iou).map(|o| o.id)
}

/// Counts of a [`merge_external`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MergeReport {
    /// Instances as the other program left them.
    pub theirs: usize,
    /// My edits applied on top (edited or new instances).
    pub mine_applied: usize,
    /// My deletions applied (of instances the other program left unchanged).
    pub deleted: usize,
    /// My new or edited instances dropped because the other program's version of the same
    /// object was also changed (theirs kept).
    pub conflicts: usize,
}

/// Three-way merge of one frame: `base` as it was loaded, `mine` with the user's edits,
/// `theirs` as another program wrote it meanwhile. Starts from `theirs`; an instance the user
/// edited replaces theirs when theirs is unchanged from `base`; an instance the user added is
/// added with a new id unless theirs already has the same object ([`same_object`]); an instance
/// the user deleted is deleted when theirs is unchanged. The user's status change wins.
pub fn merge_external(base: &ImageAnnotations, mine: &ImageAnnotations, theirs: &ImageAnnotations) -> (ImageAnnotations, MergeReport) {
    let mut out = theirs.clone();
    let mut rep = MergeReport { theirs: theirs.instances.len(), ..Default::default() };
    let find = |a: &ImageAnnotations, id: u32| a.instances.iter().position(|i| i.id == id);
    for m in &mine.instances {
        let b = find(base, m.id).map(|k| &base.instances[k]);
        if b == Some(m) {
            continue; // untouched by me: theirs decides
        }
        match (b, find(&out, m.id)) {
            (Some(b), Some(k)) if &out.instances[k] == b => {
                out.instances[k] = m.clone();
                rep.mine_applied += 1;
            }
            (Some(_), _) => rep.conflicts += 1,
            (None, _) => {
                if same_object(&out, m, SAME_OBJECT_IOU).is_some() {
                    rep.conflicts += 1;
                    continue;
                }
                let mut n = m.clone();
                n.id = out.instances.iter().map(|i| i.id).max().unwrap_or(0) + 1;
                out.instances.push(n);
                rep.mine_applied += 1;
            }
        }
    }
    for b in &base.instances {
        if find(mine, b.id).is_none()
            && let Some(k) = find(&out, b.id)
            && &out.instances[k] == b
        {
            out.instances.remove(k);
            rep.deleted += 1;
        }
    }
    if mine.status != base.status {
        out.status = mine.status;
    }
    (out, rep)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ksi_core::annotation::{ImageStatus, Source};
    use ksi_core::{Class, Mask};

    fn block(id: u32, class: Class, x: i64, track: Option<u64>) -> Instance {
        let mut m = Mask::new(64, 48);
        for r in 10..30 {
            for c in x..x + 12 {
                m.set(c, r, true);
            }
        }
        Instance::from_mask(id, class, track, Source::Manual, &m)
    }

    #[test]
    fn same_object_by_track_or_iou() {
        let mut ann = ImageAnnotations::new("a.png", 64, 48);
        ann.instances.push(block(1, Class::Trunk, 5, None));
        ann.instances.push(block(2, Class::Pole, 40, Some(7)));
        assert_eq!(same_object(&ann, &block(9, Class::Trunk, 6, None), SAME_OBJECT_IOU), Some(1));
        assert_eq!(same_object(&ann, &block(9, Class::Pole, 6, None), SAME_OBJECT_IOU), Some(1), "reclassified");
        assert_eq!(same_object(&ann, &block(9, Class::Trunk, 20, None), SAME_OBJECT_IOU), None, "no overlap");
        assert_eq!(same_object(&ann, &block(9, Class::Trunk, 20, Some(7)), SAME_OBJECT_IOU), Some(2), "track id");
    }

    #[test]
    fn three_way_merge_keeps_both_sides() {
        let mut base = ImageAnnotations::new("a.png", 64, 48);
        base.instances.push(block(1, Class::Trunk, 2, None));
        base.instances.push(block(2, Class::Pole, 20, None));
        base.instances.push(block(3, Class::Pole, 40, None));
        // Mine: #1 reclassified, #3 deleted, a new instance, status reviewed.
        let mut mine = base.clone();
        mine.instances[0].class = Class::Vehicle;
        mine.instances.remove(2);
        mine.instances.push(block(4, Class::Building, 50, None));
        mine.status = ImageStatus::Reviewed;
        // Theirs: #2 replaced by a model prediction (another id), a new instance at x=50 of
        // another class.
        let mut theirs = base.clone();
        theirs.instances.remove(1);
        theirs.instances.push(block(7, Class::Pole, 21, None));
        let (out, rep) = merge_external(&base, &mine, &theirs);
        let classes: Vec<(u32, Class)> = out.instances.iter().map(|i| (i.id, i.class)).collect();
        assert_eq!(classes, vec![(1, Class::Vehicle), (7, Class::Pole), (8, Class::Building)], "{rep:?}");
        assert_eq!(out.status, ImageStatus::Reviewed);
        assert_eq!(rep, MergeReport { theirs: 3, mine_applied: 2, deleted: 1, conflicts: 0 });
        // Both edited #1: theirs wins, counted as a conflict.
        let mut theirs2 = base.clone();
        theirs2.instances[0].class = Class::Pole;
        let (out2, rep2) = merge_external(&base, &mine, &theirs2);
        assert_eq!(out2.instances[0].class, Class::Pole);
        assert_eq!(rep2.conflicts, 1);
    }
}
