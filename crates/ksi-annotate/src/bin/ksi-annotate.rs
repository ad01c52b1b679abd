//! `ksi-annotate <session-or-dataset-dir>`: the desktop annotator (thin shell over the
//! `ksi_annotate` library).

use std::path::PathBuf;

use clap::Parser;

/// Label the six vineyard classes on a session's frames (polygon, hole, brush), propagate
/// labels along the sequence, export COCO/YOLO.
#[derive(Parser)]
#[command(name = "ksi-annotate", version)]
struct Args {
    /// Session folder (with session.json), a folder of sessions, or a plain folder of PNG/JPEG
    /// images (of any sizes), which becomes a session in place (session.json + annotations/).
    path: Option<PathBuf>,
    /// YOLO-seg ONNX model for "Pre-label" (Ctrl+M); its `names` must be the suite's classes
    /// or be mapped with --class-map.
    #[arg(long, value_name = "ONNX")]
    model: Option<PathBuf>,
    /// Map the model's class names to the suite's: `model=suite,...`; `model=-` drops a class
    /// (e.g. `cordon=trunk,post=pole,grass=-`).
    #[arg(long, value_name = "MAP", default_value = "")]
    class_map: String,
    /// Headless benchmark: frame time of the canvas with N instances on a 1920x1080 frame.
    #[arg(long, value_name = "INSTANCES", num_args = 0..=1, default_missing_value = "200")]
    bench_frame: Option<usize>,
    /// Headless benchmark: time to the first frame on a generated session of N small images.
    #[arg(long, value_name = "IMAGES", num_args = 0..=1, default_missing_value = "1000")]
    bench_startup: Option<usize>,
}

fn main() -> anyhow::Result<()> {
    ksi_core::pipe::exit_quietly_on_broken_pipe();
    let args = Args::parse();
    if args.bench_frame.is_some() || args.bench_startup.is_some() {
        if let Some(n) = args.bench_frame {
            println!("{}", ksi_annotate::bench::frame_time(n, 300)?);
        }
        if let Some(n) = args.bench_startup {
            println!("{}", ksi_annotate::bench::startup(n)?);
        }
        return Ok(());
    }
    let Some(path) = args.path else {
        anyhow::bail!("usage: ksi-annotate <session-or-dataset-dir> (try `ksi sim --quick --out /tmp/w` first)");
    };
    ksi_annotate::run(&path, args.model.as_deref(), &args.class_map)
}
