//! `ksi eval pose <session>...`: the relative-pose evaluation (`ksi_eval::pose`) as a clap
//! argument struct, so `ksi.rs` only names it.

use std::path::PathBuf;

use anyhow::Result;

/// Relative pose (visual odometry) on consecutive frames of each session (month), with and
/// without KSI: 5-point LO-RANSAC, translation scale from GT, chained into a trajectory; RPE
/// (delta 1 frame) and APE in cm with evo's definitions. Writes <month>_<features>[_ksi].tum,
/// <month>_gt.tum, pose.md and pose.json with --out.
#[derive(Debug, Clone, clap::Args)]
pub struct PoseArgs {
    /// Session folders (one column per month); each needs poses.tum.
    #[arg(required = true)]
    pub sessions: Vec<PathBuf>,
    /// Output folder for trajectories and pose.md / pose.json.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Local features.
    #[arg(long, default_value = "sift", value_parser = ["sift", "orb"])]
    pub features: String,
    /// Only the KSI row (default: both rows).
    #[arg(long, conflicts_with = "no_ksi")]
    pub ksi: bool,
    /// Only the plain row (default: both rows).
    #[arg(long)]
    pub no_ksi: bool,
    /// Use at most this many frames per session (0 = all).
    #[arg(long, default_value_t = 0)]
    pub frames: usize,
    /// Lowe ratio (1.0 = mutual nearest neighbour only).
    #[arg(long, default_value_t = 0.8)]
    pub ratio: f32,
    /// Inlier threshold of the essential-matrix RANSAC (Sampson error), pixels.
    #[arg(long, default_value_t = 1.0)]
    pub max_epipolar_px: f64,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

impl PoseArgs {
    /// The library options these flags stand for.
    pub fn options(&self) -> ksi_eval::pose::PoseOptions {
        let mut opts = ksi_eval::pose::PoseOptions {
            descriptor: if self.features == "orb" { ksi_eval::Descriptor::Orb } else { ksi_eval::Descriptor::Sift },
            with_ksi: !self.no_ksi,
            without_ksi: !self.ksi,
            frames_limit: self.frames,
            progress: !self.quiet,
            ..ksi_eval::pose::PoseOptions::default()
        };
        opts.base.matching.ratio = self.ratio;
        opts.relpose.max_epipolar_px = self.max_epipolar_px;
        opts
    }

    /// Runs the evaluation; returns the Markdown tables.
    pub fn run(&self) -> Result<String> {
        ksi_eval::pose::eval_pose_cmd(&self.sessions, self.out.as_deref(), &self.options())
    }
}
