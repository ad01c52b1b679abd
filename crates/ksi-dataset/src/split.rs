//! Leak-free train/val/test splits: frames are grouped into scenes so that near-duplicate frames
//! (neighbours along the robot's path) never straddle two splits, and whole scenes are assigned
//! to splits with a seeded shuffle per month.
//!
//! In: session folders and [`SplitOptions`]. Out: a [`SplitPlan`], written as JSON
//! ([`SplitPlan::write`], atomic) and turned into a YOLO [`SplitRule`] ([`SplitPlan::rule`]) for
//! [`crate::export_yolo`].
//!
//! A **scene** is a run of consecutive frames of one session whose camera centres (`poses.tum`)
//! stay within `scene_gap_m` of the scene's first frame; a session without poses is cut into
//! runs of `scene_frames` consecutive frames. With [`SplitBy::Sequence`] the unit is a whole
//! session, with [`SplitBy::Month`] a whole month.
//!
//! **Assignment**: per month (for `Month`, over all months), the units are shuffled with the seed
//! and each goes, in that order, to the split whose remaining need `ratio * frames - assigned` is
//! largest (ties: train, val, test). This keeps every split of every month within one unit's
//! size of its target: a split can only receive a unit while its need is the largest and hence
//! positive, so no need drops below `-max_unit`; and a split left with a need above `max_unit`
//! would force every other split to end with a positive need, contradicting that the needs sum
//! to zero. Every frame of a session counts (annotated or not), so the plan does not change when
//! annotation progresses.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use ksi_core::Session;
use serde::{Deserialize, Serialize};

use crate::error::{DatasetError, Result};
use crate::yolo::{Split, SplitRule};

/// What a split unit is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SplitBy {
    /// Scenes (runs of nearby consecutive frames).
    #[default]
    Scene,
    /// Whole sessions (recordings).
    Sequence,
    /// Whole months (all sessions of a month in one split).
    Month,
}

/// Options of [`split`].
#[derive(Debug, Clone, PartialEq)]
pub struct SplitOptions {
    /// Seed of the shuffle.
    pub seed: u64,
    /// Target fractions `[train, val, test]` (normalised; must be finite, >= 0, not all 0).
    pub ratios: [f64; 3],
    /// Unit of assignment.
    pub by: SplitBy,
    /// Largest distance of a scene's camera centres from its first frame's (metres).
    pub scene_gap_m: f64,
    /// Scene length in frames for sessions without poses.
    pub scene_frames: usize,
}

impl Default for SplitOptions {
    fn default() -> Self {
        Self { seed: 0, ratios: [0.7, 0.2, 0.1], by: SplitBy::Scene, scene_gap_m: 5.0, scene_frames: 10 }
    }
}

/// One unit of the plan: consecutive frames of one session (or, for `Sequence`/`Month`, a whole
/// session), all in one split.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    /// Session name (`session.json` `name`).
    pub session: String,
    /// Month of the session (`unknown` when absent).
    pub month: String,
    /// Index of the first frame in the session.
    pub first: usize,
    /// Image stems of the frames, in order.
    pub frames: Vec<String>,
    /// Assigned split.
    pub split: Split,
    /// Whether the scene was cut by poses (else by frame count).
    pub by_pose: bool,
}

/// The result of [`split`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SplitPlan {
    /// Seed used.
    pub seed: u64,
    /// Normalised ratios `[train, val, test]`.
    pub ratios: [f64; 3],
    /// Unit of assignment.
    pub by: SplitBy,
    /// Scene gap in metres.
    pub scene_gap_m: f64,
    /// Scenes in session then frame order.
    pub scenes: Vec<Scene>,
    /// Frames per month and split `[train, val, test]`.
    pub counts: BTreeMap<String, [usize; 3]>,
}

impl Serialize for Split {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl<'de> Deserialize<'de> for Split {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        Split::ALL
            .into_iter()
            .find(|x| x.name() == s)
            .ok_or_else(|| serde::de::Error::custom(format!("unknown split `{s}` (expected train, val or test)")))
    }
}

/// splitmix64 step: a tiny, stable PRNG (no `rand` dependency, same plan on every platform).
fn splitmix(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

fn month_seed(seed: u64, month: &str) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64 ^ seed;
    for b in month.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// Seeded Fisher–Yates shuffle.
fn shuffle<T>(v: &mut [T], seed: u64) {
    let mut st = seed;
    for i in (1..v.len()).rev() {
        let j = (splitmix(&mut st) % (i as u64 + 1)) as usize;
        v.swap(i, j);
    }
}

/// Cuts one session into scenes (unassigned: split = train).
fn session_scenes(s: &Session, opts: &SplitOptions) -> Result<Vec<Scene>> {
    let month = s.meta.month.clone().unwrap_or_else(|| "unknown".into());
    let stems: Vec<String> = s.meta.frames.iter().map(|f| f.stem()).collect();
    let mk = |first: usize, end: usize, by_pose: bool| Scene {
        session: s.meta.name.clone(),
        month: month.clone(),
        first,
        frames: stems[first..end].to_vec(),
        split: Split::Train,
        by_pose,
    };
    if stems.is_empty() {
        return Ok(Vec::new());
    }
    if opts.by != SplitBy::Scene {
        return Ok(vec![mk(0, stems.len(), false)]);
    }
    let poses = s.read_poses()?.filter(|p| p.len() == stems.len());
    let mut out = Vec::new();
    match poses {
        Some(p) => {
            let gap = if opts.scene_gap_m.is_finite() && opts.scene_gap_m >= 0.0 { opts.scene_gap_m } else { 5.0 };
            let mut first = 0;
            for i in 1..p.len() {
                let d = (p[i].world_from_camera.translation.vector - p[first].world_from_camera.translation.vector).norm();
                if !(d <= gap) {
                    out.push(mk(first, i, true));
                    first = i;
                }
            }
            out.push(mk(first, p.len(), true));
        }
        None => {
            let n = opts.scene_frames.max(1);
            let mut first = 0;
            while first < stems.len() {
                let end = (first + n).min(stems.len());
                out.push(mk(first, end, false));
                first = end;
            }
        }
    }
    Ok(out)
}

/// Greedy largest-need assignment of `units` (indices into `scenes`, already shuffled; a unit is
/// a list of scene indices that must share a split).
fn assign(scenes: &mut [Scene], units: &[Vec<usize>], ratios: [f64; 3]) {
    let size = |u: &Vec<usize>, sc: &[Scene]| u.iter().map(|&k| sc[k].frames.len()).sum::<usize>();
    let total: usize = units.iter().map(|u| size(u, scenes)).sum();
    let mut got = [0usize; 3];
    for u in units {
        let need = |k: usize| ratios[k] * total as f64 - got[k] as f64;
        let mut best = 0;
        for k in 1..3 {
            if need(k) > need(best) {
                best = k;
            }
        }
        got[best] += size(u, scenes);
        for &k in u {
            scenes[k].split = Split::ALL[best];
        }
    }
}

/// Groups the frames of `sessions` into scenes and assigns whole scenes to splits (see the
/// module docs). Session names must be unique (the plan is keyed by session name and stem).
pub fn split(sessions: &[&Path], opts: &SplitOptions) -> Result<SplitPlan> {
    let sum: f64 = opts.ratios.iter().sum();
    if opts.ratios.iter().any(|r| !r.is_finite() || *r < 0.0) || !(sum > 0.0) {
        return Err(DatasetError::Usage(format!("split ratios {:?} must be finite, >= 0 and not all zero", opts.ratios)));
    }
    let ratios = opts.ratios.map(|r| r / sum);
    let mut scenes = Vec::new();
    let mut names = HashSet::new();
    for dir in sessions {
        let s = Session::open(dir)?;
        if !names.insert(s.meta.name.clone()) {
            return Err(DatasetError::Usage(format!(
                "{}: session name `{}` is used by another session; split plans are keyed by session name",
                dir.display(),
                s.meta.name
            )));
        }
        scenes.extend(session_scenes(&s, opts)?);
    }
    // Units per stratum: per month for Scene/Sequence; one stratum of whole months for Month.
    let mut strata: BTreeMap<String, Vec<Vec<usize>>> = BTreeMap::new();
    match opts.by {
        SplitBy::Scene | SplitBy::Sequence => {
            for (k, sc) in scenes.iter().enumerate() {
                strata.entry(sc.month.clone()).or_default().push(vec![k]);
            }
        }
        SplitBy::Month => {
            let mut by_month: BTreeMap<String, Vec<usize>> = BTreeMap::new();
            for (k, sc) in scenes.iter().enumerate() {
                by_month.entry(sc.month.clone()).or_default().push(k);
            }
            strata.insert(String::new(), by_month.into_values().collect());
        }
    }
    for (m, units) in &mut strata {
        shuffle(units, month_seed(opts.seed, m));
        assign(&mut scenes, units, ratios);
    }
    let mut counts: BTreeMap<String, [usize; 3]> = BTreeMap::new();
    for sc in &scenes {
        counts.entry(sc.month.clone()).or_default()[sc.split as usize] += sc.frames.len();
    }
    Ok(SplitPlan { seed: opts.seed, ratios, by: opts.by, scene_gap_m: opts.scene_gap_m, scenes, counts })
}

impl SplitPlan {
    /// Writes the plan as pretty JSON (temp file, fsync, rename).
    pub fn write(&self, path: &Path) -> Result<()> {
        Ok(ksi_core::io::write_json_atomic(path, self)?)
    }

    /// Reads a plan written by [`SplitPlan::write`].
    pub fn read(path: &Path) -> Result<SplitPlan> {
        let bytes = std::fs::read(path).map_err(|e| DatasetError::io(path, e))?;
        serde_json::from_slice(&bytes).map_err(|e| DatasetError::json(path, &e))
    }

    /// Split of every frame, keyed by (session name, image stem).
    pub fn frame_map(&self) -> HashMap<(String, String), Split> {
        let mut m = HashMap::new();
        for sc in &self.scenes {
            for f in &sc.frames {
                m.insert((sc.session.clone(), f.clone()), sc.split);
            }
        }
        m
    }

    /// The plan as a YOLO split rule ([`SplitRule::Custom`]); frames not in the plan go to train.
    pub fn rule(&self) -> SplitRule {
        let m = Arc::new(self.frame_map());
        SplitRule::Custom(Arc::new(move |session: &str, stem: &str| {
            m.get(&(session.to_string(), stem.to_string())).copied().unwrap_or(Split::Train)
        }))
    }

    /// Largest scene (unit) size in frames.
    pub fn max_scene_frames(&self) -> usize {
        self.scenes.iter().map(|s| s.frames.len()).max().unwrap_or(0)
    }
}

impl fmt::Display for SplitPlan {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let by_pose = self.scenes.iter().filter(|s| s.by_pose).count();
        write!(
            f,
            "split plan (seed {}, by {:?}, ratios {:.2}/{:.2}/{:.2}): {} scenes ({} cut by poses, largest {} frames)",
            self.seed,
            self.by,
            self.ratios[0],
            self.ratios[1],
            self.ratios[2],
            self.scenes.len(),
            by_pose,
            self.max_scene_frames()
        )?;
        for (m, c) in &self.counts {
            write!(f, "\n  {m}: train {}, val {}, test {}", c[0], c[1], c[2])?;
        }
        Ok(())
    }
}

/// Used by the CLI: the split plan of `sessions` written to `out_json`.
pub(crate) fn plan_to_json(sessions: &[PathBuf], out_json: &Path, seed: u64, ratios: [f64; 3]) -> Result<SplitPlan> {
    let refs: Vec<&Path> = sessions.iter().map(|p| p.as_path()).collect();
    let plan = split(&refs, &SplitOptions { seed, ratios, ..SplitOptions::default() })?;
    plan.write(out_json)?;
    Ok(plan)
}
