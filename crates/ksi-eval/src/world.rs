//! The synthetic world's description (`world.json` next to the month folders), used for the
//! per-row evaluation and to check semantic answers against GT. Optional everywhere: without it
//! results are grouped as `all` and answers are not checked. (The mapper's former private
//! reader, moved as is; `ksi-sim` is to own the file's type.)

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde::Deserialize;

/// One object of `world.json`.
#[derive(Debug, Clone, Deserialize)]
pub struct WorldObject {
    /// Track id (the instances' `track_id`).
    pub track_id: u64,
    /// Class name.
    pub class: String,
    /// Row index.
    #[serde(default)]
    pub row: Option<usize>,
    /// Index along the row.
    #[serde(default)]
    pub index: Option<usize>,
    /// Ground position (x, y), metres.
    pub position: [f64; 2],
}

#[derive(Debug, Deserialize)]
struct WorldFile {
    format: String,
    rows_x: Vec<f64>,
    #[serde(default)]
    config: serde_json::Value,
    objects: Vec<WorldObject>,
}

/// Rows and objects of a synthetic world.
#[derive(Debug, Clone)]
pub struct WorldInfo {
    /// The file it was read from.
    pub path: PathBuf,
    /// x of each row.
    pub rows_x: Vec<f64>,
    /// Row length (rows span y = 0 .. row_length).
    pub row_length: f64,
    /// Every object.
    pub objects: Vec<WorldObject>,
}

impl WorldInfo {
    /// Reads `world.json` from the session folder or its parent, `None` if neither has one.
    pub fn find(session_dir: &Path) -> Result<Option<Self>> {
        for dir in [Some(session_dir), session_dir.parent()].into_iter().flatten() {
            let p = dir.join("world.json");
            if p.exists() {
                return Self::read(&p).map(Some);
            }
        }
        Ok(None)
    }

    /// Reads a `world.json`.
    pub fn read(path: &Path) -> Result<Self> {
        let bytes = ksi_core::io::read(path)?;
        let w: WorldFile = serde_json::from_slice(&bytes).with_context(|| format!("{}", path.display()))?;
        if w.format != "ksi-sim-world" {
            bail!("{}: format `{}`, expected `ksi-sim-world`", path.display(), w.format);
        }
        let row_length = w.config.get("row_length").and_then(|v| v.as_f64()).unwrap_or(60.0);
        Ok(Self { path: path.to_path_buf(), rows_x: w.rows_x, row_length, objects: w.objects })
    }

    /// The lane a camera at ground position (x, y) drives in: `rows a-b` (between rows a and
    /// b, 0-based), `outside` beyond the outer rows, `headland` beyond the row ends.
    pub fn lane_of(&self, x: f64, y: f64) -> String {
        if y < 0.0 || y > self.row_length {
            return "headland".into();
        }
        for (a, w) in self.rows_x.windows(2).enumerate() {
            if x >= w[0] && x < w[1] {
                return format!("rows {a}-{}", a + 1);
            }
        }
        "outside".into()
    }

    /// Row of an object by track id.
    pub fn row_of_track(&self, track: u64) -> Option<usize> {
        self.objects.iter().find(|o| o.track_id == track).and_then(|o| o.row)
    }

    /// The trunk nearest to ground position (x, y) and its distance.
    pub fn nearest_trunk(&self, x: f64, y: f64) -> Option<(&WorldObject, f64)> {
        self.objects
            .iter()
            .filter(|o| o.class == "trunk")
            .map(|o| (o, ((o.position[0] - x).powi(2) + (o.position[1] - y).powi(2)).sqrt()))
            .min_by(|a, b| a.1.total_cmp(&b.1))
    }
}
