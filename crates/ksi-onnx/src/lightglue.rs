//! LightGlue-style learned matchers from ONNX (the layouts of the LightGlue-ONNX exports).
//!
//! Takes two keypoint sets with float descriptors ([`Features`]) and the sizes of their images;
//! gives [`Matches`] (`(query row, train row)` ascending by query row) where `distances` holds
//! `1 - score` (so that smaller is better, as for the descriptor matchers), plus the raw scores.
//!
//! Inputs: `kpts0` `[1, M, 2]`, `kpts1` `[1, N, 2]`, `desc0` `[1, M, D]`, `desc1` `[1, N, D]`
//! (names are matched loosely: `kpts`/`keypoints`, `desc`/`descriptors`, trailing `0`/`1`).
//! Keypoints are normalised as LightGlue does (`(k - size / 2) / (max(w, h) / 2)`) unless
//! [`MatcherOptions::normalize_keypoints`] is off. Outputs, recognised by shape:
//! - `matches` `[S, 2]` (or `[S, 3]` with a leading batch column) and `mscores` `[S]`;
//! - `matches0` `[1, M]` (train index or -1) and `mscores0` `[1, M]` (the v1 export).
//!
//! Hand-written glue around [`OnnxModel`]; the matching itself is the model's.

use std::path::Path;

use ksi_features::Features;
use ksi_match::Matches;

use crate::{OnnxError, OnnxModel, fmt_shape};

/// Matcher options.
#[derive(Debug, Clone, PartialEq)]
pub struct MatcherOptions {
    /// Drop matches whose score is below this. Default 0.0 (keep what the model returns; the
    /// LightGlue exports already apply their own 0.1 filter).
    pub min_score: f32,
    /// Normalise keypoints to LightGlue's `[-1, 1]` range before the model. Default true.
    pub normalize_keypoints: bool,
}

impl Default for MatcherOptions {
    fn default() -> Self {
        Self { min_score: 0.0, normalize_keypoints: true }
    }
}

/// Matches with the model's confidence.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ScoredMatches {
    /// Pairs and `1 - score` as distances.
    pub matches: Matches,
    /// Score of each pair.
    pub scores: Vec<f32>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum OutLayout {
    /// `[S, 2|3]` pairs + `[S]` scores.
    Pairs,
    /// `[1, M]` train index per query + `[1, M]` scores.
    PerQuery,
}

/// A LightGlue-style matcher.
#[derive(Debug)]
pub struct OnnxMatcher {
    model: OnnxModel,
    /// Input names: kpts0, kpts1, desc0, desc1.
    inputs: [String; 4],
    dim: Option<usize>,
    layout: OutLayout,
    /// Output names: matches, scores.
    outputs: (String, String),
    /// Options used by [`match_features`](Self::match_features).
    pub options: MatcherOptions,
}

fn side(name: &str) -> Option<usize> {
    match name.chars().last()? {
        '0' => Some(0),
        '1' => Some(1),
        _ => None,
    }
}

impl OnnxMatcher {
    /// Loads a matcher model.
    pub fn load(path: &Path, options: MatcherOptions) -> Result<Self, OnnxError> {
        Self::from_model(OnnxModel::load(path)?, options)
    }

    /// Wraps a loaded model, recognising its inputs and outputs.
    pub fn from_model(model: OnnxModel, options: MatcherOptions) -> Result<Self, OnnxError> {
        let label = model.label().to_string();
        let mut inputs: [Option<String>; 4] = Default::default();
        let mut dim = None;
        for t in model.inputs() {
            let n = t.name.to_ascii_lowercase();
            let s = side(&n);
            let slot = if n.contains("kpt") || n.contains("keypoint") {
                s
            } else if n.contains("desc") {
                s.map(|s| s + 2)
            } else {
                None
            };
            let Some(slot) = slot else {
                return Err(OnnxError::Input { model: label, input: t.name.clone(), msg: "not one of kpts0, kpts1, desc0, desc1".into() });
            };
            let ok = t.shape.len() == 3 && t.shape[0].is_none_or(|b| b == 1) && (slot >= 2 || t.shape[2] == Some(2));
            if !ok {
                return Err(OnnxError::InputShape {
                    model: label,
                    input: t.name.clone(),
                    expected: if slot < 2 { "[1, N, 2]".into() } else { "[1, N, D]".into() },
                    got: t.shape_string(),
                });
            }
            if slot >= 2
                && let Some(d) = t.shape[2]
            {
                if dim.is_some_and(|x| x != d) {
                    return Err(OnnxError::InputShape {
                        model: label,
                        input: t.name.clone(),
                        expected: format!("[1, N, {}]", dim.unwrap_or(d)),
                        got: t.shape_string(),
                    });
                }
                dim = Some(d);
            }
            inputs[slot] = Some(t.name.clone());
        }
        let names = ["kpts0", "kpts1", "desc0", "desc1"];
        let mut resolved: [String; 4] = Default::default();
        for (k, v) in inputs.into_iter().enumerate() {
            resolved[k] = v.ok_or_else(|| OnnxError::Input {
                model: label.clone(),
                input: names[k].into(),
                msg: "the model has no such input".into(),
            })?;
        }
        let outs = model.outputs();
        let described = outs.iter().map(|o| format!("{} {}", o.name, o.shape_string())).collect::<Vec<_>>().join(", ");
        let pairs = outs.iter().find(|o| o.shape.len() == 2 && matches!(o.shape[1], Some(2 | 3)) && o.name.contains("match"));
        let pair_scores = outs.iter().find(|o| o.shape.len() == 1);
        let per_q = outs.iter().find(|o| o.shape.len() == 2 && o.name.contains("match") && (o.name.ends_with('0') || o.shape[1].is_none()));
        let per_q_scores = outs.iter().find(|o| o.shape.len() == 2 && o.name.contains("score") && o.name.ends_with('0'));
        let (layout, outputs) = match (pairs, pair_scores, per_q, per_q_scores) {
            (Some(m), Some(s), _, _) => (OutLayout::Pairs, (m.name.clone(), s.name.clone())),
            (_, _, Some(m), Some(s)) => (OutLayout::PerQuery, (m.name.clone(), s.name.clone())),
            _ => {
                return Err(OnnxError::Output {
                    model: label,
                    output: "*".into(),
                    msg: format!("expected matches [S, 2] + scores [S], or matches0 [1, M] + mscores0 [1, M]; the model has {described}"),
                });
            }
        };
        Ok(Self { model, inputs: resolved, dim, layout, outputs, options })
    }

    /// Descriptor width the model declares (`None` if dynamic).
    pub fn descriptor_dim(&self) -> Option<usize> {
        self.dim
    }

    /// Matches `f0` (image `size0 = (width, height)`) against `f1` (image `size1`).
    pub fn match_features(&self, f0: &Features, size0: (u32, u32), f1: &Features, size1: (u32, u32)) -> Result<ScoredMatches, OnnxError> {
        for (what, f) in [("keypoints0", f0), ("keypoints1", f1)] {
            if f.is_empty() {
                return Err(OnnxError::Invalid {
                    what: what.into(),
                    msg: "empty keypoint set (LightGlue needs at least one keypoint per image)".into(),
                });
            }
            if f.dim == 0 || f.descriptors.len() != f.len() * f.dim {
                return Err(OnnxError::Invalid {
                    what: what.into(),
                    msg: format!("{} descriptor values for {} keypoints of width {}", f.descriptors.len(), f.len(), f.dim),
                });
            }
            if let Some(d) = self.dim
                && f.dim != d
            {
                return Err(OnnxError::Invalid { what: what.into(), msg: format!("descriptors are {}-D, the model wants {d}-D", f.dim) });
            }
        }
        if f0.dim != f1.dim {
            return Err(OnnxError::Invalid { what: "descriptors".into(), msg: format!("{}-D against {}-D", f0.dim, f1.dim) });
        }
        for (what, (w, h)) in [("image size0", size0), ("image size1", size1)] {
            if w == 0 || h == 0 {
                return Err(OnnxError::Invalid { what: what.into(), msg: format!("{w}x{h} is empty") });
            }
        }
        let kp = |f: &Features, (w, h): (u32, u32)| -> Vec<f32> {
            let (sx, sy, scale) = (w as f32 / 2.0, h as f32 / 2.0, w.max(h) as f32 / 2.0);
            f.keypoints
                .iter()
                .flat_map(|k| if self.options.normalize_keypoints { [(k.x - sx) / scale, (k.y - sy) / scale] } else { [k.x, k.y] })
                .collect()
        };
        let (k0, k1) = (kp(f0, size0), kp(f1, size1));
        let (m, n, d) = (f0.len(), f1.len(), f0.dim);
        let outs = self.model.run_named(&[
            (&self.inputs[0], &[1, m, 2], &k0),
            (&self.inputs[1], &[1, n, 2], &k1),
            (&self.inputs[2], &[1, m, d], &f0.descriptors),
            (&self.inputs[3], &[1, n, d], &f1.descriptors),
        ])?;
        let label = self.model.label();
        let get = |name: &str| {
            outs.get(name).ok_or_else(|| OnnxError::Output { model: label.into(), output: name.into(), msg: "not produced".into() })
        };
        let (ms, md) = get(&self.outputs.0)?;
        let (ss, sd) = get(&self.outputs.1)?;
        let bad = |msg: String| OnnxError::Output { model: label.into(), output: self.outputs.0.clone(), msg };
        let mut found: Vec<(u32, u32, f32)> = Vec::new();
        match self.layout {
            OutLayout::Pairs => {
                let cols = ms.get(1).copied().unwrap_or(0);
                let s = ms.first().copied().unwrap_or(0);
                if ms.len() != 2 || !(cols == 2 || cols == 3) || ss.iter().product::<usize>() != s {
                    return Err(bad(format!(
                        "produced matches {} and scores {}, expected [S, 2] and [S]",
                        fmt_shape(ms.iter().map(|&d| Some(d))),
                        fmt_shape(ss.iter().map(|&d| Some(d)))
                    )));
                }
                for r in 0..s {
                    let row = &md[r * cols..(r + 1) * cols];
                    let (i, j) = (row[cols - 2], row[cols - 1]);
                    found.push((self.index(i, m, "query")?, self.index(j, n, "train")?, sd[r]));
                }
            }
            OutLayout::PerQuery => {
                if ms.iter().product::<usize>() != m || ss.iter().product::<usize>() != m {
                    return Err(bad(format!(
                        "produced matches0 {} and scores {}, expected [1, {m}] each",
                        fmt_shape(ms.iter().map(|&d| Some(d))),
                        fmt_shape(ss.iter().map(|&d| Some(d)))
                    )));
                }
                for (i, (&j, &s)) in md.iter().zip(sd).enumerate() {
                    if j >= 0.0 {
                        found.push((i as u32, self.index(j, n, "train")?, s));
                    }
                }
            }
        }
        found.retain(|&(_, _, s)| s >= self.options.min_score);
        found.sort_by_key(|&(i, j, _)| (i, j));
        let matches =
            Matches { pairs: found.iter().map(|&(i, j, _)| (i, j)).collect(), distances: found.iter().map(|&(_, _, s)| 1.0 - s).collect() };
        Ok(ScoredMatches { matches, scores: found.iter().map(|&(_, _, s)| s).collect() })
    }

    fn index(&self, v: f32, len: usize, which: &str) -> Result<u32, OnnxError> {
        if v < 0.0 || v.fract() != 0.0 || v as usize >= len {
            return Err(OnnxError::Output {
                model: self.model.label().into(),
                output: self.outputs.0.clone(),
                msg: format!("{which} index {v} is outside 0..{len}"),
            });
        }
        Ok(v as u32)
    }
}
