//! The `ksi-map build|info` and `ksi-loc query` commands: argument structs (clap) and thin
//! shells over `ksi-mapper`. The binaries `ksi-map` and `ksi-loc` only parse and dispatch here,
//! so the same code is tested and reused by `ksi demo`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use ksi_eval::loc::{QueryScore, loc_markdown, loc_rows, score_queries, scored_query_log};
use ksi_eval::world::WorldInfo;
use ksi_mapdb::MapDb;
use ksi_mapper::{
    AnnotationMasks, BuildOptions, FeatureKind, MatcherKind, PairOptions, Prior, QueryOptions, QueryResult, QueryStatus, SiftSettings,
};

/// Parses `--features`.
pub fn parse_features(s: &str) -> Result<FeatureKind> {
    FeatureKind::from_name(s).with_context(|| format!("--features `{s}`: expected one of sift, orb, aliked, disk, xfeat"))
}

/// Parses `--matcher`.
pub fn parse_matcher(s: &str) -> Result<MatcherKind> {
    MatcherKind::from_name(s).with_context(|| format!("--matcher `{s}`: expected mnn or lightglue"))
}

/// `--features`, `--extractor-model`, `--matcher`, `--matcher-model` of `ksi eval matching`.
#[derive(Debug, Clone, clap::Args)]
pub struct PipelineArgs {
    /// Features of the float rows: sift, or a learned ONNX extractor (aliked, disk, xfeat; needs
    /// --extractor-model). The ORB rows stay ORB.
    #[arg(long, default_value = "sift")]
    pub features: String,
    /// The ONNX model of a learned --features kind.
    #[arg(long)]
    pub extractor_model: Option<PathBuf>,
    /// Matcher of the float rows: mnn, or lightglue (needs --matcher-model; two-pass rows stay MNN).
    #[arg(long, default_value = "mnn")]
    pub matcher: String,
    /// The LightGlue ONNX model.
    #[arg(long)]
    pub matcher_model: Option<PathBuf>,
}

impl PipelineArgs {
    /// The evaluation's pipeline choice.
    pub fn eval_pipeline(&self) -> Result<ksi_eval::Pipeline> {
        let float_features = parse_features(&self.features)?;
        if float_features == FeatureKind::Orb {
            bail!("--features orb: the ORB rows are always there; --features picks the float rows' features (sift, aliked, disk, xfeat)");
        }
        Ok(ksi_eval::Pipeline {
            float_features,
            extractor_model: self.extractor_model.clone(),
            matcher: parse_matcher(&self.matcher)?,
            matcher_model: self.matcher_model.clone(),
        })
    }
}

/// Loads a trained ONNX mask encoder for KSI (`--encoder`).
pub fn load_mask_encoder(path: Option<&Path>) -> Result<Option<ksi_extract::SharedEncoder>> {
    let Some(p) = path else { return Ok(None) };
    let bytes = std::fs::read(p).with_context(|| format!("--encoder {}", p.display()))?;
    // Named by file name and content (FNV-1a), so the map's record survives moving the file
    // and a different model under the same name is told apart.
    let hash = bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3));
    let name = p.file_name().map_or_else(|| p.display().to_string(), |n| n.to_string_lossy().into_owned());
    let e = ksi_encoder::OnnxMaskEncoder::from_bytes(&bytes, &format!("{name} #{hash:016x}"))
        .with_context(|| format!("--encoder {}", p.display()))?;
    Ok(Some(ksi_extract::SharedEncoder(std::sync::Arc::new(e))))
}

/// `ksi-map build <session>/`.
#[derive(Debug, Clone, clap::Args)]
pub struct BuildArgs {
    /// Session folder (needs poses.tum; its annotations are the instance masks).
    pub session: PathBuf,
    /// Output map file (refused if it exists, unless --resume).
    #[arg(long, default_value = "map.sqlite")]
    pub map: PathBuf,
    /// Local features: sift, orb, or a learned ONNX extractor (aliked, disk, xfeat; needs
    /// --extractor-model).
    #[arg(long, default_value = "sift")]
    pub features: String,
    /// The ONNX model of a learned --features kind (stored in the map; `ksi-loc` uses it).
    #[arg(long)]
    pub extractor_model: Option<PathBuf>,
    /// A trained ONNX mask encoder (`ksi train-encoder`, e.g. `--objective identity --input
    /// mask-crop`) for the KSI descriptors instead of the random projection; `ksi-loc` must be
    /// given the same one.
    #[arg(long)]
    pub encoder: Option<PathBuf>,
    /// Matcher of the image pairs: mnn (guided by the known poses) or lightglue (needs
    /// --matcher-model; its matches are then verified against the same epipolar geometry).
    #[arg(long, default_value = "mnn")]
    pub matcher: String,
    /// The LightGlue ONNX model.
    #[arg(long)]
    pub matcher_model: Option<PathBuf>,
    /// Compute and match KSI descriptors (the default).
    #[arg(long, overrides_with = "no_ksi")]
    pub ksi: bool,
    /// Match with plain descriptors (by default KSI descriptors are computed and matched; the
    /// plain ones are always stored too).
    #[arg(long, overrides_with = "ksi")]
    pub no_ksi: bool,
    /// Continue an interrupted build in an existing map file (same options).
    #[arg(long)]
    pub resume: bool,
    /// Re-run this stage and the later ones on an existing map: extract, pairs, match, tracks,
    /// triangulate or vocabulary (same extraction options; e.g. `--from match` after changing
    /// the matcher).
    #[arg(long)]
    pub from: Option<String>,
    /// Keypoints per image (strongest first).
    #[arg(long, default_value_t = 2000)]
    pub max_keypoints: usize,
    /// SIFT first octave: -1 upsamples 2x first (OpenCV's and COLMAP's default), 0 starts at the
    /// input resolution (VLFeat's default: ~3.5x faster, about half the keypoints). Stored in the
    /// map; `ksi-loc` uses the map's.
    #[arg(long, default_value_t = -1, allow_hyphen_values = true)]
    pub first_octave: i32,
    /// SIFT contrast threshold (stored in the map like --first-octave).
    #[arg(long, default_value_t = 0.04)]
    pub contrast_threshold: f64,
    /// Pair each image with its k nearest camera centres (viewing angle < 30 deg).
    #[arg(long, default_value_t = 5)]
    pub k: usize,
    /// Use at most this many frames (0 = all).
    #[arg(long, default_value_t = 0)]
    pub frames: usize,
    /// Fewest views that must agree on a map point (reprojection and depth in each); default 3.
    #[arg(long)]
    pub min_views: Option<usize>,
    /// Largest relative depth standard deviation of a map point at 1 px of pixel noise, in its
    /// least certain view (`inf`: no such filter); default 0.03.
    #[arg(long)]
    pub max_depth_std: Option<f64>,
    /// Largest reprojection error of a map point in each of its views, pixels; default 4.
    #[arg(long)]
    pub max_reproj: Option<f64>,
    /// Smallest angle between a map point's two most separated rays, degrees; default 1.5.
    #[arg(long)]
    pub min_angle: Option<f64>,
    /// Drop map points more than this many metres under the ground below the robot's path
    /// (from the poses and the session's base_from_camera); default 0.1.
    #[arg(long, conflicts_with = "no_ground_filter")]
    pub ground_tolerance: Option<f64>,
    /// Keep map points below the ground.
    #[arg(long)]
    pub no_ground_filter: bool,
    /// Triangulate the tracks as matched, without completing them by projection search.
    #[arg(long)]
    pub no_track_completion: bool,
    /// Write the build statistics (stage times, counts) as JSON here.
    #[arg(long)]
    pub stats: Option<PathBuf>,
    /// No progress bars.
    #[arg(long)]
    pub quiet: bool,
}

impl BuildArgs {
    /// The library options these flags stand for.
    pub fn options(&self) -> Result<BuildOptions> {
        let feature = parse_features(&self.features)?;
        if self.k == 0 {
            bail!("--k 0: every image needs at least one neighbour");
        }
        let d = BuildOptions::default();
        let t = d.triangulation;
        let triangulation = ksi_mapper::TriangulationOptions {
            min_views: self.min_views.unwrap_or(t.min_views),
            max_depth_std: self.max_depth_std.unwrap_or(t.max_depth_std),
            min_angle_deg: self.min_angle.unwrap_or(t.min_angle_deg),
            max_reproj_px: self.max_reproj.unwrap_or(t.max_reproj_px),
            ..t
        };
        let ground_tolerance = if self.no_ground_filter { None } else { self.ground_tolerance.or(d.ground_tolerance) };
        let completion = if self.no_track_completion { None } else { d.completion };
        Ok(BuildOptions {
            triangulation,
            ground_tolerance,
            completion,
            feature,
            ksi: !self.no_ksi,
            max_keypoints: self.max_keypoints,
            sift: SiftSettings { first_octave: self.first_octave, contrast_threshold: self.contrast_threshold },
            extractor_model: self.extractor_model.clone(),
            mask_encoder: load_mask_encoder(self.encoder.as_deref())?,
            matcher: parse_matcher(&self.matcher)?,
            matcher_model: self.matcher_model.clone(),
            frames: self.frames,
            pairs: PairOptions { k: self.k, ..PairOptions::default() },
            resume: self.resume,
            from: match &self.from {
                None => None,
                Some(s) => Some(
                    ksi_mapdb::BuildStage::from_name(s)
                        .with_context(|| format!("--from `{s}`: expected one of extract, pairs, match, tracks, triangulate, vocabulary"))?,
                ),
            },
            progress: !self.quiet,
            ..d
        })
    }

    /// Runs the build; returns the text to print.
    pub fn run(&self) -> Result<String> {
        let opts = self.options()?;
        let stats = ksi_mapper::build_map(&self.session, &self.map, &AnnotationMasks, &opts)
            .with_context(|| format!("ksi-map build {} --map {}", self.session.display(), self.map.display()))?;
        if let Some(p) = &self.stats {
            ksi_core::io::write_json_atomic(p, &stats)?;
        }
        Ok(format!("map {} built from {}\n{stats}", self.map.display(), self.session.display()))
    }
}

/// Track ids as compact ranges: `3-7, 9, 12-13`.
pub fn ranges(ids: &[u64]) -> String {
    let mut out: Vec<String> = Vec::new();
    let mut i = 0;
    while i < ids.len() {
        let mut j = i;
        while j + 1 < ids.len() && ids[j + 1] == ids[j] + 1 {
            j += 1;
        }
        out.push(if j > i { format!("{}-{}", ids[i], ids[j]) } else { ids[i].to_string() });
        i = j + 1;
    }
    out.join(", ")
}

/// `ksi-map info`: counts, metadata, build state and the instances per class.
pub fn info(map: &Path) -> Result<String> {
    let db = MapDb::open_read_only(map)?;
    let mut s = format!("{}\n", db.info()?);
    if let Some(r) = db.build_record()? {
        let state = match r.completed {
            _ if r.is_complete() => "complete".to_string(),
            None => "extracting".to_string(),
            Some(st) => format!("after {st}"),
        };
        s.push_str(&format!("build state    {state}\n"));
    }
    let inst = db.instances()?;
    let mut classes: Vec<ksi_core::Class> = inst.iter().map(|i| i.0).collect();
    classes.dedup();
    if !classes.is_empty() {
        s.push_str("instances per class (track ids, points):\n");
    }
    for c in classes {
        let mut ids: Vec<u64> = inst.iter().filter(|i| i.0 == c).filter_map(|i| i.1).collect();
        ids.sort_unstable();
        let points: u64 = inst.iter().filter(|i| i.0 == c).map(|i| i.2).sum();
        s.push_str(&format!("  {:<10} {} instances, {points} points: {}\n", c.name(), ids.len(), ranges(&ids)));
    }
    Ok(s)
}

/// `ksi-loc query <session>/ --map FILE`.
#[derive(Debug, Clone, clap::Args)]
pub struct QueryArgs {
    /// Session folder (its annotations are the masks for KSI; poses.tum, if present, is GT).
    pub session: PathBuf,
    /// Map file (from `ksi-map build`).
    #[arg(long)]
    pub map: PathBuf,
    /// Write the localised poses (TUM, world_from_camera). Failed queries are left out: there
    /// is no fallback pose.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Per-query log, JSON lines (default: <out>.jsonl, or ksi-loc.jsonl).
    #[arg(long)]
    pub log: Option<PathBuf>,
    /// Compute and match KSI descriptors (the default).
    #[arg(long, overrides_with = "no_ksi")]
    pub ksi: bool,
    /// Match with the plain descriptors (default: the KSI ones).
    #[arg(long, overrides_with = "ksi")]
    pub no_ksi: bool,
    /// Also run the other descriptor kind and put both in the table (poses and log are the
    /// main run's).
    #[arg(long)]
    pub compare: bool,
    /// Retrieval prior: `none` (bag of words), `gnss` (the session's gnss.csv, as on a robot) or
    /// `gps` (synthetic: GT centre + noise, for reproducing older tables).
    #[arg(long, default_value = "none")]
    pub prior: String,
    /// Ranking of the map images without a prior (and for a GNSS dropout): `bow` (bag of words,
    /// the baseline), `vlad` (VLAD over the same words) or `layout` (where the trunks, posts,
    /// buildings and pipes are in the view, from the masks).
    #[arg(long, default_value = "bow")]
    pub retrieval: String,
    /// Standard deviation of the synthetic GPS noise per horizontal axis, metres.
    #[arg(long, default_value_t = 1.0)]
    pub gps_sigma: f64,
    /// Seed of the synthetic GPS noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Map images retrieved per query.
    #[arg(long, default_value_t = 5)]
    pub top_k: usize,
    /// Retrieved images within this distance of each other are one place (PnP per place),
    /// metres; poses further apart compete.
    #[arg(long, default_value_t = 3.0)]
    pub place_radius: f64,
    /// A query whose best other place has at least this share of the best place's inliers is
    /// reported ambiguous (no pose); 1 keeps every best pose.
    #[arg(long, default_value_t = 0.8)]
    pub ambiguity_ratio: f64,
    /// Keypoints per query image.
    #[arg(long, default_value_t = 2000)]
    pub max_keypoints: usize,
    /// Lowe ratio of the 2D-3D matching (1.0 = mutual nearest neighbour only).
    #[arg(long, default_value_t = 0.8)]
    pub ratio: f32,
    /// 2D-3D matcher: mnn or lightglue (needs --matcher-model).
    #[arg(long, default_value = "mnn")]
    pub matcher: String,
    /// The LightGlue ONNX model.
    #[arg(long)]
    pub matcher_model: Option<PathBuf>,
    /// The trained ONNX mask encoder the map was built with (`ksi-map build --encoder`).
    #[arg(long)]
    pub encoder: Option<PathBuf>,
    /// The learned extractor's ONNX model (default: the one the map was built with).
    #[arg(long)]
    pub extractor_model: Option<PathBuf>,
    /// Use at most this many frames (0 = all).
    #[arg(long, default_value_t = 0)]
    pub frames: usize,
    /// Write the evaluation table (Markdown) here, and JSON beside it (needs GT poses).
    #[arg(long)]
    pub table: Option<PathBuf>,
    /// Continue an interrupted run: the queries already in the per-query log are kept and not
    /// run again (the log is appended and flushed after every query, the poses file rewritten
    /// every 10 queries, so a killed run loses at most the query it was on).
    #[arg(long)]
    pub resume: bool,
    /// Sequence mode: after the single-frame queries, fuse consecutive frames through the
    /// session's odometry (odometry.tum): ambiguous queries resolved, unconfirmed single-frame
    /// poses rejected, short gaps bridged. The table gets a sequence row per configuration.
    #[arg(long)]
    pub sequence: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// How often the poses file is rewritten while queries run.
const POSES_EVERY: usize = 10;

/// Checks before any work that an output file can be written: not a folder, and its folder
/// exists or can be created (the flag is named in the error).
pub fn check_output_path(path: &Path, flag: &str) -> Result<()> {
    if path.is_dir() {
        bail!("{flag} {}: is a folder, expected a file path", path.display());
    }
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("{flag} {}: cannot create its folder {}", path.display(), parent.display()))?;
    }
    Ok(())
}

/// The results of an interrupted run, read back from its per-query log: every complete line must
/// be a result of a frame of `session` (by index and image); a last line cut off by the kill is
/// dropped. Returns the results by frame and the number of lines dropped.
pub fn read_resumed_log(log: &Path, session: &ksi_core::Session) -> Result<(std::collections::BTreeMap<usize, QueryResult>, usize)> {
    let mut done = std::collections::BTreeMap::new();
    let text = match std::fs::read_to_string(log) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok((done, 0)),
        Err(e) => return Err(e).with_context(|| format!("--resume: reading {}", log.display())),
    };
    let complete = text.ends_with('\n');
    let lines: Vec<&str> = text.lines().collect();
    let mut dropped = 0;
    for (k, line) in lines.iter().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let r = match QueryResult::from_log_line(line) {
            Ok(r) => r,
            Err(_) if k + 1 == lines.len() && !complete => {
                dropped += 1;
                continue;
            }
            Err(e) => bail!("--resume: {} line {}: {e}", log.display(), k + 1),
        };
        let expected = session.meta.frames.get(r.frame).map(|f| f.image.as_str());
        if expected != Some(r.image.as_str()) {
            bail!(
                "--resume: {} line {}: frame {} `{}` is not a frame of {} (the log belongs to another session)",
                log.display(),
                k + 1,
                r.frame,
                r.image,
                session.root().display()
            );
        }
        done.insert(r.frame, r);
    }
    Ok((done, dropped))
}

/// Whether any frame of the session has an annotation file (the masks KSI needs).
fn has_annotations(session: &ksi_core::Session) -> bool {
    (0..session.len()).any(|i| session.annotation_path(i).exists())
}

/// Label of a configuration in the tables.
pub fn config_label(ksi: bool, prior: Prior, retrieval: ksi_mapper::Retrieval) -> String {
    let by = match retrieval {
        ksi_mapper::Retrieval::Bow => "BoW",
        ksi_mapper::Retrieval::Vlad => "VLAD",
        ksi_mapper::Retrieval::Layout => "layout",
    };
    format!(
        "{}{}",
        if ksi { "KSI" } else { "plain" },
        match prior {
            Prior::None => format!(", {by} retrieval"),
            Prior::Gps { sigma_m, .. } => format!(", GPS prior {sigma_m} m"),
            Prior::Gnss => ", session GNSS prior".to_string(),
        }
    )
}

/// One human-readable line per query: status, retrieved images, inliers, time, semantic answer
/// (with its GT score when there is one).
pub fn query_line(r: &QueryResult, score: Option<&QueryScore>) -> String {
    let line = query_line_single(r, score);
    match &r.sequence {
        Some(n) => format!("{line} [sequence: {}; single frame {:?}]", n.verdict, n.single_status),
        None => line,
    }
}

fn query_line_single(r: &QueryResult, score: Option<&QueryScore>) -> String {
    let retrieved = r.retrieved.join(",");
    match r.status {
        QueryStatus::Localised => {
            let err = match score.map(|s| (s.t_err_m, s.r_err_deg)) {
                Some((Some(t), Some(d))) => format!(" err {t:.3} m {d:.2} deg"),
                _ => String::new(),
            };
            let check = score.and_then(|s| s.semantic.as_ref());
            let sem = r.semantic.as_ref().map_or(String::new(), |s| {
                format!(
                    " | {} trunk {}{}{}",
                    check.and_then(|c| c.lane.as_deref()).unwrap_or("?"),
                    s.trunk_track.map_or("-".into(), |t| t.to_string()),
                    check.and_then(|c| c.trunk_row).map_or(String::new(), |r| format!(" (row {r})")),
                    s.distance_m.map_or(String::new(), |d| format!(" at {d:.2} m"))
                )
            });
            format!(
                "{:>4} {} localised: {} matches, {} inliers, {:.0} ms, retrieved [{retrieved}]{err}{sem}",
                r.frame, r.image, r.matches, r.inliers, r.time_ms
            )
        }
        QueryStatus::Ambiguous | QueryStatus::Failed => format!(
            "{:>4} {} {} ({}): {} matches, {:.0} ms, retrieved [{retrieved}]",
            r.frame,
            r.image,
            if r.status == QueryStatus::Ambiguous { "AMBIGUOUS" } else { "FAILED" },
            r.reason.as_deref().unwrap_or("?"),
            r.matches,
            r.time_ms
        ),
    }
}

impl QueryArgs {
    fn prior(&self) -> Result<Prior> {
        Ok(match self.prior.as_str() {
            "none" => Prior::None,
            "gps" => {
                if !(self.gps_sigma.is_finite() && self.gps_sigma >= 0.0) {
                    bail!("--gps-sigma {}: must be a finite number >= 0", self.gps_sigma);
                }
                Prior::Gps { sigma_m: self.gps_sigma, seed: self.seed }
            }
            "gnss" => Prior::Gnss,
            other => bail!("--prior `{other}`: expected none, gnss or gps"),
        })
    }

    /// Runs the queries; returns the text to print.
    pub fn run(&self) -> Result<String> {
        let prior = self.prior()?;
        let retrieval = ksi_mapper::Retrieval::parse(&self.retrieval).map_err(|e| anyhow::anyhow!("--retrieval {e}"))?;
        if self.top_k == 0 {
            bail!("--top-k 0: at least one map image must be retrieved");
        }
        let world = WorldInfo::find(&self.session)?;
        if !(self.ratio > 0.0 && self.ratio <= 1.0) {
            bail!("--ratio {}: must be in (0, 1]", self.ratio);
        }
        if !(self.place_radius > 0.0 && self.place_radius.is_finite()) {
            bail!("--place-radius {}: must be a positive distance in metres", self.place_radius);
        }
        if !(self.ambiguity_ratio > 0.0 && self.ambiguity_ratio <= 1.0) {
            bail!("--ambiguity-ratio {}: must be in (0, 1]", self.ambiguity_ratio);
        }
        let matcher = parse_matcher(&self.matcher)?;
        let mask_encoder = load_mask_encoder(self.encoder.as_deref())?;
        let opts = |ksi: bool| {
            let mut o = QueryOptions {
                ksi,
                prior,
                retrieval,
                top_k: self.top_k,
                max_keypoints: self.max_keypoints,
                matcher,
                matcher_model: self.matcher_model.clone(),
                extractor_model: self.extractor_model.clone(),
                mask_encoder: mask_encoder.clone(),
                frames: self.frames,
                place_radius_m: self.place_radius,
                ambiguity_ratio: self.ambiguity_ratio,
                progress: !self.quiet,
                ..QueryOptions::default()
            };
            o.matching.ratio = self.ratio;
            o
        };
        let ctx = || format!("ksi-loc query {} --map {}", self.session.display(), self.map.display());
        let main_ksi = !self.no_ksi;
        let log = self
            .log
            .clone()
            .unwrap_or_else(|| self.out.as_ref().map_or_else(|| PathBuf::from("ksi-loc.jsonl"), |o| o.with_extension("jsonl")));
        // Every output path is checked before the first query runs.
        if let Some(o) = &self.out {
            check_output_path(o, "--out")?;
        }
        check_output_path(&log, "--log")?;
        if let Some(t) = &self.table {
            check_output_path(t, "--table")?;
        }
        let session = ksi_core::Session::open(&self.session).with_context(ctx)?;
        if main_ksi && !has_annotations(&session) {
            bail!(
                "{}: KSI needs instance masks, but the session has no annotations: pre-label it first (`ksi segment {} --model <seg.onnx>`) or localise with the plain descriptors (--no-ksi)",
                self.session.display(),
                self.session.display()
            );
        }
        let odometry = if self.sequence {
            let o = session.read_odometry().with_context(ctx)?;
            Some(o.with_context(|| {
                format!(
                    "--sequence needs the session's odometry: {} is missing (one odom_from_camera pose per frame, TUM)",
                    session.odometry_path().display()
                )
            })?)
        } else {
            None
        };
        let map = {
            let db = MapDb::open_read_only(&self.map).with_context(ctx)?;
            ksi_mapper::LocalisedMap::load(&db, main_ksi).with_context(ctx)?
        };
        let (done, dropped) = if self.resume { read_resumed_log(&log, &session)? } else { Default::default() };
        let resumed = done.len();
        // The log is rewritten with the kept lines (a cut-off last line removed), then appended.
        let mut results: Vec<QueryResult> = done.values().cloned().collect();
        ksi_core::io::write_atomic(&log, ksi_mapper::query_log(&results).as_bytes())?;
        let mut file = std::fs::OpenOptions::new().append(true).open(&log).with_context(|| format!("--log {}", log.display()))?;
        let mut since_poses = 0usize;
        let out_err = |path: &Path, e: &dyn std::fmt::Display| ksi_mapper::MapperError::Output {
            path: path.display().to_string(),
            message: e.to_string(),
        };
        ksi_mapper::localise_each(&session, &map, &AnnotationMasks, &opts(main_ksi), &|i| done.contains_key(&i), &mut |r| {
            use std::io::Write;
            let line = serde_json::to_string(&r).map_err(|e| out_err(&log, &e))?;
            file.write_all(format!("{line}\n").as_bytes()).and_then(|_| file.sync_data()).map_err(|e| out_err(&log, &e))?;
            results.push(r);
            since_poses += 1;
            if let Some(o) = &self.out
                && since_poses >= POSES_EVERY
            {
                results.sort_by_key(|r| r.frame);
                ksi_core::pose::write_tum(o, &ksi_mapper::localised_poses(&results)).map_err(|e| out_err(o, &e))?;
                since_poses = 0;
            }
            Ok(())
        })
        .with_context(ctx)?;
        drop(file);
        results.sort_by_key(|r| r.frame);
        let gt = session.read_poses().with_context(ctx)?;
        let seq_opts = ksi_mapper::SequenceOptions::default();
        // With --sequence the single-frame results stay for the table; the outputs are the
        // sequence's.
        let single = results.clone();
        if let Some(o) = &odometry {
            results = ksi_mapper::localise_sequence(&results, o, &map, &seq_opts).with_context(ctx)?;
        }
        let scores = score_queries(&results, gt.as_deref(), world.as_ref());
        // The finished log carries the GT scores where the session has GT.
        ksi_core::io::write_atomic(&log, scored_query_log(&results, &scores).as_bytes())?;
        if let Some(o) = &self.out {
            ksi_core::pose::write_tum(o, &ksi_mapper::localised_poses(&results))?;
        }
        let mut s = String::new();
        if self.resume {
            s.push_str(&format!(
                "resumed: {resumed} queries kept from {}{}\n",
                log.display(),
                if dropped > 0 { format!(" ({dropped} cut-off line dropped)") } else { String::new() }
            ));
        }
        for (r, sc) in results.iter().zip(&scores) {
            s.push_str(&query_line(r, Some(sc)));
            s.push('\n');
        }
        let ok = results.iter().filter(|r| r.status == QueryStatus::Localised).count();
        s.push_str(&format!("\n{ok}/{} queries localised; per-query log {}\n", results.len(), log.display()));
        if let Some(o) = &self.out {
            s.push_str(&format!("poses (localised queries only) {}\n", o.display()));
        }
        let has_gt = scores.iter().any(|r| r.t_err_m.is_some()) || has_poses(&self.session);
        if has_gt {
            let rows_of = |label: String, single: &[QueryResult], seq: Option<&[QueryResult]>| {
                let mut rows = loc_rows(&label, single, &score_queries(single, gt.as_deref(), world.as_ref()));
                if let Some(seq) = seq {
                    rows.extend(loc_rows(&format!("{label}, sequence"), seq, &score_queries(seq, gt.as_deref(), world.as_ref())));
                }
                rows
            };
            let mut rows = rows_of(config_label(main_ksi, prior, retrieval), &single, odometry.is_some().then_some(results.as_slice()));
            if self.compare {
                let other_map = {
                    let db = MapDb::open_read_only(&self.map).with_context(ctx)?;
                    ksi_mapper::LocalisedMap::load(&db, !main_ksi).with_context(ctx)?
                };
                let other = ksi_mapper::localise_with(&session, &other_map, &AnnotationMasks, &opts(!main_ksi)).with_context(ctx)?;
                let other_seq = match &odometry {
                    Some(o) => Some(ksi_mapper::localise_sequence(&other, o, &other_map, &seq_opts).with_context(ctx)?),
                    None => None,
                };
                let mut both = rows_of(config_label(!main_ksi, prior, retrieval), &other, other_seq.as_deref());
                if main_ksi {
                    both.extend(rows);
                    rows = both;
                } else {
                    rows.extend(both);
                }
            }
            let md = loc_markdown(&rows);
            s.push_str(&format!("\nmedian errors over localised queries; recall over all queries (a failed query is a miss):\n{md}"));
            if let Some(t) = &self.table {
                ksi_core::io::write_atomic(t, md.as_bytes())?;
                ksi_core::io::write_json_atomic(&t.with_extension("json"), &rows)?;
            }
        }
        Ok(s)
    }
}

/// Whether a session folder has GT poses.
fn has_poses(dir: &Path) -> bool {
    dir.join("poses.tum").exists()
}
