//! Per-image time of the YOLO-seg fixture and of a SuperPoint-sized learned extractor (random
//! weights, Magic Leap's layer sizes) on this build's ONNX backend. When the build has both
//! backends (`--features onnxruntime`, tract comes with the default), it runs itself a second time
//! with `KSI_ONNX_BACKEND=tract`, so one command prints both and their ratio.
//!
//! ```sh
//! cargo run --release -p ksi-onnx --example bench_onnx                       # tract
//! eval "$(tools/fetch_onnxruntime.sh | tail -n 1)"
//! cargo run --release -p ksi-onnx --features onnxruntime --example bench_onnx # both
//! ```
//! Options: `--runs N` (default 10), `--image path.png` (default the fixture image, 640x360),
//! `--models DIR --image2 next.png` adds the ALIKED / DISK / LightGlue exports of
//! `tools/export_features_onnx.py` (extraction of `--image`, LightGlue on 2000 x 2000 keypoints of
//! the pair, wall and CPU ms; `ksi bench onnx` prints the same with match quality).

use std::path::{Path, PathBuf};
use std::time::Instant;

use ksi_onnx::OnnxModel;
use ksi_onnx::extractor::{ExtractorOptions, OnnxExtractor};
use ksi_onnx::yolo::YoloSeg;

fn median(mut v: Vec<f64>) -> f64 {
    ksi_core::stats::median(&mut v).unwrap_or(f64::NAN)
}

fn time<F: FnMut() -> Result<(), ksi_onnx::OnnxError>>(runs: usize, mut f: F) -> Result<(f64, f64), ksi_onnx::OnnxError> {
    f()?; // warm-up (graph optimisation, allocations)
    let mut t = Vec::with_capacity(runs);
    for _ in 0..runs {
        let s = Instant::now();
        f()?;
        t.push(s.elapsed().as_secs_f64() * 1e3);
    }
    Ok((t.iter().sum::<f64>() / runs as f64, median(t)))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let get = |flag: &str| args.iter().position(|a| a == flag).and_then(|i| args.get(i + 1)).cloned();
    let runs: usize = get("--runs").map(|s| s.parse()).transpose()?.unwrap_or(10).max(1);
    let fixture = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/yolo");
    let image = get("--image").map(PathBuf::from).unwrap_or_else(|| fixture.join("image.png"));
    let rgb = image::open(&image)?.to_rgb8();
    let backend = OnnxModel::backend();
    if std::env::var("KSI_BENCH_CHILD").is_err() {
        println!("| backend | model | image | mean ms | median ms | output |");
        println!("|---|---|---|---|---|---|");
    }

    let yolo = YoloSeg::load(&fixture.join("model.onnx"))?;
    let mut n = 0;
    let (mean, med) = time(runs, || {
        n = yolo.predict(&rgb)?.len();
        Ok(())
    })?;
    let (h, w) = yolo.imgsz();
    println!(
        "| {backend} | YOLO-seg fixture ({w}x{h} input, incl. pre/post) | {}x{} | {mean:.1} | {med:.1} | {n} instances |",
        rgb.width(),
        rgb.height()
    );

    let sp = OnnxModel::from_bytes(&ksi_onnx::graph::superpoint_like(256, 1), "superpoint-like")?;
    let ex = OnnxExtractor::from_model(sp, ExtractorOptions::default())?;
    let mut k = 0;
    let (mean, med) = time(runs, || {
        k = ex.extract(&rgb)?.len();
        Ok(())
    })?;
    println!(
        "| {backend} | SuperPoint-sized extractor (random weights, D=256) | {}x{} | {mean:.1} | {med:.1} | {k} keypoints |",
        rgb.width(),
        rgb.height()
    );

    if let Some(models) = get("--models") {
        let next = get("--image2").map(PathBuf::from).unwrap_or_else(|| image.clone());
        let rgb2 = image::open(&next)?.to_rgb8();
        let (rows, _) = ksi_onnx::bench::bench_learned(Path::new(&models), [&rgb, &rgb2], runs, 2000)?;
        if std::env::var("KSI_BENCH_CHILD").is_err() {
            println!("\n| backend | stage | model | wall ms | CPU ms | output |\n|---|---|---|---|---|---|");
        }
        print!("{}", ksi_onnx::bench::markdown_rows(&rows));
    }

    if cfg!(all(feature = "tract", feature = "onnxruntime")) && std::env::var("KSI_BENCH_CHILD").is_err() {
        let status = std::process::Command::new(std::env::current_exe()?)
            .args(&args[1..])
            .env("KSI_ONNX_BACKEND", "tract")
            .env("KSI_BENCH_CHILD", "1")
            .status()?;
        if !status.success() {
            return Err(format!("the tract run failed: {status}").into());
        }
    }
    Ok(())
}
