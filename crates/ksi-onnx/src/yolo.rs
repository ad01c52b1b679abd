//! Instance segmentation with an ultralytics YOLO-seg ONNX export (v8 / v9 / 11 heads).
//!
//! Takes an RGB image of any size; gives [`Detection`]s (class, score, box and a binary mask, all
//! in the coordinates of the original image).
//!
//! The model is run through [`OnnxModel`]; everything around it is hand-written to repeat
//! ultralytics 8.4's predictor step by step, so that the same export gives the same instances:
//! 1. `LetterBox(auto=False)`: scale `r = min(H/h, W/w)`, resize to `round(w r) x round(h r)` with
//!    OpenCV's `INTER_LINEAR` (fixed-point, half-pixel centres), pad with 114 centred
//!    (`top = round(dh/2 - 0.1)`), RGB, `/ 255`, NCHW;
//! 2. `output0` `[1, 4 + nc + nm, N]` (cx, cy, w, h, class scores with the sigmoid already applied,
//!    mask coefficients); `output1` prototypes `[1, nm, mh, mw]`;
//! 3. `non_max_suppression`: candidates whose best class score `> conf`, best class only, boxes
//!    offset by `class * 7680` (class-aware) and torchvision's greedy NMS (suppress IoU `> iou`),
//!    at most 30000 boxes into NMS and `max_det` out;
//! 4. `process_mask(upsample=True)`: logits `coeffs . protos`, bilinear upsampling to the
//!    letterboxed size (`align_corners=False`), `> 0`, cropped to the box (columns `x1 <= c < x2`);
//!    detections whose mask is empty are dropped;
//! 5. `scale_boxes` (remove padding, divide by the gain, clip) and `scale_masks` (crop the padding,
//!    bilinear back to the original size); the final mask is `> 0.5`.
//!
//! Class names come from the model's `names` metadata (`{0: 'building', 1: 'pipe', ...}`) and map
//! to [`ksi_core::Class`] by name, through a [`ClassMap`] (`cordon=trunk,grass=-`) for models
//! trained on other class names: a mapped class is relabelled, a class mapped to `-` is dropped
//! (after NMS, so the other detections are exactly the model's), and a name that is neither a
//! suite class nor mapped is an error naming every such class.

use std::path::Path;

use image::RgbImage;
use ksi_core::{Class, Mask};

use crate::{OnnxError, OnnxModel, fmt_shape};

/// ultralytics' class offset for class-aware NMS (`max_wh`).
const MAX_WH: f32 = 7680.0;
/// ultralytics' cap on boxes entering NMS (`max_nms`).
const MAX_NMS: usize = 30000;

/// Post-processing options (ultralytics' predictor defaults).
#[derive(Debug, Clone, PartialEq)]
pub struct YoloOptions {
    /// Confidence threshold (`conf`, default 0.25).
    pub conf: f32,
    /// NMS IoU threshold (`iou`, default 0.7).
    pub iou: f32,
    /// Maximum detections per image (`max_det`, default 300).
    pub max_det: usize,
    /// Keep only these classes (`classes`), all when `None`.
    pub classes: Option<Vec<Class>>,
    /// Class-agnostic NMS (`agnostic_nms`, default false).
    pub agnostic: bool,
}

impl Default for YoloOptions {
    fn default() -> Self {
        Self { conf: 0.25, iou: 0.7, max_det: 300, classes: None, agnostic: false }
    }
}

/// One predicted instance, in original-image coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct Detection {
    /// Class.
    pub class: Class,
    /// Class index in the model's `names`.
    pub class_index: usize,
    /// Confidence (best class score).
    pub score: f32,
    /// Box `[x1, y1, x2, y2]`, pixels (continuous, top-left corner convention), clipped to the image.
    pub bbox: [f32; 4],
    /// Binary mask at the original image size.
    pub mask: Mask,
}

/// A loaded YOLO-seg model.
#[derive(Debug)]
pub struct YoloSeg {
    model: OnnxModel,
    input: String,
    /// Letterbox size (height, width).
    imgsz: (usize, usize),
    /// Model class index -> suite class (`None`: dropped by the class map).
    names: Vec<Option<Class>>,
    /// The model's own class names.
    model_names: Vec<String>,
    /// Number of mask coefficients.
    nm: usize,
    /// Options used by [`predict`](Self::predict).
    pub options: YoloOptions,
}

pub use ksi_core::classes::ClassMap;

/// Parses ultralytics' `names` metadata: a Python dict literal `{0: 'building', 1: 'pipe'}`
/// (JSON objects are accepted too).
pub fn parse_names(text: &str) -> Result<Vec<(usize, String)>, String> {
    let body = text.trim().strip_prefix('{').and_then(|s| s.strip_suffix('}')).ok_or("not a {index: name} dict")?;
    let mut out = Vec::new();
    let mut rest = body.trim();
    while !rest.is_empty() {
        let colon = rest.find(':').ok_or_else(|| format!("no ':' in `{rest}`"))?;
        let key = rest[..colon].trim().trim_matches(|c| c == '"' || c == '\'');
        let idx: usize = key.parse().map_err(|_| format!("class index `{key}` is not a number"))?;
        let after = rest[colon + 1..].trim_start();
        let quote = after.chars().next().filter(|c| *c == '\'' || *c == '"').ok_or_else(|| format!("class {idx}: name is not quoted"))?;
        let end = after[1..].find(quote).ok_or_else(|| format!("class {idx}: unterminated name"))? + 1;
        out.push((idx, after[1..end].to_string()));
        rest = after[end + 1..].trim_start().trim_start_matches(',').trim_start();
    }
    out.sort_by_key(|(i, _)| *i);
    for (k, (i, _)) in out.iter().enumerate() {
        if *i != k {
            return Err(format!("class indices are not 0..{}: {} is missing", out.len(), k));
        }
    }
    Ok(out)
}

impl YoloSeg {
    /// Loads a YOLO-seg ONNX file whose class names are the suite's.
    pub fn load(path: &Path) -> Result<Self, OnnxError> {
        Self::from_model(OnnxModel::load(path)?)
    }

    /// Loads a YOLO-seg ONNX file, mapping its class names through `map`.
    pub fn load_with_map(path: &Path, map: &ClassMap) -> Result<Self, OnnxError> {
        Self::from_model_with_map(OnnxModel::load(path)?, map)
    }

    /// Wraps a loaded model, checking its tensors and class names.
    pub fn from_model(model: OnnxModel) -> Result<Self, OnnxError> {
        Self::from_model_with_map(model, &ClassMap::default())
    }

    /// Wraps a loaded model, checking its tensors, mapping its class names through `map`.
    pub fn from_model_with_map(model: OnnxModel, map: &ClassMap) -> Result<Self, OnnxError> {
        let label = model.label().to_string();
        let [inp] = model.inputs() else {
            return Err(OnnxError::Input {
                model: label,
                input: "*".into(),
                msg: format!("a YOLO-seg model has one input `images`, this one has {}", model.inputs().len()),
            });
        };
        let fixed = |d: Option<usize>| d.filter(|&v| v > 0);
        let (h, w) = match inp.shape.as_slice() {
            [b, Some(3), h, w] if b.is_none_or(|b| b == 1) => match (fixed(*h), fixed(*w)) {
                (Some(h), Some(w)) => (h, w),
                _ => imgsz_from_metadata(&model)?,
            },
            _ => {
                return Err(OnnxError::InputShape {
                    model: label,
                    input: inp.name.clone(),
                    expected: "[1, 3, H, W]".into(),
                    got: inp.shape_string(),
                });
            }
        };
        let input = inp.name.clone();
        let names_text = model.metadata().get("names").ok_or_else(|| OnnxError::Metadata {
            model: label.clone(),
            key: "names".into(),
            msg: "missing (an ultralytics export stores the class names there)".into(),
        })?;
        let parsed = parse_names(names_text).map_err(|msg| OnnxError::Metadata { model: label.clone(), key: "names".into(), msg })?;
        let names = map_classes(&parsed, map).map_err(|msg| OnnxError::Metadata { model: label.clone(), key: "names".into(), msg })?;
        let model_names = parsed.iter().map(|(_, n)| n.clone()).collect();
        let nc = names.len();
        let outs = model.outputs();
        if outs.len() != 2 {
            return Err(OnnxError::Output {
                model: label,
                output: "*".into(),
                msg: format!("a YOLO-seg model has 2 outputs (detections, prototypes), this one has {}", outs.len()),
            });
        }
        let (det, proto) = if outs[0].shape.len() == 3 { (&outs[0], &outs[1]) } else { (&outs[1], &outs[0]) };
        let nm = match proto.shape.as_slice() {
            [_, Some(nm), _, _] if *nm > 0 => *nm,
            _ => {
                return Err(OnnxError::Output {
                    model: label,
                    output: proto.name.clone(),
                    msg: format!("expected prototypes [1, nm, mh, mw], got {}", proto.shape_string()),
                });
            }
        };
        match det.shape.as_slice() {
            [_, Some(c), _] if *c == 4 + nc + nm => {}
            [_, c, _] => {
                return Err(OnnxError::Output {
                    model: label,
                    output: det.name.clone(),
                    msg: format!(
                        "expected [1, 4 + {nc} classes + {nm} coefficients = {}, N], got {} (channel count {})",
                        4 + nc + nm,
                        det.shape_string(),
                        c.map_or("?".into(), |c| c.to_string())
                    ),
                });
            }
            _ => {
                return Err(OnnxError::Output {
                    model: label,
                    output: det.name.clone(),
                    msg: format!("expected [1, 4 + nc + nm, N], got {}", det.shape_string()),
                });
            }
        }
        Ok(Self { model, input, imgsz: (h, w), names, model_names, nm, options: YoloOptions::default() })
    }

    /// Sets the options.
    pub fn with_options(mut self, options: YoloOptions) -> Self {
        self.options = options;
        self
    }

    /// Suite class of each model class index (`None`: dropped by the class map).
    pub fn class_names(&self) -> &[Option<Class>] {
        &self.names
    }

    /// The model's own class names, by class index.
    pub fn model_class_names(&self) -> &[String] {
        &self.model_names
    }

    /// Letterbox size `(height, width)`.
    pub fn imgsz(&self) -> (usize, usize) {
        self.imgsz
    }

    /// The underlying model.
    pub fn model(&self) -> &OnnxModel {
        &self.model
    }

    /// Segments one image with [`options`](Self::options).
    pub fn predict(&self, rgb: &RgbImage) -> Result<Vec<Detection>, OnnxError> {
        let o = &self.options;
        for (name, v) in [("conf", o.conf), ("iou", o.iou)] {
            if !(0.0..=1.0).contains(&v) {
                return Err(OnnxError::Invalid { what: format!("YOLO option {name}"), msg: format!("{v} is not in 0..1") });
            }
        }
        let (w0, h0) = rgb.dimensions();
        if w0 == 0 || h0 == 0 {
            return Err(OnnxError::Invalid { what: "image".into(), msg: format!("{w0}x{h0} is empty") });
        }
        let lb = Letterbox::new(h0 as usize, w0 as usize, self.imgsz.0, self.imgsz.1);
        let tensor = lb.apply(rgb);
        let (h, w) = self.imgsz;
        let outs = self.model.run_f32(&[(&self.input, &[1, 3, h, w], &tensor)])?;
        let label = self.model.label();
        let nc = self.names.len();
        let (mut det, mut proto) = (None, None);
        for (name, shape, data) in outs {
            match shape.len() {
                3 => det = Some((name, shape, data)),
                4 => proto = Some((name, shape, data)),
                _ => {}
            }
        }
        let (Some((dname, dshape, ddata)), Some((pname, pshape, pdata))) = (det, proto) else {
            return Err(OnnxError::Output {
                model: label.into(),
                output: "*".into(),
                msg: "no rank-3 detections and rank-4 prototypes".into(),
            });
        };
        if dshape[0] != 1 || dshape[1] != 4 + nc + self.nm {
            return Err(OnnxError::Output {
                model: label.into(),
                output: dname,
                msg: format!("produced {}, expected [1, {}, N]", fmt_shape(dshape.iter().map(|&d| Some(d))), 4 + nc + self.nm),
            });
        }
        if pshape[0] != 1 || pshape[1] != self.nm || pshape[2] == 0 || pshape[3] == 0 {
            return Err(OnnxError::Output {
                model: label.into(),
                output: pname,
                msg: format!("produced {}, expected [1, {}, mh, mw]", fmt_shape(pshape.iter().map(|&d| Some(d))), self.nm),
            });
        }
        let n = dshape[2];
        // `classes` names suite classes; NMS works on the model's own class indices.
        let allowed: Option<Vec<usize>> =
            self.options.classes.as_ref().map(|cs| (0..nc).filter(|&k| self.names[k].is_some_and(|c| cs.contains(&c))).collect());
        let kept = nms(&ddata, n, nc, self.nm, &self.options, allowed.as_deref());
        let (mh, mw) = (pshape[2], pshape[3]);
        let mut out = Vec::with_capacity(kept.len());
        for cand in kept {
            // Dropped by the class map: after NMS, so the kept detections are the model's own.
            let Some(class) = self.names[cand.class] else { continue };
            let Some(lb_mask) = letterbox_mask(&pdata, self.nm, mh, mw, &cand.coeffs, cand.bbox, h, w) else {
                continue;
            };
            let mask = lb.unletterbox_mask(&lb_mask, h, w);
            let bbox = lb.scale_box(cand.bbox);
            out.push(Detection { class, class_index: cand.class, score: cand.score, bbox, mask });
        }
        Ok(out)
    }
}

/// The suite class of each model class (see [`ClassMap`]); the error names every model class
/// that is neither a suite class nor mapped, and map entries the model does not have.
fn map_classes(parsed: &[(usize, String)], map: &ClassMap) -> Result<Vec<Option<Class>>, String> {
    let unknown: Vec<&str> = map.names().filter(|n| !parsed.iter().any(|(_, m)| m == n)).collect();
    if !unknown.is_empty() {
        return Err(format!(
            "the class map names {} but the model's classes are {}",
            unknown.iter().map(|n| format!("`{n}`")).collect::<Vec<_>>().join(", "),
            parsed.iter().map(|(i, n)| format!("{i} `{n}`")).collect::<Vec<_>>().join(", ")
        ));
    }
    let mut out = Vec::with_capacity(parsed.len());
    let mut unmapped = Vec::new();
    for (i, n) in parsed {
        match map.get(n) {
            Some(c) => out.push(c),
            None => match Class::from_name(n) {
                Some(c) => out.push(Some(c)),
                None => {
                    unmapped.push(format!("{i} `{n}`"));
                    out.push(None);
                }
            },
        }
    }
    if !unmapped.is_empty() {
        let suggestion: Vec<String> = parsed
            .iter()
            .filter(|(_, n)| map.get(n).is_none() && Class::from_name(n).is_none())
            .map(|(_, n)| format!("{n}=<class or ->"))
            .collect();
        return Err(format!(
            "class {} not one of the suite's classes ({}); map them with --class-map {}",
            unmapped.join(", ") + if unmapped.len() > 1 { " are" } else { " is" },
            Class::ALL.iter().map(|c| c.name()).collect::<Vec<_>>().join(", "),
            suggestion.join(",")
        ));
    }
    Ok(out)
}

fn imgsz_from_metadata(model: &OnnxModel) -> Result<(usize, usize), OnnxError> {
    let err = |msg: String| OnnxError::Metadata { model: model.label().into(), key: "imgsz".into(), msg };
    let text = model.metadata().get("imgsz").ok_or_else(|| err("input size is dynamic and there is no imgsz metadata".into()))?;
    let nums: Vec<usize> = text
        .trim_matches(|c| c == '[' || c == ']' || c == '(' || c == ')')
        .split(',')
        .map(|s| s.trim().parse::<usize>())
        .collect::<Result<_, _>>()
        .map_err(|_| err(format!("`{text}` is not [h, w]")))?;
    match nums.as_slice() {
        [s] if *s > 0 => Ok((*s, *s)),
        [h, w] if *h > 0 && *w > 0 => Ok((*h, *w)),
        _ => Err(err(format!("`{text}` is not [h, w]"))),
    }
}

/// Python's `round` (half to even), as ultralytics' geometry uses it.
fn py_round(x: f64) -> i64 {
    let r = x.round();
    if (x - x.trunc()).abs() == 0.5 { (2.0 * (x / 2.0).round()) as i64 } else { r as i64 }
}

/// ultralytics' `LetterBox(auto=False, center=True)` geometry for one image.
#[derive(Debug, Clone, Copy)]
struct Letterbox {
    h0: usize,
    w0: usize,
    /// Target size.
    h: usize,
    w: usize,
    /// Resized content size.
    nh: usize,
    nw: usize,
    top: usize,
    left: usize,
}

impl Letterbox {
    fn new(h0: usize, w0: usize, h: usize, w: usize) -> Self {
        let r = (h as f64 / h0 as f64).min(w as f64 / w0 as f64);
        let nw = py_round(w0 as f64 * r).max(1) as usize;
        let nh = py_round(h0 as f64 * r).max(1) as usize;
        let dw = (w as f64 - nw as f64) / 2.0;
        let dh = (h as f64 - nh as f64) / 2.0;
        let top = py_round(dh - 0.1).max(0) as usize;
        let left = py_round(dw - 0.1).max(0) as usize;
        Self { h0, w0, h, w, nh, nw, top, left }
    }

    /// The letterboxed NCHW `f32` tensor (RGB / 255, padding 114).
    fn apply(&self, rgb: &RgbImage) -> Vec<f32> {
        let resized = if (self.nw, self.nh) == (self.w0, self.h0) {
            rgb.as_raw().clone()
        } else {
            resize_linear_u8(rgb.as_raw(), self.w0, self.h0, self.nw, self.nh)
        };
        let plane = self.h * self.w;
        let mut out = vec![114.0 / 255.0; 3 * plane];
        for y in 0..self.nh.min(self.h - self.top) {
            for x in 0..self.nw.min(self.w - self.left) {
                let s = (y * self.nw + x) * 3;
                let d = (y + self.top) * self.w + x + self.left;
                for c in 0..3 {
                    out[c * plane + d] = resized[s + c] as f32 / 255.0;
                }
            }
        }
        out
    }

    /// `scale_boxes`: letterbox xyxy -> original xyxy, clipped.
    fn scale_box(&self, b: [f32; 4]) -> [f32; 4] {
        let gain = (self.h as f64 / self.h0 as f64).min(self.w as f64 / self.w0 as f64);
        let new_h = py_round(self.h0 as f64 * gain).max(1) as f64;
        let new_w = py_round(self.w0 as f64 * gain).max(1) as f64;
        let (gy, gx) = (new_h / self.h0 as f64, new_w / self.w0 as f64);
        let px = py_round((self.w as f64 - new_w) / 2.0 - 0.1) as f64;
        let py = py_round((self.h as f64 - new_h) / 2.0 - 0.1) as f64;
        let f = |v: f32, p: f64, g: f64, hi: usize| (((v as f64 - p) / g) as f32).clamp(0.0, hi as f32);
        [f(b[0], px, gx, self.w0), f(b[1], py, gy, self.h0), f(b[2], px, gx, self.w0), f(b[3], py, gy, self.h0)]
    }

    /// `scale_masks` then `> 0.5`: crops the padding of a letterbox-sized binary mask and resizes
    /// it bilinearly to the original size.
    fn unletterbox_mask(&self, m: &[u8], h: usize, w: usize) -> Mask {
        let (h0, w0) = (self.h0, self.w0);
        if (h, w) == (h0, w0) {
            return Mask::from_raw(w0 as u32, h0 as u32, m.to_vec()).unwrap_or_else(|_| Mask::new(w0 as u32, h0 as u32));
        }
        let gain = (h as f64 / h0 as f64).min(w as f64 / w0 as f64);
        let ch = py_round(h0 as f64 * gain).max(1) as usize;
        let cw = py_round(w0 as f64 * gain).max(1) as usize;
        let pad_w = (w as f64 - cw as f64) / 2.0;
        let pad_h = (h as f64 - ch as f64) / 2.0;
        let top = py_round(pad_h - 0.1).max(0) as usize;
        let left = py_round(pad_w - 0.1).max(0) as usize;
        let ch = ch.min(h - top);
        let cw = cw.min(w - left);
        // Bounding box of the set pixels inside the crop, to limit the work.
        let (mut x_lo, mut x_hi, mut y_lo, mut y_hi) = (usize::MAX, 0usize, usize::MAX, 0usize);
        for y in 0..ch {
            let row = &m[(y + top) * w + left..(y + top) * w + left + cw];
            if let Some(first) = row.iter().position(|&v| v != 0) {
                let last = row.iter().rposition(|&v| v != 0).unwrap_or(first);
                x_lo = x_lo.min(first);
                x_hi = x_hi.max(last);
                y_lo = y_lo.min(y);
                y_hi = y_hi.max(y);
            }
        }
        let mut out = vec![0u8; h0 * w0];
        if x_lo == usize::MAX {
            return Mask::from_raw(w0 as u32, h0 as u32, out).unwrap_or_else(|_| Mask::new(w0 as u32, h0 as u32));
        }
        let xs = Axis::new(cw, w0);
        let ys = Axis::new(ch, h0);
        let (dx0, dx1) = xs.dst_range(x_lo, x_hi);
        let (dy0, dy1) = ys.dst_range(y_lo, y_hi);
        let at = |y: usize, x: usize| m[(y + top) * w + left + x] as f32;
        for dy in dy0..dy1 {
            let (y0, y1, ly) = ys.tap(dy);
            for dx in dx0..dx1 {
                let (x0, x1, lx) = xs.tap(dx);
                let v = (1.0 - ly) * ((1.0 - lx) * at(y0, x0) + lx * at(y0, x1)) + ly * ((1.0 - lx) * at(y1, x0) + lx * at(y1, x1));
                out[dy * w0 + dx] = (v > 0.5) as u8;
            }
        }
        Mask::from_raw(w0 as u32, h0 as u32, out).unwrap_or_else(|_| Mask::new(w0 as u32, h0 as u32))
    }
}

/// PyTorch's bilinear sampling along one axis (`align_corners=False`, output size given).
#[derive(Debug, Clone, Copy)]
struct Axis {
    input: usize,
    output: usize,
    scale: f32,
}

impl Axis {
    fn new(input: usize, output: usize) -> Self {
        Self { input, output, scale: input as f32 / output as f32 }
    }
    /// Source taps `(i0, i1, weight of i1)` of output index `d`.
    #[inline]
    fn tap(&self, d: usize) -> (usize, usize, f32) {
        let src = (self.scale * (d as f32 + 0.5) - 0.5).max(0.0);
        let i0 = (src as usize).min(self.input - 1);
        let i1 = if i0 < self.input - 1 { i0 + 1 } else { i0 };
        (i0, i1, src - i0 as f32)
    }
    /// Output range `[lo, hi)` whose taps can touch source indices `lo_src..=hi_src`.
    fn dst_range(&self, lo_src: usize, hi_src: usize) -> (usize, usize) {
        let lo = (((lo_src as f32 - 1.0 + 0.5) / self.scale - 0.5).floor() as i64 - 1).max(0) as usize;
        let hi = ((((hi_src as f32 + 1.0 + 0.5) / self.scale - 0.5).ceil() as i64 + 2).max(0) as usize).min(self.output);
        (lo.min(self.output), hi)
    }
}

/// A detection after NMS, in letterbox coordinates.
struct Candidate {
    bbox: [f32; 4],
    score: f32,
    class: usize,
    coeffs: Vec<f32>,
}

/// ultralytics' `non_max_suppression` (single image, best class only). `allowed` lists the
/// model class indices to keep (all when `None`); `opts.classes` is not read here.
fn nms(data: &[f32], n: usize, nc: usize, nm: usize, opts: &YoloOptions, allowed: Option<&[usize]>) -> Vec<Candidate> {
    let at = |c: usize, i: usize| data[c * n + i];
    let mut cands: Vec<Candidate> = Vec::new();
    for i in 0..n {
        let (mut best, mut conf) = (0usize, f32::NEG_INFINITY);
        for c in 0..nc {
            let s = at(4 + c, i);
            if s > conf {
                conf = s;
                best = c;
            }
        }
        if !(conf > opts.conf) {
            continue;
        }
        if let Some(a) = allowed
            && !a.contains(&best)
        {
            continue;
        }
        let (cx, cy, w, h) = (at(0, i), at(1, i), at(2, i) / 2.0, at(3, i) / 2.0);
        let coeffs = (0..nm).map(|k| at(4 + nc + k, i)).collect();
        cands.push(Candidate { bbox: [cx - w, cy - h, cx + w, cy + h], score: conf, class: best, coeffs });
    }
    // Stable descending sort by score (torch's argsort is not stable; ties are rare in floats).
    cands.sort_by(|a, b| b.score.total_cmp(&a.score));
    cands.truncate(MAX_NMS);
    let offset = |c: &Candidate| if opts.agnostic { 0.0 } else { c.class as f32 * MAX_WH };
    let boxes: Vec<[f32; 4]> = cands
        .iter()
        .map(|c| {
            let o = offset(c);
            [c.bbox[0] + o, c.bbox[1] + o, c.bbox[2] + o, c.bbox[3] + o]
        })
        .collect();
    let area = |b: &[f32; 4]| (b[2] - b[0]) * (b[3] - b[1]);
    let mut suppressed = vec![false; cands.len()];
    let mut keep = Vec::new();
    for i in 0..cands.len() {
        if suppressed[i] {
            continue;
        }
        keep.push(i);
        if keep.len() >= opts.max_det {
            break;
        }
        let bi = boxes[i];
        let ai = area(&bi);
        for j in i + 1..cands.len() {
            if suppressed[j] {
                continue;
            }
            let bj = boxes[j];
            let iw = (bi[2].min(bj[2]) - bi[0].max(bj[0])).max(0.0);
            let ih = (bi[3].min(bj[3]) - bi[1].max(bj[1])).max(0.0);
            let inter = iw * ih;
            if inter <= 0.0 {
                continue;
            }
            let iou = inter / (ai + area(&bj) - inter);
            if iou > opts.iou {
                suppressed[j] = true;
            }
        }
    }
    let mut slots: Vec<Option<Candidate>> = cands.into_iter().map(Some).collect();
    keep.into_iter().filter_map(|i| slots[i].take()).collect()
}

/// `process_mask(upsample=True)`: the binary letterbox-size mask of one detection, or `None`
/// when it is empty.
#[allow(clippy::too_many_arguments)]
fn letterbox_mask(protos: &[f32], nm: usize, mh: usize, mw: usize, coeffs: &[f32], b: [f32; 4], h: usize, w: usize) -> Option<Vec<u8>> {
    // Columns/rows kept by crop_mask: c >= x1 && c < x2.
    let col0 = b[0].max(0.0).ceil() as usize;
    let col1 = ((b[2].ceil().max(0.0)) as usize).min(w);
    let row0 = b[1].max(0.0).ceil() as usize;
    let row1 = ((b[3].ceil().max(0.0)) as usize).min(h);
    let cols: Vec<usize> = (col0..col1).filter(|&c| (c as f32) >= b[0] && (c as f32) < b[2]).collect();
    let rows: Vec<usize> = (row0..row1).filter(|&r| (r as f32) >= b[1] && (r as f32) < b[3]).collect();
    if cols.is_empty() || rows.is_empty() {
        return None;
    }
    let xs = Axis::new(mw, w);
    let ys = Axis::new(mh, h);
    // Logits only on the proto rows/cols the taps need.
    let (px_lo, px_hi) = (xs.tap(cols[0]).0, xs.tap(*cols.last()?).1);
    let (py_lo, py_hi) = (ys.tap(rows[0]).0, ys.tap(*rows.last()?).1);
    let pw = px_hi - px_lo + 1;
    let mut logits = vec![0f32; (py_hi - py_lo + 1) * pw];
    let plane = mh * mw;
    for (k, &ck) in coeffs.iter().enumerate().take(nm) {
        let p = &protos[k * plane..(k + 1) * plane];
        for y in py_lo..=py_hi {
            let src = &p[y * mw + px_lo..y * mw + px_hi + 1];
            let dst = &mut logits[(y - py_lo) * pw..(y - py_lo + 1) * pw];
            for (d, s) in dst.iter_mut().zip(src) {
                *d += ck * s;
            }
        }
    }
    let at = |y: usize, x: usize| logits[(y - py_lo) * pw + (x - px_lo)];
    let mut out = vec![0u8; h * w];
    let mut any = false;
    let xtaps: Vec<(usize, usize, f32)> = cols.iter().map(|&c| xs.tap(c)).collect();
    for &r in &rows {
        let (y0, y1, ly) = ys.tap(r);
        for (&c, &(x0, x1, lx)) in cols.iter().zip(&xtaps) {
            let v = (1.0 - ly) * ((1.0 - lx) * at(y0, x0) + lx * at(y0, x1)) + ly * ((1.0 - lx) * at(y1, x0) + lx * at(y1, x1));
            if v > 0.0 {
                out[r * w + c] = 1;
                any = true;
            }
        }
    }
    any.then_some(out)
}

/// OpenCV's `cv::resize(..., INTER_LINEAR)` for 8-bit RGB, bit for bit (as in the
/// opencv-python wheels on x86-64; checked by `tools/check_letterbox_resize.py`).
///
/// What makes it exact, following OpenCV's `resize.cpp`:
/// - source coordinate `fx = (float)((dx + 0.5) * scale - 0.5)` with `scale = 1 / (dw / sw)` in
///   double, `sx = floor(fx)`; edge columns clamped with `fx = 0`, edge rows clipped with their
///   weights kept (both taps on the edge row);
/// - the two weights are rounded separately, `cvRound((1 - fx) * 2048)` and `cvRound(fx * 2048)`
///   (11-bit fixed point, `INTER_RESIZE_COEF_BITS`, round half to even);
/// - the horizontal pass is exact in `i32`; the vertical pass is OpenCV's SIMD kernel
///   (`VResizeLinearVec_32s8u`, 128-bit lanes):
///   `((((S0 >> 4) * b0) >> 16) + (((S1 >> 4) * b1) >> 16) + 2) >> 2` on 16-bit lanes, and only the last 0..=7 values of a row take the scalar
///   `(S0 b0 + S1 b1 + 2^21) >> 22`. The two round differently, which is the +-1 the old version
///   (scalar everywhere) showed on 8-10 % of values at non-integer scales.
/// - an exact 2x downscale in both axes is OpenCV's `INTER_AREA` fast path, which gives the
///   same values as this kernel (`(a + b + c + d + 2) >> 2`).
pub fn resize_linear_u8(src: &[u8], sw: usize, sh: usize, dw: usize, dh: usize) -> Vec<u8> {
    const BITS: i32 = 11;
    const ONE: f32 = (1 << BITS) as f32;
    // Columns: an edge tap is clamped with its weight (fx = 0). Rows: only the row indices are
    // clipped, the weights stay those of the unclamped fy (OpenCV's ResizeGeneric_Invoker), which
    // matters because the vertical kernel truncates each product.
    let taps = |s: usize, d: usize, rows: bool| -> Vec<(usize, usize, i32, i32)> {
        let scale = 1.0 / (d as f64 / s as f64);
        let last = s as i64 - 1;
        (0..d)
            .map(|i| {
                let f = ((i as f64 + 0.5) * scale - 0.5) as f32;
                let mut x = f.floor() as i64;
                let mut frac = f - x as f32;
                let (x0, x1) = if rows {
                    (x.clamp(0, last) as usize, (x + 1).clamp(0, last) as usize)
                } else {
                    if x < 0 {
                        x = 0;
                        frac = 0.0;
                    }
                    if x >= last {
                        x = last;
                        frac = 0.0;
                    }
                    (x as usize, (x as usize + 1).min(s - 1))
                };
                let a0 = ((1.0f32 - frac) * ONE).round_ties_even() as i32;
                let a1 = (frac * ONE).round_ties_even() as i32;
                (x0, x1, a0, a1)
            })
            .collect()
    };
    let xt = taps(sw, dw, false);
    let yt = taps(sh, dh, true);
    // Horizontal pass per source row on demand (rows are reused between neighbouring dst rows).
    let hrow = |y: usize| -> Vec<i32> {
        let row = &src[y * sw * 3..(y + 1) * sw * 3];
        let mut out = vec![0i32; dw * 3];
        for (i, &(x0, x1, a0, a1)) in xt.iter().enumerate() {
            for c in 0..3 {
                out[i * 3 + c] = row[x0 * 3 + c] as i32 * a0 + row[x1 * 3 + c] as i32 * a1;
            }
        }
        out
    };
    let width = dw * 3;
    let simd_end = simd_prefix(width);
    let mut dst = vec![0u8; width * dh];
    let mut cache: Option<(usize, Vec<i32>, usize, Vec<i32>)> = None;
    for (j, &(y0, y1, b0, b1)) in yt.iter().enumerate() {
        let (r0, r1) = match cache.take() {
            Some((c0, v0, c1, v1)) if c0 == y0 && c1 == y1 => (v0, v1),
            Some((_, _, c1, v1)) if c1 == y0 => {
                let r1 = hrow(y1);
                (v1, r1)
            }
            _ => (hrow(y0), hrow(y1)),
        };
        let out = &mut dst[j * width..(j + 1) * width];
        let (b0s, b1s) = (b0 as i16 as i32, b1 as i16 as i32);
        for k in 0..simd_end {
            // 16-bit lanes: pack with saturation, high half of the product, saturating add.
            let s0 = (r0[k] >> 4).clamp(i16::MIN as i32, i16::MAX as i32);
            let s1 = (r1[k] >> 4).clamp(i16::MIN as i32, i16::MAX as i32);
            let sum = (((s0 * b0s) >> 16) + ((s1 * b1s) >> 16)).clamp(i16::MIN as i32, i16::MAX as i32);
            out[k] = ((sum + 2) >> 2).clamp(0, 255) as u8;
        }
        for k in simd_end..width {
            let v = (r0[k] as i64 * b0 as i64 + r1[k] as i64 * b1 as i64 + (1i64 << (2 * BITS - 1))) >> (2 * BITS);
            out[k] = v.clamp(0, 255) as u8;
        }
        cache = Some((y0, r0, y1, r1));
    }
    dst
}

/// How many values of a `width`-value row OpenCV's 128-bit vertical kernel writes: 16 at a time
/// while `x <= width - 16`, then 8 at a time while `x <= width - 8`; the scalar code does the rest
/// (measured against opencv-python: the last 8 values of a 1080-value row are vector ones).
fn simd_prefix(width: usize) -> usize {
    let mut x = 0;
    while x + 16 <= width {
        x += 16;
    }
    while x + 8 <= width {
        x += 8;
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn class_map_relabels_drops_and_names_what_is_unmapped() {
        let parsed = parse_names("{0: 'cordon', 1: 'trunk', 2: 'grass', 3: 'post'}").expect("names");
        let e = map_classes(&parsed, &ClassMap::default()).unwrap_err();
        assert!(e.contains("0 `cordon`") && e.contains("2 `grass`") && e.contains("3 `post`") && !e.contains("1 `trunk`"), "{e}");
        assert!(e.contains("--class-map cordon=<class or ->,grass=<class or ->,post=<class or ->"), "{e}");
        let map = ClassMap::parse("cordon = trunk, grass=-,post=pole").expect("map");
        assert_eq!(map_classes(&parsed, &map).expect("mapped"), vec![Some(Class::Trunk), Some(Class::Trunk), None, Some(Class::Pole)]);
        assert_eq!(map.to_text(), "cordon=trunk,grass=-,post=pole");
        let e = map_classes(&parsed, &ClassMap::parse("cordon=trunk,grass=-,post=pole,wire=pipe").expect("map")).unwrap_err();
        assert!(e.contains("`wire`"), "{e}");
        assert!(ClassMap::parse("cordon=tree").unwrap_err().contains("`tree` is not a suite class"));
        assert!(ClassMap::parse("cordon").is_err());
        assert!(ClassMap::parse("a=trunk,a=pole").is_err());
        assert!(ClassMap::parse("").expect("empty").is_empty());
    }

    #[test]
    fn names_parse_python_dicts() {
        let n = parse_names("{0: 'building', 1: \"pipe\", 2: 'pole'}").unwrap();
        assert_eq!(n, vec![(0, "building".into()), (1, "pipe".into()), (2, "pole".into())]);
        assert!(parse_names("{0: 'a', 2: 'b'}").unwrap_err().contains("1 is missing"));
        assert!(parse_names("[a, b]").is_err());
    }

    #[test]
    fn python_rounding_is_half_even() {
        assert_eq!(py_round(2.5), 2);
        assert_eq!(py_round(3.5), 4);
        assert_eq!(py_round(-0.5), 0);
        assert_eq!(py_round(1.4), 1);
        assert_eq!(py_round(1.6), 2);
    }

    #[test]
    fn letterbox_geometry_matches_ultralytics() {
        // 640x360 into 640x640: r = 1, pad 140 top and bottom.
        let lb = Letterbox::new(360, 640, 640, 640);
        assert_eq!((lb.nw, lb.nh, lb.top, lb.left), (640, 360, 140, 0));
        // 1280x720 into 320x320: r = 0.25, 320x180, dh = 70.
        let lb = Letterbox::new(720, 1280, 320, 320);
        assert_eq!((lb.nw, lb.nh, lb.top, lb.left), (320, 180, 70, 0));
        // odd padding: 100x51 into 64x64: r = 0.64, 64x33 (32.64 -> 33), dh = 15.5 -> top 15.
        let lb = Letterbox::new(51, 100, 64, 64);
        assert_eq!((lb.nw, lb.nh, lb.top), (64, 33, 15));
        let b = lb.scale_box([0.0, 15.0, 64.0, 48.0]);
        assert!(
            (b[0] - 0.0).abs() < 1e-4 && (b[1] - 0.0).abs() < 1e-4 && (b[2] - 100.0).abs() < 1e-3 && (b[3] - 51.0).abs() < 1e-3,
            "{b:?}"
        );
    }

    #[test]
    fn halving_resize_averages_2x2_blocks() {
        let src: Vec<u8> = (0..4 * 2 * 3).map(|v| (v * 10) as u8).collect();
        let d = resize_linear_u8(&src, 4, 2, 2, 1);
        // dst (0,0) channel 0 = mean of src pixels (0,0),(1,0),(0,1),(1,1) channel 0 = (0+30+120+150)/4 = 75.
        assert_eq!(d[0], 75);
        assert_eq!(u32::from(d[3]), (60 + 90 + 180 + 210) / 4);
    }

    #[test]
    fn nms_is_class_aware_and_greedy() {
        // 3 anchors, nc = 2, nm = 0: two overlapping boxes of class 0, one overlapping of class 1.
        let n = 3;
        let cols = [[50.0, 50.0, 20.0, 20.0, 0.9, 0.1], [51.0, 50.0, 20.0, 20.0, 0.8, 0.1], [50.0, 50.0, 20.0, 20.0, 0.1, 0.7]];
        let mut data = vec![0f32; 6 * n];
        for (i, c) in cols.iter().enumerate() {
            for (k, v) in c.iter().enumerate() {
                data[k * n + i] = *v;
            }
        }
        let kept = nms(&data, n, 2, 0, &YoloOptions::default(), None);
        let got: Vec<(usize, f32)> = kept.iter().map(|c| (c.class, c.score)).collect();
        assert_eq!(got, vec![(0, 0.9), (1, 0.7)]);
        let agnostic = nms(&data, n, 2, 0, &YoloOptions { agnostic: true, ..Default::default() }, None);
        assert_eq!(agnostic.len(), 1);
        let strict = nms(&data, n, 2, 0, &YoloOptions { conf: 0.75, ..Default::default() }, None);
        assert_eq!(strict.len(), 1);
    }
}
