//! `ksi-loc query`: localise every frame of a session against a map.
//!
//! Per query: features (+ KSI when asked; the map must hold enriched descriptors), retrieval of
//! the top-k map images (nearest centres to a pose prior through a kiddo k-d tree, or highest
//! cosine similarity of the bag-of-words global descriptors), matching against each retrieved
//! image (MNN + ratio over only those of its keypoints that observe a 3D point, so that the
//! ratio test is not lost to keypoints that could never give a correspondence; a query keypoint
//! matched to several points keeps the closest descriptor), PnP
//! RANSAC (`ksi_geom::pnp_ransac`). A query that fails gets status `failed` with the reason and
//! NO pose: there is no fallback to the retrieved image's pose.
//!
//! **Places compete.** On a repeating row, retrieval returns images of several places (the same
//! posts and trunks every few metres). The retrieved images are grouped into places (map centres
//! chained within [`QueryOptions::place_radius_m`]) and PnP runs once per place, on that place's
//! correspondences only. The pose with the most inliers wins; its confidence is `1 - second /
//! best`, where `second` is the inlier count of the best pose more than
//! [`QueryOptions::place_radius_m`] from it. When `second >= ambiguity_ratio * best` the query is
//! `ambiguous`: no pose, both hypotheses in the log (a robot must not act on either). When the
//! top-k images form one place, the best-ranked place beyond it further down the ranking (to
//! 3 x top-k, at most as many images) is solved too: on the periodic rows retrieval often
//! returns only the wrong repeat, and its 12-20 inliers then went unchallenged. A rival whose
//! PnP fell short of the inlier minimum still counts with its RANSAC support. (Also solving the
//! place the map finds most like the lone one by layout changed nothing on seed 23, and was
//! left out.)
//!
//! The pose prior `gps` is synthetic: the GT camera centre plus isotropic horizontal Gaussian
//! noise of `sigma` metres (seeded), standing in for a GNSS fix.

use std::collections::HashMap;
use std::num::NonZeroUsize;
use std::path::Path;
use std::time::Instant;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use ksi_core::{Camera, Class, Pose, Session};
use ksi_geom::{PnpOptions, pnp_ransac};
use ksi_mapdb::{Descriptors, MapDb};
use ksi_match::MatchOptions;
use nalgebra::{Point2, Point3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use serde::{Deserialize, Serialize};

use ksi_extract::{ExtractOptions, MatchSide, Matcher, MatcherKind};

use crate::place::{Retrieval, layout_descriptor, rank};
use crate::vocab::{global_descriptor, vlad};
use crate::{Extractor, FeatureKind, MaskSource, Result, SiftSettings, input};

/// Where retrieval starts from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Prior {
    /// No prior: bag-of-words retrieval.
    None,
    /// The session's own GNSS (`gnss.csv`, world frame): the fix nearest each frame's stamp
    /// within 0.5 s; a frame without one (a dropout) falls back to bag-of-words retrieval.
    Gnss,
    /// Synthetic GNSS: GT centre + horizontal Gaussian noise of `sigma_m` metres.
    Gps {
        /// Noise standard deviation per horizontal axis, metres.
        sigma_m: f64,
        /// Noise seed.
        seed: u64,
    },
}

/// Options of [`localise_session`].
#[derive(Debug, Clone, PartialEq)]
pub struct QueryOptions {
    /// Match with the KSI-enriched descriptors.
    pub ksi: bool,
    /// Retrieval prior.
    pub prior: Prior,
    /// How map images are ranked without a prior (and for a GNSS dropout).
    pub retrieval: Retrieval,
    /// Map images retrieved per query.
    pub top_k: usize,
    /// Keypoints per query image.
    pub max_keypoints: usize,
    /// MNN + ratio.
    pub matching: MatchOptions,
    /// MNN or LightGlue.
    pub matcher: MatcherKind,
    /// The LightGlue ONNX model.
    pub matcher_model: Option<std::path::PathBuf>,
    /// The learned extractor's model, overriding the one the map names.
    pub extractor_model: Option<std::path::PathBuf>,
    /// The trained mask encoder the map was built with (KSI); its name must match the map's.
    pub mask_encoder: Option<ksi_extract::SharedEncoder>,
    /// PnP RANSAC.
    pub pnp: PnpOptions,
    /// Use at most this many frames (0 = all).
    pub frames: usize,
    /// Retrieved map images whose centres chain within this distance are one place, metres;
    /// poses further apart are distinct hypotheses.
    pub place_radius_m: f64,
    /// A query whose second-best distinct place has at least this share of the best one's
    /// inliers is `ambiguous`.
    pub ambiguity_ratio: f64,
    /// Progress bar on stderr.
    pub progress: bool,
}

impl Default for QueryOptions {
    fn default() -> Self {
        Self {
            ksi: false,
            prior: Prior::None,
            retrieval: Retrieval::Bow,
            top_k: 5,
            max_keypoints: 2000,
            matching: MatchOptions { ratio: 0.8, mutual: true, max_distance: None },
            matcher: MatcherKind::Mnn,
            matcher_model: None,
            extractor_model: None,
            mask_encoder: None,
            pnp: PnpOptions::default(),
            frames: 0,
            place_radius_m: 3.0,
            ambiguity_ratio: 0.8,
            progress: false,
        }
    }
}

/// Outcome of one query.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QueryStatus {
    /// A pose was estimated.
    Localised,
    /// No pose (see the reason).
    Failed,
    /// Two distinct places fit about equally well: no pose (see `hypotheses`).
    Ambiguous,
}

/// One place's PnP answer to a query.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Hypothesis {
    /// world_from_camera `[tx, ty, tz, qx, qy, qz, qw]`.
    pub pose: [f64; 7],
    /// PnP inliers.
    pub inliers: usize,
    /// The place's retrieved map images.
    pub images: Vec<String>,
}

/// Which trunk a localised query is next to (from the map's labelled points; checked against
/// GT by `ksi-eval`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SemanticAnswer {
    /// Track id of the nearest trunk instance in the map (per-axis median of its points).
    pub trunk_track: Option<u64>,
    /// Horizontal distance from the estimated camera centre to that trunk, metres.
    pub distance_m: Option<f64>,
}

/// One query's result (one line of the per-query log).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct QueryResult {
    /// Frame index in the session.
    pub frame: usize,
    /// Image path.
    pub image: String,
    /// Stamp, seconds.
    pub stamp: f64,
    /// Localised or failed.
    pub status: QueryStatus,
    /// Why it failed (or `null`).
    pub reason: Option<String>,
    /// Retrieved map images, best first.
    pub retrieved: Vec<String>,
    /// Keypoints in the query.
    pub keypoints: usize,
    /// 2D-3D correspondences given to PnP.
    pub matches: usize,
    /// PnP inliers.
    pub inliers: usize,
    /// Wall time of the query (features, retrieval, matching, PnP), milliseconds.
    pub time_ms: f64,
    /// The parts of `time_ms`.
    pub stages_ms: QueryStages,
    /// Estimated world_from_camera `[tx, ty, tz, qx, qy, qz, qw]` (only when localised).
    pub pose: Option<[f64; 7]>,
    /// Semantic answer.
    pub semantic: Option<SemanticAnswer>,
    /// `1 - second / best` inliers of the best distinct other place (1 when no other place
    /// gave a pose; `null` when no place did).
    #[serde(default)]
    pub confidence: Option<f64>,
    /// The PnP answer of every retrieved place, most inliers first.
    #[serde(default)]
    pub hypotheses: Vec<Hypothesis>,
    /// With `--sequence`: the single-frame answer and what the sequence made of it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sequence: Option<crate::sequence::SequenceNote>,
    /// Inlier correspondences: (query pixel, map image index, map pixel), for the match figure.
    #[serde(skip)]
    pub inlier_pairs: Vec<(Point2<f64>, usize, Point2<f64>)>,
    /// Estimated pose.
    #[serde(skip)]
    pub world_from_camera: Option<Pose>,
}

/// Where a query's time went, milliseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct QueryStages {
    /// Reading and decoding the image and its masks.
    pub read: f64,
    /// Keypoints, descriptors and KSI enrichment.
    pub features: f64,
    /// Retrieval of the top-k map images.
    pub retrieval: f64,
    /// Matching against the retrieved images' 3D-point keypoints.
    pub matching: f64,
    /// PnP RANSAC and refinement.
    pub pnp: f64,
}

impl QueryResult {
    /// A result read back from one line of the per-query log (`ksi-loc query --resume`): the
    /// line's extra fields (GT scores) are ignored, and the pose is rebuilt from `pose`. The
    /// inlier correspondences of the match figure are not in the log and stay empty.
    pub fn from_log_line(line: &str) -> std::result::Result<Self, String> {
        let mut r: QueryResult = serde_json::from_str(line).map_err(|e| e.to_string())?;
        // A sequence-revised line gives back its single-frame answer (the sequence is re-run).
        if let Some(n) = r.sequence.take() {
            r.status = n.single_status;
            r.pose = n.single_pose;
            r.reason = n.single_reason;
            r.semantic = n.single_semantic;
            r.inliers = n.single_inliers;
        }
        r.with_pose_rebuilt()
    }

    /// A result read back from one line of the per-query log as it was written: a
    /// sequence-revised line keeps the sequence's answer (its single-frame answer stays in
    /// [`QueryResult::sequence`]). For scoring a finished run (`ksi eval loc`).
    pub fn from_log_line_as_written(line: &str) -> std::result::Result<Self, String> {
        let r: QueryResult = serde_json::from_str(line).map_err(|e| e.to_string())?;
        r.with_pose_rebuilt()
    }

    fn with_pose_rebuilt(mut self) -> std::result::Result<Self, String> {
        let r = &mut self;
        r.world_from_camera = match r.pose {
            Some([tx, ty, tz, qx, qy, qz, qw]) => {
                let q = nalgebra::Quaternion::new(qw, qx, qy, qz);
                if !(q.norm() > 0.5 && [tx, ty, tz].iter().all(|v| v.is_finite())) {
                    return Err(format!("frame {}: pose {:?} is not a pose", r.frame, r.pose));
                }
                Some(Pose::from_parts(nalgebra::Translation3::new(tx, ty, tz), nalgebra::UnitQuaternion::from_quaternion(q)))
            }
            None => None,
        };
        if (r.status == QueryStatus::Localised) != r.world_from_camera.is_some() {
            return Err(format!("frame {}: status {:?} does not agree with the pose", r.frame, r.status));
        }
        Ok(self)
    }
}

/// Pose as `[tx, ty, tz, qx, qy, qz, qw]`.
pub(crate) fn pose7(p: &Pose) -> [f64; 7] {
    let t = p.translation.vector;
    let q = p.rotation.quaternion();
    [t.x, t.y, t.z, q.i, q.j, q.k, q.w]
}

struct MapImage {
    name: String,
    pose: Pose,
    keypoints: Vec<Point2<f64>>,
    /// Descriptors of the keypoints that observe a 3D point only (row `k` is keypoint
    /// `rows[k].0`, observing point `rows[k].1`): a query is matched against these, so the ratio
    /// test compares candidates that can become 2D-3D correspondences instead of losing to
    /// keypoints without a point.
    desc: Descriptors,
    /// Per descriptor row: (keypoint index, point index).
    rows: Vec<(u32, usize)>,
    /// The keypoints of those rows (for LightGlue).
    row_keypoints: Vec<ksi_features::Keypoint>,
}

/// A map loaded for localisation.
pub struct LocalisedMap {
    /// The map's camera.
    pub camera: Camera,
    images: Vec<MapImage>,
    /// Point positions.
    pub points: Vec<Point3<f64>>,
    /// Point labels.
    pub labels: Vec<(Option<Class>, Option<u64>)>,
    vocab: Option<ksi_mapdb::Vocabulary>,
    globals: Vec<Vec<f32>>,
    /// Per image its VLAD and layout descriptors (empty where the map has none).
    vlads: Vec<Vec<f32>>,
    layouts: Vec<Vec<f32>>,
    /// Horizontal image centres (a GNSS prior's height is its least certain axis).
    tree: ImmutableKdTree<f64, 2>,
    /// Trunk instances: (track id, per-axis median of their points).
    trunks: Vec<(u64, Point3<f64>)>,
    /// Feature type of the map.
    pub feature: FeatureKind,
    /// SIFT settings the map was built with (its build record; OpenCV's defaults for a map
    /// without one).
    pub sift: SiftSettings,
    /// The learned extractor's model the map was built with.
    pub extractor_model: Option<std::path::PathBuf>,
    /// The map's mask encoder identity (its `encoder` metadata).
    pub encoder: String,
    enriched: bool,
}

impl LocalisedMap {
    /// Loads the map with its plain or enriched descriptors.
    pub fn load(db: &MapDb, enriched: bool) -> Result<Self> {
        let path = db.path().display().to_string();
        let feature = FeatureKind::from_name(&db.meta().feature_type)
            .ok_or_else(|| input(format!("{path}: feature type `{}` is not one ksi-loc knows", db.meta().feature_type)))?;
        let record = db.build_record()?;
        if let Some(r) = record.as_ref().filter(|r| !r.is_complete()) {
            let state = r.completed.map_or("none".to_string(), |s| s.to_string());
            return Err(input(format!("{path}: the build did not finish (last completed stage: {state}); run `ksi-map build --resume`")));
        }
        let sift = match &record {
            Some(r) => {
                let s = SiftSettings { first_octave: r.params.sift_first_octave, contrast_threshold: r.params.sift_contrast_threshold };
                s.validate().map_err(|e| input(format!("{path}: build record: {e}")))?;
                s
            }
            None => SiftSettings::default(),
        };
        let extractor_model = record.and_then(|r| r.params.extractor_model).map(std::path::PathBuf::from);
        let camera = db.cameras()?.into_iter().next().map(|c| c.1).ok_or_else(|| input(format!("{path}: the map has no camera")))?;
        let stored = db.images()?;
        if stored.is_empty() {
            return Err(input(format!("{path}: the map has no images")));
        }
        let points = db.points3d()?;
        let index_of: HashMap<i64, usize> = points.iter().enumerate().map(|(k, p)| (p.id.0, k)).collect();
        let mut images = Vec::with_capacity(stored.len());
        let mut id_to_index = HashMap::new();
        for s in &stored {
            let desc = db.descriptors(s.id, enriched)?.ok_or_else(|| {
                input(format!(
                    "{path}: image `{}` has no KSI descriptors (the map was built with --no-ksi); query with --no-ksi",
                    s.record.name
                ))
            })?;
            let kps = db.keypoints(s.id)?;
            let keypoints: Vec<Point2<f64>> = kps.iter().map(|k| Point2::new(k.x as f64, k.y as f64)).collect();
            let rows_total = desc.rows();
            let mut rows: Vec<(u32, usize)> = db
                .observations_of_image(s.id)?
                .into_iter()
                .filter_map(|(kp, pid)| index_of.get(&pid.0).map(|&k| (kp, k)))
                .filter(|&(kp, _)| (kp as usize) < rows_total.min(keypoints.len()))
                .collect();
            rows.sort_unstable();
            rows.dedup_by_key(|r| r.0);
            let sel: Vec<u32> = rows.iter().map(|r| r.0).collect();
            id_to_index.insert(s.id, images.len());
            images.push(MapImage {
                name: s.record.name.clone(),
                pose: s.record.world_from_camera,
                keypoints,
                desc: desc.select_rows(&sel).map_err(|e| input(format!("{path}: image `{}`: {e}", s.record.name)))?,
                row_keypoints: sel.iter().map(|&k| kps[k as usize]).collect(),
                rows,
            });
        }
        let vocab = db.vocabulary()?;
        let by_image = |rows: Vec<(ksi_mapdb::ImageId, Vec<f32>)>| {
            let mut out = vec![Vec::new(); images.len()];
            for (id, g) in rows {
                if let Some(&k) = id_to_index.get(&id) {
                    out[k] = g;
                }
            }
            out
        };
        let globals = by_image(db.global_descriptors()?);
        let vlads = by_image(db.place_descriptors("vlad")?);
        let layouts = by_image(db.place_descriptors("layout")?);
        let centres: Vec<[f64; 2]> = images.iter().map(|m| [m.pose.translation.vector.x, m.pose.translation.vector.y]).collect();
        let tree = ImmutableKdTree::new_from_slice(&centres).map_err(|e| input(format!("{path}: k-d tree of image centres: {e:?}")))?;
        let trunks = trunk_positions(points.iter().map(|p| &p.record));
        Ok(Self {
            camera,
            images,
            labels: points.iter().map(|p| (p.record.class, p.record.track_id)).collect(),
            points: points.into_iter().map(|p| p.record.xyz).collect(),
            vocab,
            globals,
            vlads,
            layouts,
            tree,
            trunks,
            feature,
            sift,
            extractor_model,
            encoder: db.meta().encoder.clone(),
            enriched,
        })
    }

    /// Number of map images.
    pub fn num_images(&self) -> usize {
        self.images.len()
    }

    /// Name and pose of map image `k`.
    pub fn image(&self, k: usize) -> (&str, &Pose) {
        (&self.images[k].name, &self.images[k].pose)
    }

    /// Trunk instances of the map: (track id, per-axis median of its points).
    pub fn trunks(&self) -> &[(u64, Point3<f64>)] {
        &self.trunks
    }

    /// The top-k map images for a query: by the prior's horizontal distance when there is one,
    /// else by the `retrieval` descriptor (the query's masks are needed for the layout).
    fn retrieve(
        &self,
        plain: &Descriptors,
        ann: Option<&ksi_core::ImageAnnotations>,
        prior: Option<Point3<f64>>,
        retrieval: Retrieval,
        top_k: usize,
    ) -> Result<Vec<usize>> {
        let k = top_k.clamp(1, self.images.len());
        if let Some(c) = prior {
            let n = NonZeroUsize::new(k).unwrap_or(NonZeroUsize::MIN);
            return Ok(self
                .tree
                .query(&[c.x, c.y])
                .nearest_n::<SquaredEuclidean<f64>>(n)
                .execute()
                .into_iter()
                .map(|r| r.item as usize)
                .collect());
        }
        let no = |what: &str| {
            input(format!("the map has no {what} descriptors; rebuild it (ksi-map build), or give a pose prior (--prior gnss)"))
        };
        Ok(match retrieval {
            Retrieval::Bow => {
                let vocab = self.vocab.as_ref().ok_or_else(|| no("bag-of-words"))?;
                rank(&self.globals, &global_descriptor(vocab, plain), k)
            }
            Retrieval::Vlad => {
                let vocab = self.vocab.as_ref().ok_or_else(|| no("VLAD"))?;
                if self.vlads.iter().all(Vec::is_empty) {
                    return Err(no("VLAD"));
                }
                rank(&self.vlads, &vlad(vocab, plain), k)
            }
            Retrieval::Layout => {
                if self.layouts.iter().all(Vec::is_empty) {
                    return Err(no("layout (it was built without masks)"));
                }
                let ann = ann.ok_or_else(|| {
                    input("--retrieval layout needs the query's masks (the session's annotations, or `ksi segment` first)")
                })?;
                rank(&self.layouts, &layout_descriptor(ann)?, k)
            }
        })
    }

    /// Nearest trunk instance to a position: (track id, horizontal distance).
    pub fn nearest_trunk(&self, p: &Point3<f64>) -> Option<(u64, f64)> {
        self.trunks.iter().map(|(t, c)| (*t, ((c.x - p.x).powi(2) + (c.y - p.y).powi(2)).sqrt())).min_by(|a, b| a.1.total_cmp(&b.1))
    }
}

/// The map's trunk instances: (track id, per-axis median of the points labelled with it that
/// are seen in at least [`INSTANCE_MIN_VIEWS`] views), by track id; a trunk with no such point
/// is not placed. A median, not a mean: the few mistriangulated points far behind or in front
/// drag a mean (a median 0.5 m on the default world). Multi-view points only: two views along
/// an epipolar line cannot check a match's depth, a third can (seed-23 March map: trunks within
/// 0.1 m of their GT position 89 % from all points, 97 % from these; a trunk placed by its one
/// two-view point was 3 m off and named as the nearest at three poses).
pub fn trunk_positions<'a>(points: impl IntoIterator<Item = &'a ksi_mapdb::Point3dRecord>) -> Vec<(u64, Point3<f64>)> {
    let mut acc: std::collections::BTreeMap<u64, [Vec<f64>; 3]> = Default::default();
    for p in points {
        if let (Some(Class::Trunk), Some(t)) = (p.class, p.track_id)
            && p.observations.len() >= INSTANCE_MIN_VIEWS
        {
            let a = acc.entry(t).or_default();
            for (v, x) in a.iter_mut().zip([p.xyz.x, p.xyz.y, p.xyz.z]) {
                v.push(x);
            }
        }
    }
    acc.into_iter()
        .filter_map(|(t, [mut xs, mut ys, mut zs])| {
            Some((t, Point3::new(ksi_core::stats::median(&mut xs)?, ksi_core::stats::median(&mut ys)?, ksi_core::stats::median(&mut zs)?)))
        })
        .collect()
}

/// Fewest views of the points that place an instance (see [`trunk_positions`]).
pub const INSTANCE_MIN_VIEWS: usize = 3;

/// How far down the retrieval ranking (times `top_k`) a rival place is looked for.
const RIVAL_DEPTH: usize = 3;

/// Localises frames `0..n` of `session_dir` against the map at `map_path` (scoring against GT
/// is `ksi-eval`'s).
pub fn localise_session(session_dir: &Path, map_path: &Path, masks: &dyn MaskSource, opts: &QueryOptions) -> Result<Vec<QueryResult>> {
    let session = Session::open(session_dir)?;
    // Features, poses and PnP assume one camera: a folder of mixed image sizes is refused by name.
    session.require_one_size()?;
    let db = MapDb::open_read_only(map_path)?;
    let map = LocalisedMap::load(&db, opts.ksi)?;
    drop(db);
    localise_with(&session, &map, masks, opts)
}

/// [`localise_session`] with an opened session and a loaded map: per frame the stages read,
/// features, retrieval, 2D-3D matching, PnP and the semantic answer.
pub fn localise_with(session: &Session, map: &LocalisedMap, masks: &dyn MaskSource, opts: &QueryOptions) -> Result<Vec<QueryResult>> {
    let mut out = Vec::new();
    localise_each(session, map, masks, opts, &|_| false, &mut |r| {
        out.push(r);
        Ok(())
    })?;
    Ok(out)
}

/// [`localise_with`] as a stream: each result is handed to `sink` as soon as it is computed (so a
/// caller can write it before the next query runs), and frames for which `done` is true are
/// skipped (a resumed run). The synthetic GPS prior draws its noise for skipped frames too, so a
/// resumed run gives every remaining frame the same prior as an uninterrupted one.
pub fn localise_each(
    session: &Session,
    map: &LocalisedMap,
    masks: &dyn MaskSource,
    opts: &QueryOptions,
    done: &dyn Fn(usize) -> bool,
    sink: &mut dyn FnMut(QueryResult) -> Result<()>,
) -> Result<()> {
    let gt = check_query_inputs(session, map, opts)?;
    let fixes = match opts.prior {
        Prior::Gnss => session.read_gnss()?,
        _ => None,
    };
    let localiser = Localiser::new(map, opts, session.camera().clone())?;
    let n = if opts.frames > 0 { opts.frames.min(session.len()) } else { session.len() };
    let mut rng = match opts.prior {
        Prior::Gps { seed, .. } => ChaCha8Rng::seed_from_u64(seed),
        Prior::None | Prior::Gnss => ChaCha8Rng::seed_from_u64(0),
    };
    let pb = crate::build::bar(opts.progress, n, "queries");
    for i in 0..n {
        // GT only feeds the synthetic GPS prior; results carry no GT.
        let gt_pose = gt.as_ref().map(|g| g[i].world_from_camera);
        let prior = match (opts.prior, gt_pose) {
            (Prior::Gps { sigma_m, .. }, Some(p)) => {
                let c = p.translation.vector;
                let (dx, dy) = (gauss(&mut rng) * sigma_m, gauss(&mut rng) * sigma_m);
                Some(Point3::new(c.x + dx, c.y + dy, c.z))
            }
            (Prior::Gnss, _) => {
                fixes.as_deref().and_then(|f| ksi_core::gnss::fix_at(f, session.meta.frames[i].timestamp, 0.5)).map(|f| Point3::from(f.xyz))
            }
            _ => None,
        };
        if !done(i) {
            sink(localiser.localise_frame(session, masks, i, prior)?)?;
        }
        pb.inc(1);
    }
    pb.finish_and_clear();
    Ok(())
}

/// Localises one frame of `session` against `map`, with an optional position prior (world
/// metres). The result carries no GT (scoring is `ksi-eval`'s).
pub fn localise_frame(
    session: &Session,
    map: &LocalisedMap,
    masks: &dyn MaskSource,
    frame: usize,
    prior: Option<Point3<f64>>,
    opts: &QueryOptions,
) -> Result<QueryResult> {
    if frame >= session.len() {
        return Err(input(format!("{}: frame {frame} of {} frames", session.root().display(), session.len())));
    }
    check_query_inputs(session, map, opts)?;
    let localiser = Localiser::new(map, opts, session.camera().clone())?;
    localiser.localise_frame(session, masks, frame, prior)
}

/// Checks that the session can be localised against the map with `opts`; returns its GT poses.
fn check_query_inputs(session: &Session, map: &LocalisedMap, opts: &QueryOptions) -> Result<Option<Vec<ksi_core::StampedPose>>> {
    if opts.ksi != map.enriched {
        return Err(input("internal: map loaded with the other descriptor kind"));
    }
    let gt = session.read_poses()?;
    if opts.prior == Prior::Gnss && !session.gnss_path().exists() {
        return Err(input(format!(
            "{}: --prior gnss needs the session's GNSS fixes in {} (timestamp,x,y,z,sigma_m in the world frame)",
            session.root().display(),
            session.gnss_path().display()
        )));
    }
    if matches!(opts.prior, Prior::Gps { .. }) && gt.is_none() {
        return Err(input(format!(
            "{}: --prior gps needs poses.tum: the synthetic GPS prior is the GT centre plus noise",
            session.root().display()
        )));
    }
    if session.camera().width != map.camera.width || session.camera().height != map.camera.height {
        return Err(input(format!(
            "{}: images are {}x{} but the map's camera is {}x{}",
            session.root().display(),
            session.camera().width,
            session.camera().height,
            map.camera.width,
            map.camera.height
        )));
    }
    Ok(gt)
}

/// A 2D-3D correspondence: query keypoint, descriptor distance, point, map image, map keypoint.
#[derive(Debug, Clone, Copy)]
struct Correspondence {
    query: u32,
    distance: f32,
    point: usize,
    image: usize,
    keypoint: u32,
}

/// The per-query stages, with the extractor and matcher built once.
struct Localiser<'a> {
    map: &'a LocalisedMap,
    opts: &'a QueryOptions,
    extractor: Extractor,
    matcher: Matcher,
    /// The query session's camera (PnP).
    camera: Camera,
}

impl<'a> Localiser<'a> {
    fn new(map: &'a LocalisedMap, opts: &'a QueryOptions, camera: Camera) -> Result<Self> {
        let model = opts.extractor_model.clone().or_else(|| map.extractor_model.clone());
        let eo = ExtractOptions::new(map.feature, opts.max_keypoints)
            .with_sift(map.sift)
            .with_ksi(opts.ksi)
            .with_model(model)
            .with_mask_encoder(opts.mask_encoder.clone());
        let extractor = Extractor::new(eo)?;
        if opts.ksi && extractor.encoder_identity() != map.encoder {
            return Err(input(format!(
                "the map's KSI descriptors come from the mask encoder `{}`, but the query uses `{}`{}",
                map.encoder,
                extractor.encoder_identity(),
                if map.encoder.starts_with("trained") { " (give the map's --encoder)" } else { " (drop --encoder)" }
            )));
        }
        let matcher = Matcher::new(opts.matcher, opts.matching, opts.matcher_model.as_deref())?;
        Ok(Self { map, opts, extractor, matcher, camera })
    }

    /// Localises frame `i` (read, features, retrieval, matching, PnP, semantic answer).
    fn localise_frame(&self, session: &Session, masks: &dyn MaskSource, i: usize, prior: Option<Point3<f64>>) -> Result<QueryResult> {
        let t = Instant::now();
        let mut stages = QueryStages::default();
        let mut ts = Instant::now();
        let mut lap = || {
            let ms = ts.elapsed().as_secs_f64() * 1000.0;
            ts = Instant::now();
            ms
        };
        let frame = &session.meta.frames[i];
        let rgb = session.read_image(i)?;
        let ann = masks.masks(session, i, &rgb)?;
        stages.read = lap();
        let f = self.extractor.extract(&rgb, ann.as_ref(), &frame.image)?;
        let desc = f.descriptors(self.opts.ksi).ok_or_else(|| input("internal: enriched descriptors missing"))?;
        stages.features = lap();
        let ranked = self.map.retrieve(&f.plain, ann.as_ref(), prior, self.opts.retrieval, self.opts.top_k.saturating_mul(RIVAL_DEPTH))?;
        let retrieved = &ranked[..self.opts.top_k.max(1).min(ranked.len())];
        stages.retrieval = lap();
        // One PnP per place: correspondences of a place's images only; a lone place gets a rival.
        let mut places = self.places(retrieved);
        if let [only] = places.as_slice() {
            places.extend(self.rival_place(only, &ranked[retrieved.len()..]));
        }
        let mut tried = Vec::with_capacity(places.len());
        for place in &places {
            let corr = self.correspondences(&f.keypoints, desc, place, &frame.image)?;
            stages.matching += lap();
            let pixels: Vec<Point2<f64>> = corr.iter().map(|c| pixels_of(&f.keypoints, c.query)).collect();
            let pnp = self.solve(&corr, &pixels);
            stages.pnp += lap();
            tried.push((place, corr, pixels, pnp));
        }
        let matches = tried.iter().map(|t| t.1.len()).max().unwrap_or(0);
        let mut r = QueryResult {
            frame: i,
            image: frame.image.clone(),
            stamp: frame.timestamp,
            status: QueryStatus::Failed,
            reason: None,
            retrieved: retrieved.iter().map(|&k| self.map.images[k].name.clone()).collect(),
            keypoints: f.keypoints.len(),
            matches,
            inliers: 0,
            time_ms: t.elapsed().as_secs_f64() * 1000.0,
            stages_ms: stages,
            pose: None,
            confidence: None,
            hypotheses: Vec::new(),
            sequence: None,
            semantic: None,
            inlier_pairs: Vec::new(),
            world_from_camera: None,
        };
        let mut solved: Vec<_> = tried.iter().filter_map(|(place, corr, px, p)| p.as_ref().ok().map(|p| (*place, corr, px, p))).collect();
        solved.sort_by_key(|s| std::cmp::Reverse(s.3.num_inliers));
        r.hypotheses = solved
            .iter()
            .map(|(place, _, _, p)| Hypothesis {
                pose: pose7(&p.world_from_camera),
                inliers: p.num_inliers,
                images: place.iter().map(|&k| self.map.images[k].name.clone()).collect(),
            })
            .collect();
        let Some(&(_, corr, pixels, best)) = solved.first() else {
            // No place gave a pose: the reason of the place with the most correspondences.
            r.reason = tried.iter().max_by_key(|t| t.1.len()).and_then(|t| t.3.as_ref().err().map(|e| e.0.clone()));
            return Ok(r);
        };
        let centre = |p: &Pose| Point3::from(p.translation.vector);
        let c0 = centre(&best.world_from_camera);
        let at = |p: &Pose| format!("({:.1}, {:.1})", p.translation.vector.x, p.translation.vector.y);
        // The best distinct rival: a solved pose beyond the place radius, or a place whose PnP
        // fell short of the inlier minimum (its RANSAC support still counts: 12 inliers against
        // a rival's 10 is no certainty).
        let solved_rival = solved
            .iter()
            .skip(1)
            .find(|s| (centre(&s.3.world_from_camera) - c0).norm() > self.opts.place_radius_m)
            .map(|s| (s.3.num_inliers, at(&s.3.world_from_camera)));
        let failed_rival = tried
            .iter()
            .filter_map(|(place, _, _, p)| p.as_ref().err().map(|e| (e.1, place)))
            .max_by_key(|(n, _)| *n)
            .map(|(n, place)| (n, format!("the place of {}", place.first().map_or("?", |&k| self.map.images[k].name.as_str()))));
        let second = match (solved_rival, failed_rival) {
            (Some(a), Some(b)) => Some(if b.0 > a.0 { b } else { a }),
            (a, b) => a.or(b),
        };
        r.inliers = best.num_inliers;
        r.confidence = Some(1.0 - second.as_ref().map_or(0, |s| s.0) as f64 / best.num_inliers.max(1) as f64);
        if let Some((n2, where2)) = &second
            && *n2 as f64 >= self.opts.ambiguity_ratio * best.num_inliers as f64
        {
            r.status = QueryStatus::Ambiguous;
            r.reason =
                Some(format!("two places fit: {} inliers at {}, {n2} inliers at {where2}", best.num_inliers, at(&best.world_from_camera)));
            return Ok(r);
        }
        r.status = QueryStatus::Localised;
        r.pose = Some(pose7(&best.world_from_camera));
        r.world_from_camera = Some(best.world_from_camera);
        r.inlier_pairs = corr
            .iter()
            .zip(pixels)
            .zip(&best.inliers)
            .filter(|(_, ok)| **ok)
            .map(|((c, px), _)| (*px, c.image, self.map.images[c.image].keypoints[c.keypoint as usize]))
            .collect();
        let near = self.map.nearest_trunk(&c0);
        r.semantic = Some(SemanticAnswer { trunk_track: near.map(|n| n.0), distance_m: near.map(|n| n.1) });
        Ok(r)
    }

    /// The best-ranked place among `rest` (retrieval order) that lies beyond `place_radius_m` of
    /// every image of `place`, with at most as many images: the competitor a lone place is
    /// tested against, so that a query matching one of two repeating places is not called
    /// certain only because retrieval returned the other one alone.
    fn rival_place(&self, place: &[usize], rest: &[usize]) -> Option<Vec<usize>> {
        let centre = |k: usize| self.map.images[k].pose.translation.vector;
        let apart: Vec<usize> =
            rest.iter().copied().filter(|&k| place.iter().all(|&m| (centre(k) - centre(m)).norm() > self.opts.place_radius_m)).collect();
        let mut first = self.places(&apart).into_iter().next()?;
        first.truncate(place.len().max(1));
        Some(first)
    }

    /// The retrieved images grouped into places: single-linkage chains of map centres within
    /// `place_radius_m`, in retrieval order (the best-ranked image's place first).
    fn places(&self, retrieved: &[usize]) -> Vec<Vec<usize>> {
        let centre = |k: usize| self.map.images[k].pose.translation.vector;
        let mut label: Vec<Option<usize>> = vec![None; retrieved.len()];
        let mut out: Vec<Vec<usize>> = Vec::new();
        for a in 0..retrieved.len() {
            if label[a].is_some() {
                continue;
            }
            let id = out.len();
            label[a] = Some(id);
            let mut members = vec![a];
            let mut k = 0;
            while k < members.len() {
                let m = members[k];
                for b in 0..retrieved.len() {
                    if label[b].is_none() && (centre(retrieved[b]) - centre(retrieved[m])).norm() <= self.opts.place_radius_m {
                        label[b] = Some(id);
                        members.push(b);
                    }
                }
                k += 1;
            }
            members.sort_unstable();
            out.push(members.into_iter().map(|k| retrieved[k]).collect());
        }
        out
    }

    /// 2D-3D correspondences: the query matched against each retrieved image's keypoints that
    /// observe a point; a query keypoint matched to several points keeps the closest
    /// descriptor. Sorted by query keypoint.
    fn correspondences(
        &self,
        keypoints: &[ksi_features::Keypoint],
        desc: &Descriptors,
        retrieved: &[usize],
        name: &str,
    ) -> Result<Vec<Correspondence>> {
        let size = (self.map.camera.width, self.map.camera.height);
        let mut best: HashMap<u32, Correspondence> = HashMap::new();
        for &r in retrieved {
            let m = &self.map.images[r];
            if m.rows.is_empty() {
                continue;
            }
            let matches = self.matcher.match_pair(
                MatchSide { keypoints, descriptors: desc, size },
                MatchSide { keypoints: &m.row_keypoints, descriptors: &m.desc, size },
                &format!("{name} against map image `{}`", m.name),
            )?;
            for (&(q, row), &d) in matches.pairs.iter().zip(&matches.distances) {
                let (t, p) = m.rows[row as usize];
                let e = best.entry(q).or_insert(Correspondence { query: q, distance: f32::INFINITY, point: p, image: r, keypoint: t });
                if d < e.distance {
                    *e = Correspondence { query: q, distance: d, point: p, image: r, keypoint: t };
                }
            }
        }
        let mut corr: Vec<Correspondence> = best.into_values().collect();
        corr.sort_by_key(|c| c.query);
        Ok(corr)
    }

    /// PnP RANSAC on the correspondences (`pixels` are their query pixels); the error says why
    /// there is no pose.
    /// PnP on a place's correspondences; the error carries the reason and the best RANSAC
    /// support found (0 unless PnP fell short of its inlier minimum).
    fn solve(&self, corr: &[Correspondence], pixels: &[Point2<f64>]) -> std::result::Result<ksi_geom::PnpResult, (String, usize)> {
        if corr.len() < 4 {
            return Err((format!("{} 2D-3D correspondences, PnP needs at least 4", corr.len()), 0));
        }
        let world_pts: Vec<Point3<f64>> = corr.iter().map(|c| self.map.points[c.point]).collect();
        pnp_ransac(&self.camera, &world_pts, pixels, &self.opts.pnp).map_err(|e| {
            let support = match e {
                ksi_geom::GeomError::TooFewInliers { got, .. } => got,
                _ => 0,
            };
            (format!("PnP: {e}"), support)
        })
    }
}

fn pixels_of(kps: &[ksi_features::Keypoint], k: u32) -> Point2<f64> {
    Point2::new(kps[k as usize].x as f64, kps[k as usize].y as f64)
}

/// Standard normal draw (Box-Muller).
fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random_range(f64::EPSILON..1.0);
    let u2: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// The per-query log: one JSON object per line.
pub fn query_log(results: &[QueryResult]) -> String {
    let mut s = String::new();
    for r in results {
        s.push_str(&serde_json::to_string(r).unwrap_or_default());
        s.push('\n');
    }
    s
}

/// The localised queries as TUM poses (failed queries are left out, never given a pose).
pub fn localised_poses(results: &[QueryResult]) -> Vec<ksi_core::StampedPose> {
    results.iter().filter_map(|r| r.world_from_camera.map(|p| ksi_core::StampedPose { timestamp: r.stamp, world_from_camera: p })).collect()
}
