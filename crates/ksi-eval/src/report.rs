//! The report: one row per configuration, one column group per month; markdown in the layout
//! of the paper's tables and JSON with every raw count.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};
use serde::Serialize;

use crate::config::EvalOptions;
use crate::pairing::{BaselineRule, PairRule};
use crate::score::MatchCounts;

/// Results of one session (month).
#[derive(Debug, Clone, Serialize)]
pub struct MonthResult {
    /// Column label (month name, else session name).
    pub label: String,
    /// Session folder.
    pub session: String,
    /// Frames used.
    pub frames: usize,
    /// Frame pairs scored.
    pub pairs: usize,
    /// Whether (b) could be computed (GT depth and poses present).
    pub precision_available: bool,
    /// Exclusions and caveats.
    pub notes: Vec<String>,
    /// Counts per configuration, in the report's row order.
    pub counts: Vec<MatchCounts>,
}

/// One table row.
#[derive(Debug, Clone, Serialize)]
pub struct ConfigRow {
    /// Full name.
    pub name: String,
    /// `SIFT` or `ORB`.
    pub descriptor: String,
    /// Matcher description.
    pub matcher: String,
    /// KSI description (`-` for none).
    pub ksi: String,
}

/// The whole experiment.
#[derive(Debug, Clone, Serialize)]
pub struct EvalReport {
    /// Rows.
    pub configs: Vec<ConfigRow>,
    /// Column groups.
    pub months: Vec<MonthResult>,
    /// Settings of the run, for the record.
    pub settings: Settings,
}

/// Settings recorded with the report.
#[derive(Debug, Clone, Serialize)]
pub struct Settings {
    /// Pair step (1 = consecutive frames; 0 when pairs are chosen by pose).
    pub pair_step: usize,
    /// The pair rule.
    pub pairing: PairRule,
    /// How pairs were chosen, in words.
    pub pair_rule: String,
    /// The baseline of this table (pairs by baseline), metres.
    pub baseline_m: Option<f64>,
    /// Frames limit per session (0 = all).
    pub frames_limit: usize,
    /// Ratio test threshold.
    pub ratio: f32,
    /// Mutual check.
    pub mutual: bool,
    /// Assignment radius, pixels.
    pub assign_radius: u32,
    /// Semantic classes.
    pub classes: Vec<String>,
    /// SIFT keypoint cap.
    pub sift_max_keypoints: usize,
    /// ORB keypoint cap.
    pub orb_max_keypoints: usize,
    /// Encoder.
    pub encoder: String,
    /// Reprojection threshold for (b), pixels.
    pub reprojection_threshold_px: f64,
}

fn pct(x: Option<f64>) -> String {
    x.map_or("n/a".into(), |v| format!("{:.1} %", 100.0 * v))
}

impl EvalReport {
    pub(crate) fn new(opts: &EvalOptions, months: Vec<MonthResult>, baseline_m: Option<f64>) -> Self {
        let matcher = format!("MNN (ratio {}{})", opts.matching.ratio, if opts.matching.mutual { ", mutual" } else { "" });
        let configs = opts
            .configs
            .iter()
            .map(|c| ConfigRow {
                name: c.name(),
                descriptor: c.descriptor.label().into(),
                matcher: match (c.descriptor, c.two_pass) {
                    (crate::config::Descriptor::Sift, false) => format!("{matcher}, L2"),
                    (crate::config::Descriptor::Orb, false) => format!("{matcher}, Hamming"),
                    (crate::config::Descriptor::Sift, true) => format!("{matcher}, L2, 2-pass sem/bg"),
                    (crate::config::Descriptor::Orb, true) => format!("{matcher}, Hamming, 2-pass sem/bg"),
                },
                ksi: c.ksi.label_with(c.encoder),
            })
            .collect();
        let settings = Settings {
            pair_step: match opts.pairing {
                PairRule::Step(k) => k,
                _ => 0,
            },
            pairing: opts.pairing.clone(),
            pair_rule: opts.pairing.describe(),
            baseline_m,
            frames_limit: opts.frames_limit,
            ratio: opts.matching.ratio,
            mutual: opts.matching.mutual,
            assign_radius: opts.assign.radius,
            classes: opts.classes.classes().iter().map(|c| c.to_string()).collect(),
            sift_max_keypoints: opts.sift.max_keypoints,
            orb_max_keypoints: opts.orb.max_keypoints,
            encoder: {
                let rp = format!(
                    "RP: random projection (dim {}, seed {:#x}, reference coverage {}, input blur {} cells)",
                    opts.encoder.dim, opts.encoder.seed, opts.encoder.reference_coverage, opts.encoder.smoothing
                );
                match (&opts.trained_encoder, opts.configs.iter().any(|c| c.uses_trained())) {
                    (Some(t), true) => format!("{rp}; AE: {}", t.0.name()),
                    _ => rp,
                }
            },
            reprojection_threshold_px: opts.reprojection_threshold_px,
        };
        Self { configs, months, settings }
    }

    /// Counts of row `c` in month `m`.
    pub fn counts(&self, c: usize, m: usize) -> &MatchCounts {
        &self.months[m].counts[c]
    }

    /// Markdown: the accuracy table (per month: (a), (b), matches (semantic-semantic); with
    /// pairs chosen by pose also (a') and the matches whose first keypoint is on an instance),
    /// then the match-domain table and the notes.
    pub fn to_markdown(&self) -> String {
        let mut s = String::new();
        let by_pose = !matches!(self.settings.pairing, PairRule::Step(_));
        let title = match (&self.settings.pairing, self.settings.baseline_m) {
            (PairRule::Step(_), _) => self.settings.pair_rule.clone(),
            (_, Some(b)) => format!("baseline {b} m"),
            _ => "each month against March, by pose".to_string(),
        };
        let _ = writeln!(s, "## Matching accuracy ({title})\n");
        if by_pose {
            let _ = writeln!(s, "Pairs: {}.\n", self.settings.pair_rule);
            let _ = writeln!(
                s,
                "(a) instance accuracy: share of semantic-semantic matches (both keypoints within {} px of a {} mask) whose two \
                 instances have the same track id. (a') the same numerator over every match whose first keypoint is on an \
                 instance (a match to background counts as wrong). (b) precision: share of matches with reprojection error < {} px \
                 (GT depth of the first frame, GT poses); matches without depth are excluded from (b). n: matches (semantic-semantic \
                 / first keypoint on an instance), summed over pairs.\n",
                self.settings.assign_radius,
                self.settings.classes.join("/"),
                self.settings.reprojection_threshold_px
            );
        } else {
            let _ = writeln!(
                s,
                "(a) instance accuracy: share of semantic-semantic matches (keypoints within {} px of a {} mask) whose two \
                 instances have the same track id. (b) precision: share of matches with reprojection error < {} px (GT depth of \
                 frame A, GT poses); matches without depth are excluded from (b). n: matches (semantic-semantic), summed over pairs.\n",
                self.settings.assign_radius,
                self.settings.classes.join("/"),
                self.settings.reprojection_threshold_px
            );
        }
        let _ = write!(s, "| Descriptor | Matcher | KSI |");
        for m in &self.months {
            if by_pose {
                let _ = write!(s, " {0} (a) | {0} (a') | {0} (b) | {0} n (sem-sem / first on inst.) |", m.label);
            } else {
                let _ = write!(s, " {0} (a) | {0} (b) | {0} n (sem-sem) |", m.label);
            }
        }
        let _ = write!(s, "\n|---|---|---|");
        for _ in &self.months {
            let _ = write!(s, "{}", if by_pose { "---:|---:|---:|---:|" } else { "---:|---:|---:|" });
        }
        s.push('\n');
        for (c, row) in self.configs.iter().enumerate() {
            let _ = write!(s, "| {} | {} | {} |", row.descriptor, row.matcher, row.ksi);
            for (m, month) in self.months.iter().enumerate() {
                let k = self.counts(c, m);
                let b = if month.precision_available { pct(k.precision()) } else { "excluded".into() };
                if by_pose {
                    let _ = write!(
                        s,
                        " {} | {} | {} | {} ({} / {}) |",
                        pct(k.instance_accuracy()),
                        pct(k.instance_accuracy_first()),
                        b,
                        k.matches,
                        k.sem_sem,
                        k.first_tracked
                    );
                } else {
                    let _ = write!(s, " {} | {} | {} ({}) |", pct(k.instance_accuracy()), b, k.matches, k.sem_sem);
                }
            }
            s.push('\n');
        }
        let _ = writeln!(s, "\n### Match domains (A <-> B; count and share of all matches)\n");
        let _ = writeln!(s, "| Descriptor | KSI | Month | sem<->sem | sem<->bg | bg<->sem | bg<->bg | total | (b) sem<->sem |");
        let _ = writeln!(s, "|---|---|---|---:|---:|---:|---:|---:|---:|");
        for (c, row) in self.configs.iter().enumerate() {
            for (m, month) in self.months.iter().enumerate() {
                let k = self.counts(c, m);
                let sh = k.domain_shares();
                let cell = |n: u64, x: Option<f64>| format!("{n} ({})", pct(x));
                let b = if month.precision_available { pct(k.sem_sem_precision()) } else { "excluded".into() };
                let _ = writeln!(
                    s,
                    "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                    row.descriptor,
                    row.ksi,
                    month.label,
                    cell(k.sem_sem, sh[0]),
                    cell(k.sem_bg, sh[1]),
                    cell(k.bg_sem, sh[2]),
                    cell(k.bg_bg, sh[3]),
                    k.matches,
                    b
                );
            }
        }
        let _ = writeln!(s, "\n### Data\n");
        for m in &self.months {
            let excluded: Vec<String> = self
                .configs
                .iter()
                .enumerate()
                .filter(|&(c, _)| m.counts[c].without_depth > 0)
                .map(|(c, r)| format!("{}: {}", r.name, m.counts[c].without_depth))
                .collect();
            let _ = write!(s, "- {}: {} frames, {} pairs ({})", m.label, m.frames, m.pairs, m.session);
            if !excluded.is_empty() {
                let _ = write!(s, "; matches without depth (excluded from (b)): {}", excluded.join(", "));
            }
            s.push('\n');
            for n in &m.notes {
                let _ = writeln!(s, "  - {n}");
            }
        }
        let _ = writeln!(
            s,
            "- SIFT <= {} and ORB <= {} keypoints per image; masks from the session annotations; encoder: {}.",
            self.settings.sift_max_keypoints, self.settings.orb_max_keypoints, self.settings.encoder
        );
        s
    }

    /// JSON with settings, rows and per-month raw counts plus the derived shares.
    pub fn to_json(&self) -> serde_json::Value {
        let mut v = serde_json::to_value(self).unwrap_or(serde_json::Value::Null);
        // Derived values next to the counts, so readers need not recompute them.
        if let Some(months) = v.get_mut("months").and_then(|m| m.as_array_mut()) {
            for (mj, m) in months.iter_mut().zip(&self.months) {
                let derived: Vec<serde_json::Value> = m
                    .counts
                    .iter()
                    .enumerate()
                    .map(|(c, k)| {
                        serde_json::json!({
                            "config": self.configs[c].name,
                            "instance_accuracy": k.instance_accuracy(),
                            "instance_accuracy_first": k.instance_accuracy_first(),
                            "precision": if m.precision_available { k.precision() } else { None },
                            "sem_sem_precision": if m.precision_available { k.sem_sem_precision() } else { None },
                            "domain_shares": {
                                "sem_sem": k.domain_shares()[0],
                                "sem_bg": k.domain_shares()[1],
                                "bg_sem": k.domain_shares()[2],
                                "bg_bg": k.domain_shares()[3],
                            },
                        })
                    })
                    .collect();
                mj["metrics"] = serde_json::Value::Array(derived);
            }
        }
        v
    }

    /// Writes `matching.md` and `matching.json` into `dir` atomically.
    pub fn write(&self, dir: &Path) -> Result<()> {
        ksi_core::io::write_atomic(&dir.join("matching.md"), self.to_markdown().as_bytes())
            .with_context(|| format!("writing {}", dir.join("matching.md").display()))?;
        let mut json = serde_json::to_vec_pretty(&self.to_json()).context("serialising the report")?;
        json.push(b'\n');
        ksi_core::io::write_atomic(&dir.join("matching.json"), &json)
            .with_context(|| format!("writing {}", dir.join("matching.json").display()))?;
        Ok(())
    }
}

/// The matching experiment at several baselines (pairs by GT pose within each month): one
/// [`EvalReport`] per baseline and the curve of instance accuracy over the baselines.
#[derive(Debug, Clone, Serialize)]
pub struct BaselineReport {
    /// The pair rule.
    pub rule: BaselineRule,
    /// One report per baseline, in the rule's order.
    pub reports: Vec<EvalReport>,
}

/// File name of the curve written next to `matching.md`.
pub const CURVE_PNG: &str = "matching-baselines.png";

impl BaselineReport {
    /// Markdown: the curve as a table (rows: configuration and baseline; per month (a), (a') and
    /// the pairs), the figure's caption, then each baseline's full tables.
    pub fn to_markdown(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "## Instance accuracy against the baseline\n");
        let _ = writeln!(
            s,
            "Pairs: {}. (a): semantic-semantic matches on the same instance; (a'): the same over every match whose first \
             keypoint is on an instance.\n",
            PairRule::Baselines(self.rule.clone()).describe()
        );
        let Some(first) = self.reports.first() else {
            return s;
        };
        let _ = write!(s, "| Descriptor | Matcher | KSI | baseline |");
        for m in &first.months {
            let _ = write!(s, " {0} (a) | {0} (a') | {0} pairs |", m.label);
        }
        let _ = write!(s, "\n|---|---|---|---:|");
        for _ in &first.months {
            let _ = write!(s, "---:|---:|---:|");
        }
        s.push('\n');
        for (c, row) in first.configs.iter().enumerate() {
            for (r, b) in self.reports.iter().zip(&self.rule.baselines_m) {
                let _ = write!(s, "| {} | {} | {} | {b} m |", row.descriptor, row.matcher, row.ksi);
                for (m, month) in r.months.iter().enumerate() {
                    let k = r.counts(c, m);
                    let _ = write!(s, " {} | {} | {} |", pct(k.instance_accuracy()), pct(k.instance_accuracy_first()), month.pairs);
                }
                s.push('\n');
            }
        }
        let _ = writeln!(s, "\n{CURVE_PNG}: {}\n", crate::plot::BASELINE_CURVE_CAPTION);
        for r in &self.reports {
            s.push_str(&r.to_markdown());
            s.push('\n');
        }
        s
    }

    /// JSON: the rule and every baseline's report (as [`EvalReport::to_json`]).
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "rule": self.rule,
            "baselines_m": self.rule.baselines_m,
            "reports": self.reports.iter().map(EvalReport::to_json).collect::<Vec<_>>(),
        })
    }

    /// Writes `matching.md`, `matching.json` and the curve PNG into `dir` atomically.
    pub fn write(&self, dir: &Path) -> Result<()> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        ksi_core::io::write_atomic(&dir.join("matching.md"), self.to_markdown().as_bytes())
            .with_context(|| format!("writing {}", dir.join("matching.md").display()))?;
        let mut json = serde_json::to_vec_pretty(&self.to_json()).context("serialising the report")?;
        json.push(b'\n');
        ksi_core::io::write_atomic(&dir.join("matching.json"), &json)
            .with_context(|| format!("writing {}", dir.join("matching.json").display()))?;
        let png = crate::plot::baseline_curve_png(self)?;
        crate::plot::save_png(&png, &dir.join(CURVE_PNG))?;
        Ok(())
    }
}
