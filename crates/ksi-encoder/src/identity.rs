//! The identity objective: embeddings that stay close for the same physical instance across
//! frames and months and far for its neighbours.
//!
//! Takes session folders; gives an [`IdentitySet`] (every selected instance's network input,
//! grouped by frame, with a track id, and the frame pairs to learn from) and, trained on it,
//! the encoder with an [`IdentityReport`]. Stages:
//! 1. [`collect_identity`]: instances and track ids. Track ids come from the annotations
//!    (`track_id`, as synthetic sessions have them; the same id across sessions is the same
//!    object) or, for recordings without them, from temporal association
//!    ([`crate::associate`]: SIFT matches plus mask overlap after warping, chained over
//!    consecutive frames; such tracks never link sessions). Frame pairs: frames of one session
//!    up to `max_baseline_m` apart (GT poses; without poses up to 4 frames apart), and, with
//!    annotation track ids and poses, each frame against the nearest-pose frame of every other
//!    session (the cross-month positives).
//! 2. [`train_identity`]: a symmetric InfoNCE loss per frame pair: each instance of A seen in B
//!    must pick its own embedding among all of B's instances (the hard negatives: the
//!    neighbouring trunks of the same row in the same frame), and the other way round; unit
//!    embeddings, cosine similarity over a temperature; Adam on the encoder only.
//! 3. The fusion weight `a` from the data: `a = m_d / sqrt(s * o)`, `m_d` the median L2 distance
//!    of SIFT mutual-ratio matches between consecutive frames (the descriptor distance of a
//!    correct match), `s` and `o` the medians of the unit-embedding distance to the same
//!    instance and to the nearest other one over the frame pairs. The embedding's boundary
//!    between same and other (their geometric mean) is thereby put at the scale of a correct
//!    descriptor match: `a * e` adds about `m_d` to the distance of a match between neighbours
//!    and much less to one on the same instance. Clamped to 0.05..4.

use std::collections::HashMap;
use std::path::PathBuf;
use std::time::Instant;

use candle_core::{D, DType, Device, Tensor};
use candle_nn::{AdamW, Optimizer, ParamsAdamW};
use ksi_core::annotation::Review;
use ksi_core::{CroppedMask, Pose, Session};
use ksi_features::{Features, SiftOptions, sift};
use ksi_semantic::ClassSet;
use nalgebra::Vector3;
use rand::SeedableRng;
use rand::seq::{IndexedRandom, SliceRandom};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::associate::{AssociationOptions, link_instances, tracks_from_links};
use crate::input::{InputVariant, prepare_into};
use crate::model::{Autoencoder, AutoencoderConfig};
use crate::{EncoderError, Result};

/// Where the positives' track ids come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TrackSource {
    /// Annotation track ids when the sessions have them, else temporal association.
    #[default]
    Auto,
    /// The annotations' `track_id` (instances without one are negatives only).
    Annotations,
    /// Temporal association of consecutive frames (ignores annotation track ids).
    Association,
}

impl TrackSource {
    /// Parses `auto`, `annotations` or `association`.
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "auto" => Ok(Self::Auto),
            "annotations" => Ok(Self::Annotations),
            "association" => Ok(Self::Association),
            _ => Err(EncoderError::Option { name: "tracks", message: format!("unknown `{s}` (auto, annotations, association)") }),
        }
    }
}

/// Options of [`collect_identity`].
#[derive(Debug, Clone, PartialEq)]
pub struct IdentityDataOptions {
    /// The network input.
    pub input: InputVariant,
    /// Classes whose instances are used (default trunk + building).
    pub classes: ClassSet,
    /// Source of the track ids.
    pub tracks: TrackSource,
    /// Use at most this many frames of each session, from the start (0 = all).
    pub max_frames: usize,
    /// Largest camera-centre distance of a frame pair within a session, metres. Default 2.
    pub max_baseline_m: f64,
    /// Largest camera-centre distance of a cross-session pair, metres. Default 1.
    pub cross_session_radius_m: f64,
    /// Association settings.
    pub association: AssociationOptions,
    /// Consecutive frame pairs of the first session used for the descriptor statistic. Default 8.
    pub descriptor_pairs: usize,
    /// Show progress bars.
    pub progress: bool,
}

impl Default for IdentityDataOptions {
    fn default() -> Self {
        Self {
            input: InputVariant::MaskCrop,
            classes: ClassSet::default(),
            tracks: TrackSource::Auto,
            max_frames: 0,
            max_baseline_m: 2.0,
            cross_session_radius_m: 1.0,
            association: AssociationOptions::default(),
            descriptor_pairs: 8,
            progress: false,
        }
    }
}

/// One frame's instances.
#[derive(Debug, Clone)]
pub struct IdentityFrame {
    /// Index of the session in [`IdentitySet::sessions`].
    pub session: usize,
    /// Frame index in the session.
    pub frame: usize,
    /// GT `world_from_camera`, if the session has poses.
    pub world_from_camera: Option<Pose>,
    /// Row of each instance in [`IdentitySet`]'s storage.
    pub rows: Vec<usize>,
    /// Track id of each instance (association ids are unique per session).
    pub tracks: Vec<Option<u64>>,
}

/// Two frames to learn from and their shared instances.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FramePair {
    /// Index of frame A in [`IdentitySet::frames`].
    pub a: usize,
    /// Index of frame B.
    pub b: usize,
    /// `(instance of A, instance of B)` with the same track.
    pub shared: Vec<(usize, usize)>,
}

/// How the temporal association did against annotation track ids (when both exist).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AssociationCheck {
    /// Links made between consecutive frames.
    pub links: usize,
    /// Links whose two instances have the same annotation track id.
    pub correct: usize,
    /// Instance pairs of consecutive frames sharing an annotation track id.
    pub possible: usize,
}

impl AssociationCheck {
    /// Share of links that are right.
    pub fn precision(&self) -> f64 {
        self.correct as f64 / self.links.max(1) as f64
    }
    /// Share of possible links made.
    pub fn recall(&self) -> f64 {
        self.correct as f64 / self.possible.max(1) as f64
    }
}

/// Instances and frame pairs of the identity objective.
#[derive(Debug, Clone)]
pub struct IdentitySet {
    /// The network input the rows are for.
    pub variant: InputVariant,
    /// Compact rows (coverage grid, grey grid for the image variant, then the 4 box values).
    data: Vec<f32>,
    row_len: usize,
    /// Frames with at least one instance.
    pub frames: Vec<IdentityFrame>,
    /// Frame pairs with at least two shared tracks.
    pub pairs: Vec<FramePair>,
    /// Session folders.
    pub sessions: Vec<String>,
    /// `annotations` or `association`.
    pub track_source: &'static str,
    /// The association against annotation track ids, when it ran and they exist.
    pub association_check: Option<AssociationCheck>,
    /// Median L2 distance of SIFT mutual-ratio matches between consecutive frames.
    pub descriptor_match_l2_median: Option<f64>,
    /// Pairs within a session and across sessions.
    pub pair_counts: (usize, usize),
}

fn compact_len(v: InputVariant) -> usize {
    let cells = v.side() * v.side();
    match v {
        InputVariant::FullMask => cells,
        InputVariant::MaskCrop => cells + 4,
        InputVariant::MaskImageCrop => 2 * cells + 4,
    }
}

impl IdentitySet {
    /// Number of instances.
    pub fn instances(&self) -> usize {
        self.data.len() / self.row_len.max(1)
    }

    /// Appends the network input of row `r` (`variant.input_len()` values).
    pub fn expand_into(&self, r: usize, out: &mut Vec<f32>) {
        let row = &self.data[r * self.row_len..(r + 1) * self.row_len];
        match self.variant {
            InputVariant::FullMask => out.extend_from_slice(row),
            _ => {
                let cells = self.variant.side() * self.variant.side();
                let (grids, boxv) = row.split_at(row.len() - 4);
                out.extend_from_slice(grids);
                for &v in boxv {
                    out.extend(std::iter::repeat_n(v, cells));
                }
            }
        }
    }
}

struct LoadedFrame {
    pose: Option<Pose>,
    masks: Vec<CroppedMask>,
    gt: Vec<Option<u64>>,
    rows: Vec<f32>,
    features: Option<Features>,
}

fn grey_of(s: &Session, i: usize) -> Result<image::GrayImage> {
    let img = s.read_image(i).map_err(|e| EncoderError::Data { context: frame_ctx(s, i), message: e.to_string() })?;
    Ok(image::DynamicImage::ImageRgb8(img).to_luma8())
}

fn frame_ctx(s: &Session, i: usize) -> String {
    format!("{}: frame {i} ({})", s.root().display(), s.meta.frames.get(i).map_or("?", |f| f.image.as_str()))
}

fn sift_opts() -> SiftOptions {
    SiftOptions { max_keypoints: 2000, ..SiftOptions::default() }
}

fn features_of(s: &Session, i: usize) -> Result<Features> {
    sift(&grey_of(s, i)?, &sift_opts()).map_err(|e| EncoderError::Data { context: frame_ctx(s, i), message: format!("SIFT: {e}") })
}

fn load_frame(s: &Session, i: usize, pose: Option<Pose>, opts: &IdentityDataOptions, with_features: bool) -> Result<LoadedFrame> {
    let ctx = || frame_ctx(s, i);
    let ann = s.read_annotations(i).map_err(|e| EncoderError::Data { context: ctx(), message: e.to_string() })?;
    let mut out = LoadedFrame { pose, masks: Vec::new(), gt: Vec::new(), rows: Vec::new(), features: None };
    let Some(ann) = ann else { return Ok(out) };
    for inst in ann.instances.iter().filter(|x| opts.classes.contains(x.class) && x.review != Review::Rejected && x.area != Some(0)) {
        let m = inst
            .mask_cropped(ann.width, ann.height)
            .map_err(|e| EncoderError::Data { context: format!("{}: instance {}", ctx(), inst.id), message: e.to_string() })?;
        if m.area() == 0 {
            continue;
        }
        out.masks.push(m);
        out.gt.push(inst.track_id);
    }
    if out.masks.is_empty() {
        return Ok(out);
    }
    let grey = if opts.input.uses_image() || with_features { Some(grey_of(s, i)?) } else { None };
    let view = grey.as_ref().map(|g| (g.width(), g.height(), g.as_raw().as_slice()));
    let cells = opts.input.side() * opts.input.side();
    let mut buf = Vec::with_capacity(opts.input.input_len());
    for m in &out.masks {
        buf.clear();
        prepare_into(opts.input, m, view, &mut buf).map_err(|e| EncoderError::Data { context: ctx(), message: e.to_string() })?;
        match opts.input {
            InputVariant::FullMask => out.rows.extend_from_slice(&buf),
            InputVariant::MaskCrop => {
                out.rows.extend_from_slice(&buf[..cells]);
                out.rows.extend((0..4).map(|k| buf[(1 + k) * cells]));
            }
            InputVariant::MaskImageCrop => {
                out.rows.extend_from_slice(&buf[..2 * cells]);
                out.rows.extend((0..4).map(|k| buf[(2 + k) * cells]));
            }
        }
    }
    if with_features && let Some(g) = &grey {
        out.features = Some(sift(g, &sift_opts()).map_err(|e| EncoderError::Data { context: ctx(), message: format!("SIFT: {e}") })?);
    }
    Ok(out)
}

fn view_angle_deg(a: &Pose, b: &Pose) -> f64 {
    let (fa, fb) = (a.rotation * Vector3::z(), b.rotation * Vector3::z());
    fa.dot(&fb).clamp(-1.0, 1.0).acos().to_degrees()
}

fn centre_distance(a: &Pose, b: &Pose) -> f64 {
    (a.translation.vector - b.translation.vector).norm()
}

fn shared_tracks(a: &IdentityFrame, b: &IdentityFrame) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    for (i, t) in a.tracks.iter().enumerate() {
        let Some(t) = t else { continue };
        if let Some(j) = b.tracks.iter().position(|x| x.as_ref() == Some(t)) {
            out.push((i, j));
        }
    }
    out
}

/// Median L2 distance of SIFT mutual-ratio (0.8) matches of L2-normalised descriptors (the
/// space the fusion works in) over the first `pairs` consecutive frame pairs of `session`.
pub fn descriptor_match_median(session: &Session, pairs: usize) -> Result<Option<f64>> {
    let n = session.len().min(pairs + 1);
    if n < 2 {
        return Ok(None);
    }
    let mut feats: Vec<Features> = (0..n).into_par_iter().map(|i| features_of(session, i)).collect::<Result<_>>()?;
    // The fusion adds the embedding to L2(d): measure in that space (SIFT rows are not unit).
    for f in &mut feats {
        let dim = f.dim.max(1);
        f.descriptors.chunks_mut(dim).for_each(ksi_semantic::l2_normalize);
    }
    let mut d: Vec<f64> = Vec::new();
    for w in feats.windows(2) {
        let m = ksi_match::match_features(&w[0], &w[1], &ksi_match::MatchOptions::default())
            .map_err(|e| EncoderError::Data { context: format!("{}: matching", session.root().display()), message: e.to_string() })?;
        d.extend(m.distances.iter().map(|&x| x as f64));
    }
    if d.is_empty() {
        return Ok(None);
    }
    d.sort_by(f64::total_cmp);
    Ok(Some(d[d.len() / 2]))
}

/// Collects instances, track ids and frame pairs from `sessions`.
pub fn collect_identity(sessions: &[PathBuf], opts: &IdentityDataOptions) -> Result<IdentitySet> {
    let opened = crate::data::open_sessions(sessions)?;
    let with_features = opts.tracks == TrackSource::Association;
    let total_frames: usize = opened.iter().map(|s| if opts.max_frames > 0 { s.len().min(opts.max_frames) } else { s.len() }).sum();
    let pb = ksi_core::progress::bar(opts.progress, total_frames, "frames", "instances");
    let mut loaded: Vec<Vec<LoadedFrame>> = Vec::new();
    for s in &opened {
        let n = if opts.max_frames > 0 { s.len().min(opts.max_frames) } else { s.len() };
        let poses =
            s.read_poses().map_err(|e| EncoderError::Data { context: format!("{}: poses", s.root().display()), message: e.to_string() })?;
        let poses: Option<Vec<Pose>> = poses.filter(|p| p.len() >= n).map(|p| p.into_iter().map(|x| x.world_from_camera).collect());
        let frames: Vec<LoadedFrame> = (0..n)
            .into_par_iter()
            .map(|i| {
                let f = load_frame(s, i, poses.as_ref().map(|p| p[i]), opts, with_features);
                pb.inc(1);
                f
            })
            .collect::<Result<_>>()?;
        loaded.push(frames);
    }
    pb.finish_and_clear();
    let has_gt = loaded.iter().flatten().any(|f| f.gt.iter().any(Option::is_some));
    let use_association = match opts.tracks {
        TrackSource::Association => true,
        TrackSource::Annotations => false,
        TrackSource::Auto => !has_gt,
    };
    // Association needs features; with Auto and no GT they were not computed yet.
    if use_association && !with_features {
        for (s, frames) in opened.iter().zip(loaded.iter_mut()) {
            let feats: Vec<Option<Features>> = frames
                .par_iter()
                .enumerate()
                .map(|(i, f)| if f.masks.is_empty() { Ok(None) } else { features_of(s, i).map(Some) })
                .collect::<Result<_>>()?;
            for (f, x) in frames.iter_mut().zip(feats) {
                f.features = x;
            }
        }
    }
    let mut check = AssociationCheck::default();
    let mut tracks: Vec<Vec<Vec<Option<u64>>>> = Vec::new();
    for (si, frames) in loaded.iter().enumerate() {
        if !use_association {
            tracks.push(frames.iter().map(|f| f.gt.clone()).collect());
            continue;
        }
        let links: Vec<Vec<(usize, usize)>> = (0..frames.len().saturating_sub(1))
            .into_par_iter()
            .map(|i| match (&frames[i].features, &frames[i + 1].features) {
                (Some(fa), Some(fb)) => link_instances(fa, &frames[i].masks, fb, &frames[i + 1].masks, &opts.association),
                _ => Ok(Vec::new()),
            })
            .collect::<Result<_>>()?;
        if has_gt {
            for (i, l) in links.iter().enumerate() {
                let (ga, gb) = (&frames[i].gt, &frames[i + 1].gt);
                check.links += l.len();
                check.correct += l.iter().filter(|&&(a, b)| ga[a].is_some() && ga[a] == gb[b]).count();
                check.possible += ga.iter().filter(|t| t.is_some() && gb.contains(*t)).count();
            }
        }
        let counts: Vec<usize> = frames.iter().map(|f| f.masks.len()).collect();
        // Unique per session: association never links sessions.
        let ids = tracks_from_links(&counts, &links);
        tracks.push(ids.into_iter().map(|f| f.into_iter().map(|t| Some(((si as u64) << 40) | t)).collect()).collect());
    }
    // Storage and frames.
    let row_len = compact_len(opts.input);
    let mut data = Vec::new();
    let mut frames = Vec::new();
    let mut frame_index: Vec<Vec<Option<usize>>> = Vec::new();
    for (si, lf) in loaded.into_iter().enumerate() {
        let mut idx = Vec::with_capacity(lf.len());
        for (i, f) in lf.into_iter().enumerate() {
            if f.masks.is_empty() {
                idx.push(None);
                continue;
            }
            let first = data.len() / row_len;
            data.extend_from_slice(&f.rows);
            let rows: Vec<usize> = (first..first + f.masks.len()).collect();
            idx.push(Some(frames.len()));
            frames.push(IdentityFrame { session: si, frame: i, world_from_camera: f.pose, rows, tracks: tracks[si][i].clone() });
        }
        frame_index.push(idx);
    }
    // Pairs within sessions.
    let mut pairs = Vec::new();
    const MAX_GAP: usize = 16;
    for idx in &frame_index {
        for (i, fa) in idx.iter().enumerate() {
            let Some(fa) = *fa else { continue };
            for fb in idx.iter().skip(i + 1).take(MAX_GAP).flatten().copied() {
                let (a, b) = (&frames[fa], &frames[fb]);
                let ok = match (&a.world_from_camera, &b.world_from_camera) {
                    (Some(pa), Some(pb)) => centre_distance(pa, pb) <= opts.max_baseline_m && view_angle_deg(pa, pb) <= 30.0,
                    _ => b.frame - a.frame <= 4,
                };
                let shared = shared_tracks(a, b);
                if ok && shared.len() >= 2 {
                    pairs.push(FramePair { a: fa, b: fb, shared });
                }
            }
        }
    }
    let within = pairs.len();
    // Pairs across sessions: only annotation ids name the same object in two sessions.
    if !use_association {
        for s1 in 0..frame_index.len() {
            for s2 in s1 + 1..frame_index.len() {
                for fa in frame_index[s1].iter().flatten().copied() {
                    let Some(pa) = frames[fa].world_from_camera else { continue };
                    let best = frame_index[s2]
                        .iter()
                        .flatten()
                        .copied()
                        .filter_map(|fb| frames[fb].world_from_camera.map(|pb| (fb, pb)))
                        .filter(|(_, pb)| view_angle_deg(&pa, pb) <= 30.0)
                        .map(|(fb, pb)| (fb, centre_distance(&pa, &pb)))
                        .min_by(|x, y| x.1.total_cmp(&y.1));
                    if let Some((fb, d)) = best
                        && d <= opts.cross_session_radius_m
                    {
                        let shared = shared_tracks(&frames[fa], &frames[fb]);
                        if shared.len() >= 2 {
                            pairs.push(FramePair { a: fa, b: fb, shared });
                        }
                    }
                }
            }
        }
    }
    let across = pairs.len() - within;
    if pairs.is_empty() {
        return Err(EncoderError::NoMasks {
            sessions: sessions.iter().map(|p| p.display().to_string()).collect(),
            classes: "instances in frame pairs with two shared tracks (identity objective)".into(),
        });
    }
    let descriptor_match_l2_median = descriptor_match_median(&opened[0], opts.descriptor_pairs)?;
    Ok(IdentitySet {
        variant: opts.input,
        data,
        row_len,
        frames,
        pairs,
        sessions: sessions.iter().map(|p| p.display().to_string()).collect(),
        track_source: if use_association { "association" } else { "annotations" },
        association_check: (use_association && has_gt).then_some(check),
        descriptor_match_l2_median,
        pair_counts: (within, across),
    })
}

/// Options of [`train_identity`].
#[derive(Debug, Clone, PartialEq)]
pub struct IdentityOptions {
    /// Model sizes and input.
    pub model: AutoencoderConfig,
    /// Adam steps. Default 600.
    pub steps: usize,
    /// Frame pairs per step. Default 8.
    pub pairs_per_step: usize,
    /// Adam learning rate. Default 1e-3.
    pub lr: f64,
    /// InfoNCE temperature on cosine similarity. Default 0.1.
    pub temperature: f64,
    /// Seed of the weights and the pair order.
    pub seed: u64,
    /// Show a progress bar.
    pub progress: bool,
}

impl Default for IdentityOptions {
    fn default() -> Self {
        Self {
            model: AutoencoderConfig { input: InputVariant::MaskCrop, ..AutoencoderConfig::default() },
            steps: 600,
            pairs_per_step: 8,
            lr: 1e-3,
            temperature: 0.1,
            seed: 0,
            progress: false,
        }
    }
}

/// What an identity training run did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct IdentityReport {
    /// Loss of every step (mean symmetric InfoNCE over its pairs).
    pub step_losses: Vec<f32>,
    /// Wall time, seconds.
    pub seconds: f64,
    /// Instances and frame pairs trained on.
    pub instances: usize,
    /// Frame pairs.
    pub pairs: usize,
    /// After training, over up to 256 of the pairs: share of shared instances whose own
    /// embedding in B is the nearest of B's.
    pub rank1: f64,
    /// Median unit-embedding L2 distance to the same instance.
    pub same_l2_median: f64,
    /// Median unit-embedding L2 distance to the nearest other instance.
    pub other_l2_median: f64,
    /// The derived fusion weight (see the module doc), if the descriptor statistic exists.
    pub fusion_weight: Option<f32>,
}

fn unit_rows(z: &Tensor) -> Result<Tensor> {
    let n = z.sqr()?.sum_keepdim(D::Minus1)?.affine(1.0, 1e-8)?.sqrt()?;
    Ok(z.broadcast_div(&n)?)
}

fn batch_tensor(data: &IdentitySet, rows: &[usize]) -> Result<Tensor> {
    let v = data.variant;
    let mut buf = Vec::with_capacity(rows.len() * v.input_len());
    for &r in rows {
        data.expand_into(r, &mut buf);
    }
    Ok(Tensor::from_vec(buf, (rows.len(), v.channels(), v.side(), v.side()), &Device::Cpu)?)
}

/// Symmetric InfoNCE of the pairs `sel` of `data`, with embeddings of the batch rows.
fn pair_loss(model: &Autoencoder, data: &IdentitySet, sel: &[&FramePair], temperature: f64) -> Result<Tensor> {
    let mut rows: Vec<usize> = Vec::new();
    let mut pos: HashMap<usize, u32> = HashMap::new();
    for p in sel {
        for f in [p.a, p.b] {
            for &r in &data.frames[f].rows {
                pos.entry(r).or_insert_with(|| {
                    rows.push(r);
                    (rows.len() - 1) as u32
                });
            }
        }
    }
    let z = unit_rows(&model.encode(&batch_tensor(data, &rows)?)?)?;
    let dev = Device::Cpu;
    let mut total: Option<Tensor> = None;
    for p in sel {
        let (fa, fb) = (&data.frames[p.a], &data.frames[p.b]);
        let ia: Vec<u32> = fa.rows.iter().map(|r| pos[r]).collect();
        let ib: Vec<u32> = fb.rows.iter().map(|r| pos[r]).collect();
        let za = z.index_select(&Tensor::new(ia.as_slice(), &dev)?, 0)?;
        let zb = z.index_select(&Tensor::new(ib.as_slice(), &dev)?, 0)?;
        let sa: Vec<u32> = p.shared.iter().map(|&(a, _)| a as u32).collect();
        let sb: Vec<u32> = p.shared.iter().map(|&(_, b)| b as u32).collect();
        let (ta, tb) = (Tensor::new(sa.as_slice(), &dev)?, Tensor::new(sb.as_slice(), &dev)?);
        let inv = 1.0 / temperature;
        let ab = za.index_select(&ta, 0)?.matmul(&zb.t()?)?.affine(inv, 0.0)?;
        let ba = zb.index_select(&tb, 0)?.matmul(&za.t()?)?.affine(inv, 0.0)?;
        let l = (candle_nn::loss::cross_entropy(&ab, &tb)? + candle_nn::loss::cross_entropy(&ba, &ta)?)?.affine(0.5, 0.0)?;
        total = Some(match total {
            Some(t) => (t + l)?,
            None => l,
        });
    }
    let t = total.ok_or_else(|| EncoderError::Option { name: "pairs", message: "no pair in the step".into() })?;
    Ok(t.affine(1.0 / sel.len() as f64, 0.0)?)
}

/// Rank-1 and the median same / nearest-other distances of unit embeddings over `pairs`.
pub fn identity_statistics(model: &Autoencoder, data: &IdentitySet, pairs: &[&FramePair]) -> Result<(f64, f64, f64)> {
    let mut cache: HashMap<usize, Vec<f32>> = HashMap::new();
    let d = model.config().dim;
    let mut need: Vec<usize> = pairs.iter().flat_map(|p| data.frames[p.a].rows.iter().chain(&data.frames[p.b].rows).copied()).collect();
    need.sort_unstable();
    need.dedup();
    for chunk in need.chunks(64) {
        let z = unit_rows(&model.encode(&batch_tensor(data, chunk)?)?)?.flatten_all()?.to_vec1::<f32>()?;
        for (k, &r) in chunk.iter().enumerate() {
            cache.insert(r, z[k * d..(k + 1) * d].to_vec());
        }
    }
    let l2 = |a: &[f32], b: &[f32]| a.iter().zip(b).map(|(x, y)| ((x - y) as f64).powi(2)).sum::<f64>().sqrt();
    let (mut same, mut other, mut hits) = (Vec::new(), Vec::new(), 0usize);
    for p in pairs {
        let (fa, fb) = (&data.frames[p.a], &data.frames[p.b]);
        for &(i, j) in &p.shared {
            let ea = &cache[&fa.rows[i]];
            let ds = l2(ea, &cache[&fb.rows[j]]);
            let t = fa.tracks[i];
            let dn = (0..fb.rows.len())
                .filter(|&k| k != j && (t.is_none() || fb.tracks[k] != t))
                .map(|k| l2(ea, &cache[&fb.rows[k]]))
                .fold(f64::INFINITY, f64::min);
            if ds < dn {
                hits += 1;
            }
            same.push(ds);
            if dn.is_finite() {
                other.push(dn);
            }
        }
    }
    let med = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
    };
    Ok((hits as f64 / same.len().max(1) as f64, med(&mut same), med(&mut other)))
}

/// The fusion weight rule of the module doc.
pub fn fusion_weight(descriptor_l2: f64, same_l2: f64, other_l2: f64) -> Option<f32> {
    let g = (same_l2 * other_l2).sqrt();
    (descriptor_l2.is_finite() && g.is_finite() && g > 0.0).then(|| (descriptor_l2 / g).clamp(0.05, 4.0) as f32)
}

/// Trains a new encoder (initialised with `opts.seed`) on `data` with the identity objective.
pub fn train_identity(data: &IdentitySet, opts: &IdentityOptions) -> Result<(Autoencoder, IdentityReport)> {
    if opts.model.input != data.variant {
        return Err(EncoderError::Option {
            name: "input",
            message: format!("model input {} but the data was prepared for {}", opts.model.input.name(), data.variant.name()),
        });
    }
    if opts.steps == 0 || opts.pairs_per_step == 0 {
        return Err(EncoderError::Option { name: "steps", message: "steps and pairs per step must be at least 1".into() });
    }
    if !(opts.lr > 0.0 && opts.lr.is_finite() && opts.temperature > 0.0 && opts.temperature.is_finite()) {
        return Err(EncoderError::Option { name: "lr", message: "lr and temperature must be positive and finite".into() });
    }
    let t0 = Instant::now();
    let model = Autoencoder::new(opts.model, opts.seed)?;
    let params = ParamsAdamW { lr: opts.lr, beta1: 0.9, beta2: 0.999, eps: 1e-8, weight_decay: 0.0 };
    let mut adam = AdamW::new(model.encoder_vars(), params)?;
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed ^ 0x4944_454E);
    let pb = ksi_core::progress::bar(opts.progress, opts.steps, "steps", "identity");
    let mut report = IdentityReport { instances: data.instances(), pairs: data.pairs.len(), ..IdentityReport::default() };
    let mut order: Vec<usize> = (0..data.pairs.len()).collect();
    let mut cursor = order.len();
    for step in 0..opts.steps {
        let mut sel = Vec::with_capacity(opts.pairs_per_step);
        while sel.len() < opts.pairs_per_step.min(data.pairs.len()) {
            if cursor >= order.len() {
                order.shuffle(&mut rng);
                cursor = 0;
            }
            sel.push(&data.pairs[order[cursor]]);
            cursor += 1;
        }
        let loss = pair_loss(&model, data, &sel, opts.temperature)?;
        adam.backward_step(&loss)?;
        let l = loss.to_dtype(DType::F32)?.to_scalar::<f32>()?;
        if !l.is_finite() {
            return Err(EncoderError::Diverged { step, loss: l });
        }
        report.step_losses.push(l);
        pb.inc(1);
        pb.set_message(format!("loss {l:.4}"));
    }
    pb.finish_and_clear();
    let mut eval: Vec<&FramePair> = data.pairs.iter().collect();
    if eval.len() > 256 {
        eval = eval.choose_multiple(&mut ChaCha8Rng::seed_from_u64(opts.seed ^ 0x4556_414C), 256).copied().collect();
    }
    let (rank1, s, o) = identity_statistics(&model, data, &eval)?;
    report.rank1 = rank1;
    report.same_l2_median = s;
    report.other_l2_median = o;
    report.fusion_weight = data.descriptor_match_l2_median.and_then(|m| fusion_weight(m, s, o));
    report.seconds = t0.elapsed().as_secs_f64();
    Ok((model, report))
}
