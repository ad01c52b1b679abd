//! `ksi pipeline`: a robot's recordings to localised poses, with a trained segmenter and no
//! ground truth.
//!
//! In: recordings (MCAP or ROS 1 bags, one per month, named by month: `march.mcap`, ...; or
//! folders holding them), the month the map is built from, a YOLO-seg ONNX model (optional:
//! without one the map and the queries use the plain descriptors and bag-of-words retrieval).
//! Out, in `--out`:
//!
//! | path | what |
//! | --- | --- |
//! | `sessions/<month>/` | the ingested session (`ksi data ingest`: images, the recording's own poses, `gnss.csv`, `odometry.tum`), then the model's masks (`ksi segment --overwrite`) |
//! | `map.sqlite` | the map of the map month (`ksi-map build`) from the model's masks and the recording's poses |
//! | `map-plain.sqlite` | the same map matched without KSI (only with a model), for the plain baseline |
//! | `loc/<month>.tum`, `.jsonl`, `.md` | each later month localised (`ksi-loc query --prior gnss --sequence`; with KSI when there is a model), its poses, log and table |
//! | `loc/<month>-plain.*` | the same with the plain descriptors against `map-plain.sqlite` (only with a model: the KSI gain is the difference) |
//! | `report.md`, `pipeline.json` | what ran, on which files, with the wall and CPU time of every stage |
//!
//! One function per stage ([`ingest`], [`segment`], [`build_map`], [`localise`]), each the
//! library call the separate command makes, so the pipeline is exactly the documented sequence of
//! commands. Nothing here reads a simulator's ground truth: the inputs are the recordings and the
//! model, and `pipeline.json` lists every input file. The localisation tables compare against the
//! poses the recording itself carries (its `/odometry/gps`, an RTK-GNSS/INS pose on a robot that
//! has one); `ksi eval pipeline` scores everything against kept-aside ground truth afterwards.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Parser;
use serde::Serialize;

use crate::bench::process_cpu_s;
use crate::mapper_cmd::{BuildArgs, QueryArgs};

/// Arguments of `ksi pipeline`.
#[derive(clap::Args, Debug, Clone)]
pub struct RunArgs {
    /// Recordings (`.mcap` or `.bag`, one per month, named by month), or folders holding them.
    #[arg(required = true)]
    pub recordings: Vec<PathBuf>,
    /// The recording (file stem) the map is built from.
    #[arg(long, default_value = "march")]
    pub map_month: String,
    /// YOLO-seg ONNX model (ultralytics export) that pre-labels every frame; without it the
    /// pipeline runs with plain descriptors only.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Map the model's class names to the suite's (`ksi segment --class-map`).
    #[arg(long, default_value = "")]
    pub class_map: String,
    /// Confidence threshold of the model.
    #[arg(long, default_value_t = 0.25)]
    pub conf: f32,
    /// Output folder (must not exist or be empty).
    #[arg(long)]
    pub out: PathBuf,
    /// Keep every N-th image of each recording.
    #[arg(long, default_value_t = 1)]
    pub stride: usize,
    /// Keep an image only this many metres (by the recording's poses) after the last one kept:
    /// keyframes from a camera recording at its frame rate (0 = every image).
    #[arg(long, default_value_t = 0.0)]
    pub min_distance: f64,
    /// Geodetic origin of the map frame `lat,lon[,alt]` (default: the recording's metadata).
    #[arg(long)]
    pub datum: Option<String>,
    /// Retrieval where the GNSS prior drops out: layout (from the model's masks), vlad or bow.
    #[arg(long, default_value = "layout")]
    pub retrieval: String,
    /// Map images retrieved per query.
    #[arg(long, default_value_t = 10)]
    pub top_k: usize,
    /// No progress bars.
    #[arg(long)]
    pub quiet: bool,
}

/// Wall and CPU time of one stage on one item.
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct StageTime {
    /// `ingest`, `segment`, `map`, `localise`.
    pub stage: String,
    /// The month (session) it ran on.
    pub item: String,
    /// Frames it handled.
    pub frames: usize,
    /// Wall-clock seconds.
    pub wall_s: f64,
    /// CPU seconds of the process, all threads.
    pub cpu_s: f64,
}

/// One input file, as `pipeline.json` lists it.
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct InputFile {
    /// Path as given.
    pub path: PathBuf,
    /// Size in bytes.
    pub bytes: u64,
    /// `recording` or `model`.
    pub role: String,
}

/// What one run did: `pipeline.json`.
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct PipelineReport {
    /// Always `ksi-pipeline`.
    pub format: String,
    /// Every file the pipeline read (the recordings and the model; nothing else).
    pub inputs: Vec<InputFile>,
    /// The map month.
    pub map_month: String,
    /// Months localised against the map.
    pub query_months: Vec<String>,
    /// Whether a segmentation model pre-labelled the frames (KSI on).
    pub ksi: bool,
    /// Retrieval where the GNSS prior drops out (`--retrieval`).
    pub retrieval: String,
    /// Map images retrieved per query (`--top-k`).
    pub top_k: usize,
    /// Stage times in run order.
    pub stages: Vec<StageTime>,
    /// Each stage's own summary text, by `stage/month`.
    pub summaries: Vec<(String, String)>,
}

fn timed<T>(stage: &str, item: &str, times: &mut Vec<StageTime>, f: impl FnOnce() -> Result<(T, usize)>) -> Result<T> {
    let (w, c) = (Instant::now(), process_cpu_s());
    let (out, frames) = f()?;
    times.push(StageTime { stage: stage.into(), item: item.into(), frames, wall_s: w.elapsed().as_secs_f64(), cpu_s: process_cpu_s() - c });
    Ok(out)
}

/// The recordings named by `paths` (folders expanded to their `.mcap` / `.bag` files), by stem.
pub fn find_recordings(paths: &[PathBuf]) -> Result<Vec<(String, PathBuf)>> {
    let is_rec = |p: &Path| matches!(p.extension().and_then(|e| e.to_str()), Some("mcap" | "bag"));
    let mut files = Vec::new();
    for p in paths {
        if p.is_dir() {
            let mut inside: Vec<PathBuf> = std::fs::read_dir(p)
                .with_context(|| format!("{}", p.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| f.is_file() && is_rec(f))
                .collect();
            if inside.is_empty() {
                bail!("{}: no .mcap or .bag recording in this folder", p.display());
            }
            inside.sort();
            files.extend(inside);
        } else if p.is_file() {
            files.push(p.clone());
        } else {
            bail!("{}: no such recording or folder", p.display());
        }
    }
    let mut out: Vec<(String, PathBuf)> = Vec::new();
    for f in files {
        let stem = f.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        if let Some((_, other)) = out.iter().find(|(s, _)| *s == stem) {
            bail!("{} and {} are both named `{stem}`: one recording per month name", other.display(), f.display());
        }
        out.push((stem, f));
    }
    Ok(out)
}

/// Stage 1: one recording -> a session (the recording's poses, GNSS and wheel odometry).
pub fn ingest(recording: &Path, session: &Path, name: &str, a: &RunArgs) -> Result<ksi_record::IngestSummary> {
    let month = ksi_sim::Month::ALL.iter().find(|m| m.name() == name).map(|m| m.name().to_string());
    let opts = ksi_record::IngestOptions {
        stride: a.stride,
        min_distance: a.min_distance,
        datum: a.datum.as_deref().map(ksi_record::GeoOrigin::parse).transpose()?,
        name: Some(name.into()),
        month,
        progress: !a.quiet,
        ..Default::default()
    };
    ksi_record::ingest(recording, session, &opts).with_context(|| format!("ingesting {}", recording.display()))
}

/// Stage 2: the model's masks into every frame of a session (replacing what is there).
pub fn segment(session: &Path, model: &ksi_onnx::yolo::YoloSeg, progress: bool) -> Result<ksi_onnx::segment::SegmentReport> {
    ksi_onnx::segment::segment_session(session, model, ksi_onnx::segment::MergeMode::Overwrite, progress)
        .with_context(|| format!("segmenting {}", session.display()))
}

#[derive(Parser)]
struct BuildCli {
    #[command(flatten)]
    a: BuildArgs,
}

#[derive(Parser)]
struct QueryCli {
    #[command(flatten)]
    a: QueryArgs,
}

fn os(s: impl AsRef<std::ffi::OsStr>) -> std::ffi::OsString {
    s.as_ref().to_os_string()
}

/// Stage 3: the map of one session, with `ksi-map build`'s defaults (KSI on with masks).
pub fn build_map(session: &Path, map: &Path, ksi: bool, quiet: bool) -> Result<String> {
    let mut args = vec![os("ksi-map"), os(session), os("--map"), os(map)];
    if !ksi {
        args.push(os("--no-ksi"));
    }
    if quiet {
        args.push(os("--quiet"));
    }
    BuildCli::try_parse_from(args)?.a.run()
}

/// The query settings a run passes to every localisation (`RunArgs`' own, and `ksi eval
/// pipeline --exact` repeats them from `pipeline.json`).
#[derive(Debug, Clone)]
pub struct QuerySettings {
    /// `--retrieval`.
    pub retrieval: String,
    /// `--top-k`.
    pub top_k: usize,
    /// No progress bars.
    pub quiet: bool,
}

/// Stage 4: one later month localised against the map, with the session's GNSS as the prior and
/// its wheel odometry for the sequence (where the session has them), with KSI or plain
/// descriptors; outputs are named `name` in `loc_dir`. Where the GNSS prior drops out, layout
/// retrieval needs instance masks: a session without any (no model, or a model that predicts
/// nothing) falls back to bag of words. KSI and plain runs of one session use the same retrieval,
/// so their difference is the descriptors'.
pub fn localise(session: &Path, map: &Path, loc_dir: &Path, name: &str, ksi: bool, q: &QuerySettings) -> Result<String> {
    let s = ksi_core::Session::open(session)?;
    let has_gnss = s.gnss_path().exists();
    let has_odometry = s.odometry_path().exists();
    let mut masks = false;
    for i in 0..s.len() {
        if s.read_annotations(i)?.is_some_and(|a| !a.instances.is_empty()) {
            masks = true;
            break;
        }
    }
    let retrieval = if q.retrieval == "layout" && !masks { "bow".to_string() } else { q.retrieval.clone() };
    let mut args = vec![
        os("ksi-loc"),
        os(session),
        os("--map"),
        os(map),
        os("--out"),
        os(loc_dir.join(format!("{name}.tum"))),
        os("--table"),
        os(loc_dir.join(format!("{name}.md"))),
        os("--prior"),
        os(if has_gnss { "gnss" } else { "none" }),
        os("--retrieval"),
        os(retrieval),
        os("--top-k"),
        os(q.top_k.to_string()),
    ];
    if has_odometry {
        args.push(os("--sequence"));
    }
    if !ksi {
        args.push(os("--no-ksi"));
    }
    if q.quiet {
        args.push(os("--quiet"));
    }
    let mut notes = String::new();
    if q.retrieval == "layout" && !masks {
        notes.push_str("note: no instance masks in the session: bag-of-words retrieval where the GNSS prior drops out\n");
    }
    if !has_gnss {
        notes.push_str("note: no gnss.csv (no NavSatFix in the recording, or no datum): retrieval without a prior\n");
    }
    if !has_odometry {
        notes.push_str("note: no odometry.tum (no wheel odometry in the recording): single-frame localisation only\n");
    }
    Ok(notes + &QueryCli::try_parse_from(args)?.a.run()?)
}

fn input(path: &Path, role: &str) -> Result<InputFile> {
    let bytes = std::fs::metadata(path).with_context(|| format!("{}", path.display()))?.len();
    Ok(InputFile { path: path.to_path_buf(), bytes, role: role.into() })
}

/// Runs the whole path; returns the report text (also written to `report.md`).
pub fn run(a: &RunArgs) -> Result<String> {
    let recordings = find_recordings(&a.recordings)?;
    if !recordings.iter().any(|(s, _)| *s == a.map_month) {
        bail!(
            "--map-month {}: no recording of that name among {}",
            a.map_month,
            recordings.iter().map(|(s, _)| s.as_str()).collect::<Vec<_>>().join(", ")
        );
    }
    if a.out.exists() && std::fs::read_dir(&a.out).map(|mut d| d.next().is_some()).unwrap_or(true) {
        bail!("--out {}: exists and is not empty (a pipeline never writes into an earlier run)", a.out.display());
    }
    let mut inputs: Vec<InputFile> = recordings.iter().map(|(_, p)| input(p, "recording")).collect::<Result<_>>()?;
    let model = match &a.model {
        Some(p) => {
            inputs.push(input(p, "model")?);
            let map = ksi_onnx::yolo::ClassMap::parse(&a.class_map).map_err(|e| anyhow::anyhow!("--class-map: {e}"))?;
            let options = ksi_onnx::yolo::YoloOptions { conf: a.conf, ..Default::default() };
            Some(ksi_onnx::yolo::YoloSeg::load_with_map(p, &map)?.with_options(options))
        }
        None => None,
    };
    let (sessions_dir, loc_dir) = (a.out.join("sessions"), a.out.join("loc"));
    std::fs::create_dir_all(&loc_dir).with_context(|| format!("{}", loc_dir.display()))?;
    let mut times = Vec::new();
    let mut summaries = Vec::new();

    for (name, rec) in &recordings {
        let dir = sessions_dir.join(name);
        let s = timed("ingest", name, &mut times, || {
            let s = ingest(rec, &dir, name, a)?;
            let n = s.frames;
            Ok((s, n))
        })?;
        summaries.push((format!("ingest/{name}"), s.to_string()));
        if let Some(m) = &model {
            let r = timed("segment", name, &mut times, || {
                let r = segment(&dir, m, !a.quiet)?;
                let n = r.images;
                Ok((r, n))
            })?;
            summaries.push((
                format!("segment/{name}"),
                format!(
                    "{} images, {} instances predicted, {} detections with an empty mask not written",
                    r.images, r.predicted, r.empty_masks
                ),
            ));
        }
    }
    let ksi = model.is_some();
    let map = a.out.join("map.sqlite");
    let map_session = sessions_dir.join(&a.map_month);
    let map_frames = ksi_core::Session::open(&map_session)?.len();
    let text = timed("map", &a.map_month, &mut times, || Ok((build_map(&map_session, &map, ksi, a.quiet)?, map_frames)))?;
    summaries.push((format!("map/{}", a.map_month), text));
    // The plain baseline gets its own map, matched without KSI: a map whose tracks KSI built is
    // not the plain pipeline's (poor masks make fewer, shorter tracks).
    let map_plain = a.out.join("map-plain.sqlite");
    if ksi {
        let text = timed("map-plain", &a.map_month, &mut times, || Ok((build_map(&map_session, &map_plain, false, a.quiet)?, map_frames)))?;
        summaries.push((format!("map-plain/{}", a.map_month), text));
    }
    let q = QuerySettings { retrieval: a.retrieval.clone(), top_k: a.top_k, quiet: a.quiet };
    let mut query_months = Vec::new();
    for (name, _) in recordings.iter().filter(|(s, _)| *s != a.map_month) {
        let dir = sessions_dir.join(name);
        let frames = ksi_core::Session::open(&dir)?.len();
        let text = timed("localise", name, &mut times, || Ok((localise(&dir, &map, &loc_dir, name, ksi, &q)?, frames)))?;
        summaries.push((format!("localise/{name}"), text));
        if ksi {
            let plain = format!("{name}-plain");
            let text =
                timed("localise-plain", name, &mut times, || Ok((localise(&dir, &map_plain, &loc_dir, &plain, false, &q)?, frames)))?;
            summaries.push((format!("localise-plain/{name}"), text));
        }
        query_months.push(name.clone());
    }
    let report = PipelineReport {
        format: "ksi-pipeline".into(),
        inputs,
        map_month: a.map_month.clone(),
        query_months,
        ksi,
        retrieval: a.retrieval.clone(),
        top_k: a.top_k,
        stages: times,
        summaries,
    };
    ksi_core::io::write_json_atomic(&a.out.join("pipeline.json"), &report)?;
    let md = report_markdown(&report);
    ksi_core::io::write_atomic(&a.out.join("report.md"), md.as_bytes())?;
    Ok(md)
}

/// `report.md`: inputs, the stage times, then every stage's summary.
pub fn report_markdown(r: &PipelineReport) -> String {
    let mut s = String::from("# ksi pipeline\n\n");
    s.push_str(&format!(
        "Map from `{}`, localised: {}. KSI: {}. The localisation tables compare against the poses each recording carries (no simulator ground truth is read; `ksi eval pipeline` scores against it).\n\n",
        r.map_month,
        if r.query_months.is_empty() { "none".to_string() } else { r.query_months.join(", ") },
        if r.ksi { "on (the model's masks)" } else { "off (no model)" }
    ));
    s.push_str("## Inputs\n\n| file | role | bytes |\n|---|---|---|\n");
    for i in &r.inputs {
        s.push_str(&format!("| `{}` | {} | {} |\n", i.path.display(), i.role, i.bytes));
    }
    s.push_str("\n## Stages\n\n| stage | month | frames | wall s | CPU s | frames/s |\n|---|---|---|---|---|---|\n");
    for t in &r.stages {
        let rate = if t.wall_s > 0.0 { t.frames as f64 / t.wall_s } else { 0.0 };
        s.push_str(&format!("| {} | {} | {} | {:.1} | {:.1} | {:.2} |\n", t.stage, t.item, t.frames, t.wall_s, t.cpu_s, rate));
    }
    for (k, text) in &r.summaries {
        s.push_str(&format!("\n## {k}\n\n```\n{}\n```\n", text.trim_end()));
    }
    s
}

/// Arguments of `ksi eval pipeline`.
#[derive(clap::Args, Debug, Clone)]
pub struct EvalArgs {
    /// The output folder of a finished `ksi pipeline` run.
    pub run: PathBuf,
    /// The kept-aside ground truth: the folder with one session per month (`ksi sim --out`).
    #[arg(long)]
    pub gt: PathBuf,
    /// Also run the map and the queries on the ground-truth sessions with their exact masks
    /// (in `<run>/eval-exact/`), for the KSI gain with exact masks next to the predicted ones.
    #[arg(long)]
    pub exact: bool,
    /// No progress bars.
    #[arg(long)]
    pub quiet: bool,
}

/// The `all` rows (single frame, sequence) of one log scored against a GT session.
fn all_rows(log: &Path, gt: &Path, label: &str) -> Result<Vec<ksi_eval::loc::LocRow>> {
    let s = ksi_core::Session::open(gt)?;
    let poses = s.read_poses()?.with_context(|| format!("{}: no poses.tum", gt.display()))?;
    let world = ksi_eval::world::WorldInfo::find(gt)?;
    let (single, seq) = ksi_eval::loc::read_log(log)?;
    let poses = ksi_eval::loc::gt_by_query_frame(&s, &poses, &single)
        .with_context(|| format!("{}: a query's time stamp is not a frame of {}", log.display(), gt.display()))?;
    let mut rows: Vec<ksi_eval::loc::LocRow> = Vec::new();
    let pick = |rows: Vec<ksi_eval::loc::LocRow>| rows.into_iter().filter(|r| r.group == "all").collect::<Vec<_>>();
    rows.extend(pick(ksi_eval::loc::loc_rows(label, &single, &ksi_eval::loc::score_queries(&single, Some(&poses), world.as_ref()))));
    if let Some(q) = seq {
        let l = format!("{label}, sequence");
        rows.extend(pick(ksi_eval::loc::loc_rows(&l, &q, &ksi_eval::loc::score_queries(&q, Some(&poses), world.as_ref()))));
    }
    Ok(rows)
}

/// One line of the KSI-gain table.
#[derive(Debug, Clone, Serialize)]
pub struct GainRow {
    /// Query month.
    pub month: String,
    /// `predicted` (the model's masks) or `exact` (the simulator's).
    pub masks: String,
    /// `single frame` or `sequence`.
    pub mode: String,
    /// Recall at 0.5 / 1 / 5 m with the plain descriptors.
    pub plain: [f64; 3],
    /// The same with KSI.
    pub ksi: [f64; 3],
    /// Confident poses more than 2 m off: plain, KSI.
    pub wrong_2m: [usize; 2],
}

/// What `ksi eval pipeline` measured: `eval.json`.
#[derive(Debug, Clone, Serialize)]
pub struct PipelineEval {
    /// The model's mask AP per month.
    pub masks: Vec<ksi_eval::masks::MaskApReport>,
    /// The localisation rows (`all` lanes) of every log, scored against GT.
    pub localisation: Vec<ksi_eval::loc::LocRow>,
    /// The KSI gain per month, mode and mask source.
    pub gain: Vec<GainRow>,
}

fn gain_rows(month: &str, masks: &str, ksi: &[ksi_eval::loc::LocRow], plain: &[ksi_eval::loc::LocRow]) -> Vec<GainRow> {
    ksi.iter()
        .zip(plain)
        .map(|(k, p)| GainRow {
            month: month.into(),
            masks: masks.into(),
            mode: if k.config.ends_with(", sequence") { "sequence".into() } else { "single frame".into() },
            plain: p.recall,
            ksi: k.recall,
            wrong_2m: [p.wrong_2m, k.wrong_2m],
        })
        .collect()
}

/// The GT session `gt` restricted to the frames of the run's session `run` (matched by time
/// stamp): `gt` itself when the run kept every frame, else a session at `out` holding just those
/// frames (images, depth and annotations hard-linked, or copied where links fail; poses.tum and
/// odometry.tum cut to them; gnss.csv and world.json as they are).
fn gt_keyframes(gt: &Path, run: &Path, out: &Path) -> Result<PathBuf> {
    let (g, r) = (ksi_core::Session::open(gt)?, ksi_core::Session::open(run)?);
    let stamps: Vec<f64> = g.meta.frames.iter().map(|f| f.timestamp).collect();
    let mut keep = Vec::with_capacity(r.len());
    for f in &r.meta.frames {
        let i = ksi_eval::loc::frame_at_stamp(&stamps, f.timestamp).with_context(|| {
            format!("{}: frame {} (stamp {:.6}) is not a frame of the GT session {}", run.display(), f.image, f.timestamp, gt.display())
        })?;
        keep.push(i);
    }
    if keep.len() == g.len() && keep.iter().enumerate().all(|(k, &i)| k == i) {
        return Ok(gt.to_path_buf());
    }
    if out.exists() {
        std::fs::remove_dir_all(out).with_context(|| format!("{}", out.display()))?;
    }
    let link = |rel: &str| -> Result<()> {
        let (src, dst) = (gt.join(rel), out.join(rel));
        if !src.exists() {
            return Ok(());
        }
        if let Some(d) = dst.parent() {
            std::fs::create_dir_all(d).with_context(|| format!("{}", d.display()))?;
        }
        if std::fs::hard_link(&src, &dst).is_err() {
            std::fs::copy(&src, &dst).with_context(|| format!("copying {} to {}", src.display(), dst.display()))?;
        }
        Ok(())
    };
    let mut meta = g.meta.clone();
    meta.frames.clear();
    for &i in &keep {
        let f = g.meta.frames[i].clone();
        link(&f.image)?;
        if let Some(d) = &f.depth {
            link(d)?;
        }
        let ann = g.annotation_path(i);
        if let Ok(rel) = ann.strip_prefix(gt) {
            link(&rel.to_string_lossy())?;
        }
        let (w, h) = g.meta.frame_size(i);
        meta.push_frame_sized(f, w, h);
    }
    std::fs::create_dir_all(out).with_context(|| format!("{}", out.display()))?;
    let sub = ksi_core::Session::create(out, meta)?;
    if let Some(p) = g.read_poses()? {
        sub.write_poses(&keep.iter().filter_map(|&i| p.get(i).cloned()).collect::<Vec<_>>())?;
    }
    if let Some(o) = g.read_odometry()?
        && o.len() == g.len()
    {
        let cut: Vec<_> = keep.iter().map(|&i| o[i].clone()).collect();
        ksi_core::pose::write_tum(&sub.odometry_path(), &cut)?;
    }
    link(ksi_core::session::GNSS_FILE)?;
    if let Some(w) = [gt.join("world.json"), gt.parent().map(|p| p.join("world.json")).unwrap_or_default()].iter().find(|p| p.exists()) {
        std::fs::copy(w, out.join("world.json")).with_context(|| format!("{}", w.display()))?;
    }
    Ok(out.to_path_buf())
}

/// `ksi eval pipeline`: a finished run scored against the kept-aside GT; writes `eval.md` and
/// `eval.json` into the run folder and returns the Markdown.
pub fn evaluate(e: &EvalArgs) -> Result<String> {
    let rp = e.run.join("pipeline.json");
    let report: PipelineReport = serde_json::from_slice(&std::fs::read(&rp).with_context(|| format!("{}", rp.display()))?)
        .with_context(|| format!("{}: not a ksi pipeline report", rp.display()))?;
    let gt_of = |m: &str| e.gt.join(m);
    for m in std::iter::once(&report.map_month).chain(&report.query_months) {
        if !gt_of(m).join(ksi_core::session::SESSION_FILE).exists() {
            bail!("--gt {}: no ground-truth session `{m}` (the run has it)", e.gt.display());
        }
    }
    let mut md = String::from("# ksi eval pipeline\n\n");
    md.push_str(&format!(
        "The run `{}` scored against the ground truth in `{}`: the model's masks, the map's points and the localisation.\n\n",
        e.run.display(),
        e.gt.display()
    ));
    // The model's masks.
    let mut masks = Vec::new();
    if report.ksi {
        for m in std::iter::once(&report.map_month).chain(&report.query_months) {
            masks.push(ksi_eval::masks::mask_ap(&gt_of(m), &e.run.join("sessions").join(m))?);
        }
        md.push_str("## The model's masks (COCO mask AP)\n\n");
        md.push_str(&ksi_eval::masks::mask_ap_markdown(&masks));
    }
    // The map's points against GT depth.
    md.push_str("\n## Map points against GT depth\n\n");
    for name in ["map.sqlite", "map-plain.sqlite"] {
        let path = e.run.join(name);
        if path.exists() {
            let depth = ksi_eval::map::map_depth_report(&path, &gt_of(&report.map_month))?;
            md.push_str(&format!("`{name}`:\n\n{}\n", ksi_eval::map::map_depth_markdown(&depth)));
        }
    }
    // Localisation, predicted masks.
    let mut loc = Vec::new();
    let mut gain = Vec::new();
    for m in &report.query_months {
        let k = all_rows(
            &e.run.join("loc").join(format!("{m}.jsonl")),
            &gt_of(m),
            &format!("{m}, {}", if report.ksi { "KSI" } else { "plain" }),
        )?;
        if report.ksi {
            let p = all_rows(&e.run.join("loc").join(format!("{m}-plain.jsonl")), &gt_of(m), &format!("{m}, plain"))?;
            gain.extend(gain_rows(m, "predicted", &k, &p));
            loc.extend(p);
        }
        loc.extend(k);
    }
    // Exact masks: the same stages on the GT sessions.
    if e.exact {
        let dir = e.run.join("eval-exact");
        let loc_dir = dir.join("loc");
        std::fs::create_dir_all(&loc_dir).with_context(|| format!("{}", loc_dir.display()))?;
        let (map, map_plain) = (dir.join("map.sqlite"), dir.join("map-plain.sqlite"));
        for m in [&map, &map_plain] {
            for f in [m.clone(), m.with_extension("sqlite-wal"), m.with_extension("sqlite-shm")] {
                if f.exists() {
                    std::fs::remove_file(&f).with_context(|| format!("{}", f.display()))?;
                }
            }
        }
        // The reference runs on the GT frames the run itself used (its keyframes, when the
        // recordings were thinned at ingest), so predicted and exact rows cover the same frames.
        let key_of = |m: &str| gt_keyframes(&gt_of(m), &e.run.join("sessions").join(m), &dir.join("sessions").join(m));
        let map_session = key_of(&report.map_month)?;
        build_map(&map_session, &map, true, e.quiet)?;
        build_map(&map_session, &map_plain, false, e.quiet)?;
        let q = QuerySettings { retrieval: report.retrieval.clone(), top_k: report.top_k, quiet: e.quiet };
        for m in &report.query_months {
            for f in ["tum", "jsonl", "md"] {
                for n in [format!("{m}.{f}"), format!("{m}-plain.{f}")] {
                    let _ = std::fs::remove_file(loc_dir.join(n));
                }
            }
            let query = key_of(m)?;
            localise(&query, &map, &loc_dir, m, true, &q)?;
            localise(&query, &map_plain, &loc_dir, &format!("{m}-plain"), false, &q)?;
            let k = all_rows(&loc_dir.join(format!("{m}.jsonl")), &gt_of(m), &format!("{m}, KSI, exact masks"))?;
            let p = all_rows(&loc_dir.join(format!("{m}-plain.jsonl")), &gt_of(m), &format!("{m}, plain, GT session"))?;
            gain.extend(gain_rows(m, "exact", &k, &p));
            loc.extend(p);
            loc.extend(k);
        }
    }
    md.push_str("\n## Localisation against GT (all lanes)\n\n");
    md.push_str(&ksi_eval::loc::loc_markdown(&loc));
    if !gain.is_empty() {
        md.push_str("\n## The KSI gain (recall at 0.5 / 1 / 5 m, KSI minus plain)\n\n");
        md.push_str("| month | masks | mode | plain | KSI | gain | wrong > 2 m (plain / KSI) |\n|---|---|---|---|---|---|---|\n");
        let pct = |r: [f64; 3]| format!("{:.1} / {:.1} / {:.1} %", 100.0 * r[0], 100.0 * r[1], 100.0 * r[2]);
        for g in &gain {
            let d = [g.ksi[0] - g.plain[0], g.ksi[1] - g.plain[1], g.ksi[2] - g.plain[2]];
            md.push_str(&format!(
                "| {} | {} | {} | {} | {} | {:+.1} / {:+.1} / {:+.1} pp | {} / {} |\n",
                g.month,
                g.masks,
                g.mode,
                pct(g.plain),
                pct(g.ksi),
                100.0 * d[0],
                100.0 * d[1],
                100.0 * d[2],
                g.wrong_2m[0],
                g.wrong_2m[1]
            ));
        }
    }
    let out = PipelineEval { masks, localisation: loc, gain };
    ksi_core::io::write_json_atomic(&e.run.join("eval.json"), &out)?;
    ksi_core::io::write_atomic(&e.run.join("eval.md"), md.as_bytes())?;
    Ok(md)
}
