//! Validation reports: what a validator looked at and every rule violation it found.

use std::collections::BTreeMap;
use std::fmt;

/// Most problems kept in a report; the rest are only counted.
pub const MAX_PROBLEMS: usize = 200;

/// One rule violation.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Problem {
    /// Where: file and record, e.g. `annotations.json: annotations[4] (id 5)` or `labels/train/a.txt:3`.
    pub location: String,
    /// Which rule is broken and how.
    pub message: String,
}

/// Outcome of [`crate::validate_coco`] or [`crate::validate_yolo`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Report {
    /// `coco` or `yolo`.
    pub format: String,
    /// Images checked.
    pub images: usize,
    /// Annotations (COCO) or label rows (YOLO) checked.
    pub annotations: usize,
    /// Annotations per class name.
    pub per_class: BTreeMap<String, usize>,
    /// Images without any annotation (background images).
    pub background_images: usize,
    /// The first [`MAX_PROBLEMS`] violations.
    pub problems: Vec<Problem>,
    /// Total number of violations (may exceed `problems.len()`).
    pub problem_count: usize,
}

impl Report {
    /// An empty report for `format`.
    pub fn new(format: &str) -> Self {
        Self { format: format.into(), ..Default::default() }
    }

    /// Whether no rule was broken.
    pub fn is_ok(&self) -> bool {
        self.problem_count == 0
    }

    /// Records a violation.
    pub fn problem(&mut self, location: impl Into<String>, message: impl Into<String>) {
        self.problem_count += 1;
        if self.problems.len() < MAX_PROBLEMS {
            self.problems.push(Problem { location: location.into(), message: message.into() });
        }
    }
}

impl fmt::Display for Report {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{} validation: {} images ({} background), {} annotations: {}",
            self.format,
            self.images,
            self.background_images,
            self.annotations,
            if self.is_ok() { "OK".to_string() } else { format!("{} problems", self.problem_count) }
        )?;
        write!(f, "  per class: {}", crate::common::fmt_counts(&self.per_class))?;
        for p in &self.problems {
            write!(f, "\n  {}: {}", p.location, p.message)?;
        }
        if self.problem_count > self.problems.len() {
            write!(f, "\n  ... and {} more", self.problem_count - self.problems.len())?;
        }
        Ok(())
    }
}
