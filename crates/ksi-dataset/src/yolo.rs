//! Ultralytics YOLO segmentation: export, import and a strict validator.
//!
//! Export in: session folders and a split rule. Out: `images/{train,val,test}/<session>_<stem>.<ext>`,
//! `labels/{train,val,test}/<session>_<stem>.txt` (one row per instance: `cls x1 y1 x2 y2 ...`,
//! 0-based class, coordinates normalised to [0, 1] with 6 decimals, clipped; an empty file for an
//! image without instances) and `data.yaml` (`path`, `train`, `val`, `test`, `names` as a dict).
//! A mask with several parts or holes becomes ONE polygon joined by zero-width bridges, as
//! ultralytics' `merge_multi_segment` does ([`crate::contour::merge_rings`]). Coordinates are in the
//! continuous convention ((0, 0) = top-left image corner), the one ultralytics' COCO converter
//! produces.
//!
//! Import in: a dataset folder with `data.yaml`. Out: a new session folder.
//!
//! `data.yaml` is written and read by hand: it is a handful of flat keys and one small map, and
//! the one YAML crate that serde users reached for (`serde_yaml`) is unmaintained; the reader
//! accepts the forms ultralytics datasets use (`names` as a block map, block list, `[a, b]` or
//! `{0: a}`), and rejects anything else with the line number.

use std::collections::{BTreeMap, HashSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use ksi_core::Class;
use ksi_core::mask::Polygon;

use crate::common::{self, ExportOptions, ExportSummary, ImportImage, ImportInstance, ImportSummary, checked_size};
use crate::contour;
use crate::error::{DatasetError, Result};
use crate::output::Staging;
use crate::report::Report;

/// Name of the dataset file.
pub const DATA_YAML: &str = "data.yaml";

/// A dataset split.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Split {
    /// Training images.
    Train,
    /// Validation images.
    Val,
    /// Test images.
    Test,
}

impl Split {
    /// All splits in order.
    pub const ALL: [Split; 3] = [Split::Train, Split::Val, Split::Test];
    /// Folder name (`train`, `val`, `test`).
    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Val => "val",
            Split::Test => "test",
        }
    }
    fn index(self) -> usize {
        self as usize
    }
}

/// A split function of (session name, image stem).
pub type SplitFn = Arc<dyn Fn(&str, &str) -> Split + Send + Sync>;

/// How frames are assigned to splits.
#[derive(Clone)]
pub enum SplitRule {
    /// Every frame in one split.
    All(Split),
    /// By session name; sessions not listed go to train.
    BySession(BTreeMap<String, Split>),
    /// Deterministic hash of (seed, session, image stem): `val` and `test` are fractions.
    /// Neighbouring frames of one session can land in different splits; a later curation step
    /// can refine this.
    Hashed {
        /// Seed of the hash.
        seed: u64,
        /// Fraction of frames for validation.
        val: f64,
        /// Fraction of frames for testing.
        test: f64,
    },
    /// Any function of (session name, image stem).
    Custom(SplitFn),
    /// A split plan ([`crate::split()`], `ksi data split`, `--split plan.json`): frames of the
    /// plan's buffer and frames not in the plan are left out.
    Plan(Arc<crate::split::PlanIndex>),
    /// The scene-aware plan of [`crate::split()`] with these options, computed from the exported
    /// sessions (the default).
    Scenes(crate::split::SplitOptions),
}

impl Default for SplitRule {
    /// The scene-aware split with default options (the rule `ksi data split` writes).
    fn default() -> Self {
        SplitRule::Scenes(crate::split::SplitOptions::default())
    }
}

impl std::fmt::Debug for SplitRule {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SplitRule::All(s) => write!(f, "All({s:?})"),
            SplitRule::BySession(m) => write!(f, "BySession({m:?})"),
            SplitRule::Hashed { seed, val, test } => {
                write!(f, "Hashed {{ seed: {seed}, val: {val}, test: {test} }}")
            }
            SplitRule::Custom(_) => write!(f, "Custom(..)"),
            SplitRule::Plan(p) => write!(f, "Plan({} scenes)", p.plan.scenes.len()),
            SplitRule::Scenes(o) => write!(f, "Scenes({o:?})"),
        }
    }
}

/// FNV-1a then a splitmix64 finaliser: stable across platforms and Rust versions.
fn stable_hash(seed: u64, parts: &[&str]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325 ^ seed;
    for p in parts {
        for b in p.bytes().chain(std::iter::once(0xff)) {
            h ^= b as u64;
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    }
    h ^= h >> 30;
    h = h.wrapping_mul(0xbf58_476d_1ce4_e5b9);
    h ^= h >> 27;
    h = h.wrapping_mul(0x94d0_49bb_1331_11eb);
    h ^ (h >> 31)
}

impl SplitRule {
    /// The split of a frame; `None` leaves it out (a plan's buffer, or not in the plan).
    /// [`SplitRule::Scenes`] has no plan yet: resolve it first ([`SplitRule::resolve`]); unresolved
    /// it puts everything in train.
    pub fn split(&self, session: &str, stem: &str) -> Option<Split> {
        Some(match self {
            SplitRule::Plan(p) => return p.split_of(session, stem),
            SplitRule::Scenes(_) => Split::Train,
            SplitRule::All(s) => *s,
            SplitRule::BySession(m) => m.get(session).copied().unwrap_or(Split::Train),
            SplitRule::Hashed { seed, val, test } => {
                let u = (stable_hash(*seed, &[session, stem]) >> 11) as f64 / (1u64 << 53) as f64;
                if u < *test {
                    Split::Test
                } else if u < test + val {
                    Split::Val
                } else {
                    Split::Train
                }
            }
            SplitRule::Custom(f) => f(session, stem),
        })
    }

    /// Turns [`SplitRule::Scenes`] into the [`SplitRule::Plan`] of `sessions`; other rules are
    /// returned as they are.
    pub fn resolve(&self, sessions: &[&Path]) -> Result<SplitRule> {
        match self {
            SplitRule::Scenes(o) => Ok(SplitRule::Plan(Arc::new(crate::split::PlanIndex::new(crate::split::split(sessions, o)?)))),
            other => Ok(other.clone()),
        }
    }
}

/// One label row for a mask: the merged ring in pixels after 6-decimal normalisation, and the
/// IoU of its fill with the mask.
fn yolo_ring(mask: &ksi_core::Mask, opts: &ExportOptions) -> (Vec<[f64; 2]>, f64) {
    let (w, h) = (mask.width() as f64, mask.height() as f64);
    let rings = contour::trace(mask);
    let tol = opts.simplify_tolerance.clamp(0.0, 0.5);
    let mut best: (Vec<[f64; 2]>, f64) = (Vec::new(), -1.0);
    for t in [tol, tol / 2.0, 0.0] {
        let simplified: Vec<contour::Ring> = rings.all().map(|r| contour::simplify_ring(r, t)).collect();
        let merged = contour::merge_rings(&simplified);
        // What a reader gets back: normalised, rounded to 6 decimals, clipped.
        let q: Vec<[f64; 2]> = merged.iter().map(|p| [quant(p[0] / w) * w, quant(p[1] / h) * h]).collect();
        let fill = Polygon { outer: q.clone(), holes: vec![] }.rasterize(mask.width(), mask.height());
        let iou = fill.iou(mask).unwrap_or(0.0);
        if iou > best.1 {
            best = (q, iou);
        }
        if iou >= opts.min_polygon_iou {
            break;
        }
    }
    best
}

fn quant(v: f64) -> f64 {
    (v.clamp(0.0, 1.0) * 1e6).round() / 1e6
}

/// Text of `data.yaml`. There is no `path:` key on purpose: ultralytics then takes the dataset
/// root from the folder of `data.yaml` itself, so the dataset stays valid when moved. (A
/// relative `path: .` would be resolved against the working directory or ultralytics'
/// `DATASETS_DIR`, not against the file, and an absolute one breaks when the folder moves.)
pub fn data_yaml() -> String {
    let mut s = String::new();
    s.push_str("# KSI vineyard instance segmentation (ultralytics YOLO-seg layout), written by ksi-dataset\n");
    s.push_str("# No `path:`: the dataset root is this file's folder, so the dataset can be moved.\n");
    s.push_str("train: images/train\nval: images/val\ntest: images/test\n");
    let _ = writeln!(s, "nc: {}", Class::ALL.len());
    s.push_str("names:\n");
    for c in Class::ALL {
        let _ = writeln!(s, "  {}: {}", c.index(), c.name());
    }
    s
}

/// Exports `sessions` in the ultralytics YOLO-seg layout into `out`. Input frames are checked
/// first ([`ExportOptions::skip_invalid`]); the split rule is resolved over the sessions (the
/// default is the scene-aware plan, whose buffer frames are left out); the dataset is written
/// beside `out`, validated with [`validate_yolo`] and only then moved into place (a non-empty
/// `out` needs [`ExportOptions::overwrite`]).
pub fn export_yolo(sessions: &[&Path], out: &Path, opts: &ExportOptions, split: &SplitRule) -> Result<ExportSummary> {
    let mut summary = ExportSummary { format: "yolo".into(), out: out.to_path_buf(), worst_polygon_iou: 1.0, ..Default::default() };
    let frames = common::gather(sessions, opts, &mut summary)?;
    let rule = split.resolve(sessions)?;
    if let SplitRule::Plan(p) = &rule {
        summary.split_report = Some(p.plan.to_string());
    }
    let staging = Staging::begin(out, opts.overwrite)?;
    let dir = staging.dir().to_path_buf();
    for s in Split::ALL {
        for sub in ["images", "labels"] {
            let d = dir.join(sub).join(s.name());
            std::fs::create_dir_all(&d).map_err(|e| DatasetError::io(&d, e))?;
        }
    }
    for f in &frames {
        let stem = Path::new(&f.frame_image).file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let Some(sp) = rule.split(&f.session, &stem) else {
            summary.buffer_frames += 1;
            continue;
        };
        summary.splits[sp.index()] += 1;
        let img = dir.join("images").join(sp.name()).join(format!("{}.{}", f.name, f.ext));
        common::place_file(&f.src, &img, opts.link)?;
        let mut text = String::new();
        for inst in &f.instances {
            let (ring, iou) = yolo_ring(&inst.mask, opts);
            summary.worst_polygon_iou = summary.worst_polygon_iou.min(iou);
            let _ = write!(text, "{}", inst.class.index());
            for p in &ring {
                let _ = write!(text, " {:.6} {:.6}", quant(p[0] / f.width as f64), quant(p[1] / f.height as f64));
            }
            text.push('\n');
            summary.polygons += 1;
            summary.instances += 1;
            summary.per_class[inst.class.index()] += 1;
        }
        let label = dir.join("labels").join(sp.name()).join(format!("{}.txt", f.name));
        ksi_core::io::write_atomic(&label, text.as_bytes())?;
    }
    summary.images = summary.splits.iter().sum();
    ksi_core::io::write_atomic(&dir.join(DATA_YAML), data_yaml().as_bytes())?;
    let report = validate_yolo(&dir)?;
    if !report.is_ok() {
        return Err(DatasetError::InvalidOutput { out: out.to_path_buf(), report: staging.rename_in(&report.to_string()) });
    }
    summary.validation = Some(report);
    staging.commit()?;
    Ok(summary)
}

/// The parts of `data.yaml` KSI uses.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct DataYaml {
    /// `path`, if given.
    pub path: Option<String>,
    /// `train`, `val`, `test` image folders (relative to the dataset root).
    pub splits: BTreeMap<String, String>,
    /// Class names by id.
    pub names: BTreeMap<usize, String>,
}

fn unquote(v: &str) -> String {
    let v = v.trim();
    let v = match v.find(" #") {
        Some(i) if !v.starts_with('\'') && !v.starts_with('"') => v[..i].trim(),
        _ => v,
    };
    if v.len() >= 2 && ((v.starts_with('\'') && v.ends_with('\'')) || (v.starts_with('"') && v.ends_with('"'))) {
        v[1..v.len() - 1].replace("''", "'")
    } else {
        v.to_string()
    }
}

/// Parses the subset of YAML that ultralytics `data.yaml` files use.
pub fn parse_data_yaml(path: &Path, text: &str) -> Result<DataYaml> {
    let mut y = DataYaml::default();
    let lines: Vec<&str> = text.lines().collect();
    let mut i = 0;
    let err = |line: usize, m: String| DatasetError::Line { path: path.to_path_buf(), line, message: m };
    while i < lines.len() {
        let raw = lines[i];
        let line = raw.trim_end();
        i += 1;
        if line.trim().is_empty() || line.trim_start().starts_with('#') {
            continue;
        }
        if line.starts_with(' ') || line.starts_with('\t') {
            continue; // belongs to a key we do not read
        }
        let Some((key, value)) = line.split_once(':') else {
            return Err(err(i, format!("expected `key: value`, found `{line}`")));
        };
        let (key, value) = (key.trim(), value.trim());
        match key {
            "path" => y.path = Some(unquote(value)),
            "train" | "val" | "test" => {
                let v = unquote(value);
                if v.starts_with('[') || v.starts_with('-') {
                    return Err(err(i, format!("`{key}` must be one folder, found `{v}`")));
                }
                if !v.is_empty() && v != "null" && v != "~" {
                    y.splits.insert(key.into(), v);
                }
            }
            "names" => {
                let v = unquote(value);
                if v.starts_with('[') {
                    let inner = v.trim_start_matches('[').trim_end_matches(']');
                    for (k, n) in inner.split(',').map(unquote).filter(|n| !n.is_empty()).enumerate() {
                        y.names.insert(k, n);
                    }
                } else if v.starts_with('{') {
                    let inner = v.trim_start_matches('{').trim_end_matches('}');
                    for item in inner.split(',').filter(|s| !s.trim().is_empty()) {
                        let (k, n) = item.split_once(':').ok_or_else(|| err(i, format!("`names` entry `{item}` is not `id: name`")))?;
                        let id = k.trim().parse().map_err(|_| err(i, format!("`names` key `{}` is not an integer", k.trim())))?;
                        y.names.insert(id, unquote(n));
                    }
                } else if !v.is_empty() {
                    return Err(err(i, format!("`names` must be a map or a list, found `{v}`")));
                } else {
                    // Block map or block list on the following indented lines.
                    let mut k = 0usize;
                    while i < lines.len() {
                        let l = lines[i];
                        let t = l.trim();
                        if t.is_empty() || t.starts_with('#') {
                            i += 1;
                            continue;
                        }
                        if !(l.starts_with(' ') || l.starts_with('\t') || l.starts_with('-')) {
                            break;
                        }
                        i += 1;
                        if let Some(rest) = t.strip_prefix('-') {
                            y.names.insert(k, unquote(rest));
                            k += 1;
                        } else if let Some((a, b)) = t.split_once(':') {
                            let id = a.trim().parse().map_err(|_| err(i, format!("`names` key `{}` is not an integer", a.trim())))?;
                            y.names.insert(id, unquote(b));
                        } else {
                            return Err(err(i, format!("cannot read `names` entry `{t}`")));
                        }
                    }
                }
            }
            _ => {}
        }
    }
    Ok(y)
}

/// Reads and parses `<dir>/data.yaml`.
pub fn read_data_yaml(dir: &Path) -> Result<DataYaml> {
    let p = dir.join(DATA_YAML);
    let text = std::fs::read_to_string(&p).map_err(|e| DatasetError::io(&p, e))?;
    parse_data_yaml(&p, &text)
}

const IMAGE_EXTS: [&str; 9] = ["png", "jpg", "jpeg", "bmp", "tif", "tiff", "webp", "dng", "mpo"];

/// Images of one split folder, sorted by name.
fn list_images(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    if !dir.is_dir() {
        return Ok(out);
    }
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).map_err(|e| DatasetError::io(&d, e))? {
            let p = e.map_err(|e| DatasetError::io(&d, e))?.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| IMAGE_EXTS.contains(&x.to_string_lossy().to_ascii_lowercase().as_str())) {
                out.push(p);
            }
        }
    }
    out.sort();
    Ok(out)
}

/// ultralytics' `img2label_paths`: the last `images` component becomes `labels`, the extension `.txt`.
fn label_path(img: &Path) -> PathBuf {
    let comps: Vec<_> = img.components().collect();
    let pos = comps.iter().rposition(|c| c.as_os_str() == "images");
    let mut p = PathBuf::new();
    for (k, c) in comps.iter().enumerate() {
        if Some(k) == pos {
            p.push("labels");
        } else {
            p.push(c.as_os_str());
        }
    }
    p.with_extension("txt")
}

/// One parsed label row.
struct Row {
    class: usize,
    coords: Vec<f64>,
}

/// Parses one label row; `Err` says what is wrong (checks shared by import and validation).
fn parse_row(line: &str, nc: usize) -> std::result::Result<Row, String> {
    let mut it = line.split_whitespace();
    let cls = it.next().ok_or("empty row")?;
    let class: usize = cls.parse().map_err(|_| format!("class `{cls}` is not a non-negative integer"))?;
    if class >= nc {
        return Err(format!("class id {class} is not in data.yaml names (0..{nc})"));
    }
    let coords: Vec<f64> =
        it.map(|v| v.parse::<f64>().map_err(|_| format!("`{v}` is not a number"))).collect::<std::result::Result<_, _>>()?;
    if coords.len() == 4 {
        return Err("4 values: a box row, not a segmentation polygon".into());
    }
    if !coords.len().is_multiple_of(2) {
        return Err(format!("odd number of coordinates ({})", coords.len()));
    }
    if coords.len() < 6 {
        return Err(format!("{} points; a polygon needs at least 3", coords.len() / 2));
    }
    if let Some(v) = coords.iter().find(|v| !v.is_finite() || **v < 0.0 || **v > 1.0) {
        return Err(format!("coordinate {v} is outside [0, 1]"));
    }
    Ok(Row { class, coords })
}

/// Parses one YOLO-seg label line against `nc` classes: `(class id, normalised coordinates)`, or
/// what is wrong with it (the checks of [`import_yolo`] and [`validate_yolo`]).
pub fn parse_label_line(line: &str, nc: usize) -> std::result::Result<(usize, Vec<f64>), String> {
    parse_row(line, nc).map(|r| (r.class, r.coords))
}

/// Whether a label row is a shape without a mask (a box row, fewer than 3 points): skipped on
/// import with a warning instead of failing.
fn unusable_row(line: &str) -> Option<String> {
    let n = line.split_whitespace().count().saturating_sub(1);
    match n {
        4 => Some("a box row (4 values), not a segmentation polygon".into()),
        2 | 0 => Some(format!("{} points; a polygon needs at least 3", n / 2)),
        _ => None,
    }
}

/// Fills one label polygon (normalised coordinates) of a `w` x `h` image, rasterised once within
/// its bounding box (linear in the box's pixels and the vertices, never a scan of the whole
/// image per row).
fn fill_row(coords: &[f64], w: u32, h: u32) -> ksi_core::Mask {
    let outer: Vec<[f64; 2]> = coords.chunks_exact(2).map(|c| [c[0] * w as f64, c[1] * h as f64]).collect();
    ksi_core::CroppedMask::from_polygons(&[Polygon { outer, holes: vec![] }], w, h).to_full()
}

/// Imports an ultralytics YOLO-seg dataset folder (with `data.yaml`) into a new session folder.
/// Split folders are read relative to `dataset_dir` (the `path` key is ignored so a moved dataset
/// still imports); classes are matched by name. Images or split folders that resolve outside the
/// dataset folder (symbolic links) are refused; box rows and rows of fewer than 3 points are
/// skipped and listed; images of another size go to extra sessions beside `out_session`.
pub fn import_yolo(dataset_dir: &Path, out_session: &Path) -> Result<ImportSummary> {
    let yaml_path = dataset_dir.join(DATA_YAML);
    let y = read_data_yaml(dataset_dir)?;
    if y.names.is_empty() {
        return Err(DatasetError::invalid(&yaml_path, "names", "no class names"));
    }
    let nc = y.names.keys().max().map_or(0, |m| m + 1);
    let classes: Vec<Option<Class>> = (0..nc).map(|k| y.names.get(&k).and_then(|n| Class::from_name(n))).collect();
    let mut images = Vec::new();
    let mut summary = ImportSummary::default();
    let mut seen = HashSet::new();
    for split in ["train", "val", "test"] {
        let Some(rel) = y.splits.get(split) else {
            continue;
        };
        common::check_relative(rel).map_err(|m| DatasetError::invalid(&yaml_path, split, m))?;
        if !dataset_dir.join(rel).is_dir() {
            continue;
        }
        common::inside_root(dataset_dir, rel, &yaml_path, split)?;
        for img in list_images(&dataset_dir.join(rel))? {
            if !seen.insert(img.clone()) {
                continue;
            }
            let rel_name = img.strip_prefix(dataset_dir).unwrap_or(&img).to_string_lossy().into_owned();
            common::inside_root(dataset_dir, &rel_name, &img, "image")?;
            let (w, h) = checked_size(&img, &rel_name)?;
            let lp = label_path(&img);
            let mut instances = Vec::new();
            if lp.exists() {
                common::inside_root(dataset_dir, &lp.strip_prefix(dataset_dir).unwrap_or(&lp).to_string_lossy(), &lp, "label file")?;
                let text = std::fs::read_to_string(&lp).map_err(|e| DatasetError::io(&lp, e))?;
                for (ln, line) in text.lines().enumerate() {
                    if line.trim().is_empty() {
                        continue;
                    }
                    if let Some(why) = unusable_row(line) {
                        summary.skipped_shapes.push(format!("{}:{}: {why}", lp.display(), ln + 1));
                        continue;
                    }
                    let row = parse_row(line, nc).map_err(|m| DatasetError::Line { path: lp.clone(), line: ln + 1, message: m })?;
                    let Some(class) = classes[row.class] else {
                        return Err(DatasetError::Line {
                            path: lp.clone(),
                            line: ln + 1,
                            message: format!(
                                "class {} (`{}`) is not a KSI class",
                                row.class,
                                y.names.get(&row.class).map_or("", |s| s.as_str())
                            ),
                        });
                    };
                    let mask = fill_row(&row.coords, w, h);
                    if mask.area() == 0 {
                        summary.skipped_empty += 1;
                        continue;
                    }
                    instances.push(ImportInstance { class, track_id: None, mask, iscrowd: false, polygons: Vec::new() });
                }
            }
            images.push(ImportImage { src: img, rel: rel_name, width: w, height: h, instances, annotated: true, data: None });
        }
    }
    summary.ignored_categories = y.names.values().filter(|n| Class::from_name(n).is_none()).cloned().collect();
    common::write_import_session(
        out_session,
        &dataset_dir.display().to_string(),
        "YOLO-seg",
        images,
        summary,
        common::Sizes::SessionPerSize,
    )
}

/// Checks a YOLO-seg dataset against every rule of our exporter, stricter than ultralytics'
/// `verify_image_label`: `data.yaml` with `train` and `val` (`path` and `test` are optional, as
/// in ultralytics; a `path` is reported when it does not lead to this folder) and `names` as ids
/// 0..n-1 naming the six classes in index order; every label file next to an image (and none
/// without one); every row a known class id with an even count of >= 6 coordinates, all finite and
/// inside [0, 1]; no duplicate rows; readable image headers.
pub fn validate_yolo(dir: &Path) -> Result<Report> {
    let mut rep = Report::new("yolo");
    let yaml_path = dir.join(DATA_YAML);
    let yloc = yaml_path.display().to_string();
    let y = read_data_yaml(dir)?;
    if let Some(p) = &y.path {
        let same = std::fs::canonicalize(p).ok().zip(std::fs::canonicalize(dir).ok()).is_some_and(|(a, b)| a == b);
        if !same {
            rep.problem(
                &yloc,
                format!("`path: {p}` is not this dataset's folder (ultralytics would look for the images there); drop the key"),
            );
        }
    }
    for s in ["train", "val"] {
        if !y.splits.contains_key(s) {
            rep.problem(&yloc, format!("`{s}` is missing"));
        }
    }
    let want: BTreeMap<usize, String> = Class::ALL.iter().map(|c| (c.index(), c.name().to_string())).collect();
    if y.names != want {
        rep.problem(&yloc, format!("`names` must be {want:?}, found {:?}", y.names));
    }
    let nc = y.names.keys().max().map_or(0, |m| m + 1);
    let mut labels_seen = HashSet::new();
    for (split, rel) in &y.splits {
        if let Err(m) = common::check_relative(rel) {
            rep.problem(&yloc, format!("`{split}`: {m}"));
            continue;
        }
        let imgs = list_images(&dir.join(rel))?;
        for img in imgs {
            rep.images += 1;
            let iloc = img.display().to_string();
            if let Err(e) = checked_size(&img, "image") {
                rep.problem(&iloc, e.to_string());
            }
            let lp = label_path(&img);
            labels_seen.insert(lp.clone());
            let lloc = lp.display().to_string();
            let text = match std::fs::read_to_string(&lp) {
                Ok(t) => t,
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                    rep.problem(&lloc, "label file missing (an image without instances needs an empty one)");
                    continue;
                }
                Err(e) => {
                    rep.problem(&lloc, e.to_string());
                    continue;
                }
            };
            let mut rows = HashSet::new();
            let mut n = 0;
            for (ln, line) in text.lines().enumerate() {
                if line.trim().is_empty() {
                    rep.problem(format!("{lloc}:{}", ln + 1), "blank line");
                    continue;
                }
                rep.annotations += 1;
                n += 1;
                match parse_row(line, nc) {
                    Ok(r) => {
                        if let Some(name) = y.names.get(&r.class) {
                            *rep.per_class.entry(name.clone()).or_default() += 1;
                        }
                        let key: Vec<u64> = std::iter::once(r.class as u64).chain(r.coords.iter().map(|v| v.to_bits())).collect();
                        if !rows.insert(key) {
                            rep.problem(format!("{lloc}:{}", ln + 1), "duplicate row");
                        }
                    }
                    Err(m) => rep.problem(format!("{lloc}:{}", ln + 1), m),
                }
            }
            if n == 0 {
                rep.background_images += 1;
            }
        }
    }
    // Orphan label files.
    let labels_root = dir.join("labels");
    if labels_root.is_dir() {
        let mut stack = vec![labels_root];
        while let Some(d) = stack.pop() {
            let rd = std::fs::read_dir(&d).map_err(|e| DatasetError::io(&d, e))?;
            for e in rd {
                let p = e.map_err(|e| DatasetError::io(&d, e))?.path();
                if p.is_dir() {
                    stack.push(p);
                } else if p.extension().is_some_and(|x| x == "txt") && !labels_seen.contains(&p) {
                    rep.problem(p.display().to_string(), "label file without an image");
                }
            }
        }
    }
    Ok(rep)
}
