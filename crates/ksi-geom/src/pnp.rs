//! Absolute pose from 2D-3D correspondences: LO-RANSAC around a P3P solver, then non-linear
//! refinement.
//!
//! Takes a camera, world points and their observed pixels; gives `world_from_camera`, the inlier
//! mask and statistics, or an error (never a fallback pose) when the best model has fewer than
//! `min_inliers` inliers.
//!
//! - Minimal solver: kornia-3d's AP3P (`pnp::ap3p::solve_ap3p_multi`, all real roots), fed with
//!   normalised (undistorted) coordinates and world points centred on their centroid (the solver
//!   takes `f32`; centring keeps metres-from-origin out of the mantissa).
//! - Hand-written: the RANSAC loop (MSAC scoring in pixels with a cheirality check, adaptive
//!   iteration count, local optimisation whenever the best model improves) and the
//!   Levenberg–Marquardt refinement in `f64` (kornia-3d's PnP RANSAC and LM work in `f32` and its
//!   refit is EPnP, which we measured no reason to prefer over refining the P3P pose directly).

use kornia_algebra::{Mat3AF32, Vec2F32, Vec3AF32};
use ksi_core::Camera;
use nalgebra::{Isometry3, Matrix3, Matrix6, Point2, Point3, Rotation3, SMatrix, Translation3, UnitQuaternion, Vector3, Vector6};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::cam::{check_camera, check_points, normalise_all};
use crate::error::{GeomError, Result};

/// Options of [`pnp_ransac`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PnpOptions {
    /// Inlier threshold on the reprojection error, pixels.
    pub max_reproj_px: f64,
    /// Upper bound on RANSAC iterations.
    pub max_iters: usize,
    /// Probability of having drawn at least one all-inlier sample when stopping early.
    pub confidence: f64,
    /// Fewer inliers than this is a failure ([`GeomError::TooFewInliers`]).
    pub min_inliers: usize,
    /// Refine the pose on the inliers (Levenberg–Marquardt) at the end.
    pub refine: bool,
    /// Seed of the sampler (runs are reproducible).
    pub seed: u64,
}

impl Default for PnpOptions {
    fn default() -> Self {
        Self { max_reproj_px: 4.0, max_iters: 1000, confidence: 0.9999, min_inliers: 12, refine: true, seed: 0 }
    }
}

/// An absolute pose.
#[derive(Debug, Clone, PartialEq)]
pub struct PnpResult {
    /// Pose of the camera.
    pub world_from_camera: Isometry3<f64>,
    /// Per correspondence: whether it is an inlier of the returned pose.
    pub inliers: Vec<bool>,
    /// Number of inliers.
    pub num_inliers: usize,
    /// RANSAC iterations run.
    pub iterations: usize,
    /// Mean reprojection error of the inliers, pixels.
    pub mean_reproj_px: f64,
}

/// A world-to-camera hypothesis relative to the centred world points.
#[derive(Debug, Clone, Copy)]
struct Model {
    r: Matrix3<f64>,
    t: Vector3<f64>,
}

/// Correspondences in the solver's frame.
struct Problem {
    /// World points minus their centroid.
    xw: Vec<Vector3<f64>>,
    /// Normalised image coordinates.
    xn: Vec<Point2<f64>>,
    fx: f64,
    fy: f64,
}

impl Problem {
    /// Squared pixel error of correspondence `i`, `None` behind the camera.
    #[inline]
    fn err2(&self, m: &Model, i: usize) -> Option<f64> {
        let p = m.r * self.xw[i] + m.t;
        if p.z <= 1e-9 {
            return None;
        }
        let (dx, dy) = (self.fx * (p.x / p.z - self.xn[i].x), self.fy * (p.y / p.z - self.xn[i].y));
        Some(dx * dx + dy * dy)
    }

    /// MSAC score (sum of truncated squared errors) and inlier count.
    fn score(&self, m: &Model, thr2: f64) -> (f64, usize) {
        let mut s = 0.0;
        let mut c = 0;
        for i in 0..self.xw.len() {
            match self.err2(m, i) {
                Some(e) if e < thr2 => {
                    s += e;
                    c += 1;
                }
                _ => s += thr2,
            }
        }
        (s, c)
    }

    fn inliers(&self, m: &Model, thr2: f64) -> Vec<bool> {
        (0..self.xw.len()).map(|i| self.err2(m, i).is_some_and(|e| e < thr2)).collect()
    }
}

/// Robust absolute pose; see the module docs.
pub fn pnp_ransac(camera: &Camera, world: &[Point3<f64>], pixels: &[Point2<f64>], opts: &PnpOptions) -> Result<PnpResult> {
    check_options(opts)?;
    check_camera(camera, "camera")?;
    if world.len() != pixels.len() {
        return Err(GeomError::LengthMismatch { left_name: "world points", left: world.len(), right_name: "pixels", right: pixels.len() });
    }
    let needed = opts.min_inliers.max(4);
    if world.len() < needed {
        return Err(GeomError::TooFewPoints { needed, got: world.len() });
    }
    check_points(world, "world points")?;
    let xn = normalise_all(camera, pixels, "pixels")?;
    let n = world.len();
    let centroid = world.iter().map(|p| p.coords).sum::<Vector3<f64>>() / n as f64;
    let xw: Vec<Vector3<f64>> = world.iter().map(|p| p.coords - centroid).collect();
    let prob = Problem { xw, xn, fx: camera.fx, fy: camera.fy };
    let thr2 = opts.max_reproj_px * opts.max_reproj_px;

    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let k = Mat3AF32::IDENTITY;
    let mut best: Option<(Model, f64, usize)> = None;
    let mut limit = opts.max_iters;
    let mut iterations = 0;
    let mut sample = [0usize; 3];
    while iterations < limit {
        iterations += 1;
        draw_distinct(&mut rng, n, &mut sample);
        let w3: Vec<Vec3AF32> =
            sample.iter().map(|&i| Vec3AF32::new(prob.xw[i].x as f32, prob.xw[i].y as f32, prob.xw[i].z as f32)).collect();
        let i3: Vec<Vec2F32> = sample.iter().map(|&i| Vec2F32::new(prob.xn[i].x as f32, prob.xn[i].y as f32)).collect();
        let Ok(sols) = kornia_3d::pnp::ap3p::solve_ap3p_multi(&w3, &i3, &k) else { continue };
        let mut improved = false;
        for s in sols {
            let Some(m) = model_from_kornia(&s) else { continue };
            let (score, count) = prob.score(&m, thr2);
            if best.as_ref().is_none_or(|b| score < b.1) {
                best = Some((m, score, count));
                improved = true;
            }
        }
        if improved {
            // Local optimisation: refine the new best on its inliers and keep it if it scores better.
            if let Some((m, score, count)) = best
                && count >= 6
            {
                let refined = refine_lm(&prob, &prob.inliers(&m, thr2), m, 10);
                let (s2, c2) = prob.score(&refined, thr2);
                if s2 < score {
                    best = Some((refined, s2, c2));
                }
            }
            let count = best.as_ref().map_or(0, |b| b.2);
            limit = limit.min(adaptive_iterations(count, n, 3, opts.confidence).max(iterations));
        }
    }
    let Some((mut model, _, mut count)) = best else {
        return Err(GeomError::Degenerate("no P3P hypothesis from any sample (collinear or repeated points?)".into()));
    };
    if count < opts.min_inliers {
        return Err(GeomError::TooFewInliers { needed: opts.min_inliers, got: count });
    }
    let mut inliers = prob.inliers(&model, thr2);
    if opts.refine {
        for _ in 0..3 {
            model = refine_lm(&prob, &inliers, model, 30);
            let next = prob.inliers(&model, thr2);
            let settled = next == inliers;
            inliers = next;
            if settled {
                break;
            }
        }
        count = inliers.iter().filter(|b| **b).count();
        if count < opts.min_inliers {
            return Err(GeomError::TooFewInliers { needed: opts.min_inliers, got: count });
        }
    }
    let sum: f64 = (0..n).filter(|&i| inliers[i]).filter_map(|i| prob.err2(&model, i)).map(f64::sqrt).sum();
    let mean_reproj_px = sum / count.max(1) as f64;
    // Undo the centring: p_cam = R (X - c) + t = R X + (t - R c).
    let rot = UnitQuaternion::from_matrix(&model.r);
    let t = model.t - model.r * centroid;
    let cam_from_world = Isometry3::from_parts(Translation3::from(t), rot);
    Ok(PnpResult { world_from_camera: cam_from_world.inverse(), inliers, num_inliers: count, iterations, mean_reproj_px })
}

fn check_options(o: &PnpOptions) -> Result<()> {
    if !(o.max_reproj_px.is_finite() && o.max_reproj_px > 0.0) {
        return Err(GeomError::Invalid { name: "max_reproj_px", message: format!("{} (must be finite and > 0)", o.max_reproj_px) });
    }
    if !(o.confidence > 0.0 && o.confidence < 1.0) {
        return Err(GeomError::Invalid { name: "confidence", message: format!("{} (must be in (0, 1))", o.confidence) });
    }
    if o.max_iters == 0 {
        return Err(GeomError::Invalid { name: "max_iters", message: "0 (must be at least 1)".into() });
    }
    Ok(())
}

/// Fills `out` with distinct indices below `n` (n >= out.len()).
pub(crate) fn draw_distinct(rng: &mut ChaCha8Rng, n: usize, out: &mut [usize]) {
    for k in 0..out.len() {
        loop {
            let i = rng.random_range(0..n);
            if !out[..k].contains(&i) {
                out[k] = i;
                break;
            }
        }
    }
}

/// Iterations needed to draw an all-inlier sample of `size` with probability `confidence`.
pub(crate) fn adaptive_iterations(inliers: usize, n: usize, size: i32, confidence: f64) -> usize {
    let w = inliers as f64 / n.max(1) as f64;
    let p_good = w.powi(size);
    if p_good >= 1.0 - 1e-12 {
        return 1;
    }
    if p_good <= 1e-12 {
        return usize::MAX;
    }
    let need = (1.0 - confidence).ln() / (1.0 - p_good).ln();
    if need.is_finite() { need.ceil().max(1.0) as usize } else { usize::MAX }
}

/// Converts a kornia-3d pose (glam, column-major, `f32`) to an `f64` model with an orthonormal
/// rotation.
fn model_from_kornia(s: &kornia_3d::pnp::PnPResult) -> Option<Model> {
    let c = s.rotation.to_cols_array();
    let m = Matrix3::new(c[0], c[3], c[6], c[1], c[4], c[7], c[2], c[5], c[8]).map(|v| v as f64);
    let t = Vector3::new(s.translation.x as f64, s.translation.y as f64, s.translation.z as f64);
    if !(m.iter().all(|v| v.is_finite()) && t.iter().all(|v| v.is_finite())) {
        return None;
    }
    Some(Model { r: orthonormalise(&m)?, t })
}

/// Nearest rotation matrix (SVD), `None` if the input is singular.
pub(crate) fn orthonormalise(m: &Matrix3<f64>) -> Option<Matrix3<f64>> {
    let svd = m.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let mut d = Matrix3::identity();
    if (u * vt).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    Some(u * d * vt)
}

/// Levenberg–Marquardt on the pixel reprojection error of the inliers, left perturbation
/// `p <- exp(w) p + v` of the camera-frame point.
fn refine_lm(prob: &Problem, inliers: &[bool], mut m: Model, iters: usize) -> Model {
    let idx: Vec<usize> = (0..prob.xw.len()).filter(|&i| inliers[i]).collect();
    if idx.len() < 4 {
        return m;
    }
    let cost = |m: &Model| -> f64 { idx.iter().map(|&i| prob.err2(m, i).unwrap_or(1e6)).sum() };
    let mut c = cost(&m);
    let mut lambda = 1e-3;
    for _ in 0..iters {
        let mut h = Matrix6::<f64>::zeros();
        let mut g = Vector6::<f64>::zeros();
        for &i in &idx {
            let p = m.r * prob.xw[i] + m.t;
            if p.z <= 1e-9 {
                continue;
            }
            let iz = 1.0 / p.z;
            let (u, v) = (p.x * iz, p.y * iz);
            let res = [prob.fx * (u - prob.xn[i].x), prob.fy * (v - prob.xn[i].y)];
            // d(proj)/dp, then dp/d(w, v) = [-[p]x, I].
            let dpu = Vector3::new(iz, 0.0, -u * iz) * prob.fx;
            let dpv = Vector3::new(0.0, iz, -v * iz) * prob.fy;
            let row = |d: Vector3<f64>| -> SMatrix<f64, 1, 6> {
                let w = p.cross(&d); // d^T (-[p]x) = (p x d)^T
                SMatrix::<f64, 1, 6>::from_row_slice(&[w.x, w.y, w.z, d.x, d.y, d.z])
            };
            let (ju, jv) = (row(dpu), row(dpv));
            h += ju.transpose() * ju + jv.transpose() * jv;
            g += ju.transpose() * res[0] + jv.transpose() * res[1];
        }
        let mut accepted = false;
        for _ in 0..10 {
            let mut hd = h;
            for k in 0..6 {
                hd[(k, k)] += lambda * h[(k, k)].max(1e-9);
            }
            let Some(step) = hd.cholesky().map(|ch| ch.solve(&(-g))) else {
                lambda *= 10.0;
                continue;
            };
            let dr = Rotation3::new(Vector3::new(step[0], step[1], step[2])).into_inner();
            let cand = Model { r: dr * m.r, t: dr * m.t + Vector3::new(step[3], step[4], step[5]) };
            let cc = cost(&cand);
            if cc < c {
                let small = step.norm() < 1e-12;
                m = cand;
                c = cc;
                lambda = (lambda * 0.1).max(1e-9);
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

#[cfg(test)]
mod tests {
    use super::*;
    use ksi_core::pose::look_at;
    use rand::Rng;

    fn gauss(rng: &mut ChaCha8Rng) -> f64 {
        let (u, v): (f64, f64) = (rng.random_range(1e-12..1.0), rng.random_range(0.0..1.0));
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }

    /// `n` points seen by a camera 40 m from the origin, `outlier_share` of them with random pixels.
    fn scene(
        n: usize,
        outlier_share: f64,
        noise_px: f64,
        seed: u64,
    ) -> (Camera, Isometry3<f64>, Vec<Point3<f64>>, Vec<Point2<f64>>, Vec<bool>) {
        let cam = Camera::zed2_blt(640, 360);
        let centre = Point3::new(40.0, -12.0, 0.8);
        let pose = look_at(centre, Point3::new(45.0, -11.0, 1.2), 0.03);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (mut world, mut px, mut truth) = (Vec::new(), Vec::new(), Vec::new());
        while world.len() < n {
            let pc = Point3::new(rng.random_range(-3.0..3.0), rng.random_range(-1.5..1.5), rng.random_range(2.0..12.0));
            let Some(p) = cam.project(&pc) else { continue };
            if !cam.contains(&p) {
                continue;
            }
            world.push(pose * pc);
            let outlier = rng.random_bool(outlier_share);
            let q = if outlier {
                Point2::new(rng.random_range(0.0..640.0), rng.random_range(0.0..360.0))
            } else {
                p + nalgebra::Vector2::new(noise_px * gauss(&mut rng), noise_px * gauss(&mut rng))
            };
            px.push(q);
            truth.push(!outlier || (q - p).norm() < 4.0);
        }
        (cam, pose, world, px, truth)
    }

    #[test]
    fn recovers_known_pose_with_30_percent_outliers() {
        for seed in 0..5 {
            let (cam, pose, world, px, truth) = scene(500, 0.3, 0.5, seed);
            let r = pnp_ransac(&cam, &world, &px, &PnpOptions { seed, ..Default::default() }).expect("pose");
            let rot_err = r.world_from_camera.rotation.angle_to(&pose.rotation).to_degrees();
            let t_err = (r.world_from_camera.translation.vector - pose.translation.vector).norm();
            assert!(rot_err < 0.1, "seed {seed}: rotation error {rot_err} deg");
            assert!(t_err < 0.01, "seed {seed}: translation error {t_err} m");
            let agree = r.inliers.iter().zip(&truth).filter(|(a, b)| a == b).count();
            assert!(agree as f64 > 0.97 * truth.len() as f64, "inlier mask agrees on {agree} of {}", truth.len());
            assert_eq!(r.num_inliers, r.inliers.iter().filter(|b| **b).count());
            assert!(r.mean_reproj_px < 1.5, "{}", r.mean_reproj_px);
        }
    }

    #[test]
    fn exact_data_gives_exact_pose() {
        let (cam, pose, world, px, _) = scene(50, 0.0, 0.0, 7);
        let r = pnp_ransac(&cam, &world, &px, &PnpOptions::default()).expect("pose");
        assert!((r.world_from_camera.translation.vector - pose.translation.vector).norm() < 1e-6);
        assert!(r.world_from_camera.rotation.angle_to(&pose.rotation) < 1e-8);
        assert_eq!(r.num_inliers, 50);
    }

    #[test]
    fn too_few_inliers_is_an_error_not_a_pose() {
        // 40 correspondences, all but 8 of them random: no pose has 12 inliers.
        let (cam, _, world, mut px, _) = scene(40, 0.0, 0.0, 3);
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        for q in px.iter_mut().skip(8) {
            *q = Point2::new(rng.random_range(0.0..640.0), rng.random_range(0.0..360.0));
        }
        match pnp_ransac(&cam, &world, &px, &PnpOptions::default()) {
            Err(GeomError::TooFewInliers { needed: 12, got }) => assert!(got < 12),
            other => panic!("expected TooFewInliers, got {other:?}"),
        }
    }

    #[test]
    fn bad_input_is_an_error() {
        let (cam, _, world, px, _) = scene(30, 0.0, 0.0, 4);
        let o = PnpOptions::default();
        assert!(matches!(pnp_ransac(&cam, &world[..29], &px, &o), Err(GeomError::LengthMismatch { left: 29, right: 30, .. })));
        assert!(matches!(pnp_ransac(&cam, &[], &[], &o), Err(GeomError::TooFewPoints { needed: 12, got: 0 })));
        let mut w = world.clone();
        w[5].y = f64::NAN;
        assert!(matches!(pnp_ransac(&cam, &w, &px, &o), Err(GeomError::NonFinite { index: 5, .. })));
        let mut p = px.clone();
        p[2].x = f64::INFINITY;
        assert!(matches!(pnp_ransac(&cam, &world, &p, &o), Err(GeomError::NonFinite { index: 2, .. })));
        assert!(matches!(pnp_ransac(&cam, &world, &px, &PnpOptions { confidence: 1.0, ..o }), Err(GeomError::Invalid { .. })));
        let mut bad_cam = cam.clone();
        bad_cam.fx = 0.0;
        assert!(matches!(pnp_ransac(&bad_cam, &world, &px, &o), Err(GeomError::Invalid { .. })));
    }
}
