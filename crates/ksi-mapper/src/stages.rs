//! The six map-build stages (hloc's layout): each a function that reads its inputs from the map
//! and replaces its output there in one transaction, so that a stage can be re-run on an
//! existing map (`ksi-map build --from match`) and an interrupted build resumes at the stage
//! that did not finish.
//!
//! - [`extract`]: session frames + masks -> images with keypoints, plain and KSI descriptors and
//!   per-keypoint labels and colours (one transaction per image; images already in the map are
//!   kept, which is what `--resume` relies on);
//! - [`pairs`]: the images' poses -> pairs (k nearest camera centres, viewing angle);
//! - [`match_pairs`]: pairs + descriptors -> matches verified against the epipolar geometry of
//!   the known poses (guided MNN by default, or the [`Matcher`] choice);
//! - [`tracks`]: verified matches -> union-find tracks, one observation per image;
//! - [`triangulate`]: tracks + poses -> labelled, coloured 3D points;
//! - [`vocabulary`]: plain descriptors -> bag-of-words vocabulary and global descriptors, and
//!   each image's VLAD over the same words.
//!
//! The extract stage also stores each image's semantic layout descriptor (from its masks, see
//! [`crate::place`]).

use std::collections::HashMap;

use ksi_core::{Camera, Class, Pose, Session, StampedPose};
use ksi_extract::{Extractor, MatchSide, Matcher};
use ksi_geom::{TriangulationOptions, View, fundamental_from_poses, sampson_px, triangulate_track};
use ksi_mapdb::{CameraId, Descriptors, ImageId, ImageRecord, KeypointInfo, MapDb, Observation, PairMatches, Point3dRecord};
use ksi_match::MatchOptions;
use nalgebra::Point2;
use rayon::prelude::*;

use crate::vocab::{VocabOptions, learn_vocabulary};
use crate::{MapperError, MaskSource, PairOptions, Result, input, pairs_from_poses};

fn colour_at(rgb: &image::RgbImage, x: f64, y: f64) -> [u8; 3] {
    let (c, r) = (x.round().clamp(0.0, rgb.width() as f64 - 1.0) as u32, y.round().clamp(0.0, rgb.height() as f64 - 1.0) as u32);
    rgb.get_pixel(c, r).0
}

/// What [`extract`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ExtractSummary {
    /// Images in the map after the stage.
    pub images: usize,
    /// Of which were already there (resume).
    pub resumed: usize,
    /// Keypoints over all images.
    pub keypoints: usize,
}

/// Stage `extract`: the first `poses.len()` frames of `session` (posed by `poses`) into the map
/// under camera `camera`; frames whose image is already in the map are kept as they are.
pub fn extract(
    db: &mut MapDb,
    session: &Session,
    masks: &dyn MaskSource,
    extractor: &Extractor,
    poses: &[StampedPose],
    camera: CameraId,
    progress: bool,
) -> Result<ExtractSummary> {
    let n = session.len().min(poses.len());
    let pb = crate::build::bar(progress, n, "extract");
    let mut out = ExtractSummary::default();
    let existing: Vec<Option<ImageId>> = (0..n).map(|i| db.image_id(&session.meta.frames[i].image)).collect::<Result<_, _>>()?;
    let todo: Vec<usize> = (0..n).filter(|&i| existing[i].is_none()).collect();
    let with_layout: std::collections::HashSet<ImageId> = db.place_descriptors("layout")?.into_iter().map(|(id, _)| id).collect();
    for &i in (0..n).filter(|&i| existing[i].is_some()).collect::<Vec<_>>().iter() {
        let id = existing[i].ok_or_else(|| input("internal: resumed image without id"))?;
        if !with_layout.contains(&id) {
            // Killed between an image and its layout descriptor: compute it now.
            let rgb = session.read_image(i)?;
            if let Some(a) = masks.masks(session, i, &rgb)? {
                db.set_place_descriptor(id, "layout", &crate::place::layout_descriptor(&a)?)?;
            }
        }
        if db.keypoint_info(id)?.is_none() {
            // Killed between an image and its labels in an older build: recompute them.
            let kps = db.keypoints(id)?;
            let rgb = session.read_image(i)?;
            let ann = masks.masks(session, i, &rgb)?;
            db.set_keypoint_info(id, &keypoint_info(extractor, ann.as_ref(), &rgb, &kps)?)?;
        }
        out.resumed += 1;
        pb.inc(1);
    }
    let chunk = (rayon::current_num_threads() * 2).max(2);
    for group in todo.chunks(chunk) {
        type Extracted = (usize, ksi_extract::ImageFeatures, Vec<KeypointInfo>, Option<Vec<f32>>);
        let done: Vec<Result<Extracted>> = group
            .par_iter()
            .map(|&i| {
                let name = &session.meta.frames[i].image;
                let rgb = session.read_image(i)?;
                let ann = masks.masks(session, i, &rgb)?;
                let f = extractor.extract(&rgb, ann.as_ref(), name)?;
                let info = f
                    .keypoints
                    .iter()
                    .zip(&f.labels)
                    .map(|(k, l)| KeypointInfo {
                        class: l.map(|l| l.0),
                        track_id: l.and_then(|l| l.1),
                        rgb: colour_at(&rgb, k.x as f64, k.y as f64),
                    })
                    .collect();
                let layout = ann.as_ref().map(crate::place::layout_descriptor).transpose()?;
                Ok((i, f, info, layout))
            })
            .collect();
        for r in done {
            let (i, f, info, layout) = r?;
            let frame = &session.meta.frames[i];
            let rec =
                ImageRecord { name: frame.image.clone(), stamp: frame.timestamp, camera, world_from_camera: poses[i].world_from_camera };
            let id = db.add_image_with_info(&rec, &f.keypoints, &f.plain, f.enriched.as_ref(), Some(info.as_slice()))?;
            if let Some(l) = layout {
                db.set_place_descriptor(id, "layout", &l)?;
            }
            pb.inc(1);
        }
    }
    pb.finish_and_clear();
    let images = db.images()?;
    out.images = images.len();
    out.keypoints = images.iter().map(|s| s.num_keypoints).sum();
    Ok(out)
}

/// Labels and colours of stored keypoints (an image resumed from a map without them).
fn keypoint_info(
    extractor: &Extractor,
    ann: Option<&ksi_core::ImageAnnotations>,
    rgb: &image::RgbImage,
    kps: &[ksi_features::Keypoint],
) -> Result<Vec<KeypointInfo>> {
    let labels = match ann {
        Some(a) => ksi_extract::instance_labels(a, &a.masks_cropped()?, kps, &extractor.options().ksi.assign)?,
        None => vec![None; kps.len()],
    };
    Ok(kps
        .iter()
        .zip(labels)
        .map(|(k, l)| KeypointInfo { class: l.map(|l| l.0), track_id: l.and_then(|l| l.1), rgb: colour_at(rgb, k.x as f64, k.y as f64) })
        .collect())
}

/// Stage `pairs`: the map images' poses -> pairs; returns their number.
pub fn pairs(db: &mut MapDb, opts: &PairOptions) -> Result<usize> {
    let images = db.images()?;
    let poses: Vec<Pose> = images.iter().map(|s| s.record.world_from_camera).collect();
    let pairs: Vec<(ImageId, ImageId)> = pairs_from_poses(&poses, opts).into_iter().map(|(a, b)| (images[a].id, images[b].id)).collect();
    db.set_pairs(&pairs)?;
    Ok(pairs.len())
}

/// One map image as the match and triangulation stages need it.
struct Posed {
    pose: Pose,
    kps: Vec<ksi_features::Keypoint>,
    pixels: Vec<Point2<f64>>,
}

fn posed(db: &MapDb) -> Result<HashMap<ImageId, Posed>> {
    let mut out = HashMap::new();
    for s in db.images()? {
        let kps = db.keypoints(s.id)?;
        let pixels = kps.iter().map(|k| Point2::new(k.x as f64, k.y as f64)).collect();
        out.insert(s.id, Posed { pose: s.record.world_from_camera, kps, pixels });
    }
    Ok(out)
}

/// Options of [`match_pairs`].
#[derive(Debug, Clone)]
pub struct MatchStageOptions {
    /// Match the KSI-enriched descriptors (else the plain ones).
    pub enriched: bool,
    /// MNN + ratio (guided) or LightGlue.
    pub matcher: Matcher,
    /// Guided MNN (see [`crate::BuildOptions::guided`]); ignored by LightGlue.
    pub guided: bool,
    /// Largest Sampson distance to the GT epipolar geometry, pixels.
    pub max_epipolar_px: f64,
    /// Progress bar.
    pub progress: bool,
}

impl Default for MatchStageOptions {
    fn default() -> Self {
        Self {
            enriched: true,
            matcher: Matcher::Mnn(MatchOptions { ratio: 0.8, mutual: true, max_distance: None }),
            guided: true,
            max_epipolar_px: 2.0,
            progress: false,
        }
    }
}

/// Stage `match`: every stored pair matched and verified against the epipolar geometry of the
/// known poses (`camera` is the map's); returns (raw, verified) match counts.
pub fn match_pairs(db: &mut MapDb, camera: &Camera, opts: &MatchStageOptions) -> Result<(usize, usize)> {
    let images = posed(db)?;
    let mut desc: HashMap<ImageId, Descriptors> = HashMap::new();
    for id in images.keys() {
        let d = db.descriptors(*id, opts.enriched)?.ok_or_else(|| {
            input(format!("{}: image {id} has no {} descriptors", db.path().display(), if opts.enriched { "enriched" } else { "plain" }))
        })?;
        desc.insert(*id, d);
    }
    let pairs = db.pairs()?;
    let size = (camera.width, camera.height);
    let pb = crate::build::bar(opts.progress, pairs.len(), "match");
    let found: Vec<Result<PairMatches>> = pairs
        .par_iter()
        .map(|&(a, b)| {
            let what = format!("images {a} and {b}");
            let (ia, ib) = (images.get(&a), images.get(&b));
            let (Some(ia), Some(ib), Some(da), Some(db_)) = (ia, ib, desc.get(&a), desc.get(&b)) else {
                return Err(input(format!("pair {a}-{b}: image not in the map")));
            };
            let f = fundamental_from_poses(camera, &ia.pose, camera, &ib.pose);
            let (raw, m) = match &opts.matcher {
                Matcher::Mnn(mnn) if opts.guided => {
                    let g = ksi_match::guided_match(&ia.pixels, da, &ib.pixels, db_, &f, opts.max_epipolar_px, mnn)
                        .map_err(|e| MapperError::Match { what: what.clone(), source: e })?;
                    (g.one_way, g.pairs)
                }
                m => {
                    let r = m.match_pair(
                        MatchSide { keypoints: &ia.kps, descriptors: da, size },
                        MatchSide { keypoints: &ib.kps, descriptors: db_, size },
                        &what,
                    )?;
                    (r.len(), r.pairs)
                }
            };
            let matches = m
                .into_iter()
                .filter(|&(qa, qb)| sampson_px(&f, &ia.pixels[qa as usize], &ib.pixels[qb as usize]) <= opts.max_epipolar_px)
                .collect();
            pb.inc(1);
            Ok(PairMatches { image1: a, image2: b, raw, matches })
        })
        .collect();
    pb.finish_and_clear();
    let found: Vec<PairMatches> = found.into_iter().collect::<Result<_>>()?;
    let raw = found.iter().map(|m| m.raw).sum();
    let verified = found.iter().map(|m| m.matches.len()).sum();
    db.set_matches(&found)?;
    Ok((raw, verified))
}

/// Stage `tracks`: verified matches -> tracks (union-find over (image, keypoint); a track keeps
/// one observation per image); returns their number.
pub fn tracks(db: &mut MapDb) -> Result<usize> {
    let images = db.images()?;
    let index: HashMap<ImageId, usize> = images.iter().enumerate().map(|(k, s)| (s.id, k)).collect();
    let mut offsets = Vec::with_capacity(images.len() + 1);
    offsets.push(0u32);
    for s in &images {
        offsets.push(offsets.last().copied().unwrap_or(0) + s.num_keypoints as u32);
    }
    let total = offsets.last().copied().unwrap_or(0) as usize;
    let mut uf = crate::UnionFind::new(total);
    let mut obs = Vec::new();
    for m in db.matches()? {
        let (Some(&a), Some(&b)) = (index.get(&m.image1), index.get(&m.image2)) else {
            return Err(input(format!("matches of {}-{}: image not in the map", m.image1, m.image2)));
        };
        for (qa, qb) in m.matches {
            if qa as usize >= images[a].num_keypoints || qb as usize >= images[b].num_keypoints {
                return Err(input(format!("matches of {}-{}: keypoint out of range", m.image1, m.image2)));
            }
            uf.union(offsets[a] + qa, offsets[b] + qb);
            obs.push((a, qa, b, qb));
        }
    }
    let mut groups: HashMap<u32, Vec<(usize, u32)>> = HashMap::new();
    for &(a, qa, b, qb) in &obs {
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
    let stored: Vec<Vec<Observation>> =
        tracks.iter().map(|t| t.iter().map(|&(img, kp)| Observation { image: images[img].id, keypoint: kp }).collect()).collect();
    db.set_tracks(&stored)?;
    Ok(stored.len())
}

/// What [`triangulate`] stored.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TriangulateSummary {
    /// Tracks not stored, per reason (`too few agreeing views`, `small angle`, `uncertain
    /// depth`, `below the ground`, `other`); empty when read back from a map.
    pub rejected: Vec<(String, usize)>,
    /// Points stored.
    pub points: usize,
    /// Mean track length of the stored points.
    pub mean_track_length: f64,
    /// Mean reprojection error of the stored points, pixels.
    pub mean_reproj_px: f64,
    /// Points labelled with an instance, per class name.
    pub per_class: Vec<(String, usize)>,
}

/// Why a track gave no point.
fn rejection_reason(e: &ksi_geom::GeomError) -> &'static str {
    use ksi_geom::GeomError as G;
    match e {
        G::TooFewInliers { .. } | G::TooFewPoints { .. } => "too few agreeing views",
        G::SmallAngle { .. } => "small angle",
        G::UncertainDepth { .. } => "uncertain depth",
        _ => "other",
    }
}

/// Options of [`triangulate`].
#[derive(Clone, Copy)]
pub struct TriangulateStageOptions<'a> {
    /// The final triangulation's filters.
    pub triangulation: TriangulationOptions,
    /// The ground and the tolerance below it (see [`crate::ground`]); `None`: no ground filter.
    pub ground: Option<(&'a crate::ground::Ground, f64)>,
    /// Complete the tracks first (see [`crate::complete`]); `None`: the tracks as matched.
    pub completion: Option<crate::CompletionOptions>,
    /// The descriptors the pairs were matched with (KSI-enriched or plain), for the completion.
    pub enriched: bool,
    /// Progress bar.
    pub progress: bool,
}

/// Stage `triangulate`: tracks (completed, see [`crate::complete`]) + known poses -> 3D points
/// (replacing any), each coloured with the mean of its observations and labelled with their
/// majority instance; points below the ground are dropped.
pub fn triangulate(db: &mut MapDb, camera: &Camera, so: &TriangulateStageOptions<'_>) -> Result<TriangulateSummary> {
    let (opts, ground, progress) = (&so.triangulation, so.ground, so.progress);
    let images = posed(db)?;
    let mut info: HashMap<ImageId, Vec<KeypointInfo>> = HashMap::new();
    for id in images.keys() {
        let i = db.keypoint_info(*id)?.ok_or_else(|| input(format!("{}: image {id} has no keypoint labels", db.path().display())))?;
        info.insert(*id, i);
    }
    let mut tracks = db.tracks()?;
    if let Some(co) = &so.completion {
        tracks = complete(db, camera, &images, tracks, opts, co, so.enriched)?;
    }
    let pb = crate::build::bar(progress, tracks.len(), "triangulate");
    let outcomes: Vec<std::result::Result<Point3dRecord, &'static str>> = tracks
        .par_iter()
        .map(|track| {
            pb.inc(1);
            let tri = triangulate_track(&views_of(track, &images, camera).ok_or("other")?, opts).map_err(|e| rejection_reason(&e))?;
            if ground.is_some_and(|(g, tol)| g.is_below(&tri.point, tol)) {
                return Err("below the ground");
            }
            let obs: Vec<Observation> = track.iter().zip(&tri.inliers).filter(|(_, ok)| **ok).map(|(o, _)| *o).collect();
            if obs.len() < 2 {
                return Err("too few agreeing views");
            }
            let mut rgb = [0u32; 3];
            let mut votes: HashMap<Option<(Class, Option<u64>)>, usize> = HashMap::new();
            for o in &obs {
                let k = info.get(&o.image).and_then(|i| i.get(o.keypoint as usize)).ok_or("other")?;
                for (acc, v) in rgb.iter_mut().zip(k.rgb) {
                    *acc += v as u32;
                }
                *votes.entry(k.class.map(|c| (c, k.track_id))).or_default() += 1;
            }
            let m = obs.len() as u32;
            // Majority over the observations (background counts as a vote); ties go to the
            // labelled side with the lower class/track for determinism.
            let label = votes.into_iter().max_by(|a, b| a.1.cmp(&b.1).then_with(|| b.0.cmp(&a.0))).and_then(|(l, _)| l);
            Ok(Point3dRecord {
                xyz: tri.point,
                rgb: [(rgb[0] / m) as u8, (rgb[1] / m) as u8, (rgb[2] / m) as u8],
                error: tri.mean_reproj_px,
                class: label.map(|l| l.0),
                track_id: label.and_then(|l| l.1),
                observations: obs,
            })
        })
        .collect();
    pb.finish_and_clear();
    let mut rejected: std::collections::BTreeMap<&'static str, usize> = Default::default();
    let mut points = Vec::with_capacity(outcomes.len());
    for o in outcomes {
        match o {
            Ok(p) => points.push(p),
            Err(why) => *rejected.entry(why).or_default() += 1,
        }
    }
    db.clear_points()?;
    db.add_points(&points)?;
    let mut summary = point_summary(&points);
    summary.rejected = rejected.into_iter().map(|(k, n)| (k.to_string(), n)).collect();
    Ok(summary)
}

/// The views of a track (`None` if an observation names no image or keypoint of the map).
fn views_of<'a>(track: &[Observation], images: &HashMap<ImageId, Posed>, camera: &'a Camera) -> Option<Vec<View<'a>>> {
    track
        .iter()
        .map(|o| {
            let im = images.get(&o.image)?;
            Some(View { camera, world_from_camera: im.pose, pixel: *im.pixels.get(o.keypoint as usize)? })
        })
        .collect()
}

/// The tracks completed by projection search ([`crate::complete`]), from a first two-view
/// triangulation of each.
fn complete(
    db: &MapDb,
    camera: &Camera,
    images: &HashMap<ImageId, Posed>,
    tracks: Vec<Vec<Observation>>,
    opts: &TriangulationOptions,
    co: &crate::CompletionOptions,
    enriched: bool,
) -> Result<Vec<Vec<Observation>>> {
    let mut desc: HashMap<ImageId, Descriptors> = HashMap::new();
    for id in images.keys() {
        let d = db.descriptors(*id, enriched)?.ok_or_else(|| input(format!("{}: image {id} has no descriptors", db.path().display())))?;
        desc.insert(*id, d);
    }
    let dref: HashMap<ImageId, &Descriptors> = desc.iter().map(|(k, v)| (*k, v)).collect();
    let Some(max_distance) = crate::complete::match_distance_quantile(&db.matches()?, &dref, co.distance_quantile) else {
        return Ok(tracks);
    };
    let mut neighbours: HashMap<ImageId, Vec<ImageId>> = HashMap::new();
    for (a, b) in db.pairs()? {
        neighbours.entry(a).or_default().push(b);
        neighbours.entry(b).or_default().push(a);
    }
    let first = TriangulationOptions { min_views: 2, max_depth_std: f64::INFINITY, ..*opts };
    let points: Vec<Option<nalgebra::Point3<f64>>> =
        tracks.par_iter().map(|track| triangulate_track(&views_of(track, images, camera)?, &first).ok().map(|t| t.point)).collect();
    let cimages: HashMap<ImageId, crate::complete::CompletionImage<'_>> = images
        .iter()
        .filter_map(|(id, im)| {
            Some((
                *id,
                crate::complete::CompletionImage { cam_from_world: im.pose.inverse(), pixels: &im.pixels, descriptors: desc.get(id)? },
            ))
        })
        .collect();
    Ok(crate::complete::complete_tracks(&tracks, &points, camera, &cimages, &neighbours, max_distance, co))
}

/// Counts, means and labels of stored points.
pub fn point_summary(points: &[Point3dRecord]) -> TriangulateSummary {
    let mut out = TriangulateSummary { points: points.len(), ..Default::default() };
    if !points.is_empty() {
        out.mean_track_length = points.iter().map(|p| p.observations.len()).sum::<usize>() as f64 / points.len() as f64;
        out.mean_reproj_px = points.iter().map(|p| p.error).sum::<f64>() / points.len() as f64;
    }
    let mut per_class: std::collections::BTreeMap<&'static str, usize> = Default::default();
    for p in points {
        if let Some(c) = p.class {
            *per_class.entry(c.name()).or_default() += 1;
        }
    }
    out.per_class = per_class.into_iter().map(|(c, n)| (c.to_string(), n)).collect();
    out
}

/// Stage `vocabulary`: k-means words over the plain descriptors and every image's global
/// descriptor (replacing any).
pub fn vocabulary(db: &mut MapDb, opts: &VocabOptions) -> Result<()> {
    let mut plain: Vec<(ImageId, Descriptors)> = Vec::new();
    for s in db.images()? {
        let p = db.descriptors(s.id, false)?.ok_or_else(|| input(format!("internal: image {} has no plain descriptors", s.id)))?;
        plain.push((s.id, p));
    }
    let (vocab, globals) = learn_vocabulary(&plain.iter().map(|(_, d)| d).collect::<Vec<_>>(), opts)?;
    let globals: Vec<(ImageId, Vec<f32>)> = plain.iter().map(|(id, _)| *id).zip(globals).collect();
    let vlads: Vec<(ImageId, Vec<f32>)> = plain.par_iter().map(|(id, d)| (*id, crate::vocab::vlad(&vocab, d))).collect();
    db.set_vocabulary(&vocab, &globals)?;
    db.set_place_descriptors("vlad", &vlads)?;
    Ok(())
}
