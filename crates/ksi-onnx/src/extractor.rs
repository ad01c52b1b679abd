//! Learned keypoint extractors from ONNX: SuperPoint-style and ALIKED/DISK as exported for
//! LightGlue.
//!
//! Takes an RGB or grayscale image; gives [`Features`]: keypoints in the input image's pixels
//! (OpenCV pixel-centre convention, also when the model runs on a resized copy) and an N x D
//! matrix of L2-normalised float descriptors, strongest keypoints first.
//!
//! Three output layouts are recognised from the model's declared outputs (the input is one
//! `[1, 1 | 3, H, W]` image, values `0..1`, grayscale `0.299 R + 0.587 G + 0.114 B`):
//! - [`Layout::Sparse`] (LightGlue-ONNX exports of SuperPoint, ALIKED, DISK): `keypoints`
//!   `[1, N, 2]` (x, y pixels of the model input), `scores` `[1, N]`, `descriptors` `[1, N, D]`;
//!   the model did its own NMS, this crate applies the threshold, border and top-k options;
//! - [`Layout::SuperPointHeads`] (the original SuperPoint network): `semi` `[1, 65, H/8, W/8]`
//!   cell logits with a dustbin and `desc` `[1, D, H/8, W/8]`: softmax, depth-to-space, NMS,
//!   threshold, borders, top-k, then descriptors sampled bilinearly as SuperPoint does
//!   (`grid_sample(align_corners=True)` on `(p - s/2 + 0.5) / (W s - s/2 - 0.5)`);
//! - [`Layout::DenseMaps`] (raw ALIKED / DISK networks, as `tools/export_features_onnx.py`
//!   writes them): a score map `[1, 1, H, W]` (probabilities or logits) and a descriptor map
//!   `[1, D, H / s, W / s]`, handled like the SuperPoint heads after the softmax step; or, when
//!   the model names a descriptor head (ALIKED's SDDH), a feature map that a second model turns
//!   into descriptors at the detected keypoints (`feature_map [1, D, H, W]`, `keypoints [1, N, 2]`
//!   in pixels -> `descriptors [1, N, D]`).
//!
//! NMS keeps a pixel when it is the maximum of its `(2 r + 1)^2` window (SuperPoint's
//! `max_pool == scores` test). Models exported by our script carry `ksi.*` metadata that picks
//! ALIKED's detection instead ([`Detector::Dkd`], see [`crate::dense`]), the input padding of the
//! network, the descriptor head file and the reference code's default options
//! ([`OnnxExtractor::model_options`]). Hand-written: these are a few array loops around the model run.
//!
//! Metadata keys read (all optional): `ksi.detector` (`window` | `dkd` | `strict`), `ksi.pad_multiple`,
//! `ksi.pad_mode` (`zeros` | `replicate`), `ksi.pad_anchor` (`end` | `centre`),
//! `ksi.descriptor_head` (file name beside the model), and the option defaults
//! `ksi.max_keypoints`, `ksi.nms_radius`, `ksi.detection_threshold`, `ksi.remove_borders`.

use std::path::Path;

use image::{GrayImage, RgbImage};
use ksi_features::{Features, Keypoint};

pub use crate::dense::{Detector, Padding};
use crate::{OnnxError, OnnxModel, dense, fmt_shape};

/// Which output layout a model has.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// keypoints `[1, N, 2]`, scores `[1, N]`, descriptors `[1, N, D]`.
    Sparse,
    /// SuperPoint cell logits `[1, 65, Hc, Wc]` and coarse descriptors `[1, D, Hc, Wc]`.
    SuperPointHeads,
    /// score map `[1, 1, H, W]` and descriptor map `[1, D, H / s, W / s]`.
    DenseMaps,
}

/// Extraction options.
#[derive(Debug, Clone, PartialEq)]
pub struct ExtractorOptions {
    /// Keep at most this many keypoints, strongest first (0 = all). Default 2048.
    pub max_keypoints: usize,
    /// NMS radius in model-input pixels (dense layouts; 0 = no NMS). Default 4.
    pub nms_radius: usize,
    /// Drop keypoints whose score is below this. Default 0.005 (SuperPoint's).
    pub detection_threshold: f32,
    /// Drop keypoints closer than this to the border of the model input, pixels. Default 4.
    pub remove_borders: usize,
    /// Shrink the image so its longest side is at most this before running the model (0 = keep
    /// the size). Ignored when the model's input size is fixed (the image is resized to it).
    pub resize_max_side: u32,
}

impl Default for ExtractorOptions {
    fn default() -> Self {
        Self { max_keypoints: 2048, nms_radius: 4, detection_threshold: 0.005, remove_borders: 4, resize_max_side: 0 }
    }
}

/// A learned extractor.
#[derive(Debug)]
pub struct OnnxExtractor {
    model: OnnxModel,
    input: String,
    channels: usize,
    fixed: Option<(usize, usize)>,
    layout: Layout,
    /// Output names: (keypoints or score map, scores (sparse only), descriptors).
    names: (String, Option<String>, String),
    dim: usize,
    detector: Detector,
    padding: Option<Padding>,
    /// File name of the descriptor head the model's metadata asks for.
    head_name: Option<String>,
    head: Option<DescriptorHead>,
    model_options: ExtractorOptions,
    /// Options used by [`extract`](Self::extract).
    pub options: ExtractorOptions,
}

/// A keypoint-conditioned descriptor network (ALIKED's SDDH) run after detection.
#[derive(Debug)]
struct DescriptorHead {
    model: OnnxModel,
    map_input: String,
    keypoints_input: String,
    output: String,
}

fn meta_parse<T: std::str::FromStr>(model: &OnnxModel, key: &str) -> Result<Option<T>, OnnxError>
where
    T::Err: std::fmt::Display,
{
    model
        .metadata()
        .get(key)
        .map(|v| {
            v.trim().parse::<T>().map_err(|e| OnnxError::Metadata {
                model: model.label().into(),
                key: key.into(),
                msg: format!("`{v}`: {e}"),
            })
        })
        .transpose()
}

impl OnnxExtractor {
    /// Loads an extractor model (and the descriptor head its metadata names, from the same folder).
    pub fn load(path: &Path, options: ExtractorOptions) -> Result<Self, OnnxError> {
        let ex = Self::from_model(OnnxModel::load(path)?, options)?;
        match ex.head_name.clone() {
            Some(name) => {
                let head_path = path.parent().unwrap_or(Path::new(".")).join(&name);
                let head = OnnxModel::load(&head_path).map_err(|e| OnnxError::Metadata {
                    model: path.display().to_string(),
                    key: "ksi.descriptor_head".into(),
                    msg: format!("names {name}: {e}"),
                })?;
                ex.with_head(head)
            }
            None => Ok(ex),
        }
    }

    /// Loads a model with the options its metadata recommends ([`model_options`](Self::model_options)).
    pub fn load_recommended(path: &Path) -> Result<Self, OnnxError> {
        let mut ex = Self::load(path, ExtractorOptions::default())?;
        ex.options = ex.model_options.clone();
        Ok(ex)
    }

    /// The reference implementation's options as the exporter wrote them in `ksi.*` metadata
    /// (ALIKED: threshold 0.2, NMS radius 2, border 2; DISK: threshold 0, window 5, no border),
    /// [`ExtractorOptions::default`] for what the metadata does not say.
    pub fn model_options(&self) -> &ExtractorOptions {
        &self.model_options
    }

    /// How keypoints are picked from the score map ([`Detector::Window`] unless the metadata says `dkd`).
    pub fn detector(&self) -> Detector {
        self.detector
    }

    /// Input padding the network needs (from metadata), if any.
    pub fn padding(&self) -> Option<Padding> {
        self.padding
    }

    /// Whether descriptors come from a separate head model (ALIKED), and whether it is loaded.
    pub fn descriptor_head(&self) -> (Option<&str>, bool) {
        (self.head_name.as_deref(), self.head.is_some())
    }

    /// Attaches the descriptor head: inputs a 4-D feature map `[1, D, H, W]` and keypoints
    /// `[1, N, 2]` (x, y pixels of the feature map), output descriptors `[1, N, D']`.
    pub fn with_head(mut self, head: OnnxModel) -> Result<Self, OnnxError> {
        let label = head.label().to_string();
        let map = head.inputs().iter().find(|t| t.shape.len() == 4);
        let kp = head.inputs().iter().find(|t| t.shape.len() == 3 && t.shape[2] == Some(2));
        let (Some(map), Some(kp), [out]) = (map, kp, head.outputs()) else {
            return Err(OnnxError::Output {
                model: label,
                output: "*".into(),
                msg: "a descriptor head has inputs feature_map [1, D, H, W] and keypoints [1, N, 2] and one output [1, N, D]".into(),
            });
        };
        if head.inputs().len() != 2 || out.shape.len() != 3 {
            return Err(OnnxError::Output {
                model: label,
                output: out.name.clone(),
                msg: format!("expected 2 inputs and descriptors [1, N, D], got {} inputs and {}", head.inputs().len(), out.shape_string()),
            });
        }
        if let (Some(c), Some(d)) = (map.shape[1], Some(self.dim)) {
            // The map the head reads is the dense model's descriptor/feature map.
            if c != d {
                return Err(OnnxError::InputShape {
                    model: label,
                    input: map.name.clone(),
                    expected: format!("[1, {d}, H, W] (the extractor's feature map)"),
                    got: map.shape_string(),
                });
            }
        }
        let Some(dim) = out.shape[2].filter(|&d| d > 0) else {
            return Err(OnnxError::Output {
                model: label,
                output: out.name.clone(),
                msg: "descriptor dimension must be fixed and > 0".into(),
            });
        };
        self.head =
            Some(DescriptorHead { map_input: map.name.clone(), keypoints_input: kp.name.clone(), output: out.name.clone(), model: head });
        self.dim = dim;
        Ok(self)
    }

    /// Wraps a loaded model, recognising its layout.
    pub fn from_model(model: OnnxModel, options: ExtractorOptions) -> Result<Self, OnnxError> {
        let label = model.label().to_string();
        let [inp] = model.inputs() else {
            return Err(OnnxError::Input {
                model: label,
                input: "*".into(),
                msg: format!("an extractor has one image input, this model has {}", model.inputs().len()),
            });
        };
        let (channels, fixed) = match inp.shape.as_slice() {
            [b, Some(c @ (1 | 3)), h, w] if b.is_none_or(|b| b == 1) => (*c, h.zip(*w).filter(|(h, w)| *h > 0 && *w > 0)),
            _ => {
                return Err(OnnxError::InputShape {
                    model: label,
                    input: inp.name.clone(),
                    expected: "[1, 1 or 3, H, W]".into(),
                    got: inp.shape_string(),
                });
            }
        };
        let input = inp.name.clone();
        let outs = model.outputs();
        let bad = |msg: String| OnnxError::Output { model: label.clone(), output: "*".into(), msg };
        let described = outs.iter().map(|o| format!("{} {}", o.name, o.shape_string())).collect::<Vec<_>>().join(", ");
        let (layout, names, dim) = if outs.len() == 3 {
            let find = |pred: &dyn Fn(&crate::TensorInfo) -> bool| outs.iter().find(|o| pred(o));
            let kp = find(&|o| o.shape.len() == 3 && o.shape[2] == Some(2) && !o.name.contains("desc"));
            let sc = find(&|o| o.shape.len() == 2);
            let de = find(&|o| o.shape.len() == 3 && Some(o) != kp && o.shape[2].is_some_and(|d| d > 2 || o.name.contains("desc")));
            match (kp, sc, de) {
                (Some(k), Some(s), Some(d)) => {
                    (Layout::Sparse, (k.name.clone(), Some(s.name.clone()), d.name.clone()), d.shape[2].unwrap_or(0))
                }
                _ => {
                    return Err(bad(format!("3 outputs but not keypoints [1, N, 2], scores [1, N], descriptors [1, N, D]: {described}")));
                }
            }
        } else if outs.len() == 2 && outs.iter().all(|o| o.shape.len() == 4) {
            let heads = outs.iter().position(|o| o.shape[1] == Some(65));
            let map = outs.iter().position(|o| o.shape[1] == Some(1));
            match (heads, map) {
                (Some(i), _) => {
                    let d = &outs[1 - i];
                    (Layout::SuperPointHeads, (outs[i].name.clone(), None, d.name.clone()), d.shape[1].unwrap_or(0))
                }
                (None, Some(i)) => {
                    let d = &outs[1 - i];
                    (Layout::DenseMaps, (outs[i].name.clone(), None, d.name.clone()), d.shape[1].unwrap_or(0))
                }
                _ => {
                    return Err(bad(format!(
                        "2 maps but neither is [1, 65, Hc, Wc] cell logits nor a [1, 1, H, W] score map: {described}"
                    )));
                }
            }
        } else {
            return Err(bad(format!(
                "not an extractor layout (sparse keypoints/scores/descriptors, SuperPoint heads, or score + descriptor maps): {described}"
            )));
        };
        if dim == 0 {
            return Err(OnnxError::Output { model: label, output: names.2, msg: "descriptor dimension must be fixed and > 0".into() });
        }
        let meta_err = |key: &str, msg: String| OnnxError::Metadata { model: label.clone(), key: key.into(), msg };
        let detector = match model.metadata().get("ksi.detector").map(String::as_str) {
            None | Some("window") => Detector::Window,
            Some("dkd") => Detector::Dkd,
            Some("strict") => Detector::Strict,
            Some(other) => return Err(meta_err("ksi.detector", format!("`{other}` is not `window`, `dkd` or `strict`"))),
        };
        let padding = match meta_parse::<usize>(&model, "ksi.pad_multiple")? {
            None | Some(0 | 1) => None,
            Some(multiple) => {
                let replicate = match model.metadata().get("ksi.pad_mode").map(String::as_str) {
                    None | Some("zeros") => false,
                    Some("replicate") => true,
                    Some(other) => return Err(meta_err("ksi.pad_mode", format!("`{other}` is neither `zeros` nor `replicate`"))),
                };
                let centred = match model.metadata().get("ksi.pad_anchor").map(String::as_str) {
                    None | Some("end") => false,
                    Some("centre") => true,
                    Some(other) => return Err(meta_err("ksi.pad_anchor", format!("`{other}` is neither `end` nor `centre`"))),
                };
                Some(Padding { multiple, replicate, centred })
            }
        };
        if (detector != Detector::Window || padding.is_some()) && layout != Layout::DenseMaps {
            return Err(meta_err(
                "ksi.detector",
                format!("detector and padding metadata need the dense-map layout, the model is {layout:?}"),
            ));
        }
        let head_name = model.metadata().get("ksi.descriptor_head").cloned();
        let d = ExtractorOptions::default();
        let model_options = ExtractorOptions {
            max_keypoints: meta_parse(&model, "ksi.max_keypoints")?.unwrap_or(d.max_keypoints),
            nms_radius: meta_parse(&model, "ksi.nms_radius")?.unwrap_or(d.nms_radius),
            detection_threshold: meta_parse(&model, "ksi.detection_threshold")?.unwrap_or(d.detection_threshold),
            remove_borders: meta_parse(&model, "ksi.remove_borders")?.unwrap_or(d.remove_borders),
            resize_max_side: meta_parse(&model, "ksi.resize_max_side")?.unwrap_or(d.resize_max_side),
        };
        Ok(Self { model, input, channels, fixed, layout, names, dim, detector, padding, head_name, head: None, model_options, options })
    }

    /// Sets the options.
    pub fn with_options(mut self, options: ExtractorOptions) -> Self {
        self.options = options;
        self
    }

    /// The recognised layout.
    pub fn layout(&self) -> Layout {
        self.layout
    }

    /// Descriptor dimension D.
    pub fn descriptor_dim(&self) -> usize {
        self.dim
    }

    /// The underlying model.
    pub fn model(&self) -> &OnnxModel {
        &self.model
    }

    /// Extracts from an RGB image.
    pub fn extract(&self, rgb: &RgbImage) -> Result<Features, OnnxError> {
        let (w, h) = rgb.dimensions();
        check_size(w, h)?;
        let planes: Vec<Vec<f32>> = if self.channels == 3 {
            (0..3).map(|c| rgb.pixels().map(|p| p.0[c] as f32 / 255.0).collect()).collect()
        } else {
            vec![rgb.pixels().map(|p| (0.299 * p.0[0] as f32 + 0.587 * p.0[1] as f32 + 0.114 * p.0[2] as f32) / 255.0).collect()]
        };
        self.run(planes, w as usize, h as usize)
    }

    /// Extracts from a grayscale image (replicated to three channels for RGB models).
    pub fn extract_gray(&self, gray: &GrayImage) -> Result<Features, OnnxError> {
        let (w, h) = gray.dimensions();
        check_size(w, h)?;
        let plane: Vec<f32> = gray.as_raw().iter().map(|&v| v as f32 / 255.0).collect();
        let planes = vec![plane; self.channels];
        self.run(planes, w as usize, h as usize)
    }

    fn work_size(&self, w: usize, h: usize) -> (usize, usize) {
        if let Some((fh, fw)) = self.fixed {
            return (fw, fh);
        }
        let mult = if self.layout == Layout::SuperPointHeads { 8 } else { 1 };
        let (mut ww, mut wh) = (w, h);
        let max_side = self.options.resize_max_side as usize;
        if max_side > 0 && w.max(h) > max_side {
            let s = max_side as f64 / w.max(h) as f64;
            ww = ((w as f64 * s).round() as usize).max(1);
            wh = ((h as f64 * s).round() as usize).max(1);
        }
        ((ww / mult * mult).max(mult), (wh / mult * mult).max(mult))
    }

    fn run(&self, planes: Vec<Vec<f32>>, w: usize, h: usize) -> Result<Features, OnnxError> {
        let (ww, wh) = self.work_size(w, h);
        if self.head_name.is_some() && self.head.is_none() {
            return Err(OnnxError::Metadata {
                model: self.model.label().into(),
                key: "ksi.descriptor_head".into(),
                msg: "the model needs its descriptor head: load it with OnnxExtractor::load or attach it with with_head".into(),
            });
        }
        let (pw, ph, ox, oy) = self.padding.map_or((ww, wh, 0, 0), |p| p.layout(ww, wh));
        let mut tensor = Vec::with_capacity(planes.len() * pw * ph);
        for p in &planes {
            let p = if (ww, wh) == (w, h) { std::borrow::Cow::Borrowed(p) } else { std::borrow::Cow::Owned(resize_plane(p, w, h, ww, wh)) };
            match self.padding {
                Some(pad) => tensor.extend(pad.pad(&p, ww, wh)),
                None => tensor.extend_from_slice(&p),
            }
        }
        let mut outs = self.model.run_named(&[(&self.input, &[1, self.channels, ph, pw], &tensor)])?;
        let label = self.model.label();
        if (pw, ph) != (ww, wh) {
            // The reference networks crop their maps back to the unpadded size.
            for (shape, data) in outs.values_mut() {
                if shape.len() == 4 && shape[2] == ph && shape[3] == pw {
                    *data = dense::crop(data, shape[1], pw, ph, (ww, wh, ox, oy));
                    (shape[2], shape[3]) = (wh, ww);
                } else if shape.len() == 4 {
                    return Err(OnnxError::Output {
                        model: label.into(),
                        output: "*".into(),
                        msg: format!(
                            "padded input {pw}x{ph} but a map of {}: padding needs full-resolution maps",
                            fmt_shape(shape.iter().map(|&d| Some(d)))
                        ),
                    });
                }
            }
        }
        let get = |name: &str| {
            outs.get(name).ok_or_else(|| OnnxError::Output { model: label.into(), output: name.into(), msg: "not produced".into() })
        };
        let (sx, sy) = (w as f32 / ww as f32, h as f32 / wh as f32);
        let opts = &self.options;
        // (x, y, score) in model-input pixels, plus descriptors once sampled.
        let (points, desc): (Vec<(f32, f32, f32)>, Vec<f32>) = match self.layout {
            Layout::Sparse => {
                let (ks, kd) = get(&self.names.0)?;
                let (ss, sd) = get(self.names.1.as_deref().unwrap_or_default())?;
                let (ds, dd) = get(&self.names.2)?;
                let n = ks.get(1).copied().unwrap_or(0);
                if ks.len() != 3 || ks[2] != 2 || ss.iter().product::<usize>() != n || ds.len() != 3 || ds[1] != n || ds[2] != self.dim {
                    return Err(OnnxError::Output {
                        model: label.into(),
                        output: self.names.2.clone(),
                        msg: format!(
                            "inconsistent sparse outputs: keypoints {}, scores {}, descriptors {} (expected [1, N, 2], [1, N], [1, N, {}])",
                            fmt_shape(ks.iter().map(|&d| Some(d))),
                            fmt_shape(ss.iter().map(|&d| Some(d))),
                            fmt_shape(ds.iter().map(|&d| Some(d))),
                            self.dim
                        ),
                    });
                }
                let b = opts.remove_borders as f32;
                let mut idx: Vec<usize> = (0..n)
                    .filter(|&i| {
                        let (x, y) = (kd[2 * i], kd[2 * i + 1]);
                        sd[i] >= opts.detection_threshold && x >= b && y >= b && x < ww as f32 - b && y < wh as f32 - b
                    })
                    .collect();
                idx.sort_by(|&a, &c| sd[c].total_cmp(&sd[a]));
                if opts.max_keypoints > 0 {
                    idx.truncate(opts.max_keypoints);
                }
                let pts = idx.iter().map(|&i| (kd[2 * i], kd[2 * i + 1], sd[i])).collect();
                let mut d = Vec::with_capacity(idx.len() * self.dim);
                for &i in &idx {
                    d.extend_from_slice(&dd[i * self.dim..(i + 1) * self.dim]);
                }
                (pts, d)
            }
            Layout::SuperPointHeads | Layout::DenseMaps => {
                let (hs, hd) = get(&self.names.0)?;
                let (ds, dd) = get(&self.names.2)?;
                let heat = match self.layout {
                    Layout::SuperPointHeads => {
                        if hs.len() != 4 || hs[1] != 65 || hs[2] * 8 != wh || hs[3] * 8 != ww {
                            return Err(OnnxError::Output {
                                model: label.into(),
                                output: self.names.0.clone(),
                                msg: format!(
                                    "produced {}, expected [1, 65, {}, {}]",
                                    fmt_shape(hs.iter().map(|&d| Some(d))),
                                    wh / 8,
                                    ww / 8
                                ),
                            });
                        }
                        superpoint_heatmap(hd, hs[2], hs[3])
                    }
                    _ => {
                        if hs.len() != 4 || hs[1] != 1 || hs[2] != wh || hs[3] != ww {
                            return Err(OnnxError::Output {
                                model: label.into(),
                                output: self.names.0.clone(),
                                msg: format!("produced {}, expected [1, 1, {wh}, {ww}]", fmt_shape(hs.iter().map(|&d| Some(d)))),
                            });
                        }
                        hd.clone()
                    }
                };
                let map_dim = if self.head.is_some() { ds[1] } else { self.dim };
                if ds.len() != 4
                    || ds[1] != map_dim
                    || ds[2] == 0
                    || ds[3] == 0
                    || wh % ds[2] != 0
                    || ww % ds[3] != 0
                    || wh / ds[2] != ww / ds[3]
                {
                    return Err(OnnxError::Output {
                        model: label.into(),
                        output: self.names.2.clone(),
                        msg: format!(
                            "produced {}, expected [1, {}, H / s, W / s] for a {ww}x{wh} input",
                            fmt_shape(ds.iter().map(|&d| Some(d))),
                            self.dim
                        ),
                    });
                }
                let pts = match self.detector {
                    Detector::Window => detect(&heat, ww, wh, opts),
                    Detector::Strict => dense::strict(&heat, ww, wh, opts),
                    Detector::Dkd => {
                        let mut p = dense::dkd(&heat, ww, wh, opts);
                        p.sort_by(|a, c| c.2.total_cmp(&a.2));
                        p
                    }
                };
                let d = match &self.head {
                    Some(head) => self.run_head(head, dd, ds, &pts)?,
                    None => sample_descriptors(dd, self.dim, ds[2], ds[3], wh / ds[2], &pts),
                };
                (pts, d)
            }
        };
        let mut descriptors = desc;
        for row in descriptors.chunks_mut(self.dim) {
            let n = row.iter().map(|v| v * v).sum::<f32>().sqrt();
            if n > 0.0 {
                row.iter_mut().for_each(|v| *v /= n);
            }
        }
        let size = (2 * opts.nms_radius + 1) as f32 * sx.max(sy);
        let keypoints = points
            .iter()
            .map(|&(x, y, s)| Keypoint { x: (x + 0.5) * sx - 0.5, y: (y + 0.5) * sy - 0.5, size, angle: 0.0, response: s })
            .collect();
        Ok(Features { keypoints, descriptors, dim: self.dim })
    }
}

impl OnnxExtractor {
    /// Runs the descriptor head on the (cropped) feature map at the keypoints.
    fn run_head(&self, head: &DescriptorHead, map: &[f32], shape: &[usize], pts: &[(f32, f32, f32)]) -> Result<Vec<f32>, OnnxError> {
        if pts.is_empty() {
            return Ok(Vec::new());
        }
        let kp: Vec<f32> = pts.iter().flat_map(|&(x, y, _)| [x, y]).collect();
        let outs = head.model.run_named(&[(&head.map_input, shape, map), (&head.keypoints_input, &[1, pts.len(), 2], &kp)])?;
        let (ds, dd) = outs.get(&head.output).ok_or_else(|| OnnxError::Output {
            model: head.model.label().into(),
            output: head.output.clone(),
            msg: "not produced".into(),
        })?;
        if ds.as_slice() != [1, pts.len(), self.dim] {
            return Err(OnnxError::Output {
                model: head.model.label().into(),
                output: head.output.clone(),
                msg: format!("produced {}, expected [1, {}, {}]", fmt_shape(ds.iter().map(|&d| Some(d))), pts.len(), self.dim),
            });
        }
        Ok(dd.clone())
    }
}

fn check_size(w: u32, h: u32) -> Result<(), OnnxError> {
    if w < 8 || h < 8 {
        return Err(OnnxError::Invalid { what: "image".into(), msg: format!("{w}x{h}: learned extractors need at least 8x8 pixels") });
    }
    Ok(())
}

/// Bilinear (half-pixel centres) resize of one `f32` plane.
fn resize_plane(p: &[f32], w: usize, h: usize, nw: usize, nh: usize) -> Vec<f32> {
    // Area-averaging would alias less when shrinking a lot, but SuperPoint-style pipelines
    // (hloc, LightGlue) resize with cv2 INTER_AREA / antialiased bilinear; a box pre-filter of
    // the integer part of the scale gets close to that.
    let (fx, fy) = ((w / nw).max(1), (h / nh).max(1));
    let (src, w, h) = if fx > 1 || fy > 1 {
        let (bw, bh) = (w / fx, h / fy);
        let mut b = vec![0f32; bw * bh];
        for y in 0..bh {
            for x in 0..bw {
                let mut s = 0.0;
                for dy in 0..fy {
                    for dx in 0..fx {
                        s += p[(y * fy + dy) * w + x * fx + dx];
                    }
                }
                b[y * bw + x] = s / (fx * fy) as f32;
            }
        }
        (std::borrow::Cow::Owned(b), bw, bh)
    } else {
        (std::borrow::Cow::Borrowed(p), w, h)
    };
    let mut out = vec![0f32; nw * nh];
    let (sx, sy) = (w as f32 / nw as f32, h as f32 / nh as f32);
    for y in 0..nh {
        let fy = ((y as f32 + 0.5) * sy - 0.5).clamp(0.0, (h - 1) as f32);
        let (y0, ly) = (fy as usize, fy.fract());
        let y1 = (y0 + 1).min(h - 1);
        for x in 0..nw {
            let fx = ((x as f32 + 0.5) * sx - 0.5).clamp(0.0, (w - 1) as f32);
            let (x0, lx) = (fx as usize, fx.fract());
            let x1 = (x0 + 1).min(w - 1);
            out[y * nw + x] = (1.0 - ly) * ((1.0 - lx) * src[y0 * w + x0] + lx * src[y0 * w + x1])
                + ly * ((1.0 - lx) * src[y1 * w + x0] + lx * src[y1 * w + x1]);
        }
    }
    out
}

/// Softmax over the 65 cell channels, dustbin dropped, depth-to-space: `[Hc*8, Wc*8]`.
fn superpoint_heatmap(logits: &[f32], hc: usize, wc: usize) -> Vec<f32> {
    let plane = hc * wc;
    let (w, _h) = (wc * 8, hc * 8);
    let mut heat = vec![0f32; plane * 64];
    for cy in 0..hc {
        for cx in 0..wc {
            let at = |k: usize| logits[k * plane + cy * wc + cx];
            let m = (0..65).map(at).fold(f32::NEG_INFINITY, f32::max);
            let z: f32 = (0..65).map(|k| (at(k) - m).exp()).sum();
            for k in 0..64 {
                let (dy, dx) = (k / 8, k % 8);
                heat[(cy * 8 + dy) * w + cx * 8 + dx] = (at(k) - m).exp() / z;
            }
        }
    }
    heat
}

/// [`detect`] for the tests of [`crate::dense`].
#[cfg(test)]
pub(crate) fn detect_for_tests(heat: &[f32], w: usize, h: usize, opts: &ExtractorOptions) -> Vec<(f32, f32, f32)> {
    detect(heat, w, h, opts)
}

/// NMS (window maximum), threshold, borders, top-k: `(x, y, score)` strongest first.
fn detect(heat: &[f32], w: usize, h: usize, opts: &ExtractorOptions) -> Vec<(f32, f32, f32)> {
    let r = opts.nms_radius;
    let b = opts.remove_borders;
    // Separable window maximum.
    let rowmax: Vec<f32> = if r == 0 {
        heat.to_vec()
    } else {
        let mut out = vec![0f32; w * h];
        for y in 0..h {
            for x in 0..w {
                let (x0, x1) = (x.saturating_sub(r), (x + r).min(w - 1));
                out[y * w + x] = heat[y * w + x0..=y * w + x1].iter().copied().fold(f32::NEG_INFINITY, f32::max);
            }
        }
        out
    };
    let mut pts = Vec::new();
    for y in b..h.saturating_sub(b) {
        for x in b..w.saturating_sub(b) {
            let s = heat[y * w + x];
            if s < opts.detection_threshold || s <= 0.0 {
                continue;
            }
            if r > 0 {
                let (y0, y1) = (y.saturating_sub(r), (y + r).min(h - 1));
                let m = (y0..=y1).map(|yy| rowmax[yy * w + x]).fold(f32::NEG_INFINITY, f32::max);
                if s < m {
                    continue;
                }
            }
            pts.push((x as f32, y as f32, s));
        }
    }
    pts.sort_by(|a, c| c.2.total_cmp(&a.2));
    if opts.max_keypoints > 0 {
        pts.truncate(opts.max_keypoints);
    }
    pts
}

/// SuperPoint's `sample_descriptors`: bilinear `grid_sample(align_corners=True)` of a
/// `[D, hd, wd]` map at pixel positions of an image `s` times larger.
fn sample_descriptors(map: &[f32], dim: usize, hd: usize, wd: usize, s: usize, pts: &[(f32, f32, f32)]) -> Vec<f32> {
    let plane = hd * wd;
    let sf = s as f32;
    let mut out = Vec::with_capacity(pts.len() * dim);
    let norm = |p: f32, n: usize| -> f32 {
        if n <= 1 {
            return 0.0;
        }
        let denom = n as f32 * sf - sf / 2.0 - 0.5;
        let g = if denom.abs() < 1e-6 { 0.0 } else { (p - sf / 2.0 + 0.5) / denom * 2.0 - 1.0 };
        ((g + 1.0) / 2.0 * (n - 1) as f32).clamp(0.0, (n - 1) as f32)
    };
    for &(x, y, _) in pts {
        let (u, v) = (norm(x, wd), norm(y, hd));
        let (x0, y0) = (u.floor() as usize, v.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(wd - 1), (y0 + 1).min(hd - 1));
        let (lx, ly) = (u - x0 as f32, v - y0 as f32);
        for k in 0..dim {
            let m = &map[k * plane..(k + 1) * plane];
            out.push(
                (1.0 - ly) * ((1.0 - lx) * m[y0 * wd + x0] + lx * m[y0 * wd + x1])
                    + ly * ((1.0 - lx) * m[y1 * wd + x0] + lx * m[y1 * wd + x1]),
            );
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heatmap_depth_to_space_places_cells() {
        // One cell (hc = wc = 1): channel 10 dominant -> pixel (dy, dx) = (1, 2).
        let mut logits = vec![0f32; 65];
        logits[10] = 20.0;
        let heat = superpoint_heatmap(&logits, 1, 1);
        let (i, _) = heat.iter().enumerate().fold((0, 0.0), |a, (i, &v)| if v > a.1 { (i, v) } else { a });
        assert_eq!((i / 8, i % 8), (1, 2));
        assert!(heat[i] > 0.99);
    }

    #[test]
    fn nms_keeps_window_maxima_only() {
        let (w, h) = (16, 16);
        let mut heat = vec![0f32; w * h];
        heat[5 * w + 5] = 0.9;
        heat[5 * w + 7] = 0.5; // within radius 4 of the stronger one: suppressed
        heat[12 * w + 12] = 0.3; // far away: kept
        let opts = ExtractorOptions { remove_borders: 2, ..Default::default() };
        let pts = detect(&heat, w, h, &opts);
        assert_eq!(pts, vec![(5.0, 5.0, 0.9), (12.0, 12.0, 0.3)]);
        let no_nms = detect(&heat, w, h, &ExtractorOptions { nms_radius: 0, ..opts.clone() });
        assert_eq!(no_nms.len(), 3);
        let top1 = detect(&heat, w, h, &ExtractorOptions { max_keypoints: 1, ..opts });
        assert_eq!(top1, vec![(5.0, 5.0, 0.9)]);
    }

    #[test]
    fn descriptor_sampling_follows_superpoint_normalisation() {
        // A 1-channel 2x2 map with values equal to the column index; stride 8 image of 16x16.
        let map = vec![0.0, 1.0, 0.0, 1.0];
        // SuperPoint maps x = s/2 - 0.5 = 3.5 to the first column and x = W s - 1 = 15 to the last
        // (denominator 2 * 8 - 4 - 0.5 = 11.5), so the midpoint is 3.5 + 11.5 / 2 = 9.25.
        let d = sample_descriptors(&map, 1, 2, 2, 8, &[(3.5, 3.5, 1.0), (15.0, 3.5, 1.0), (9.25, 7.5, 1.0)]);
        assert!((d[0] - 0.0).abs() < 1e-6);
        assert!((d[1] - 1.0).abs() < 1e-6);
        assert!((d[2] - 0.5).abs() < 1e-6);
    }
}
