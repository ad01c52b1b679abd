//! The experiment loop: per session, frames are decoded, described (once per descriptor type),
//! their masks encoded (once per image) and enriched once per configuration, in windows of
//! `EvalOptions::window` frames processed in parallel; then each pair of the window is matched
//! and scored in parallel.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use indicatif::{ProgressBar, ProgressStyle};
use ksi_core::image_io::DepthImage;
use ksi_core::{Pose, Session};
use ksi_extract::{ExtractOptions, Extractor, FeatureKind, KsiFusion, LocalFeatures, enrich, plain_descriptors};
use ksi_features::{BinaryFeatures, Descriptors, Features};
use ksi_match::{match_binary, match_binary_two_pass, match_float, match_float_two_pass};
use ksi_semantic::{MaskEncoder, RandomProjectionEncoder, SemanticImage, SignCode};
use rayon::prelude::*;

use crate::config::{Descriptor, EncoderKind, EvalOptions, Ksi};
use crate::report::{EvalReport, MonthResult};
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

fn score_pair(ctx: &Ctx<'_>, s: &Session, a: &FrameData, b: &FrameData, pa: Option<&Pose>, pb: Option<&Pose>) -> Result<Vec<MatchCounts>> {
    let opts = ctx.opts;
    let geometry = match (a.depth.as_ref(), pa, pb) {
        (Some(d), Some(pa), Some(pb)) => {
            Some(PairGeometry { camera: s.camera(), depth_a: d, world_from_camera_a: pa, world_from_camera_b: pb })
        }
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
                            let size = (s.camera().width, s.camera().height);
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

fn month_label(s: &Session) -> String {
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

fn pair_count(n: usize, step: usize) -> usize {
    n.saturating_sub(step)
}

fn eval_session(ctx: &Ctx<'_>, s: &Session, pb: &ProgressBar) -> Result<MonthResult> {
    let opts = ctx.opts;
    let n = frames_used(s, opts);
    let step = opts.pair_step;
    if n <= step {
        bail!("{}: {n} frame(s) used, at least {} are needed to form a pair (step {step})", s.root().display(), step + 1);
    }
    let poses = s.read_poses().with_context(|| format!("{}: reading poses.tum", s.root().display()))?;
    let has_depth = s.meta.frames[..n].iter().any(|f| f.depth.is_some());
    let mut notes = Vec::new();
    let geometry_note = match (&poses, has_depth) {
        (Some(_), true) => None,
        (None, true) => Some("no poses.tum".to_string()),
        (Some(_), false) => Some("no depth images".to_string()),
        (None, false) => Some("no poses.tum and no depth images".to_string()),
    };
    if let Some(why) = &geometry_note {
        if opts.require_geometry {
            bail!("{}: precision (b) needs GT depth and poses, but the session has {why}", s.root().display());
        }
        notes.push(format!("precision (b) excluded: {why}"));
    }
    let wfc = |i: usize| poses.as_ref().map(|p| &p[i].world_from_camera);
    let mut totals = vec![MatchCounts::default(); opts.configs.len()];
    let mut unannotated = 0usize;
    // Frames are processed in windows; frames from the previous window that later pairs still
    // need (the last `step`) are carried over.
    let window = opts.window.max(step + 1);
    let mut carried: Vec<(usize, FrameData)> = Vec::new();
    let mut start = 0;
    while start < n {
        let end = (start + window).min(n);
        let fresh: Vec<(usize, FrameData)> =
            (start..end).into_par_iter().map(|i| load_frame(ctx, s, i).map(|f| (i, f))).collect::<Result<_>>()?;
        unannotated += fresh.iter().filter(|(_, f)| !f.annotated).count();
        let all: Vec<&(usize, FrameData)> = carried.iter().chain(fresh.iter()).collect();
        // Pairs (i, i + step) with i + step in this window.
        let pairs: Vec<(usize, usize)> = (0..all.len()).filter(|&k| all[k].0 >= start.max(step)).map(|k| (k - step, k)).collect();
        let scored: Vec<Vec<MatchCounts>> = pairs
            .par_iter()
            .map(|&(ka, kb)| {
                let ((ia, a), (ib, b)) = (all[ka], all[kb]);
                let r = score_pair(ctx, s, a, b, wfc(*ia), wfc(*ib)).with_context(|| format!("{}: pair {ia}-{ib}", s.root().display()));
                pb.inc(1);
                r
            })
            .collect::<Result<_>>()?;
        for per_config in scored {
            for (t, c) in totals.iter_mut().zip(&per_config) {
                t.add(c);
            }
        }
        let keep = all.len().saturating_sub(step);
        drop(all);
        let mut merged: Vec<(usize, FrameData)> = carried.into_iter().chain(fresh).collect();
        carried = merged.split_off(keep);
        start = end;
    }
    if unannotated > 0 {
        notes.push(format!("{unannotated} of {n} frames have no annotation file (all their keypoints count as background)"));
    }
    let pairs = pair_count(n, step);
    Ok(MonthResult {
        label: month_label(s),
        session: s.root().display().to_string(),
        frames: n,
        pairs,
        precision_available: geometry_note.is_none(),
        notes,
        counts: totals,
    })
}

/// Runs the matching experiment on `sessions` (one column group per session/month).
pub fn eval_matching(sessions: &[PathBuf], opts: &EvalOptions) -> Result<EvalReport> {
    if sessions.is_empty() {
        bail!("no sessions given");
    }
    if opts.configs.is_empty() {
        bail!("no configurations to evaluate");
    }
    if opts.pair_step == 0 {
        bail!("pair_step must be at least 1");
    }
    let opened: Vec<Session> =
        sessions.iter().map(|p| Session::open(p).with_context(|| format!("opening session {}", p.display()))).collect::<Result<_>>()?;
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
    let ctx = Ctx { opts, encoder, code, trained, float_features, binary_features, lightglue };
    let total: usize = opened.iter().map(|s| pair_count(frames_used(s, opts), opts.pair_step)).sum();
    let pb = if opts.progress { ProgressBar::new(total as u64) } else { ProgressBar::hidden() };
    pb.set_style(
        ProgressStyle::with_template("{msg:>10} [{bar:30}] {pos}/{len} pairs {elapsed_precise} eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    let mut months = Vec::with_capacity(opened.len());
    for s in &opened {
        pb.set_message(month_label(s));
        months.push(eval_session(&ctx, s, &pb)?);
    }
    pb.finish_and_clear();
    let mut report = EvalReport::new(opts, months);
    opts.pipeline.relabel(&mut report);
    Ok(report)
}

/// Runs [`eval_matching`] with the default configurations (the paper's four rows) on at most
/// `frames_limit` frames per session (0 = all), writes `matching.md` and `matching.json` into
/// `out_dir` (atomically) when given, and returns the markdown.
pub fn eval_matching_cmd(sessions: &[PathBuf], out_dir: Option<&Path>, frames_limit: usize) -> Result<String> {
    let opts = EvalOptions { frames_limit, progress: true, ..EvalOptions::default() };
    eval_matching_cmd_with(sessions, out_dir, &opts)
}

/// [`eval_matching_cmd`] with explicit options.
pub fn eval_matching_cmd_with(sessions: &[PathBuf], out_dir: Option<&Path>, opts: &EvalOptions) -> Result<String> {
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
