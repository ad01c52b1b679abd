//! Relative-pose evaluation (`ksi eval pose`): visual odometry from consecutive frames, with and
//! without KSI, scored against the GT trajectory as the paper did.
//!
//! Takes session folders (one per month) with `poses.tum` (GT) and, for the KSI rows, instance
//! annotations; gives a [`PoseReport`] and, with an output folder, one TUM trajectory per
//! configuration and month plus `pose.md` / `pose.json`.
//!
//! Per pair of consecutive frames `(i, i + 1)`: features (SIFT or ORB, the options of
//! [`EvalOptions`]), optionally KSI-enriched exactly as in the matching experiment (same
//! random-projection encoder with [`crate::DEFAULT_SMOOTHING`], same enrichment and sign code),
//! mutual-nearest-neighbour matching with the ratio test, then [`ksi_geom::relative_pose`]
//! (5-point LO-RANSAC). The unit translation is scaled by the GT distance between the two frames
//! (as in the paper), and the motions are chained by SE(3) composition from the GT pose of the
//! first frame. A pair whose relative pose fails repeats the previous motion (constant velocity;
//! identity for the first pair) and is counted in `failed_pairs`.
//!
//! Metrics (evo's definitions, no alignment), in centimetres:
//! - RPE: `evo_rpe tum ref est -r trans_part -d 1 -u f`;
//! - APE: `evo_ape tum ref est -r trans_part`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use indicatif::ProgressBar;
use ksi_core::pose::StampedPose;
use ksi_core::{Pose, Session};
use ksi_extract::{ExtractOptions, Extractor, FeatureKind, KsiFusion, enrich, plain_descriptors};
use ksi_features::Keypoint;
use ksi_geom::{ErrorStats, RelPoseOptions};
use ksi_match::{match_binary, match_float};
use ksi_semantic::{RandomProjectionEncoder, SemanticImage, SignCode};
use nalgebra::Point2;
use rayon::prelude::*;
use serde::Serialize;

use crate::config::{ConfigSpec, Descriptor, EvalOptions, Ksi};

/// Options of [`eval_pose`].
#[derive(Debug, Clone)]
pub struct PoseOptions {
    /// Features, matching, KSI encoder and enrichment settings (shared with `ksi eval matching`);
    /// its `configs` are ignored (see `descriptor`, `with_ksi`, `without_ksi`).
    pub base: EvalOptions,
    /// Descriptor of every row.
    pub descriptor: Descriptor,
    /// Evaluate the KSI-enriched descriptors.
    pub with_ksi: bool,
    /// Evaluate the plain descriptors.
    pub without_ksi: bool,
    /// Use at most this many frames per session (0 = all).
    pub frames_limit: usize,
    /// Relative-pose estimator (threshold 1 px Sampson error by default).
    pub relpose: RelPoseOptions,
    /// Show a progress bar on stderr.
    pub progress: bool,
    /// Frames described at once (bounds memory; >= 2).
    pub window: usize,
}

impl Default for PoseOptions {
    fn default() -> Self {
        Self {
            base: EvalOptions::default(),
            descriptor: Descriptor::Sift,
            with_ksi: true,
            without_ksi: true,
            frames_limit: 0,
            relpose: RelPoseOptions::default(),
            progress: false,
            window: 16,
        }
    }
}

impl PoseOptions {
    /// The table rows: plain first, then KSI (the paper's enrichment for the descriptor).
    pub fn configs(&self) -> Vec<ConfigSpec> {
        let (plain, ksi) = match self.descriptor {
            Descriptor::Sift => (ConfigSpec::sift(), ConfigSpec::sift_ksi(ksi_semantic::EnrichOptions::default())),
            Descriptor::Orb => (ConfigSpec::orb(), ConfigSpec::orb_ksi(ksi_semantic::BinaryFusion::Xor)),
        };
        let mut v = Vec::new();
        if self.without_ksi {
            v.push(plain);
        }
        if self.with_ksi {
            v.push(ksi);
        }
        v
    }
}

/// Result of one configuration on one month.
#[derive(Debug, Clone, Serialize)]
pub struct PoseMonth {
    /// Month label (e.g. `March`).
    pub label: String,
    /// Session folder.
    pub session: String,
    /// Frames used.
    pub frames: usize,
    /// Consecutive pairs.
    pub pairs: usize,
    /// Pairs whose relative pose failed (motion repeated from the previous pair).
    pub failed_pairs: usize,
    /// RPE (translation part, delta 1 frame), centimetres.
    pub rpe_cm: ErrorStats,
    /// APE (translation part, no alignment), centimetres.
    pub ape_cm: ErrorStats,
    /// Median rotation error of the successful relative poses, degrees.
    pub median_rotation_err_deg: Option<f64>,
    /// Median translation-direction error of the successful relative poses, degrees.
    pub median_direction_err_deg: Option<f64>,
    /// Mean matches per pair.
    pub mean_matches: f64,
    /// Mean relative-pose inliers per successful pair.
    pub mean_inliers: f64,
    /// The estimated trajectory (TUM), when written.
    pub trajectory: Option<String>,
}

/// One configuration (table row).
#[derive(Debug, Clone, Serialize)]
pub struct PoseRow {
    /// Row name, e.g. `SIFT + MNN + KSI (...)`.
    pub config: String,
    /// Whether the row enriches descriptors.
    pub ksi: bool,
    /// Per month, in the order the sessions were given.
    pub months: Vec<PoseMonth>,
}

/// Settings echoed into the report.
#[derive(Debug, Clone, Serialize)]
pub struct PoseSettings {
    /// Descriptor label.
    pub descriptor: String,
    /// Frames limit (0 = all).
    pub frames_limit: usize,
    /// Lowe ratio.
    pub ratio: f32,
    /// Sampson threshold, pixels.
    pub max_epipolar_px: f64,
    /// RANSAC iteration cap.
    pub max_iters: usize,
    /// Minimum inliers of a relative pose.
    pub min_inliers: usize,
    /// Encoder blur radius.
    pub smoothing: usize,
}

/// Everything `ksi eval pose` measured.
#[derive(Debug, Clone, Serialize)]
pub struct PoseReport {
    /// Settings of the run.
    pub settings: PoseSettings,
    /// One row per configuration.
    pub rows: Vec<PoseRow>,
}

/// One frame's descriptors for every configuration.
struct Frame {
    keypoints: Vec<Keypoint>,
    /// Per configuration: descriptors and row width (floats or bytes).
    descs: Vec<FrameDesc>,
}

enum FrameDesc {
    Float(Vec<f32>, usize),
    Binary(Vec<u8>, usize),
}

struct Ctx<'a> {
    opts: &'a PoseOptions,
    configs: Vec<ConfigSpec>,
    encoder: RandomProjectionEncoder,
    code: SignCode,
    /// SIFT or ORB, without KSI (the rows enrich).
    features: Extractor,
}

/// Describes frame `i`: the same steps as the matching experiment's frame loader.
fn load_frame(ctx: &Ctx<'_>, s: &Session, i: usize) -> Result<Frame> {
    let opts = &ctx.opts.base;
    let name = || format!("{}: frame {i} ({})", s.root().display(), s.meta.frames[i].image);
    let rgb = s.read_image(i).with_context(name)?;
    let needs_sem = ctx.configs.iter().any(ConfigSpec::uses_ksi);
    let sem = match needs_sem.then(|| s.read_annotations(i)).transpose().with_context(name)?.flatten() {
        Some(a) => Some(SemanticImage::from_annotations(&a, &opts.classes, &ctx.encoder).with_context(name)?),
        None => None,
    };
    let raw = ctx.features.local(&rgb, &name())?;
    let instance = sem.as_ref().map_or_else(|| vec![None; raw.keypoints.len()], |se| se.assign(&raw.keypoints, &opts.assign));
    let (emb, emb_dim) = sem.as_ref().map_or((&[][..], opts.encoder.dim), |se| (&se.embeddings[..], se.dim));
    let mut descs = Vec::with_capacity(ctx.configs.len());
    for c in &ctx.configs {
        let d = match c.ksi {
            Ksi::Float(eo) => enrich(&raw.raw, &instance, emb, emb_dim, KsiFusion::Float(eo), &name())?,
            Ksi::Binary(fusion) => enrich(&raw.raw, &instance, emb, emb_dim, KsiFusion::Binary(&ctx.code, fusion), &name())?,
            // Plain rows match unit float descriptors, as in the matching experiment.
            Ksi::Off => plain_descriptors(&raw.raw),
        };
        descs.push(match (d.as_f32(), d.as_u8()) {
            (Some(v), _) => FrameDesc::Float(v.to_vec(), d.dim()),
            (_, Some(v)) => FrameDesc::Binary(v.to_vec(), d.dim()),
            _ => bail!("internal: descriptors of no kind"),
        });
    }
    let keypoints = raw.keypoints;
    Ok(Frame { keypoints, descs })
}

/// Outcome of one pair for one configuration.
#[derive(Debug, Clone, Copy)]
struct PairResult {
    matches: usize,
    /// `cam_i_from_cam_{i+1}` with unit translation, and the inlier count, when estimated.
    motion: Option<(Pose, usize)>,
}

fn estimate_pair(ctx: &Ctx<'_>, s: &Session, a: &Frame, b: &Frame, c: usize) -> Result<PairResult> {
    let m = match (&a.descs[c], &b.descs[c]) {
        (FrameDesc::Float(qa, da), FrameDesc::Float(tb, db)) if da == db => match_float(qa, tb, *da, &ctx.opts.base.matching)?,
        (FrameDesc::Binary(qa, da), FrameDesc::Binary(tb, db)) if da == db => match_binary(qa, tb, *da, &ctx.opts.base.matching)?,
        _ => bail!("configuration {}: descriptor kinds or widths of the two frames differ", ctx.configs[c].name()),
    };
    let pt = |k: &Keypoint| Point2::new(k.x as f64, k.y as f64);
    let px1: Vec<Point2<f64>> = m.pairs.iter().map(|&(i, _)| pt(&a.keypoints[i as usize])).collect();
    let px2: Vec<Point2<f64>> = m.pairs.iter().map(|&(_, j)| pt(&b.keypoints[j as usize])).collect();
    let cam = s.camera();
    let motion = match ksi_geom::relative_pose(cam, cam, &px1, &px2, &ctx.opts.relpose) {
        Ok(r) => Some((r.cam2_from_cam1.inverse(), r.num_inliers)),
        // Too few matches or inliers is an outcome to count, not an error of the run.
        Err(ksi_geom::GeomError::TooFewPoints { .. } | ksi_geom::GeomError::TooFewInliers { .. } | ksi_geom::GeomError::Degenerate(_)) => {
            None
        }
        Err(e) => return Err(e.into()),
    };
    Ok(PairResult { matches: m.pairs.len(), motion })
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

fn slug(c: &ConfigSpec) -> String {
    format!("{}{}", c.descriptor.label().to_lowercase(), if c.uses_ksi() { "_ksi" } else { "" })
}

/// All pairs of one session, every configuration: `[config][pair]`.
fn session_pairs(ctx: &Ctx<'_>, s: &Session, n: usize, pb: &ProgressBar) -> Result<Vec<Vec<PairResult>>> {
    let nc = ctx.configs.len();
    let mut out: Vec<Vec<PairResult>> = vec![Vec::with_capacity(n.saturating_sub(1)); nc];
    let window = ctx.opts.window.max(2);
    let mut carried: Option<(usize, Frame)> = None;
    let mut start = 0;
    while start < n {
        let end = (start + window).min(n);
        let fresh: Vec<(usize, Frame)> =
            (start..end).into_par_iter().map(|i| load_frame(ctx, s, i).map(|f| (i, f))).collect::<Result<_>>()?;
        let all: Vec<&(usize, Frame)> = carried.iter().chain(fresh.iter()).collect();
        let jobs: Vec<(usize, usize)> = (1..all.len()).flat_map(|k| (0..nc).map(move |c| (k, c))).collect();
        let results: Vec<PairResult> = jobs
            .par_iter()
            .map(|&(k, c)| {
                let ((ia, a), (ib, b)) = (all[k - 1], all[k]);
                let r = estimate_pair(ctx, s, a, b, c).with_context(|| format!("{}: pair {ia}-{ib}", s.root().display()));
                pb.inc(1);
                r
            })
            .collect::<Result<_>>()?;
        for (&(_, c), r) in jobs.iter().zip(results) {
            out[c].push(r);
        }
        drop(all);
        carried = fresh.into_iter().last();
        start = end;
    }
    Ok(out)
}

/// Runs the relative-pose evaluation on `sessions`; writes trajectories into `out_dir` when given
/// (`<month>_<descriptor>[_ksi].tum`, plus `<month>_gt.tum`, the reference used).
pub fn eval_pose(sessions: &[PathBuf], out_dir: Option<&Path>, opts: &PoseOptions) -> Result<PoseReport> {
    if sessions.is_empty() {
        bail!("no sessions given");
    }
    let configs = opts.configs();
    if configs.is_empty() {
        bail!("nothing to evaluate: both --ksi and --no-ksi rows are switched off");
    }
    let opened: Vec<Session> =
        sessions.iter().map(|p| Session::open(p).with_context(|| format!("opening session {}", p.display()))).collect::<Result<_>>()?;
    let encoder = RandomProjectionEncoder::new(opts.base.encoder).context("building the mask encoder")?;
    let code = SignCode::new(opts.base.encoder.dim, 256, opts.base.sign_code_seed).context("building the sign code")?;
    let kind = match opts.descriptor {
        Descriptor::Sift => FeatureKind::Sift,
        Descriptor::Orb => FeatureKind::Orb,
    };
    let eo = ExtractOptions { sift: opts.base.sift, orb: opts.base.orb, ..ExtractOptions::new(kind, opts.base.sift.max_keypoints) };
    let features = Extractor::new(eo.with_ksi(false))?;
    let ctx = Ctx { opts, configs, encoder, code, features };
    let used = |s: &Session| if opts.frames_limit > 0 { s.len().min(opts.frames_limit) } else { s.len() };
    let total: usize = opened.iter().map(|s| used(s).saturating_sub(1) * ctx.configs.len()).sum();
    let pb = if opts.progress { ProgressBar::new(total as u64) } else { ProgressBar::hidden() };
    pb.set_style(ksi_core::progress::style("pair-configs"));
    if let Some(d) = out_dir {
        std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
    }
    let mut rows: Vec<PoseRow> = ctx.configs.iter().map(|c| PoseRow { config: c.name(), ksi: c.uses_ksi(), months: Vec::new() }).collect();
    for s in &opened {
        let label = month_label(s);
        pb.set_message(label.clone());
        let n = used(s);
        if n < 2 {
            bail!("{}: {n} frame(s) used, at least 2 are needed for a relative pose", s.root().display());
        }
        let gt = s.read_poses().with_context(|| format!("{}: reading poses.tum", s.root().display()))?.with_context(|| {
            format!("{}: no poses.tum: the pose evaluation needs the GT trajectory (scale and metrics)", s.root().display())
        })?;
        if gt.len() < n {
            bail!("{}: poses.tum has {} poses for {n} frames", s.root().display(), gt.len());
        }
        let reference: Vec<Pose> = gt[..n].iter().map(|p| p.world_from_camera).collect();
        let per_config = session_pairs(&ctx, s, n, &pb)?;
        let stem = label.to_lowercase().replace(|c: char| !c.is_ascii_alphanumeric(), "_");
        if let Some(d) = out_dir {
            let path = d.join(format!("{stem}_gt.tum"));
            ksi_core::pose::write_tum(&path, &gt[..n]).with_context(|| format!("writing {}", path.display()))?;
        }
        for (c, pairs) in per_config.iter().enumerate() {
            let mut relative = Vec::with_capacity(pairs.len());
            let (mut failed, mut rot_errs, mut dir_errs, mut inliers) = (0usize, Vec::new(), Vec::new(), 0usize);
            let mut previous = Pose::identity();
            for (i, p) in pairs.iter().enumerate() {
                let gt_rel = reference[i].inverse() * reference[i + 1];
                let step = match p.motion {
                    Some((m, k)) => {
                        inliers += k;
                        rot_errs.push(m.rotation.angle_to(&gt_rel.rotation).to_degrees());
                        dir_errs.push(ksi_geom::relpose::direction_error_deg(&m.translation.vector, &gt_rel.translation.vector));
                        // Scale from GT, as in the paper: the unit translation gets the GT baseline.
                        let mut m = m;
                        m.translation.vector *= gt_rel.translation.vector.norm();
                        m
                    }
                    None => {
                        failed += 1;
                        previous
                    }
                };
                previous = step;
                relative.push(step);
            }
            let estimate = ksi_geom::chain(reference[0], &relative);
            let rpe = ksi_geom::rpe_trans(&reference, &estimate, 1).with_context(|| format!("{}: RPE", s.root().display()))?.scaled(100.0);
            let ape = ksi_geom::ape_trans(&reference, &estimate).with_context(|| format!("{}: APE", s.root().display()))?.scaled(100.0);
            let trajectory = match out_dir {
                Some(d) => {
                    let path = d.join(format!("{stem}_{}.tum", slug(&ctx.configs[c])));
                    let stamped: Vec<StampedPose> =
                        estimate.iter().zip(&gt).map(|(p, g)| StampedPose { timestamp: g.timestamp, world_from_camera: *p }).collect();
                    ksi_core::pose::write_tum(&path, &stamped).with_context(|| format!("writing {}", path.display()))?;
                    Some(path.display().to_string())
                }
                None => None,
            };
            let ok = pairs.len() - failed;
            rows[c].months.push(PoseMonth {
                label: label.clone(),
                session: s.root().display().to_string(),
                frames: n,
                pairs: pairs.len(),
                failed_pairs: failed,
                rpe_cm: rpe,
                ape_cm: ape,
                median_rotation_err_deg: ksi_core::stats::median(&mut rot_errs),
                median_direction_err_deg: ksi_core::stats::median(&mut dir_errs),
                mean_matches: pairs.iter().map(|p| p.matches).sum::<usize>() as f64 / pairs.len().max(1) as f64,
                mean_inliers: inliers as f64 / ok.max(1) as f64,
                trajectory,
            });
        }
    }
    pb.finish_and_clear();
    let settings = PoseSettings {
        descriptor: opts.descriptor.label().into(),
        frames_limit: opts.frames_limit,
        ratio: opts.base.matching.ratio,
        max_epipolar_px: opts.relpose.max_epipolar_px,
        max_iters: opts.relpose.max_iters,
        min_inliers: opts.relpose.min_inliers,
        smoothing: opts.base.encoder.smoothing,
    };
    Ok(PoseReport { settings, rows })
}

fn opt(x: Option<f64>, digits: usize) -> String {
    x.map_or_else(|| "-".into(), |v| format!("{v:.digits$}"))
}

impl PoseReport {
    /// Markdown tables: RPE and APE (cm) per month, then the details per configuration and month.
    pub fn to_markdown(&self) -> String {
        let mut s = String::new();
        let months: Vec<String> = self.rows.first().map(|r| r.months.iter().map(|m| m.label.clone()).collect()).unwrap_or_default();
        let _ = writeln!(
            s,
            "Relative pose on consecutive frames ({}, MNN ratio {}, 5-point LO-RANSAC at {} px, GT scale), chained; evo definitions, no alignment.\n",
            self.settings.descriptor, self.settings.ratio, self.settings.max_epipolar_px
        );
        for (title, get) in [
            ("RPE (trans_part, delta 1 frame), cm: mean / RMSE", (|m: &PoseMonth| m.rpe_cm) as fn(&PoseMonth) -> ErrorStats),
            ("APE (trans_part), cm: mean / RMSE", |m: &PoseMonth| m.ape_cm),
        ] {
            let _ = writeln!(s, "**{title}**\n");
            let _ = writeln!(s, "| configuration | {} |", months.join(" | "));
            let _ = writeln!(s, "|---|{}", "---|".repeat(months.len()));
            for r in &self.rows {
                let cells: Vec<String> = r.months.iter().map(|m| format!("{:.2} / {:.2}", get(m).mean, get(m).rmse)).collect();
                let _ = writeln!(s, "| {} | {} |", r.config, cells.join(" | "));
            }
            let _ = writeln!(s);
        }
        let _ = writeln!(s, "**Details**\n");
        let _ = writeln!(
            s,
            "| configuration | month | pairs | failed | matches/pair | inliers/pair | median rot err (deg) | median dir err (deg) | RPE median (cm) | APE max (cm) |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|");
        for r in &self.rows {
            for m in &r.months {
                let _ = writeln!(
                    s,
                    "| {} | {} | {} | {} | {:.0} | {:.0} | {} | {} | {:.2} | {:.2} |",
                    r.config,
                    m.label,
                    m.pairs,
                    m.failed_pairs,
                    m.mean_matches,
                    m.mean_inliers,
                    opt(m.median_rotation_err_deg, 3),
                    opt(m.median_direction_err_deg, 2),
                    m.rpe_cm.median,
                    m.ape_cm.max
                );
            }
        }
        s
    }

    /// Writes `pose.md` and `pose.json` into `dir` atomically.
    pub fn write(&self, dir: &Path) -> Result<()> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        ksi_core::io::write_atomic(&dir.join("pose.md"), self.to_markdown().as_bytes())?;
        let json = serde_json::to_vec_pretty(self).context("serialising the pose report")?;
        ksi_core::io::write_atomic(&dir.join("pose.json"), &json)?;
        Ok(())
    }
}

/// [`eval_pose`], then writes `pose.md` / `pose.json` into `out_dir` when given; returns the markdown.
pub fn eval_pose_cmd(sessions: &[PathBuf], out_dir: Option<&Path>, opts: &PoseOptions) -> Result<String> {
    let report = eval_pose(sessions, out_dir, opts)?;
    if let Some(d) = out_dir {
        report.write(d)?;
    }
    Ok(report.to_markdown())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// March and September, 5 frames each, at 1 m spacing (the quick world).
    fn world() -> &'static Path {
        static DIR: std::sync::OnceLock<tempfile::TempDir> = std::sync::OnceLock::new();
        DIR.get_or_init(|| {
            let dir = tempfile::tempdir().expect("tempdir");
            let cfg = ksi_sim::SimConfig { max_frames: 5, ..ksi_sim::SimConfig::quick() };
            ksi_sim::write_world(&cfg, dir.path(), false).expect("world");
            dir
        })
        .path()
    }

    #[test]
    fn eval_pose_on_a_synthetic_world() {
        let out = tempfile::tempdir().expect("out");
        let sessions = vec![world().join("march"), world().join("september")];
        let opts = PoseOptions::default();
        let md = eval_pose_cmd(&sessions, Some(out.path()), &opts).expect("eval pose");
        let report: serde_json::Value = serde_json::from_slice(&std::fs::read(out.path().join("pose.json")).expect("json")).expect("parse");
        let rows = report["rows"].as_array().expect("rows");
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[1]["ksi"], true);
        for r in rows {
            let months = r["months"].as_array().expect("months");
            assert_eq!(months.len(), 2);
            for m in months {
                assert_eq!(m["pairs"], 4);
                let rpe = m["rpe_cm"]["mean"].as_f64().expect("rpe");
                let ape = m["ape_cm"]["max"].as_f64().expect("ape");
                // 1 m steps with the GT scale: a working estimator is within a few cm per step.
                assert!(rpe.is_finite() && rpe < 25.0, "{}: RPE {rpe} cm\n{md}", r["config"]);
                assert!(ape.is_finite() && ape < 100.0, "{}: APE {ape} cm", r["config"]);
                assert_eq!(m["failed_pairs"], 0, "{md}");
                let tum = m["trajectory"].as_str().expect("trajectory");
                let est = ksi_core::pose::read_tum(Path::new(tum)).expect("tum");
                assert_eq!(est.len(), 5);
            }
        }
        // The first estimated pose is the GT start, so APE of frame 0 is zero: min is 0.
        assert_eq!(rows[0]["months"][0]["ape_cm"]["min"].as_f64(), Some(0.0));
        assert!(out.path().join("march_gt.tum").exists() && out.path().join("pose.md").exists());
        assert!(md.contains("RPE") && md.contains("September"));
    }

    #[test]
    fn bad_sessions_and_options_are_errors() {
        let sessions = vec![world().join("march")];
        let none = PoseOptions { with_ksi: false, without_ksi: false, ..PoseOptions::default() };
        assert!(eval_pose(&sessions, None, &none).is_err());
        assert!(eval_pose(&[], None, &PoseOptions::default()).is_err());
        let one = PoseOptions { frames_limit: 1, ..PoseOptions::default() };
        let e = eval_pose(&sessions, None, &one).expect_err("one frame");
        assert!(format!("{e:#}").contains("at least 2"), "{e:#}");
        let e = eval_pose(&[world().join("nope")], None, &PoseOptions::default()).expect_err("missing");
        assert!(format!("{e:#}").contains("nope"), "{e:#}");
    }
}
