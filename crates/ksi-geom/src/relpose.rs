//! Relative pose of two calibrated views from 2D-2D matches: 5-point essential-matrix
//! LO-RANSAC, cheirality disambiguation and non-linear refinement.
//!
//! Takes two cameras and matched pixels; gives `cam2_from_cam1` with a unit-norm translation
//! (the scale is not observable) and the inlier mask, or an error when fewer than `min_inliers`
//! matches agree.
//!
//! - Minimal solver: kornia-3d's Nistér 5-point solver (`pose::essential_5pt`, up to 10 roots),
//!   on normalised (undistorted) coordinates.
//! - Hand-written (kornia-3d's `ransac_essential_5pt` has no local optimisation, scores inlier
//!   counts in pixels through F and leaves the pose to a separate pipeline): the RANSAC loop with
//!   MSAC scoring of the Sampson error (threshold in pixels, converted with the mean focal
//!   length), adaptive iteration count; the decomposition of E and the cheirality vote over the
//!   inliers; and local optimisation in the style of poselib. Whenever a 5-point model beats
//!   the best *minimal* score or inlier count so far (not only the refined best), it is refined:
//!   Levenberg–Marquardt on `(R, t in S^2)` over the matches within sqrt(5) thresholds, with the
//!   truncated loss `min(r^2, thr^2)` on the Sampson error, so that matches enter and leave the
//!   fit as the model moves. The refined model replaces the best one when its MSAC score is
//!   lower. Then a final least-squares refinement on the inliers, re-classified until they
//!   settle, and one last pass with a Cauchy loss (scale = the threshold) over the matches within
//!   3 thresholds, so that true matches in the noise tail still count. Matches that triangulate
//!   behind either camera are not inliers of the returned pose.
//!
//! The first version refined a new best model on its own hard inliers only. From a poor 5-point
//! model that stayed in the wrong basin: on the benchmark of `tools/bench_geometry.py` it ended
//! with a higher MSAC score than the ground truth in most instances, with twice poselib's
//! translation-direction error. The two rules above (poselib's) close most of that gap; see
//! `docs/readme-geom.md`.

use kornia_algebra::Vec2F64;
use ksi_core::Camera;
use nalgebra::{Isometry3, Matrix3, Point2, Rotation3, SMatrix, SVector, Translation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::cam::{check_camera, mean_focal, normalise_all};
use crate::error::{GeomError, Result};
use crate::pnp::{adaptive_iterations, draw_distinct};

/// Options of [`relative_pose`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RelPoseOptions {
    /// Inlier threshold on the Sampson (epipolar) error, pixels.
    pub max_epipolar_px: f64,
    /// Upper bound on RANSAC iterations.
    pub max_iters: usize,
    /// Probability of having drawn at least one all-inlier sample when stopping early.
    pub confidence: f64,
    /// Refine the best model on its inliers whenever it improves (LO-RANSAC) and at the end.
    pub local_optimisation: bool,
    /// Seed of the sampler (runs are reproducible).
    pub seed: u64,
    /// Fewer inliers than this is a failure ([`GeomError::TooFewInliers`]).
    pub min_inliers: usize,
    /// Lower bound on RANSAC iterations (the adaptive stop does not end the loop before).
    pub min_iters: usize,
}

impl Default for RelPoseOptions {
    fn default() -> Self {
        Self { max_epipolar_px: 1.0, max_iters: 1000, confidence: 0.9999, local_optimisation: true, seed: 0, min_inliers: 15, min_iters: 0 }
    }
}

/// A relative pose.
#[derive(Debug, Clone, PartialEq)]
pub struct RelPose {
    /// Maps camera-1 coordinates to camera-2 coordinates; the translation has unit norm.
    pub cam2_from_cam1: Isometry3<f64>,
    /// Per match: whether it is an inlier (epipolar error below threshold and in front of both cameras).
    pub inliers: Vec<bool>,
    /// Number of inliers.
    pub num_inliers: usize,
    /// RANSAC iterations run.
    pub iterations: usize,
}

/// Relative pose hypothesis: `x2 ~ R x1 + t`, `|t| = 1`.
#[derive(Debug, Clone, Copy)]
struct Motion {
    r: Matrix3<f64>,
    t: Vector3<f64>,
}

impl Motion {
    fn essential(&self) -> Matrix3<f64> {
        self.t.cross_matrix() * self.r
    }
}

struct Problem {
    x1: Vec<Vector3<f64>>,
    x2: Vec<Vector3<f64>>,
}

impl Problem {
    /// Squared Sampson error of match `i` under `e`, normalised units.
    #[inline]
    fn sampson2(&self, e: &Matrix3<f64>, i: usize) -> f64 {
        crate::epipolar::sampson_sq(e, &self.x1[i], &self.x2[i])
    }

    /// MSAC score and inlier count.
    fn score(&self, e: &Matrix3<f64>, thr2: f64) -> (f64, usize) {
        let mut s = 0.0;
        let mut c = 0;
        for i in 0..self.x1.len() {
            let r = self.sampson2(e, i);
            if r < thr2 {
                s += r;
                c += 1;
            } else {
                s += thr2;
            }
        }
        (s, c)
    }

    fn epipolar_inliers(&self, e: &Matrix3<f64>, thr2: f64) -> Vec<bool> {
        (0..self.x1.len()).map(|i| self.sampson2(e, i) < thr2).collect()
    }

    /// Depths of match `i` in both cameras under `m` (linear two-view triangulation).
    fn depths(&self, m: &Motion, i: usize) -> (f64, f64) {
        let (x1, x2) = (&self.x1[i], &self.x2[i]);
        let rx1 = m.r * x1;
        let a = x2.cross(&rx1);
        let b = x2.cross(&m.t);
        let den = a.norm_squared();
        if den < 1e-18 {
            return (f64::NAN, f64::NAN);
        }
        let l1 = -a.dot(&b) / den;
        let p2 = rx1 * l1 + m.t;
        (l1 * x1.z, p2.z)
    }

    fn in_front(&self, m: &Motion, i: usize) -> bool {
        let (z1, z2) = self.depths(m, i);
        z1 > 0.0 && z2 > 0.0
    }
}

/// Width (in thresholds) of the match set of the final robust refinement.
const FINAL_WIDEN: f64 = 3.0;
/// Levenberg–Marquardt iterations of one local optimisation.
const LO_ITERS: usize = 25;

/// Local optimisation of a hypothesis: the matches within sqrt(5) thresholds of it, refined with
/// the truncated loss `min(r^2, thr^2)` (the MSAC score itself), so matches enter and leave the
/// fit as the model moves (poselib's LO). Refining on the hypothesis's own hard inliers instead
/// stays in the basin of a poor 5-point model; on the synthetic benchmark it left the MSAC score
/// well above the ground truth's.
fn local_optimisation(prob: &Problem, m: Motion, thr: f64, iters: usize) -> Motion {
    let wide = prob.epipolar_inliers(&m.essential(), 5.0 * thr * thr);
    refine_loss(prob, &wide, m, iters, Loss::Truncated(thr))
}

/// Relative pose; see the module docs.
pub fn relative_pose(cam1: &Camera, cam2: &Camera, px1: &[Point2<f64>], px2: &[Point2<f64>], opts: &RelPoseOptions) -> Result<RelPose> {
    check_options(opts)?;
    check_camera(cam1, "cam1")?;
    check_camera(cam2, "cam2")?;
    if px1.len() != px2.len() {
        return Err(GeomError::LengthMismatch { left_name: "px1", left: px1.len(), right_name: "px2", right: px2.len() });
    }
    let needed = opts.min_inliers.max(5);
    if px1.len() < needed {
        return Err(GeomError::TooFewPoints { needed, got: px1.len() });
    }
    let h = |p: &Point2<f64>| Vector3::new(p.x, p.y, 1.0);
    let prob = Problem {
        x1: normalise_all(cam1, px1, "px1")?.iter().map(h).collect(),
        x2: normalise_all(cam2, px2, "px2")?.iter().map(h).collect(),
    };
    let n = px1.len();
    let thr = opts.max_epipolar_px / (0.5 * (mean_focal(cam1) + mean_focal(cam2)));
    let thr2 = thr * thr;

    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let mut sample = [0usize; 5];
    // Best essential matrix by MSAC score, with its motion once decomposed/refined.
    let mut best: Option<(Matrix3<f64>, f64, usize, Option<Motion>)> = None;
    // Best score and inlier count among the minimal models alone: a minimal model that beats
    // either is refined (poselib's rule), even when the refined best is still ahead of it.
    let (mut best_minimal_score, mut best_minimal_count) = (f64::INFINITY, 0usize);
    let mut limit = opts.max_iters;
    let mut iterations = 0;
    while iterations < limit {
        iterations += 1;
        draw_distinct(&mut rng, n, &mut sample);
        let s1: [Vec2F64; 5] = std::array::from_fn(|k| Vec2F64::new(prob.x1[sample[k]].x, prob.x1[sample[k]].y));
        let s2: [Vec2F64; 5] = std::array::from_fn(|k| Vec2F64::new(prob.x2[sample[k]].x, prob.x2[sample[k]].y));
        let mut candidate: Option<(Matrix3<f64>, f64, usize)> = None;
        for e in kornia_3d::pose::essential_5pt(&s1, &s2) {
            let c = e.to_cols_array();
            let e = Matrix3::new(c[0], c[3], c[6], c[1], c[4], c[7], c[2], c[5], c[8]);
            if !e.iter().all(|v| v.is_finite()) {
                continue;
            }
            let (score, count) = prob.score(&e, thr2);
            let (better_score, more_inliers) = (score < best_minimal_score, count > best_minimal_count);
            if better_score || more_inliers {
                best_minimal_score = best_minimal_score.min(score);
                best_minimal_count = best_minimal_count.max(count);
                candidate = Some((e, score, count));
            }
            if best.as_ref().is_none_or(|b| score < b.1) {
                best = Some((e, score, count, None));
            }
        }
        if opts.local_optimisation
            && let Some((e, _, count)) = candidate
            && count >= 8
        {
            let inl = prob.epipolar_inliers(&e, thr2);
            if let Some(m) = decompose(&prob, &e, &inl) {
                let m = local_optimisation(&prob, m, thr, LO_ITERS);
                let e2 = m.essential();
                let (s2, c2) = prob.score(&e2, thr2);
                if best.as_ref().is_none_or(|b| s2 < b.1) {
                    best = Some((e2, s2, c2, Some(m)));
                }
            }
        }
        let count = best.as_ref().map_or(0, |b| b.2);
        limit = limit.min(adaptive_iterations(count, n, 5, opts.confidence).max(iterations).max(opts.min_iters));
    }
    let Some((e, _, count, _)) = best else {
        return Err(GeomError::Degenerate("no essential matrix from any 5-point sample".into()));
    };
    if count < opts.min_inliers {
        return Err(GeomError::TooFewInliers { needed: opts.min_inliers, got: count });
    }
    let mut inliers = prob.epipolar_inliers(&e, thr2);
    let mut m = decompose(&prob, &e, &inliers).ok_or_else(|| GeomError::Degenerate("essential matrix does not decompose".into()))?;
    if opts.local_optimisation {
        // Least squares on the inliers, re-classified until they settle.
        for _ in 0..3 {
            m = refine(&prob, &inliers, m, 30);
            let next = prob.epipolar_inliers(&m.essential(), thr2);
            let settled = next == inliers;
            inliers = next;
            if settled {
                break;
            }
        }
        // A hard 1 px cut drops the true matches in the noise tail; a Cauchy loss over a wider
        // set keeps their information without letting outliers pull. It costs a little at 0.5 px
        // noise and gains a lot when the noise is as large as the threshold (docs/readme-geom.md).
        let wide = prob.epipolar_inliers(&m.essential(), FINAL_WIDEN * FINAL_WIDEN * thr2);
        m = refine_loss(&prob, &wide, m, 30, Loss::Cauchy(thr));
        inliers = prob.epipolar_inliers(&m.essential(), thr2);
    }
    for (i, inl) in inliers.iter_mut().enumerate() {
        *inl = *inl && prob.in_front(&m, i);
    }
    let num_inliers = inliers.iter().filter(|b| **b).count();
    if num_inliers < opts.min_inliers {
        return Err(GeomError::TooFewInliers { needed: opts.min_inliers, got: num_inliers });
    }
    let rot = UnitQuaternion::from_matrix(&m.r);
    let cam2_from_cam1 = Isometry3::from_parts(Translation3::from(m.t.normalize()), rot);
    Ok(RelPose { cam2_from_cam1, inliers, num_inliers, iterations })
}

fn check_options(o: &RelPoseOptions) -> Result<()> {
    if !(o.max_epipolar_px.is_finite() && o.max_epipolar_px > 0.0) {
        return Err(GeomError::Invalid { name: "max_epipolar_px", message: format!("{} (must be finite and > 0)", o.max_epipolar_px) });
    }
    if !(o.confidence > 0.0 && o.confidence < 1.0) {
        return Err(GeomError::Invalid { name: "confidence", message: format!("{} (must be in (0, 1))", o.confidence) });
    }
    if o.max_iters == 0 {
        return Err(GeomError::Invalid { name: "max_iters", message: "0 (must be at least 1)".into() });
    }
    Ok(())
}

/// The four `(R, t)` of an essential matrix; the one with most `mask` matches in front of both
/// cameras wins (cheirality).
fn decompose(prob: &Problem, e: &Matrix3<f64>, mask: &[bool]) -> Option<Motion> {
    let svd = e.svd(true, true);
    let (mut u, mut vt) = (svd.u?, svd.v_t?);
    if u.determinant() < 0.0 {
        u = -u;
    }
    if vt.determinant() < 0.0 {
        vt = -vt;
    }
    let w = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
    let t = u.column(2).into_owned();
    let cands = [(u * w * vt, t), (u * w * vt, -t), (u * w.transpose() * vt, t), (u * w.transpose() * vt, -t)];
    let idx: Vec<usize> = (0..mask.len()).filter(|&i| mask[i]).collect();
    cands
        .iter()
        .map(|&(r, t)| {
            let m = Motion { r, t };
            (m, idx.iter().filter(|&&i| prob.in_front(&m, i)).count())
        })
        .max_by_key(|(_, c)| *c)
        .map(|(m, _)| m)
}

/// Two unit vectors orthogonal to `t` (and to each other).
fn tangent_basis(t: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let a = if t.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
    let b1 = t.cross(&a).normalize();
    let b2 = t.cross(&b1).normalize();
    (b1, b2)
}

/// Levenberg–Marquardt on the Sampson residuals of the `mask` matches over `(R, t in S^2)`:
/// `R <- exp(w) R`, `t <- normalise(t + B d)`.
fn refine(prob: &Problem, mask: &[bool], m: Motion, iters: usize) -> Motion {
    refine_loss(prob, mask, m, iters, Loss::Squared)
}

/// Loss on the Sampson residuals `r` of [`refine_loss`] (`Cauchy(s)`: `s^2 ln(1 + r^2 / s^2)`).
#[derive(Clone, Copy)]
enum Loss {
    Squared,
    Cauchy(f64),
    /// `min(r^2, thr^2)`: the MSAC score itself; matches beyond the threshold have no gradient,
    /// and which matches those are is re-decided at every iteration.
    Truncated(f64),
}

/// Levenberg–Marquardt (iteratively reweighted for the truncated loss) over the `mask` matches.
fn refine_loss(prob: &Problem, mask: &[bool], mut m: Motion, iters: usize, loss: Loss) -> Motion {
    let idx: Vec<usize> = (0..mask.len()).filter(|&i| mask[i]).collect();
    if idx.len() < 6 {
        return m;
    }
    let cost = |m: &Motion| -> f64 {
        let e = m.essential();
        idx.iter()
            .map(|&i| {
                let r2 = prob.sampson2(&e, i).min(1e6);
                match loss {
                    Loss::Squared => r2,
                    Loss::Cauchy(sc) => sc * sc * (r2 / (sc * sc)).ln_1p(),
                    Loss::Truncated(thr) => r2.min(thr * thr),
                }
            })
            .sum()
    };
    let mut c = cost(&m);
    let mut lambda = 1e-4;
    for _ in 0..iters {
        let e = m.essential();
        let (b1, b2) = tangent_basis(&m.t);
        let tx = m.t.cross_matrix();
        // dE / d(param k): rotation w_k, then translation along b1, b2.
        let de: [Matrix3<f64>; 5] = [
            tx * Vector3::x().cross_matrix() * m.r,
            tx * Vector3::y().cross_matrix() * m.r,
            tx * Vector3::z().cross_matrix() * m.r,
            b1.cross_matrix() * m.r,
            b2.cross_matrix() * m.r,
        ];
        let mut h = SMatrix::<f64, 5, 5>::zeros();
        let mut g = SVector::<f64, 5>::zeros();
        for &i in &idx {
            let (x1, x2) = (&prob.x1[i], &prob.x2[i]);
            let ea = e * x1;
            let etb = e.tr_mul(x2);
            let cc = x2.dot(&ea);
            let d = ea.x * ea.x + ea.y * ea.y + etb.x * etb.x + etb.y * etb.y;
            if d <= 1e-300 {
                continue;
            }
            let sd = d.sqrt();
            let r = cc / sd;
            // dr/dE_ab = (x2_a x1_b - r/(2 sd) * dD/dE_ab) / sd, dD/dE_ab = 2 ea_a x1_b [a<2] + 2 etb_b x2_a [b<2].
            let mut dr = x2 * x1.transpose();
            let k = r / (2.0 * sd);
            for a in 0..3 {
                for b in 0..3 {
                    let mut dd = 0.0;
                    if a < 2 {
                        dd += 2.0 * ea[a] * x1[b];
                    }
                    if b < 2 {
                        dd += 2.0 * etb[b] * x2[a];
                    }
                    dr[(a, b)] = (dr[(a, b)] - k * dd) / sd;
                }
            }
            let w = match loss {
                Loss::Squared => 1.0,
                Loss::Cauchy(sc) => 1.0 / (1.0 + r * r / (sc * sc)),
                Loss::Truncated(thr) => {
                    if r * r < thr * thr {
                        1.0
                    } else {
                        continue;
                    }
                }
            };
            let j = SVector::<f64, 5>::from_fn(|p, _| dr.component_mul(&de[p]).sum());
            h += j * j.transpose() * w;
            g += j * (r * w);
        }
        let mut accepted = false;
        for _ in 0..10 {
            let mut hd = h;
            for k in 0..5 {
                hd[(k, k)] += lambda * h[(k, k)].max(1e-12);
            }
            let Some(step) = hd.cholesky().map(|ch| ch.solve(&(-g))) else {
                lambda *= 10.0;
                continue;
            };
            let dr = Rotation3::new(Vector3::new(step[0], step[1], step[2])).into_inner();
            let cand = Motion { r: dr * m.r, t: (m.t + b1 * step[3] + b2 * step[4]).normalize() };
            let cc = cost(&cand);
            if cc < c {
                // Converged: a negligible step or a negligible relative decrease.
                let small = step.norm() < 1e-8 || c - cc < 1e-10 * c;
                m = cand;
                c = cc;
                lambda = (lambda * 0.1).max(1e-10);
                accepted = !small;
                break;
            }
            lambda *= 10.0;
        }
        if !accepted {
            break;
        }
    }
    m
}

/// Angle between two rotations, degrees.
pub fn rotation_error_deg(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    a.angle_to(b).to_degrees()
}

/// Angle between two translation directions, degrees (0 when either is zero).
pub fn direction_error_deg(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    match (a.try_normalize(1e-15), b.try_normalize(1e-15)) {
        (Some(a), Some(b)) => a.dot(&b).clamp(-1.0, 1.0).acos().to_degrees(),
        _ => 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;
    use rand::Rng;

    fn gauss(rng: &mut ChaCha8Rng) -> f64 {
        let (u, v): (f64, f64) = (rng.random_range(1e-12..1.0), rng.random_range(0.0..1.0));
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }

    /// `n` matches between two views of random points, `outliers` share replaced by random pixels.
    fn scene(n: usize, outliers: f64, noise: f64, seed: u64) -> (Camera, Isometry3<f64>, Vec<Point2<f64>>, Vec<Point2<f64>>, Vec<bool>) {
        let cam = Camera::zed2_blt(640, 360);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let axis = Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)).normalize();
        let rot = UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), rng.random_range(0.02..0.15));
        let t = Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-0.2..0.2), rng.random_range(-0.5..0.5)).normalize() * 0.5;
        let pose = Isometry3::from_parts(Translation3::from(t), rot);
        let (mut a, mut b, mut truth) = (Vec::new(), Vec::new(), Vec::new());
        while a.len() < n {
            let p1 = Point3::new(rng.random_range(-4.0..4.0), rng.random_range(-2.0..2.0), rng.random_range(3.0..15.0));
            let (Some(u1), Some(u2)) = (cam.project(&p1), cam.project(&(pose * p1))) else { continue };
            if !cam.contains(&u1) || !cam.contains(&u2) {
                continue;
            }
            let out = rng.random_bool(outliers);
            let v2 = if out { Point2::new(rng.random_range(0.0..640.0), rng.random_range(0.0..360.0)) } else { u2 };
            let noise_v = |rng: &mut ChaCha8Rng| nalgebra::Vector2::new(noise * gauss(rng), noise * gauss(rng));
            a.push(u1 + noise_v(&mut rng));
            b.push(v2 + noise_v(&mut rng));
            truth.push(!out);
        }
        (cam, pose, a, b, truth)
    }

    #[test]
    fn recovers_rotation_and_direction_with_20_percent_outliers() {
        for seed in 0..4 {
            let (cam, pose, a, b, truth) = scene(1000, 0.2, 0.5, seed);
            let r = relative_pose(&cam, &cam, &a, &b, &RelPoseOptions { seed, ..Default::default() }).expect("pose");
            let re = rotation_error_deg(&r.cam2_from_cam1.rotation, &pose.rotation);
            let te = direction_error_deg(&r.cam2_from_cam1.translation.vector, &pose.translation.vector);
            // 0.5 px noise, 0.5 m baseline at 3-15 m: the optimum on the true inliers itself is
            // 0.02-0.09 deg off in rotation and up to ~1.5 deg in direction on these seeds.
            assert!(re < 0.2, "seed {seed}: rotation error {re} deg");
            assert!(te < 2.0, "seed {seed}: direction error {te} deg");
            assert!((r.cam2_from_cam1.translation.vector.norm() - 1.0).abs() < 1e-9);
            let agree = r.inliers.iter().zip(&truth).filter(|(x, y)| x == y).count();
            assert!(agree as f64 > 0.95 * truth.len() as f64, "seed {seed}: mask agrees on {agree}");
        }
    }

    #[test]
    fn exact_matches_give_exact_pose() {
        let (cam, pose, a, b, _) = scene(200, 0.0, 0.0, 11);
        let r = relative_pose(&cam, &cam, &a, &b, &RelPoseOptions::default()).expect("pose");
        assert!(rotation_error_deg(&r.cam2_from_cam1.rotation, &pose.rotation) < 1e-6);
        assert!(direction_error_deg(&r.cam2_from_cam1.translation.vector, &pose.translation.vector) < 1e-5);
        assert_eq!(r.num_inliers, 200);
    }

    #[test]
    fn search_reaches_the_ground_truth_msac_score() {
        // The RANSAC + LO result should score (MSAC, the objective it optimises) no worse than
        // the true pose. Refining only a new best model on its own hard inliers (the first
        // version) stayed above it in one of these scenes by 1.5 %
        // (and in most of the instances of tools/bench_geometry.py).
        let mut worse = Vec::new();
        for seed in 0..16 {
            let (cam, pose, a, b, _) = scene(2000, 0.2, 0.5, 200 + seed);
            let r = relative_pose(&cam, &cam, &a, &b, &RelPoseOptions { seed, max_iters: 100, min_iters: 100, ..Default::default() })
                .expect("pose");
            let h = |p: &Point2<f64>| Vector3::new(p.x, p.y, 1.0);
            let prob = Problem {
                x1: normalise_all(&cam, &a, "a").expect("a").iter().map(h).collect(),
                x2: normalise_all(&cam, &b, "b").expect("b").iter().map(h).collect(),
            };
            let thr = 1.0 / mean_focal(&cam);
            let essential = |iso: &Isometry3<f64>| {
                Motion { r: iso.rotation.to_rotation_matrix().into_inner(), t: iso.translation.vector.normalize() }.essential()
            };
            let (got, _) = prob.score(&essential(&r.cam2_from_cam1), thr * thr);
            let (truth, _) = prob.score(&essential(&pose), thr * thr);
            if got > truth * 1.001 {
                worse.push((seed, got / (thr * thr), truth / (thr * thr)));
            }
        }
        assert!(worse.is_empty(), "scenes scoring above the true pose (seed, ours, truth): {worse:?}");
    }

    #[test]
    fn local_optimisation_helps_and_random_matches_fail() {
        // One scene can go either way at this noise level; the medians over several cannot.
        let (mut on_rot, mut off_rot, mut on_dir, mut off_dir) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for seed in 0..12 {
            let (cam, pose, a, b, _) = scene(1000, 0.2, 1.0, 100 + seed);
            let on = relative_pose(&cam, &cam, &a, &b, &RelPoseOptions { seed, ..Default::default() }).expect("lo");
            let off = relative_pose(&cam, &cam, &a, &b, &RelPoseOptions { seed, local_optimisation: false, ..Default::default() })
                .expect("plain");
            for (r, rot, dir) in [(&on, &mut on_rot, &mut on_dir), (&off, &mut off_rot, &mut off_dir)] {
                rot.push(rotation_error_deg(&r.cam2_from_cam1.rotation, &pose.rotation));
                dir.push(direction_error_deg(&r.cam2_from_cam1.translation.vector, &pose.translation.vector));
            }
        }
        let median = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        let (on_r, off_r, on_d, off_d) = (median(&mut on_rot), median(&mut off_rot), median(&mut on_dir), median(&mut off_dir));
        eprintln!("median rotation error: LO {on_r:.4} vs plain {off_r:.4} deg; direction: LO {on_d:.3} vs plain {off_d:.3} deg");
        assert!(on_r < 0.7 * off_r && on_d < 0.7 * off_d, "LO {on_r} / {on_d} vs plain {off_r} / {off_d}");
        // Pure noise: no model with 15 inliers at 1 px... with 40 random matches.
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let rnd = |rng: &mut ChaCha8Rng| Point2::new(rng.random_range(0.0..640.0), rng.random_range(0.0..360.0));
        let a: Vec<_> = (0..40).map(|_| rnd(&mut rng)).collect();
        let b: Vec<_> = (0..40).map(|_| rnd(&mut rng)).collect();
        let cam = Camera::zed2_blt(640, 360);
        assert!(matches!(relative_pose(&cam, &cam, &a, &b, &RelPoseOptions::default()), Err(GeomError::TooFewInliers { .. })));
    }

    #[test]
    fn bad_input_is_an_error() {
        let (cam, _, a, b, _) = scene(30, 0.0, 0.0, 2);
        let o = RelPoseOptions::default();
        assert!(matches!(relative_pose(&cam, &cam, &a[..29], &b, &o), Err(GeomError::LengthMismatch { .. })));
        assert!(matches!(relative_pose(&cam, &cam, &a[..4], &b[..4], &o), Err(GeomError::TooFewPoints { needed: 15, got: 4 })));
        let mut bad = b.clone();
        bad[7].y = f64::NAN;
        assert!(matches!(relative_pose(&cam, &cam, &a, &bad, &o), Err(GeomError::NonFinite { what: "px2", index: 7 })));
        assert!(matches!(
            relative_pose(&cam, &cam, &a, &b, &RelPoseOptions { max_epipolar_px: -1.0, ..o }),
            Err(GeomError::Invalid { .. })
        ));
    }
}
