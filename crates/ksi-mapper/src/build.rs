//! `ksi-map build`: a session with known poses -> a map database, in six stages (hloc's
//! layout, see [`crate::stages`]): extract (decode, masks, features + KSI, labels and colours;
//! one transaction per image), pairs (k nearest camera centres), match (guided MNN + ratio on
//! the enriched descriptors when KSI is on, or LightGlue, then the Sampson distance to the GT
//! epipolar geometry), tracks (union-find), triangulate (`ksi_geom::triangulate_track`: angle,
//! depth and reprojection filters), vocabulary (k-means + global descriptors). Each stage
//! persists its output in the map and the typed build record ([`ksi_mapdb::BuildRecord`]) names
//! the last completed one.
//!
//! Resume: the build continues at the first stage that did not complete; images already
//! committed are not extracted again. `from` re-runs a stage and the later ones on a finished
//! map (same extraction options; matching, triangulation and vocabulary options may differ).

use std::path::Path;
use std::time::Instant;

use indicatif::ProgressBar;
use ksi_core::Session;
use ksi_extract::{ExtractOptions, Matcher, MatcherKind};
use ksi_geom::TriangulationOptions;
use ksi_mapdb::{BuildParams, BuildRecord, BuildStage, MapDb, MapMeta};
use ksi_match::MatchOptions;
use serde::Serialize;

use crate::ground::Ground;
use crate::stages::{self, MatchStageOptions};
use crate::vocab::VocabOptions;
use crate::{Extractor, FeatureKind, MaskSource, PairOptions, Result, SiftSettings, input};

/// Options of [`build_map`].
#[derive(Debug, Clone, PartialEq)]
pub struct BuildOptions {
    /// Local features.
    pub feature: FeatureKind,
    /// Compute and store KSI descriptors, and match with them.
    pub ksi: bool,
    /// Keypoints per image (strongest first).
    pub max_keypoints: usize,
    /// SIFT settings (stored in the map; queries use the map's).
    pub sift: SiftSettings,
    /// The ONNX model of a learned feature kind (stored in the map; queries use the map's).
    pub extractor_model: Option<std::path::PathBuf>,
    /// A trained mask encoder for KSI instead of the random projection (its name is stored in
    /// the map's `encoder` metadata; queries must give the same encoder).
    pub mask_encoder: Option<ksi_extract::SharedEncoder>,
    /// Matcher of the image pairs: MNN + ratio (guided or not) or LightGlue (unguided, then the
    /// same epipolar verification).
    pub matcher: MatcherKind,
    /// The LightGlue ONNX model.
    pub matcher_model: Option<std::path::PathBuf>,
    /// Use at most this many frames (0 = all).
    pub frames: usize,
    /// Pair selection.
    pub pairs: PairOptions,
    /// MNN + ratio.
    pub matching: MatchOptions,
    /// Largest Sampson distance to the GT epipolar geometry, pixels.
    pub max_epipolar_px: f64,
    /// Guided matching: the nearest neighbour, the ratio test and the mutual check run over the
    /// candidates within `max_epipolar_px` of the GT epipolar line only (COLMAP's guided
    /// matching). Without it, MNN + ratio runs over all keypoints first and the epipolar check
    /// comes after; on the vineyard the repeated trunk texture then fails most correct matches
    /// in the ratio test (12-frame March test world: 816 matches pass ratio 0.8 unguided, of
    /// 3986 mutual nearest neighbours).
    pub guided: bool,
    /// Triangulation filters.
    pub triangulation: TriangulationOptions,
    /// Drop points more than this many metres below the ground under the robot's path (see
    /// [`crate::ground`]; sessions without `base_from_camera` have no known ground). `None`:
    /// no ground filter.
    pub ground_tolerance: Option<f64>,
    /// Complete the tracks by projection search before the final triangulation (see
    /// [`crate::complete`]); `None`: triangulate the tracks as matched.
    pub completion: Option<crate::CompletionOptions>,
    /// Retrieval vocabulary.
    pub vocab: VocabOptions,
    /// Continue an interrupted build in an existing map file (from the first stage that did
    /// not complete).
    pub resume: bool,
    /// Re-run this stage and the later ones on an existing map (`ksi-map build --from match`);
    /// the earlier stages must have completed, with the same extraction options.
    pub from: Option<BuildStage>,
    /// Show progress bars on stderr.
    pub progress: bool,
}

impl Default for BuildOptions {
    fn default() -> Self {
        Self {
            feature: FeatureKind::Sift,
            ksi: true,
            max_keypoints: 2000,
            sift: SiftSettings::default(),
            extractor_model: None,
            mask_encoder: None,
            matcher: MatcherKind::Mnn,
            matcher_model: None,
            frames: 0,
            pairs: PairOptions::default(),
            matching: MatchOptions { ratio: 0.8, mutual: true, max_distance: None },
            max_epipolar_px: 2.0,
            guided: true,
            triangulation: TriangulationOptions::default(),
            ground_tolerance: Some(0.1),
            completion: Some(crate::CompletionOptions::default()),
            vocab: VocabOptions::default(),
            resume: false,
            from: None,
            progress: false,
        }
    }
}

impl BuildOptions {
    /// The extraction options of the map's images.
    pub fn extract_options(&self) -> ExtractOptions {
        ExtractOptions::new(self.feature, self.max_keypoints)
            .with_sift(self.sift)
            .with_ksi(self.ksi)
            .with_model(self.extractor_model.clone())
            .with_mask_encoder(self.mask_encoder.clone())
    }

    /// The options that decide the map's images (stored in its build record; a resumed or
    /// re-run build must use the same).
    pub fn params(&self) -> BuildParams {
        BuildParams {
            feature: self.feature.name().into(),
            ksi: self.ksi,
            max_keypoints: self.max_keypoints,
            frames: self.frames,
            sift_first_octave: self.sift.first_octave,
            sift_contrast_threshold: self.sift.contrast_threshold,
            extractor_model: self.extractor_model.as_ref().map(|p| p.display().to_string()),
        }
    }
}

/// What a build did, with per-stage wall times.
#[derive(Debug, Clone, Default, Serialize)]
pub struct BuildStats {
    /// Images in the map.
    pub images: usize,
    /// Of which were already in the map (resume).
    pub resumed_images: usize,
    /// Keypoints over all images.
    pub keypoints: usize,
    /// Image pairs matched.
    pub pairs: usize,
    /// Matches before verification.
    pub raw_matches: usize,
    /// Matches consistent with the GT epipolar geometry.
    pub verified_matches: usize,
    /// Tracks with at least two views.
    pub tracks: usize,
    /// Triangulated points stored.
    pub points: usize,
    /// Mean track length of the stored points.
    pub mean_track_length: f64,
    /// Mean reprojection error of the stored points, pixels.
    pub mean_reproj_px: f64,
    /// Points labelled with an instance, per class name.
    pub points_per_class: Vec<(String, usize)>,
    /// Tracks that gave no point, per reason (when the triangulation stage ran).
    pub rejected_tracks: Vec<(String, usize)>,
    /// (stage, seconds).
    pub stages: Vec<(String, f64)>,
    /// Total seconds.
    pub total_s: f64,
    /// Map file size after the build (bytes).
    pub db_bytes: u64,
}

impl BuildStats {
    /// Images per second over the whole build.
    pub fn images_per_s(&self) -> f64 {
        if self.total_s > 0.0 { self.images as f64 / self.total_s } else { 0.0 }
    }
}

impl std::fmt::Display for BuildStats {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "images          {} ({} resumed), {} keypoints", self.images, self.resumed_images, self.keypoints)?;
        writeln!(f, "pairs           {}", self.pairs)?;
        writeln!(f, "matches         {} raw, {} verified", self.raw_matches, self.verified_matches)?;
        writeln!(f, "tracks          {}", self.tracks)?;
        writeln!(
            f,
            "points          {} (mean track length {:.2}, mean reprojection {:.2} px)",
            self.points, self.mean_track_length, self.mean_reproj_px
        )?;
        for (c, n) in &self.points_per_class {
            writeln!(f, "  on {c:<10} {n}")?;
        }
        if !self.rejected_tracks.is_empty() {
            let r: Vec<String> = self.rejected_tracks.iter().map(|(why, n)| format!("{n} {why}")).collect();
            writeln!(f, "tracks rejected {}", r.join(", "))?;
        }
        writeln!(f, "stage times:")?;
        for (s, t) in &self.stages {
            writeln!(f, "  {s:<22} {t:>7.2} s")?;
        }
        write!(
            f,
            "total           {:.2} s ({:.1} images/s), map {:.1} MiB ({:.0} KiB/image)",
            self.total_s,
            self.images_per_s(),
            self.db_bytes as f64 / 1048576.0,
            self.db_bytes as f64 / 1024.0 / self.images.max(1) as f64
        )
    }
}

impl BuildStats {
    /// Counts of the stages a build did not run (read back from the map).
    fn fill_skipped(&mut self, db: &MapDb, first: Option<BuildStage>) -> Result<()> {
        let ran = |s: BuildStage| first.is_some_and(|f| s >= f);
        if !ran(BuildStage::Extract) {
            let images = db.images()?;
            (self.images, self.resumed_images) = (images.len(), images.len());
            self.keypoints = images.iter().map(|s| s.num_keypoints).sum();
        }
        if !ran(BuildStage::Pairs) {
            self.pairs = db.pairs()?.len();
        }
        if !ran(BuildStage::Match) {
            let m = db.matches()?;
            self.raw_matches = m.iter().map(|p| p.raw).sum();
            self.verified_matches = m.iter().map(|p| p.matches.len()).sum();
        }
        if !ran(BuildStage::Tracks) {
            self.tracks = db.tracks()?.len();
        }
        if !ran(BuildStage::Triangulate) {
            let s = stages::point_summary(&db.points3d()?.into_iter().map(|p| p.record).collect::<Vec<_>>());
            (self.points, self.mean_track_length, self.mean_reproj_px) = (s.points, s.mean_track_length, s.mean_reproj_px);
            self.points_per_class = s.per_class;
        }
        Ok(())
    }
}

pub(crate) fn bar(progress: bool, len: usize, what: &str) -> ProgressBar {
    ksi_core::progress::bar(progress, len, "", what)
}

/// Builds (or, with `opts.resume`, continues; with `opts.from`, re-runs from that stage) the map
/// of `session_dir` in `map_path`, stage by stage (see [`crate::stages`]).
pub fn build_map(session_dir: &Path, map_path: &Path, masks: &dyn MaskSource, opts: &BuildOptions) -> Result<BuildStats> {
    let t_total = Instant::now();
    let mut stats = BuildStats::default();
    let session = Session::open(session_dir)?;
    // Features, poses and PnP assume one camera: a folder of mixed image sizes is refused by name.
    session.require_one_size()?;
    let poses = session.read_poses()?.ok_or_else(|| {
        input(format!("{}: no poses.tum: `ksi-map build` triangulates from known poses and needs one", session_dir.display()))
    })?;
    let n = if opts.frames > 0 { opts.frames.min(session.len()) } else { session.len() };
    if n < 2 {
        return Err(input(format!("{}: {n} frame(s); a map needs at least 2", session_dir.display())));
    }
    opts.sift.validate()?;
    let extractor = Extractor::new(opts.extract_options())?;
    let matcher = Matcher::new(opts.matcher, opts.matching, opts.matcher_model.as_deref())?;
    let camera = session.camera().clone();
    let (mut db, first) = open_for_build(map_path, session_dir, &extractor, opts)?;
    let cam_id = match db.cameras()?.first() {
        Some((id, c)) if *c == camera => *id,
        Some((id, c)) => {
            return Err(input(format!("{}: camera {id} is {c:?}, but the session's camera is {camera:?}", map_path.display())));
        }
        None => db.add_camera(&camera)?,
    };
    let mut record = db.build_record()?.ok_or_else(|| input("internal: build record missing"))?;
    for stage in BuildStage::ALL.into_iter().filter(|s| first.is_some_and(|f| *s >= f)) {
        let t = Instant::now();
        match stage {
            BuildStage::Extract => {
                let e = stages::extract(&mut db, &session, masks, &extractor, &poses[..n.min(poses.len())], cam_id, opts.progress)?;
                (stats.images, stats.resumed_images, stats.keypoints) = (e.images, e.resumed, e.keypoints);
            }
            BuildStage::Pairs => stats.pairs = stages::pairs(&mut db, &opts.pairs)?,
            BuildStage::Match => {
                let mo = MatchStageOptions {
                    enriched: opts.ksi,
                    matcher: matcher.clone(),
                    guided: opts.guided,
                    max_epipolar_px: opts.max_epipolar_px,
                    progress: opts.progress,
                };
                (stats.raw_matches, stats.verified_matches) = stages::match_pairs(&mut db, &camera, &mo)?;
            }
            BuildStage::Tracks => stats.tracks = stages::tracks(&mut db)?,
            BuildStage::Triangulate => {
                let ground = ground_of(&session, &poses[..n.min(poses.len())], opts.ground_tolerance)?;
                let g = ground.as_ref().zip(opts.ground_tolerance);
                let so = stages::TriangulateStageOptions {
                    triangulation: opts.triangulation,
                    ground: g,
                    completion: opts.completion,
                    enriched: opts.ksi,
                    progress: opts.progress,
                };
                let s = stages::triangulate(&mut db, &camera, &so)?;
                (stats.points, stats.mean_track_length, stats.mean_reproj_px) = (s.points, s.mean_track_length, s.mean_reproj_px);
                stats.points_per_class = s.per_class;
                stats.rejected_tracks = s.rejected;
            }
            BuildStage::Vocabulary => stages::vocabulary(&mut db, &opts.vocab)?,
        }
        record.completed = Some(stage);
        db.set_build_record(&record)?;
        stats.stages.push((stage.name().to_string(), t.elapsed().as_secs_f64()));
    }
    stats.fill_skipped(&db, first)?;
    let path = db.path().to_path_buf();
    db.close()?;
    stats.db_bytes = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
    stats.total_s = t_total.elapsed().as_secs_f64();
    Ok(stats)
}

/// The ground under the session's path, when it is wanted and the session knows its camera's
/// mounting.
fn ground_of(session: &Session, poses: &[ksi_core::StampedPose], tolerance: Option<f64>) -> Result<Option<Ground>> {
    if let Some(t) = tolerance
        && !(t.is_finite() && t >= 0.0)
    {
        return Err(input(format!("ground tolerance {t}: must be finite and >= 0")));
    }
    let (Some(_), Some(base_from_camera)) = (tolerance, crate::ground::base_from_camera(&session.meta)) else { return Ok(None) };
    let poses: Vec<ksi_core::Pose> = poses.iter().map(|p| p.world_from_camera).collect();
    Ground::from_poses(&poses, &base_from_camera)
}

/// Creates the map, or opens it to resume / re-run (checking that it was built with the same
/// extraction options); returns it with the first stage to run (`None`: the map is complete).
fn open_for_build(map_path: &Path, session_dir: &Path, extractor: &Extractor, opts: &BuildOptions) -> Result<(MapDb, Option<BuildStage>)> {
    let params = opts.params();
    let meta = MapMeta {
        feature_type: opts.feature.name().into(),
        descriptor_dim: extractor.descriptor_dim(),
        ksi_params: extractor.ksi_params(),
        encoder: extractor.encoder_identity(),
        tool_version: concat!("ksi-map ", env!("CARGO_PKG_VERSION")).into(),
        source_session: session_dir.display().to_string(),
    };
    if !map_path.exists() {
        if let Some(s) = opts.from {
            return Err(input(format!("{}: does not exist; --from {s} re-runs stages of an existing map", map_path.display())));
        }
        let db = MapDb::create(map_path, &meta)?;
        db.set_build_record(&BuildRecord { params, completed: None })?;
        return Ok((db, Some(BuildStage::Extract)));
    }
    if !opts.resume && opts.from.is_none() {
        return Err(input(format!(
            "{}: already exists; pass --resume to continue an interrupted build (or --from STAGE to re-run stages), or remove it",
            map_path.display()
        )));
    }
    let db = MapDb::open(map_path)?;
    // No record: the first build was killed right after creating the file.
    let record = db.build_record()?.unwrap_or(BuildRecord { params: params.clone(), completed: None });
    if record.params != params || db.meta().feature_type != meta.feature_type || db.meta().ksi_params != meta.ksi_params {
        return Err(input(format!(
            "{}: was built with {:?} and KSI {}; this build asks for {params:?} and KSI {}: use the same options or remove the map",
            map_path.display(),
            record.params,
            db.meta().ksi_params,
            meta.ksi_params
        )));
    }
    let next = record.completed.map_or(Some(BuildStage::Extract), BuildStage::next);
    let first = match (opts.from, next) {
        (Some(f), Some(n)) if f > n => {
            return Err(input(format!("{}: --from {f}: stage {n} has not completed yet; resume first (--resume)", map_path.display())));
        }
        (Some(f), _) => Some(f),
        (None, n) => n,
    };
    db.set_build_record(&record)?;
    Ok((db, first))
}
