//! Mask AP of a segmentation model's predictions against ground-truth instance masks
//! (`ksi eval masks`), with COCO's definitions.
//!
//! In: a ground-truth session (exact masks, e.g. the simulator's) and a predicted session (the
//! same frames pre-labelled by `ksi segment`, each instance with its score). Frames are paired by
//! time stamp (within 1 ms), so an ingested copy of a recording pairs with the session it was
//! recorded from. Out: [`MaskApReport`]: COCO mask AP (IoU 0.50:0.95) and AP50, overall (the
//! mean over the classes that have ground truth) and per class, with instance counts.
//!
//! The scoring is hotcoco's `COCOeval` with `iouType = segm` (a Rust port of pycocotools that
//! reproduces its numbers), run once with COCO's ten IoU thresholds and once at 0.5 alone for
//! the per-class AP50; nothing here re-implements the matching.

use std::path::Path;

use anyhow::{Context, Result, bail};
use hotcoco::{COCO, COCOeval, Dataset};
use ksi_core::{Class, Session};
use serde::Serialize;
use serde_json::json;

/// One class's mask AP.
#[derive(Debug, Clone, Serialize)]
pub struct ClassAp {
    /// Class name.
    pub class: String,
    /// Ground-truth instances.
    pub gt: usize,
    /// Predicted instances.
    pub predicted: usize,
    /// AP at IoU 0.50:0.95 (`None`: no ground truth of this class).
    pub ap: Option<f64>,
    /// AP at IoU 0.50.
    pub ap50: Option<f64>,
}

/// Mask AP of one predicted session.
#[derive(Debug, Clone, Serialize)]
pub struct MaskApReport {
    /// The predicted session.
    pub session: String,
    /// Frames paired with ground truth.
    pub frames: usize,
    /// COCO mask AP (0.50:0.95), mean over the classes with ground truth.
    pub ap: f64,
    /// COCO mask AP50.
    pub ap50: f64,
    /// Per class, in the suite's class order.
    pub classes: Vec<ClassAp>,
}

fn rle_json(inst: &ksi_core::annotation::Instance, w: u32, h: u32) -> Result<(serde_json::Value, f64, [f64; 4])> {
    let m = inst.mask(w, h)?;
    let area = m.area() as f64;
    let bbox = m.bbox().unwrap_or([0.0; 4]);
    Ok((json!({ "size": [h, w], "counts": m.to_rle_counts() }), area, bbox))
}

/// Frame pairs `(gt index, predicted index)` by time stamp within 1 ms.
fn pair_frames(gt: &Session, pred: &Session) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    for (j, f) in pred.meta.frames.iter().enumerate() {
        let best = gt
            .meta
            .frames
            .iter()
            .enumerate()
            .min_by(|a, b| (a.1.timestamp - f.timestamp).abs().total_cmp(&(b.1.timestamp - f.timestamp).abs()));
        if let Some((i, g)) = best
            && (g.timestamp - f.timestamp).abs() <= 1e-3
        {
            out.push((i, j));
        }
    }
    out
}

fn per_class_ap(gt: &COCO, dt: &COCO, iou_thrs: Option<Vec<f64>>) -> Result<(f64, std::collections::BTreeMap<String, f64>)> {
    let mut ev = COCOeval::new(gt.clone(), dt.clone(), hotcoco::params::IouType::Segm);
    if let Some(t) = iou_thrs {
        ev.params.iou_thrs = t;
    }
    // evaluate + accumulate + summarize_lines is `run()` without printing the summary.
    ev.evaluate().map_err(|e| anyhow::anyhow!("COCOeval: {e}"))?;
    ev.accumulate();
    let _ = ev.summarize_lines();
    let r = ev.get_results(None, true);
    let overall = r.get("AP").copied().unwrap_or(f64::NAN);
    let by_class = r.into_iter().filter_map(|(k, v)| k.strip_prefix("AP/").map(|c| (c.to_string(), v))).collect();
    Ok((overall, by_class))
}

/// Scores the predicted session's masks against the ground-truth session's.
pub fn mask_ap(gt_dir: &Path, pred_dir: &Path) -> Result<MaskApReport> {
    let gt = Session::open(gt_dir).with_context(|| format!("ground truth {}", gt_dir.display()))?;
    let pred = Session::open(pred_dir).with_context(|| format!("predictions {}", pred_dir.display()))?;
    let pairs = pair_frames(&gt, &pred);
    if pairs.is_empty() {
        bail!("{} and {}: no frame of the one has a time stamp within 1 ms of a frame of the other", gt_dir.display(), pred_dir.display());
    }
    let (mut images, mut gt_anns, mut dt_anns) = (Vec::new(), Vec::new(), Vec::new());
    let mut counts = vec![(0usize, 0usize); Class::ALL.len()];
    for (k, &(i, j)) in pairs.iter().enumerate() {
        let image_id = k as u64 + 1;
        let g = gt.read_annotations(i)?.with_context(|| format!("{}: frame {i} has no annotation file", gt_dir.display()))?;
        let (w, h) = (g.width, g.height);
        images.push(json!({ "id": image_id, "file_name": gt.meta.frames[i].image, "width": w, "height": h }));
        for inst in &g.instances {
            let (seg, area, bbox) = rle_json(inst, w, h).with_context(|| format!("{}: frame {i}", gt_dir.display()))?;
            counts[inst.class.index()].0 += 1;
            gt_anns.push(json!({
                "id": gt_anns.len() + 1, "image_id": image_id, "category_id": inst.class.index() + 1,
                "segmentation": seg, "area": area, "bbox": bbox, "iscrowd": u8::from(inst.iscrowd),
            }));
        }
        if let Some(p) = pred.read_annotations(j)? {
            if (p.width, p.height) != (w, h) {
                bail!("{}: frame {j} is {}x{}, its ground truth {w}x{h}", pred_dir.display(), p.width, p.height);
            }
            for inst in &p.instances {
                let (seg, area, bbox) = rle_json(inst, w, h).with_context(|| format!("{}: frame {j}", pred_dir.display()))?;
                counts[inst.class.index()].1 += 1;
                dt_anns.push(json!({
                    "id": dt_anns.len() + 1, "image_id": image_id, "category_id": inst.class.index() + 1,
                    "segmentation": seg, "area": area, "bbox": bbox, "iscrowd": 0, "score": inst.score.unwrap_or(1.0),
                }));
            }
        }
    }
    let categories: Vec<_> = Class::ALL.iter().map(|c| json!({ "id": c.index() + 1, "name": c.name() })).collect();
    let gt_ds: Dataset = serde_json::from_value(json!({ "images": images, "annotations": gt_anns, "categories": categories }))?;
    let gt_coco = COCO::from_dataset(gt_ds);
    let dt_anns: Vec<hotcoco::types::Annotation> = serde_json::from_value(serde_json::Value::Array(dt_anns))?;
    let dt_coco = gt_coco.load_res_anns(dt_anns).map_err(|e| anyhow::anyhow!("loading the predictions: {e}"))?;
    let (ap, by_class) = per_class_ap(&gt_coco, &dt_coco, None)?;
    let (ap50, by_class50) = per_class_ap(&gt_coco, &dt_coco, Some(vec![0.5]))?;
    let classes = Class::ALL
        .iter()
        .map(|c| {
            let (g, p) = counts[c.index()];
            let get = |m: &std::collections::BTreeMap<String, f64>| m.get(c.name()).copied().filter(|v| *v >= 0.0 && g > 0);
            ClassAp { class: c.name().into(), gt: g, predicted: p, ap: get(&by_class), ap50: get(&by_class50) }
        })
        .collect();
    Ok(MaskApReport { session: pred_dir.display().to_string(), frames: pairs.len(), ap, ap50, classes })
}

/// The reports as a Markdown table: one row per session and class with ground truth.
pub fn mask_ap_markdown(reports: &[MaskApReport]) -> String {
    let mut s = String::from("| session | class | GT instances | predicted | mask AP | mask AP50 |\n|---|---|---|---|---|---|\n");
    let f = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{:.3}", v));
    for r in reports {
        s.push_str(&format!("| {} | **all** ({} frames) | | | {} | {} |\n", r.session, r.frames, f(Some(r.ap)), f(Some(r.ap50))));
        for c in r.classes.iter().filter(|c| c.gt > 0 || c.predicted > 0) {
            s.push_str(&format!("| {} | {} | {} | {} | {} | {} |\n", r.session, c.class, c.gt, c.predicted, f(c.ap), f(c.ap50)));
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use ksi_core::annotation::{ImageAnnotations, Instance, Source};
    use ksi_core::mask::Mask;
    use ksi_core::session::{Frame, SessionMeta, SessionSource};
    use ksi_core::{Camera, Class, Session};

    use super::mask_ap;

    const W: u32 = 40;
    const H: u32 = 30;

    fn rect(x0: u32, y0: u32, x1: u32, y1: u32) -> Mask {
        let mut data = vec![0u8; (W * H) as usize];
        for y in y0..y1 {
            for x in x0..x1 {
                data[(y * W + x) as usize] = 1;
            }
        }
        Mask::from_raw(W, H, data).expect("mask")
    }

    /// A session whose frame `i` holds `instances[i]` (class, mask, score).
    fn session(dir: &std::path::Path, instances: &[Vec<(Class, Mask, Option<f32>)>]) -> std::path::PathBuf {
        let source = SessionSource { kind: "synthetic".into(), uri: None, generator: None, seed: None, description: None };
        let mut meta = SessionMeta::new("s", Camera::pinhole(W, H, 30.0, 30.0, 20.0, 15.0), source);
        meta.frames =
            (0..instances.len()).map(|i| Frame { timestamp: 10.0 + i as f64, image: format!("images/{i:06}.png"), depth: None }).collect();
        let s = Session::create(dir, meta).expect("session");
        for (i, list) in instances.iter().enumerate() {
            let mut a = ImageAnnotations::new(format!("images/{i:06}.png"), W, H);
            for (k, (class, m, score)) in list.iter().enumerate() {
                let source = if score.is_some() { Source::Model } else { Source::Synthetic };
                let mut inst = Instance::from_mask(k as u32 + 1, *class, None, source, m);
                inst.score = *score;
                a.instances.push(inst);
            }
            s.write_annotations(i, &a).expect("write");
        }
        dir.to_path_buf()
    }

    #[test]
    fn mask_ap_is_one_for_the_truth_and_drops_with_misses_and_shifts() {
        let tmp = tempfile::tempdir().expect("tmp");
        let truth = vec![
            vec![(Class::Trunk, rect(5, 5, 15, 25), None), (Class::Pole, rect(25, 2, 30, 28), None)],
            vec![(Class::Trunk, rect(8, 4, 18, 26), None)],
        ];
        let gt = session(&tmp.path().join("gt"), &truth);
        let perfect: Vec<Vec<_>> = truth.iter().map(|f| f.iter().map(|(c, m, _)| (*c, m.clone(), Some(0.9))).collect()).collect();
        let r = mask_ap(&gt, &session(&tmp.path().join("perfect"), &perfect)).expect("ap");
        assert_eq!(r.frames, 2);
        assert!((r.ap - 1.0).abs() < 1e-9 && (r.ap50 - 1.0).abs() < 1e-9, "{r:?}");
        let trunk = r.classes.iter().find(|c| c.class == "trunk").expect("trunk");
        assert_eq!((trunk.gt, trunk.predicted), (2, 2));
        assert!(r.classes.iter().find(|c| c.class == "building").expect("building").ap.is_none(), "no GT: no AP");
        // Trunks shifted by 3 px (IoU about 0.54-0.58: a hit at 0.5, a miss at 0.75) and the pole missed.
        let poor = vec![vec![(Class::Trunk, rect(8, 5, 18, 25), Some(0.8))], vec![(Class::Trunk, rect(11, 4, 21, 26), Some(0.7))]];
        let r = mask_ap(&gt, &session(&tmp.path().join("poor"), &poor)).expect("ap");
        let get = |name: &str| r.classes.iter().find(|c| c.class == name).expect("class").clone();
        assert!((get("trunk").ap50.expect("ap50") - 1.0).abs() < 1e-9, "{r:?}");
        assert!(get("trunk").ap.expect("ap") < 0.2, "{r:?}");
        assert_eq!(get("pole").ap, Some(0.0), "{r:?}");
        assert!((r.ap50 - 0.5).abs() < 1e-9, "mean over the classes with GT: {r:?}");
    }
}
