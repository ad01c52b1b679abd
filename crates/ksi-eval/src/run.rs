//! The experiment loop. Takes sessions and the options (rows, pair rule); gives the reports.
//!
//! The pair rule ([`crate::pairing`]) gives the list of frame pairs; frames are then decoded,
//! described (once per descriptor type), their masks encoded (once per image) and enriched once
//! per configuration, at most `EvalOptions::window` new frames at a time in parallel, each frame
//! once for all the pairs (and baselines) that use it and dropped after its last pair; the pairs
//! whose frames are loaded are matched and scored in parallel.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use indicatif::ProgressBar;
use ksi_core::image_io::DepthImage;
use ksi_core::{Camera, Pose, Session};
use ksi_extract::{ExtractOptions, Extractor, FeatureKind, KsiFusion, LocalFeatures, enrich, plain_descriptors};
use ksi_features::{BinaryFeatures, Descriptors, Features};
use ksi_match::{match_binary, match_binary_two_pass, match_float, match_float_two_pass};
use ksi_semantic::{MaskEncoder, RandomProjectionEncoder, SemanticImage, SignCode};
use rayon::prelude::*;

use crate::config::{Descriptor, EncoderKind, EvalOptions, Ksi};
use crate::pairing::{PairRule, baseline_pairs, cross_pairs};
use crate::report::{BaselineReport, EvalReport, MonthResult};
use crate::score::{MatchCounts, PairGeometry, Side, score_matches};

/// Which features the float rows use and which matcher every non-two-pass float row uses:
/// SIFT and MNN by default (the paper's rows), or a learned ONNX extractor
/// (`--features aliked --extractor-model m.onnx`) and LightGlue (`--matcher lightglue
/// --matcher-model lg.onnx`). Row names then say which.
#[derive(Debug, Clone, PartialEq)]
pub struct Pipeline {
    /// Float features: `Sift` or a learned kind.
    pub float_features: FeatureKind,
    /// The learned extractor's model.
    pub extractor_model: Option<PathBuf>,
    /// Matcher of the float rows.
    pub matcher: ksi_extract::MatcherKind,
    /// The LightGlue model.
    pub matcher_model: Option<PathBuf>,
}

impl Default for Pipeline {
    fn default() -> Self {
        Self { float_features: FeatureKind::Sift, extractor_model: None, matcher: ksi_extract::MatcherKind::Mnn, matcher_model: None }
    }
}

impl Pipeline {
    /// Renames the float rows of a report after the features and matcher in use.
    fn relabel(&self, report: &mut EvalReport) {
        let features = self.float_features.name().to_uppercase();
        let lightglue = self.matcher == ksi_extract::MatcherKind::Lightglue;
        for row in report.configs.iter_mut().filter(|r| r.descriptor == Descriptor::Sift.label()) {
            if self.float_features != FeatureKind::Sift {
                row.name = row.name.replacen("SIFT", &features, 1);
                row.descriptor = features.clone();
            }
            if lightglue && !row.matcher.contains("2-pass") {
                row.name = row.name.replacen("MNN", "LightGlue", 1);
                row.matcher = "LightGlue (ONNX)".into();
            }
        }
    }
}

/// Descriptors of one frame for one configuration.
enum Desc {
    /// The frame's plain descriptors of the configuration's kind.
    Base,
    /// KSI-enriched descriptors.
    Enriched(Descriptors),
}

/// Everything a pair needs from one frame.
struct FrameData {
    sift: Option<Features>,
    orb: Option<BinaryFeatures>,
    sift_instance: Vec<Option<u32>>,
    orb_instance: Vec<Option<u32>>,
    tracks: Vec<Option<u64>>,
    depth: Option<DepthImage>,
    descs: Vec<Desc>,
    annotated: bool,
}

impl FrameData {
    fn side(&self, d: Descriptor) -> Side<'_> {
        match d {
            Descriptor::Sift => {
                Side { keypoints: self.sift.as_ref().map_or(&[], |f| &f.keypoints), instance: &self.sift_instance, tracks: &self.tracks }
            }
            Descriptor::Orb => {
                Side { keypoints: self.orb.as_ref().map_or(&[], |f| &f.keypoints), instance: &self.orb_instance, tracks: &self.tracks }
            }
        }
    }

    /// Descriptor buffer and row width of configuration `c`.
    fn float(&self, c: usize) -> (&[f32], usize) {
        match &self.descs[c] {
            Desc::Enriched(d) if d.as_f32().is_some() => (d.as_f32().unwrap_or_default(), d.dim()),
            _ => self.sift.as_ref().map_or((&[][..], 128), |f| (&f.descriptors[..], f.dim)),
        }
    }
    fn binary(&self, c: usize) -> (&[u8], usize) {
        match &self.descs[c] {
            Desc::Enriched(d) if d.as_u8().is_some() => (d.as_u8().unwrap_or_default(), d.dim()),
            _ => self.orb.as_ref().map_or((&[][..], 32), |f| (&f.descriptors[..], f.bytes)),
        }
    }
}

/// Shared, built-once state of a run.
struct Ctx<'a> {
    opts: &'a EvalOptions,
    encoder: RandomProjectionEncoder,
    code: SignCode,
    /// The trained encoder and its sign code, when a row uses it.
    trained: Option<(&'a dyn MaskEncoder, SignCode)>,
    /// The float-descriptor rows' extractor (SIFT, or a learned one), when a row needs it.
    float_features: Option<Extractor>,
    /// The binary rows' extractor (ORB), when a row needs it.
    binary_features: Option<Extractor>,
    /// LightGlue for the float rows matched in one pass.
    lightglue: Option<ksi_extract::Matcher>,
}

fn load_frame(ctx: &Ctx<'_>, s: &Session, i: usize) -> Result<FrameData> {
    let opts = ctx.opts;
    let name = || format!("{}: frame {i} ({})", s.root().display(), s.meta.frames[i].image);
    let rgb = s.read_image(i).with_context(name)?;
    let ann = s.read_annotations(i).with_context(name)?;
    // Each mask is decoded once and encoded once per encoder in use.
    let (sem, sem_trained) = match &ann {
        Some(a) => {
            let mut encoders: Vec<&dyn MaskEncoder> = vec![&ctx.encoder];
            if let Some((t, _)) = &ctx.trained {
                encoders.push(*t);
            }
            let (mut images, _) = SemanticImage::from_annotations_multi(a, &opts.classes, opts.overlap, &encoders).with_context(name)?;
            let trained = if images.len() > 1 { images.pop() } else { None };
            (images.pop(), trained)
        }
        None => (None, None),
    };
    let depth = s.read_depth(i).with_context(name)?;
    // Raw descriptors are kept for enrichment (so that the KN switch means what it says); the
    // plain baseline matches unit descriptors, like the enriched ones (ratio test and MNN are
    // unchanged by a common scale; this only removes per-keypoint norm differences).
    let local = |ex: &Option<Extractor>| -> Result<Option<LocalFeatures>> {
        Ok(match ex {
            Some(e) => Some(e.local(&rgb, &name())?),
            None => None,
        })
    };
    let sift_raw = local(&ctx.float_features)?;
    let sift = sift_raw.as_ref().map(|f| Features {
        keypoints: f.keypoints.clone(),
        descriptors: plain_descriptors(&f.raw).as_f32().unwrap_or_default().to_vec(),
        dim: f.raw.dim(),
    });
    let orb_raw = local(&ctx.binary_features)?;
    let orb = orb_raw.as_ref().map(|f| BinaryFeatures {
        keypoints: f.keypoints.clone(),
        octaves: Vec::new(),
        descriptors: f.raw.as_u8().unwrap_or_default().to_vec(),
        bytes: f.raw.dim(),
    });
    let assign = |kps: &[ksi_features::Keypoint]| match &sem {
        Some(se) => se.assign(kps, &opts.assign),
        None => vec![None; kps.len()],
    };
    let sift_instance = sift.as_ref().map_or(Vec::new(), |f| assign(&f.keypoints));
    let orb_instance = orb.as_ref().map_or(Vec::new(), |f| assign(&f.keypoints));
    let tracks = sem.as_ref().map_or(Vec::new(), |se| se.instances.iter().map(|x| x.track_id).collect());
    let mut descs = Vec::with_capacity(opts.configs.len());
    for c in &opts.configs {
        let (sem_c, code_c, dim_c) = match c.encoder {
            EncoderKind::RandomProjection => (&sem, &ctx.code, ctx.encoder_dim()),
            EncoderKind::Trained if c.uses_ksi() => {
                let (t, code) = ctx.trained.as_ref().context("internal: trained encoder missing")?;
                (&sem_trained, code, t.dim())
            }
            EncoderKind::Trained => (&sem, &ctx.code, ctx.encoder_dim()),
        };
        let d = match (c.ksi, sem_c) {
            (Ksi::Off, _) => Desc::Base,
            (Ksi::Float(eo), se) => {
                let f = sift_raw.as_ref().context("internal: float features missing")?;
                let (emb, emb_dim) = se.as_ref().map_or((&[][..], dim_c), |se| (&se.embeddings[..], se.dim));
                Desc::Enriched(enrich(&f.raw, &sift_instance, emb, emb_dim, KsiFusion::Float(eo), &name())?)
            }
            (Ksi::Binary(fusion), se) => {
                let f = orb_raw.as_ref().context("internal: ORB features missing")?;
                let emb = se.as_ref().map_or(&[][..], |se| &se.embeddings[..]);
                Desc::Enriched(enrich(&f.raw, &orb_instance, emb, dim_c, KsiFusion::Binary(code_c, fusion), &name())?)
            }
        };
        descs.push(d);
    }
    Ok(FrameData { sift, orb, sift_instance, orb_instance, tracks, depth, descs, annotated: ann.is_some() })
}

impl Ctx<'_> {
    fn encoder_dim(&self) -> usize {
        self.encoder.config().dim
    }
}

fn score_pair(
    ctx: &Ctx<'_>,
    camera: &Camera,
    a: &FrameData,
    b: &FrameData,
    pa: Option<&Pose>,
    pb: Option<&Pose>,
) -> Result<Vec<MatchCounts>> {
    let opts = ctx.opts;
    let geometry = match (a.depth.as_ref(), pa, pb) {
        (Some(d), Some(pa), Some(pb)) => Some(PairGeometry { camera, depth_a: d, world_from_camera_a: pa, world_from_camera_b: pb }),
        _ => None,
    };
    opts.configs
        .iter()
        .enumerate()
        .map(|(c, spec)| {
            let flags = |f: &FrameData| -> Vec<bool> {
                let inst = match spec.descriptor {
                    Descriptor::Sift => &f.sift_instance,
                    Descriptor::Orb => &f.orb_instance,
                };
                inst.iter().map(Option::is_some).collect()
            };
            let m = match spec.descriptor {
                Descriptor::Sift => {
                    let ((qa, da), (tb, db)) = (a.float(c), b.float(c));
                    if da != db {
                        bail!("configuration {}: descriptor widths {da} and {db} differ", spec.name());
                    }
                    match (&ctx.lightglue, a.sift.as_ref(), b.sift.as_ref()) {
                        _ if spec.two_pass => match_float_two_pass(qa, tb, da, &flags(a), &flags(b), &opts.matching)?,
                        (Some(lg), Some(fa), Some(fb)) => {
                            let (xa, xb) = (Descriptors::float(da, qa.to_vec())?, Descriptors::float(db, tb.to_vec())?);
                            let size = (camera.width, camera.height);
                            lg.match_pair(
                                ksi_extract::MatchSide { keypoints: &fa.keypoints, descriptors: &xa, size },
                                ksi_extract::MatchSide { keypoints: &fb.keypoints, descriptors: &xb, size },
                                spec.name().as_str(),
                            )?
                        }
                        _ => match_float(qa, tb, da, &opts.matching)?,
                    }
                }
                Descriptor::Orb => {
                    let ((qa, da), (tb, db)) = (a.binary(c), b.binary(c));
                    if da != db {
                        bail!("configuration {}: descriptor widths {da} and {db} differ", spec.name());
                    }
                    if spec.two_pass {
                        match_binary_two_pass(qa, tb, da, &flags(a), &flags(b), &opts.matching)?
                    } else {
                        match_binary(qa, tb, da, &opts.matching)?
                    }
                }
            };
            let (sa, sb) = (a.side(spec.descriptor), b.side(spec.descriptor));
            Ok(score_matches(&sa, &sb, &m.pairs, geometry.as_ref(), opts.reprojection_threshold_px))
        })
        .collect()
}

pub(crate) fn month_label(s: &Session) -> String {
    match &s.meta.month {
        Some(m) if !m.is_empty() => {
            let mut c = m.chars();
            c.next().map(|f| f.to_uppercase().collect::<String>() + c.as_str()).unwrap_or_default()
        }
        _ => s.meta.name.clone(),
    }
}

fn frames_used(s: &Session, opts: &EvalOptions) -> usize {
    if opts.frames_limit > 0 { s.len().min(opts.frames_limit) } else { s.len() }
}

/// A frame of one of the opened sessions: (session index, frame index).
type FrameRef = (usize, usize);

/// One pair to score: `a` is the first frame (its depth lifts the keypoints for (b), its
/// keypoints define the denominators), counted in table `group`, column `column`.
#[derive(Debug, Clone, Copy)]
struct Job {
    group: usize,
    column: usize,
    a: FrameRef,
    b: FrameRef,
}

/// One column of the tables: the session of the pairs' first frames and, across months, of
/// their second frames.
struct Column {
    session: usize,
    other: Option<usize>,
}

/// The sessions opened with their GT poses.
struct Opened {
    sessions: Vec<Session>,
    poses: Vec<Option<Vec<ksi_core::StampedPose>>>,
}

impl Opened {
    fn pose(&self, f: FrameRef) -> Option<&Pose> {
        self.poses[f.0].as_ref().and_then(|p| p.get(f.1)).map(|p| &p.world_from_camera)
    }
    /// GT poses of the first `n` frames of session `s`, or a clear error.
    fn require_poses(&self, s: usize, n: usize, why: &str) -> Result<Vec<Pose>> {
        let root = self.sessions[s].root().display();
        let p = self.poses[s].as_ref().with_context(|| format!("{root}: no poses.tum: {why} needs the GT poses"))?;
        if p.len() < n {
            bail!("{root}: poses.tum has {} poses for {n} frames", p.len());
        }
        Ok(p[..n].iter().map(|p| p.world_from_camera).collect())
    }
}

/// Scores every job; frames are loaded once (in parallel, at most `window` new frames per
/// round) and dropped after their last job. Returns `[group][column][config]` counts and the
/// number of loaded frames without annotations per session.
fn run_jobs(
    ctx: &Ctx<'_>,
    o: &Opened,
    jobs: &[Job],
    groups: usize,
    columns: usize,
    pb: &ProgressBar,
) -> Result<(Vec<Vec<Vec<MatchCounts>>>, Vec<usize>)> {
    let nc = ctx.opts.configs.len();
    let mut totals = vec![vec![vec![MatchCounts::default(); nc]; columns]; groups];
    let mut unannotated = vec![0usize; o.sessions.len()];
    let mut last_use: HashMap<FrameRef, usize> = HashMap::new();
    for (k, j) in jobs.iter().enumerate() {
        last_use.insert(j.a, k);
        last_use.insert(j.b, k);
    }
    let window = ctx.opts.window.max(2);
    let mut cache: HashMap<FrameRef, FrameData> = HashMap::new();
    let mut k = 0;
    while k < jobs.len() {
        pb.set_message(month_label(&o.sessions[jobs[k].a.0]));
        // The next jobs whose missing frames fit in one window (at least one job).
        let mut fresh: Vec<FrameRef> = Vec::new();
        let mut end = k;
        while end < jobs.len() {
            let mut add: Vec<FrameRef> = Vec::new();
            for f in [jobs[end].a, jobs[end].b] {
                if !cache.contains_key(&f) && !fresh.contains(&f) && !add.contains(&f) {
                    add.push(f);
                }
            }
            if end > k && fresh.len() + add.len() > window {
                break;
            }
            fresh.extend(add);
            end += 1;
        }
        let loaded: Vec<(FrameRef, FrameData)> =
            fresh.par_iter().map(|&(s, i)| load_frame(ctx, &o.sessions[s], i).map(|f| ((s, i), f))).collect::<Result<_>>()?;
        for (f, d) in loaded {
            unannotated[f.0] += usize::from(!d.annotated);
            cache.insert(f, d);
        }
        let scored: Vec<Vec<MatchCounts>> = jobs[k..end]
            .par_iter()
            .map(|j| {
                let (a, b) = (&cache[&j.a], &cache[&j.b]);
                let (sa, sb) = (&o.sessions[j.a.0], &o.sessions[j.b.0]);
                let r = score_pair(ctx, sa.camera(), a, b, o.pose(j.a), o.pose(j.b)).with_context(|| {
                    if j.a.0 == j.b.0 {
                        format!("{}: pair {}-{}", sa.root().display(), j.a.1, j.b.1)
                    } else {
                        format!("pair {} frame {} - {} frame {}", sa.root().display(), j.a.1, sb.root().display(), j.b.1)
                    }
                });
                pb.inc(1);
                r
            })
            .collect::<Result<_>>()?;
        for (j, per_config) in jobs[k..end].iter().zip(scored) {
            for (t, c) in totals[j.group][j.column].iter_mut().zip(&per_config) {
                t.add(c);
            }
        }
        cache.retain(|f, _| last_use.get(f).is_some_and(|&l| l >= end));
        k = end;
    }
    Ok((totals, unannotated))
}

/// Why (b) cannot be computed for a column, if it cannot.
fn geometry_note(o: &Opened, col: &Column, n: &[usize]) -> Option<String> {
    let s = &o.sessions[col.session];
    let has_depth = s.meta.frames[..n[col.session]].iter().any(|f| f.depth.is_some());
    let has_poses = o.poses[col.session].is_some() && col.other.is_none_or(|r| o.poses[r].is_some());
    match (has_poses, has_depth) {
        (true, true) => None,
        (false, true) => Some("no poses.tum".to_string()),
        (true, false) => Some("no depth images".to_string()),
        (false, false) => Some("no poses.tum and no depth images".to_string()),
    }
}

/// Shared setup of a run: checks, sessions, encoders.
fn setup<'a>(sessions: &[PathBuf], opts: &'a EvalOptions) -> Result<(Ctx<'a>, Opened)> {
    if sessions.is_empty() {
        bail!("no sessions given");
    }
    if opts.configs.is_empty() {
        bail!("no configurations to evaluate");
    }
    match &opts.pairing {
        PairRule::Step(0) => bail!("pair_step must be at least 1"),
        PairRule::Baselines(r) if r.baselines_m.is_empty() || r.baselines_m.iter().any(|b| !(b.is_finite() && *b > 0.0)) => {
            bail!("baselines must be positive distances in metres, got {:?}", r.baselines_m)
        }
        _ => {}
    }
    let opened: Vec<Session> =
        sessions.iter().map(|p| Session::open(p).with_context(|| format!("opening session {}", p.display()))).collect::<Result<_>>()?;
    let poses = opened
        .iter()
        .map(|s| s.read_poses().with_context(|| format!("{}: reading poses.tum", s.root().display())))
        .collect::<Result<Vec<_>>>()?;
    let need_sift = opts.configs.iter().any(|c| c.descriptor == Descriptor::Sift);
    let need_orb = opts.configs.iter().any(|c| c.descriptor == Descriptor::Orb);
    // One extractor per descriptor kind, without KSI: the rows enrich with their own encoders.
    let extractor = |kind: FeatureKind| -> Result<Extractor> {
        let eo = ExtractOptions { sift: opts.sift, orb: opts.orb, ..ExtractOptions::new(kind, opts.sift.max_keypoints) }
            .with_ksi(false)
            .with_model(opts.pipeline.extractor_model.clone());
        Ok(Extractor::new(eo)?)
    };
    let float_features = if need_sift { Some(extractor(opts.pipeline.float_features)?) } else { None };
    let lightglue = match opts.pipeline.matcher {
        ksi_extract::MatcherKind::Mnn => None,
        kind => Some(ksi_extract::Matcher::new(kind, opts.matching, opts.pipeline.matcher_model.as_deref())?),
    };
    let binary_features = if need_orb { Some(extractor(FeatureKind::Orb)?) } else { None };
    // Additive fusion needs embeddings as wide as the float descriptors (128 for SIFT, the
    // model's width for learned features); the ORB sign code takes the same embeddings.
    let mut enc_cfg = opts.encoder;
    if let Some(f) = &float_features {
        enc_cfg.dim = f.descriptor_dim();
    }
    let encoder = RandomProjectionEncoder::new(enc_cfg).context("building the mask encoder")?;
    let code_bits = opts.orb_code_bits();
    let code = SignCode::new(enc_cfg.dim, code_bits, opts.sign_code_seed).context("building the sign code")?;
    let trained = if opts.configs.iter().any(|c| c.uses_trained()) {
        let t =
            opts.trained_encoder.as_ref().context("rows with the trained encoder (AE) need EvalOptions::trained_encoder (--encoder)")?;
        let t: &dyn MaskEncoder = t.0.as_ref();
        let code = SignCode::new(t.dim(), code_bits, opts.sign_code_seed).context("building the sign code of the trained encoder")?;
        Some((t, code))
    } else {
        None
    };
    Ok((Ctx { opts, encoder, code, trained, float_features, binary_features, lightglue }, Opened { sessions: opened, poses }))
}

/// The pairs of the run's rule: jobs, table groups (one per baseline, else one) and columns.
#[allow(clippy::needless_range_loop)] // `s` indexes the sessions, their frame counts and poses
fn plan(o: &Opened, opts: &EvalOptions, n: &[usize]) -> Result<(Vec<Job>, usize, Vec<Column>)> {
    let mut jobs = Vec::new();
    match &opts.pairing {
        PairRule::Step(step) => {
            let step = *step;
            for (s, sess) in o.sessions.iter().enumerate() {
                if n[s] <= step {
                    bail!(
                        "{}: {} frame(s) used, at least {} are needed to form a pair (step {step})",
                        sess.root().display(),
                        n[s],
                        step + 1
                    );
                }
                jobs.extend((0..n[s] - step).map(|i| Job { group: 0, column: s, a: (s, i), b: (s, i + step) }));
            }
            Ok((jobs, 1, (0..o.sessions.len()).map(|s| Column { session: s, other: None }).collect()))
        }
        PairRule::Baselines(rule) => {
            for s in 0..o.sessions.len() {
                let poses = o.require_poses(s, n[s], "pairing by baseline")?;
                // Sorted by first frame across baselines, so that frames are shared while loaded.
                let mut per: Vec<Job> = Vec::new();
                for (g, &b) in rule.baselines_m.iter().enumerate() {
                    per.extend(baseline_pairs(&poses, b, rule.tolerance_m, rule.max_angle_deg).into_iter().map(|(i, j)| Job {
                        group: g,
                        column: s,
                        a: (s, i),
                        b: (s, j),
                    }));
                }
                per.sort_by_key(|j| (j.a.1, j.b.1, j.group));
                jobs.extend(per);
            }
            Ok((jobs, rule.baselines_m.len(), (0..o.sessions.len()).map(|s| Column { session: s, other: None }).collect()))
        }
        PairRule::CrossMonth(rule) => {
            let reference = reference_session(o)?;
            let ref_poses = o.require_poses(reference, n[reference], "pairing across months")?;
            let mut columns = Vec::new();
            for s in (0..o.sessions.len()).filter(|&s| s != reference) {
                let poses = o.require_poses(s, n[s], "pairing across months")?;
                let column = columns.len();
                jobs.extend(cross_pairs(&poses, &ref_poses, rule).into_iter().map(|(q, r)| Job {
                    group: 0,
                    column,
                    a: (s, q),
                    b: (reference, r),
                }));
                columns.push(Column { session: s, other: Some(reference) });
            }
            if columns.is_empty() {
                bail!("--cross-month needs at least one session besides the reference month (March)");
            }
            Ok((jobs, 1, columns))
        }
    }
}

/// The reference session across months: the one whose month is March, else an error.
fn reference_session(o: &Opened) -> Result<usize> {
    o.sessions.iter().position(|s| s.meta.month.as_deref().is_some_and(|m| m.eq_ignore_ascii_case("march"))).with_context(|| {
        let given: Vec<String> = o.sessions.iter().map(|s| format!("{} ({})", s.root().display(), month_label(s))).collect();
        format!("pairing across months needs a March session (session.json `month`); given: {}", given.join(", "))
    })
}

/// Runs the experiment's pairs and gives one report per group (baseline), in order.
fn eval_groups(sessions: &[PathBuf], opts: &EvalOptions) -> Result<Vec<EvalReport>> {
    let (ctx, o) = setup(sessions, opts)?;
    let n: Vec<usize> = o.sessions.iter().map(|s| frames_used(s, opts)).collect();
    let (jobs, groups, columns) = plan(&o, opts, &n)?;
    let notes_geo: Vec<Option<String>> = columns.iter().map(|c| geometry_note(&o, c, &n)).collect();
    for (c, why) in columns.iter().zip(&notes_geo) {
        if let (Some(why), true) = (why, opts.require_geometry) {
            bail!("{}: precision (b) needs GT depth and poses, but the session has {why}", o.sessions[c.session].root().display());
        }
    }
    let pb = if opts.progress { ProgressBar::new(jobs.len() as u64) } else { ProgressBar::hidden() };
    pb.set_style(ksi_core::progress::style("pairs"));
    let (totals, unannotated) = run_jobs(&ctx, &o, &jobs, groups, columns.len(), &pb)?;
    pb.finish_and_clear();
    let mut reports = Vec::with_capacity(groups);
    for (g, per_column) in totals.into_iter().enumerate() {
        let months = columns
            .iter()
            .zip(per_column)
            .zip(&notes_geo)
            .enumerate()
            .map(|(ci, ((col, counts), geo))| {
                let s = &o.sessions[col.session];
                let mut notes = Vec::new();
                if let Some(why) = geo {
                    notes.push(format!("precision (b) excluded: {why}"));
                }
                let pairs = jobs.iter().filter(|j| j.group == g && j.column == ci).count();
                if !matches!(opts.pairing, PairRule::Step(_)) {
                    let firsts = n[col.session];
                    notes.push(format!("{pairs} of {firsts} frames found a partner under the pair rule"));
                }
                if unannotated[col.session] > 0 {
                    notes.push(format!(
                        "{} of {} frames have no annotation file (all their keypoints count as background)",
                        unannotated[col.session], n[col.session]
                    ));
                }
                let label = match col.other {
                    Some(r) => format!("{} vs {}", month_label(s), month_label(&o.sessions[r])),
                    None => month_label(s),
                };
                MonthResult {
                    label,
                    session: s.root().display().to_string(),
                    frames: n[col.session],
                    pairs,
                    precision_available: geo.is_none(),
                    notes,
                    counts,
                }
            })
            .collect();
        let baseline = match &opts.pairing {
            PairRule::Baselines(r) => Some(r.baselines_m[g]),
            _ => None,
        };
        let mut report = EvalReport::new(opts, months, baseline);
        opts.pipeline.relabel(&mut report);
        reports.push(report);
    }
    Ok(reports)
}

/// Runs the matching experiment on `sessions` (one column group per session/month) with the
/// pair rule of `opts` (consecutive frames by default, or across months); for baselines, see
/// [`eval_baselines`].
pub fn eval_matching(sessions: &[PathBuf], opts: &EvalOptions) -> Result<EvalReport> {
    if matches!(opts.pairing, PairRule::Baselines(_)) {
        bail!("pairing by baselines gives one table per baseline: use eval_baselines");
    }
    eval_groups(sessions, opts)?.pop().context("internal: no report")
}

/// Runs the matching experiment once per baseline of `opts.pairing` (which must be
/// [`PairRule::Baselines`]); every frame is described once for all baselines.
pub fn eval_baselines(sessions: &[PathBuf], opts: &EvalOptions) -> Result<BaselineReport> {
    let PairRule::Baselines(rule) = &opts.pairing else {
        bail!("eval_baselines needs PairRule::Baselines");
    };
    let reports = eval_groups(sessions, opts)?;
    Ok(BaselineReport { rule: rule.clone(), reports })
}

/// Runs [`eval_matching`] with the default configurations (the paper's four rows) on at most
/// `frames_limit` frames per session (0 = all), writes `matching.md` and `matching.json` into
/// `out_dir` (atomically) when given, and returns the markdown.
pub fn eval_matching_cmd(sessions: &[PathBuf], out_dir: Option<&Path>, frames_limit: usize) -> Result<String> {
    let opts = EvalOptions { frames_limit, progress: true, ..EvalOptions::default() };
    eval_matching_cmd_with(sessions, out_dir, &opts)
}

/// [`eval_matching_cmd`] with explicit options. With baselines, writes `matching.md`,
/// `matching.json` and the curve `matching-baselines.png`.
pub fn eval_matching_cmd_with(sessions: &[PathBuf], out_dir: Option<&Path>, opts: &EvalOptions) -> Result<String> {
    if matches!(opts.pairing, PairRule::Baselines(_)) {
        let report = eval_baselines(sessions, opts)?;
        let md = report.to_markdown();
        if let Some(dir) = out_dir {
            report.write(dir)?;
        }
        return Ok(md);
    }
    let report = eval_matching(sessions, opts)?;
    let md = report.to_markdown();
    if let Some(dir) = out_dir {
        report.write(dir)?;
    }
    Ok(md)
}

impl EvalOptions {
    /// Sign-code length for binary enrichment: the ORB descriptor length (256 bits).
    fn orb_code_bits(&self) -> usize {
        256
    }
}
