//! Dataset statistics of session folders: per class and month, the images showing the class,
//! its instances and their pixel area (for `ksi data stats`).
//!
//! In: session folders. Out: [`Stats`], printable as a table.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use std::path::Path;

use ksi_core::{Class, Session};

use crate::error::Result;

/// Counts for one (class, month) cell.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ClassStats {
    /// Images with at least one instance of the class.
    pub images: usize,
    /// Instances.
    pub instances: usize,
    /// Sum of mask pixel counts.
    pub pixels: u64,
}

/// Statistics of a set of sessions.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Stats {
    /// Annotated images per month (`unknown` when a session has no month).
    pub images: BTreeMap<String, usize>,
    /// Frames without an annotation file, per month.
    pub unannotated: BTreeMap<String, usize>,
    /// Per (class, month).
    pub cells: BTreeMap<(Class, String), ClassStats>,
}

impl Stats {
    /// Totals of one class over all months.
    pub fn class_total(&self, class: Class) -> ClassStats {
        let mut t = ClassStats::default();
        for ((c, _), s) in &self.cells {
            if *c == class {
                t.images += s.images;
                t.instances += s.instances;
                t.pixels += s.pixels;
            }
        }
        t
    }
}

/// Reads every annotation file of `sessions` and counts per class and month. Masks are decoded
/// only when an instance has no stored `area`.
pub fn summary(sessions: &[&Path]) -> Result<Stats> {
    let mut st = Stats::default();
    for dir in sessions {
        let s = Session::open(dir)?;
        let month = s.meta.month.clone().unwrap_or_else(|| "unknown".into());
        for i in 0..s.len() {
            let (w, h) = s.frame_size(i);
            let Some(a) = s.read_annotations(i)? else {
                *st.unannotated.entry(month.clone()).or_default() += 1;
                continue;
            };
            *st.images.entry(month.clone()).or_default() += 1;
            let mut present = BTreeSet::new();
            for inst in &a.instances {
                let px = match inst.area {
                    Some(v) => v,
                    None => inst.mask(w, h)?.area(),
                };
                let cell = st.cells.entry((inst.class, month.clone())).or_default();
                cell.instances += 1;
                cell.pixels += px;
                present.insert(inst.class);
            }
            for c in present {
                st.cells.entry((c, month.clone())).or_default().images += 1;
            }
        }
    }
    Ok(st)
}

impl fmt::Display for Stats {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let months: BTreeSet<&String> = self.images.keys().chain(self.unannotated.keys()).collect();
        for m in &months {
            writeln!(
                f,
                "{m}: {} annotated images, {} without annotations",
                self.images.get(*m).unwrap_or(&0),
                self.unannotated.get(*m).unwrap_or(&0)
            )?;
        }
        write!(f, "{:<10} {:<10} {:>7} {:>9} {:>12}", "class", "month", "images", "instances", "pixels")?;
        for ((c, m), s) in &self.cells {
            write!(f, "\n{:<10} {:<10} {:>7} {:>9} {:>12}", c.name(), m, s.images, s.instances, s.pixels)?;
        }
        for c in Class::ALL {
            let t = self.class_total(c);
            write!(f, "\n{:<10} {:<10} {:>7} {:>9} {:>12}", c.name(), "all", t.images, t.instances, t.pixels)?;
        }
        Ok(())
    }
}
