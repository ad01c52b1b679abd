//! How position-stable mask embeddings are: the diagnostic behind the KSI rows.
//!
//! KSI helps a match only if the embedding of an instance in frame A is closer to the embedding
//! of the same physical instance in frame B than to the other instances of B. Takes sessions
//! with track ids and mask encoders; gives, per encoder and session over pairs of consecutive
//! frames and every track visible in both: the share of tracks whose own embedding in B is the
//! nearest (L2) of all B's instances ("rank-1"), the median L2 distance to the own embedding
//! and to the nearest other one, and the median embedding norm (the fusion adds `a * e` to a
//! unit descriptor, so these distances are on the scale of descriptor distances). Hand-written:
//! a few loops over the experiment's own data structures.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{Context, Result};
use ksi_core::Session;
use ksi_semantic::{ClassSet, MaskEncoder, Overlap, SemanticImage};
use serde::Serialize;

/// One encoder on one session.
#[derive(Debug, Clone, Serialize)]
pub struct StabilityRow {
    /// Encoder label (`RP`, `AE`, ...).
    pub encoder: String,
    /// Session label (its folder name).
    pub session: String,
    /// Frame pairs used.
    pub pairs: usize,
    /// (pair, track) samples.
    pub samples: usize,
    /// Share of samples whose own embedding in B is the nearest of B's instances.
    pub rank1: f64,
    /// Median L2 distance between the two embeddings of the same track.
    pub same_l2_median: f64,
    /// Median L2 distance from A's embedding to the nearest embedding of another track in B.
    pub other_l2_median: f64,
    /// Median embedding norm.
    pub norm_median: f64,
}

fn l2(a: &[f32], b: &[f32]) -> f64 {
    a.iter().zip(b).map(|(x, y)| ((x - y) as f64).powi(2)).sum::<f64>().sqrt()
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() { f64::NAN } else { v[v.len() / 2] }
}

/// The stability of each `(label, encoder)` on each session, over the first `frames_limit`
/// frames (0 = all) of each.
pub fn embedding_stability(
    sessions: &[PathBuf],
    encoders: &[(&str, &dyn MaskEncoder)],
    classes: &ClassSet,
    frames_limit: usize,
) -> Result<Vec<StabilityRow>> {
    let mut rows = Vec::new();
    for path in sessions {
        let s = Session::open(path).with_context(|| format!("opening {}", path.display()))?;
        let n = if frames_limit > 0 { s.len().min(frames_limit) } else { s.len() };
        let encs: Vec<&dyn MaskEncoder> = encoders.iter().map(|(_, e)| *e).collect();
        let mut images: Vec<Option<Vec<SemanticImage>>> = Vec::with_capacity(n);
        for i in 0..n {
            let ann = s.read_annotations(i).with_context(|| format!("{}: frame {i}", path.display()))?;
            images.push(match ann {
                Some(a) => Some(
                    SemanticImage::from_annotations_multi(&a, classes, Overlap::FrontMost, &encs)
                        .with_context(|| format!("{}: frame {i}", path.display()))?
                        .0,
                ),
                None => None,
            });
        }
        let label = path.file_name().map_or_else(|| path.display().to_string(), |f| f.to_string_lossy().into_owned());
        for (e, (name, _)) in encoders.iter().enumerate() {
            let (mut same, mut other, mut norms) = (Vec::new(), Vec::new(), Vec::new());
            let (mut pairs, mut hits) = (0usize, 0usize);
            for w in images.windows(2) {
                let (Some(a), Some(b)) = (&w[0], &w[1]) else { continue };
                let (a, b) = (&a[e], &b[e]);
                pairs += 1;
                for (ka, ia) in a.instances.iter().enumerate() {
                    let Some(t) = ia.track_id else { continue };
                    let Some(kb) = b.instances.iter().position(|x| x.track_id == Some(t)) else { continue };
                    let ea = a.embedding(ka);
                    let d_same = l2(ea, b.embedding(kb));
                    let d_other = (0..b.instances.len())
                        .filter(|&k| k != kb && b.instances[k].track_id != Some(t))
                        .map(|k| l2(ea, b.embedding(k)))
                        .fold(f64::INFINITY, f64::min);
                    if d_same < d_other {
                        hits += 1;
                    }
                    same.push(d_same);
                    if d_other.is_finite() {
                        other.push(d_other);
                    }
                    norms.push(ea.iter().map(|x| (*x as f64).powi(2)).sum::<f64>().sqrt());
                }
            }
            let samples = same.len();
            rows.push(StabilityRow {
                encoder: name.to_string(),
                session: label.clone(),
                pairs,
                samples,
                rank1: if samples > 0 { hits as f64 / samples as f64 } else { f64::NAN },
                same_l2_median: median(&mut same),
                other_l2_median: median(&mut other),
                norm_median: median(&mut norms),
            });
        }
    }
    Ok(rows)
}

/// The rows as a markdown table.
pub fn stability_markdown(rows: &[StabilityRow]) -> String {
    let mut s = String::from(
        "### Embedding stability (same instance, consecutive frames)\n\n\
         | encoder | session | pairs | samples | rank-1 | L2 same (median) | L2 nearest other (median) | norm (median) |\n\
         |---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {:.1} % | {:.3} | {:.3} | {:.3} |",
            r.encoder,
            r.session,
            r.pairs,
            r.samples,
            100.0 * r.rank1,
            r.same_l2_median,
            r.other_l2_median,
            r.norm_median
        );
    }
    s
}
