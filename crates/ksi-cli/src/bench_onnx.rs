//! `ksi bench onnx`: learned extraction (ALIKED, DISK) per image and LightGlue per pair on this
//! build's ONNX backend, wall and CPU time (median of `--runs`), and, on a session with GT depth
//! and poses, the match quality of two consecutive frames.
//!
//! Takes the folder written by `tools/export_features_onnx.py` / `tools/export_lightglue_onnx.py`
//! (`aliked-n16.onnx` + head, `disk-depth.onnx`, `aliked-lightglue.onnx`, `disk-lightglue.onnx`; missing
//! ones are skipped) and gives a Markdown table. Images: the session's frames `--frame` and the next
//! (default: two consecutive 640x360 March frames rendered by ksi-sim). LightGlue is timed on the
//! 2000 strongest keypoints of each frame (detection threshold off, so both sides have exactly
//! `--keypoints` where the image has that many maxima). When the binary carries both backends
//! (`--features onnxruntime`; tract is the default feature), it runs itself a second time with
//! `KSI_ONNX_BACKEND=tract` and appends those rows. CPU time is the process's on-CPU time over all
//! threads (Linux `/proc/self/task/*/schedstat`), so CPU / wall says how many cores a run kept busy.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use ksi_onnx::OnnxModel;

/// Arguments of `ksi bench onnx`.
#[derive(Debug, Clone, clap::Args)]
pub struct OnnxArgs {
    /// Folder of exported models (see tools/export_features_onnx.py).
    pub models: PathBuf,
    /// A session to take the two frames from; with GT depth and poses it adds the match quality.
    #[arg(long)]
    pub session: Option<PathBuf>,
    /// First frame of the pair (the second is the next one).
    #[arg(long, default_value_t = 0)]
    pub frame: usize,
    /// Timed runs per measurement (after one warm-up run).
    #[arg(long, default_value_t = 7)]
    pub runs: usize,
    /// Keypoints per image for LightGlue.
    #[arg(long, default_value_t = 2000)]
    pub keypoints: usize,
}

/// The pair of frames, their size, and the GT geometry when the session has it.
struct Pair {
    images: [image::RgbImage; 2],
    label: String,
    geometry: Option<(ksi_core::Camera, ksi_core::image_io::DepthImage, ksi_core::Pose, ksi_core::Pose)>,
}

fn load_pair(session: Option<&Path>, frame: usize) -> Result<Pair> {
    if let Some(root) = session {
        let s = ksi_core::Session::open(root).with_context(|| format!("session {}", root.display()))?;
        anyhow::ensure!(frame + 1 < s.len(), "session {}: has {} frames, --frame {frame} needs {}", root.display(), s.len(), frame + 2);
        let images = [s.read_image(frame)?, s.read_image(frame + 1)?];
        let poses = s.read_poses()?;
        let depth = s.read_depth(frame)?;
        let geometry = match (poses, depth) {
            (Some(p), Some(d)) if p.len() > frame + 1 => {
                Some((s.camera().clone(), d, p[frame].world_from_camera, p[frame + 1].world_from_camera))
            }
            _ => None,
        };
        return Ok(Pair { images, label: format!("{} frames {frame}, {}", root.display(), frame + 1), geometry });
    }
    let config = ksi_sim::SimConfig::default();
    let world = ksi_sim::World::build(&config);
    let scene = ksi_sim::MonthScene::new(&world, ksi_sim::Month::March);
    let path = ksi_sim::path::month_path(&config, ksi_sim::Month::March);
    anyhow::ensure!(path.len() > frame + 1, "the March path has {} frames", path.len());
    let render = |i: usize| -> Result<image::RgbImage> {
        let out = scene.render(&path[i].world_from_camera, i as u64);
        image::RgbImage::from_raw(out.width, out.height, out.rgb).context("rendered frame: RGB buffer of the wrong size")
    };
    Ok(Pair {
        images: [render(frame)?, render(frame + 1)?],
        label: format!("ksi-sim March frames {frame}, {} (seed {})", frame + 1, config.seed),
        geometry: None,
    })
}

/// Runs the benchmark and returns the Markdown report.
pub fn onnx(a: &OnnxArgs) -> Result<String> {
    let child = std::env::var_os("KSI_BENCH_CHILD").is_some();
    let backend = OnnxModel::backend();
    let pair = load_pair(a.session.as_deref(), a.frame)?;
    let (w, h) = pair.images[0].dimensions();
    let mut out = String::new();
    if !child {
        writeln!(out, "Images: {} ({w}x{h}); median of {} runs after a warm-up; models: {}.\n", pair.label, a.runs, a.models.display())?;
        writeln!(out, "| backend | stage | model | wall ms | CPU ms | output |")?;
        writeln!(out, "|---|---|---|---|---|---|")?;
    }
    let (rows, results) = ksi_onnx::bench::bench_learned(&a.models, [&pair.images[0], &pair.images[1]], a.runs, a.keypoints)?;
    anyhow::ensure!(!rows.is_empty(), "{}: no aliked-n16.onnx or disk-depth.onnx (see tools/export_features_onnx.py)", a.models.display());
    out.push_str(&ksi_onnx::bench::markdown_rows(&rows));
    if let Some((camera, depth, pa, pb)) = &pair.geometry {
        let g = ksi_eval::PairGeometry { camera, depth_a: depth, world_from_camera_a: pa, world_from_camera_b: pb };
        writeln!(out, "\nMatch quality on {backend} ({}; GT depth of the first frame, GT poses):\n", pair.label)?;
        writeln!(out, "| features + matcher | keypoints | matches | with GT depth | < 3 px | share < 3 px |")?;
        writeln!(out, "|---|---|---|---|---|---|")?;
        for r in &results {
            let [fa, fb] = &r.features;
            let mnn = ksi_match::match_float(
                &fa.descriptors,
                &fb.descriptors,
                fa.dim,
                &ksi_match::MatchOptions { ratio: 1.0, ..Default::default() },
            )?;
            let mut rows = vec![(format!("{} + MNN", r.extractor), mnn.pairs)];
            if let Some(lg) = &r.lightglue {
                rows.push((format!("{} + LightGlue", r.extractor), lg.matches.pairs.clone()));
            }
            for (name, pairs) in rows {
                let errs: Vec<f64> = pairs
                    .iter()
                    .filter_map(|&(i, j)| ksi_eval::reprojection_error(&g, &fa.keypoints[i as usize], &fb.keypoints[j as usize]))
                    .collect();
                let good = errs.iter().filter(|&&e| e < 3.0).count();
                writeln!(
                    out,
                    "| {name} | {} / {} | {} | {} | {good} | {:.1} % |",
                    fa.len(),
                    fb.len(),
                    pairs.len(),
                    errs.len(),
                    100.0 * good as f64 / errs.len().max(1) as f64
                )?;
            }
        }
    }
    if !child && backend != "tract" {
        // The other backend in a child process (the backend is chosen once per process).
        let exe = std::env::current_exe()?;
        let args: Vec<String> = std::env::args().skip(1).collect();
        let res = std::process::Command::new(exe).args(&args).env("KSI_ONNX_BACKEND", "tract").env("KSI_BENCH_CHILD", "1").output()?;
        let text = String::from_utf8_lossy(&res.stdout);
        if res.status.success() && text.contains("| tract |") {
            writeln!(out, "\nSame binary with KSI_ONNX_BACKEND=tract:\n")?;
            writeln!(out, "| backend | stage | model | wall ms | CPU ms | output |\n|---|---|---|---|---|---|")?;
            out.push_str(&text);
        } else if !res.status.success() {
            writeln!(out, "\ntract run failed: {}", String::from_utf8_lossy(&res.stderr).trim())?;
        }
    }
    Ok(out)
}
