//! `ksi-map build`: a session with known poses -> a map database.
//!
//! Stages (each timed): features (decode, masks, SIFT/ORB, KSI, one transaction per image),
//! pairs (k nearest camera centres), matching + verification (MNN + ratio on the enriched
//! descriptors when KSI is on, then the Sampson distance to the GT epipolar geometry), tracks
//! (union-find), triangulation (`ksi_geom::triangulate_track`: angle, depth and reprojection
//! filters), point write (one transaction), vocabulary (k-means + global descriptors).
//!
//! Resume: images already committed are not extracted again (their keypoints and descriptors
//! are read back; labels and colours are recomputed from the masks and the image, which is
//! cheap); matching, triangulation and the vocabulary are always redone (points are cleared
//! first), so an interrupted build resumed with the same options gives the same map.

use std::collections::HashMap;
use std::path::Path;
use std::time::Instant;

use indicatif::ProgressBar;
use ksi_core::{Camera, Class, Pose, Session};
use ksi_geom::{TriangulationOptions, View, triangulate_track};
use ksi_mapdb::{Descriptors, ImageId, ImageRecord, MapDb, MapMeta, Observation, Point3dRecord};
use ksi_match::MatchOptions;
use nalgebra::{Matrix3, Point2, Vector3};
use rayon::prelude::*;
use serde::Serialize;

use crate::extract::{match_descriptors, to_map_keypoint};
use crate::vocab::{VocabOptions, learn_vocabulary};
use crate::{Extractor, FeatureKind, KsiOptions, MapperError, MaskSource, PairOptions, Result, SiftSettings, input, pairs_from_poses};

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
    /// Retrieval vocabulary.
    pub vocab: VocabOptions,
    /// Continue an interrupted build in an existing map file.
    pub resume: bool,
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
            frames: 0,
            pairs: PairOptions::default(),
            matching: MatchOptions { ratio: 0.8, mutual: true, max_distance: None },
            max_epipolar_px: 2.0,
            guided: true,
            triangulation: TriangulationOptions::default(),
            vocab: VocabOptions::default(),
            resume: false,
            progress: false,
        }
    }
}

impl BuildOptions {
    /// The options that shape the map (a resumed build must use the same), as JSON.
    fn identity(&self) -> serde_json::Value {
        serde_json::json!({
            "feature": self.feature.name(),
            "ksi": self.ksi,
            "max_keypoints": self.max_keypoints,
            "frames": self.frames,
            "sift": { "first_octave": self.sift.first_octave, "contrast_threshold": self.sift.contrast_threshold },
        })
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

/// What the later stages need of each image.
struct ImageData {
    id: ImageId,
    pose: Pose,
    keypoints: Vec<Point2<f64>>,
    /// Descriptors matched (enriched with KSI).
    desc: Descriptors,
    labels: Vec<Option<(Class, Option<u64>)>>,
    colours: Vec<[u8; 3]>,
}

pub(crate) fn bar(progress: bool, len: usize, what: &str) -> ProgressBar {
    ksi_core::progress::bar(progress, len, "", what)
}

fn colour_at(rgb: &image::RgbImage, x: f64, y: f64) -> [u8; 3] {
    let (c, r) = (x.round().clamp(0.0, rgb.width() as f64 - 1.0) as u32, y.round().clamp(0.0, rgb.height() as f64 - 1.0) as u32);
    rgb.get_pixel(c, r).0
}

/// Labels of keypoints from annotations (all classes, same tolerance as KSI).
fn labels_of(
    ann: Option<&ksi_core::ImageAnnotations>,
    kps: &[ksi_features::Keypoint],
    radius: u32,
) -> Result<Vec<Option<(Class, Option<u64>)>>> {
    match ann {
        Some(a) if !a.instances.is_empty() => {
            let raster = ksi_semantic::InstanceRaster::from_raw(a.width, a.height, a.index_raster()?)
                .map_err(|e| MapperError::Semantic { image: a.image.clone(), source: e })?;
            Ok(ksi_semantic::assign_keypoints(&raster, kps, &ksi_semantic::AssignOptions { radius })
                .into_iter()
                .map(|o| o.and_then(|k| a.instances.get(k as usize)).map(|i| (i.class, i.track_id)))
                .collect())
        }
        _ => Ok(vec![None; kps.len()]),
    }
}

/// Fundamental matrix taking pixels of camera 1 to epipolar lines of camera 2.
pub(crate) fn fundamental(c1: &Camera, p1: &Pose, c2: &Camera, p2: &Pose) -> Matrix3<f64> {
    let cam2_from_cam1 = p2.inverse() * p1;
    let t = cam2_from_cam1.translation.vector;
    let tx = Matrix3::new(0.0, -t.z, t.y, t.z, 0.0, -t.x, -t.y, t.x, 0.0);
    let e = tx * cam2_from_cam1.rotation.to_rotation_matrix().matrix();
    let k1 = c1.k_matrix().try_inverse().unwrap_or_else(Matrix3::identity);
    let k2 = c2.k_matrix().try_inverse().unwrap_or_else(Matrix3::identity);
    k2.transpose() * e * k1
}

/// Sampson distance (pixels) of a correspondence to the epipolar geometry `f`.
pub(crate) fn sampson_px(f: &Matrix3<f64>, a: &Point2<f64>, b: &Point2<f64>) -> f64 {
    let x1 = Vector3::new(a.x, a.y, 1.0);
    let x2 = Vector3::new(b.x, b.y, 1.0);
    let fx1 = f * x1;
    let ftx2 = f.transpose() * x2;
    let num = x2.dot(&fx1);
    let den = fx1.x * fx1.x + fx1.y * fx1.y + ftx2.x * ftx2.x + ftx2.y * ftx2.y;
    if den <= 0.0 { f64::INFINITY } else { (num * num / den).sqrt() }
}

/// Distance between two descriptor rows: L2 for floats, Hamming bits for bytes.
fn row_distance(a: &Descriptors, i: usize, b: &Descriptors, j: usize) -> f32 {
    let dim = a.dim;
    match (a.as_f32(), b.as_f32(), a.as_u8(), b.as_u8()) {
        (Some(x), Some(y), _, _) => {
            let (x, y) = (&x[i * dim..(i + 1) * dim], &y[j * dim..(j + 1) * dim]);
            x.iter().zip(y).map(|(p, q)| (p - q) * (p - q)).sum::<f32>().sqrt()
        }
        (_, _, Some(x), Some(y)) => {
            let (x, y) = (&x[i * dim..(i + 1) * dim], &y[j * dim..(j + 1) * dim]);
            x.iter().zip(y).map(|(p, q)| (p ^ q).count_ones()).sum::<u32>() as f32
        }
        _ => f32::INFINITY,
    }
}

/// Guided matching (see [`BuildOptions::guided`]): for each keypoint of A, its nearest and
/// second-nearest descriptor among B's keypoints within `max_px` (Sampson) of its epipolar line;
/// kept when the ratio test passes and, with `opts.mutual`, A's keypoint is also the nearest of
/// B's among A's candidates for it. Returns (one-way ratio passes, kept pairs).
pub(crate) fn guided_match(
    ka: &[Point2<f64>],
    da: &Descriptors,
    kb: &[Point2<f64>],
    db: &Descriptors,
    f: &Matrix3<f64>,
    max_px: f64,
    opts: &MatchOptions,
) -> std::result::Result<(usize, Vec<(u32, u32)>), String> {
    if da.dim != db.dim || da.dtype() != db.dtype() {
        return Err(format!("descriptor kinds differ ({} vs {} wide)", da.dim, db.dim));
    }
    let (na, nb) = (da.len_elements() / da.dim.max(1), db.len_elements() / db.dim.max(1));
    if na != ka.len() || nb != kb.len() {
        return Err(format!("{na}/{nb} descriptor rows for {}/{} keypoints", ka.len(), kb.len()));
    }
    let lines_a: Vec<Vector3<f64>> = ka.iter().map(|p| f * Vector3::new(p.x, p.y, 1.0)).collect();
    let lines_b: Vec<Vector3<f64>> = kb.iter().map(|p| f.transpose() * Vector3::new(p.x, p.y, 1.0)).collect();
    let max2 = max_px * max_px;
    // Best of each B keypoint over A (for the mutual check): (distance, index).
    let mut best_b = vec![(f32::INFINITY, u32::MAX); nb];
    let mut best_a = vec![(f32::INFINITY, f32::INFINITY, u32::MAX); na];
    for i in 0..na {
        let l = lines_a[i];
        let la2 = l.x * l.x + l.y * l.y;
        for j in 0..nb {
            let x2 = Vector3::new(kb[j].x, kb[j].y, 1.0);
            let num = x2.dot(&l);
            let lb = lines_b[j];
            let den = la2 + lb.x * lb.x + lb.y * lb.y;
            if den <= 0.0 || num * num > max2 * den {
                continue;
            }
            let d = row_distance(da, i, db, j);
            let e = &mut best_a[i];
            if d < e.0 {
                *e = (d, e.0, j as u32);
            } else if d < e.1 {
                e.1 = d;
            }
            if d < best_b[j].0 {
                best_b[j] = (d, i as u32);
            }
        }
    }
    let mut raw = 0;
    let mut out = Vec::new();
    for (i, &(d1, d2, j)) in best_a.iter().enumerate() {
        if j == u32::MAX {
            continue;
        }
        if opts.ratio < 1.0 && d2.is_finite() && d1 >= opts.ratio * d2 {
            continue;
        }
        if opts.max_distance.is_some_and(|m| d1 > m) {
            continue;
        }
        raw += 1;
        if opts.mutual && best_b[j as usize].1 != i as u32 {
            continue;
        }
        out.push((i as u32, j));
    }
    Ok((raw, out))
}

/// Builds (or, with `opts.resume`, continues) the map of `session_dir` in `map_path`.
pub fn build_map(session_dir: &Path, map_path: &Path, masks: &dyn MaskSource, opts: &BuildOptions) -> Result<BuildStats> {
    let t_total = Instant::now();
    let mut stats = BuildStats::default();
    let stage = |stats: &mut BuildStats, name: &str, t: Instant| stats.stages.push((name.to_string(), t.elapsed().as_secs_f64()));
    let session = Session::open(session_dir)?;
    let poses = session.read_poses()?.ok_or_else(|| {
        input(format!("{}: no poses.tum: `ksi-map build` triangulates from known poses and needs one", session_dir.display()))
    })?;
    let n = if opts.frames > 0 { opts.frames.min(session.len()) } else { session.len() };
    if n < 2 {
        return Err(input(format!("{}: {n} frame(s); a map needs at least 2", session_dir.display())));
    }
    let extractor = Extractor::new(opts.feature, opts.max_keypoints, KsiOptions { enabled: opts.ksi, ..KsiOptions::default() })?
        .with_sift(opts.sift)?;
    let camera = session.camera().clone();
    let meta = MapMeta {
        feature_type: opts.feature.name().into(),
        descriptor_dim: opts.feature.dim(),
        ksi_params: extractor.ksi_params(),
        encoder: extractor.encoder_identity(),
        tool_version: concat!("ksi-map ", env!("CARGO_PKG_VERSION")).into(),
        source_session: session_dir.display().to_string(),
    };
    let identity = opts.identity().to_string();
    let mut db = if map_path.exists() {
        if !opts.resume {
            return Err(input(format!(
                "{}: already exists; pass --resume to continue an interrupted build, or remove it",
                map_path.display()
            )));
        }
        let db = MapDb::open(map_path)?;
        let stored = db.metadata("build_options")?.unwrap_or_default();
        // An empty `build_options` means the first build was killed right after creating the file.
        if (!stored.is_empty() && stored != identity)
            || db.meta().feature_type != meta.feature_type
            || db.meta().ksi_params != meta.ksi_params
        {
            return Err(input(format!(
                "{}: was built with options {stored} and KSI {}; this build asks for {identity} and KSI {}: resume with the same options or remove the map",
                map_path.display(),
                db.meta().ksi_params,
                meta.ksi_params
            )));
        }
        if stored.is_empty() {
            db.set_metadata("build_options", &identity)?;
        }
        if db.metadata("feature_options")?.is_none() {
            db.set_metadata("feature_options", &opts.sift.to_json())?;
        }
        db
    } else {
        let db = MapDb::create(map_path, &meta)?;
        db.set_metadata("build_options", &identity)?;
        db.set_metadata("feature_options", &opts.sift.to_json())?;
        db
    };
    db.set_metadata("build_state", "features")?;
    let cam_id = match db.cameras()?.first() {
        Some((id, c)) if *c == camera => *id,
        Some((id, c)) => {
            return Err(input(format!("{}: camera {id} is {c:?}, but the session's camera is {camera:?}", map_path.display())));
        }
        None => db.add_camera(&camera)?,
    };

    // ------------------------------------------------------------ features
    let t = Instant::now();
    let pb = bar(opts.progress, n, "features");
    let mut images: Vec<ImageData> = Vec::with_capacity(n);
    let chunk = (rayon::current_num_threads() * 2).max(2);
    let frames: Vec<usize> = (0..n).collect();
    let existing: Vec<Option<ImageId>> = (0..n).map(|i| db.image_id(&session.meta.frames[i].image)).collect::<Result<_, _>>()?;
    type Extracted = (usize, Option<ImageId>, Option<crate::ImageFeatures>, Vec<[u8; 3]>);
    for group in frames.chunks(chunk) {
        let done: Vec<Result<Extracted>> = group
            .par_iter()
            .map(|&i| {
                if let Some(id) = existing[i] {
                    return Ok((i, Some(id), None, Vec::new()));
                }
                let name = session.meta.frames[i].image.clone();
                let rgb = session.read_image(i)?;
                let ann = masks.masks(&session, i, &rgb)?;
                let gray = image::DynamicImage::ImageRgb8(rgb.clone()).to_luma8();
                let f = extractor.extract(&gray, ann.as_ref(), &name)?;
                let colours = f.keypoints.iter().map(|k| colour_at(&rgb, k.x as f64, k.y as f64)).collect();
                Ok((i, None, Some(f), colours))
            })
            .collect();
        for r in done {
            let (i, existing, feats, colours) = r?;
            let frame = &session.meta.frames[i];
            let data = match (existing, feats) {
                (None, Some(f)) => {
                    let rec = ImageRecord {
                        name: frame.image.clone(),
                        stamp: frame.timestamp,
                        camera: cam_id,
                        world_from_camera: poses[i].world_from_camera,
                    };
                    let kps: Vec<ksi_mapdb::Keypoint> = f.keypoints.iter().map(to_map_keypoint).collect();
                    let id = db.add_image(&rec, &kps, &f.plain, f.enriched.as_ref())?;
                    let desc = if opts.ksi { f.enriched.clone().unwrap_or_else(|| f.plain.clone()) } else { f.plain.clone() };
                    ImageData {
                        id,
                        pose: poses[i].world_from_camera,
                        keypoints: f.keypoints.iter().map(|k| Point2::new(k.x as f64, k.y as f64)).collect(),
                        desc,
                        labels: f.labels,
                        colours,
                    }
                }
                (Some(id), _) => {
                    stats.resumed_images += 1;
                    resumed_image(&db, &session, masks, i, id, poses[i].world_from_camera, opts)?
                }
                (None, None) => return Err(input("internal: image without features")),
            };
            stats.keypoints += data.keypoints.len();
            images.push(data);
            pb.inc(1);
        }
    }
    pb.finish_and_clear();
    stats.images = images.len();
    stage(&mut stats, "features + KSI + write", t);

    // ------------------------------------------------------------ pairs
    let t = Instant::now();
    let image_poses: Vec<Pose> = images.iter().map(|d| d.pose).collect();
    let pairs = pairs_from_poses(&image_poses, &opts.pairs);
    stats.pairs = pairs.len();
    stage(&mut stats, "pairs", t);

    // ------------------------------------------------------------ matching + verification
    let t = Instant::now();
    let pb = bar(opts.progress, pairs.len(), "matching");
    let matched: Vec<Result<(usize, Vec<(usize, u32, usize, u32)>)>> = pairs
        .par_iter()
        .map(|&(a, b)| {
            let (da, db_) = (&images[a], &images[b]);
            let f = fundamental(&camera, &da.pose, &camera, &db_.pose);
            let (raw, m) = if opts.guided {
                guided_match(&da.keypoints, &da.desc, &db_.keypoints, &db_.desc, &f, opts.max_epipolar_px, &opts.matching)
                    .map_err(|e| input(format!("matching images {} and {}: {e}", da.id, db_.id)))?
            } else {
                let m = match_descriptors(&da.desc, &db_.desc, &opts.matching, &format!("images {} and {}", da.id, db_.id))?;
                (m.len(), m.pairs)
            };
            let ok: Vec<(usize, u32, usize, u32)> = m
                .iter()
                .filter(|&&(qa, qb)| sampson_px(&f, &da.keypoints[qa as usize], &db_.keypoints[qb as usize]) <= opts.max_epipolar_px)
                .map(|&(qa, qb)| (a, qa, b, qb))
                .collect();
            pb.inc(1);
            Ok((raw, ok))
        })
        .collect();
    pb.finish_and_clear();
    let mut verified = Vec::new();
    for r in matched {
        let (raw, ok) = r?;
        stats.raw_matches += raw;
        verified.extend(ok);
    }
    stats.verified_matches = verified.len();
    stage(&mut stats, "matching + verification", t);

    // ------------------------------------------------------------ tracks
    let t = Instant::now();
    let mut offsets = Vec::with_capacity(images.len() + 1);
    offsets.push(0u32);
    for d in &images {
        offsets.push(offsets.last().copied().unwrap_or(0) + d.keypoints.len() as u32);
    }
    let total = *offsets.last().unwrap_or(&0) as usize;
    let mut uf = crate::UnionFind::new(total);
    for &(a, qa, b, qb) in &verified {
        uf.union(offsets[a] + qa, offsets[b] + qb);
    }
    let mut groups: HashMap<u32, Vec<(usize, u32)>> = HashMap::new();
    for &(a, qa, b, qb) in &verified {
        for (img, kp) in [(a, qa), (b, qb)] {
            let root = uf.find(offsets[img] + kp);
            groups.entry(root).or_default().push((img, kp));
        }
    }
    let mut tracks: Vec<Vec<(usize, u32)>> = groups
        .into_values()
        .map(|mut g| {
            g.sort_unstable();
            g.dedup();
            // One observation per image: a track through two keypoints of one image is
            // ambiguous there; keep the first and let triangulation's filters judge the rest.
            g.dedup_by_key(|o| o.0);
            g
        })
        .filter(|g| g.len() >= 2)
        .collect();
    tracks.sort_unstable();
    stats.tracks = tracks.len();
    stage(&mut stats, "tracks", t);

    // ------------------------------------------------------------ triangulation
    let t = Instant::now();
    let pb = bar(opts.progress, tracks.len(), "triangulation");
    let points: Vec<Point3dRecord> = tracks
        .par_iter()
        .filter_map(|track| {
            pb.inc(1);
            let views: Vec<View<'_>> = track
                .iter()
                .map(|&(img, kp)| View { camera: &camera, world_from_camera: images[img].pose, pixel: images[img].keypoints[kp as usize] })
                .collect();
            let tri = triangulate_track(&views, &opts.triangulation).ok()?;
            let obs: Vec<(usize, u32)> = track.iter().zip(&tri.inliers).filter(|(_, ok)| **ok).map(|(o, _)| *o).collect();
            if obs.len() < 2 {
                return None;
            }
            let mut rgb = [0u32; 3];
            let mut votes: HashMap<Option<(Class, Option<u64>)>, usize> = HashMap::new();
            for &(img, kp) in &obs {
                let c = images[img].colours[kp as usize];
                for k in 0..3 {
                    rgb[k] += c[k] as u32;
                }
                *votes.entry(images[img].labels[kp as usize]).or_default() += 1;
            }
            let m = obs.len() as u32;
            // Majority over the observations (background counts as a vote); ties go to the
            // labelled side with the lower class/track for determinism.
            let label = votes.into_iter().max_by(|a, b| a.1.cmp(&b.1).then_with(|| b.0.cmp(&a.0))).and_then(|(l, _)| l);
            Some(Point3dRecord {
                xyz: tri.point,
                rgb: [(rgb[0] / m) as u8, (rgb[1] / m) as u8, (rgb[2] / m) as u8],
                error: tri.mean_reproj_px,
                class: label.map(|l| l.0),
                track_id: label.and_then(|l| l.1),
                observations: obs.iter().map(|&(img, kp)| Observation { image: images[img].id, keypoint: kp }).collect(),
            })
        })
        .collect();
    pb.finish_and_clear();
    stage(&mut stats, "triangulation", t);

    let t = Instant::now();
    db.clear_points()?;
    db.add_points(&points)?;
    db.set_metadata("build_state", "points")?;
    stats.points = points.len();
    if !points.is_empty() {
        stats.mean_track_length = points.iter().map(|p| p.observations.len()).sum::<usize>() as f64 / points.len() as f64;
        stats.mean_reproj_px = points.iter().map(|p| p.error).sum::<f64>() / points.len() as f64;
    }
    let mut per_class: std::collections::BTreeMap<&'static str, usize> = Default::default();
    for p in &points {
        if let Some(c) = p.class {
            *per_class.entry(c.name()).or_default() += 1;
        }
    }
    stats.points_per_class = per_class.into_iter().map(|(c, n)| (c.to_string(), n)).collect();
    stage(&mut stats, "write points", t);

    // ------------------------------------------------------------ vocabulary
    let t = Instant::now();
    let mut plain: Vec<(ImageId, Descriptors)> = Vec::with_capacity(images.len());
    for d in &images {
        let p = db.descriptors(d.id, false)?.ok_or_else(|| input(format!("internal: image {} has no plain descriptors", d.id)))?;
        plain.push((d.id, p));
    }
    let (vocab, globals) = learn_vocabulary(&plain.iter().map(|(_, d)| d).collect::<Vec<_>>(), &opts.vocab)?;
    let globals: Vec<(ImageId, Vec<f32>)> = plain.iter().map(|(id, _)| *id).zip(globals).collect();
    db.set_vocabulary(&vocab, &globals)?;
    db.set_metadata("build_state", "complete")?;
    stage(&mut stats, "vocabulary", t);

    let path = db.path().to_path_buf();
    db.close()?;
    stats.db_bytes = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
    stats.total_s = t_total.elapsed().as_secs_f64();
    Ok(stats)
}

fn resumed_image(
    db: &MapDb,
    session: &Session,
    masks: &dyn MaskSource,
    i: usize,
    id: ImageId,
    pose: Pose,
    opts: &BuildOptions,
) -> Result<ImageData> {
    let kps: Vec<ksi_features::Keypoint> = db.keypoints(id)?.iter().map(crate::extract::from_map_keypoint).collect();
    let desc = db.descriptors(id, opts.ksi)?.ok_or_else(|| {
        input(format!("{}: image {id} has no {} descriptors", db.path().display(), if opts.ksi { "enriched" } else { "plain" }))
    })?;
    let rgb = session.read_image(i)?;
    let ann = masks.masks(session, i, &rgb)?;
    let labels = labels_of(ann.as_ref(), &kps, KsiOptions::default().assign.radius)?;
    let colours = kps.iter().map(|k| colour_at(&rgb, k.x as f64, k.y as f64)).collect();
    Ok(ImageData { id, pose, keypoints: kps.iter().map(|k| Point2::new(k.x as f64, k.y as f64)).collect(), desc, labels, colours })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point3, Translation3, UnitQuaternion};

    #[test]
    fn sampson_distance_is_zero_for_true_correspondences_and_grows_off_the_line() {
        let cam = Camera::pinhole(640, 360, 350.0, 350.0, 320.0, 180.0);
        let p1 = Pose::identity();
        let p2 = Pose::from_parts(Translation3::new(0.3, 0.05, 0.4), UnitQuaternion::from_euler_angles(0.02, -0.1, 0.03));
        let f = fundamental(&cam, &p1, &cam, &p2);
        for xyz in [[0.5, -0.2, 5.0], [-1.0, 0.3, 3.0], [0.1, 0.1, 9.0]] {
            let w = Point3::from(xyz);
            let a = cam.project(&(p1.inverse() * w)).expect("in front");
            let b = cam.project(&(p2.inverse() * w)).expect("in front");
            assert!(sampson_px(&f, &a, &b) < 1e-6, "true match");
            let off = Point2::new(b.x, b.y + 10.0);
            let d = sampson_px(&f, &a, &off);
            assert!(d > 2.0 && d < 10.01, "10 px off in y: {d}");
        }
    }

    #[test]
    fn guided_matching_keeps_true_matches_that_a_look_alike_off_the_epipolar_line_hides() {
        let cam = Camera::pinhole(640, 360, 350.0, 350.0, 320.0, 180.0);
        let p1 = Pose::identity();
        let p2 = Pose::from_parts(Translation3::new(0.5, 0.0, 0.2), UnitQuaternion::from_euler_angles(0.0, 0.05, 0.0));
        let f = fundamental(&cam, &p1, &cam, &p2);
        let world = [[0.5, -0.2, 5.0], [-1.0, 0.3, 3.0], [0.1, 0.4, 9.0], [1.2, 0.1, 6.0]];
        let ka: Vec<Point2<f64>> = world.iter().map(|w| cam.project(&(p1.inverse() * Point3::from(*w))).expect("front")).collect();
        let mut kb: Vec<Point2<f64>> = world.iter().map(|w| cam.project(&(p2.inverse() * Point3::from(*w))).expect("front")).collect();
        // Descriptors: one-hot rows; B gets, for each point, a twin with the same descriptor 40 px
        // below its true position (a repeated trunk elsewhere in the image).
        let dim = 8;
        let row = |k: usize| (0..dim).map(|d| if d == k { 1.0f32 } else { 0.0 }).collect::<Vec<f32>>();
        let da = Descriptors::f32(dim, (0..4).flat_map(row).collect());
        let twins: Vec<Point2<f64>> = kb.iter().map(|p| Point2::new(p.x, p.y + 40.0)).collect();
        kb.extend(twins);
        let db = Descriptors::f32(dim, (0..8).flat_map(|k| row(k % 4)).collect());
        let opts = MatchOptions { ratio: 0.8, mutual: true, max_distance: None };
        // Unguided: every query has two equally good candidates, the ratio test rejects all.
        let unguided = match_descriptors(&da, &db, &opts, "test").expect("match");
        assert!(unguided.pairs.is_empty(), "{:?}", unguided.pairs);
        // Guided: the twin is off the epipolar line, the true match survives.
        let (raw, m) = guided_match(&ka, &da, &kb, &db, &f, 2.0, &opts).expect("guided");
        assert_eq!(raw, 4);
        assert_eq!(m, vec![(0, 0), (1, 1), (2, 2), (3, 3)]);
        // Mismatched inputs are errors, not panics.
        assert!(guided_match(&ka[..3], &da, &kb, &db, &f, 2.0, &opts).is_err());
    }
}
