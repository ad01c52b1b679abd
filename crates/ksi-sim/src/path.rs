//! The robot's path through the vineyard, as in the paper's recordings: alley 1 forward, headland
//! turn, alley 2 back, turn, alley 1 forward again.
//!
//! Gives stamped `world_from_base` and `world_from_camera` poses. Each month differs in start
//! point, lateral offset, heading wobble, speed and frame spacing jitter, so no later frame repeats
//! a March viewpoint exactly.

use ksi_core::pose::{Pose, StampedPose, body_from_optical};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::config::SimConfig;
use crate::month::{Month, days_from_civil};

/// One frame's poses.
#[derive(Debug, Clone)]
pub struct PathFrame {
    /// Seconds since the UNIX epoch.
    pub timestamp: f64,
    /// Pose of the robot base (ROS body axes: x forward, y left, z up).
    pub world_from_base: Pose,
    /// Pose of the camera (OpenCV axes).
    pub world_from_camera: Pose,
    /// Arc length along the loop from its origin, metres.
    pub arc: f64,
    /// Which part of the loop: 1 = alley 1, 2 = alley 2, 0 = headland turn.
    pub alley: u8,
}

/// The camera extrinsic: 0.2 m ahead of the base origin at `camera_height`, tilted 2 deg down.
pub fn base_from_camera(config: &SimConfig) -> Pose {
    let tilt = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 2f64.to_radians());
    Isometry3::from_parts(Translation3::new(0.2, 0.0, config.camera_height), tilt * body_from_optical())
}

/// Loop geometry: the two alleys and the semicircular headland turns.
#[derive(Debug, Clone, Copy)]
pub struct Loop {
    x1: f64,
    x2: f64,
    y_lo: f64,
    y_hi: f64,
    r: f64,
}

impl Loop {
    /// The loop for a config: alley 1 between rows 0 and 1, alley 2 between rows 1 and 2.
    pub fn new(c: &SimConfig) -> Self {
        Self { x1: c.row_spacing * 0.5, x2: c.row_spacing * 1.5, y_lo: -1.5, y_hi: c.row_length + 1.5, r: c.row_spacing * 0.5 }
    }
    fn straight(&self) -> f64 {
        self.y_hi - self.y_lo
    }
    /// Length of one full cycle.
    pub fn period(&self) -> f64 {
        2.0 * self.straight() + 2.0 * std::f64::consts::PI * self.r
    }
    /// Position (x, y), heading (radians, from +x) and alley at arc length `s` (wraps around).
    pub fn at(&self, s: f64) -> ((f64, f64), f64, u8) {
        let s = s.rem_euclid(self.period());
        let l = self.straight();
        let half_turn = std::f64::consts::PI * self.r;
        let cx = 0.5 * (self.x1 + self.x2);
        if s < l {
            ((self.x1, self.y_lo + s), std::f64::consts::FRAC_PI_2, 1)
        } else if s < l + half_turn {
            let a = (s - l) / self.r; // 0..pi, clockwise from the -x side
            let ang = std::f64::consts::PI - a;
            ((cx + self.r * ang.cos(), self.y_hi + self.r * ang.sin()), ang - std::f64::consts::FRAC_PI_2, 0)
        } else if s < 2.0 * l + half_turn {
            let d = s - l - half_turn;
            ((self.x2, self.y_hi - d), -std::f64::consts::FRAC_PI_2, 2)
        } else {
            let a = (s - 2.0 * l - half_turn) / self.r;
            let ang = -a;
            ((cx + self.r * ang.cos(), self.y_lo + self.r * ang.sin()), ang - std::f64::consts::FRAC_PI_2, 0)
        }
    }
}

/// The frames of one month's recording.
pub fn month_path(config: &SimConfig, month: Month) -> Vec<PathFrame> {
    let lp = Loop::new(config);
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed ^ 0x5151_a5a5);
    rng.set_stream(1000 + month.number() as u64);
    let start = 11.5 + rng.random_range(-3.0..3.0);
    let lateral0: f64 = rng.random_range(-0.15..0.15);
    let (ph1, ph2, ph3): (f64, f64, f64) = (
        rng.random_range(0.0..std::f64::consts::TAU),
        rng.random_range(0.0..std::f64::consts::TAU),
        rng.random_range(0.0..std::f64::consts::TAU),
    );
    let wobble = rng.random_range(1.0..2.0f64).to_radians();
    let speed = rng.random_range(0.8..1.2);
    let (y, m, d) = month.date();
    let t0 = days_from_civil(y, m, d) as f64 * 86400.0 + 10.0 * 3600.0 + rng.random_range(0.0..3600.0f64).floor();
    let b_from_c = base_from_camera(config);
    let mut frames = Vec::new();
    let (mut s, mut t) = (0.0f64, t0);
    while s <= config.loop_length + 1e-9 {
        if config.max_frames > 0 && frames.len() >= config.max_frames {
            break;
        }
        let arc = start + s;
        let ((x, y), heading, alley) = lp.at(arc);
        let lateral = lateral0 + 0.05 * (arc / 9.0 + ph1).sin();
        let yaw = heading
            + wobble * (std::f64::consts::TAU * arc / 7.0 + ph2).sin()
            + 0.4f64.to_radians() * (std::f64::consts::TAU * arc / 2.3 + ph3).sin();
        let pitch = 0.6f64.to_radians() * (std::f64::consts::TAU * arc / 3.1 + ph1).sin();
        let roll = 0.8f64.to_radians() * (std::f64::consts::TAU * arc / 4.3 + ph3).sin();
        let left = Vector3::new(-heading.sin(), heading.cos(), 0.0);
        let p = Vector3::new(x, y, 0.01 * (std::f64::consts::TAU * arc / 1.7).sin()) + left * lateral;
        let rot = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
        let world_from_base = Isometry3::from_parts(Translation3::from(p), rot);
        frames.push(PathFrame { timestamp: t, world_from_base, world_from_camera: world_from_base * b_from_c, arc, alley });
        let v = speed * (1.0 + 0.1 * (arc / 13.0 + ph2).sin());
        if config.camera_rate_hz > 0.0 {
            // A camera at its frame rate: equal time steps, the distance follows the speed.
            let dt = 1.0 / config.camera_rate_hz;
            s += v * dt;
            t += dt;
        } else {
            let step = config.frame_spacing * rng.random_range(0.95..1.05);
            s += step;
            t += step / v;
        }
    }
    frames
}

/// The camera trajectory of a month as TUM poses.
pub fn stamped(frames: &[PathFrame]) -> Vec<StampedPose> {
    frames.iter().map(|f| StampedPose { timestamp: f.timestamp, world_from_camera: f.world_from_camera }).collect()
}

/// A standard normal draw (Box-Muller), for the sensor noise models below.
fn standard_normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random_range(f64::EPSILON..1.0);
    let u2: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Wheel odometry of a month's drive: the GT motion between consecutive frames with the errors
/// of a wheeled robot (a 1.5 % scale bias plus 1 % noise on each step's distance; heading drift
/// of 0.05 deg/m bias plus 0.3 deg/sqrt(m) noise about the vertical), integrated from the
/// identity (the odometry frame is not the world frame: only relative motion is meaningful).
/// Seeded by `seed`, so every month drifts differently.
pub fn odometry(poses: &[StampedPose], seed: u64) -> Vec<StampedPose> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0d0e_7e11);
    let mut gauss = move || standard_normal(&mut rng);
    let mut odom = Pose::identity();
    let mut out = Vec::with_capacity(poses.len());
    for (k, p) in poses.iter().enumerate() {
        if k > 0 {
            let prev = &poses[k - 1].world_from_camera;
            let rel = prev.inverse() * p.world_from_camera;
            let d = rel.translation.vector.norm();
            // The world's vertical in the previous camera's frame.
            let up = prev.rotation.inverse() * Vector3::z();
            let yaw = (0.05 * d + 0.3 * d.sqrt() * gauss()).to_radians();
            let turn = UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(up), yaw);
            let scale = 1.015 + 0.01 * gauss();
            let noisy = Isometry3::from_parts(Translation3::from(turn * rel.translation.vector * scale), turn * rel.rotation);
            odom *= noisy;
        }
        out.push(StampedPose { timestamp: p.timestamp, world_from_camera: odom });
    }
    out
}

/// The robot's own pose as an RTK-GNSS/INS filter reports it (what a recording carries in
/// place of ground truth): the GT camera pose with the errors of a fused RTK/INS solution, which
/// are smooth in time (a filter output, not independent per frame): first-order Gauss-Markov
/// errors with a 5 s time constant of 2 cm per horizontal axis and 3 cm vertically, 0.15 deg of
/// heading and 0.05 deg of roll and pitch (datasheet figures of dual-antenna RTK/INS units), plus
/// 3 mm of white position jitter. Seeded by `seed`.
pub fn rtk(poses: &[StampedPose], seed: u64) -> Vec<StampedPose> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0071_6b00);
    let sigma = [0.02, 0.02, 0.03, 0.05f64.to_radians(), 0.05f64.to_radians(), 0.15f64.to_radians()];
    let tau = 5.0;
    let mut e: Vec<f64> = sigma.iter().map(|s| s * standard_normal(&mut rng)).collect();
    let mut last_t = poses.first().map_or(0.0, |p| p.timestamp);
    let mut out = Vec::with_capacity(poses.len());
    for p in poses {
        let a = (-(p.timestamp - last_t).max(0.0) / tau).exp();
        last_t = p.timestamp;
        for (x, s) in e.iter_mut().zip(&sigma) {
            *x = a * *x + (1.0 - a * a).sqrt() * s * standard_normal(&mut rng);
        }
        let jitter = Vector3::new(standard_normal(&mut rng), standard_normal(&mut rng), standard_normal(&mut rng)) * 0.003;
        let dt = Vector3::new(e[0], e[1], e[2]) + jitter;
        let dr = UnitQuaternion::from_euler_angles(e[3], e[4], e[5]);
        let w = &p.world_from_camera;
        out.push(StampedPose {
            timestamp: p.timestamp,
            world_from_camera: Isometry3::from_parts(Translation3::from(w.translation.vector + dt), dr * w.rotation),
        });
    }
    out
}

/// GNSS fixes of a month's drive, as a consumer receiver gives them: the camera's GT centre plus
/// a slowly wandering bias (Gauss-Markov, 60 s time constant, 0.8 m per horizontal axis, twice
/// that vertically) and 0.4 m white noise, with 5 % of the frames dropped at random and one
/// outage of 10 consecutive frames per 150. Seeded by `seed`.
pub fn gnss(poses: &[StampedPose], seed: u64) -> Vec<ksi_core::gnss::GnssFix> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x6e55_0001);
    let gauss = standard_normal;
    let (sb, sw, tau) = (0.8, 0.4, 60.0);
    let mut bias = [gauss(&mut rng) * sb, gauss(&mut rng) * sb, gauss(&mut rng) * 2.0 * sb];
    let mut out = Vec::with_capacity(poses.len());
    let mut last_t = poses.first().map_or(0.0, |p| p.timestamp);
    let outage_len = 10;
    for (k, p) in poses.iter().enumerate() {
        let dt = (p.timestamp - last_t).max(0.0);
        last_t = p.timestamp;
        let a = (-dt / tau).exp();
        for (i, b) in bias.iter_mut().enumerate() {
            let s = if i == 2 { 2.0 * sb } else { sb };
            *b = a * *b + (1.0 - a * a).sqrt() * s * gauss(&mut rng);
        }
        let dropped = rng.random_range(0.0..1.0) < 0.05;
        let outage = k % 150 >= 70 && k % 150 < 70 + outage_len;
        if dropped || outage {
            continue;
        }
        let c = p.world_from_camera.translation.vector;
        let h = sw;
        out.push(ksi_core::gnss::GnssFix {
            timestamp: p.timestamp,
            xyz: [c.x + bias[0] + h * gauss(&mut rng), c.y + bias[1] + h * gauss(&mut rng), c.z + bias[2] + 2.0 * h * gauss(&mut rng)],
            sigma_m: (sb * sb + sw * sw).sqrt(),
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gnss_is_near_the_truth_with_dropouts() {
        let cfg = SimConfig { max_frames: 300, frame_spacing: 0.5, ..SimConfig::default() };
        let gt = stamped(&month_path(&cfg, Month::March));
        let fixes = gnss(&gt, 3);
        let kept = fixes.len() as f64 / gt.len() as f64;
        assert!(kept > 0.8 && kept < 0.95, "{kept}");
        let mut errs: Vec<f64> = fixes
            .iter()
            .map(|f| {
                let p = gt.iter().find(|p| p.timestamp == f.timestamp).expect("stamp of a frame");
                let c = p.world_from_camera.translation.vector;
                ((f.xyz[0] - c.x).powi(2) + (f.xyz[1] - c.y).powi(2)).sqrt()
            })
            .collect();
        errs.sort_by(f64::total_cmp);
        let med = errs[errs.len() / 2];
        assert!(med > 0.3 && med < 2.5, "median horizontal error {med:.2} m");
    }

    #[test]
    fn a_camera_at_its_frame_rate_gives_equal_time_steps() {
        let cfg = SimConfig { camera_rate_hz: 15.0, max_frames: 150, ..SimConfig::default() };
        let f = month_path(&cfg, Month::March);
        assert_eq!(f.len(), 150);
        for w in f.windows(2) {
            let dt = w[1].timestamp - w[0].timestamp;
            assert!((dt - 1.0 / 15.0).abs() < 1e-6, "dt {dt}");
            // 0.8-1.2 m/s give 5-9 cm between frames.
            let d = (w[1].world_from_base.translation.vector - w[0].world_from_base.translation.vector).norm();
            assert!(d > 0.04 && d < 0.1, "step {d} m");
        }
        assert!(SimConfig { camera_rate_hz: 100.0, ..SimConfig::default() }.validate().is_err());
    }

    #[test]
    fn rtk_pose_is_close_and_smooth() {
        let config = SimConfig::quick();
        let gt = stamped(&month_path(&config, Month::March));
        let rtk = rtk(&gt, 5);
        let err: Vec<Vector3<f64>> =
            gt.iter().zip(&rtk).map(|(g, r)| r.world_from_camera.translation.vector - g.world_from_camera.translation.vector).collect();
        let rms = (err.iter().map(|e| e.xy().norm_squared()).sum::<f64>() / err.len() as f64).sqrt();
        assert!(rms > 0.005 && rms < 0.06, "horizontal RMS {rms}");
        // Consecutive frames (about 2 s apart here) share much of their error: white noise would make
        // the step error 1.4 times the error.
        let step = (err.windows(2).map(|w| (w[1] - w[0]).xy().norm_squared()).sum::<f64>() / (err.len() - 1) as f64).sqrt();
        assert!(step < 1.1 * rms, "step {step} vs rms {rms} (white noise would give 1.4x)");
        let yaw =
            gt.iter().zip(&rtk).map(|(g, r)| g.world_from_camera.rotation.angle_to(&r.world_from_camera.rotation)).fold(0.0, f64::max);
        assert!(yaw > 0.0 && yaw < 1f64.to_radians(), "rotation error up to {yaw} rad");
        assert_ne!(rtk[3].world_from_camera, super::rtk(&gt, 6)[3].world_from_camera, "seeded");
    }

    #[test]
    fn odometry_follows_the_motion_and_drifts() {
        let cfg = SimConfig { max_frames: 200, frame_spacing: 0.5, ..SimConfig::default() };
        let gt = stamped(&month_path(&cfg, Month::March));
        let odo = odometry(&gt, 7);
        assert_eq!(odo.len(), gt.len());
        assert_eq!(odo[0].world_from_camera, Pose::identity());
        // Step lengths within a few per cent, but the integrated trajectory drifts away.
        for k in 1..gt.len() {
            let g = (gt[k - 1].world_from_camera.inverse() * gt[k].world_from_camera).translation.vector.norm();
            let o = (odo[k - 1].world_from_camera.inverse() * odo[k].world_from_camera).translation.vector.norm();
            assert!((o / g - 1.015).abs() < 0.05, "step {k}: {o} vs {g}");
        }
        let align = gt[0].world_from_camera;
        let end = |p: &Pose| p.translation.vector;
        let drift = (end(&(align * odo.last().expect("odo").world_from_camera)) - end(&gt.last().expect("gt").world_from_camera)).norm();
        assert!(drift > 0.3 && drift < 15.0, "drift after {} frames: {drift:.2} m", gt.len());
        assert_ne!(odometry(&gt, 8)[50].world_from_camera, odo[50].world_from_camera, "seeded per month");
    }

    #[test]
    fn loop_is_continuous_and_about_150_m() {
        let cfg = SimConfig::default();
        let lp = Loop::new(&cfg);
        let mut prev = lp.at(0.0).0;
        let mut s = 0.05;
        while s < lp.period() {
            let p = lp.at(s).0;
            let d = ((p.0 - prev.0).powi(2) + (p.1 - prev.1).powi(2)).sqrt();
            assert!(d < 0.0501 && d > 0.049, "jump of {d} at {s}");
            prev = p;
            s += 0.05;
        }
        let frames = month_path(&cfg, Month::March);
        assert!((290..=320).contains(&frames.len()), "{} frames", frames.len());
    }
}
