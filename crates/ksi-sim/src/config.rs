//! Simulator parameters. Every key can be set in a TOML file (`ksi sim --config sim.toml`); missing
//! keys take the defaults below. The README lists the keys.

use serde::{Deserialize, Serialize};

use crate::month::Month;

/// All parameters of a synthetic world and its recordings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// Random seed: same seed and parameters give identical bytes.
    pub seed: u64,
    /// Look of the world: 1 (default for now: the original look, so results made before v2
    /// reproduce) or 2 (shared low-contrast bark, per-month ground, cast shadows, camera
    /// effects). v2 is not the default yet: with it the mapper and demo tests of the workspace
    /// fail (March frames give 210-258 SIFT keypoints against their bar of 500, see the issue 13
    /// report); select it with `world_version = 2` or `ksi sim --world v2`.
    pub world_version: u32,
    /// Months to record, in order.
    pub months: Vec<Month>,
    /// Image width in pixels (intrinsics are the BLT ZED2 ones scaled to it).
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Number of vine rows (>= 4).
    pub rows: usize,
    /// Distance between rows, metres.
    pub row_spacing: f64,
    /// Row length, metres.
    pub row_length: f64,
    /// Smallest and largest distance between vines, metres.
    pub vine_spacing: [f64; 2],
    /// A post stands after every this many vines (plus one at each row end).
    pub post_every: usize,
    /// Camera height above the ground, metres.
    pub camera_height: f64,
    /// Distance between frames along the path, metres.
    pub frame_spacing: f64,
    /// A camera at this frame rate (Hz): a frame every `1 / rate` s of the robot's drive, as a
    /// robot's camera records (`frame_spacing` is then unused; the ingest's `--min-distance`
    /// thins the recording back to keyframes). 0 = a frame every `frame_spacing` metres.
    pub camera_rate_hz: f64,
    /// Length of the robot's loop, metres (alley 1 forward, turn, alley 2 back, turn, alley 1).
    pub loop_length: f64,
    /// Stop after this many frames per month (0 = the whole loop).
    pub max_frames: usize,
    /// Image file format: `png` or `jpg`.
    pub image_format: String,
    /// JPEG quality when `image_format` is `jpg`.
    pub jpeg_quality: u8,
    /// Write depth images.
    pub depth: bool,
    /// Also write `<month>.mcap` (ROS2 CDR) next to each session.
    pub mcap: bool,
    /// Also write `<month>.bag` (ROS 1 bag, the same streams as the MCAP) next to each session.
    pub bag: bool,
    /// Months in which a tractor stands in the headland.
    pub tractor_months: Vec<Month>,
    /// Months in which another robot is in the headland.
    pub robot_months: Vec<Month>,
    /// Standard deviation of the per-pixel sensor noise, in 8-bit levels.
    pub sensor_noise: f32,
    /// Samples per pixel along each axis (world v2 only): 2 = 2x2 supersampled anti-aliasing, 1 = off.
    pub supersample: u32,
    /// Write human-polygon-quality masks instead of the exact ones: each instance's outline is
    /// simplified and its vertices moved by up to `label_error_px` pixels.
    pub realistic_labels: bool,
    /// Largest vertex displacement of the realistic labels, pixels.
    pub label_error_px: f32,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            seed: 7,
            world_version: 1,
            months: vec![Month::March, Month::April, Month::May, Month::June, Month::September],
            width: 640,
            height: 360,
            rows: 4,
            row_spacing: 2.5,
            row_length: 60.0,
            vine_spacing: [1.0, 1.3],
            post_every: 5,
            camera_height: 0.76,
            frame_spacing: 0.5,
            camera_rate_hz: 0.0,
            loop_length: 150.0,
            max_frames: 0,
            image_format: "png".into(),
            jpeg_quality: 92,
            depth: true,
            mcap: false,
            bag: false,
            tractor_months: vec![Month::April, Month::September],
            robot_months: vec![Month::June],
            sensor_noise: 1.5,
            supersample: 2,
            realistic_labels: false,
            label_error_px: 2.0,
        }
    }
}

impl SimConfig {
    /// Reads a TOML config; unknown keys are errors that name the key.
    pub fn from_toml(text: &str) -> Result<Self, String> {
        toml::from_str(text).map_err(|e| e.to_string())
    }

    /// Checks ranges; the message names the key.
    pub fn validate(&self) -> Result<(), String> {
        let err = |k: &str, m: &str| Err(format!("config key `{k}`: {m}"));
        if self.months.is_empty() {
            return err("months", "at least one month is needed");
        }
        if self.width < 32 || self.height < 32 || self.width > 4096 || self.height > 4096 {
            return err("width/height", "must be within 32..=4096");
        }
        if self.rows < 4 {
            return err("rows", "at least 4 rows are needed (the robot drives alleys 1 and 2 and the sheds stand by the outer row)");
        }
        if !(1.5..=5.0).contains(&self.row_spacing) {
            return err("row_spacing", "must be within 1.5..=5 m");
        }
        if !(10.0..=500.0).contains(&self.row_length) {
            return err("row_length", "must be within 10..=500 m");
        }
        let [a, b] = self.vine_spacing;
        if !(a > 0.3 && b >= a && b < 5.0) {
            return err("vine_spacing", "needs 0.3 < min <= max < 5 m");
        }
        if self.post_every == 0 {
            return err("post_every", "must be >= 1");
        }
        if !(0.2..=3.0).contains(&self.camera_height) {
            return err("camera_height", "must be within 0.2..=3 m");
        }
        if !(0.05..=10.0).contains(&self.frame_spacing) {
            return err("frame_spacing", "must be within 0.05..=10 m");
        }
        if !(self.camera_rate_hz == 0.0 || (0.5..=60.0).contains(&self.camera_rate_hz)) {
            return err("camera_rate_hz", "must be 0 (frames by distance) or within 0.5..=60 Hz");
        }
        if !(1.0..=5000.0).contains(&self.loop_length) {
            return err("loop_length", "must be within 1..=5000 m");
        }
        if self.image_format != "png" && self.image_format != "jpg" {
            return err("image_format", "must be `png` or `jpg`");
        }
        if !(1..=100).contains(&self.jpeg_quality) {
            return err("jpeg_quality", "must be within 1..=100");
        }
        if !(0.0..=50.0).contains(&self.sensor_noise) {
            return err("sensor_noise", "must be within 0..=50");
        }
        if !(1..=2).contains(&self.world_version) {
            return err("world_version", "must be 1 (the original look) or 2");
        }
        if !(1..=2).contains(&self.supersample) {
            return err("supersample", "must be 1 or 2");
        }
        if !(0.0..=20.0).contains(&self.label_error_px) {
            return err("label_error_px", "must be within 0..=20");
        }
        Ok(())
    }

    /// Whether this config renders the v2 look.
    pub fn v2(&self) -> bool {
        self.world_version >= 2
    }

    /// A small, fast world for tests and the demo: a 24 m loop segment at 1 m spacing.
    pub fn quick() -> Self {
        Self { months: vec![Month::March, Month::September], loop_length: 24.0, frame_spacing: 1.0, ..Self::default() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn toml_defaults_and_unknown_keys() {
        let c = SimConfig::from_toml("seed = 3\nmonths = [\"march\", \"june\"]\n").expect("toml");
        assert_eq!(c.seed, 3);
        assert_eq!(c.months, vec![Month::March, Month::June]);
        assert_eq!(c.rows, 4);
        let e = SimConfig::from_toml("sed = 3\n").expect_err("unknown key");
        assert!(e.contains("sed"), "{e}");
        let bad = SimConfig { rows: 2, ..SimConfig::default() };
        assert!(bad.validate().expect_err("rows").contains("`rows`"));
        assert!(SimConfig::default().validate().is_ok());
    }
}
