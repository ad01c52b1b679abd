//! What the map's build stages persist besides images, keypoints, descriptors, points and the
//! vocabulary: the typed build record (options and the last completed stage), the labels and
//! colours of every keypoint, the image pairs, the verified matches and the tracks.
//!
//! Each stage's output is replaced in ONE transaction, so a stage killed half-way leaves the
//! previous content (and the build record still names the stage before it): a re-run redoes it.

use ksi_core::Class;
use rusqlite::{OptionalExtension, params};
use serde::{Deserialize, Serialize};

use crate::db::MapDb;
use crate::error::{MapError, Result};
use crate::types::{ImageId, Observation};

/// The stages of a map build, in order (hloc's `extract_features`, `pairs_from_poses`,
/// `match_features`, tracks, `triangulation`, and the retrieval vocabulary).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BuildStage {
    /// Keypoints, plain and KSI descriptors, labels and colours per image.
    Extract,
    /// Image pairs from the poses.
    Pairs,
    /// Matches per pair, verified against the epipolar geometry of the known poses.
    Match,
    /// Union-find tracks over the verified matches.
    Tracks,
    /// Triangulated, labelled 3D points.
    Triangulate,
    /// Bag-of-words vocabulary and global descriptors.
    Vocabulary,
}

impl BuildStage {
    /// Every stage, in order.
    pub const ALL: [BuildStage; 6] =
        [BuildStage::Extract, BuildStage::Pairs, BuildStage::Match, BuildStage::Tracks, BuildStage::Triangulate, BuildStage::Vocabulary];

    /// `extract`, `pairs`, `match`, `tracks`, `triangulate`, `vocabulary`.
    pub fn name(self) -> &'static str {
        match self {
            BuildStage::Extract => "extract",
            BuildStage::Pairs => "pairs",
            BuildStage::Match => "match",
            BuildStage::Tracks => "tracks",
            BuildStage::Triangulate => "triangulate",
            BuildStage::Vocabulary => "vocabulary",
        }
    }

    /// Parses [`BuildStage::name`].
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == s)
    }

    /// The stage after this one.
    pub fn next(self) -> Option<Self> {
        Self::ALL.into_iter().find(|s| *s > self)
    }
}

impl std::fmt::Display for BuildStage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The options a map was built with that decide its content (a resumed build must use the
/// same; `ksi-loc` extracts queries with the same features).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BuildParams {
    /// Feature kind (`sift`, `orb`, `aliked`, ...).
    pub feature: String,
    /// KSI descriptors computed and matched.
    pub ksi: bool,
    /// Keypoints per image.
    pub max_keypoints: usize,
    /// Frames used (0 = all).
    pub frames: usize,
    /// SIFT first octave (-1 or 0).
    pub sift_first_octave: i32,
    /// SIFT contrast threshold.
    pub sift_contrast_threshold: f64,
    /// The learned extractor's ONNX model, for learned feature kinds.
    pub extractor_model: Option<String>,
}

/// The build record of a map: its options and the last stage that completed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BuildRecord {
    /// Build options.
    pub params: BuildParams,
    /// The last completed stage (`None`: the extraction has not finished).
    pub completed: Option<BuildStage>,
}

impl BuildRecord {
    /// Whether every stage has completed.
    pub fn is_complete(&self) -> bool {
        self.completed == Some(BuildStage::Vocabulary)
    }
}

/// What the map knows of one keypoint besides its position: the instance it lies on and the
/// image colour under it (stored as 12 bytes: class id or 255, r, g, b, track id u64 LE or
/// u64::MAX).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct KeypointInfo {
    /// Class of the instance the keypoint lies on.
    pub class: Option<Class>,
    /// Track id of that instance.
    pub track_id: Option<u64>,
    /// Colour (sRGB).
    pub rgb: [u8; 3],
}

/// Bytes per stored [`KeypointInfo`].
pub const KEYPOINT_INFO_BYTES: usize = 12;

/// The verified matches of one image pair.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PairMatches {
    /// First image.
    pub image1: ImageId,
    /// Second image.
    pub image2: ImageId,
    /// Matches the matcher returned before verification.
    pub raw: usize,
    /// Verified `(keypoint of image1, keypoint of image2)`.
    pub matches: Vec<(u32, u32)>,
}

pub(crate) fn encode_info(info: &[KeypointInfo]) -> Vec<u8> {
    let mut out = Vec::with_capacity(info.len() * KEYPOINT_INFO_BYTES);
    for k in info {
        out.push(k.class.map_or(255, |c| c.index() as u8));
        out.extend_from_slice(&k.rgb);
        out.extend_from_slice(&k.track_id.unwrap_or(u64::MAX).to_le_bytes());
    }
    out
}

fn decode_info(data: &[u8]) -> Option<Vec<KeypointInfo>> {
    data.chunks_exact(KEYPOINT_INFO_BYTES)
        .map(|c| {
            let class = if c[0] == 255 { None } else { Some(*Class::ALL.get(c[0] as usize)?) };
            let t = u64::from_le_bytes([c[4], c[5], c[6], c[7], c[8], c[9], c[10], c[11]]);
            Some(KeypointInfo { class, track_id: (t != u64::MAX).then_some(t), rgb: [c[1], c[2], c[3]] })
        })
        .collect()
}

fn pairs_blob(m: &[(u32, u32)]) -> Vec<u8> {
    m.iter().flat_map(|&(a, b)| a.to_le_bytes().into_iter().chain(b.to_le_bytes())).collect()
}

fn u32_at(c: &[u8], i: usize) -> u32 {
    u32::from_le_bytes([c[i], c[i + 1], c[i + 2], c[i + 3]])
}

impl MapDb {
    /// The build record (`None` for a map written without one, e.g. by `ksi-mapdb` tests).
    pub fn build_record(&self) -> Result<Option<BuildRecord>> {
        let row: Option<(Option<String>, String)> = self
            .conn
            .query_row("SELECT completed, options FROM build WHERE id = 1", [], |r| Ok((r.get(0)?, r.get(1)?)))
            .optional()
            .map_err(self.err("build record"))?;
        let Some((completed, options)) = row else { return Ok(None) };
        let params: BuildParams =
            serde_json::from_str(&options).map_err(|e| MapError::corrupt(&self.path, format!("build record: options: {e}")))?;
        let completed = match completed {
            None => None,
            Some(s) => Some(BuildStage::from_name(&s).ok_or_else(|| MapError::corrupt(&self.path, format!("build record: stage `{s}`")))?),
        };
        Ok(Some(BuildRecord { params, completed }))
    }

    /// Writes (replaces) the build record.
    pub fn set_build_record(&self, record: &BuildRecord) -> Result<()> {
        let options = serde_json::to_string(&record.params).map_err(|e| MapError::invalid(&self.path, format!("build record: {e}")))?;
        self.conn
            .execute(
                "INSERT OR REPLACE INTO build(id, completed, options) VALUES (1, ?1, ?2)",
                params![record.completed.map(BuildStage::name), options],
            )
            .map_err(self.err("write the build record"))?;
        Ok(())
    }

    /// Stores (replaces) the labels and colours of an image's keypoints (`info.len()` must be its
    /// keypoint count).
    pub fn set_keypoint_info(&self, image: ImageId, info: &[KeypointInfo]) -> Result<()> {
        let n = self.keypoint_count(image)?;
        if n != info.len() {
            return Err(MapError::invalid(&self.path, format!("image {image}: {} keypoint labels for {n} keypoints", info.len())));
        }
        self.conn
            .execute(
                "INSERT OR REPLACE INTO keypoint_info(image_id, count, data) VALUES (?1, ?2, ?3)",
                params![image.0, n as i64, encode_info(info)],
            )
            .map_err(self.err("keypoint labels"))?;
        Ok(())
    }

    /// The labels and colours of an image's keypoints (`None` if not stored).
    pub fn keypoint_info(&self, image: ImageId) -> Result<Option<Vec<KeypointInfo>>> {
        let data: Option<Vec<u8>> = self
            .conn
            .prepare_cached("SELECT data FROM keypoint_info WHERE image_id = ?1")
            .and_then(|mut st| st.query_row([image.0], |r| r.get(0)).optional())
            .map_err(self.err("keypoint labels"))?;
        match data {
            None => Ok(None),
            Some(d) => decode_info(&d).map(Some).ok_or_else(|| MapError::corrupt(&self.path, format!("image {image}: keypoint labels"))),
        }
    }

    fn keypoint_count(&self, image: ImageId) -> Result<usize> {
        let n: Option<i64> = self
            .conn
            .query_row("SELECT count FROM keypoints WHERE image_id = ?1", [image.0], |r| r.get(0))
            .optional()
            .map_err(self.err("keypoints"))?;
        n.map(|n| n as usize).ok_or_else(|| MapError::invalid(&self.path, format!("no image {image} in the map")))
    }

    /// Replaces the image pairs, in one transaction.
    pub fn set_pairs(&mut self, pairs: &[(ImageId, ImageId)]) -> Result<()> {
        let path = self.path.clone();
        let e = |what: &'static str| {
            let path = path.clone();
            move |err| MapError::sqlite(&path, what, err)
        };
        let tx = self.conn.transaction().map_err(e("begin pairs"))?;
        tx.execute("DELETE FROM pairs", []).map_err(e("clear pairs"))?;
        {
            let mut st = tx.prepare("INSERT INTO pairs(image_id1, image_id2) VALUES (?1, ?2)").map_err(e("pairs"))?;
            for (a, b) in pairs {
                st.execute(params![a.0, b.0]).map_err(e("write pairs"))?;
            }
        }
        tx.commit().map_err(e("commit pairs"))
    }

    /// The image pairs, in stored order.
    pub fn pairs(&self) -> Result<Vec<(ImageId, ImageId)>> {
        let mut st = self.conn.prepare("SELECT image_id1, image_id2 FROM pairs ORDER BY rowid").map_err(self.err("pairs"))?;
        let rows = st.query_map([], |r| Ok((ImageId(r.get(0)?), ImageId(r.get(1)?)))).map_err(self.err("pairs"))?;
        rows.collect::<std::result::Result<_, _>>().map_err(self.err("pairs"))
    }

    /// Replaces the verified matches of every pair, in one transaction.
    pub fn set_matches(&mut self, matches: &[PairMatches]) -> Result<()> {
        let path = self.path.clone();
        let e = |what: &'static str| {
            let path = path.clone();
            move |err| MapError::sqlite(&path, what, err)
        };
        let tx = self.conn.transaction().map_err(e("begin matches"))?;
        tx.execute("DELETE FROM matches", []).map_err(e("clear matches"))?;
        {
            let mut st = tx
                .prepare("INSERT INTO matches(image_id1, image_id2, raw, count, data) VALUES (?1, ?2, ?3, ?4, ?5)")
                .map_err(e("matches"))?;
            for m in matches {
                st.execute(params![m.image1.0, m.image2.0, m.raw as i64, m.matches.len() as i64, pairs_blob(&m.matches)])
                    .map_err(e("write matches"))?;
            }
        }
        tx.commit().map_err(e("commit matches"))
    }

    /// The verified matches, in stored order.
    pub fn matches(&self) -> Result<Vec<PairMatches>> {
        let mut st =
            self.conn.prepare("SELECT image_id1, image_id2, raw, data FROM matches ORDER BY rowid").map_err(self.err("matches"))?;
        let rows = st
            .query_map([], |r| Ok((r.get::<_, i64>(0)?, r.get::<_, i64>(1)?, r.get::<_, i64>(2)?, r.get::<_, Vec<u8>>(3)?)))
            .map_err(self.err("matches"))?;
        let mut out = Vec::new();
        for row in rows {
            let (a, b, raw, data) = row.map_err(self.err("matches"))?;
            let matches = data.chunks_exact(8).map(|c| (u32_at(c, 0), u32_at(c, 4))).collect();
            out.push(PairMatches { image1: ImageId(a), image2: ImageId(b), raw: raw as usize, matches });
        }
        Ok(out)
    }

    /// Replaces the tracks (each at least two observations), in one transaction.
    pub fn set_tracks(&mut self, tracks: &[Vec<Observation>]) -> Result<()> {
        if let Some(t) = tracks.iter().find(|t| t.len() < 2) {
            return Err(MapError::invalid(&self.path, format!("a track of {} observation(s); tracks need two", t.len())));
        }
        let path = self.path.clone();
        let e = |what: &'static str| {
            let path = path.clone();
            move |err| MapError::sqlite(&path, what, err)
        };
        let tx = self.conn.transaction().map_err(e("begin tracks"))?;
        tx.execute("DELETE FROM tracks", []).map_err(e("clear tracks"))?;
        {
            let mut st = tx.prepare("INSERT INTO tracks(count, data) VALUES (?1, ?2)").map_err(e("tracks"))?;
            for t in tracks {
                let blob: Vec<u8> = t.iter().flat_map(|o| o.image.0.to_le_bytes().into_iter().chain(o.keypoint.to_le_bytes())).collect();
                st.execute(params![t.len() as i64, blob]).map_err(e("write tracks"))?;
            }
        }
        tx.commit().map_err(e("commit tracks"))
    }

    /// The tracks, in stored order.
    pub fn tracks(&self) -> Result<Vec<Vec<Observation>>> {
        let mut st = self.conn.prepare("SELECT data FROM tracks ORDER BY id").map_err(self.err("tracks"))?;
        let rows = st.query_map([], |r| r.get::<_, Vec<u8>>(0)).map_err(self.err("tracks"))?;
        let mut out = Vec::new();
        for row in rows {
            let data = row.map_err(self.err("tracks"))?;
            out.push(
                data.chunks_exact(12)
                    .map(|c| Observation {
                        image: ImageId(i64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]])),
                        keypoint: u32_at(c, 8),
                    })
                    .collect(),
            );
        }
        Ok(out)
    }
}
