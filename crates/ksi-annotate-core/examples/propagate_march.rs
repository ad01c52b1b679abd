//! Label propagation on a default-world March session (0.5 m spacing, 11 frames): mean IoU of the
//! propagated instances against the synthetic GT after 1..10 steps from frame 0.
//!
//! `KSI_CONTEXT_PX=20` turns on the context fallback for instances with too few matches.
//!
//! `KSI_SIMILARITY=1` turns on the similarity fallback.
//!
//! `cargo run --release -p ksi-annotate-core --example propagate_march [out_dir]`

use std::time::Instant;

use ksi_annotate_core::propagate::{PropagateOptions, format_steps, propagate_session};
use ksi_core::Session;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let tmp = tempfile::tempdir()?;
    let out = std::env::args().nth(1).map(std::path::PathBuf::from).unwrap_or_else(|| tmp.path().to_path_buf());
    let cfg =
        ksi_sim::SimConfig { months: vec![ksi_sim::Month::March], max_frames: 11, frame_spacing: 0.5, ..ksi_sim::SimConfig::default() };
    let t = Instant::now();
    ksi_sim::write_world(&cfg, &out, false)?;
    eprintln!("world written in {:.1} s", t.elapsed().as_secs_f64());
    let session = Session::open(out.join("march"))?;
    let context_px: f32 = std::env::var("KSI_CONTEXT_PX").ok().and_then(|v| v.parse().ok()).unwrap_or(0.0);
    let similarity_fallback = std::env::var("KSI_SIMILARITY").is_ok_and(|v| v == "1");
    let opts = PropagateOptions { context_px, similarity_fallback, ..PropagateOptions::default() };
    if std::env::var("KSI_DEBUG").is_ok() {
        return debug(&session, &opts);
    }
    let t = Instant::now();
    let steps = propagate_session(&session, 0, 10, &opts)?;
    eprintln!("propagated {} steps in {:.1} s", steps.len(), t.elapsed().as_secs_f64());
    print!("{}", format_steps(&steps));
    for k in [1usize, 5, 10] {
        if let Some(s) = steps.get(k - 1) {
            let r = &s.report;
            println!(
                "after {k:>2} frame(s): mean IoU {:.3}, recall {:.3}, recall@0.5 {:.3} (affine {}, similarity {}, translation {}, context {})",
                s.mean_iou.unwrap_or(f64::NAN),
                s.recall.unwrap_or(f64::NAN),
                s.recall_iou50.unwrap_or(f64::NAN),
                r.affine,
                r.similarity,
                r.translation,
                r.context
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
