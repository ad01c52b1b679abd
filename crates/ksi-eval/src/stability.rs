//! How identity-stable mask embeddings are: the diagnostic behind the KSI rows.
//!
//! KSI helps a match only if the embedding of an instance in frame A is closer to the embedding
//! of the same physical instance in frame B than to the other instances of B. Takes sessions
//! with track ids (and GT poses for the baseline and cross-month pairings) and mask encoders;
//! gives, per encoder and session (or session pair) over the frame pairs of a [`Pairing`] and
//! every track visible in both: the share of tracks whose own embedding in B is the nearest
//! (L2) of all B's instances ("rank-1"), the median L2 distance to the own embedding and to the
//! nearest other one, and the median embedding norm (the fusion adds `a * e` to a unit
//! descriptor, so these distances are on the scale of descriptor distances).
//!
//! Frame pairs ([`pose_pairs`]): consecutive frames; frames of one session whose GT camera
//! centres are a baseline apart (the first later frame at least `b` away, kept if within 25 % of
//! `b`); or, across sessions, for each frame of the first, the frame of the other whose centre
//! is nearest (within a radius), with viewing directions within 30 degrees in both pose
//! pairings. Encoders that read the image ([`MaskEncoder::uses_image`]) are given the grey
//! frame. Hand-written: a few loops over the experiment's own data structures.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use ksi_core::annotation::Review;
use ksi_core::{CroppedMask, Pose, Session};
use ksi_semantic::{ClassSet, MaskEncoder};
use nalgebra::Vector3;
use serde::Serialize;

/// One encoder on one session (or session pair).
#[derive(Debug, Clone, Serialize)]
pub struct StabilityRow {
    /// Encoder label (`RP`, `AE`, ...).
    pub encoder: String,
    /// Session label (its folder name; `A -> B` for a cross-session pairing).
    pub session: String,
    /// How frames were paired ([`Pairing::label`]).
    pub pairing: String,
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

/// Which frame pairs the stability is measured on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pairing {
    /// Frames i and i + 1 of each session.
    Consecutive,
    /// Frames of one session whose GT camera centres are this many metres apart.
    Baseline(f64),
    /// The first session's frames against the nearest-pose frames (within this many metres) of
    /// each later session.
    CrossSession(f64),
}

impl Pairing {
    /// Short label for tables.
    pub fn label(&self) -> String {
        match self {
            Self::Consecutive => "consecutive".into(),
            Self::Baseline(b) => format!("{b} m baseline"),
            Self::CrossSession(r) => format!("cross-session by pose (<= {r} m)"),
        }
    }
}

/// Largest angle between the two cameras' viewing directions in a pose pairing, degrees.
pub const MAX_VIEW_ANGLE_DEG: f64 = 30.0;

fn l2(a: &[f32], b: &[f32]) -> f64 {
    a.iter().zip(b).map(|(x, y)| ((x - y) as f64).powi(2)).sum::<f64>().sqrt()
}

fn median(v: &mut [f64]) -> f64 {
    ksi_core::stats::median(v).unwrap_or(f64::NAN)
}

fn view_angle_ok(a: &Pose, b: &Pose) -> bool {
    let (fa, fb) = (a.rotation * Vector3::z(), b.rotation * Vector3::z());
    fa.dot(&fb).clamp(-1.0, 1.0).acos().to_degrees() <= MAX_VIEW_ANGLE_DEG
}

fn centre_distance(a: &Pose, b: &Pose) -> f64 {
    (a.translation.vector - b.translation.vector).norm()
}

/// Frame pairs `(index in a, index in b)` by GT `world_from_camera` poses: with `b == None`
/// (one session) every frame i with the first later frame j whose centre is at least
/// `baseline` away, kept if that distance is within 25 % of `baseline`; with `Some(b)` every
/// frame of `a` with the frame of `b` whose centre is nearest, kept if within `baseline`
/// metres. Both require viewing directions within [`MAX_VIEW_ANGLE_DEG`].
pub fn pose_pairs(a: &[Pose], b: Option<&[Pose]>, baseline: f64) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    match b {
        None => {
            for (i, pa) in a.iter().enumerate() {
                let Some(j) = (i + 1..a.len()).find(|&j| centre_distance(pa, &a[j]) >= baseline) else { continue };
                let d = centre_distance(pa, &a[j]);
                if d <= 1.25 * baseline && view_angle_ok(pa, &a[j]) {
                    out.push((i, j));
                }
            }
        }
        Some(b) => {
            for (i, pa) in a.iter().enumerate() {
                let best = b
                    .iter()
                    .enumerate()
                    .filter(|(_, pb)| view_angle_ok(pa, pb))
                    .map(|(j, pb)| (j, centre_distance(pa, pb)))
                    .min_by(|x, y| x.1.total_cmp(&y.1));
                if let Some((j, d)) = best
                    && d <= baseline
                {
                    out.push((i, j));
                }
            }
        }
    }
    out
}

/// The embeddings of one frame: per selected instance its track id and one embedding per encoder.
struct FrameEmbeddings {
    tracks: Vec<Option<u64>>,
    /// Per encoder, row-major instances x D.
    embeddings: Vec<Vec<f32>>,
    dims: Vec<usize>,
}

impl FrameEmbeddings {
    fn embedding(&self, e: usize, k: usize) -> &[f32] {
        let d = self.dims[e];
        &self.embeddings[e][k * d..(k + 1) * d]
    }
}

fn encode_frame(s: &Session, i: usize, encoders: &[(&str, &dyn MaskEncoder)], classes: &ClassSet) -> Result<Option<FrameEmbeddings>> {
    let ctx = || format!("{}: frame {i}", s.root().display());
    let Some(ann) = s.read_annotations(i).with_context(ctx)? else { return Ok(None) };
    let mut masks: Vec<CroppedMask> = Vec::new();
    let mut tracks = Vec::new();
    for inst in ann.instances.iter().filter(|x| classes.contains(x.class) && x.review != Review::Rejected) {
        let m = inst.mask_cropped(ann.width, ann.height).with_context(|| format!("{}: instance {}", ctx(), inst.id))?;
        if m.area() == 0 {
            continue;
        }
        masks.push(m);
        tracks.push(inst.track_id);
    }
    let grey = if encoders.iter().any(|(_, e)| e.uses_image()) {
        Some(image::DynamicImage::ImageRgb8(s.read_image(i).with_context(ctx)?).to_luma8())
    } else {
        None
    };
    let refs: Vec<&CroppedMask> = masks.iter().collect();
    let mut embeddings = Vec::new();
    let mut dims = Vec::new();
    for (name, enc) in encoders {
        let view = grey.as_ref().map(|g| (g.width(), g.height(), g.as_raw().as_slice()));
        let e = enc.encode_cropped_batch_with_image(&refs, view).with_context(|| format!("{}: encoder {name}", ctx()))?;
        dims.push(enc.dim());
        embeddings.push(e);
    }
    Ok(Some(FrameEmbeddings { tracks, embeddings, dims }))
}

fn encode_session(
    path: &Path,
    encoders: &[(&str, &dyn MaskEncoder)],
    classes: &ClassSet,
    frames_limit: usize,
) -> Result<Vec<Option<FrameEmbeddings>>> {
    let s = Session::open(path).with_context(|| format!("opening {}", path.display()))?;
    let n = if frames_limit > 0 { s.len().min(frames_limit) } else { s.len() };
    (0..n).map(|i| encode_frame(&s, i, encoders, classes)).collect()
}

fn session_poses(path: &Path, frames_limit: usize) -> Result<Vec<Pose>> {
    let s = Session::open(path).with_context(|| format!("opening {}", path.display()))?;
    let poses = s.read_poses().with_context(|| format!("{}: poses", path.display()))?;
    let poses =
        poses.with_context(|| format!("{}: no poses.tum; the baseline and cross-session pairings need GT poses", path.display()))?;
    let n = if frames_limit > 0 { s.len().min(frames_limit) } else { s.len() };
    if poses.len() < n {
        anyhow::bail!("{}: poses.tum has {} poses for {} frames", path.display(), poses.len(), n);
    }
    Ok(poses.into_iter().take(n).map(|p| p.world_from_camera).collect())
}

fn label(path: &Path) -> String {
    path.file_name().map_or_else(|| path.display().to_string(), |f| f.to_string_lossy().into_owned())
}

/// Rows of every encoder over the frame pairs `pairs` of `(a, b)`.
fn rows_for(
    encoders: &[(&str, &dyn MaskEncoder)],
    a: &[Option<FrameEmbeddings>],
    b: &[Option<FrameEmbeddings>],
    pairs: &[(usize, usize)],
    session: &str,
    pairing: &Pairing,
) -> Vec<StabilityRow> {
    let mut rows = Vec::new();
    for (e, (name, _)) in encoders.iter().enumerate() {
        let (mut same, mut other, mut norms) = (Vec::new(), Vec::new(), Vec::new());
        let (mut used, mut hits) = (0usize, 0usize);
        for &(i, j) in pairs {
            let (Some(Some(fa)), Some(Some(fb))) = (a.get(i), b.get(j)) else { continue };
            used += 1;
            for (ka, ta) in fa.tracks.iter().enumerate() {
                let Some(t) = ta else { continue };
                let Some(kb) = fb.tracks.iter().position(|x| *x == Some(*t)) else { continue };
                let ea = fa.embedding(e, ka);
                let d_same = l2(ea, fb.embedding(e, kb));
                let d_other = (0..fb.tracks.len())
                    .filter(|&k| k != kb && fb.tracks[k] != Some(*t))
                    .map(|k| l2(ea, fb.embedding(e, k)))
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
            session: session.to_string(),
            pairing: pairing.label(),
            pairs: used,
            samples,
            rank1: if samples > 0 { hits as f64 / samples as f64 } else { f64::NAN },
            same_l2_median: median(&mut same),
            other_l2_median: median(&mut other),
            norm_median: median(&mut norms),
        });
    }
    rows
}

/// The stability of each `(label, encoder)` on each session over consecutive frames, over the
/// first `frames_limit` frames (0 = all) of each.
pub fn embedding_stability(
    sessions: &[PathBuf],
    encoders: &[(&str, &dyn MaskEncoder)],
    classes: &ClassSet,
    frames_limit: usize,
) -> Result<Vec<StabilityRow>> {
    embedding_stability_paired(sessions, encoders, classes, frames_limit, &[Pairing::Consecutive])
}

/// The stability of each `(label, encoder)` for each pairing: consecutive and baseline pairings
/// per session, the cross-session pairing for the first session against each later one. Each
/// frame is encoded once per encoder.
pub fn embedding_stability_paired(
    sessions: &[PathBuf],
    encoders: &[(&str, &dyn MaskEncoder)],
    classes: &ClassSet,
    frames_limit: usize,
    pairings: &[Pairing],
) -> Result<Vec<StabilityRow>> {
    let embedded: Vec<Vec<Option<FrameEmbeddings>>> =
        sessions.iter().map(|p| encode_session(p, encoders, classes, frames_limit)).collect::<Result<_>>()?;
    let needs_poses = pairings.iter().any(|p| !matches!(p, Pairing::Consecutive));
    let poses: Vec<Vec<Pose>> =
        if needs_poses { sessions.iter().map(|p| session_poses(p, frames_limit)).collect::<Result<_>>()? } else { Vec::new() };
    let mut rows = Vec::new();
    for pairing in pairings {
        match pairing {
            Pairing::Consecutive => {
                for (s, frames) in embedded.iter().enumerate() {
                    let pairs: Vec<(usize, usize)> = (1..frames.len()).map(|i| (i - 1, i)).collect();
                    rows.extend(rows_for(encoders, frames, frames, &pairs, &label(&sessions[s]), pairing));
                }
            }
            Pairing::Baseline(b) => {
                for (s, frames) in embedded.iter().enumerate() {
                    let pairs = pose_pairs(&poses[s], None, *b);
                    rows.extend(rows_for(encoders, frames, frames, &pairs, &label(&sessions[s]), pairing));
                }
            }
            Pairing::CrossSession(r) => {
                for s in 1..embedded.len() {
                    let pairs = pose_pairs(&poses[0], Some(poses[s].as_slice()), *r);
                    let name = format!("{} -> {}", label(&sessions[0]), label(&sessions[s]));
                    rows.extend(rows_for(encoders, &embedded[0], &embedded[s], &pairs, &name, pairing));
                }
            }
        }
    }
    Ok(rows)
}

/// The rows as a markdown table.
pub fn stability_markdown(rows: &[StabilityRow]) -> String {
    let mut s = String::from(
        "### Embedding stability (same instance in frame A and B: is its own embedding the nearest of B's instances?)\n\n\
         | encoder | session | pairing | pairs | samples | rank-1 | L2 same (median) | L2 nearest other (median) | norm (median) |\n\
         |---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {:.1} % | {:.3} | {:.3} | {:.3} |",
            r.encoder,
            r.session,
            r.pairing,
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

#[cfg(test)]
mod pairing_tests {
    use super::*;
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};

    fn at(y: f64, yaw: f64) -> Pose {
        Isometry3::from_parts(Translation3::new(0.0, y, 1.0), UnitQuaternion::from_euler_angles(0.0, yaw, 0.0))
    }

    #[test]
    fn baseline_and_cross_session_pairs_follow_the_poses() {
        let a: Vec<Pose> = (0..6).map(|k| at(0.5 * k as f64, 0.0)).collect();
        assert_eq!(pose_pairs(&a, None, 1.0), vec![(0, 2), (1, 3), (2, 4), (3, 5)]);
        // A turned camera is never paired.
        let mut turned = a.clone();
        turned[3] = at(1.5, 1.2);
        assert_eq!(pose_pairs(&turned, None, 1.0), vec![(0, 2), (2, 4)]);
        // Another session driven 0.2 m further on: each frame pairs with its nearest.
        let b: Vec<Pose> = (0..6).map(|k| at(0.5 * k as f64 + 0.2, 0.0)).collect();
        assert_eq!(pose_pairs(&a, Some(b.as_slice()), 0.3), vec![(0, 0), (1, 1), (2, 2), (3, 3), (4, 4), (5, 5)]);
        assert!(pose_pairs(&a, Some(b.as_slice()), 0.1).is_empty());
    }
}
