//! Track completion before the final triangulation (part of the `triangulate` stage).
//!
//! The union-find tracks hold only the observations that some pair's matching linked; on the
//! vineyard the ratio test drops many correct matches between repeated trunks, so most tracks
//! have two views, and two views along an epipolar line cannot check a match's depth. Here each
//! track's first point is projected into the map images paired with its images (the pair
//! stage's neighbours) that it does not observe yet; the keypoint within `radius_px` of the
//! projection whose descriptor is nearest to one of the track's own is added when that distance
//! is at most the `distance_quantile` of the verified matches' descriptor distances (a
//! threshold read from the map's own matches, not set by hand). A keypoint already in a track
//! is never taken, and a keypoint two tracks ask for goes to the one that projects closest.
//! The final triangulation then judges the completed track (reprojection in every view,
//! `min_views`, depth uncertainty): a wrong two-view depth projects off its true position in
//! the third view and finds no match there.
//!
//! Written here: COLMAP completes tracks through stored correspondences only, and neither
//! kornia-rs nor the crates.io SfM crates offer guided projection search.

use std::collections::{HashMap, HashSet};

use ksi_core::Camera;
use ksi_mapdb::{Descriptors, ImageId, Observation, PairMatches};
use nalgebra::{Isometry3, Point2, Point3};
use rayon::prelude::*;

/// Options of the completion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CompletionOptions {
    /// Search radius around the projection, pixels.
    pub radius_px: f64,
    /// Quantile of the verified matches' descriptor distances that bounds an added keypoint's.
    pub distance_quantile: f64,
}

impl Default for CompletionOptions {
    fn default() -> Self {
        Self { radius_px: 2.0, distance_quantile: 0.9 }
    }
}

/// One map image as the completion sees it.
pub(crate) struct CompletionImage<'a> {
    /// `camera_from_world`.
    pub cam_from_world: Isometry3<f64>,
    /// Keypoint pixels.
    pub pixels: &'a [Point2<f64>],
    /// The descriptors the pairs were matched with.
    pub descriptors: &'a Descriptors,
}

/// Keypoints of one image bucketed in square cells of the search radius.
struct Grid {
    cell: f64,
    cols: usize,
    rows: usize,
    cells: Vec<Vec<u32>>,
}

impl Grid {
    fn new(pixels: &[Point2<f64>], width: u32, height: u32, cell: f64) -> Self {
        let cols = (f64::from(width) / cell).ceil().max(1.0) as usize;
        let rows = (f64::from(height) / cell).ceil().max(1.0) as usize;
        let mut cells = vec![Vec::new(); cols * rows];
        for (k, p) in pixels.iter().enumerate() {
            if let Some(c) = Self::cell_of(p, cell, cols, rows) {
                cells[c.1 * cols + c.0].push(k as u32);
            }
        }
        Self { cell, cols, rows, cells }
    }

    fn cell_of(p: &Point2<f64>, cell: f64, cols: usize, rows: usize) -> Option<(usize, usize)> {
        let (cx, cy) = ((p.x / cell).floor(), (p.y / cell).floor());
        (cx >= 0.0 && cy >= 0.0 && (cx as usize) < cols && (cy as usize) < rows).then_some((cx as usize, cy as usize))
    }

    /// Keypoints within `r` of `p` (`r` at most the cell size).
    fn near<'s>(&'s self, p: &Point2<f64>, r: f64, pixels: &'s [Point2<f64>]) -> impl Iterator<Item = u32> + 's {
        let (cx, cy) = ((p.x / self.cell).floor() as i64, (p.y / self.cell).floor() as i64);
        let p = *p;
        (cy - 1..=cy + 1)
            .flat_map(move |y| (cx - 1..=cx + 1).map(move |x| (x, y)))
            .filter(|&(x, y)| x >= 0 && y >= 0 && (x as usize) < self.cols && (y as usize) < self.rows)
            .flat_map(move |(x, y)| self.cells[y as usize * self.cols + x as usize].iter().copied())
            .filter(move |&k| (pixels[k as usize] - p).norm() <= r)
    }
}

/// The `q` quantile of the descriptor distances of the verified matches (`None` without any).
pub(crate) fn match_distance_quantile(matches: &[PairMatches], descriptors: &HashMap<ImageId, &Descriptors>, q: f64) -> Option<f32> {
    let mut d: Vec<f32> = matches
        .par_iter()
        .flat_map_iter(|m| {
            let (a, b) = (descriptors.get(&m.image1).copied(), descriptors.get(&m.image2).copied());
            m.matches.iter().filter_map(move |&(i, j)| Some(ksi_match::row_distance(a?, i as usize, b?, j as usize)))
        })
        .filter(|x| x.is_finite())
        .collect();
    if d.is_empty() {
        return None;
    }
    d.sort_by(f32::total_cmp);
    let k = ((q.clamp(0.0, 1.0) * (d.len() - 1) as f64).round() as usize).min(d.len() - 1);
    Some(d[k])
}

/// The tracks with the observations the completion adds (see the module docs); `points[t]` is
/// track `t`'s first triangulation (`None`: not completed), `neighbours` the pair stage's.
pub(crate) fn complete_tracks(
    tracks: &[Vec<Observation>],
    points: &[Option<Point3<f64>>],
    camera: &Camera,
    images: &HashMap<ImageId, CompletionImage<'_>>,
    neighbours: &HashMap<ImageId, Vec<ImageId>>,
    max_distance: f32,
    opts: &CompletionOptions,
) -> Vec<Vec<Observation>> {
    let taken: HashSet<(ImageId, u32)> = tracks.iter().flatten().map(|o| (o.image, o.keypoint)).collect();
    let grids: HashMap<ImageId, Grid> =
        images.par_iter().map(|(id, im)| (*id, Grid::new(im.pixels, camera.width, camera.height, opts.radius_px.max(1.0)))).collect();
    // (track, observation, squared pixel distance to the projection).
    let proposals: Vec<(usize, Observation, f64)> = tracks
        .par_iter()
        .zip(points)
        .enumerate()
        .flat_map_iter(|(t, (track, point))| {
            let mut out = Vec::new();
            let Some(x) = point else { return out };
            let seen: HashSet<ImageId> = track.iter().map(|o| o.image).collect();
            let mut candidates: Vec<ImageId> =
                track.iter().flat_map(|o| neighbours.get(&o.image).into_iter().flatten().copied()).filter(|c| !seen.contains(c)).collect();
            candidates.sort_unstable();
            candidates.dedup();
            for c in candidates {
                let (Some(im), Some(grid)) = (images.get(&c), grids.get(&c)) else { continue };
                let Some(p) = camera.project(&(im.cam_from_world * x)) else { continue };
                let best = grid
                    .near(&p, opts.radius_px, im.pixels)
                    .filter(|&k| !taken.contains(&(c, k)))
                    .filter_map(|k| {
                        let d = track
                            .iter()
                            .filter_map(|o| {
                                images
                                    .get(&o.image)
                                    .map(|oi| ksi_match::row_distance(oi.descriptors, o.keypoint as usize, im.descriptors, k as usize))
                            })
                            .fold(f32::INFINITY, f32::min);
                        (d <= max_distance).then_some((k, d))
                    })
                    .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
                if let Some((k, _)) = best {
                    out.push((t, Observation { image: c, keypoint: k }, (im.pixels[k as usize] - p).norm_squared()));
                }
            }
            out
        })
        .collect();
    // A keypoint asked for by several tracks goes to the closest projection.
    let mut winner: HashMap<(ImageId, u32), (usize, f64)> = HashMap::new();
    for &(t, o, e) in &proposals {
        let w = winner.entry((o.image, o.keypoint)).or_insert((t, e));
        if e < w.1 || (e == w.1 && t < w.0) {
            *w = (t, e);
        }
    }
    let mut out: Vec<Vec<Observation>> = tracks.to_vec();
    for (t, o, _) in proposals {
        if winner.get(&(o.image, o.keypoint)).is_some_and(|w| w.0 == t) {
            out[t].push(o);
        }
    }
    for t in &mut out {
        t.sort_unstable_by_key(|o| (o.image, o.keypoint));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use ksi_core::pose::look_at;

    #[test]
    fn a_track_gains_the_third_view_where_its_point_projects_and_a_wrong_depth_does_not() {
        let cam = Camera::zed2_blt(640, 360);
        let poses: Vec<Isometry3<f64>> = (0..3)
            .map(|i| {
                let c = Point3::new(0.0, 0.5 * i as f64, 1.0);
                look_at(c, c + nalgebra::Vector3::new(1.0, 0.0, 0.0), 0.0)
            })
            .collect();
        let truth = Point3::new(5.0, 0.6, 1.2);
        let wrong = Point3::new(9.0, 0.4, 1.3);
        // Image 2 has a keypoint where `truth` projects (descriptor close to the track's) and a
        // decoy far away; images 0 and 1 hold the two-view track.
        let px = |k: usize, p: &Point3<f64>| cam.project(&(poses[k].inverse() * p)).expect("visible");
        let pixels: Vec<Vec<Point2<f64>>> = vec![
            vec![px(0, &truth)],
            vec![px(1, &truth)],
            vec![px(2, &truth) + nalgebra::Vector2::new(0.7, -0.4), Point2::new(20.0, 20.0)],
        ];
        let desc = |rows: &[[f32; 4]]| Descriptors::float(4, rows.iter().flatten().copied().collect()).expect("desc");
        let d = [desc(&[[1.0, 0.0, 0.0, 0.0]]), desc(&[[0.98, 0.2, 0.0, 0.0]]), desc(&[[0.97, 0.1, 0.2, 0.0], [0.0, 0.0, 0.0, 1.0]])];
        let images: HashMap<ImageId, CompletionImage<'_>> = (0..3)
            .map(|k| (ImageId(k as i64), CompletionImage { cam_from_world: poses[k].inverse(), pixels: &pixels[k], descriptors: &d[k] }))
            .collect();
        let neighbours: HashMap<ImageId, Vec<ImageId>> = [(0, vec![1, 2]), (1, vec![0, 2]), (2, vec![0, 1])]
            .into_iter()
            .map(|(a, b): (i64, Vec<i64>)| (ImageId(a), b.into_iter().map(ImageId).collect()))
            .collect();
        let track = vec![Observation { image: ImageId(0), keypoint: 0 }, Observation { image: ImageId(1), keypoint: 0 }];
        let opts = CompletionOptions::default();
        let done = complete_tracks(std::slice::from_ref(&track), &[Some(truth)], &cam, &images, &neighbours, 0.5, &opts);
        assert_eq!(done[0].len(), 3, "{:?}", done[0]);
        assert!(done[0].contains(&Observation { image: ImageId(2), keypoint: 0 }));
        // The same track at a wrong depth projects elsewhere in image 2: nothing is added.
        let wrongly = complete_tracks(std::slice::from_ref(&track), &[Some(wrong)], &cam, &images, &neighbours, 0.5, &opts);
        assert_eq!(wrongly[0], track);
        // A dissimilar descriptor at the right place is not taken either.
        let strict = complete_tracks(std::slice::from_ref(&track), &[Some(truth)], &cam, &images, &neighbours, 0.05, &opts);
        assert_eq!(strict[0], track);
        // A keypoint already in another track is never taken.
        let other = vec![Observation { image: ImageId(2), keypoint: 0 }, Observation { image: ImageId(1), keypoint: 0 }];
        let both = complete_tracks(&[track.clone(), other.clone()], &[Some(truth), None], &cam, &images, &neighbours, 0.5, &opts);
        assert_eq!(both[0], track);
        // The threshold is the quantile of the verified matches' distances.
        let dref: HashMap<ImageId, &Descriptors> = (0..3).map(|k| (ImageId(k as i64), &d[k])).collect();
        let m = vec![
            PairMatches { image1: ImageId(0), image2: ImageId(1), raw: 1, matches: vec![(0, 0)] },
            PairMatches { image1: ImageId(0), image2: ImageId(2), raw: 1, matches: vec![(0, 1)] },
        ];
        let q = match_distance_quantile(&m, &dref, 0.0).expect("some");
        assert!((q - ksi_match::row_distance(&d[0], 0, &d[1], 0)).abs() < 1e-6);
        let q1 = match_distance_quantile(&m, &dref, 1.0).expect("some");
        assert!((q1 - 2f32.sqrt()).abs() < 1e-6, "{q1}");
    }
}
