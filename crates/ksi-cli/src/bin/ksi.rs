//! `ksi`: the umbrella command of the KSI suite. A thin shell over the library crates.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use ksi_cli::{bench, demo, sheet};
use ksi_sim::{Month, SimConfig};

#[derive(Parser)]
#[command(name = "ksi", version, about = "KSI: keypoint semantic integration for vineyard robots")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Generate a synthetic multi-month vineyard: one session folder per month under --out.
    Sim(SimArgs),
    /// Run the main job on the embedded synthetic default and print a summary.
    Demo {
        /// Output folder.
        #[arg(long, default_value = "demo-out")]
        out: PathBuf,
        /// Random seed of the world.
        #[arg(long, default_value_t = 7)]
        seed: u64,
    },
    /// Validate session folders (schema, files, sizes, poses, annotations).
    Validate {
        /// Session folders.
        #[arg(required = true)]
        sessions: Vec<PathBuf>,
    },
    /// Write a PNG contact sheet: one frame of each session side by side, masks overlaid below.
    ContactSheet {
        /// Session folders (one column each).
        #[arg(required = true)]
        sessions: Vec<PathBuf>,
        /// Frame index to show.
        #[arg(long, default_value_t = 0)]
        frame: usize,
        /// Output PNG.
        #[arg(long, default_value = "contact_sheet.png")]
        out: PathBuf,
        /// Width of each tile in pixels (0 = full size).
        #[arg(long, default_value_t = 0)]
        tile_width: u32,
    },
    /// Dataset tooling: COCO / YOLO / labelme export, import, validation and statistics.
    Data {
        #[command(subcommand)]
        what: DataCmd,
    },
    /// Evaluation experiments.
    Eval {
        #[command(subcommand)]
        what: EvalCmd,
    },
    /// Pre-label sessions with a YOLO-seg ONNX model (predictions marked `source: model`).
    Segment(ksi_cli::segment::SegmentArgs),
    /// A robot's recordings -> localised poses, without ground truth: ingest each month,
    /// pre-label with the model, build the map month's map, localise the others with their GNSS
    /// prior and wheel odometry, write report.md and pipeline.json.
    Pipeline(ksi_cli::pipeline::RunArgs),
    /// Train the KSI mask autoencoder on sessions' instance masks; writes the encoder as ONNX.
    TrainEncoder(ksi_cli::encoder_cmd::TrainEncoderArgs),
    /// Benchmarks.
    Bench {
        #[command(subcommand)]
        what: BenchCmd,
    },
}

#[derive(Subcommand)]
enum DataCmd {
    /// Topics, message types, counts, time span and rates of an MCAP or ROS1 .bag file.
    Info {
        /// Recording file.
        file: PathBuf,
    },
    /// Turn an MCAP or ROS1 .bag recording into a session folder (defaults: the BLT topic names,
    /// then the names `ksi sim --mcap` writes).
    Ingest {
        /// Recording file.
        file: PathBuf,
        /// New session folder.
        #[arg(long)]
        out: PathBuf,
        /// Colour image topic (Image or CompressedImage).
        #[arg(long)]
        image_topic: Option<String>,
        /// CameraInfo topic.
        #[arg(long)]
        camera_info_topic: Option<String>,
        /// Depth topic (Image 16UC1/32FC1 or compressedDepth); "" disables depth.
        #[arg(long)]
        depth_topic: Option<String>,
        /// Odometry topic of the robot's map-frame pose (default /odometry/gps, then /odometry/gt).
        #[arg(long)]
        odometry_topic: Option<String>,
        /// NavSatFix topic: gnss.csv, and the poses when there is no odometry (default /gps/fix, /fix).
        #[arg(long)]
        gps_topic: Option<String>,
        /// Wheel odometry topic for odometry.tum (default /odom, /odometry/wheel); "" disables it.
        #[arg(long)]
        wheel_odometry_topic: Option<String>,
        /// Geodetic origin of the map frame `lat,lon[,alt]` for gnss.csv (default: the recording's
        /// `ksi.datum` metadata, else the first fix when the poses come from the fixes).
        #[arg(long)]
        datum: Option<String>,
        /// Month name written into session.json (e.g. march).
        #[arg(long)]
        month: Option<String>,
        /// Keep every N-th image.
        #[arg(long, default_value_t = 1)]
        stride: usize,
        /// Keep an image only after the robot moved at least this far (metres).
        #[arg(long, default_value_t = 0.0)]
        min_distance: f64,
        /// What to do with a frame whose image does not decode cleanly (corrupt JPEG data,
        /// truncated raw image): `skip` it (listed in the summary) or `stop` the ingest.
        #[arg(long, default_value = "skip")]
        on_bad_frame: String,
        /// Replace a non-empty --out folder (the new session is written beside it, then renamed).
        #[arg(long)]
        overwrite: bool,
    },
    /// Export sessions as a COCO instance-segmentation, COCO panoptic, ultralytics YOLO-seg or
    /// labelme dataset. Input frames are checked first, the dataset is validated before it is put in place,
    /// and any failure exits non-zero.
    Export(ExportArgs),
    /// Import a COCO JSON (or a KSI / CVAT / Roboflow / Datumaro export folder), a YOLO dataset
    /// folder, a labelme folder or a plain folder of images as a new session.
    Import {
        /// `coco`, `yolo`, `labelme` or `images`.
        #[arg(long)]
        format: String,
        /// COCO JSON file or export folder, YOLO dataset folder, labelme folder (JSON files and
        /// images) or image folder.
        input: PathBuf,
        /// New session folder (must be new or empty).
        #[arg(long)]
        out: PathBuf,
        /// COCO: folder the `file_name`s are relative to (default: found from the layout).
        #[arg(long)]
        images: Option<PathBuf>,
        /// labelme: map labels that are not suite classes, `label=class,...`; `label=-` drops
        /// the shapes (e.g. `cordon=trunk,post=pole,grass=-`).
        #[arg(long, value_name = "MAP", default_value = "")]
        class_map: String,
    },
    /// Check a COCO JSON, panoptic export or YOLO dataset folder against the rules its consumers apply (stricter).
    Validate {
        /// `coco`, `panoptic`, `yolo` or `labelme`.
        #[arg(long)]
        format: String,
        /// COCO JSON file, panoptic JSON (or its folder) or YOLO dataset folder.
        path: PathBuf,
    },
    /// Carry the instances of frame --from forward frame by frame (SIFT matches + per-instance
    /// affine/similarity RANSAC) and report mean mask IoU against the session's own annotations.
    /// Does not overwrite the session's annotations.
    Propagate {
        /// Session folder.
        session: PathBuf,
        /// Start frame (its annotations are the source).
        #[arg(long, default_value_t = 0)]
        from: usize,
        /// Number of frames to propagate.
        #[arg(long, default_value_t = 10)]
        steps: usize,
    },
    /// Images, instances and pixel areas per class and month (table, and a PNG bar chart with --png).
    Stats {
        /// Session folders.
        #[arg(required = true)]
        sessions: Vec<PathBuf>,
        /// Also write a bar chart of instances per class and month.
        #[arg(long)]
        png: Option<PathBuf>,
    },
    /// Split frames into train/val/test by scene (ground cells shared across sessions and
    /// months, with a buffer between splits); writes the plan as JSON for `data export --split`.
    Split(SplitArgs),
    /// Near-duplicate frames (by pose distance and viewing angle, or by image hash without poses).
    Dups {
        /// Session folders.
        #[arg(required = true)]
        sessions: Vec<PathBuf>,
    },
}

/// `ksi data export` options (kept together so review-aware options can join them).
#[derive(clap::Args)]
struct ExportArgs {
    /// `coco`, `panoptic`, `yolo` or `labelme`.
    #[arg(long)]
    format: String,
    /// Session folders.
    #[arg(required = true)]
    sessions: Vec<PathBuf>,
    /// Output folder (must be new or empty unless --overwrite).
    #[arg(long)]
    out: PathBuf,
    /// How images are placed: `copy` (default, self-contained), `hard` links or `sym` links.
    #[arg(long, default_value = "copy")]
    link: String,
    /// Replace a non-empty --out atomically (written beside it, then renamed).
    #[arg(long)]
    overwrite: bool,
    /// Leave out (and list) input frames that fail the checks instead of refusing the export.
    #[arg(long)]
    skip_invalid: bool,
    /// YOLO: a split plan from `ksi data split` (default: the same scene split, computed now).
    #[arg(long)]
    split: Option<PathBuf>,
    /// Review states to export: `accepted` (default: rejected and pending model/propagated
    /// proposals left out, counted), `reviewed` (also only frames with status reviewed) or `all`.
    #[arg(long, default_value = "accepted")]
    only: String,
}

impl ExportArgs {
    fn options(&self) -> Result<ksi_dataset::ExportOptions> {
        Ok(ksi_dataset::ExportOptions {
            link: ksi_dataset::LinkMode::parse(&self.link)?,
            overwrite: self.overwrite,
            skip_invalid: self.skip_invalid,
            review: ksi_dataset::ReviewFilter::parse(&self.only).map_err(|e| anyhow::anyhow!("--only: {e}"))?,
            ..ksi_dataset::ExportOptions::default()
        })
    }
}

/// `ksi data split` options.
#[derive(clap::Args)]
struct SplitArgs {
    /// Session folders.
    #[arg(required = true)]
    sessions: Vec<PathBuf>,
    /// Output plan.
    #[arg(long, default_value = "split.json")]
    out: PathBuf,
    /// Seed of the scene shuffle.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Ratios train,val,test.
    #[arg(long, value_delimiter = ',', default_value = "0.7,0.2,0.1")]
    ratios: Vec<f64>,
    /// Unit: `scene` (ground cells), `sequence` (whole sessions) or `month`.
    #[arg(long, default_value = "scene")]
    by: String,
    /// Side of a scene's ground cell in metres.
    #[arg(long, default_value_t = 5.0)]
    scene_size: f64,
    /// Smallest distance between frames of different splits in metres (closer frames are left out).
    #[arg(long, default_value_t = 2.0)]
    buffer: f64,
}

impl SplitArgs {
    fn options(&self) -> Result<ksi_dataset::SplitOptions> {
        let ratios: [f64; 3] =
            self.ratios.as_slice().try_into().map_err(|_| anyhow::anyhow!("--ratios needs three values train,val,test"))?;
        let by = match self.by.as_str() {
            "scene" => ksi_dataset::SplitBy::Scene,
            "sequence" => ksi_dataset::SplitBy::Sequence,
            "month" => ksi_dataset::SplitBy::Month,
            other => anyhow::bail!("--by `{other}`: expected scene, sequence or month"),
        };
        Ok(ksi_dataset::SplitOptions {
            seed: self.seed,
            ratios,
            by,
            scene_size_m: self.scene_size,
            buffer_m: self.buffer,
            ..ksi_dataset::SplitOptions::default()
        })
    }
}

#[derive(Subcommand)]
enum EvalCmd {
    /// Matching accuracy with and without KSI on pairs of frames of each session (month):
    /// consecutive frames by default, or by GT pose with --baseline / --cross-month. The paper's
    /// instance metric, keypoint precision (< 3 px with GT depth and poses), match counts and
    /// the match-domain table. Writes matching.md and matching.json with --out (and the
    /// baseline curve matching-baselines.png).
    Matching {
        /// Session folders (one column per month).
        #[arg(required = true)]
        sessions: Vec<PathBuf>,
        /// Output folder for matching.md / matching.json.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Use at most this many frames per session (0 = all).
        #[arg(long, default_value_t = 0)]
        frames: usize,
        /// Lowe ratio (1.0 = mutual nearest neighbour only).
        #[arg(long, default_value_t = 0.8)]
        ratio: f32,
        /// Extra alpha values for SIFT + KSI, comma separated.
        #[arg(long, value_delimiter = ',')]
        alphas: Vec<f32>,
        /// Add the ablation rows (KN/SN switches, concatenation, ORB append).
        #[arg(long)]
        ablation: bool,
        /// Blur radius (cells of the 128x128 grid) of the random-projection encoder's input
        /// (0 = the plain projection).
        #[arg(long, default_value_t = ksi_eval::DEFAULT_SMOOTHING)]
        smooth: usize,
        /// Add the paper's homogeneous two-pass matching rows (semantic vs semantic, background
        /// vs background).
        #[arg(long)]
        two_pass: bool,
        /// A trained ONNX mask encoder (`ksi train-encoder`): adds the AE rows next to RP.
        #[arg(long)]
        encoder: Option<PathBuf>,
        #[command(flatten)]
        pipeline: ksi_cli::mapper_cmd::PipelineArgs,
        /// Pair rule and its limits (default: consecutive frames).
        #[command(flatten)]
        pairing: ksi_cli::eval_pairing::PairingArgs,
    },
    /// Relative pose on consecutive frames, with and without KSI: chained TUM trajectories, RPE/APE (cm).
    Pose(ksi_cli::pose_cmd::PoseArgs),
    /// Map points scored against the GT depth of the session the map was built from: per
    /// class the median relative depth error, the share within 10 % and beyond 50 %, and the
    /// points below the ground.
    Map {
        /// The GT session of the map's month (its depth images are the GT; map images are
        /// matched to its frames by time stamp).
        session: PathBuf,
        /// The map.
        #[arg(long)]
        map: PathBuf,
        /// Also write the table here (Markdown, and its rows as JSON beside it).
        #[arg(long)]
        table: Option<PathBuf>,
    },
    /// A finished `ksi pipeline` run scored against the kept-aside GT: the model's mask AP per
    /// month, the map's points against GT depth, localisation per month (KSI and plain), and
    /// with --exact the same stages on the GT sessions' exact masks for the KSI gain side by
    /// side; writes eval.md and eval.json into the run folder.
    Pipeline(ksi_cli::pipeline::EvalArgs),
    /// Mask AP (COCO, IoU 0.50:0.95 and 0.50) per class of pre-labelled sessions against GT
    /// sessions (frames paired by time stamp): how good the segmentation model is.
    Masks {
        /// The GT session (exact masks).
        gt: PathBuf,
        /// Predicted sessions (`ksi segment`), each scored against the GT session.
        #[arg(required = true)]
        predicted: Vec<PathBuf>,
        /// Also write the table here (Markdown, and the reports as JSON beside it).
        #[arg(long)]
        table: Option<PathBuf>,
    },
    /// Localisation scored against GT from the per-query logs of finished `ksi-loc query` runs
    /// (one row per log and lane, plus the sequence rows of a --sequence run): the paper's
    /// table of several configurations or months from one command.
    Loc {
        /// The query sessions, e.g. one per month (poses.tum is the GT; world.json beside them
        /// gives the lanes); each log is scored against the session whose frames it holds.
        #[arg(required = true)]
        sessions: Vec<PathBuf>,
        /// Per-query logs (`ksi-loc query --log`); each file's stem names its rows.
        #[arg(long = "log", required = true)]
        logs: Vec<PathBuf>,
        /// Also write the table here (Markdown, and its rows as JSON beside it).
        #[arg(long)]
        table: Option<PathBuf>,
    },
}

#[derive(Subcommand)]
enum BenchCmd {
    /// Map build (images/s, stage times, DB bytes/image) and localisation (ms/query) on a generated world.
    Map(ksi_cli::bench_map::BenchMapArgs),
    /// SIFT/ORB extraction and MNN matching of consecutive frames of a session (`--json` for tools/bench_opencv.py).
    Features(ksi_cli::ksi_bench::FeaturesArgs),
    /// MNN + ratio matching of 2000 x 2000 synthetic descriptors (float L2 and binary Hamming).
    Match(ksi_cli::ksi_bench::MatchArgs),
    /// The per-image KSI step (1280x720, 2000 keypoints, 20 masks) with the paper's encoder through ksi-onnx.
    Ksi(ksi_cli::ksi_bench::KsiArgs),
    /// ALIKED/DISK extraction and LightGlue matching (ONNX exports) on tract and onnxruntime, with match quality on a session.
    Onnx(ksi_cli::bench_onnx::OnnxArgs),
    /// Time rendering of 640x360 frames (RGB + instances + depth), per month.
    Sim {
        /// Frames per month.
        #[arg(long, default_value_t = 20)]
        frames: usize,
        /// Months to time.
        #[arg(long, value_delimiter = ',', default_value = "march,september")]
        months: Vec<String>,
        /// World look: v2 (default) or v1.
        #[arg(long, default_value = "v2")]
        world: String,
        /// Samples per pixel along each axis (v2): 2 or 1.
        #[arg(long, default_value_t = 2)]
        supersample: u32,
    },
    /// SIFT keypoints per frame of sessions and their share on trunk/building masks.
    Keypoints {
        /// Session folders.
        #[arg(required = true)]
        sessions: Vec<PathBuf>,
        /// Use every N-th frame.
        #[arg(long, default_value_t = 1)]
        every: usize,
    },
    /// Ingest throughput: an MCAP of JPEG frames (one rendered vineyard frame, repeated) into a session.
    Ingest {
        /// Frames in the MCAP.
        #[arg(long, default_value_t = 300)]
        frames: usize,
        /// Image size WIDTHxHEIGHT.
        #[arg(long, default_value = "1280x720")]
        size: String,
        /// JPEG quality.
        #[arg(long, default_value_t = 90)]
        quality: u8,
    },
    /// Export throughput (images/s, wall and CPU time, median of --runs) of COCO, YOLO and COCO
    /// panoptic for a generated session.
    Export {
        /// Images in the session.
        #[arg(long, default_value_t = 1000)]
        images: usize,
        /// Instances per image.
        #[arg(long, default_value_t = 10)]
        instances: usize,
        /// Image size WIDTHxHEIGHT.
        #[arg(long, default_value = "1280x720")]
        size: String,
        /// Timed runs (the median is printed).
        #[arg(long, default_value_t = 5)]
        runs: usize,
    },
    /// Import throughput (images/s, wall and CPU time, median of --runs) of COCO and YOLO exports
    /// of a generated session (`--images 1 --size 4000x4000` is the large-image YOLO case).
    Import {
        /// Images in the session.
        #[arg(long, default_value_t = 100)]
        images: usize,
        /// Instances per image.
        #[arg(long, default_value_t = 10)]
        instances: usize,
        /// Image size WIDTHxHEIGHT.
        #[arg(long, default_value = "640x360")]
        size: String,
        /// Timed runs (the median is printed).
        #[arg(long, default_value_t = 5)]
        runs: usize,
    },
}

/// Parses `WIDTHxHEIGHT`.
fn parse_size(sz: &str) -> Result<(u32, u32)> {
    let (w, h) = sz.split_once('x').with_context(|| format!("`{sz}`: expected WIDTHxHEIGHT"))?;
    Ok((w.parse().with_context(|| format!("`{sz}`: bad width"))?, h.parse().with_context(|| format!("`{sz}`: bad height"))?))
}

#[derive(clap::Args)]
struct SimArgs {
    /// Months to generate, comma separated.
    #[arg(long, value_delimiter = ',')]
    months: Option<Vec<String>>,
    /// Random seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Output folder (one session per month inside).
    #[arg(long)]
    out: PathBuf,
    /// TOML file with simulator parameters (see the README for the keys).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Use the small quick world (24 m, 1 m spacing) as the base config.
    #[arg(long)]
    quick: bool,
    /// Loop length in metres.
    #[arg(long)]
    length: Option<f64>,
    /// Distance between frames in metres.
    #[arg(long)]
    spacing: Option<f64>,
    /// A camera at this frame rate (Hz) instead of a frame every `--spacing` metres: a robot's
    /// recording (thin it to keyframes at ingest with `--min-distance`).
    #[arg(long)]
    rate: Option<f64>,
    /// At most this many frames per month.
    #[arg(long)]
    frames: Option<usize>,
    /// Image size WIDTHxHEIGHT.
    #[arg(long)]
    size: Option<String>,
    /// Also write an MCAP recording (ROS2 CDR) per month: `<month>.mcap`, what a robot records
    /// (RTK pose on /odometry/gps, wheel odometry on /odom, GNSS fixes on /gps/fix, tf; no GT).
    #[arg(long)]
    mcap: bool,
    /// Also write a ROS 1 bag per month (`<month>.bag`), the same streams as `--mcap`.
    #[arg(long)]
    bag: bool,
    /// Image format: png or jpg.
    #[arg(long)]
    format: Option<String>,
    /// World look: v1 (default for now, the original look) or v2 (harder: see issue 13).
    #[arg(long)]
    world: Option<String>,
    /// Write human-polygon-quality masks (simplified outlines, vertices moved by up to 2 px)
    /// instead of the exact ones.
    #[arg(long)]
    realistic_labels: bool,
}

/// Parses `--world v1|v2` (also `1`, `2`).
fn parse_world(s: &str) -> Result<u32> {
    match s.trim().trim_start_matches(['v', 'V']) {
        "1" => Ok(1),
        "2" => Ok(2),
        _ => anyhow::bail!("--world `{s}`: expected v1 or v2"),
    }
}

fn parse_months(list: &[String]) -> Result<Vec<Month>> {
    list.iter().map(|m| Month::parse(m).with_context(|| format!("unknown month `{m}`"))).collect()
}

fn sim_config(a: &SimArgs) -> Result<SimConfig> {
    let mut c = match &a.config {
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            SimConfig::from_toml(&text).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?
        }
        None if a.quick => SimConfig::quick(),
        None => SimConfig::default(),
    };
    if let Some(m) = &a.months {
        c.months = parse_months(m)?;
    }
    if let Some(s) = a.seed {
        c.seed = s;
    }
    if let Some(l) = a.length {
        c.loop_length = l;
    }
    if let Some(s) = a.spacing {
        c.frame_spacing = s;
    }
    if let Some(r) = a.rate {
        c.camera_rate_hz = r;
    }
    if let Some(n) = a.frames {
        c.max_frames = n;
    }
    if let Some(sz) = &a.size {
        let (w, h) = sz.split_once('x').with_context(|| format!("--size `{sz}`: expected WIDTHxHEIGHT"))?;
        c.width = w.parse().with_context(|| format!("--size `{sz}`: bad width"))?;
        c.height = h.parse().with_context(|| format!("--size `{sz}`: bad height"))?;
    }
    if a.mcap {
        c.mcap = true;
    }
    if a.bag {
        c.bag = true;
    }
    if let Some(f) = &a.format {
        c.image_format = f.clone();
    }
    if let Some(w) = &a.world {
        c.world_version = parse_world(w)?;
    }
    if a.realistic_labels {
        c.realistic_labels = true;
    }
    c.validate().map_err(|e| anyhow::anyhow!(e))?;
    Ok(c)
}

fn run(cli: Cli) -> Result<()> {
    match cli.cmd {
        Cmd::Sim(a) => {
            let c = sim_config(&a)?;
            let t = std::time::Instant::now();
            let s = ksi_sim::write_world(&c, &a.out, true)?;
            for (m, dir, n) in &s.sessions {
                println!("{:>10}: {n} frames -> {}", m.name(), dir.display());
            }
            let counts: Vec<String> = s.instances.iter().map(|(c, n)| format!("{c} {n}")).collect();
            println!("instances: {}", counts.join(", "));
            println!("done in {:.1} s", t.elapsed().as_secs_f64());
            Ok(())
        }
        Cmd::Demo { out, seed } => demo::run(&out, seed),
        Cmd::Segment(a) => ksi_cli::segment::run(&a),
        Cmd::Pipeline(a) => {
            let text = ksi_cli::pipeline::run(&a)?;
            println!("{text}");
            Ok(())
        }
        Cmd::Validate { sessions } => {
            for s in &sessions {
                let r = ksi_cli::validate_session(s)?;
                println!(
                    "{}: ok ({} frames, {} depth, {} annotation files, {} instances, poses: {})",
                    s.display(),
                    r.frames,
                    r.depth,
                    r.annotations,
                    r.instances,
                    if r.poses { "yes" } else { "no" }
                );
            }
            Ok(())
        }
        Cmd::ContactSheet { sessions, frame, out, tile_width } => {
            sheet::contact_sheet(&sessions, frame, tile_width, &out)?;
            println!("wrote {}", out.display());
            Ok(())
        }
        Cmd::Data { what } => {
            let text = match what {
                DataCmd::Info { file } => ksi_record::info_cmd(&file)?,
                DataCmd::Ingest {
                    file,
                    out,
                    image_topic,
                    camera_info_topic,
                    depth_topic,
                    odometry_topic,
                    gps_topic,
                    wheel_odometry_topic,
                    datum,
                    month,
                    stride,
                    min_distance,
                    on_bad_frame,
                    overwrite,
                } => {
                    let topics = ksi_record::TopicOverrides {
                        image: image_topic,
                        camera_info: camera_info_topic,
                        depth: depth_topic,
                        odometry: odometry_topic,
                        gps: gps_topic,
                        wheel_odometry: wheel_odometry_topic,
                        ..Default::default()
                    };
                    let opts = ksi_record::IngestOptions {
                        topics,
                        datum: datum.as_deref().map(ksi_record::GeoOrigin::parse).transpose()?,
                        month,
                        stride,
                        min_distance,
                        overwrite,
                        on_bad_frame: ksi_record::BadFrame::parse(&on_bad_frame)?,
                        progress: true,
                        ..Default::default()
                    };
                    ksi_record::ingest_cmd(&file, &out, &opts)?
                }
                DataCmd::Export(a) => ksi_dataset::export_cmd(&a.format, &a.sessions, &a.out, &a.options()?, a.split.as_deref())?,
                DataCmd::Import { format, input, out, images, class_map } => {
                    ksi_dataset::import_cmd_with_map(&format, &input, &out, images.as_deref(), &class_map)?
                }
                DataCmd::Validate { format, path } => ksi_dataset::validate_cmd(&format, &path)?,
                DataCmd::Propagate { session, from, steps } => ksi_eval::propagation::propagate_cmd(&session, from, steps)?,
                DataCmd::Stats { sessions, png } => {
                    let st = ksi_dataset::summary(&sessions.iter().map(PathBuf::as_path).collect::<Vec<_>>())?;
                    let mut text = st.to_string();
                    if let Some(p) = png {
                        let (w, h) = ksi_eval::plot::write_stats_png(&st, &p)?;
                        text.push_str(&format!("\nwrote {} ({w}x{h}): {}", p.display(), ksi_eval::plot::STATS_CAPTION));
                    }
                    text
                }
                DataCmd::Split(a) => ksi_dataset::split_cmd(&a.sessions, &a.out, &a.options()?)?,
                DataCmd::Dups { sessions } => ksi_dataset::dups_cmd(&sessions)?,
            };
            println!("{text}");
            Ok(())
        }
        Cmd::Eval {
            what: EvalCmd::Matching { sessions, out, frames, ratio, alphas, ablation, smooth, two_pass, encoder, pipeline, pairing },
        } => {
            let mut opts = ksi_eval::EvalOptions { frames_limit: frames, progress: true, ..ksi_eval::EvalOptions::default() };
            opts.pipeline = pipeline.eval_pipeline()?;
            opts.pairing = pairing.rule()?;
            opts.trained_encoder = encoder.as_deref().map(ksi_cli::encoder_cmd::load_trained_encoder).transpose()?;
            opts.matching.ratio = ratio;
            opts.encoder.smoothing = smooth;
            let trained = opts.trained_encoder.is_some();
            let opts = opts.with_variants(&ksi_eval::Variants {
                alphas,
                normalisation: ablation,
                concat: ablation,
                orb_append: ablation,
                trained,
                two_pass,
            });
            let mut md = ksi_eval::eval_matching_cmd_with(&sessions, out.as_deref(), &opts)?;
            if trained {
                md = format!("{md}\n{}", ksi_cli::encoder_cmd::stability_section(&sessions, &opts, out.as_deref())?);
            }
            println!("{md}");
            Ok(())
        }
        Cmd::Eval { what: EvalCmd::Pose(a) } => {
            println!("{}", a.run()?);
            Ok(())
        }
        Cmd::Eval { what: EvalCmd::Map { session, map, table } } => {
            println!("{}", ksi_eval::map::eval_map_cmd(&session, &map, table.as_deref())?);
            Ok(())
        }
        Cmd::Eval { what: EvalCmd::Pipeline(a) } => {
            println!("{}", ksi_cli::pipeline::evaluate(&a)?);
            Ok(())
        }
        Cmd::Eval { what: EvalCmd::Masks { gt, predicted, table } } => {
            let reports = predicted.iter().map(|p| ksi_eval::masks::mask_ap(&gt, p)).collect::<Result<Vec<_>>>()?;
            let md = ksi_eval::masks::mask_ap_markdown(&reports);
            if let Some(t) = &table {
                ksi_core::io::write_atomic(t, md.as_bytes())?;
                ksi_core::io::write_json_atomic(&t.with_extension("json"), &reports)?;
            }
            println!("{md}");
            Ok(())
        }
        Cmd::Eval { what: EvalCmd::Loc { sessions, logs, table } } => {
            println!("{}", ksi_eval::loc::eval_loc_cmd(&sessions, &logs, table.as_deref())?);
            Ok(())
        }
        Cmd::Bench { what: BenchCmd::Map(a) } => {
            println!("{}", a.run()?);
            Ok(())
        }
        Cmd::TrainEncoder(args) => {
            println!("{}", ksi_cli::encoder_cmd::train_encoder_cmd(&args)?);
            Ok(())
        }
        Cmd::Bench { what: BenchCmd::Features(a) } => ksi_cli::ksi_bench::print(ksi_cli::ksi_bench::features(&a.session, a.frames, a.json)),
        Cmd::Bench { what: BenchCmd::Match(a) } => ksi_cli::ksi_bench::print(ksi_cli::ksi_bench::matching(a.n, a.reps)),
        Cmd::Bench { what: BenchCmd::Ksi(a) } => ksi_cli::ksi_bench::print(ksi_cli::ksi_bench::ksi(a.encoder.as_deref(), a.reps)),
        Cmd::Bench { what: BenchCmd::Onnx(a) } => ksi_cli::ksi_bench::print(ksi_cli::bench_onnx::onnx(&a)),
        Cmd::Bench { what: BenchCmd::Sim { frames, months, world, supersample } } => {
            bench::sim(frames, &parse_months(&months)?, parse_world(&world)?, supersample)
        }
        Cmd::Bench { what: BenchCmd::Ingest { frames, size, quality } } => {
            let (w, h) = parse_size(&size)?;
            ksi_cli::bench_data::ingest(frames, w, h, quality)
        }
        Cmd::Bench { what: BenchCmd::Export { images, instances, size, runs } } => {
            let (w, h) = parse_size(&size)?;
            ksi_cli::bench_data::export(images, instances, w, h, runs)
        }
        Cmd::Bench { what: BenchCmd::Import { images, instances, size, runs } } => {
            let (w, h) = parse_size(&size)?;
            ksi_cli::bench_data::import(images, instances, w, h, runs)
        }
        Cmd::Bench { what: BenchCmd::Keypoints { sessions, every } } => {
            for s in &sessions {
                bench::keypoints(s, every)?;
            }
            Ok(())
        }
    }
}

fn main() -> ExitCode {
    ksi_core::pipe::exit_quietly_on_broken_pipe();
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
