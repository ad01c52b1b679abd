//! Headless measurements of the annotator (no window, no GPU): the frame time of the whole UI
//! pass (layout + canvas painting) and of its tessellation with many instances, and the time to
//! the first frame on a large session. Also the synthetic sessions they (and the tests) run on.
//!
//! Frame time = `Context::run_ui` (every panel, the canvas with its overlays) plus
//! `Context::tessellate` of its output, i.e. all CPU work egui does per frame; the GPU upload and
//! draw are not included (there is none headless).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context as _;
use egui::{Pos2, Rect, vec2};
use ksi_core::annotation::{ImageStatus, Source};
use ksi_core::camera::Camera;
use ksi_core::mask::Polygon;
use ksi_core::session::{Frame, SessionMeta, SessionSource};
use ksi_core::{Class, ImageAnnotations, Instance, Mask, Session};

use crate::AnnotatorApp;

/// Writes a session of `frames` images of `width` x `height` (a smooth gradient with some texture,
/// PNG) with `instances` annotated instances on each frame (alternating polygon and raster
/// instances of all six classes, tracks stable over frames), status `annotated`. Annotation files
/// are written for every frame when `annotate` is true.
pub fn synthetic_session(dir: &Path, frames: usize, width: u32, height: u32, instances: usize, annotate: bool) -> anyhow::Result<Session> {
    let source = SessionSource {
        kind: "images".into(),
        uri: None,
        generator: Some("ksi-annotate bench".into()),
        seed: None,
        description: Some("synthetic frames for the annotator benchmark".into()),
    };
    let cam = Camera::pinhole(width, height, width as f64, width as f64, width as f64 / 2.0, height as f64 / 2.0);
    let mut meta = SessionMeta::new("bench", cam, source);
    meta.frames = (0..frames).map(|i| Frame { timestamp: i as f64 * 0.1, image: format!("images/{i:06}.png"), depth: None }).collect();
    let session = Session::create(dir, meta).with_context(|| format!("creating {}", dir.display()))?;
    std::fs::create_dir_all(dir.join("images")).with_context(|| format!("{}/images", dir.display()))?;
    for i in 0..frames {
        let img = image::RgbImage::from_fn(width, height, |x, y| {
            let t = ((x * 7 + y * 13 + i as u32 * 5) % 64) as u8;
            image::Rgb([(x * 255 / width.max(1)) as u8 / 2 + t, (y * 255 / height.max(1)) as u8 / 2 + t, 90 + t])
        });
        let path = session.image_path(i);
        img.save(&path).with_context(|| format!("{}", path.display()))?;
        if annotate {
            session.write_annotations(i, &synthetic_annotations(&session, i, instances)).with_context(|| format!("frame {i}"))?;
        }
    }
    Ok(session)
}

/// `n` instances spread over a grid on frame `i` of `session` (see [`synthetic_session`]).
pub fn synthetic_annotations(session: &Session, i: usize, n: usize) -> ImageAnnotations {
    let (w, h) = (session.camera().width, session.camera().height);
    let mut a = ImageAnnotations::new(session.meta.frames[i].image.clone(), w, h);
    a.status = ImageStatus::Annotated;
    let cols = (n as f64).sqrt().ceil().max(1.0) as u32;
    let rows = (n as u32).div_ceil(cols).max(1);
    let (cw, ch) = (w as f64 / cols as f64, h as f64 / rows as f64);
    for k in 0..n as u32 {
        let (gx, gy) = ((k % cols) as f64 * cw, (k / cols) as f64 * ch);
        let class = Class::ALL[k as usize % 6];
        let shift = (i as f64 * 1.5) % (cw * 0.2);
        let id = k + 1;
        let inst = if k % 2 == 0 {
            // An irregular 12-gon.
            let (cx, cy, r) = (gx + cw / 2.0 + shift, gy + ch / 2.0, cw.min(ch) * 0.4);
            let outer = (0..12)
                .map(|j| {
                    let a = j as f64 * std::f64::consts::TAU / 12.0;
                    let rr = r * (0.7 + 0.3 * ((j * 5 + k as usize) % 4) as f64 / 3.0);
                    [(cx + rr * a.cos()).clamp(0.0, w as f64), (cy + rr * a.sin()).clamp(0.0, h as f64)]
                })
                .collect();
            let mut inst = Instance::from_mask(id, class, Some(k as u64 + 1), Source::Manual, &Mask::new(w, h));
            inst.rle = None;
            inst.polygons = vec![Polygon { outer, holes: vec![] }];
            let m = inst.mask(w, h).unwrap_or_else(|_| Mask::new(w, h));
            inst.bbox = m.bbox();
            inst.area = Some(m.area());
            inst
        } else {
            // A raster blob (ellipse).
            let mut m = Mask::new(w, h);
            let (cx, cy) = (gx + cw / 2.0 + shift, gy + ch / 2.0);
            let (rx, ry) = (cw * 0.35, ch * 0.3);
            let (x0, x1) = ((cx - rx).max(0.0) as i64, (cx + rx).min(w as f64 - 1.0) as i64);
            let (y0, y1) = ((cy - ry).max(0.0) as i64, (cy + ry).min(h as f64 - 1.0) as i64);
            for y in y0..=y1 {
                for x in x0..=x1 {
                    let (dx, dy) = ((x as f64 + 0.5 - cx) / rx, (y as f64 + 0.5 - cy) / ry);
                    if dx * dx + dy * dy <= 1.0 {
                        m.set(x, y, true);
                    }
                }
            }
            Instance::from_mask(id, class, Some(k as u64 + 1), Source::Synthetic, &m)
        };
        a.instances.push(inst);
    }
    a
}

fn temp_dir(tag: &str) -> PathBuf {
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos()).unwrap_or(0);
    std::env::temp_dir().join(format!("ksi-annotate-{tag}-{}-{nanos}", std::process::id()))
}

fn raw_input(size: egui::Vec2, t: f64) -> egui::RawInput {
    egui::RawInput {
        screen_rect: Some(Rect::from_min_size(Pos2::ZERO, size)),
        time: Some(t),
        predicted_dt: 1.0 / 60.0,
        ..Default::default()
    }
}

/// Runs UI passes until the open frame's image is on screen (or `timeout`); returns the passes.
pub fn run_until_image(app: &mut AnnotatorApp, ctx: &egui::Context, size: egui::Vec2, timeout: Duration) -> anyhow::Result<usize> {
    let t0 = Instant::now();
    let mut passes = 0;
    while !app.image_ready() {
        ctx.run_ui(raw_input(size, t0.elapsed().as_secs_f64()), |ui| app.ui(ui)).textures_delta.clear();
        passes += 1;
        if t0.elapsed() > timeout {
            anyhow::bail!("the image was not decoded within {timeout:?}");
        }
        std::thread::sleep(Duration::from_micros(200));
    }
    Ok(passes)
}

fn stats_ms(v: &mut [f64]) -> (f64, f64, f64) {
    v.sort_by(|a, b| a.total_cmp(b));
    let mean = v.iter().sum::<f64>() / v.len().max(1) as f64;
    let p = |q: f64| v.get(((v.len() as f64 - 1.0) * q).round() as usize).copied().unwrap_or(0.0);
    (mean, p(0.5), p(0.95))
}

/// Frame time with `instances` instances on one 1920x1080 frame, over `passes` UI passes in a
/// 1920x1080 window, at the fitted view and zoomed 4x about the centre (where culling applies).
pub fn frame_time(instances: usize, passes: usize) -> anyhow::Result<String> {
    let dir = temp_dir("bench-frame");
    let r = frame_time_in(&dir, instances, passes.max(10));
    let _ = std::fs::remove_dir_all(&dir);
    r
}

fn frame_time_in(dir: &Path, instances: usize, passes: usize) -> anyhow::Result<String> {
    synthetic_session(dir, 1, 1920, 1080, instances, true)?;
    let mut app = AnnotatorApp::open(dir)?;
    let ctx = egui::Context::default();
    let size = vec2(1920.0, 1080.0);
    run_until_image(&mut app, &ctx, size, Duration::from_secs(30))?;
    let mut out = String::new();
    let _ = writeln!(out, "ksi-annotate frame time: {instances} instances on a 1920x1080 frame, window 1920x1080, {passes} passes");
    let _ = writeln!(
        out,
        "{:<14} {:>9} {:>9} {:>9} {:>9} {:>9} {:>7} {:>7}",
        "view", "ui mean", "ui p95", "tess mean", "total", "tot p95", "drawn", "culled"
    );
    let t0 = Instant::now();
    for (label, zoom) in [("fit", 1.0), ("zoom 4x", 4.0)] {
        if zoom != 1.0 {
            app.apply(crate::Action::Fit);
            ctx.run_ui(raw_input(size, t0.elapsed().as_secs_f64()), |ui| app.ui(ui)).textures_delta.clear();
            let c = app.canvas_rect().center();
            let mut ev = raw_input(size, t0.elapsed().as_secs_f64());
            ev.events.push(egui::Event::PointerMoved(c));
            ev.events.push(egui::Event::Zoom(zoom as f32));
            ctx.run_ui(ev, |ui| app.ui(ui)).textures_delta.clear();
        }
        let (mut ui_ms, mut tess_ms, mut tot_ms) = (Vec::new(), Vec::new(), Vec::new());
        for _ in 0..passes {
            let a = Instant::now();
            let mut full = ctx.run_ui(raw_input(size, t0.elapsed().as_secs_f64()), |ui| app.ui(ui));
            full.textures_delta.clear(); // no GPU here: the texture uploads are not applied
            let b = Instant::now();
            let prims = ctx.tessellate(full.shapes, full.pixels_per_point);
            let c = Instant::now();
            std::hint::black_box(prims);
            ui_ms.push((b - a).as_secs_f64() * 1e3);
            tess_ms.push((c - b).as_secs_f64() * 1e3);
            tot_ms.push((c - a).as_secs_f64() * 1e3);
        }
        let (um, _, u95) = stats_ms(&mut ui_ms);
        let (tm, _, _) = stats_ms(&mut tess_ms);
        let (mm, _, m95) = stats_ms(&mut tot_ms);
        let p = app.last_paint();
        let _ = writeln!(out, "{label:<14} {um:>7.2}ms {u95:>7.2}ms {tm:>7.2}ms {mm:>7.2}ms {m95:>7.2}ms {:>7} {:>7}", p.drawn, p.culled);
    }
    let _ = writeln!(out, "overlay textures built: {} (once per instance; none per frame)", app.overlay_rebuilds());
    let _ = writeln!(out, "60 fps budget: 16.7 ms per frame");
    Ok(out)
}

/// Time to the first frame (image on screen) on a generated session of `images` 320x240 frames,
/// each with an annotation file of 5 instances; also the time until the dataset panel's
/// background scan of every annotation file has finished.
pub fn startup(images: usize) -> anyhow::Result<String> {
    let dir = temp_dir("bench-startup");
    let r = startup_in(&dir, images.max(1));
    let _ = std::fs::remove_dir_all(&dir);
    r
}

fn startup_in(dir: &Path, images: usize) -> anyhow::Result<String> {
    let g = Instant::now();
    let s = synthetic_session(dir, images, 320, 240, 5, true)?;
    // Leave the last frame unlabelled so the app starts there (exercises the first-unlabelled search).
    std::fs::remove_file(s.annotation_path(images - 1)).context("removing the last annotation file")?;
    let generated = g.elapsed();
    let size = vec2(1600.0, 960.0);
    let ctx = egui::Context::default();
    let t0 = Instant::now();
    let mut app = AnnotatorApp::open(dir)?;
    let opened = t0.elapsed();
    let passes = run_until_image(&mut app, &ctx, size, Duration::from_secs(60))?;
    let first = t0.elapsed();
    app.wait_for_jobs(Duration::from_secs(120));
    ctx.run_ui(raw_input(size, 1.0), |ui| app.ui(ui)).textures_delta.clear();
    let scanned = t0.elapsed();
    let mut out = String::new();
    let _ = writeln!(
        out,
        "ksi-annotate startup: session of {images} images 320x240, 5 instances each (generated in {:.1} s)",
        generated.as_secs_f64()
    );
    let _ = writeln!(out, "open (session.json, first unlabelled frame = {}): {:.1} ms", app.frame(), opened.as_secs_f64() * 1e3);
    let _ = writeln!(out, "time to first frame with its image: {:.1} ms ({passes} UI passes)", first.as_secs_f64() * 1e3);
    let _ = writeln!(
        out,
        "dataset panel scan of all annotation files done: {:.1} ms ({} instances)",
        scanned.as_secs_f64() * 1e3,
        app.stats().per_class.iter().sum::<u64>()
    );
    Ok(out)
}
