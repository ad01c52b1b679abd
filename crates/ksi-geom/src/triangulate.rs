//! Multi-view triangulation of one track from known camera poses.
//!
//! Takes the observations of one 3D point (camera, `world_from_camera`, pixel) and gives the
//! point, its mean reprojection error, the largest angle between inlier rays and a per-view
//! inlier mask.
//!
//! - The linear (DLT) estimate is kornia-3d's `triangulate_n_view_linear`, fed with normalised
//!   (undistorted) coordinates and `[R | t]` of each view, with the world origin moved to the
//!   mean camera centre first so that the homogeneous system stays well conditioned far from the
//!   origin.
//! - Hand-written here (kornia-3d has none of it): a Gauss–Newton refinement of the pixel
//!   reprojection error, the depth / reprojection / angle filters, and a small exhaustive
//!   two-view RANSAC for tracks where some view disagrees (one wrong match in a track would
//!   otherwise drag the linear estimate away and lose the whole point).
//! - Multi-view consistency and depth uncertainty: a point needs `min_views` views that agree
//!   (reprojection within `max_reproj_px` in each, in front of each), and the first-order depth
//!   uncertainty of the refined point (the inverse Gauss–Newton normal matrix at 1 px pixel
//!   noise, projected on each inlier view's optical axis) may not exceed `max_depth_std` of the
//!   depth in any inlier view. The angle filter alone lets a far point seen at 2 deg through
//!   40 m of depth; the uncertainty says what a pixel of noise does to that depth.

use kornia_algebra::Vec2F64;
use ksi_core::Camera;
use nalgebra::{Isometry3, Matrix3, Point2, Point3, Vector3};

use crate::cam::{check_camera, normalise};
use crate::error::{GeomError, Result};

/// One observation of a track.
#[derive(Debug, Clone, Copy)]
pub struct View<'a> {
    /// The camera that saw the point.
    pub camera: &'a Camera,
    /// Pose of that camera.
    pub world_from_camera: Isometry3<f64>,
    /// Observed pixel (OpenCV pixel-centre convention, distorted as recorded).
    pub pixel: Point2<f64>,
}

/// Filters of [`triangulate_track`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TriangulationOptions {
    /// Minimum largest angle between two inlier rays, degrees (rejects near-zero baselines).
    pub min_angle_deg: f64,
    /// Views whose reprojection error exceeds this (pixels) are outliers.
    pub max_reproj_px: f64,
    /// Views that see the point closer than this (metres of z-depth, or behind) are outliers.
    pub min_depth: f64,
    /// Fewest inlier views of an accepted point (2: any verified pair; 3 and more: the third
    /// view checks the depth that two views along an epipolar line cannot).
    pub min_views: usize,
    /// Largest relative depth standard deviation at 1 px of pixel noise, in the inlier view
    /// where it is largest (`f64::INFINITY`: no uncertainty filter).
    pub max_depth_std: f64,
}

impl Default for TriangulationOptions {
    fn default() -> Self {
        Self { min_angle_deg: 1.5, max_reproj_px: 4.0, min_depth: 0.05, min_views: 2, max_depth_std: f64::INFINITY }
    }
}

/// A triangulated track.
#[derive(Debug, Clone, PartialEq)]
pub struct Triangulated {
    /// The point, world coordinates.
    pub point: Point3<f64>,
    /// Mean reprojection error over the inlier views, pixels.
    pub mean_reproj_px: f64,
    /// Largest angle between two inlier rays, degrees.
    pub max_angle_deg: f64,
    /// Relative depth standard deviation at 1 px of pixel noise, in the inlier view where it is
    /// largest.
    pub depth_std: f64,
    /// Per view (same order as the input): whether it supports the point.
    pub inliers: Vec<bool>,
}

/// Per-view data prepared once.
struct Prepared<'a> {
    camera: &'a Camera,
    cam_from_world: Isometry3<f64>,
    /// Camera centre relative to the track's reference origin.
    centre: Vector3<f64>,
    normalised: Point2<f64>,
    pixel: Point2<f64>,
}

/// Most view pairs tried by the two-view fallback.
const MAX_PAIRS: usize = 190;
/// Gauss–Newton iterations of the point refinement.
const REFINE_ITERS: usize = 10;

/// Triangulates one track; see the module docs. Errors: fewer than 2 views, non-finite input,
/// fewer than `min_views` (at least 2) views surviving the filters
/// ([`GeomError::TooFewInliers`]), a largest ray angle below `min_angle_deg`
/// ([`GeomError::SmallAngle`]), or a depth uncertainty above `max_depth_std`
/// ([`GeomError::UncertainDepth`]).
pub fn triangulate_track(views: &[View<'_>], opts: &TriangulationOptions) -> Result<Triangulated> {
    check_options(opts)?;
    if views.len() < 2 {
        return Err(GeomError::TooFewPoints { needed: 2, got: views.len() });
    }
    for (i, v) in views.iter().enumerate() {
        check_camera(v.camera, "camera")?;
        let t = v.world_from_camera.translation.vector;
        let q = v.world_from_camera.rotation.coords;
        if !(v.pixel.x.is_finite() && v.pixel.y.is_finite()) {
            return Err(GeomError::NonFinite { what: "view pixel", index: i });
        }
        if !(t.iter().all(|x| x.is_finite()) && q.iter().all(|x| x.is_finite())) {
            return Err(GeomError::NonFinite { what: "view pose", index: i });
        }
    }
    let origin = views.iter().map(|v| v.world_from_camera.translation.vector).sum::<Vector3<f64>>() / views.len() as f64;
    let prep: Vec<Prepared<'_>> = views
        .iter()
        .map(|v| Prepared {
            camera: v.camera,
            cam_from_world: v.world_from_camera.inverse(),
            centre: v.world_from_camera.translation.vector - origin,
            normalised: normalise(v.camera, &v.pixel),
            pixel: v.pixel,
        })
        .collect();
    let all: Vec<usize> = (0..prep.len()).collect();

    // All views first; if some disagree, the best-supported pair seeds the inlier set.
    let mut best: Option<(Vector3<f64>, Vec<bool>, usize, f64)> = None;
    if let Some(x) = solve(&prep, &all, origin) {
        let (mask, count, err) = classify(&prep, &x, origin, opts);
        best = Some((x, mask, count, err));
    }
    if best.as_ref().is_none_or(|b| b.2 < prep.len()) {
        let mut tried = 0;
        'pairs: for i in 0..prep.len() {
            for j in i + 1..prep.len() {
                if tried == MAX_PAIRS {
                    break 'pairs;
                }
                tried += 1;
                let Some(x) = solve(&prep, &[i, j], origin) else { continue };
                let (mask, count, err) = classify(&prep, &x, origin, opts);
                if best.as_ref().is_none_or(|b| count > b.2 || (count == b.2 && err < b.3)) {
                    best = Some((x, mask, count, err));
                }
            }
        }
    }
    let Some((_, mut mask, mut count, _)) = best else {
        return Err(GeomError::Degenerate("the linear triangulation has no finite solution".into()));
    };
    if count < 2 {
        return Err(GeomError::TooFewInliers { needed: 2, got: count });
    }
    // Re-estimate on the inliers, then re-classify; twice is enough for the set to settle.
    let mut x = Vector3::zeros();
    for _ in 0..2 {
        let idx: Vec<usize> = (0..prep.len()).filter(|&k| mask[k]).collect();
        x = solve(&prep, &idx, origin).ok_or_else(|| GeomError::Degenerate("inlier views have no finite solution".into()))?;
        let (m, c, _) = classify(&prep, &x, origin, opts);
        if c < 2 {
            return Err(GeomError::TooFewInliers { needed: 2, got: c });
        }
        let settled = m == mask;
        (mask, count) = (m, c);
        if settled {
            break;
        }
    }
    debug_assert!(count >= 2);
    let needed = opts.min_views.max(2);
    if count < needed {
        return Err(GeomError::TooFewInliers { needed, got: count });
    }
    let max_angle_deg = max_ray_angle_deg(&prep, &x, &mask);
    if max_angle_deg < opts.min_angle_deg {
        return Err(GeomError::SmallAngle { max_angle_deg, min_angle_deg: opts.min_angle_deg });
    }
    let idx: Vec<usize> = (0..prep.len()).filter(|&k| mask[k]).collect();
    let depth_std = relative_depth_std(&prep, &idx, origin, &x);
    if depth_std.is_nan() || depth_std > opts.max_depth_std {
        return Err(GeomError::UncertainDepth { depth_std, max_depth_std: opts.max_depth_std });
    }
    let world = Point3::from(x + origin);
    let errs: Vec<f64> = (0..prep.len())
        .filter(|&k| mask[k])
        .filter_map(|k| crate::cam::reprojection_px(prep[k].camera, &(prep[k].cam_from_world * world), &prep[k].pixel))
        .collect();
    let mean_reproj_px = errs.iter().sum::<f64>() / errs.len().max(1) as f64;
    Ok(Triangulated { point: world, mean_reproj_px, max_angle_deg, depth_std, inliers: mask })
}

fn check_options(o: &TriangulationOptions) -> Result<()> {
    let bad = |name: &'static str, v: f64| GeomError::Invalid { name, message: format!("{v} (must be finite and >= 0)") };
    for (name, v) in [("min_angle_deg", o.min_angle_deg), ("max_reproj_px", o.max_reproj_px), ("min_depth", o.min_depth)] {
        if !v.is_finite() || v < 0.0 {
            return Err(bad(name, v));
        }
    }
    if o.max_depth_std.is_nan() || o.max_depth_std <= 0.0 {
        return Err(GeomError::Invalid {
            name: "max_depth_std",
            message: format!("{} (must be > 0; infinity: no filter)", o.max_depth_std),
        });
    }
    Ok(())
}

/// `cam_from_reference` of a view: the view's `[R | t]` for points expressed relative to `origin`.
fn rt_from_origin(p: &Prepared<'_>, origin: Vector3<f64>) -> (Matrix3<f64>, Vector3<f64>) {
    let r = p.cam_from_world.rotation.to_rotation_matrix().into_inner();
    let t = p.cam_from_world.translation.vector + r * origin;
    (r, t)
}

/// Linear estimate (kornia-3d DLT) on the views `idx`, refined by Gauss–Newton on the pixel
/// reprojection error; relative to `origin`.
fn solve(prep: &[Prepared<'_>], idx: &[usize], origin: Vector3<f64>) -> Option<Vector3<f64>> {
    let mut pixels = Vec::with_capacity(idx.len());
    let mut projections = Vec::with_capacity(idx.len());
    for &k in idx {
        let (r, t) = rt_from_origin(&prep[k], origin);
        pixels.push(Vec2F64::new(prep[k].normalised.x, prep[k].normalised.y));
        projections.push([
            r[(0, 0)],
            r[(0, 1)],
            r[(0, 2)],
            t.x,
            r[(1, 0)],
            r[(1, 1)],
            r[(1, 2)],
            t.y,
            r[(2, 0)],
            r[(2, 1)],
            r[(2, 2)],
            t.z,
        ]);
    }
    let x = kornia_3d::pose::triangulate_n_view_linear(&pixels, &projections)?;
    let mut x = Vector3::new(x.x, x.y, x.z);
    if !x.iter().all(|v| v.is_finite()) {
        return None;
    }
    refine(prep, idx, origin, &mut x);
    Some(x)
}

/// Pixel-error Jacobian rows (du/dX, dv/dX) of a view with rotation `r` and focal lengths
/// `fx`, `fy` at the camera-frame point `p`.
fn pixel_jacobian(r: &Matrix3<f64>, fx: f64, fy: f64, p: &Vector3<f64>) -> (nalgebra::RowVector3<f64>, nalgebra::RowVector3<f64>) {
    let iz = 1.0 / p.z;
    // d(u)/dX = fx * [1/z, 0, -x/z^2] * R
    let ju = (Vector3::new(iz, 0.0, -p.x * iz * iz).transpose() * r) * fx;
    let jv = (Vector3::new(0.0, iz, -p.y * iz * iz).transpose() * r) * fy;
    (ju, jv)
}

/// Largest relative depth standard deviation over the views `idx` of the point `x` (relative to
/// `origin`) at 1 px of pixel noise: `sqrt(r3' H^-1 r3) / z` with `H` the Gauss–Newton normal
/// matrix of the pixel reprojection error and `r3` the view's optical axis. Infinite when `H`
/// is singular or a view sees the point behind it.
fn relative_depth_std(prep: &[Prepared<'_>], idx: &[usize], origin: Vector3<f64>, x: &Vector3<f64>) -> f64 {
    let mut h = Matrix3::<f64>::zeros();
    let mut axes = Vec::with_capacity(idx.len());
    for &k in idx {
        let (r, t) = rt_from_origin(&prep[k], origin);
        let p = r * x + t;
        if p.z <= 1e-12 {
            return f64::INFINITY;
        }
        let (ju, jv) = pixel_jacobian(&r, prep[k].camera.fx, prep[k].camera.fy, &p);
        h += ju.transpose() * ju + jv.transpose() * jv;
        axes.push((r.row(2).transpose(), p.z));
    }
    let Some(cov) = h.try_inverse() else { return f64::INFINITY };
    axes.iter().map(|(a, z)| (a.dot(&(cov * a))).max(0.0).sqrt() / z).fold(0.0, f64::max)
}

/// Gauss–Newton on the normalised reprojection error weighted by each camera's focal length.
fn refine(prep: &[Prepared<'_>], idx: &[usize], origin: Vector3<f64>, x: &mut Vector3<f64>) {
    let rts: Vec<(Matrix3<f64>, Vector3<f64>, f64, f64)> = idx
        .iter()
        .map(|&k| {
            let (r, t) = rt_from_origin(&prep[k], origin);
            (r, t, prep[k].camera.fx, prep[k].camera.fy)
        })
        .collect();
    let cost = |x: &Vector3<f64>| -> f64 {
        idx.iter()
            .zip(&rts)
            .map(|(&k, (r, t, fx, fy))| {
                let p = r * x + t;
                if p.z <= 1e-12 {
                    return 1e12;
                }
                let n = prep[k].normalised;
                (fx * (p.x / p.z - n.x)).powi(2) + (fy * (p.y / p.z - n.y)).powi(2)
            })
            .sum()
    };
    let mut c = cost(x);
    for _ in 0..REFINE_ITERS {
        let mut h = Matrix3::<f64>::zeros();
        let mut g = Vector3::<f64>::zeros();
        for (&k, (r, t, fx, fy)) in idx.iter().zip(&rts) {
            let p = r * *x + t;
            if p.z <= 1e-12 {
                return;
            }
            let n = prep[k].normalised;
            let iz = 1.0 / p.z;
            let res = [fx * (p.x * iz - n.x), fy * (p.y * iz - n.y)];
            let (ju, jv) = pixel_jacobian(r, *fx, *fy, &p);
            h += ju.transpose() * ju + jv.transpose() * jv;
            g += ju.transpose() * res[0] + jv.transpose() * res[1];
        }
        let Some(step) = h.try_inverse().map(|hi| -(hi * g)) else { return };
        let cand = *x + step;
        let cc = cost(&cand);
        if cc.is_nan() || cc > c {
            return;
        }
        let done = step.norm() < 1e-12 * (1.0 + x.norm());
        *x = cand;
        c = cc;
        if done {
            return;
        }
    }
}

/// Inlier mask, inlier count and summed squared pixel error of the inliers.
fn classify(prep: &[Prepared<'_>], x: &Vector3<f64>, origin: Vector3<f64>, opts: &TriangulationOptions) -> (Vec<bool>, usize, f64) {
    let world = Point3::from(x + origin);
    let mut mask = vec![false; prep.len()];
    let mut count = 0;
    let mut err = 0.0;
    for (k, p) in prep.iter().enumerate() {
        let pc = p.cam_from_world * world;
        if pc.z < opts.min_depth.max(1e-9) {
            continue;
        }
        let Some(e) = crate::cam::reprojection_px(p.camera, &pc, &p.pixel) else { continue };
        if e <= opts.max_reproj_px {
            mask[k] = true;
            count += 1;
            err += e * e;
        }
    }
    (mask, count, err)
}

/// Largest angle (degrees) between the rays from two inlier camera centres to the point.
fn max_ray_angle_deg(prep: &[Prepared<'_>], x: &Vector3<f64>, mask: &[bool]) -> f64 {
    let rays: Vec<Vector3<f64>> =
        prep.iter().zip(mask).filter(|(_, m)| **m).filter_map(|(p, _)| (x - p.centre).try_normalize(1e-15)).collect();
    let mut best: f64 = 0.0;
    for i in 0..rays.len() {
        for j in i + 1..rays.len() {
            best = best.max(rays[i].dot(&rays[j]).clamp(-1.0, 1.0).acos());
        }
    }
    best.to_degrees()
}

#[cfg(test)]
mod tests {
    use super::*;
    use ksi_core::pose::look_at;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn gauss(rng: &mut ChaCha8Rng) -> f64 {
        // Box–Muller: enough for test noise.
        let (u, v): (f64, f64) = (rng.random_range(1e-12..1.0), rng.random_range(0.0..1.0));
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }

    /// Cameras driving along +y at 0.3 m spacing, 100 m from the world origin, looking across the row (+x).
    fn cameras(n: usize) -> Vec<Isometry3<f64>> {
        (0..n)
            .map(|i| {
                let c = Point3::new(100.0, 50.0 + 0.3 * i as f64, 0.8);
                look_at(c, c + Vector3::new(1.0, 0.05 * i as f64, 0.0), 0.0)
            })
            .collect()
    }

    fn views<'a>(cam: &'a Camera, poses: &[Isometry3<f64>], p: &Point3<f64>) -> Vec<View<'a>> {
        poses
            .iter()
            .map(|w| View { camera: cam, world_from_camera: *w, pixel: cam.project(&(w.inverse() * p)).expect("in front") })
            .collect()
    }

    #[test]
    fn noise_free_points_recovered_below_a_millimetre() {
        let cam = Camera::zed2_blt(640, 360);
        let poses = cameras(5);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut worst: f64 = 0.0;
        for _ in 0..200 {
            let p = Point3::new(100.0 + rng.random_range(2.0..8.0), 50.6 + rng.random_range(-1.0..1.0), rng.random_range(0.0..2.0));
            let v = views(&cam, &poses, &p);
            let t = triangulate_track(&v, &TriangulationOptions::default()).expect("triangulates");
            worst = worst.max((t.point - p).norm());
            assert!(t.inliers.iter().all(|b| *b));
            assert!(t.mean_reproj_px < 1e-6, "{}", t.mean_reproj_px);
        }
        assert!(worst < 1e-3, "worst error {worst} m");
    }

    #[test]
    fn half_pixel_noise_gives_centimetre_level_points() {
        let cam = Camera::zed2_blt(640, 360);
        let poses = cameras(6);
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut errs = Vec::new();
        for _ in 0..200 {
            let p = Point3::new(100.0 + rng.random_range(2.0..5.0), 50.75 + rng.random_range(-1.0..1.0), rng.random_range(0.0..2.0));
            let mut v = views(&cam, &poses, &p);
            for x in &mut v {
                x.pixel += nalgebra::Vector2::new(0.5 * gauss(&mut rng), 0.5 * gauss(&mut rng));
            }
            let t = triangulate_track(&v, &TriangulationOptions::default()).expect("triangulates");
            assert!(t.mean_reproj_px < 2.0);
            errs.push((t.point - p).norm());
        }
        errs.sort_by(f64::total_cmp);
        let median = errs[errs.len() / 2];
        // Baseline 1.5 m at 2-5 m depth, f = 352 px: sigma_z ~ z^2 sigma / (f b) ~ 1-3 cm.
        assert!(median < 0.03, "median error {median} m");
        assert!(median > 1e-4, "noise must show: {median}");
    }

    #[test]
    fn depth_std_predicts_the_depth_scatter_at_one_pixel_of_noise() {
        let cam = Camera::zed2_blt(640, 360);
        let poses = cameras(4);
        let p = Point3::new(106.0, 50.5, 1.0);
        let clean = triangulate_track(&views(&cam, &poses, &p), &TriangulationOptions::default()).expect("clean");
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        // The worst view is the one nearest the point (largest relative error): the first.
        let z_true = (poses[0].inverse() * p).z;
        let mut sq = 0.0;
        let n = 400;
        for _ in 0..n {
            let mut v = views(&cam, &poses, &p);
            for x in &mut v {
                x.pixel += nalgebra::Vector2::new(gauss(&mut rng), gauss(&mut rng));
            }
            let t = triangulate_track(&v, &TriangulationOptions { max_reproj_px: 10.0, ..Default::default() }).expect("noisy");
            let z = (poses[0].inverse() * t.point).z;
            sq += ((z - z_true) / z_true).powi(2);
        }
        let measured = (sq / n as f64).sqrt();
        let ratio = clean.depth_std / measured;
        assert!((0.75..1.33).contains(&ratio), "predicted {} vs measured {measured}", clean.depth_std);
        // The filter rejects exactly the points above the bound.
        let tight = TriangulationOptions { max_depth_std: 0.5 * clean.depth_std, ..Default::default() };
        assert!(matches!(triangulate_track(&views(&cam, &poses, &p), &tight), Err(GeomError::UncertainDepth { .. })));
        let loose = TriangulationOptions { max_depth_std: 2.0 * clean.depth_std, ..Default::default() };
        assert!(triangulate_track(&views(&cam, &poses, &p), &loose).is_ok());
        // A far point seen over the same baseline is much less certain.
        let far = triangulate_track(&views(&cam, &poses, &Point3::new(130.0, 50.5, 1.0)), &TriangulationOptions::default()).expect("far");
        assert!(far.depth_std > 3.0 * clean.depth_std, "{} vs {}", far.depth_std, clean.depth_std);
    }

    #[test]
    fn min_views_refuses_a_track_with_too_few_agreeing_views() {
        let cam = Camera::zed2_blt(640, 360);
        let poses = cameras(3);
        let p = Point3::new(104.0, 50.6, 1.0);
        let mut v = views(&cam, &poses, &p);
        let three = TriangulationOptions { min_views: 3, ..Default::default() };
        assert!(triangulate_track(&v, &three).is_ok());
        assert!(matches!(triangulate_track(&v[..2], &three), Err(GeomError::TooFewInliers { needed: 3, got: 2 })));
        // Three views of which one disagrees: two agree, which is not enough.
        v[2].pixel += nalgebra::Vector2::new(30.0, 0.0);
        assert!(matches!(triangulate_track(&v, &three), Err(GeomError::TooFewInliers { needed: 3, got: 2 })));
        assert!(triangulate_track(&v, &TriangulationOptions::default()).is_ok(), "two views are enough by default");
    }

    #[test]
    fn wrong_view_is_rejected_and_point_kept() {
        let cam = Camera::zed2_blt(640, 360);
        let poses = cameras(5);
        let p = Point3::new(104.0, 50.6, 1.0);
        let mut v = views(&cam, &poses, &p);
        v[2].pixel += nalgebra::Vector2::new(40.0, -25.0);
        let t = triangulate_track(&v, &TriangulationOptions::default()).expect("triangulates");
        assert_eq!(t.inliers, vec![true, true, false, true, true]);
        assert!((t.point - p).norm() < 1e-6);
    }

    #[test]
    fn near_zero_baseline_is_rejected_by_the_angle_filter() {
        let cam = Camera::zed2_blt(640, 360);
        let a = look_at(Point3::new(0.0, 0.0, 1.0), Point3::new(5.0, 0.0, 1.0), 0.0);
        let b = look_at(Point3::new(0.0, 0.01, 1.0), Point3::new(5.0, 0.01, 1.0), 0.0);
        let p = Point3::new(5.0, 0.2, 1.1);
        let v = views(&cam, &[a, b], &p);
        match triangulate_track(&v, &TriangulationOptions::default()) {
            Err(GeomError::SmallAngle { max_angle_deg, .. }) => assert!(max_angle_deg < 0.2, "{max_angle_deg}"),
            other => panic!("expected SmallAngle, got {other:?}"),
        }
        // The same track passes when the filter is off: the rejection is the filter's doing.
        let t = triangulate_track(&v, &TriangulationOptions { min_angle_deg: 0.0, ..Default::default() }).expect("no filter");
        assert!((t.point - p).norm() < 1e-3);
    }

    #[test]
    fn bad_input_and_inconsistent_tracks_are_errors() {
        let cam = Camera::zed2_blt(640, 360);
        let poses = cameras(3);
        let p = Point3::new(104.0, 50.3, 1.0);
        let v = views(&cam, &poses, &p);
        assert!(matches!(triangulate_track(&v[..1], &TriangulationOptions::default()), Err(GeomError::TooFewPoints { needed: 2, got: 1 })));
        assert!(matches!(triangulate_track(&[], &TriangulationOptions::default()), Err(GeomError::TooFewPoints { .. })));
        let mut nan = v.clone();
        nan[1].pixel.x = f64::NAN;
        assert!(matches!(triangulate_track(&nan, &TriangulationOptions::default()), Err(GeomError::NonFinite { index: 1, .. })));
        let bad_opts = TriangulationOptions { max_reproj_px: f64::NAN, ..Default::default() };
        assert!(matches!(triangulate_track(&v, &bad_opts), Err(GeomError::Invalid { .. })));
        // Pixels that agree on no common point: every view disagrees with every pair.
        let mut wild = v.clone();
        wild[0].pixel = Point2::new(10.0, 10.0);
        wild[1].pixel = Point2::new(600.0, 150.0);
        wild[2].pixel = Point2::new(320.0, 350.0);
        assert!(triangulate_track(&wild, &TriangulationOptions::default()).is_err());
    }
}
