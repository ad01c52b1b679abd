//! `ksi bench ingest` and `ksi bench export`: throughput of the dataset tooling.
//!
//! - ingest: one synthetic vineyard frame is rendered at the requested size, JPEG-encoded once and
//!   written `frames` times (moving pose, 15 Hz stamps) into a ROS 2 MCAP with `ksi_record`'s
//!   writer; then `ksi_record::ingest` turns the MCAP into a session and is timed end to end
//!   (MCAP parse, CDR decode, JPEG decode, PNG-free image write, pose interpolation, session.json).
//! - export: a session of `images` frames with `instances` random ellipse instances each is built
//!   (flat images, so image I/O does not dominate), then the COCO, YOLO and panoptic exporters
//!   (input checks, image copies, validation included) are timed: median wall and CPU time of
//!   several runs, images/s.
//! - import: the same session exported as COCO and YOLO, then `import_coco` / `import_yolo` timed
//!   the same way (`--images 1 --size 4000x4000` is the large-image YOLO case).

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use ksi_core::annotation::{ImageAnnotations, Instance, Source};
use ksi_core::session::{Frame, SessionMeta, SessionSource};
use ksi_core::{Camera, Class, Mask, Session};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};

/// Times ingest of an MCAP of `frames` JPEG frames of `width` x `height`.
pub fn ingest(frames: usize, width: u32, height: u32, quality: u8) -> Result<()> {
    let tmp = tempfile::tempdir()?;
    let config = ksi_sim::SimConfig { width, height, ..ksi_sim::SimConfig::default() };
    let world = ksi_sim::World::build(&config);
    let scene = ksi_sim::MonthScene::new(&world, ksi_sim::Month::March);
    let path = ksi_sim::path::month_path(&config, ksi_sim::Month::March);
    let start = path.first().context("empty camera path")?;
    let t = Instant::now();
    let out = scene.render(&start.world_from_camera, 0);
    println!("rendered one {width}x{height} frame in {:.0} ms", t.elapsed().as_secs_f64() * 1e3);
    let camera = scene.camera.clone();
    let mcap = tmp.path().join("bench.mcap");
    let opts = ksi_record::RecordingOptions { image_format: ksi_record::ImageFormat::Jpeg { quality }, ..Default::default() };
    let mut w = ksi_record::SessionWriter::create(&mcap, &camera, opts)?;
    let t = Instant::now();
    for k in 0..frames {
        let pose =
            start.world_from_camera * Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.05 * k as f64), UnitQuaternion::identity());
        let f = ksi_record::RecordedFrame {
            stamp_ns: 1_700_000_000_000_000_000 + k as u64 * 66_666_667,
            width,
            height,
            rgb: &out.rgb,
            depth_mm: None,
            world_from_camera: pose,
        };
        w.write_frame(&f)?;
    }
    w.finish()?;
    let bytes = std::fs::metadata(&mcap)?.len();
    println!("wrote {frames} frames ({:.1} MB MCAP, JPEG q{quality}) in {:.1} s", bytes as f64 / 1e6, t.elapsed().as_secs_f64());
    let session = tmp.path().join("session");
    let t = Instant::now();
    let summary = ksi_record::ingest(&mcap, &session, &ksi_record::IngestOptions::default())?;
    let s = t.elapsed().as_secs_f64();
    println!("| frames | size | ingest s | frames/s | MB/s |");
    println!("|---|---|---|---|---|");
    println!("| {} | {width}x{height} | {s:.2} | {:.1} | {:.1} |", summary.frames, summary.frames as f64 / s, bytes as f64 / 1e6 / s);
    let s = Session::open(&session)?;
    s.validate_files().context("ingested session does not validate")?;
    println!("threads: {}", rayon::current_num_threads());
    Ok(())
}

/// Builds a session of `images` flat frames with `instances` random polygons each.
fn make_session(dir: &Path, images: usize, instances: usize, width: u32, height: u32) -> Result<()> {
    let camera = Camera::zed2_blt(width, height);
    let mut meta = SessionMeta::new(
        "bench",
        camera,
        SessionSource { kind: "synthetic".into(), uri: None, generator: Some("ksi bench export".into()), seed: Some(1), description: None },
    );
    std::fs::create_dir_all(dir.join("images"))?;
    // One flat PNG, hard-linked for every frame: export cost is annotations, not image bytes.
    let img = image::RgbImage::from_pixel(width, height, image::Rgb([90, 120, 60]));
    let proto = dir.join("proto.png");
    img.save(&proto)?;
    for i in 0..images {
        let name = format!("images/{i:06}.png");
        std::fs::hard_link(&proto, dir.join(&name)).or_else(|_| std::fs::copy(&proto, dir.join(&name)).map(|_| ()))?;
        meta.frames.push(Frame { timestamp: i as f64 / 15.0, image: name, depth: None });
    }
    std::fs::remove_file(&proto)?;
    let s = Session::create(dir, meta)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let bar = indicatif::ProgressBar::new(images as u64);
    for i in 0..images {
        let mut a = ImageAnnotations::new(s.meta.frames[i].image.clone(), width, height);
        for k in 0..instances {
            let mut m = Mask::new(width, height);
            let (cx, cy) = (rng.random_range(0.05..0.95) * width as f64, rng.random_range(0.05..0.95) * height as f64);
            // Sizes scale with the image (the 1280x720 ranges were 8..60 x 20..120 px).
            let (sx, sy) = (width as f64 / 1280.0, height as f64 / 720.0);
            let (rx, ry) = (rng.random_range(8.0..60.0) * sx, rng.random_range(20.0..120.0) * sy);
            let (x0, x1) = ((cx - rx).max(0.0) as i64, (cx + rx).min(width as f64 - 1.0) as i64);
            let (y0, y1) = ((cy - ry).max(0.0) as i64, (cy + ry).min(height as f64 - 1.0) as i64);
            for y in y0..=y1 {
                for x in x0..=x1 {
                    let (u, v) = ((x as f64 - cx) / rx, (y as f64 - cy) / ry);
                    if u * u + v * v <= 1.0 {
                        m.set(x, y, true);
                    }
                }
            }
            let class = Class::ALL[k % 6];
            a.instances.push(Instance::from_mask(k as u32 + 1, class, Some(k as u64 + 1), Source::Synthetic, &m));
        }
        s.write_annotations(i, &a)?;
        bar.inc(1);
    }
    bar.finish_and_clear();
    let poses: Vec<ksi_core::StampedPose> = (0..images)
        .map(|i| ksi_core::StampedPose {
            timestamp: i as f64 / 15.0,
            world_from_camera: Isometry3::from_parts(
                Translation3::from(Vector3::new(i as f64 * 0.1, 0.0, 0.0)),
                UnitQuaternion::identity(),
            ),
        })
        .collect();
    s.write_poses(&poses)?;
    Ok(())
}

/// Process CPU time (user + system) in seconds, from `/proc/self/stat` (Linux; 0 elsewhere).
fn cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else { return 0.0 };
    // Fields after the `(comm)`: state is field 3, utime 14, stime 15 (1-based).
    let Some(rest) = stat.rsplit_once(')').map(|x| x.1) else { return 0.0 };
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    // The clock tick (USER_HZ) is 100 on every Linux the suite targets.
    (ticks(11) + ticks(12)) / 100.0
}

fn median(mut v: Vec<f64>) -> f64 {
    ksi_core::stats::median(&mut v).unwrap_or(0.0)
}

/// Runs `f` `runs` times; returns the median (wall s, CPU s).
fn timed(runs: usize, mut f: impl FnMut(usize) -> Result<()>) -> Result<(f64, f64)> {
    let (mut wall, mut cpu) = (Vec::new(), Vec::new());
    for r in 0..runs.max(1) {
        let (t, c) = (Instant::now(), cpu_seconds());
        f(r)?;
        wall.push(t.elapsed().as_secs_f64());
        cpu.push(cpu_seconds() - c);
    }
    Ok((median(wall), median(cpu)))
}

/// Times the COCO, YOLO and panoptic exporters (each checks its input, copies the images,
/// writes beside the output, validates and renames) on `images` x `instances`: median of `runs`.
pub fn export(images: usize, instances: usize, width: u32, height: u32, runs: usize) -> Result<()> {
    let tmp = tempfile::tempdir()?;
    let session = tmp.path().join("bench");
    let t = Instant::now();
    make_session(&session, images, instances, width, height)?;
    println!("built a {images}-image session ({width}x{height}, {instances} instances each) in {:.1} s", t.elapsed().as_secs_f64());
    let opts = ksi_dataset::ExportOptions::default();
    println!("| format | size | images | wall s (median of {runs}) | CPU s | images/s (wall) |");
    println!("|---|---|---|---|---|---|");
    let sessions = [session.as_path()];
    for format in ["COCO", "YOLO", "COCO panoptic"] {
        let (wall, cpu) = timed(runs, |r| {
            let out = tmp.path().join(format!("{}-{r}", format.replace(' ', "_")));
            let s = match format {
                "COCO" => ksi_dataset::export_coco(&sessions, &out, &opts)?,
                "YOLO" => ksi_dataset::export_yolo(&sessions, &out, &opts, &ksi_dataset::SplitRule::default())?,
                _ => ksi_dataset::export_panoptic(&sessions, &out, &opts)?,
            };
            anyhow::ensure!(s.validation.as_ref().is_some_and(|v| v.is_ok()), "{format} export not validated");
            std::fs::remove_dir_all(&out)?;
            Ok(())
        })?;
        println!("| {format} | {width}x{height} | {images} | {wall:.3} | {cpu:.3} | {:.1} |", images as f64 / wall);
    }
    println!("threads: {}", rayon::current_num_threads());
    Ok(())
}

/// Times `import_coco` and `import_yolo` of exports of a generated session (`images` x
/// `instances` at `width` x `height`): median of `runs`. With one 4000x4000 image this is the
/// large-image YOLO case of issue 17.
pub fn import(images: usize, instances: usize, width: u32, height: u32, runs: usize) -> Result<()> {
    let tmp = tempfile::tempdir()?;
    let session = tmp.path().join("bench");
    make_session(&session, images, instances, width, height)?;
    let sessions = [session.as_path()];
    let opts = ksi_dataset::ExportOptions::default();
    let coco = tmp.path().join("coco");
    ksi_dataset::export_coco(&sessions, &coco, &opts)?;
    let yolo = tmp.path().join("yolo");
    ksi_dataset::export_yolo(&sessions, &yolo, &opts, &ksi_dataset::SplitRule::All(ksi_dataset::Split::Train))?;
    println!("| format | size | images | instances/image | wall s (median of {runs}) | CPU s | images/s (wall) |");
    println!("|---|---|---|---|---|---|---|");
    for format in ["COCO", "YOLO"] {
        let (wall, cpu) = timed(runs, |r| {
            let out = tmp.path().join(format!("imported-{format}-{r}"));
            let s = match format {
                "COCO" => ksi_dataset::import_coco(
                    &coco.join(ksi_dataset::coco::COCO_FILE),
                    &coco.join("images"),
                    &out,
                    &ksi_dataset::ImportOptions::default(),
                )?,
                _ => ksi_dataset::import_yolo(&yolo, &out)?,
            };
            anyhow::ensure!(s.instances == images * instances, "{format} import lost instances: {s}");
            std::fs::remove_dir_all(&out)?;
            Ok(())
        })?;
        println!("| {format} | {width}x{height} | {images} | {instances} | {wall:.3} | {cpu:.3} | {:.2} |", images as f64 / wall);
    }
    println!("threads: {}", rayon::current_num_threads());
    Ok(())
}
