//! Leak-free train/val/test splits, the one split rule of the dataset tools: `ksi data split`
//! writes its plan, `ksi data export --split plan.json` uses it, and the default YOLO export
//! split ([`crate::SplitRule::default`]) computes the same plan.
//!
//! In: session folders and [`SplitOptions`]. Out: a [`SplitPlan`], written as JSON
//! ([`SplitPlan::write`], atomic) and used by [`crate::export_yolo`] ([`SplitPlan::rule`]).
//!
//! **Scenes are places, not runs of frames.** Sessions of one site share a world frame (the
//! simulator's months do; so do recordings with a common map or GPS origin), so a frame is put
//! into the scene of the `scene_size_m` x `scene_size_m` ground cell (world x, y; z is up) that
//! holds its camera centre, whatever session or month it comes from: a September frame at the
//! spot of a March frame is in the same scene. A session without poses is cut into runs of
//! `scene_frames` consecutive frames (its own scenes). With [`SplitBy::Sequence`] the unit is a
//! whole session, with [`SplitBy::Month`] a whole month.
//!
//! **Assignment**: the scenes are shuffled with the seed and each goes, in that order, to the
//! split whose remaining need `ratio * frames - assigned` is largest (ties: train, val, test).
//! This keeps every split within one scene's size of its target: a split can only receive a
//! scene while its need is the largest and hence positive, so no need drops below `-max_scene`;
//! and a split left with a need above `max_scene` would force every other split to end with a
//! positive need, contradicting that the needs sum to zero. Every frame of a session counts
//! (annotated or not), so the plan does not change when annotation progresses.
//!
//! **Buffer**: neighbouring cells of different splits still hold frames a few centimetres
//! apart. With [`SplitBy::Scene`], a frame closer than `buffer_m` to a frame of another split is
//! left out (marked `buffer`): train frames give way to val and test frames, val frames to test
//! frames, so the small splits stay whole. After that no two kept frames of different splits are
//! closer than `buffer_m`; [`SplitPlan::nearest_m`] reports, per split, the nearest kept frame of
//! another split (the report prints it).

use std::collections::{BTreeMap, HashMap, HashSet};
use std::fmt;
use std::path::{Path, PathBuf};

use ksi_core::Session;
use serde::{Deserialize, Serialize};

use crate::error::{DatasetError, Result};
use crate::yolo::{Split, SplitRule};

/// What a split unit is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SplitBy {
    /// Scenes: ground cells across sessions and months (runs of frames without poses).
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
    /// Side of a scene's ground cell (metres).
    pub scene_size_m: f64,
    /// Smallest distance between kept frames of different splits (metres; 0 = no buffer).
    pub buffer_m: f64,
    /// Scene length in frames for sessions without poses.
    pub scene_frames: usize,
}

impl Default for SplitOptions {
    fn default() -> Self {
        Self { seed: 0, ratios: [0.7, 0.2, 0.1], by: SplitBy::Scene, scene_size_m: 5.0, buffer_m: 2.0, scene_frames: 10 }
    }
}

/// One frame of a plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanFrame {
    /// Session name (`session.json` `name`).
    pub session: String,
    /// Month of the session (`unknown` when absent).
    pub month: String,
    /// Image stem.
    pub stem: String,
    /// Camera centre in the world frame, when the session has poses.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position: Option<[f64; 3]>,
    /// Left out as the buffer between splits.
    #[serde(default)]
    pub buffer: bool,
}

/// One unit of the plan: all its frames are in one split (or in the buffer).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    /// `cell:<ix>:<iy>`, `run:<session>:<k>`, `session:<name>` or `month:<name>`.
    pub key: String,
    /// Frames in session then frame order.
    pub frames: Vec<PlanFrame>,
    /// Assigned split.
    pub split: Split,
    /// Whether the scene was made from poses (else by frame count, session or month).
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
    /// Scene cell side in metres.
    pub scene_size_m: f64,
    /// Buffer in metres.
    pub buffer_m: f64,
    /// Scenes in key order.
    pub scenes: Vec<Scene>,
    /// Frames per split `[train, val, test]` as assigned (buffer frames included).
    pub assigned: [usize; 3],
    /// Kept frames per month and split `[train, val, test]`.
    pub counts: BTreeMap<String, [usize; 3]>,
    /// Frames left out as buffer.
    pub buffer_frames: usize,
    /// Per split, the distance from its kept frames to the nearest kept frame of another split
    /// (metres; `None` without poses or without another split).
    pub nearest_m: [Option<f64>; 3],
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

/// The frames of one session with their scene keys.
fn session_frames(s: &Session, opts: &SplitOptions) -> Result<Vec<(String, PlanFrame, bool)>> {
    let month = s.meta.month.clone().unwrap_or_else(|| "unknown".into());
    let poses = s.read_poses()?.filter(|p| p.len() == s.len());
    let size = if opts.scene_size_m.is_finite() && opts.scene_size_m > 0.0 { opts.scene_size_m } else { 5.0 };
    let n = opts.scene_frames.max(1);
    let mut out = Vec::with_capacity(s.len());
    for (i, f) in s.meta.frames.iter().enumerate() {
        let position = poses.as_ref().map(|p| {
            let t = p[i].world_from_camera.translation.vector;
            [t.x, t.y, t.z]
        });
        let (key, by_pose) = match (opts.by, position) {
            (SplitBy::Sequence, _) => (format!("session:{}", s.meta.name), false),
            (SplitBy::Month, _) => (format!("month:{month}"), false),
            (SplitBy::Scene, Some(p)) => (format!("cell:{}:{}", (p[0] / size).floor() as i64, (p[1] / size).floor() as i64), true),
            (SplitBy::Scene, None) => (format!("run:{}:{}", s.meta.name, i / n), false),
        };
        let frame = PlanFrame { session: s.meta.name.clone(), month: month.clone(), stem: f.stem(), position, buffer: false };
        out.push((key, frame, by_pose));
    }
    Ok(out)
}

/// Greedy largest-need assignment of the (shuffled) scenes; returns frames per split.
///
/// When there are more scenes than splits with a positive ratio, each such split first
/// receives one scene (the smallest split first), so that a 10 % test split of a small world is
/// never empty (with largest-need alone it only got a scene once train and val were nearly full).
fn assign(scenes: &mut [Scene], order: &[usize], ratios: [f64; 3]) -> [usize; 3] {
    let total: usize = scenes.iter().map(|s| s.frames.len()).sum();
    let mut got = [0usize; 3];
    let mut wanted: Vec<usize> = (0..3).filter(|&j| ratios[j] > 0.0).collect();
    wanted.sort_by(|&a, &b| ratios[a].total_cmp(&ratios[b]));
    let seeded = if order.len() > wanted.len() { wanted.len() } else { 0 };
    for (&k, &j) in order.iter().zip(&wanted).take(seeded) {
        got[j] += scenes[k].frames.len();
        scenes[k].split = Split::ALL[j];
    }
    for &k in &order[seeded..] {
        let need = |j: usize| ratios[j] * total as f64 - got[j] as f64;
        let mut best = 0;
        for j in 1..3 {
            if need(j) > need(best) {
                best = j;
            }
        }
        got[best] += scenes[k].frames.len();
        scenes[k].split = Split::ALL[best];
    }
    got
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Marks as buffer every frame closer than `buffer` to a kept frame of a stronger split (test >
/// val > train), strongest first, with a hash grid of `buffer`-sized cells.
fn mark_buffer(scenes: &mut [Scene], buffer: f64) {
    if !(buffer > 0.0 && buffer.is_finite()) {
        return;
    }
    let cell = |p: [f64; 3]| ((p[0] / buffer).floor() as i64, (p[1] / buffer).floor() as i64);
    for weak in [Split::Val, Split::Train] {
        let mut grid: HashMap<(i64, i64), Vec<[f64; 3]>> = HashMap::new();
        for sc in scenes.iter().filter(|s| s.split > weak) {
            for f in sc.frames.iter().filter(|f| !f.buffer) {
                if let Some(p) = f.position {
                    grid.entry(cell(p)).or_default().push(p);
                }
            }
        }
        for sc in scenes.iter_mut().filter(|s| s.split == weak) {
            for f in sc.frames.iter_mut() {
                let Some(p) = f.position else { continue };
                let (cx, cy) = cell(p);
                let close = (-1..=1)
                    .any(|dx| (-1..=1).any(|dy| grid.get(&(cx + dx, cy + dy)).is_some_and(|v| v.iter().any(|&q| dist(p, q) < buffer))));
                f.buffer |= close;
            }
        }
    }
}

/// Per split, the nearest kept frame of another split.
fn nearest(scenes: &[Scene]) -> [Option<f64>; 3] {
    let kept: Vec<(Split, [f64; 3])> =
        scenes.iter().flat_map(|s| s.frames.iter().filter(|f| !f.buffer).filter_map(move |f| f.position.map(|p| (s.split, p)))).collect();
    let mut out = [None; 3];
    for (i, &(sa, pa)) in kept.iter().enumerate() {
        for &(sb, pb) in &kept[i + 1..] {
            if sa != sb {
                let d = dist(pa, pb);
                for s in [sa, sb] {
                    let o: &mut Option<f64> = &mut out[s as usize];
                    *o = Some(o.map_or(d, |x: f64| x.min(d)));
                }
            }
        }
    }
    out
}

/// Groups the frames of `sessions` into scenes and assigns whole scenes to splits, then marks
/// the buffer (see the module docs). Session names must be unique (the plan is keyed by session
/// name and stem).
pub fn split(sessions: &[&Path], opts: &SplitOptions) -> Result<SplitPlan> {
    let sum: f64 = opts.ratios.iter().sum();
    if opts.ratios.iter().any(|r| !r.is_finite() || *r < 0.0) || !(sum > 0.0) {
        return Err(DatasetError::Usage(format!("split ratios {:?} must be finite, >= 0 and not all zero", opts.ratios)));
    }
    let ratios = opts.ratios.map(|r| r / sum);
    let mut by_key: BTreeMap<String, Scene> = BTreeMap::new();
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
        for (key, frame, by_pose) in session_frames(&s, opts)? {
            by_key.entry(key.clone()).or_insert_with(|| Scene { key, frames: Vec::new(), split: Split::Train, by_pose }).frames.push(frame);
        }
    }
    let mut scenes: Vec<Scene> = by_key.into_values().collect();
    let mut order: Vec<usize> = (0..scenes.len()).collect();
    shuffle(&mut order, month_seed(opts.seed, "scenes"));
    let assigned = assign(&mut scenes, &order, ratios);
    if opts.by == SplitBy::Scene {
        mark_buffer(&mut scenes, opts.buffer_m);
    }
    let mut counts: BTreeMap<String, [usize; 3]> = BTreeMap::new();
    let mut buffer_frames = 0;
    for sc in &scenes {
        for f in &sc.frames {
            if f.buffer {
                buffer_frames += 1;
            } else {
                counts.entry(f.month.clone()).or_default()[sc.split as usize] += 1;
            }
        }
    }
    let nearest_m = nearest(&scenes);
    Ok(SplitPlan {
        seed: opts.seed,
        ratios,
        by: opts.by,
        scene_size_m: opts.scene_size_m,
        buffer_m: if opts.by == SplitBy::Scene { opts.buffer_m } else { 0.0 },
        scenes,
        assigned,
        counts,
        buffer_frames,
        nearest_m,
    })
}

/// A plan with a lookup by (session name, image stem), for exporting with it.
#[derive(Debug, Clone)]
pub struct PlanIndex {
    /// The plan.
    pub plan: SplitPlan,
    map: HashMap<(String, String), Option<Split>>,
}

impl PlanIndex {
    /// Indexes `plan`.
    pub fn new(plan: SplitPlan) -> Self {
        let mut map = HashMap::new();
        for sc in &plan.scenes {
            for f in &sc.frames {
                map.insert((f.session.clone(), f.stem.clone()), (!f.buffer).then_some(sc.split));
            }
        }
        Self { plan, map }
    }

    /// The split of a frame; `None` for a buffer frame or a frame the plan does not know.
    pub fn split_of(&self, session: &str, stem: &str) -> Option<Split> {
        self.map.get(&(session.to_string(), stem.to_string())).copied().flatten()
    }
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

    /// The plan as a YOLO split rule ([`SplitRule::Plan`]): buffer frames and frames not in the
    /// plan are left out of the export.
    pub fn rule(&self) -> SplitRule {
        SplitRule::Plan(std::sync::Arc::new(PlanIndex::new(self.clone())))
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
            "split plan (seed {}, by {:?}, ratios {:.2}/{:.2}/{:.2}, cells {} m, buffer {} m): {} scenes ({} from poses, largest {} frames), {} buffer frames left out",
            self.seed,
            self.by,
            self.ratios[0],
            self.ratios[1],
            self.ratios[2],
            self.scene_size_m,
            self.buffer_m,
            self.scenes.len(),
            by_pose,
            self.max_scene_frames(),
            self.buffer_frames
        )?;
        write!(f, "\n  assigned frames: train {}, val {}, test {}", self.assigned[0], self.assigned[1], self.assigned[2])?;
        for (m, c) in &self.counts {
            write!(f, "\n  {m}: train {}, val {}, test {}", c[0], c[1], c[2])?;
        }
        for s in Split::ALL {
            match self.nearest_m[s as usize] {
                Some(d) => write!(f, "\n  {}: nearest frame of another split {d:.2} m", s.name())?,
                None => write!(f, "\n  {}: nearest frame of another split -", s.name())?,
            }
        }
        Ok(())
    }
}

/// Used by the CLI: the split plan of `sessions` written to `out_json`.
pub(crate) fn plan_to_json(sessions: &[PathBuf], out_json: &Path, opts: &SplitOptions) -> Result<SplitPlan> {
    let refs: Vec<&Path> = sessions.iter().map(|p| p.as_path()).collect();
    let plan = split(&refs, opts)?;
    plan.write(out_json)?;
    Ok(plan)
}
