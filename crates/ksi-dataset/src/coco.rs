//! COCO instance segmentation: export, import and a strict validator.
//!
//! Export in: session folders. Out: `<out>/annotations.json` + `<out>/images/<session>_<stem>.<ext>`
//! (hard links or copies). Masks without holes become polygon lists (one polygon per part, traced
//! along pixel edges by [`crate::contour`] and simplified); masks with holes, too many parts or
//! vertices, or whose polygons would miss the IoU bar become compressed RLE (column-major,
//! pycocotools strings via `hotcoco`). `iscrowd` is 0 for every instance (RLE with iscrowd 0 is
//! legal COCO). `area` and `bbox` are those of the written segmentation as pycocotools decodes it
//! (`annToMask(ann).sum() == area`): for RLE the mask itself, for polygons `frPyObjects`' fill of
//! them (hotcoco's faithful port). Category ids are 1..=6 in class index order; `track_id` is an
//! extra annotation field.
//!
//! Import in: a COCO JSON file and its images folder. Out: a new session folder. Categories are
//! matched to classes by name (case-insensitive); unused non-class categories (Roboflow's root
//! category, often id 0) are ignored; polygons are filled the pycocotools way; RLE may be compressed
//! strings or uncompressed `counts` lists.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::{Path, PathBuf};

use ksi_core::{Class, Mask};
use serde::{Deserialize, Serialize};

use crate::common::{self, ExportOptions, ExportSummary, ImportImage, ImportInstance, ImportSummary, check_relative, checked_size};
use crate::contour;
use crate::error::{DatasetError, Result};
use crate::output::Staging;
use crate::report::Report;

/// File name of the exported COCO JSON inside the output folder.
pub const COCO_FILE: &str = "annotations.json";

/// A COCO dataset file (the parts KSI reads and writes; unknown fields are ignored).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CocoDataset {
    /// Dataset description (always written).
    #[serde(default)]
    pub info: Option<serde_json::Value>,
    /// Licences (always written).
    #[serde(default)]
    pub licenses: Option<Vec<serde_json::Value>>,
    /// Images.
    pub images: Vec<CocoImage>,
    /// Instance annotations.
    #[serde(default)]
    pub annotations: Vec<CocoAnnotation>,
    /// Categories.
    pub categories: Vec<CocoCategory>,
}

/// A COCO image record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CocoImage {
    /// Unique image id.
    pub id: u64,
    /// Path relative to the images folder.
    pub file_name: String,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Licence id.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub license: Option<u64>,
    /// KSI extra: session the image came from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ksi_session: Option<String>,
    /// KSI extra: month of that session.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ksi_month: Option<String>,
    /// KSI extra: the image's path inside its session.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ksi_frame: Option<String>,
}

/// A COCO category record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CocoCategory {
    /// Category id.
    pub id: u64,
    /// Name.
    pub name: String,
    /// Parent name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub supercategory: Option<String>,
}

/// A COCO annotation record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CocoAnnotation {
    /// Unique annotation id.
    pub id: u64,
    /// Image it belongs to.
    pub image_id: u64,
    /// Its category.
    pub category_id: u64,
    /// Polygons or RLE.
    #[serde(default)]
    pub segmentation: Option<Segmentation>,
    /// Mask pixel count.
    #[serde(default)]
    pub area: f64,
    /// `[x, y, w, h]`.
    #[serde(default)]
    pub bbox: Option<Vec<f64>>,
    /// 0 for instances, 1 for crowd (ignore) regions.
    #[serde(default)]
    pub iscrowd: u8,
    /// KSI extra: identity of the physical object across frames.
    #[serde(default)]
    pub track_id: Option<u64>,
}

/// A COCO segmentation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Segmentation {
    /// Polygons `[[x1, y1, x2, y2, ...], ...]`, one per part.
    Polygons(Vec<Vec<f64>>),
    /// Run-length encoding.
    Rle(RleJson),
}

/// COCO RLE as found in JSON.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RleJson {
    /// `[height, width]`.
    pub size: [u32; 2],
    /// Compressed string or uncompressed run list.
    pub counts: RleCounts,
}

/// The two RLE `counts` forms.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum RleCounts {
    /// pycocotools compressed string.
    Compressed(String),
    /// Uncompressed column-major runs, starting with background.
    Uncompressed(Vec<u32>),
}

/// Decodes a segmentation into a mask of `w` x `h` the way pycocotools does
/// (`frPyObjects` for polygons, runs for RLE). Errors say what is wrong with it.
pub fn decode_segmentation(seg: &Segmentation, w: u32, h: u32) -> std::result::Result<Mask, String> {
    match seg {
        Segmentation::Polygons(polys) => {
            if polys.is_empty() {
                return Err("segmentation is an empty polygon list".into());
            }
            for (k, p) in polys.iter().enumerate() {
                if !p.len().is_multiple_of(2) {
                    return Err(format!("polygon {k} has an odd number of coordinates ({})", p.len()));
                }
                if p.len() < 6 {
                    return Err(format!("polygon {k} has {} points; at least 3 are needed", p.len() / 2));
                }
                if p.iter().any(|v| !v.is_finite()) {
                    return Err(format!("polygon {k} has a non-finite coordinate"));
                }
            }
            let rle = hotcoco::mask::fr_polys(polys, h, w).map_err(|e| e.to_string())?;
            Mask::from_rle_counts(&rle.counts, w, h).map_err(|e| e.to_string())
        }
        Segmentation::Rle(r) => {
            if r.size != [h, w] {
                return Err(format!("RLE size [{}, {}] but the image is {w}x{h} (size is [height, width])", r.size[0], r.size[1]));
            }
            match &r.counts {
                RleCounts::Compressed(s) => ksi_core::mask::CocoRle { size: r.size, counts: s.clone() }
                    .decode()
                    .map_err(|e| format!("RLE counts string: {e} (truncated or corrupt?)")),
                RleCounts::Uncompressed(c) => {
                    Mask::from_rle_counts(c, w, h).map_err(|e| format!("RLE counts list: {e} (truncated or corrupt?)"))
                }
            }
        }
    }
}

/// Which form the exporter chose for a mask.
pub(crate) enum Chosen {
    Polygons(Vec<Vec<f64>>, Mask, f64),
    Rle,
}

/// Polygons for `mask` if it has no holes and they fill back (pycocotools rule) with IoU >=
/// `min_polygon_iou` within the vertex and part limits; otherwise RLE.
pub(crate) fn choose_coco(mask: &Mask, opts: &ExportOptions) -> Chosen {
    let rings = contour::trace(mask);
    if !rings.holes.is_empty() || rings.outers.is_empty() || rings.outers.len() > opts.max_parts {
        return Chosen::Rle;
    }
    let (w, h) = (mask.width(), mask.height());
    let tol = opts.simplify_tolerance.clamp(0.0, 0.5);
    for t in [tol, tol / 2.0, 0.0] {
        let polys: Vec<Vec<f64>> =
            rings.outers.iter().map(|r| contour::simplify_ring(r, t).iter().flat_map(|p| [p[0], p[1]]).collect()).collect();
        let nv: usize = polys.iter().map(|p| p.len() / 2).sum();
        if nv > opts.max_polygon_vertices {
            continue;
        }
        let Ok(decoded) = decode_segmentation(&Segmentation::Polygons(polys.clone()), w, h) else {
            continue;
        };
        let iou = decoded.iou(mask).unwrap_or(0.0);
        if iou >= opts.min_polygon_iou {
            return Chosen::Polygons(polys, decoded, iou);
        }
        if t == 0.0 {
            break;
        }
    }
    Chosen::Rle
}

/// The six KSI categories, ids 1..=6 in class index order.
pub fn ksi_categories() -> Vec<CocoCategory> {
    Class::ALL
        .iter()
        .map(|c| CocoCategory { id: c.index() as u64 + 1, name: c.name().into(), supercategory: Some("vineyard".into()) })
        .collect()
}

/// The `images` record of an exported frame (shared by the instance and panoptic exports).
pub(crate) fn coco_image(f: &common::ExportFrame, id: u64, file_name: String) -> CocoImage {
    CocoImage {
        id,
        file_name,
        width: f.width,
        height: f.height,
        license: Some(1),
        ksi_session: Some(f.session.clone()),
        ksi_month: f.month.clone(),
        ksi_frame: Some(f.frame_image.clone()),
    }
}

/// Exports `sessions` as one COCO dataset into `out` (`annotations.json` + `images/`): input
/// frames are checked first ([`ExportOptions::skip_invalid`]), the dataset is written beside
/// `out`, validated with [`validate_coco`] and only then moved into place (a non-empty `out`
/// needs [`ExportOptions::overwrite`]). Crowd instances are written as RLE with `iscrowd: 1`.
pub fn export_coco(sessions: &[&Path], out: &Path, opts: &ExportOptions) -> Result<ExportSummary> {
    let mut summary = ExportSummary { format: "coco".into(), out: out.to_path_buf(), worst_polygon_iou: 1.0, ..Default::default() };
    let frames = common::gather(sessions, opts, &mut summary)?;
    let staging = Staging::begin(out, opts.overwrite)?;
    let dir = staging.dir().to_path_buf();
    let mut images = Vec::new();
    let mut annotations = Vec::new();
    for (k, f) in frames.iter().enumerate() {
        let image_id = k as u64 + 1;
        let file_name = format!("{}.{}", f.name, f.ext);
        common::place_file(&f.src, &dir.join("images").join(&file_name), opts.link)?;
        images.push(coco_image(f, image_id, file_name));
        for inst in &f.instances {
            let chosen = if inst.iscrowd { Chosen::Rle } else { choose_coco(&inst.mask, opts) };
            let (segmentation, area, bbox) = match chosen {
                Chosen::Polygons(polys, decoded, iou) => {
                    summary.polygons += 1;
                    summary.worst_polygon_iou = summary.worst_polygon_iou.min(iou);
                    (Segmentation::Polygons(polys), decoded.area(), decoded.bbox())
                }
                Chosen::Rle => {
                    summary.rle += 1;
                    let r = inst.mask.to_rle();
                    (
                        Segmentation::Rle(RleJson { size: r.size, counts: RleCounts::Compressed(r.counts) }),
                        inst.mask.area(),
                        inst.mask.bbox(),
                    )
                }
            };
            summary.per_class[inst.class.index()] += 1;
            summary.instances += 1;
            summary.crowd += usize::from(inst.iscrowd);
            annotations.push(CocoAnnotation {
                id: annotations.len() as u64 + 1,
                image_id,
                category_id: inst.class.index() as u64 + 1,
                segmentation: Some(segmentation),
                area: area as f64,
                bbox: Some(bbox.unwrap_or([0.0; 4]).to_vec()),
                iscrowd: u8::from(inst.iscrowd),
                track_id: inst.track_id,
            });
        }
    }
    summary.images = images.len();
    let names: Vec<&str> = sessions.iter().map(|p| p.file_name().and_then(|n| n.to_str()).unwrap_or("?")).collect();
    let ds = CocoDataset {
        info: Some(common::coco_info(&format!("KSI vineyard instance segmentation ({})", names.join(", ")))),
        licenses: Some(common::coco_licenses()),
        images,
        annotations,
        categories: ksi_categories(),
    };
    let bytes = serde_json::to_vec(&ds).map_err(|e| DatasetError::json(dir.join(COCO_FILE), &e))?;
    ksi_core::io::write_atomic(&dir.join(COCO_FILE), &bytes)?;
    let report = validate_coco(&dir.join(COCO_FILE))?;
    if !report.is_ok() {
        return Err(DatasetError::InvalidOutput { out: out.to_path_buf(), report: staging.rename_in(&report.to_string()) });
    }
    summary.validation = Some(report);
    staging.commit()?;
    Ok(summary)
}

/// Options of the importers.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ImportOptions {
    /// Drop annotations whose category is no KSI class instead of failing.
    pub skip_unknown_categories: bool,
    /// Images folder (`--images DIR`); default: found from the layout ([`find_coco`]).
    pub images_dir: Option<PathBuf>,
}

/// Parses a COCO JSON file, naming line and column on malformed input.
pub fn read_coco(path: &Path) -> Result<CocoDataset> {
    let bytes = std::fs::read(path).map_err(|e| DatasetError::io(path, e))?;
    parse_coco(path, &bytes)
}

/// Parses COCO JSON bytes; `path` only names the source in errors.
pub fn parse_coco(path: &Path, bytes: &[u8]) -> Result<CocoDataset> {
    serde_json::from_slice(bytes).map_err(|e| DatasetError::json(path, &e))
}

/// Category id -> class (`None` for a category that is no KSI class).
type CategoryMap = HashMap<u64, Option<Class>>;

/// Maps category ids to classes by name; returns the map and the unused non-class names.
fn category_map(path: &Path, ds: &CocoDataset, skip_unknown: bool) -> Result<(CategoryMap, Vec<String>)> {
    let used: HashSet<u64> = ds.annotations.iter().map(|a| a.category_id).collect();
    let mut map = HashMap::new();
    let mut ignored = Vec::new();
    for (k, c) in ds.categories.iter().enumerate() {
        let class = Class::from_name(&c.name);
        if map.insert(c.id, class).is_some() {
            return Err(DatasetError::invalid(path, format!("categories[{k}]"), format!("duplicate category id {}", c.id)));
        }
        if class.is_none() {
            if used.contains(&c.id) && !skip_unknown {
                let names: Vec<_> = Class::ALL.iter().map(|c| c.name()).collect();
                return Err(DatasetError::invalid(
                    path,
                    format!("categories[{k}] (id {})", c.id),
                    format!("category `{}` is used by annotations but is not a KSI class (expected one of {})", c.name, names.join(", ")),
                ));
            }
            ignored.push(c.name.clone());
        }
    }
    Ok((map, ignored))
}

/// Drops polygons with fewer than 3 points (CVAT points and polylines) and reports a shape that
/// cannot become a mask: no segmentation or an empty one (a rectangle exported as
/// `segmentation: []`), or nothing left after dropping: `Err(reason)` = skip it.
fn usable_shape(seg: Option<&Segmentation>) -> std::result::Result<Segmentation, String> {
    match seg {
        None => Err("no segmentation (a box or other shape without a mask)".into()),
        Some(Segmentation::Polygons(p)) if p.is_empty() => Err("empty segmentation (a rectangle or other shape without a mask)".into()),
        Some(Segmentation::Polygons(p)) => {
            let kept: Vec<Vec<f64>> = p.iter().filter(|q| q.len() >= 6).cloned().collect();
            if kept.is_empty() {
                return Err(format!("{} polygons, none with 3 or more points (points or lines)", p.len()));
            }
            Ok(Segmentation::Polygons(kept))
        }
        Some(rle) => Ok(rle.clone()),
    }
}

/// Imports a COCO file whose `file_name`s are relative to `images_dir` into a new session folder
/// `out_session`. A `file_name` that leaves `images_dir` (`..`, absolute, or a symbolic link
/// pointing outside) is refused. Annotations whose shape is no mask are skipped and listed;
/// crowd RLE becomes an instance flagged `iscrowd`. Images of another size than the first go
/// to extra sessions (see [`ImportSummary::extra_sessions`]).
pub fn import_coco(json: &Path, images_dir: &Path, out_session: &Path, opts: &ImportOptions) -> Result<ImportSummary> {
    let ds = read_coco(json)?;
    let (cats, ignored) = category_map(json, &ds, opts.skip_unknown_categories)?;
    let max = ksi_core::image_io::MAX_IMAGE_SIDE;
    let mut index = HashMap::new();
    let mut images = Vec::new();
    for (k, im) in ds.images.iter().enumerate() {
        let rec = format!("images[{k}] (id {})", im.id);
        check_relative(&im.file_name).map_err(|m| DatasetError::invalid(json, &rec, m))?;
        if im.width == 0 || im.height == 0 || im.width > max || im.height > max {
            return Err(DatasetError::invalid(json, &rec, format!("image is {}x{}; sides must be 1..={max} px", im.width, im.height)));
        }
        let src = common::inside_root(images_dir, &im.file_name, json, &rec)?;
        let (w, h) = checked_size(&src, &rec)?;
        if (w, h) != (im.width, im.height) {
            return Err(DatasetError::invalid(json, &rec, format!("the file is {w}x{h} but the record says {}x{}", im.width, im.height)));
        }
        if index.insert(im.id, images.len()).is_some() {
            return Err(DatasetError::invalid(json, &rec, format!("duplicate image id {}", im.id)));
        }
        images.push(ImportImage {
            src,
            rel: im.file_name.clone(),
            width: w,
            height: h,
            instances: Vec::new(),
            annotated: true,
            data: None,
        });
    }
    let mut summary = ImportSummary { ignored_categories: ignored, ..Default::default() };
    let mut ids = HashSet::new();
    for (k, a) in ds.annotations.iter().enumerate() {
        let rec = format!("annotations[{k}] (id {})", a.id);
        if !ids.insert(a.id) {
            return Err(DatasetError::invalid(json, &rec, format!("duplicate annotation id {}", a.id)));
        }
        let &i =
            index.get(&a.image_id).ok_or_else(|| DatasetError::invalid(json, &rec, format!("image_id {} is not in images", a.image_id)))?;
        let class = match cats.get(&a.category_id) {
            None => {
                return Err(DatasetError::invalid(json, &rec, format!("category_id {} is not in categories", a.category_id)));
            }
            Some(None) => continue, // unknown class, skipping allowed (checked in category_map)
            Some(Some(c)) => *c,
        };
        let seg = match usable_shape(a.segmentation.as_ref()) {
            Ok(s) => s,
            Err(why) => {
                summary.skipped_shapes.push(format!("{}: {rec}: {why}", json.display()));
                continue;
            }
        };
        let (w, h) = (images[i].width, images[i].height);
        let mask = decode_segmentation(&seg, w, h).map_err(|m| DatasetError::invalid(json, format!("{rec}.segmentation"), m))?;
        if mask.area() == 0 {
            summary.skipped_empty += 1;
            continue;
        }
        let iscrowd = a.iscrowd != 0;
        summary.crowd += usize::from(iscrowd);
        images[i].instances.push(ImportInstance { class, track_id: a.track_id, mask, iscrowd, polygons: Vec::new() });
    }
    common::write_import_session(out_session, &json.display().to_string(), "COCO", images, summary, common::Sizes::SessionPerSize)
}

/// Checks a COCO file against every rule of our exporter, stricter than pycocotools: `info` and
/// `licenses` present; unique image, annotation and category ids; categories exactly the six
/// classes with ids 1..=6; safe relative file names that exist under `<json dir>/images/` with the
/// stated size; annotations pointing at known images and categories; `iscrowd` 0, or 1 with RLE; polygons with an
/// even count of >= 6 finite coordinates inside the image; RLE of the image's size that decodes
/// exactly; `area` equal to the decoded pixel count and `bbox` equal to the decoded mask's box.
pub fn validate_coco(path: &Path) -> Result<Report> {
    let ds = read_coco(path)?;
    let images_dir = path.parent().unwrap_or(Path::new(".")).join("images");
    let file = path.display().to_string();
    let mut rep = Report::new("coco");
    if ds.info.is_none() {
        rep.problem(&file, "`info` is missing");
    }
    if ds.licenses.is_none() {
        rep.problem(&file, "`licenses` is missing");
    }
    let expected = ksi_categories();
    let got: Vec<(u64, String)> = ds.categories.iter().map(|c| (c.id, c.name.to_lowercase())).collect();
    let want: Vec<(u64, String)> = expected.iter().map(|c| (c.id, c.name.clone())).collect();
    if got != want {
        rep.problem(
            format!("{file}: categories"),
            format!("expected ids 1..=6 named {:?} in that order, found {got:?}", Class::ALL.map(|c| c.name())),
        );
    }
    let cat_ids: HashSet<u64> = ds.categories.iter().map(|c| c.id).collect();
    let mut sizes: HashMap<u64, (u32, u32)> = HashMap::new();
    let mut names = HashSet::new();
    for (k, im) in ds.images.iter().enumerate() {
        let loc = format!("{file}: images[{k}] (id {})", im.id);
        if sizes.insert(im.id, (im.width, im.height)).is_some() {
            rep.problem(&loc, format!("duplicate image id {}", im.id));
        }
        if !names.insert(im.file_name.clone()) {
            rep.problem(&loc, format!("file_name `{}` is used twice", im.file_name));
        }
        if let Err(m) = check_relative(&im.file_name) {
            rep.problem(&loc, m);
            continue;
        }
        if im.width == 0 || im.height == 0 {
            rep.problem(&loc, "width and height must be positive");
        }
        let p = images_dir.join(&im.file_name);
        match ksi_core::image_io::image_size(&p) {
            Ok(s) if s != (im.width, im.height) => {
                rep.problem(&loc, format!("{} is {}x{} but the record says {}x{}", p.display(), s.0, s.1, im.width, im.height))
            }
            Ok(_) => {}
            Err(e) => rep.problem(&loc, format!("image not readable: {e}")),
        }
    }
    rep.images = ds.images.len();
    let mut ann_ids = HashSet::new();
    let mut with_ann = HashSet::new();
    let mut per_class: BTreeMap<String, usize> = BTreeMap::new();
    for (k, a) in ds.annotations.iter().enumerate() {
        let loc = format!("{file}: annotations[{k}] (id {})", a.id);
        if !ann_ids.insert(a.id) {
            rep.problem(&loc, format!("duplicate annotation id {}", a.id));
        }
        if a.id == 0 {
            rep.problem(&loc, "annotation ids start at 1");
        }
        if !cat_ids.contains(&a.category_id) {
            rep.problem(&loc, format!("unknown category_id {}", a.category_id));
        } else if let Some(c) = ds.categories.iter().find(|c| c.id == a.category_id) {
            *per_class.entry(c.name.clone()).or_default() += 1;
        }
        match (a.iscrowd, &a.segmentation) {
            (0, _) | (1, Some(Segmentation::Rle(_))) => {}
            (1, _) => rep.problem(&loc, "iscrowd is 1 but the segmentation is not RLE (pycocotools needs RLE for crowd regions)"),
            (n, _) => rep.problem(&loc, format!("iscrowd is {n}; it must be 0 or 1")),
        }
        let Some(&(w, h)) = sizes.get(&a.image_id) else {
            rep.problem(&loc, format!("image_id {} is not in images", a.image_id));
            continue;
        };
        with_ann.insert(a.image_id);
        let Some(seg) = &a.segmentation else {
            rep.problem(&loc, "no segmentation");
            continue;
        };
        if let Segmentation::Polygons(polys) = seg {
            for (j, p) in polys.iter().enumerate() {
                if p.chunks(2).any(|c| c[0] < 0.0 || c[0] > w as f64 || c.get(1).is_some_and(|&y| y < 0.0 || y > h as f64)) {
                    rep.problem(&loc, format!("polygon {j} has a vertex outside the {w}x{h} image"));
                }
            }
        }
        let mask = match decode_segmentation(seg, w, h) {
            Ok(m) => m,
            Err(m) => {
                rep.problem(&loc, m);
                continue;
            }
        };
        if mask.area() == 0 {
            rep.problem(&loc, "the mask is empty");
        }
        if a.area != mask.area() as f64 {
            rep.problem(&loc, format!("area {} but the decoded mask has {} pixels", a.area, mask.area()));
        }
        let want_bbox = mask.bbox().unwrap_or([0.0; 4]);
        match &a.bbox {
            Some(b) if b.len() == 4 && b.iter().zip(want_bbox).all(|(x, y)| (x - y).abs() < 1e-6) => {}
            Some(b) => rep.problem(&loc, format!("bbox {b:?} but the decoded mask's box is {want_bbox:?}")),
            None => rep.problem(&loc, "bbox is missing"),
        }
    }
    rep.annotations = ds.annotations.len();
    rep.per_class = per_class;
    rep.background_images = ds.images.iter().filter(|i| !with_ann.contains(&i.id)).count();
    Ok(rep)
}

/// The images folder that goes with a COCO file, for the layouts in use:
/// - KSI and CVAT (`annotations/instances_default.json` beside `images/`): `<root>/images`;
/// - Datumaro (`annotations/instances_<subset>.json`): `<root>/images/<subset>` if it exists;
/// - a file beside `images/`: that folder; Roboflow (`_annotations.coco.json` among its
///   images): the file's own folder.
pub fn default_images_dir(json: &Path) -> PathBuf {
    let dir = json.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new(".")).to_path_buf();
    if dir.file_name().is_some_and(|n| n == "annotations") {
        let root = dir.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new(".")).to_path_buf();
        let stem = json.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        if let Some(subset) = stem.strip_prefix("instances_")
            && root.join("images").join(subset).is_dir()
        {
            return root.join("images").join(subset);
        }
        if root.join("images").is_dir() {
            return root.join("images");
        }
    }
    let sub = dir.join("images");
    if sub.is_dir() { sub } else { dir }
}

/// Finds the COCO file of `input`: the file itself, or inside a folder `annotations.json` (KSI),
/// `_annotations.coco.json` (Roboflow), `annotations/instances_default.json` (CVAT) or the one
/// `annotations/*.json` (Datumaro; several are refused with their names, pass the file).
pub fn find_coco(input: &Path) -> Result<PathBuf> {
    if !input.is_dir() {
        return Ok(input.to_path_buf());
    }
    for c in [COCO_FILE, "_annotations.coco.json", "annotations/instances_default.json"] {
        if input.join(c).is_file() {
            return Ok(input.join(c));
        }
    }
    let ann = input.join("annotations");
    let mut found = Vec::new();
    if let Ok(rd) = std::fs::read_dir(&ann) {
        for e in rd.flatten() {
            let p = e.path();
            if p.extension().is_some_and(|x| x == "json") {
                found.push(p);
            }
        }
    }
    found.sort();
    match found.len() {
        1 => Ok(found.remove(0)),
        0 => Err(DatasetError::Usage(format!(
            "{}: no COCO file found (looked for {COCO_FILE}, _annotations.coco.json, annotations/*.json); pass the JSON file",
            input.display()
        ))),
        _ => Err(DatasetError::Usage(format!(
            "{}: several COCO files: {}; pass the one to import",
            input.display(),
            found.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
        ))),
    }
}
