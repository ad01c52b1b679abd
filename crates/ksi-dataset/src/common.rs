//! Shared plumbing of the exporters and importers: gathering the frames of several sessions under
//! unique names, placing image files (hard link or copy), safe relative paths, options and
//! summaries.

use std::collections::{BTreeMap, HashSet};
use std::fmt;
use std::path::{Component, Path, PathBuf};

use ksi_core::annotation::{ImageStatus, Review, Source};
use ksi_core::{Class, Instance, Mask, Session};

use crate::error::{DatasetError, Result};

/// How exported images reach the output folder.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LinkMode {
    /// Hard link where the file system allows it, copy otherwise.
    #[default]
    HardLinkOrCopy,
    /// Always copy.
    Copy,
}

/// Which instances an export takes, by review state (`ksi data export --only ...`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ReviewFilter {
    /// Everything except rejected instances and rejected frames (pending model / propagated
    /// proposals included).
    All,
    /// What a person made or accepted: rejected instances and pending model / propagated
    /// proposals are left out (counted in [`ExportSummary::skipped_pending`]). The default.
    #[default]
    Accepted,
    /// As [`ReviewFilter::Accepted`], and only frames with status `reviewed`.
    Reviewed,
}

impl ReviewFilter {
    /// Parses `all`, `accepted` or `reviewed`.
    pub fn parse(s: &str) -> std::result::Result<Self, String> {
        match s.trim().to_ascii_lowercase().as_str() {
            "all" => Ok(Self::All),
            "accepted" => Ok(Self::Accepted),
            "reviewed" => Ok(Self::Reviewed),
            o => Err(format!("`{o}`: expected all, accepted or reviewed")),
        }
    }

    /// Whether a pending model / propagated proposal is left out.
    fn is_pending_proposal(self, inst: &Instance) -> bool {
        self != Self::All && inst.review == Review::Pending && matches!(inst.source, Source::Model | Source::Propagated)
    }
}

/// Options shared by the COCO and YOLO exporters.
#[derive(Debug, Clone, PartialEq)]
pub struct ExportOptions {
    /// How images are placed in the output.
    pub link: LinkMode,
    /// Douglas–Peucker tolerance in pixels for polygons (<= 0.5 keeps IoU high). When the
    /// simplified polygon misses `min_polygon_iou`, the exporter retries at half and at zero
    /// tolerance (zero is the exact pixel outline).
    pub simplify_tolerance: f64,
    /// Smallest accepted IoU between an exported polygon's fill and the mask. COCO falls back to
    /// RLE below it; YOLO (polygons only) lowers the tolerance down to the exact outline.
    pub min_polygon_iou: f64,
    /// COCO: masks whose polygons need more vertices than this are written as RLE.
    pub max_polygon_vertices: usize,
    /// COCO: masks with more separate parts than this are written as RLE.
    pub max_parts: usize,
    /// Export frames that have no annotation file (as images without instances). Off by default:
    /// an unlabelled frame is not a negative example.
    pub include_unannotated: bool,
    /// Review states exported (default: rejected and pending proposals left out).
    pub review: ReviewFilter,
}

impl Default for ExportOptions {
    fn default() -> Self {
        Self {
            link: LinkMode::default(),
            simplify_tolerance: 0.5,
            min_polygon_iou: 0.95,
            max_polygon_vertices: 4000,
            max_parts: 64,
            include_unannotated: false,
            review: ReviewFilter::default(),
        }
    }
}

/// What an export wrote.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ExportSummary {
    /// `coco` or `yolo`.
    pub format: String,
    /// Output folder.
    pub out: PathBuf,
    /// Images written.
    pub images: usize,
    /// Instances written.
    pub instances: usize,
    /// Instances per class, in class index order.
    pub per_class: [usize; 6],
    /// Instances written as polygons.
    pub polygons: usize,
    /// Instances written as RLE (COCO only).
    pub rle: usize,
    /// Frames left out: no annotation file (unless asked for) or status `rejected`.
    pub skipped_frames: usize,
    /// Instances left out: review `rejected` or an empty mask.
    pub skipped_instances: usize,
    /// Pending model / propagated proposals left out ([`ReviewFilter`]).
    pub skipped_pending: usize,
    /// Lowest polygon-fill vs mask IoU among polygon instances (1 when there are none).
    pub worst_polygon_iou: f64,
    /// Images per split `[train, val, test]` (YOLO only).
    pub splits: [usize; 3],
}

impl fmt::Display for ExportSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{} export to {}: {} images, {} instances ({} polygon, {} RLE)",
            self.format,
            self.out.display(),
            self.images,
            self.instances,
            self.polygons,
            self.rle
        )?;
        let per: Vec<String> = Class::ALL.iter().map(|c| format!("{} {}", c.name(), self.per_class[c.index()])).collect();
        writeln!(f, "  per class: {}", per.join(", "))?;
        if self.format == "yolo" {
            writeln!(f, "  splits: train {}, val {}, test {}", self.splits[0], self.splits[1], self.splits[2])?;
        }
        write!(
            f,
            "  skipped {} frames, {} instances, {} pending model/propagated proposals; worst polygon IoU {:.4}",
            self.skipped_frames, self.skipped_instances, self.skipped_pending, self.worst_polygon_iou
        )
    }
}

/// What an import wrote.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ImportSummary {
    /// New session folder.
    pub out: PathBuf,
    /// Frames (images) in the new session.
    pub images: usize,
    /// Instances imported.
    pub instances: usize,
    /// Instances per class, in class index order.
    pub per_class: [usize; 6],
    /// COCO `iscrowd: 1` regions left out (they mark ignore regions, not instances).
    pub skipped_crowd: usize,
    /// Annotations whose mask was empty, left out.
    pub skipped_empty: usize,
    /// Categories that are no KSI class and that no annotation uses (e.g. Roboflow's root).
    pub ignored_categories: Vec<String>,
}

impl fmt::Display for ImportSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "imported {} images, {} instances into {}", self.images, self.instances, self.out.display())?;
        let per: Vec<String> = Class::ALL.iter().map(|c| format!("{} {}", c.name(), self.per_class[c.index()])).collect();
        write!(f, "  per class: {}", per.join(", "))?;
        if self.skipped_crowd + self.skipped_empty > 0 {
            write!(f, "\n  skipped {} crowd regions, {} empty masks", self.skipped_crowd, self.skipped_empty)?;
        }
        if !self.ignored_categories.is_empty() {
            write!(f, "\n  ignored unused categories: {}", self.ignored_categories.join(", "))?;
        }
        Ok(())
    }
}

/// One instance ready for export.
pub(crate) struct ExportInstance {
    pub class: Class,
    pub track_id: Option<u64>,
    pub mask: Mask,
    /// Drawing order: higher is in front (panoptic export resolves overlaps with it).
    pub z_order: i32,
}

/// One frame ready for export.
pub(crate) struct ExportFrame {
    /// Session name as in session.json.
    pub session: String,
    /// Month of the session, if known.
    pub month: Option<String>,
    /// Image path relative to the session.
    pub frame_image: String,
    /// Unique output name without extension: `<session>_<stem>`.
    pub name: String,
    /// Lower-case extension of the image (`png`, `jpg`).
    pub ext: String,
    pub src: PathBuf,
    pub width: u32,
    pub height: u32,
    pub instances: Vec<ExportInstance>,
}

/// The COCO `info` record of every export (pycocotools and panopticapi expect it present).
pub(crate) fn coco_info(description: &str) -> serde_json::Value {
    serde_json::json!({
        "description": description,
        "version": "1.0",
        "year": 2025,
        "contributor": "KSI",
        "url": "",
        "date_created": "",
    })
}

/// The COCO `licenses` list of every export: one "unknown" licence with id 1.
pub(crate) fn coco_licenses() -> Vec<serde_json::Value> {
    vec![serde_json::json!({"id": 1, "name": "unknown", "url": ""})]
}

/// Keeps `[A-Za-z0-9_.-]`, replaces the rest with `_`.
pub(crate) fn sanitize(s: &str) -> String {
    let t: String = s.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' || c == '.' { c } else { '_' }).collect();
    if t.is_empty() { "session".into() } else { t }
}

/// Opens every session and decodes the masks of the frames to export.
pub(crate) fn gather(sessions: &[&Path], opts: &ExportOptions, summary: &mut ExportSummary) -> Result<Vec<ExportFrame>> {
    let mut frames = Vec::new();
    let mut prefixes = HashSet::new();
    for dir in sessions {
        let s = Session::open(dir)?;
        let base = sanitize(&s.meta.name);
        let mut prefix = base.clone();
        let mut k = 2;
        while !prefixes.insert(prefix.clone()) {
            prefix = format!("{base}-{k}");
            k += 1;
        }
        let (w, h) = (s.camera().width, s.camera().height);
        for i in 0..s.len() {
            let frame = &s.meta.frames[i];
            let ann = s.read_annotations(i)?;
            let instances = match &ann {
                None if !opts.include_unannotated => {
                    summary.skipped_frames += 1;
                    continue;
                }
                Some(a)
                    if a.status == ImageStatus::Rejected
                        || (opts.review == ReviewFilter::Reviewed && a.status != ImageStatus::Reviewed) =>
                {
                    summary.skipped_frames += 1;
                    continue;
                }
                None if opts.review == ReviewFilter::Reviewed => {
                    summary.skipped_frames += 1;
                    continue;
                }
                None => Vec::new(),
                Some(a) => a.instances.iter().collect::<Vec<&Instance>>(),
            };
            let mut out = Vec::new();
            for inst in instances {
                if inst.review == Review::Rejected {
                    summary.skipped_instances += 1;
                    continue;
                }
                if opts.review.is_pending_proposal(inst) {
                    summary.skipped_pending += 1;
                    continue;
                }
                let mask = inst.mask(w, h)?;
                if mask.area() == 0 {
                    summary.skipped_instances += 1;
                    continue;
                }
                out.push(ExportInstance { class: inst.class, track_id: inst.track_id, mask, z_order: inst.z_order });
            }
            let src = s.image_path(i);
            let ext = src.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_else(|| "png".into());
            frames.push(ExportFrame {
                session: s.meta.name.clone(),
                month: s.meta.month.clone(),
                frame_image: frame.image.clone(),
                name: format!("{prefix}_{}", sanitize(&frame.stem())),
                ext,
                src,
                width: w,
                height: h,
                instances: out,
            });
        }
    }
    Ok(frames)
}

/// Puts `src` at `dst` (hard link or copy), replacing an existing file; a copy goes through a
/// temporary sibling and a rename so `dst` is never half-written.
pub(crate) fn place_file(src: &Path, dst: &Path, mode: LinkMode) -> Result<()> {
    if let Some(dir) = dst.parent() {
        std::fs::create_dir_all(dir).map_err(|e| DatasetError::io(dir, e))?;
    }
    let tmp = ksi_core::io::temp_path(dst);
    let _ = std::fs::remove_file(&tmp);
    let linked = mode == LinkMode::HardLinkOrCopy && std::fs::hard_link(src, &tmp).is_ok();
    if !linked {
        std::fs::copy(src, &tmp).map_err(|e| DatasetError::io(src, e))?;
    }
    std::fs::rename(&tmp, dst).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        DatasetError::io(dst, e)
    })
}

/// Checks that `name` is a relative path that stays inside its folder: no absolute path, drive
/// letter, backslash or `..` component.
pub(crate) fn check_relative(name: &str) -> std::result::Result<(), String> {
    if name.is_empty() {
        return Err("empty file name".into());
    }
    if name.contains('\\') || name.contains(':') {
        return Err(format!("file name `{name}` has a backslash or drive letter; only relative `/` paths are accepted"));
    }
    let p = Path::new(name);
    for c in p.components() {
        match c {
            Component::Normal(_) | Component::CurDir => {}
            Component::ParentDir => {
                return Err(format!("file name `{name}` contains `..`: paths must stay inside the images folder"));
            }
            _ => {
                return Err(format!("file name `{name}` is absolute: paths must be relative to the images folder"));
            }
        }
    }
    Ok(())
}

/// Picks a unique, schema-safe stem for an imported image from its relative path
/// (`a/b c.png` -> `a_b_c`).
pub(crate) fn unique_stem(rel: &str, used: &mut HashSet<String>) -> String {
    let p = Path::new(rel);
    let no_ext = p.with_extension("");
    let base = sanitize(&no_ext.to_string_lossy().replace('/', "_"));
    let mut stem = base.clone();
    let mut k = 2;
    while !used.insert(stem.clone()) {
        stem = format!("{base}-{k}");
        k += 1;
    }
    stem
}

/// Lower-case image extension if the session format accepts it (`png`, `jpg`, `jpeg`).
pub(crate) fn session_ext(path: &Path) -> Option<String> {
    let e = path.extension()?.to_string_lossy().to_ascii_lowercase();
    matches!(e.as_str(), "png" | "jpg" | "jpeg").then_some(e)
}

/// Formats a per-class map for reports.
pub(crate) fn fmt_counts(m: &BTreeMap<String, usize>) -> String {
    m.iter().map(|(k, v)| format!("{k} {v}")).collect::<Vec<_>>().join(", ")
}

/// One image of a dataset being imported.
pub(crate) struct ImportImage {
    /// Existing image file.
    pub src: PathBuf,
    /// Its path inside the dataset (names the new stem).
    pub rel: String,
    pub width: u32,
    pub height: u32,
    pub instances: Vec<(Class, Option<u64>, Mask)>,
}

/// Writes an imported dataset as a new session folder at `out`: images copied to `images/`,
/// `session.json` (pinhole fx = fy = width, principal point at the centre, since a dataset carries
/// no intrinsics), one annotation file per image with `source: import`.
pub(crate) fn write_import_session(
    out: &Path,
    uri: &str,
    format: &str,
    images: Vec<ImportImage>,
    mut summary: ImportSummary,
) -> Result<ImportSummary> {
    use ksi_core::annotation::{ImageAnnotations, Source};
    use ksi_core::session::{Frame, SessionMeta, SessionSource};

    let first = images.first().ok_or_else(|| DatasetError::Usage(format!("{uri}: the dataset has no images")))?;
    let (w, h) = (first.width, first.height);
    for im in &images {
        if (im.width, im.height) != (w, h) {
            return Err(DatasetError::invalid(
                &im.src,
                &im.rel,
                format!("{}x{} but the first image ({}) is {w}x{h}; a session needs one image size", im.width, im.height, first.rel),
            ));
        }
    }
    if out.join(ksi_core::session::SESSION_FILE).exists() {
        return Err(DatasetError::Usage(format!("{}: a session already exists there; import into a new folder", out.display())));
    }
    let name = out.file_name().map(|n| sanitize(&n.to_string_lossy())).unwrap_or_else(|| "import".into());
    let camera = ksi_core::Camera::pinhole(w, h, w as f64, w as f64, w as f64 / 2.0, h as f64 / 2.0);
    let source = SessionSource {
        kind: "import".into(),
        uri: Some(uri.into()),
        generator: Some(concat!("ksi-dataset ", env!("CARGO_PKG_VERSION")).into()),
        seed: None,
        description: Some(format!(
            "imported from {format}; camera intrinsics unknown: placeholder pinhole fx = fy = width, \
             principal point at the image centre, no distortion; timestamps are frame indices"
        )),
    };
    let mut meta = SessionMeta::new(name, camera, source);
    let mut used = HashSet::new();
    let mut anns = Vec::new();
    for (i, im) in images.into_iter().enumerate() {
        let ext = session_ext(&im.src)
            .ok_or_else(|| DatasetError::invalid(&im.src, &im.rel, "only PNG and JPEG images can go into a session"))?;
        let stem = unique_stem(&im.rel, &mut used);
        let rel = format!("images/{stem}.{ext}");
        place_file(&im.src, &out.join(&rel), LinkMode::Copy)?;
        meta.frames.push(Frame { timestamp: i as f64, image: rel.clone(), depth: None });
        let mut a = ImageAnnotations::new(rel, w, h);
        a.status = ImageStatus::Annotated;
        for (k, (class, track, mask)) in im.instances.iter().enumerate() {
            a.instances.push(Instance::from_mask(k as u32 + 1, *class, *track, Source::Import, mask));
            summary.per_class[class.index()] += 1;
            summary.instances += 1;
        }
        anns.push(a);
    }
    let session = Session::create(out, meta)?;
    for (i, a) in anns.iter().enumerate() {
        session.write_annotations(i, a)?;
    }
    summary.images = anns.len();
    summary.out = out.to_path_buf();
    Ok(summary)
}

/// Reads image dimensions from the header and rejects oversize images before any decoding.
pub(crate) fn checked_size(path: &Path, record: &str) -> Result<(u32, u32)> {
    let (w, h) = ksi_core::image_io::image_size(path)?;
    let max = ksi_core::image_io::MAX_IMAGE_SIDE;
    if w > max || h > max || w == 0 || h == 0 {
        return Err(DatasetError::invalid(path, record, format!("image is {w}x{h}; sides must be 1..={max} px")));
    }
    Ok((w, h))
}
