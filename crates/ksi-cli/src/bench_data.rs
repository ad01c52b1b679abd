//! `ksi bench ingest` and `ksi bench export`: throughput of the dataset tooling.
//!
//! - ingest: one synthetic vineyard frame is rendered at the requested size, JPEG-encoded once and
//!   written `frames` times (moving pose, 15 Hz stamps) into a ROS 2 MCAP with `ksi_record`'s
//!   writer; then `ksi_record::ingest` turns the MCAP into a session and is timed end to end
//!   (MCAP parse, CDR decode, JPEG decode, PNG-free image write, pose interpolation, session.json).
//! - export: a session of `images` frames with `instances` random polygon instances each is built
//!   (flat images, so image I/O does not dominate), then the COCO, YOLO and panoptic exporters and
//!   their validators are timed.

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
    let opts = ksi_record::McapOptions { image_format: ksi_record::ImageFormat::Jpeg { quality }, ..Default::default() };
    let mut w = ksi_record::SessionMcapWriter::create(&mcap, &camera, opts)?;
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
            let (cx, cy) = (rng.random_range(40.0..width as f64 - 40.0), rng.random_range(40.0..height as f64 - 40.0));
            let (rx, ry) = (rng.random_range(8.0..60.0), rng.random_range(20.0..120.0));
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

/// Times the COCO, YOLO and panoptic exporters (and validators) on `images` x `instances`.
pub fn export(images: usize, instances: usize, width: u32, height: u32) -> Result<()> {
    let tmp = tempfile::tempdir()?;
    let session = tmp.path().join("bench");
    let t = Instant::now();
    make_session(&session, images, instances, width, height)?;
    println!("built a {images}-image session ({width}x{height}, {instances} instances each) in {:.1} s", t.elapsed().as_secs_f64());
    let opts = ksi_dataset::ExportOptions::default();
    println!("| format | export s | ms/image | validate s |");
    println!("|---|---|---|---|");
    let sessions = [session.as_path()];
    let out = tmp.path().join("coco");
    let t = Instant::now();
    let s = ksi_dataset::export_coco(&sessions, &out, &opts)?;
    let e = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let r = ksi_dataset::validate_coco(&out.join(ksi_dataset::coco::COCO_FILE))?;
    anyhow::ensure!(r.is_ok() && s.instances == images * instances, "COCO export incomplete: {r}");
    println!("| COCO | {e:.2} | {:.2} | {:.2} |", e * 1e3 / images as f64, t.elapsed().as_secs_f64());
    let out = tmp.path().join("yolo");
    let t = Instant::now();
    let s = ksi_dataset::export_yolo(&sessions, &out, &opts, &ksi_dataset::SplitRule::default())?;
    let e = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let r = ksi_dataset::validate_yolo(&out)?;
    anyhow::ensure!(r.is_ok() && s.instances == images * instances, "YOLO export incomplete: {r}");
    println!("| YOLO | {e:.2} | {:.2} | {:.2} |", e * 1e3 / images as f64, t.elapsed().as_secs_f64());
    let out = tmp.path().join("panoptic");
    let t = Instant::now();
    ksi_dataset::export_panoptic(&sessions, &out, &opts)?;
    let e = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let r = ksi_dataset::validate_panoptic(&out.join(ksi_dataset::panoptic::PANOPTIC_FILE))?;
    anyhow::ensure!(r.is_ok(), "panoptic export invalid: {r}");
    println!("| COCO panoptic | {e:.2} | {:.2} | {:.2} |", e * 1e3 / images as f64, t.elapsed().as_secs_f64());
    println!("threads: {}", rayon::current_num_threads());
    Ok(())
}
