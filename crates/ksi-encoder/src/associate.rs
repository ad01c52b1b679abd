//! Temporal association: instance tracks from consecutive frames when a session has no track ids.
//!
//! Takes, per frame, SIFT features and the instance masks (cropped to their boxes); gives links
//! between the instances of consecutive frames and, chained, a track id per instance. Two cues,
//! both needed for a link:
//! - keypoint matches: SIFT mutual nearest neighbours with the ratio test between the frames;
//!   each match whose A keypoint lies on instance i votes for the B instance under its B keypoint;
//! - mask overlap after warping: i's mask is moved by the median displacement of the matches
//!   that start on it (a per-instance translation, robust to the wrong matches aliasing makes,
//!   and right for trunks at different depths where one global warp is not) and its IoU with
//!   each B mask is measured.
//!
//! A pair (i, j) is a candidate when the warped IoU is at least `min_iou` and j has at least
//! `min_vote_share` of i's votes; candidates are taken greedily by IoU + vote share, one to one.
//! Tracks are the connected chains of links (union-find), numbered from 0 per session.

use ksi_core::CroppedMask;
use ksi_features::Features;
use ksi_match::{MatchOptions, match_features};

use crate::{EncoderError, Result};

/// Options of [`link_instances`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AssociationOptions {
    /// Matches that must start on an instance to estimate its displacement. Default 2 (3 made
    /// 43 links instead of 51 on the test world, both without a wrong one).
    pub min_matches: usize,
    /// IoU of the moved mask with the B mask. Default 0.3.
    pub min_iou: f64,
    /// Share of the instance's votes the B instance must get. Default 0.3.
    pub min_vote_share: f64,
    /// Ratio test of the SIFT matching. Default 0.8.
    pub ratio: f32,
}

impl Default for AssociationOptions {
    fn default() -> Self {
        Self { min_matches: 2, min_iou: 0.3, min_vote_share: 0.3, ratio: 0.8 }
    }
}

fn contains(m: &CroppedMask, x: f32, y: f32) -> bool {
    let (xi, yi) = (x.round() as i64 - m.x0 as i64, y.round() as i64 - m.y0 as i64);
    m.mask.get(xi, yi)
}

/// IoU of `a` moved by `(dx, dy)` pixels with `b`.
pub fn shifted_iou(a: &CroppedMask, dx: i64, dy: i64, b: &CroppedMask) -> f64 {
    let (ax0, ay0) = (a.x0 as i64 + dx, a.y0 as i64 + dy);
    let (aw, ah) = (a.mask.width() as i64, a.mask.height() as i64);
    let (bx0, by0, bw, bh) = (b.x0 as i64, b.y0 as i64, b.mask.width() as i64, b.mask.height() as i64);
    let (x0, x1) = (ax0.max(bx0), (ax0 + aw).min(bx0 + bw));
    let (y0, y1) = (ay0.max(by0), (ay0 + ah).min(by0 + bh));
    let mut inter = 0u64;
    for y in y0..y1 {
        for x in x0..x1 {
            if a.mask.get(x - ax0, y - ay0) && b.mask.get(x - bx0, y - by0) {
                inter += 1;
            }
        }
    }
    let union = a.area() + b.area() - inter;
    if union == 0 { 0.0 } else { inter as f64 / union as f64 }
}

fn median(v: &mut [f32]) -> f32 {
    let mut w: Vec<f64> = v.iter().map(|&x| f64::from(x)).collect();
    ksi_core::stats::median(&mut w).unwrap_or(0.0) as f32
}

/// Links `(instance of A, instance of B)` between two consecutive frames.
pub fn link_instances(
    fa: &Features,
    masks_a: &[CroppedMask],
    fb: &Features,
    masks_b: &[CroppedMask],
    opts: &AssociationOptions,
) -> Result<Vec<(usize, usize)>> {
    let m = match_features(fa, fb, &MatchOptions { ratio: opts.ratio, ..MatchOptions::default() })
        .map_err(|e| EncoderError::Data { context: "association: matching SIFT features".into(), message: e.to_string() })?;
    let (na, nb) = (masks_a.len(), masks_b.len());
    let mut votes = vec![0usize; na * nb];
    let mut shifts: Vec<(Vec<f32>, Vec<f32>)> = vec![(Vec::new(), Vec::new()); na];
    for &(qa, tb) in &m.pairs {
        let (ka, kb) = (&fa.keypoints[qa as usize], &fb.keypoints[tb as usize]);
        for (i, ma) in masks_a.iter().enumerate() {
            if !contains(ma, ka.x, ka.y) {
                continue;
            }
            shifts[i].0.push(kb.x - ka.x);
            shifts[i].1.push(kb.y - ka.y);
            for (j, mb) in masks_b.iter().enumerate() {
                if contains(mb, kb.x, kb.y) {
                    votes[i * nb + j] += 1;
                }
            }
        }
    }
    let mut candidates: Vec<(f64, usize, usize)> = Vec::new();
    for (i, (sx, sy)) in shifts.iter_mut().enumerate() {
        if sx.len() < opts.min_matches.max(1) {
            continue;
        }
        let total = sx.len() as f64;
        let (dx, dy) = (median(sx).round() as i64, median(sy).round() as i64);
        for j in 0..nb {
            let share = votes[i * nb + j] as f64 / total;
            if share < opts.min_vote_share || votes[i * nb + j] == 0 {
                continue;
            }
            let iou = shifted_iou(&masks_a[i], dx, dy, &masks_b[j]);
            if iou >= opts.min_iou {
                candidates.push((iou + share, i, j));
            }
        }
    }
    candidates.sort_by(|x, y| y.0.total_cmp(&x.0).then(x.1.cmp(&y.1)).then(x.2.cmp(&y.2)));
    let (mut used_a, mut used_b) = (vec![false; na], vec![false; nb]);
    let mut links = Vec::new();
    for (_, i, j) in candidates {
        if !used_a[i] && !used_b[j] {
            used_a[i] = true;
            used_b[j] = true;
            links.push((i, j));
        }
    }
    links.sort_unstable();
    Ok(links)
}

/// Track ids from links between consecutive frames: `counts[f]` instances in frame f,
/// `links[f]` the links between frame f and f + 1. Chained instances share an id; ids are
/// numbered 0.. in order of first appearance.
pub fn tracks_from_links(counts: &[usize], links: &[Vec<(usize, usize)>]) -> Vec<Vec<u64>> {
    let offsets: Vec<usize> = counts
        .iter()
        .scan(0, |acc, &c| {
            let o = *acc;
            *acc += c;
            Some(o)
        })
        .collect();
    let total: usize = counts.iter().sum();
    let mut parent: Vec<usize> = (0..total).collect();
    fn find(p: &mut [usize], mut x: usize) -> usize {
        while p[x] != x {
            p[x] = p[p[x]];
            x = p[x];
        }
        x
    }
    for (f, l) in links.iter().enumerate() {
        if f + 1 >= counts.len() {
            break;
        }
        for &(i, j) in l {
            if i >= counts[f] || j >= counts[f + 1] {
                continue;
            }
            let (a, b) = (find(&mut parent, offsets[f] + i), find(&mut parent, offsets[f + 1] + j));
            if a != b {
                parent[b.max(a)] = a.min(b);
            }
        }
    }
    let mut ids = vec![u64::MAX; total];
    let mut next = 0u64;
    let mut out = Vec::with_capacity(counts.len());
    for (f, &c) in counts.iter().enumerate() {
        let mut frame = Vec::with_capacity(c);
        for k in 0..c {
            let r = find(&mut parent, offsets[f] + k);
            if ids[r] == u64::MAX {
                ids[r] = next;
                next += 1;
            }
            frame.push(ids[r]);
        }
        out.push(frame);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chains_become_tracks() {
        // Frame 0: 2 instances, frame 1: 3, frame 2: 2. 0.0 -> 1.1 -> 2.0; 0.1 -> 1.0; 1.2 alone.
        let t = tracks_from_links(&[2, 3, 2], &[vec![(0, 1), (1, 0)], vec![(1, 0)]]);
        assert_eq!(t[0], vec![0, 1]);
        assert_eq!(t[1], vec![1, 0, 2]);
        assert_eq!(t[2], vec![0, 3]);
    }

    #[test]
    fn shifted_iou_finds_the_moved_mask() {
        let mut m = ksi_core::Mask::new(100, 50);
        for y in 10..40 {
            for x in 20..30 {
                m.set(x, y, true);
            }
        }
        let a = CroppedMask::from_mask(&m);
        let mut m2 = ksi_core::Mask::new(100, 50);
        for y in 12..42 {
            for x in 35..45 {
                m2.set(x, y, true);
            }
        }
        let b = CroppedMask::from_mask(&m2);
        assert!((shifted_iou(&a, 15, 2, &b) - 1.0).abs() < 1e-12);
        assert_eq!(shifted_iou(&a, 0, 0, &b), 0.0);
    }
}
