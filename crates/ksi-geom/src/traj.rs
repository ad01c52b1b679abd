//! Trajectory errors with evo's definitions, and SE(3) chaining of relative motions.
//!
//! Hand-written (a few lines each; evo is Python). Inputs are `world_from_camera` poses of the
//! reference (GT) and the estimate, already associated one to one (same frames, same order);
//! outputs are [`ErrorStats`] in the input's length unit (metres for ksi sessions).
//!
//! - RPE, `evo_rpe tum ref est -r trans_part -d <delta> -u f` (all pairs, no alignment):
//!   `E_i = (ref_i^-1 ref_{i+d})^-1 (est_i^-1 est_{i+d})`, error `|| t(E_i) ||`.
//! - APE, `evo_ape tum ref est -r trans_part` (no alignment): `E_i = ref_i^-1 est_i`, error
//!   `|| t(E_i) ||` (equal to the distance between the two camera centres).
//!
//! Statistics are numpy's: `std` is the population standard deviation, `median` averages the two
//! middle values of an even count.

use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};

use crate::error::{GeomError, Result};

/// Summary of a list of errors, as evo prints it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ErrorStats {
    /// Root mean square.
    pub rmse: f64,
    /// Mean.
    pub mean: f64,
    /// Median.
    pub median: f64,
    /// Population standard deviation.
    pub std: f64,
    /// Smallest error.
    pub min: f64,
    /// Largest error.
    pub max: f64,
    /// Number of errors.
    pub n: usize,
}

impl ErrorStats {
    /// Statistics of `errors`; an error for an empty list or a non-finite value.
    pub fn from_errors(errors: &[f64]) -> Result<Self> {
        if errors.is_empty() {
            return Err(GeomError::TooFewPoints { needed: 1, got: 0 });
        }
        if let Some(i) = errors.iter().position(|e| !e.is_finite()) {
            return Err(GeomError::NonFinite { what: "errors", index: i });
        }
        let n = errors.len();
        let nf = n as f64;
        let mean = errors.iter().sum::<f64>() / nf;
        let rmse = (errors.iter().map(|e| e * e).sum::<f64>() / nf).sqrt();
        let std = (errors.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / nf).sqrt();
        let mut s = errors.to_vec();
        s.sort_by(f64::total_cmp);
        let median = if n % 2 == 1 { s[n / 2] } else { 0.5 * (s[n / 2 - 1] + s[n / 2]) };
        Ok(Self { rmse, mean, median, std, min: s[0], max: s[n - 1], n })
    }

    /// The same statistics multiplied by `k` (e.g. 100 for metres -> centimetres).
    pub fn scaled(&self, k: f64) -> Self {
        Self {
            rmse: self.rmse * k,
            mean: self.mean * k,
            median: self.median * k,
            std: self.std * k,
            min: self.min * k,
            max: self.max * k,
            n: self.n,
        }
    }
}

fn check_pair(reference: &[Isometry3<f64>], estimate: &[Isometry3<f64>]) -> Result<()> {
    if reference.len() != estimate.len() {
        return Err(GeomError::LengthMismatch {
            left_name: "reference",
            left: reference.len(),
            right_name: "estimate",
            right: estimate.len(),
        });
    }
    for (what, poses) in [("reference", reference), ("estimate", estimate)] {
        if let Some(i) = poses.iter().position(|p| !is_finite(p)) {
            return Err(GeomError::NonFinite { what, index: i });
        }
    }
    Ok(())
}

fn is_finite(p: &Isometry3<f64>) -> bool {
    p.translation.vector.iter().all(|v| v.is_finite()) && p.rotation.coords.iter().all(|v| v.is_finite())
}

/// Relative pose error, translation part, over all pairs `(i, i + delta)` (evo `-d delta -u f`).
pub fn rpe_trans(reference: &[Isometry3<f64>], estimate: &[Isometry3<f64>], delta: usize) -> Result<ErrorStats> {
    check_pair(reference, estimate)?;
    if delta == 0 {
        return Err(GeomError::Invalid { name: "delta", message: "0 (must be at least 1 frame)".into() });
    }
    if reference.len() <= delta {
        return Err(GeomError::TooFewPoints { needed: delta + 1, got: reference.len() });
    }
    let errors: Vec<f64> = (0..reference.len() - delta)
        .map(|i| {
            let ref_rel = reference[i].inverse() * reference[i + delta];
            let est_rel = estimate[i].inverse() * estimate[i + delta];
            (ref_rel.inverse() * est_rel).translation.vector.norm()
        })
        .collect();
    ErrorStats::from_errors(&errors)
}

/// Absolute pose error, translation part, without alignment (evo `-r trans_part`).
pub fn ape_trans(reference: &[Isometry3<f64>], estimate: &[Isometry3<f64>]) -> Result<ErrorStats> {
    check_pair(reference, estimate)?;
    let errors: Vec<f64> = reference.iter().zip(estimate).map(|(r, e)| (r.inverse() * e).translation.vector.norm()).collect();
    ErrorStats::from_errors(&errors)
}

/// Chains relative motions into a trajectory: `relative[i]` is `cam_i_from_cam_{i+1}` (frame
/// `i + 1`'s pose in frame `i`), and `out[i + 1] = out[i] * relative[i]` with `out[0] = start`
/// (all `world_from_camera`). Returns `relative.len() + 1` poses.
pub fn chain(start: Isometry3<f64>, relative: &[Isometry3<f64>]) -> Vec<Isometry3<f64>> {
    let mut out = Vec::with_capacity(relative.len() + 1);
    out.push(start);
    let mut cur = start;
    for r in relative {
        cur *= r;
        out.push(cur);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    fn pose(x: f64, y: f64, z: f64, yaw: f64) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw))
    }

    #[test]
    fn ape_is_centre_distance_without_alignment() {
        let reference = [pose(0.0, 0.0, 0.0, 0.0), pose(1.0, 0.0, 0.0, 0.5), pose(2.0, 0.0, 0.0, 1.0)];
        // Offsets 0, 3-4-5 triangle, and 1 along z.
        let estimate = [pose(0.0, 0.0, 0.0, 0.3), pose(4.0, 4.0, 0.0, -0.2), pose(2.0, 0.0, 1.0, 1.0)];
        let s = ape_trans(&reference, &estimate).expect("ape");
        assert_eq!(s.n, 3);
        assert!((s.max - 5.0).abs() < 1e-12 && s.min.abs() < 1e-12);
        assert!((s.mean - 2.0).abs() < 1e-12);
        assert!((s.median - 1.0).abs() < 1e-12);
        assert!((s.rmse - (26.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert!((s.std - (((0.0f64 - 2.0).powi(2) + 9.0 + 1.0) / 3.0).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn rpe_uses_the_relative_motion_in_the_reference_frame() {
        // Reference: drive 1 m along the body x axis per frame, turning 90 deg each frame.
        let q = std::f64::consts::FRAC_PI_2;
        let step = pose(1.0, 0.0, 0.0, q);
        let reference = chain(Isometry3::identity(), &[step, step, step]);
        // Estimate: the same but each step 1.5 m long; the error of every pair is 0.5 m along the
        // body x axis, whatever the heading (an APE-style world difference would grow instead).
        let long = pose(1.5, 0.0, 0.0, q);
        let estimate = chain(Isometry3::identity(), &[long, long, long]);
        let s = rpe_trans(&reference, &estimate, 1).expect("rpe");
        assert_eq!(s.n, 3);
        assert!((s.mean - 0.5).abs() < 1e-12 && (s.max - 0.5).abs() < 1e-12 && s.std < 1e-12);
        // A rotation error at one step changes the next pair's direction: hand-computed case.
        // est_0 = I, est_1 = rotated by 90 deg in place; ref_1 = I. ref_rel = I, est_rel = R90.
        // E = R90, translation 0. Then ref_2 = (1,0,0), est_2 = est_1 * (1,0,0) = (0,1,0):
        // est_rel = (1,0,0) (no turn), ref_rel = (1,0,0); E has translation 0 -> RPE 0 both pairs.
        let r = [pose(0.0, 0.0, 0.0, 0.0), pose(0.0, 0.0, 0.0, 0.0), pose(1.0, 0.0, 0.0, 0.0)];
        let e = [pose(0.0, 0.0, 0.0, 0.0), pose(0.0, 0.0, 0.0, q), pose(0.0, 1.0, 0.0, q)];
        let s = rpe_trans(&r, &e, 1).expect("rpe");
        assert!(s.max < 1e-12, "{s:?}");
        // ...while the APE of the last frame is the centre distance sqrt(2).
        assert!((ape_trans(&r, &e).expect("ape").max - 2f64.sqrt()).abs() < 1e-12);
        // delta 2 compares frame 0 with frame 2: ref moves (1,0,0), est moves (0,1,0) rotated.
        // E = ref_rel^-1 est_rel = T(-1,0,0) * T(0,1,0) R90 -> translation (-1, 1, 0).
        let s2 = rpe_trans(&r, &e, 2).expect("rpe d2");
        assert_eq!(s2.n, 1);
        assert!((s2.mean - 2f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn chain_composes_in_the_body_frame() {
        let q = std::f64::consts::FRAC_PI_2;
        let out = chain(pose(10.0, 0.0, 0.0, 0.0), &[pose(1.0, 0.0, 0.0, q), pose(1.0, 0.0, 0.0, 0.0)]);
        assert_eq!(out.len(), 3);
        // The second step is along the turned body x axis, i.e. world +y.
        assert!((out[2].translation.vector - Vector3::new(11.0, 1.0, 0.0)).norm() < 1e-12);
        assert!(chain(Isometry3::identity(), &[]).len() == 1);
    }

    #[test]
    fn bad_input_gives_errors() {
        let a = [pose(0.0, 0.0, 0.0, 0.0), pose(1.0, 0.0, 0.0, 0.0)];
        assert!(matches!(rpe_trans(&a, &a[..1], 1), Err(GeomError::LengthMismatch { left: 2, right: 1, .. })));
        assert!(matches!(ape_trans(&[], &[]), Err(GeomError::TooFewPoints { .. })));
        assert!(matches!(rpe_trans(&a[..1], &a[..1], 1), Err(GeomError::TooFewPoints { needed: 2, got: 1 })));
        assert!(matches!(rpe_trans(&a, &a, 0), Err(GeomError::Invalid { .. })));
        let mut nan = a;
        nan[1].translation.vector.x = f64::NAN;
        assert!(matches!(ape_trans(&a, &nan), Err(GeomError::NonFinite { what: "estimate", index: 1 })));
        assert!(matches!(ErrorStats::from_errors(&[1.0, f64::NAN]), Err(GeomError::NonFinite { index: 1, .. })));
    }
}
