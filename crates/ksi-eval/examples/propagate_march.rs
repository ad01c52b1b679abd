//! Label propagation on a default-world March session (0.5 m spacing, 11 frames): mean IoU of the
//! propagated instances against the synthetic GT after 1..10 steps from frame 0.
//!
//! Options (default: the library's defaults): `KSI_CONTEXT_PX=0` turns the context fallback off,
//! `KSI_SIMILARITY=0` the similarity fallback, `KSI_REFINE=0` the photometric refinement;
//! `KSI_MARGIN` and `KSI_RADIUS` set its template margin and search radius, `KSI_NEAREST`
//! the context matches used (0: an affine fitted on the whole context window); `KSI_ANCHOR=0`
//! turns off the anchoring to the first frame in the chain.
//! `KSI_SPACING` (metres, default 0.5) and `KSI_QUICK=1` (the quick world) choose the world.
//!
//! `cargo run --release -p ksi-eval --example propagate_march [out_dir]`

use std::time::Instant;

use ksi_annotate_core::propagate::PropagateOptions;
use ksi_core::Session;
use ksi_eval::propagation::{format_steps, propagate_scored};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let tmp = tempfile::tempdir()?;
    let out = std::env::args().nth(1).map(std::path::PathBuf::from).unwrap_or_else(|| tmp.path().to_path_buf());
    let spacing: f64 = std::env::var("KSI_SPACING").ok().and_then(|v| v.parse().ok()).unwrap_or(0.5);
    let base = if std::env::var("KSI_QUICK").is_ok_and(|v| v == "1") { ksi_sim::SimConfig::quick() } else { ksi_sim::SimConfig::default() };
    let cfg = ksi_sim::SimConfig { months: vec![ksi_sim::Month::March], max_frames: 11, frame_spacing: spacing, ..base };
    let t = Instant::now();
    ksi_sim::write_world(&cfg, &out, false)?;
    eprintln!("world written in {:.1} s", t.elapsed().as_secs_f64());
    let session = Session::open(out.join("march"))?;
    let d = PropagateOptions::default();
    let context_px: f32 = std::env::var("KSI_CONTEXT_PX").ok().and_then(|v| v.parse().ok()).unwrap_or(d.context_px);
    let similarity_fallback = std::env::var("KSI_SIMILARITY").map_or(d.similarity_fallback, |v| v == "1");
    let refine = std::env::var("KSI_REFINE").map_or(d.refine, |v| v == "1");
    let refine_margin: i64 = std::env::var("KSI_MARGIN").ok().and_then(|v| v.parse().ok()).unwrap_or(d.refine_margin);
    let refine_radius: f64 = std::env::var("KSI_RADIUS").ok().and_then(|v| v.parse().ok()).unwrap_or(d.refine_radius);
    let context_nearest: usize = std::env::var("KSI_NEAREST").ok().and_then(|v| v.parse().ok()).unwrap_or(d.context_nearest);
    let anchor = std::env::var("KSI_ANCHOR").map_or(d.anchor, |v| v == "1");
    let opts = PropagateOptions { context_px, similarity_fallback, refine, refine_margin, refine_radius, context_nearest, anchor, ..d };
    if std::env::var("KSI_DEBUG").is_ok() {
        return debug(&session, &opts);
    }
    let t = Instant::now();
    let steps = propagate_scored(&session, 0, 10, &opts)?;
    eprintln!("propagated {} steps in {:.1} s", steps.len(), t.elapsed().as_secs_f64());
    print!("{}", format_steps(&steps));
    for k in [1usize, 5, 10] {
        if let Some(s) = steps.get(k - 1) {
            let r = &s.report;
            println!(
                "after {k:>2} frame(s): mean IoU {:.3}, recall {:.3}, recall@0.5 {:.3}; >= 400 px: IoU {:.3}, recall@0.5 {:.3} of {} (affine {}, similarity {}, translation {}, context {}, refined {})",
                s.mean_iou.unwrap_or(f64::NAN),
                s.recall.unwrap_or(f64::NAN),
                s.recall_iou50.unwrap_or(f64::NAN),
                s.mean_iou_large.unwrap_or(f64::NAN),
                s.large.1.unwrap_or(f64::NAN),
                s.large.0,
                r.affine,
                r.similarity,
                r.translation,
                r.context,
                r.refined
            );
        }
    }
    Ok(())
}

/// Per-instance detail of step 1 (`KSI_DEBUG=1`).
#[allow(dead_code)]
fn debug(session: &Session, opts: &PropagateOptions) -> Result<(), Box<dyn std::error::Error>> {
    let (a, b) = (session.read_image(0)?, session.read_image(1)?);
    let ann = session.read_annotations(0)?.ok_or("no GT")?;
    let gt = session.read_annotations(1)?.ok_or("no GT")?;
    let (out, rep) = ksi_annotate_core::propagate(&a, &ann, &b, opts)?;
    let (w, h) = (gt.width, gt.height);
    for r in &rep.instances {
        let src = ann.instances.iter().find(|i| i.id == r.id).ok_or("id")?;
        let iou = match (out.instances.iter().find(|i| i.id == r.id), gt.instances.iter().find(|g| g.track_id == r.track_id)) {
            (Some(p), Some(g)) => format!("{:.3}", p.mask(w, h)?.iou(&g.mask(w, h)?)?),
            _ => "-".into(),
        };
        println!(
            "id {:>3} {:?} area {:>6} bbox {:?} matches {:>3} inliers {:>3} {:?} IoU {iou}",
            r.id,
            src.class,
            src.area.unwrap_or(0),
            src.bbox.map(|b| b.map(|v| v as i64)),
            r.matches,
            r.inliers,
            r.outcome
        );
    }
    Ok(())
}
