//! The pair-rule flags of `ksi eval matching` (clap), turned into a [`ksi_eval::PairRule`].

use anyhow::{Result, bail};
use ksi_eval::{BaselineRule, CrossMonthRule, PairRule};

/// How `ksi eval matching` pairs frames: consecutive frames by default, `--baseline` for pairs
/// by GT pose at fixed distances within each month, `--cross-month` for each month against March.
#[derive(Debug, Clone, clap::Args)]
pub struct PairingArgs {
    /// Baselines (metres between the two cameras), comma separated, e.g. 0.5,1,2.5: pairs by GT
    /// pose within each month, one table per baseline plus the curve (matching-baselines.png).
    #[arg(long, value_delimiter = ',', conflicts_with = "cross_month")]
    pub baseline: Vec<f64>,
    /// Largest difference between a pair's camera distance and its baseline, metres.
    #[arg(long, default_value_t = 0.25)]
    pub baseline_tolerance: f64,
    /// Largest angle between the optical axes of a pair (baselines and cross-month), degrees.
    #[arg(long, default_value_t = 30.0)]
    pub max_angle: f64,
    /// Pair each frame of every month with the nearest March pose (the month's frame first).
    #[arg(long)]
    pub cross_month: bool,
    /// Largest distance between the cameras of a cross-month pair, metres.
    #[arg(long, default_value_t = 0.5)]
    pub cross_max_distance: f64,
}

impl PairingArgs {
    /// The pair rule the flags ask for.
    pub fn rule(&self) -> Result<PairRule> {
        if !(self.max_angle.is_finite() && (0.0..=180.0).contains(&self.max_angle)) {
            bail!("--max-angle {}: must be within 0..=180 degrees", self.max_angle);
        }
        if self.cross_month {
            if !(self.cross_max_distance.is_finite() && self.cross_max_distance > 0.0) {
                bail!("--cross-max-distance {}: must be a positive distance in metres", self.cross_max_distance);
            }
            return Ok(PairRule::CrossMonth(CrossMonthRule { max_distance_m: self.cross_max_distance, max_angle_deg: self.max_angle }));
        }
        if self.baseline.is_empty() {
            return Ok(PairRule::Step(1));
        }
        if let Some(b) = self.baseline.iter().find(|b| !(b.is_finite() && **b > 0.0)) {
            bail!("--baseline {b}: baselines must be positive distances in metres");
        }
        if !(self.baseline_tolerance.is_finite() && self.baseline_tolerance >= 0.0) {
            bail!("--baseline-tolerance {}: must be a distance >= 0 in metres", self.baseline_tolerance);
        }
        Ok(PairRule::Baselines(BaselineRule {
            baselines_m: self.baseline.clone(),
            tolerance_m: self.baseline_tolerance,
            max_angle_deg: self.max_angle,
        }))
    }
}

#[cfg(test)]
mod tests {
    use clap::Parser;

    use super::*;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        p: PairingArgs,
    }

    fn rule(args: &[&str]) -> Result<PairRule> {
        let cli = Cli::try_parse_from(std::iter::once("t").chain(args.iter().copied()))?;
        cli.p.rule()
    }

    #[test]
    fn flags_give_the_pair_rule() {
        assert_eq!(rule(&[]).expect("default"), PairRule::Step(1));
        let PairRule::Baselines(b) = rule(&["--baseline", "0.5,1,2.5", "--baseline-tolerance", "0.1"]).expect("baselines") else {
            panic!("not baselines");
        };
        assert_eq!((b.baselines_m, b.tolerance_m, b.max_angle_deg), (vec![0.5, 1.0, 2.5], 0.1, 30.0));
        assert_eq!(
            rule(&["--cross-month", "--max-angle", "20"]).expect("cross"),
            PairRule::CrossMonth(CrossMonthRule { max_distance_m: 0.5, max_angle_deg: 20.0 })
        );
        assert!(rule(&["--baseline", "0"]).is_err());
        assert!(rule(&["--baseline", "1", "--cross-month"]).is_err(), "the two rules conflict");
        assert!(rule(&["--cross-month", "--cross-max-distance", "-1"]).is_err());
    }
}
