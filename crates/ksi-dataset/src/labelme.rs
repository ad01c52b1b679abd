//! labelme JSON (labelme 5.x): export, import and a validator, one JSON file per image.
//!
//! Export in: session folders. Out: `<out>/<session>_<stem>.json` beside its image
//! `<out>/<session>_<stem>.<ext>` (copied, or linked with `--link`), as labelme saves them:
//! `version`, `flags`, `shapes`, `imagePath` (the image's file name, relative to the JSON),
//! `imageData: null`, `imageHeight`, `imageWidth`. Each instance becomes, in z-order (labelme
//! draws later shapes on top):
//! - its own polygons, when it has no holes, as `polygon` shapes with the vertices unchanged;
//! - a raster mask (brush, model, RLE) without holes as `polygon` shapes of its exact pixel outline
//!   (traced along pixel edges by [`crate::contour`]), which fill back to the same pixels;
//! - a mask with holes (labelme polygons have none), or one whose outline would not fill back
//!   exactly, as one labelme 5 `mask` shape: `points` is the inclusive pixel box
//!   `[[x1, y1], [x2, y2]]` and `mask` a base64 PNG (0/255) of that box.
//!
//! The shapes of one instance share its `group_id`, which is the instance's `track_id` (labelme
//! and its `labelme2coco` group shapes by `(label, group_id)`). An instance without a track id (or
//! whose class and track id another instance of the image shares) gets `group_id: null` and, if
//! it has several parts, one `mask` shape. Crowd instances carry the shape flag `iscrowd: true`.
//!
//! Coordinates: labelme points are used in the continuous convention of COCO and of
//! `ksi_core::mask` ((0, 0) is the top-left corner of the top-left pixel; a pixel is inside when
//! its centre is), so polygons round-trip pixel-exactly. labelme's own `shapes_to_label` fills
//! polygons with PIL, which samples pixel (c, r) at (c, r) rather than at its centre and draws the
//! outline too: its raster of the same points is shifted by up to half a pixel and about a pixel
//! larger (its `mask` shapes are exact); `labelme2coco` (pycocotools) follows the COCO rule.
//!
//! Import in: a folder as labelme leaves it (JSON files beside or above their images, found
//! recursively). Out: a new session (one session, each frame with its own image size). Shape types
//! `polygon`, `rectangle`, `circle` (a polygon as `labelme2coco` makes it) and `mask`; `line`,
//! `linestrip`, `point` and `points` have no area and are skipped with a line each. Labels map to
//! the suite's classes by name or through a [`ClassMap`]; shapes with the same `(label, group_id)`
//! are one instance (their union; `group_id` becomes the track id), shapes without a `group_id`
//! are one instance each. The image is `imagePath` (relative to the JSON, inside the folder), or
//! the embedded `imageData` when that file is missing; images without a JSON become unlabelled
//! frames. Bad input is an error naming the file and `shapes[k]`.

use std::collections::{HashMap, HashSet};
use std::io::Cursor;
use std::path::{Path, PathBuf};

use base64::Engine as _;
use ksi_core::classes::ClassMap;
use ksi_core::mask::{Polygon, rasterize_polygons};
use ksi_core::{Class, Mask};
use serde::{Deserialize, Serialize};

use crate::common::{self, ExportInstance, ExportOptions, ExportSummary, ImportImage, ImportInstance, ImportSummary};
use crate::contour;
use crate::error::{DatasetError, Result};
use crate::output::Staging;
use crate::report::Report;

/// The labelme version written in exported files.
pub const LABELME_VERSION: &str = "5.5.0";

type JsonMap = serde_json::Map<String, serde_json::Value>;

/// One labelme JSON file (the keys labelme 5.x reads and writes; others are ignored).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LabelmeFile {
    /// labelme version that wrote the file.
    #[serde(default)]
    pub version: Option<String>,
    /// Image-level flags.
    #[serde(default)]
    pub flags: Option<JsonMap>,
    /// The shapes, in drawing order.
    pub shapes: Vec<LabelmeShape>,
    /// Image path relative to the JSON file.
    #[serde(rename = "imagePath")]
    pub image_path: String,
    /// The image itself, base64 (labelme embeds it unless saved without data).
    #[serde(rename = "imageData", default)]
    pub image_data: Option<String>,
    /// Image height in pixels.
    #[serde(rename = "imageHeight")]
    pub image_height: u32,
    /// Image width in pixels.
    #[serde(rename = "imageWidth")]
    pub image_width: u32,
}

/// One labelme shape.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LabelmeShape {
    /// Class label (free text in labelme).
    pub label: String,
    /// Vertices `[x, y]` (polygon), two corners (rectangle, mask box), centre and rim point (circle).
    pub points: Vec<[f64; 2]>,
    /// Shapes with the same label and group id are one object.
    #[serde(default)]
    pub group_id: Option<i64>,
    /// Free text.
    #[serde(default)]
    pub description: Option<String>,
    /// `polygon` (the default), `rectangle`, `circle`, `mask`, `line`, `linestrip`, `point`, `points`.
    #[serde(default)]
    pub shape_type: Option<String>,
    /// Shape flags (`iscrowd` is read and written).
    #[serde(default)]
    pub flags: Option<JsonMap>,
    /// `mask` shapes: base64 PNG of the box given by `points`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mask: Option<String>,
}

/// Parses a labelme JSON file, naming line and column on malformed input.
pub fn read_labelme(path: &Path) -> Result<LabelmeFile> {
    let bytes = std::fs::read(path).map_err(|e| DatasetError::io(path, e))?;
    serde_json::from_slice(&bytes).map_err(|e| DatasetError::json(path, &e))
}

// ---------------------------------------------------------------------------------------------
// Export

/// How one instance is written.
enum Written {
    Polygons(Vec<Vec<[f64; 2]>>),
    Mask,
}

/// Polygon rings (no holes) whose fill is exactly `mask`, or `None`.
fn exact_polygons(inst: &ExportInstance, opts: &ExportOptions) -> Option<Vec<Vec<[f64; 2]>>> {
    let (w, h) = (inst.mask.width(), inst.mask.height());
    let fills = |rings: &[Vec<[f64; 2]>]| {
        let polys: Vec<Polygon> = rings.iter().map(|r| Polygon { outer: r.clone(), holes: Vec::new() }).collect();
        rasterize_polygons(&polys, w, h) == inst.mask
    };
    if !inst.polygons.is_empty() && inst.polygons.iter().all(|p| p.holes.is_empty()) {
        let rings: Vec<Vec<[f64; 2]>> = inst.polygons.iter().filter(|p| p.outer.len() >= 3).map(|p| p.outer.clone()).collect();
        if !rings.is_empty() && fills(&rings) {
            return Some(rings);
        }
    }
    let traced = contour::trace(&inst.mask);
    if !traced.holes.is_empty() || traced.outers.is_empty() || traced.outers.len() > opts.max_parts {
        return None;
    }
    if traced.vertices() > opts.max_polygon_vertices {
        return None;
    }
    fills(&traced.outers).then_some(traced.outers)
}

/// The labelme `mask` shape of a mask: inclusive pixel box and a 0/255 PNG of it.
fn mask_shape(mask: &Mask) -> Result<(Vec<[f64; 2]>, String)> {
    let [x, y, bw, bh] = mask.bbox().ok_or_else(|| DatasetError::Usage("empty mask".into()))?;
    let (x0, y0, bw, bh) = (x as u32, y as u32, bw as u32, bh as u32);
    let crop = image::GrayImage::from_fn(bw, bh, |c, r| image::Luma([if mask.get((x0 + c) as i64, (y0 + r) as i64) { 255 } else { 0 }]));
    let mut png = Vec::new();
    image::DynamicImage::ImageLuma8(crop)
        .write_to(&mut Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|e| DatasetError::Usage(format!("encoding a mask PNG: {e}")))?;
    let points = vec![[x0 as f64, y0 as f64], [(x0 + bw - 1) as f64, (y0 + bh - 1) as f64]];
    Ok((points, base64::engine::general_purpose::STANDARD.encode(png)))
}

/// The shapes of one exported frame, front-most last.
fn frame_shapes(f: &common::ExportFrame, opts: &ExportOptions, summary: &mut ExportSummary) -> Result<Vec<LabelmeShape>> {
    let mut order: Vec<&ExportInstance> = f.instances.iter().collect();
    order.sort_by_key(|i| i.z_order);
    let mut keys: HashMap<(Class, u64), usize> = HashMap::new();
    for inst in &order {
        if let Some(t) = inst.track_id {
            *keys.entry((inst.class, t)).or_default() += 1;
        }
    }
    let mut shapes = Vec::new();
    for inst in order {
        let group_id = inst.track_id.filter(|t| keys.get(&(inst.class, *t)) == Some(&1) && *t <= i64::MAX as u64).map(|t| t as i64);
        let mut written = match exact_polygons(inst, opts) {
            Some(rings) => Written::Polygons(rings),
            None => Written::Mask,
        };
        if matches!(&written, Written::Polygons(r) if r.len() > 1) && group_id.is_none() {
            written = Written::Mask; // parts without a group would come back as separate instances
        }
        let mut flags = JsonMap::new();
        if inst.iscrowd {
            flags.insert("iscrowd".into(), serde_json::Value::Bool(true));
        }
        let base = |points: Vec<[f64; 2]>, shape_type: &str, mask: Option<String>| LabelmeShape {
            label: inst.class.name().into(),
            points,
            group_id,
            description: Some(String::new()),
            shape_type: Some(shape_type.into()),
            flags: Some(flags.clone()),
            mask,
        };
        match written {
            Written::Polygons(rings) => {
                summary.polygons += 1;
                shapes.extend(rings.into_iter().map(|r| base(r, "polygon", None)));
            }
            Written::Mask => {
                summary.rle += 1;
                let (points, png) = mask_shape(&inst.mask)?;
                shapes.push(base(points, "mask", Some(png)));
            }
        }
        summary.per_class[inst.class.index()] += 1;
        summary.instances += 1;
        summary.crowd += usize::from(inst.iscrowd);
    }
    Ok(shapes)
}

/// Exports `sessions` as a labelme folder `out`: one JSON per image beside the image (see the
/// module docs). Input frames are checked first ([`ExportOptions::skip_invalid`]), the folder
/// is written beside `out`, validated with [`validate_labelme`] (every mask must decode back
/// to the session's pixels) and only then moved into place (a non-empty `out` needs
/// [`ExportOptions::overwrite`]).
pub fn export_labelme(sessions: &[&Path], out: &Path, opts: &ExportOptions) -> Result<ExportSummary> {
    let mut summary = ExportSummary { format: "labelme".into(), out: out.to_path_buf(), worst_polygon_iou: 1.0, ..Default::default() };
    let frames = common::gather(sessions, opts, &mut summary)?;
    let staging = Staging::begin(out, opts.overwrite)?;
    let dir = staging.dir().to_path_buf();
    let mut expected: Vec<(String, Vec<(Class, Mask)>)> = Vec::new();
    for f in &frames {
        let image_name = format!("{}.{}", f.name, f.ext);
        common::place_file(&f.src, &dir.join(&image_name), opts.link)?;
        let file = LabelmeFile {
            version: Some(LABELME_VERSION.into()),
            flags: Some(JsonMap::new()),
            shapes: frame_shapes(f, opts, &mut summary)?,
            image_path: image_name,
            image_data: None,
            image_height: f.height,
            image_width: f.width,
        };
        let json = dir.join(format!("{}.json", f.name));
        let mut bytes = serde_json::to_vec_pretty(&file).map_err(|e| DatasetError::json(&json, &e))?;
        bytes.push(b'\n');
        ksi_core::io::write_atomic(&json, &bytes)?;
        let mut masks: Vec<(i32, Class, Mask)> = f.instances.iter().map(|i| (i.z_order, i.class, i.mask.clone())).collect();
        masks.sort_by_key(|m| m.0);
        expected.push((format!("{}.json", f.name), masks.into_iter().map(|(_, c, m)| (c, m)).collect()));
    }
    summary.images = frames.len();
    let (mut report, back) = validate_inner(&dir)?;
    // The written shapes must give back each instance's pixels.
    let by_json: HashMap<&str, &LabelmeImage> = back.iter().map(|b| (b.json_rel.as_str(), b)).collect();
    for (json, masks) in &expected {
        let got: Vec<(Class, &Mask)> =
            by_json.get(json.as_str()).map(|b| b.image.instances.iter().map(|i| (i.class, &i.mask)).collect()).unwrap_or_default();
        if got.len() != masks.len() || got.iter().zip(masks).any(|((gc, gm), (c, m))| gc != c || *gm != m) {
            report.problem(json.as_str(), "the written shapes do not decode to the session's instance masks");
        }
    }
    if !report.is_ok() {
        return Err(DatasetError::InvalidOutput { out: out.to_path_buf(), report: staging.rename_in(&report.to_string()) });
    }
    summary.validation = Some(report);
    staging.commit()?;
    Ok(summary)
}

// ---------------------------------------------------------------------------------------------
// Import

/// Options of [`import_labelme`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LabelmeImportOptions {
    /// Labels that are not suite class names: `label=class` or `label=-` (drop).
    pub class_map: ClassMap,
}

/// A decoded labelme file.
struct LabelmeImage {
    /// The JSON's path relative to the folder.
    json_rel: String,
    /// The image's canonical path, when it is a file (to find images without a JSON).
    canonical: Option<PathBuf>,
    image: ImportImage,
}

/// JSON files and images under `root` (recursively; hidden entries and symbolic links to
/// folders are not entered), sorted by relative path.
pub(crate) fn list_files(root: &Path) -> Result<(Vec<PathBuf>, Vec<PathBuf>)> {
    let mut jsons = Vec::new();
    let mut images = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).map_err(|e| DatasetError::io(&d, e))? {
            let e = e.map_err(|e| DatasetError::io(&d, e))?;
            if e.file_name().to_string_lossy().starts_with('.') {
                continue;
            }
            let t = e.file_type().map_err(|err| DatasetError::io(e.path(), err))?;
            let p = e.path();
            if t.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x.eq_ignore_ascii_case("json")) {
                jsons.push(p);
            } else if common::session_ext(&p).is_some() {
                images.push(p);
            }
        }
    }
    jsons.sort();
    images.sort();
    Ok((jsons, images))
}

pub(crate) fn rel_of(root: &Path, p: &Path) -> String {
    p.strip_prefix(root).unwrap_or(p).to_string_lossy().replace('\\', "/")
}

/// The image file `image_path` names (relative to the JSON's folder, inside `root`); `None`
/// when no such file exists.
fn resolve_image(root: &Path, json: &Path, image_path: &str) -> Result<Option<PathBuf>> {
    let rel = image_path.replace('\\', "/");
    if rel.is_empty() {
        return Err(DatasetError::invalid(json, "imagePath", "is empty"));
    }
    if rel.starts_with('/') || rel.contains(':') {
        return Err(DatasetError::invalid(
            json,
            "imagePath",
            format!("`{image_path}` is absolute; labelme paths are relative to the JSON"),
        ));
    }
    let p = json.parent().unwrap_or(Path::new(".")).join(&rel);
    if !p.is_file() {
        return Ok(None);
    }
    let canon_root = std::fs::canonicalize(root).map_err(|e| DatasetError::io(root, e))?;
    let canon = std::fs::canonicalize(&p).map_err(|e| DatasetError::io(&p, e))?;
    if !canon.starts_with(&canon_root) {
        return Err(DatasetError::invalid(
            json,
            "imagePath",
            format!("`{image_path}` resolves to {} outside the labelme folder {}", canon.display(), canon_root.display()),
        ));
    }
    Ok(Some(p))
}

/// One part of an instance.
enum Part {
    Polygon(Vec<[f64; 2]>),
    Raster(Mask),
}

/// `labelme2coco`'s polygon of a circle: at least 12 vertices, at most 1 px from the arc.
fn circle_polygon(c: [f64; 2], rim: [f64; 2]) -> Vec<[f64; 2]> {
    let r = ((rim[0] - c[0]).powi(2) + (rim[1] - c[1]).powi(2)).sqrt();
    let n = if r > 1.0 { ((std::f64::consts::PI / (1.0 - 1.0 / r).acos()) as usize).max(12) } else { 12 };
    (0..n)
        .map(|i| {
            let a = 2.0 * std::f64::consts::PI * i as f64 / n as f64;
            [c[0] + r * a.sin(), c[1] + r * a.cos()]
        })
        .collect()
}

/// Decodes a labelme `mask` shape into a full-size mask (labelme's rule: the box's top-left is
/// `points[0]` truncated to integers and the PNG covers the box inclusively).
fn decode_mask_shape(s: &LabelmeShape, w: u32, h: u32) -> std::result::Result<Mask, String> {
    let b64 = s.mask.as_deref().ok_or("a `mask` shape without its `mask` PNG")?;
    let png = base64::engine::general_purpose::STANDARD.decode(b64.trim()).map_err(|e| format!("`mask` is not base64: {e}"))?;
    let img = image::load_from_memory(&png).map_err(|e| format!("`mask` is not a readable image: {e}"))?.to_luma8();
    let (x1, y1) = (s.points[0][0].trunc(), s.points[0][1].trunc());
    let (x2, y2) = (s.points[1][0].trunc(), s.points[1][1].trunc());
    if x1 < 0.0 || y1 < 0.0 || x2 >= w as f64 || y2 >= h as f64 || x2 < x1 || y2 < y1 {
        return Err(format!("mask box [{x1}, {y1}] - [{x2}, {y2}] is not inside the {w}x{h} image"));
    }
    let (bw, bh) = ((x2 - x1) as u32 + 1, (y2 - y1) as u32 + 1);
    if img.dimensions() != (bw, bh) {
        return Err(format!("the mask PNG is {}x{} but its points span {bw}x{bh} pixels", img.width(), img.height()));
    }
    let mut m = Mask::new(w, h);
    for (c, r, p) in img.enumerate_pixels() {
        if p[0] > 0 {
            m.set(x1 as i64 + c as i64, y1 as i64 + r as i64, true);
        }
    }
    Ok(m)
}

/// The part a shape contributes: `Ok(None)` for shapes without area (skipped), `Err` for bad input.
fn shape_part(s: &LabelmeShape, w: u32, h: u32) -> std::result::Result<Option<Part>, String> {
    if s.points.iter().flatten().any(|v| !v.is_finite()) {
        return Err("a point is not a finite number".into());
    }
    let kind = s.shape_type.as_deref().unwrap_or("polygon");
    let two = |what: &str| {
        if s.points.len() == 2 { Ok(()) } else { Err(format!("a {what} needs exactly 2 points, this one has {}", s.points.len())) }
    };
    match kind {
        "polygon" => {
            if s.points.len() < 3 {
                return Err(format!("polygon with {} points; at least 3 are needed", s.points.len()));
            }
            Ok(Some(Part::Polygon(s.points.clone())))
        }
        "rectangle" => {
            two("rectangle")?;
            let (xa, xb) = (s.points[0][0].min(s.points[1][0]), s.points[0][0].max(s.points[1][0]));
            let (ya, yb) = (s.points[0][1].min(s.points[1][1]), s.points[0][1].max(s.points[1][1]));
            Ok(Some(Part::Polygon(vec![[xa, ya], [xb, ya], [xb, yb], [xa, yb]])))
        }
        "circle" => {
            two("circle")?;
            Ok(Some(Part::Polygon(circle_polygon(s.points[0], s.points[1]))))
        }
        "mask" => {
            two("mask box")?;
            decode_mask_shape(s, w, h).map(|m| Some(Part::Raster(m)))
        }
        "line" | "linestrip" | "point" | "points" => Ok(None),
        other => Err(format!("unknown shape_type `{other}` (expected polygon, rectangle, circle, mask, line, linestrip, point or points)")),
    }
}

/// Reads one labelme file into an image with its instances (see the module docs).
fn read_one(root: &Path, json: &Path, map: &ClassMap, summary: &mut ImportSummary) -> Result<LabelmeImage> {
    let lm = read_labelme(json)?;
    let (w, h) = (lm.image_width, lm.image_height);
    let max = ksi_core::image_io::MAX_IMAGE_SIDE;
    if w == 0 || h == 0 || w > max || h > max {
        return Err(DatasetError::invalid(json, "imageWidth/imageHeight", format!("{w}x{h}; sides must be 1..={max} px")));
    }
    let json_rel = rel_of(root, json);
    let (src, rel, canonical, data, (iw, ih)) = match resolve_image(root, json, &lm.image_path)? {
        Some(p) => {
            let ext_ok = common::session_ext(&p).is_some();
            if !ext_ok {
                return Err(DatasetError::invalid(
                    json,
                    "imagePath",
                    format!("`{}`: only PNG and JPEG images can go into a session", lm.image_path),
                ));
            }
            let size = common::checked_size(&p, "imagePath")?;
            let canon = std::fs::canonicalize(&p).map_err(|e| DatasetError::io(&p, e))?;
            let rel = std::fs::canonicalize(root).ok().and_then(|r| canon.strip_prefix(r).ok().map(|x| x.to_string_lossy().into_owned()));
            (p.clone(), rel.unwrap_or_else(|| rel_of(root, &p)), Some(canon), None, size)
        }
        None => {
            let Some(b64) = lm.image_data.as_deref().filter(|d| !d.is_empty()) else {
                let p = json.parent().unwrap_or(Path::new(".")).join(&lm.image_path);
                return Err(DatasetError::invalid(
                    json,
                    "imagePath",
                    format!("image {} is missing (and the file has no imageData)", p.display()),
                ));
            };
            let bytes = base64::engine::general_purpose::STANDARD
                .decode(b64.trim())
                .map_err(|e| DatasetError::invalid(json, "imageData", format!("not base64: {e}")))?;
            let ext = match image::guess_format(&bytes) {
                Ok(image::ImageFormat::Png) => "png",
                Ok(image::ImageFormat::Jpeg) => "jpg",
                _ => return Err(DatasetError::invalid(json, "imageData", "is neither a PNG nor a JPEG image")),
            };
            let size = image::ImageReader::new(Cursor::new(&bytes))
                .with_guessed_format()
                .ok()
                .and_then(|r| r.into_dimensions().ok())
                .ok_or_else(|| DatasetError::invalid(json, "imageData", "the embedded image's header does not read"))?;
            let rel = Path::new(&json_rel).with_extension(ext).to_string_lossy().into_owned();
            (json.with_extension(ext), rel, None, Some(bytes), size)
        }
    };
    if (iw, ih) != (w, h) {
        return Err(DatasetError::invalid(
            json,
            "imageWidth/imageHeight",
            format!("the image {} is {iw}x{ih} but the file says {w}x{h}", src.display()),
        ));
    }
    // (label, group_id) -> instance index; shapes without a group are an instance each.
    let mut groups: HashMap<(String, i64), usize> = HashMap::new();
    let mut insts: Vec<(Class, Option<i64>, Vec<Part>, bool)> = Vec::new();
    for (k, s) in lm.shapes.iter().enumerate() {
        let rec = format!("shapes[{k}] (label `{}`)", s.label);
        let class = match map.resolve(&s.label) {
            Some(Some(c)) => c,
            Some(None) => {
                summary.dropped_by_class_map += 1;
                continue;
            }
            None => {
                return Err(DatasetError::invalid(
                    json,
                    rec,
                    format!(
                        "label `{}` is not one of the suite's classes ({}); map it with --class-map '{}=<class or ->'",
                        s.label,
                        Class::ALL.map(|c| c.name()).join(", "),
                        s.label
                    ),
                ));
            }
        };
        let part = match shape_part(s, w, h) {
            Ok(Some(p)) => p,
            Ok(None) => {
                let kind = s.shape_type.as_deref().unwrap_or("polygon");
                summary.skipped_shapes.push(format!("{}: {rec}: a `{kind}` shape has no area", json.display()));
                continue;
            }
            Err(m) => return Err(DatasetError::invalid(json, rec, m)),
        };
        let crowd = s.flags.as_ref().and_then(|f| f.get("iscrowd")).and_then(|v| v.as_bool()).unwrap_or(false);
        let slot = match s.group_id {
            Some(g) => *groups.entry((s.label.clone(), g)).or_insert_with(|| {
                insts.push((class, Some(g), Vec::new(), false));
                insts.len() - 1
            }),
            None => {
                insts.push((class, None, Vec::new(), false));
                insts.len() - 1
            }
        };
        insts[slot].2.push(part);
        insts[slot].3 |= crowd;
    }
    let mut instances = Vec::new();
    for (class, group, parts, iscrowd) in insts {
        let mut polygons = Vec::new();
        let mut mask = Mask::new(w, h);
        let mut raster = false;
        for p in parts {
            match p {
                Part::Polygon(outer) => polygons.push(Polygon { outer, holes: Vec::new() }),
                Part::Raster(m) => {
                    raster = true;
                    mask.union_with(&m).map_err(|e| DatasetError::invalid(json, "shapes", e.to_string()))?;
                }
            }
        }
        mask.union_with(&rasterize_polygons(&polygons, w, h)).map_err(|e| DatasetError::invalid(json, "shapes", e.to_string()))?;
        if mask.area() == 0 {
            summary.skipped_empty += 1;
            continue;
        }
        if raster {
            polygons.clear();
        }
        summary.crowd += usize::from(iscrowd);
        let track_id = group.and_then(|g| u64::try_from(g).ok());
        instances.push(ImportInstance { class, track_id, mask, iscrowd, polygons });
    }
    Ok(LabelmeImage { json_rel, canonical, image: ImportImage { src, rel, width: w, height: h, instances, annotated: true, data } })
}

/// Every labelme file under `root`, decoded (stops at the first bad one).
fn read_folder(root: &Path, map: &ClassMap, summary: &mut ImportSummary) -> Result<Vec<LabelmeImage>> {
    let (jsons, _) = list_files(root)?;
    jsons.iter().map(|j| read_one(root, j, map, summary)).collect()
}

/// [`validate_labelme`] and the files that decoded.
fn validate_inner(dir: &Path) -> Result<(Report, Vec<LabelmeImage>)> {
    let mut rep = Report::new("labelme");
    let mut ok = Vec::new();
    let (jsons, _) = list_files(dir)?;
    for j in &jsons {
        let mut s = ImportSummary::default();
        match read_one(dir, j, &ClassMap::default(), &mut s) {
            Ok(l) => {
                rep.images += 1;
                rep.annotations += l.image.instances.len();
                if l.image.instances.is_empty() {
                    rep.background_images += 1;
                }
                for i in &l.image.instances {
                    *rep.per_class.entry(i.class.name().to_string()).or_default() += 1;
                }
                ok.push(l);
            }
            Err(e) => rep.problem(j.display().to_string(), e.to_string()),
        }
    }
    Ok((rep, ok))
}

/// Imports a labelme folder into a new session folder `out_session` (see the module docs): one
/// session with each frame's own image size; images without a JSON become unlabelled frames;
/// frames in the order of the images' paths.
pub fn import_labelme(dir: &Path, out_session: &Path, opts: &LabelmeImportOptions) -> Result<ImportSummary> {
    if !dir.is_dir() {
        return Err(DatasetError::Usage(format!(
            "{}: not a folder (a labelme import takes the folder of JSON files and images)",
            dir.display()
        )));
    }
    let mut summary = ImportSummary::default();
    let (_, all_images) = list_files(dir)?;
    let labelled = read_folder(dir, &opts.class_map, &mut summary)?;
    let mut used: HashMap<PathBuf, String> = HashMap::new();
    let mut images = Vec::new();
    for l in labelled {
        if let Some(c) = &l.canonical
            && let Some(other) = used.insert(c.clone(), l.json_rel.clone())
        {
            return Err(DatasetError::invalid(
                dir.join(&l.json_rel),
                "imagePath",
                format!("{} is also the image of {other}; one labelme file per image", c.display()),
            ));
        }
        images.push(l.image);
    }
    let canon_root = std::fs::canonicalize(dir).map_err(|e| DatasetError::io(dir, e))?;
    let mut seen: HashSet<PathBuf> = used.into_keys().collect();
    for p in all_images {
        let Ok(c) = std::fs::canonicalize(&p) else { continue };
        if !c.starts_with(&canon_root) || !seen.insert(c) {
            continue;
        }
        let rel = rel_of(dir, &p);
        let (w, h) = common::checked_size(&p, &rel)?;
        summary.unannotated += 1;
        images.push(ImportImage { src: p, rel, width: w, height: h, instances: Vec::new(), annotated: false, data: None });
    }
    images.sort_by(|a, b| a.rel.cmp(&b.rel));
    common::write_import_session(out_session, &dir.display().to_string(), "labelme", images, summary, common::Sizes::Mixed)
}

/// Checks a labelme folder: every JSON parses, names an image that exists (or embeds one) of
/// the stated size, and every shape decodes (labels are suite class names, polygons have >= 3
/// points, mask PNGs fit their box). Counts images, instances and classes.
pub fn validate_labelme(dir: &Path) -> Result<Report> {
    Ok(validate_inner(dir)?.0)
}
