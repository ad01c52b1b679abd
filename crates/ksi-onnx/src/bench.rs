//! Timing of the learned extractors and LightGlue exports (`ksi bench onnx`, `examples/bench_onnx.rs`).
//!
//! Takes the folder written by `tools/export_features_onnx.py` / `tools/export_lightglue_onnx.py`
//! (`aliked-n16.onnx` + head, `disk-depth.onnx`, `aliked-lightglue.onnx`, `disk-lightglue.onnx`;
//! missing ones are skipped) and two consecutive images; gives per-stage wall and CPU medians on
//! this process's backend, plus the features and matches of the pair for a quality check by the
//! caller. LightGlue is timed on the `keypoints` strongest keypoints of each image (detection
//! threshold off, so both sides have exactly that many where the image has that many maxima).
//! CPU time is the process's on-CPU time over all threads (Linux `/proc/self/task/*/schedstat`),
//! so CPU / wall says how many cores a run kept busy.

use std::path::Path;
use std::time::Instant;

use image::RgbImage;
use ksi_features::Features;

use crate::extractor::OnnxExtractor;
use crate::lightglue::{MatcherOptions, OnnxMatcher, ScoredMatches};
use crate::{OnnxError, OnnxModel};

/// One timed stage.
#[derive(Debug, Clone)]
pub struct Timing {
    /// `tract` or `onnxruntime`.
    pub backend: &'static str,
    /// `extract` or `match`.
    pub stage: &'static str,
    /// Model and setting.
    pub model: String,
    /// Median wall-clock milliseconds.
    pub wall_ms: f64,
    /// Median on-CPU milliseconds of the process (all threads); `None` off Linux.
    pub cpu_ms: Option<f64>,
    /// What the last run gave (keypoints, matches).
    pub output: String,
}

/// The features and LightGlue matches of the image pair, per extractor.
#[derive(Debug, Clone)]
pub struct PairResult {
    /// Extractor name (`aliked-n16`, `disk-depth`).
    pub extractor: String,
    /// Features of the first and second image (top-k, no threshold).
    pub features: [Features; 2],
    /// LightGlue matches (when the matcher export is there).
    pub lightglue: Option<ScoredMatches>,
}

/// On-CPU milliseconds of this process so far, summed over its live threads (Linux only).
pub fn cpu_ms() -> Option<f64> {
    let mut ns = 0u64;
    for entry in std::fs::read_dir("/proc/self/task").ok()?.flatten() {
        // A thread may end between the listing and the read: skip it.
        if let Ok(s) = std::fs::read_to_string(entry.path().join("schedstat")) {
            ns += s.split_whitespace().next().and_then(|v| v.parse::<u64>().ok()).unwrap_or(0);
        }
    }
    Some(ns as f64 / 1e6)
}

fn median(v: &mut [f64]) -> f64 {
    ksi_core::stats::median(v).unwrap_or(f64::NAN)
}

/// Median wall and CPU ms of `runs` calls after one warm-up, and the last result.
pub fn time<T>(runs: usize, mut f: impl FnMut() -> Result<T, OnnxError>) -> Result<(f64, Option<f64>, T), OnnxError> {
    let mut last = f()?;
    let (mut wall, mut cpu) = (Vec::new(), Vec::new());
    for _ in 0..runs.max(1) {
        let (c0, t0) = (cpu_ms(), Instant::now());
        last = f()?;
        wall.push(t0.elapsed().as_secs_f64() * 1e3);
        if let (Some(a), Some(b)) = (c0, cpu_ms()) {
            cpu.push(b - a);
        }
    }
    let cpu = (!cpu.is_empty()).then(|| median(&mut cpu));
    Ok((median(&mut wall), cpu, last))
}

/// Times ALIKED / DISK extraction of `images[0]` and LightGlue on the pair, for every export in `models`.
pub fn bench_learned(
    models: &Path,
    images: [&RgbImage; 2],
    runs: usize,
    keypoints: usize,
) -> Result<(Vec<Timing>, Vec<PairResult>), OnnxError> {
    let backend = OnnxModel::backend();
    let (w, h) = images[0].dimensions();
    let (mut rows, mut pairs) = (Vec::new(), Vec::new());
    for (feat, glue) in [("aliked-n16", "aliked-lightglue"), ("disk-depth", "disk-lightglue")] {
        let path = models.join(format!("{feat}.onnx"));
        if !path.is_file() {
            continue;
        }
        let mut ex = OnnxExtractor::load_recommended(&path)?;
        let (wall_ms, cpu_ms, f) = time(runs, || ex.extract(images[0]))?;
        rows.push(Timing {
            backend,
            stage: "extract",
            model: format!("{feat} (model defaults, {w}x{h})"),
            wall_ms,
            cpu_ms,
            output: format!("{} keypoints", f.len()),
        });
        ex.options.max_keypoints = keypoints;
        ex.options.detection_threshold = f32::MIN;
        let features = [ex.extract(images[0])?, ex.extract(images[1])?];
        let gpath = models.join(format!("{glue}.onnx"));
        let lightglue = if gpath.is_file() {
            let m = OnnxMatcher::load(&gpath, MatcherOptions::default())?;
            let size = (w, h);
            let (wall_ms, cpu_ms, sm) = time(runs, || m.match_features(&features[0], size, &features[1], size))?;
            rows.push(Timing {
                backend,
                stage: "match",
                model: format!("{glue} ({} x {} keypoints)", features[0].len(), features[1].len()),
                wall_ms,
                cpu_ms,
                output: format!("{} matches", sm.matches.pairs.len()),
            });
            Some(sm)
        } else {
            None
        };
        pairs.push(PairResult { extractor: feat.to_string(), features, lightglue });
    }
    Ok((rows, pairs))
}

/// Markdown rows (`| backend | stage | model | wall ms | CPU ms | output |`) of timings.
pub fn markdown_rows(rows: &[Timing]) -> String {
    rows.iter()
        .map(|r| {
            let cpu = r.cpu_ms.map_or("-".to_string(), |c| format!("{c:.0}"));
            format!("| {} | {} | {} | {:.0} | {cpu} | {} |\n", r.backend, r.stage, r.model, r.wall_ms, r.output)
        })
        .collect()
}
