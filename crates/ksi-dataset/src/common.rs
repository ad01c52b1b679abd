//! Shared plumbing of the exporters and importers: gathering the frames of several sessions under
//! unique names, placing image files (hard link or copy), safe relative paths, options and
//! summaries.

use std::collections::{BTreeMap, HashSet};
use std::fmt;
use std::path::{Component, Path, PathBuf};

use ksi_core::annotation::{ImageAnnotations, ImageStatus, Review, Source};
use ksi_core::{Class, Instance, Mask, Session};

use crate::error::{DatasetError, Result};

/// How exported images reach the output folder.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LinkMode {
    /// Copy every image (the default): the dataset is self-contained and editing an exported
    /// image never changes the session.
    #[default]
    Copy,
    /// Hard links (`--link hard`): no extra disk space, but an in-place edit of an exported image
    /// changes the session's image too. Fails when the file system cannot link.
    Hard,
    /// Symbolic links to the session images (`--link sym`): the dataset breaks when moved to
    /// another machine or when the sessions move.
    Sym,
}

impl LinkMode {
    /// Parses `copy`, `hard` or `sym`.
    pub fn parse(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "copy" => Ok(Self::Copy),
            "hard" => Ok(Self::Hard),
            "sym" | "symlink" | "soft" => Ok(Self::Sym),
            other => Err(DatasetError::Usage(format!("unknown link mode `{other}` (expected copy, hard or sym)"))),
        }
    }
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
    /// Replace a non-empty output folder (atomically: written beside, then renamed). Without it
    /// a non-empty `out` is refused.
    pub overwrite: bool,
    /// Leave out input frames that fail the input checks (named in the summary) instead of
    /// refusing the whole export.
    pub skip_invalid: bool,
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
            overwrite: false,
            skip_invalid: false,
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
    /// Instances written as RLE (COCO) or as a `mask` shape (labelme).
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
    /// Frames left out as the buffer between scenes of different splits (YOLO only).
    pub buffer_frames: usize,
    /// Input frames refused by the input checks under `skip_invalid`: `session/image: reason`.
    pub invalid_frames: Vec<String>,
    /// Crowd regions written (COCO `iscrowd: 1`).
    pub crowd: usize,
    /// The split plan's report (YOLO with a scene split), printed under the summary.
    pub split_report: Option<String>,
    /// The validator's report on the written dataset (always OK when the export returned).
    pub validation: Option<crate::report::Report>,
}

impl fmt::Display for ExportSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{} export to {}: {} images, {} instances ({} polygon, {} {})",
            self.format,
            self.out.display(),
            self.images,
            self.instances,
            self.polygons,
            self.rle,
            if self.format == "labelme" { "mask" } else { "RLE" }
        )?;
        let per: Vec<String> = Class::ALL.iter().map(|c| format!("{} {}", c.name(), self.per_class[c.index()])).collect();
        writeln!(f, "  per class: {}", per.join(", "))?;
        if self.format == "yolo" {
            writeln!(
                f,
                "  splits: train {}, val {}, test {} ({} buffer frames left out)",
                self.splits[0], self.splits[1], self.splits[2], self.buffer_frames
            )?;
        }
        if let Some(r) = &self.split_report {
            writeln!(f, "  {}", r.replace('\n', "\n  "))?;
        }
        if self.crowd > 0 {
            writeln!(f, "  {} crowd regions (iscrowd 1)", self.crowd)?;
        }
        write!(
            f,
            "  skipped {} frames, {} instances, {} pending model/propagated proposals; worst polygon IoU {:.4}",
            self.skipped_frames, self.skipped_instances, self.skipped_pending, self.worst_polygon_iou
        )?;
        if !self.invalid_frames.is_empty() {
            write!(f, "\n  warning: {} invalid input frames left out (--skip-invalid):", self.invalid_frames.len())?;
            for x in &self.invalid_frames {
                write!(f, "\n    {x}")?;
            }
        }
        if let Some(v) = &self.validation {
            write!(f, "\n{v}")?;
        }
        Ok(())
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
    /// COCO `iscrowd: 1` regions imported as crowd instances (`iscrowd: true`).
    pub crowd: usize,
    /// Annotations whose mask was empty, left out.
    pub skipped_empty: usize,
    /// Annotations whose shape cannot become a mask (boxes without a segmentation, empty
    /// polygon lists, degenerate polygons), left out: one line per annotation.
    pub skipped_shapes: Vec<String>,
    /// Extra sessions written for images whose size differs from the first image's (a session
    /// is one camera, so each image size gets its own session folder beside `out`).
    pub extra_sessions: Vec<PathBuf>,
    /// Categories that are no KSI class and that no annotation uses (e.g. Roboflow's root).
    pub ignored_categories: Vec<String>,
    /// Shapes whose label the class map drops (`label=-`).
    pub dropped_by_class_map: usize,
    /// Images imported without annotations (unlabelled frames: a plain image folder, or images
    /// of a labelme folder that have no JSON).
    pub unannotated: usize,
}

impl fmt::Display for ImportSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "imported {} images, {} instances into {}", self.images, self.instances, self.out.display())?;
        let per: Vec<String> = Class::ALL.iter().map(|c| format!("{} {}", c.name(), self.per_class[c.index()])).collect();
        write!(f, "  per class: {}", per.join(", "))?;
        if self.crowd > 0 {
            write!(f, "\n  {} crowd regions imported as iscrowd instances", self.crowd)?;
        }
        if self.skipped_empty > 0 {
            write!(f, "\n  skipped {} empty masks", self.skipped_empty)?;
        }
        if !self.skipped_shapes.is_empty() {
            write!(f, "\n  warning: skipped {} annotations whose shape is no usable mask:", self.skipped_shapes.len())?;
            for x in self.skipped_shapes.iter().take(20) {
                write!(f, "\n    {x}")?;
            }
            if self.skipped_shapes.len() > 20 {
                write!(f, "\n    ... and {} more", self.skipped_shapes.len() - 20)?;
            }
        }
        for x in &self.extra_sessions {
            write!(f, "\n  images of another size went to {}", x.display())?;
        }
        if !self.ignored_categories.is_empty() {
            write!(f, "\n  ignored unused categories: {}", self.ignored_categories.join(", "))?;
        }
        if self.dropped_by_class_map > 0 {
            write!(f, "\n  dropped {} shapes by the class map", self.dropped_by_class_map)?;
        }
        if self.unannotated > 0 {
            write!(f, "\n  {} images without annotations (unlabelled frames)", self.unannotated)?;
        }
        Ok(())
    }
}

/// One instance ready for export.
pub(crate) struct ExportInstance {
    pub class: Class,
    pub track_id: Option<u64>,
    pub mask: Mask,
    /// A crowd region (COCO `iscrowd: 1`).
    pub iscrowd: bool,
    /// Drawing order: higher is in front (panoptic export resolves overlaps with it).
    pub z_order: i32,
    /// The instance's own polygons when they are its mask (no RLE); empty otherwise. The labelme
    /// export writes these vertices as they are.
    pub polygons: Vec<ksi_core::mask::Polygon>,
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

/// Checks one input frame before export: the image exists, its header reads, its size is the
/// frame's (the camera's, or the frame's own in a session of mixed sizes) and within the size
/// limit; the annotation file (if any) parses and has that size. `Err` says what is wrong.
fn check_frame(s: &Session, i: usize) -> std::result::Result<Option<ImageAnnotations>, String> {
    let (w, h) = s.frame_size(i);
    let path = s.image_path(i);
    let (iw, ih) = ksi_core::image_io::image_size(&path).map_err(|e| e.to_string())?;
    let max = ksi_core::image_io::MAX_IMAGE_SIDE;
    if iw > max || ih > max {
        return Err(format!("{}: {iw}x{ih} exceeds the {max} px limit", path.display()));
    }
    if (iw, ih) != (w, h) {
        return Err(format!("{}: {iw}x{ih} but session.json says {w}x{h}", path.display()));
    }
    s.read_annotations(i).map_err(|e| e.to_string())
}

/// Opens every session, checks every frame ([`check_frame`]) and decodes the masks of the frames
/// to export. Frames failing the checks are refused by name: all of them in one error, or, with
/// `skip_invalid`, left out and listed in `summary.invalid_frames`.
pub(crate) fn gather(sessions: &[&Path], opts: &ExportOptions, summary: &mut ExportSummary) -> Result<Vec<ExportFrame>> {
    let mut frames = Vec::new();
    let mut prefixes = HashSet::new();
    let mut invalid = Vec::new();
    for dir in sessions {
        let s = Session::open(dir)?;
        let base = sanitize(&s.meta.name);
        let mut prefix = base.clone();
        let mut k = 2;
        while !prefixes.insert(prefix.clone()) {
            prefix = format!("{base}-{k}");
            k += 1;
        }
        for i in 0..s.len() {
            let frame = &s.meta.frames[i];
            let (w, h) = s.frame_size(i);
            let label = format!("{}/{}", dir.display(), frame.image);
            let ann = match check_frame(&s, i) {
                Ok(a) => a,
                Err(m) => {
                    invalid.push(format!("{label}: {m}"));
                    continue;
                }
            };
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
            let mut bad_mask = None;
            for inst in instances {
                if inst.review == Review::Rejected {
                    summary.skipped_instances += 1;
                    continue;
                }
                if opts.review.is_pending_proposal(inst) {
                    summary.skipped_pending += 1;
                    continue;
                }
                let mask = match inst.mask(w, h) {
                    Ok(m) => m,
                    Err(e) => {
                        bad_mask = Some(format!("instance {}: {e}", inst.id));
                        break;
                    }
                };
                if mask.area() == 0 {
                    summary.skipped_instances += 1;
                    continue;
                }
                let polygons = if inst.rle.is_none() { inst.polygons.clone() } else { Vec::new() };
                out.push(ExportInstance {
                    class: inst.class,
                    track_id: inst.track_id,
                    mask,
                    iscrowd: inst.iscrowd,
                    z_order: inst.z_order,
                    polygons,
                });
            }
            if let Some(m) = bad_mask {
                invalid.push(format!("{label}: {m}"));
                continue;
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
    if !invalid.is_empty() {
        if !opts.skip_invalid {
            return Err(DatasetError::InvalidInput { count: invalid.len(), frames: invalid });
        }
        summary.invalid_frames = invalid;
    }
    Ok(frames)
}

/// Puts `src` at `dst` as `mode` says; a copy goes through a temporary sibling and a rename so
/// `dst` is never half-written.
pub(crate) fn place_file(src: &Path, dst: &Path, mode: LinkMode) -> Result<()> {
    if let Some(dir) = dst.parent() {
        std::fs::create_dir_all(dir).map_err(|e| DatasetError::io(dir, e))?;
    }
    let tmp = ksi_core::io::temp_path(dst);
    let _ = std::fs::remove_file(&tmp);
    match mode {
        LinkMode::Copy => {
            std::fs::copy(src, &tmp).map_err(|e| DatasetError::io(src, e))?;
        }
        LinkMode::Hard => std::fs::hard_link(src, &tmp).map_err(|e| DatasetError::io(src, e))?,
        LinkMode::Sym => {
            let abs = std::fs::canonicalize(src).map_err(|e| DatasetError::io(src, e))?;
            symlink(&abs, &tmp).map_err(|e| DatasetError::io(&tmp, e))?;
        }
    }
    std::fs::rename(&tmp, dst).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        DatasetError::io(dst, e)
    })
}

#[cfg(unix)]
fn symlink(src: &Path, dst: &Path) -> std::io::Result<()> {
    std::os::unix::fs::symlink(src, dst)
}

#[cfg(not(unix))]
fn symlink(_src: &Path, _dst: &Path) -> std::io::Result<()> {
    Err(std::io::Error::new(std::io::ErrorKind::Unsupported, "symbolic links are only supported on Unix"))
}

/// Resolves `rel` under `root` and refuses a path that leaves `root` through a symbolic link
/// (or `..`): both are canonicalised and compared.
pub(crate) fn inside_root(root: &Path, rel: &str, file: &Path, record: &str) -> Result<PathBuf> {
    check_relative(rel).map_err(|m| DatasetError::invalid(file, record, m))?;
    let p = root.join(rel);
    let canon_root = std::fs::canonicalize(root).map_err(|e| DatasetError::io(root, e))?;
    let canon = std::fs::canonicalize(&p).map_err(|e| DatasetError::io(&p, e))?;
    if !canon.starts_with(&canon_root) {
        return Err(DatasetError::invalid(
            file,
            record,
            format!("`{rel}` resolves to {} outside the dataset folder {} (a symbolic link?)", canon.display(), canon_root.display()),
        ));
    }
    Ok(p)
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

/// One instance of an image being imported.
pub(crate) struct ImportInstance {
    pub class: Class,
    pub track_id: Option<u64>,
    pub mask: Mask,
    /// COCO `iscrowd: 1`.
    pub iscrowd: bool,
    /// Polygons whose fill is `mask` (labelme polygon shapes): written as the instance's
    /// polygons instead of RLE. Empty: the mask is written as RLE.
    pub polygons: Vec<ksi_core::mask::Polygon>,
}

/// One image of a dataset being imported.
pub(crate) struct ImportImage {
    /// Existing image file.
    pub src: PathBuf,
    /// Its path inside the dataset (names the new stem).
    pub rel: String,
    pub width: u32,
    pub height: u32,
    pub instances: Vec<ImportInstance>,
    /// Whether the image comes with annotations (an annotation file is written, status
    /// `annotated`); `false` for a plain image (no annotation file, the frame is unlabelled).
    pub annotated: bool,
    /// The image's bytes when there is no file to copy (labelme's embedded `imageData`).
    pub data: Option<Vec<u8>>,
}

/// How an import treats images of different sizes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Sizes {
    /// One session per image size: `out` for the first image's, `<out>-<W>x<H>` for each other
    /// (COCO and YOLO imports: a session for the mapper is one camera).
    SessionPerSize,
    /// One session; frames of another size than the first carry their own size
    /// (`SessionMeta::frame_size`): plain image folders and labelme folders, for annotation.
    Mixed,
}

/// Writes an imported dataset as session folders (see [`Sizes`]). Each output folder must be
/// new or empty: an import never mixes files into an existing folder.
pub(crate) fn write_import_session(
    out: &Path,
    uri: &str,
    format: &str,
    images: Vec<ImportImage>,
    mut summary: ImportSummary,
    sizes: Sizes,
) -> Result<ImportSummary> {
    let first = images.first().ok_or_else(|| DatasetError::Usage(format!("{uri}: the dataset has no images")))?;
    let first_size = (first.width, first.height);
    let mut groups: Vec<((u32, u32), Vec<ImportImage>)> = Vec::new();
    for im in images {
        let key = if sizes == Sizes::Mixed { first_size } else { (im.width, im.height) };
        match groups.iter_mut().find(|(sz, _)| *sz == key) {
            Some((_, g)) => g.push(im),
            None => groups.push((key, vec![im])),
        }
    }
    let dirs: Vec<PathBuf> = groups
        .iter()
        .map(|(sz, _)| {
            if *sz == first_size {
                out.to_path_buf()
            } else {
                let name = out.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "import".into());
                out.with_file_name(format!("{name}-{}x{}", sz.0, sz.1))
            }
        })
        .collect();
    for d in &dirs {
        if crate::output::non_empty(d)? {
            return Err(DatasetError::Usage(format!("{}: the output folder is not empty; import into a new folder", d.display())));
        }
    }
    for (((w, h), imgs), dir) in groups.into_iter().zip(&dirs) {
        write_one_session(dir, uri, format, w, h, imgs, &mut summary)?;
        if dir != out {
            summary.extra_sessions.push(dir.clone());
        }
    }
    summary.out = out.to_path_buf();
    Ok(summary)
}

/// Writes one imported session with a `w` x `h` camera (see [`write_import_session`]): images
/// copied to `images/` (an image of another size keeps its own size in its frame entry),
/// `session.json` (pinhole fx = fy = width, principal point at the centre, since a dataset
/// carries no intrinsics), one annotation file per annotated image with `source: import`.
fn write_one_session(
    out: &Path,
    uri: &str,
    format: &str,
    w: u32,
    h: u32,
    images: Vec<ImportImage>,
    summary: &mut ImportSummary,
) -> Result<()> {
    use ksi_core::annotation::Source;
    use ksi_core::session::{Frame, SessionMeta, SessionSource};

    let name = out.file_name().map(|n| sanitize(&n.to_string_lossy())).unwrap_or_else(|| "import".into());
    let camera = ksi_core::Camera::pinhole(w, h, w as f64, w as f64, w as f64 / 2.0, h as f64 / 2.0);
    let source = SessionSource {
        kind: if format == "images" { "images".into() } else { "import".into() },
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
        match &im.data {
            Some(bytes) => {
                let dst = out.join(&rel);
                if let Some(d) = dst.parent() {
                    std::fs::create_dir_all(d).map_err(|e| DatasetError::io(d, e))?;
                }
                ksi_core::io::write_atomic(&dst, bytes)?;
            }
            None => place_file(&im.src, &out.join(&rel), LinkMode::Copy)?,
        }
        meta.push_frame_sized(Frame { timestamp: i as f64, image: rel.clone(), depth: None }, im.width, im.height);
        if !im.annotated {
            continue;
        }
        let mut a = ImageAnnotations::new(rel, im.width, im.height);
        a.status = ImageStatus::Annotated;
        for (k, x) in im.instances.iter().enumerate() {
            let mut inst = Instance::from_mask(k as u32 + 1, x.class, x.track_id, Source::Import, &x.mask);
            inst.iscrowd = x.iscrowd;
            if !x.polygons.is_empty() {
                inst.rle = None;
                inst.polygons = x.polygons.clone();
            }
            a.instances.push(inst);
            summary.per_class[x.class.index()] += 1;
            summary.instances += 1;
        }
        anns.push((meta.frames.len() - 1, a));
    }
    let n = meta.frames.len();
    let session = Session::create(out, meta)?;
    for (i, a) in &anns {
        session.write_annotations(*i, a)?;
    }
    summary.images += n;
    Ok(())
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
