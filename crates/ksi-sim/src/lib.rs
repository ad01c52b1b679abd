//! Synthetic multi-month vineyard: the embedded default world and the benchmark world of the KSI
//! suite.
//!
//! Takes a [`SimConfig`]; gives one session folder per month (RGB, exact instance masks with track
//! ids, depth, GT poses), optionally an MCAP recording of each month, and `world.json` describing
//! every object. Deterministic for a given seed and parameters.
//!
//! Stages: [`scene`] builds the geometry, [`path`] the robot's loop, [`render`] rasterises a view,
//! [`shade`] colours it, and [`write_world`] writes sessions.

pub mod camera;
pub mod config;
pub mod hnoise;
pub mod labels;
pub mod mesh;
pub mod month;
pub mod path;
pub mod render;
pub mod scene;
pub mod scene2;
pub mod shade;
pub mod shade2;
pub mod shadow;
pub mod world_file;

use std::path::{Path, PathBuf};

use ksi_core::annotation::{ImageAnnotations, ImageStatus, Instance, Review, Source};
use ksi_core::session::{Frame, SessionMeta, SessionSource};
use ksi_core::{Camera, Class, Pose, Session, image_io};
use rayon::prelude::*;

pub use config::SimConfig;
pub use month::Month;
pub use render::RenderOutput;
pub use scene::World;
pub use world_file::WorldDescription;

/// Smallest visible area (pixels) for an instance to be annotated.
pub const MIN_INSTANCE_AREA: u64 = 4;

/// Errors of the simulator.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// Bad parameters.
    #[error("{0}")]
    Config(String),
    /// Writing the session failed.
    #[error(transparent)]
    Core(#[from] ksi_core::CoreError),
    /// Writing the MCAP failed.
    #[error(transparent)]
    Record(#[from] ksi_record::RecordError),
    /// Output folder problems.
    #[error("{path}: {message}")]
    Output {
        /// Path concerned.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

/// One month of the world, ready to render.
pub struct MonthScene<'w> {
    /// The static world.
    pub world: &'w World,
    /// Which month.
    pub month: Month,
    /// Month-dependent objects.
    pub extra: Vec<scene::Object>,
    /// The month's shader.
    pub shader: shade::Shader,
    /// Camera intrinsics.
    pub camera: Camera,
}

impl<'w> MonthScene<'w> {
    /// Prepares a month: foliage, vehicles and lighting (and in v2 the month's cast shadows).
    pub fn new(world: &'w World, month: Month) -> Self {
        let c = &world.config;
        let rows: Vec<f32> = (0..c.rows).map(|r| (r as f64 * c.row_spacing) as f32).collect();
        let look = if c.v2() { month.look_v2() } else { month.look() };
        let mut shader = shade::Shader::new(
            look,
            c.seed,
            c.seed.wrapping_mul(31).wrapping_add(month.number() as u64),
            rows,
            c.row_length as f32,
            c.row_spacing as f32,
            c.sensor_noise,
        );
        let extra = world.month_objects(month);
        if c.v2() {
            shader.canopy = (shader.look.leaves_per_vine as f32 / 1000.0).clamp(0.0, 1.0);
            let width = ((c.rows - 1) as f64 * c.row_spacing) as f32;
            let casters: Vec<&scene::Object> =
                world.objects.iter().chain(extra.iter()).filter(|o| o.class != Some(Class::Building)).collect();
            let map = shadow::ShadowMap::new(-1.6, width + 1.6, -3.0, c.row_length as f32 + 3.0).build(&casters, &world.wires, shader.sun);
            shader.v2 = Some(shade2::V2State::new(c.seed, month, map));
        }
        Self { world, month, extra, shader, camera: Camera::zed2_blt(c.width, c.height) }
    }

    /// Renders the view from `world_from_camera`; `frame_seed` drives sensor noise only.
    pub fn render(&self, world_from_camera: &Pose, frame_seed: u64) -> RenderOutput {
        self.render_at(world_from_camera, frame_seed, 0.0)
    }

    /// Renders the view from `world_from_camera` at `time` seconds (the wind pose of the foliage
    /// in v2); `frame_seed` drives sensor noise and camera shake.
    pub fn render_at(&self, world_from_camera: &Pose, frame_seed: u64, time: f32) -> RenderOutput {
        let objects: Vec<&scene::Object> = self.world.objects.iter().chain(self.extra.iter()).collect();
        let c = &self.world.config;
        if !c.v2() {
            return render::render(&self.camera, world_from_camera, &objects, &self.world.wires, &self.shader, frame_seed);
        }
        let fx = camera::CameraFx {
            travel: 0.012,
            exposure: self.shader.look.exposure,
            noise_sigma: c.sensor_noise,
            optics_sigma_px: camera::OPTICS_SIGMA_PX,
            exposure_key: camera::EXPOSURE_KEY,
            saturation: camera::SATURATION,
        };
        render::render_v2(
            &self.camera,
            world_from_camera,
            &objects,
            &self.world.wires,
            &self.shader,
            &fx,
            frame_seed,
            time,
            c.supersample as usize,
        )
    }

    /// Instances of a rendered view as session annotations (exact masks, `source: synthetic`;
    /// with `realistic_labels` the human-polygon-quality masks of [`labels`]).
    pub fn annotations(&self, out: &RenderOutput, image: &str) -> ImageAnnotations {
        let exact = instances_from_raster(&out.track, out.width, out.height, image, |id| self.world.class_of(id));
        if self.world.config.realistic_labels {
            labels::humanise(exact, self.world.config.label_error_px, self.world.config.seed ^ hash_str(image))
        } else {
            exact
        }
    }
}

impl World {
    /// Class of a track id, if it is a classed object.
    pub fn class_of(&self, track_id: u64) -> Option<Class> {
        self.infos.iter().find(|i| i.track_id == track_id).map(|i| i.class)
    }
}

struct RunState {
    counts: Vec<u32>,
    end: u32,
    bbox: [u32; 4],
    area: u64,
}

/// Builds per-instance COCO RLE straight from a track-id raster (one column-major pass).
pub fn instances_from_raster(
    track: &[u32],
    width: u32,
    height: u32,
    image: &str,
    class_of: impl Fn(u64) -> Option<Class>,
) -> ImageAnnotations {
    let (w, h) = (width as usize, height as usize);
    let max_id = track.iter().copied().max().unwrap_or(0) as usize;
    let mut states: Vec<Option<RunState>> = (0..=max_id).map(|_| None).collect();
    for x in 0..w {
        for y in 0..h {
            let id = track[y * w + x] as usize;
            if id == 0 {
                continue;
            }
            let j = (x * h + y) as u32;
            let st = states[id].get_or_insert_with(|| RunState { counts: Vec::new(), end: 0, bbox: [u32::MAX, u32::MAX, 0, 0], area: 0 });
            if st.end == j && !st.counts.is_empty() {
                if let Some(last) = st.counts.last_mut() {
                    *last += 1;
                }
            } else {
                st.counts.push(j - st.end);
                st.counts.push(1);
            }
            st.end = j + 1;
            st.area += 1;
            st.bbox = [st.bbox[0].min(x as u32), st.bbox[1].min(y as u32), st.bbox[2].max(x as u32), st.bbox[3].max(y as u32)];
        }
    }
    let mut ann = ImageAnnotations::new(image, width, height);
    ann.status = ImageStatus::Reviewed;
    let mut next = 1u32;
    for (id, st) in states.into_iter().enumerate() {
        let Some(mut st) = st else { continue };
        let Some(class) = class_of(id as u64) else {
            continue;
        };
        if st.area < MIN_INSTANCE_AREA {
            continue;
        }
        st.counts.push((w * h) as u32 - st.end);
        let rle = hotcoco_string(&st.counts, height, width);
        let [x0, y0, x1, y1] = st.bbox;
        ann.instances.push(Instance {
            id: next,
            class,
            track_id: Some(id as u64),
            source: Source::Synthetic,
            review: Review::Accepted,
            score: None,
            model_box: None,
            z_order: 0,
            locked: false,
            hidden: false,
            iscrowd: false,
            bbox: Some([x0 as f64, y0 as f64, (x1 - x0 + 1) as f64, (y1 - y0 + 1) as f64]),
            area: Some(st.area),
            rle: Some(ksi_core::mask::CocoRle { size: [height, width], counts: rle }),
            polygons: Vec::new(),
        });
        next += 1;
    }
    ann
}

fn hotcoco_string(counts: &[u32], h: u32, w: u32) -> String {
    // Reuse the core crate's pycocotools-compatible compression via a Mask-free path.
    ksi_core::mask::rle_counts_to_string(counts, h, w)
}

fn hash_str(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ b as u64).wrapping_mul(0x100_0000_01b3))
}

/// What [`write_world`] produced.
#[derive(Debug, Clone)]
pub struct WorldSummary {
    /// Session folder per month.
    pub sessions: Vec<(Month, PathBuf, usize)>,
    /// Instances written per class over all months.
    pub instances: Vec<(Class, usize)>,
}

/// Generates the world and writes one session per month under `out`.
pub fn write_world(config: &SimConfig, out: &Path, progress: bool) -> Result<WorldSummary, SimError> {
    config.validate().map_err(SimError::Config)?;
    std::fs::create_dir_all(out).map_err(|e| SimError::Output { path: out.to_path_buf(), message: e.to_string() })?;
    let world = World::build(config);
    WorldDescription::of(&world).write(&out.join("world.json"))?;
    let toml_text = toml::to_string(config).map_err(|e| SimError::Config(e.to_string()))?;
    ksi_core::io::write_atomic(&out.join("sim.toml"), toml_text.as_bytes())?;
    let mut summary = WorldSummary { sessions: Vec::new(), instances: Class::ALL.iter().map(|c| (*c, 0)).collect() };
    for &month in &config.months {
        let dir = out.join(month.name());
        let n = write_month(&world, month, &dir, progress, &mut summary)?;
        summary.sessions.push((month, dir, n));
    }
    Ok(summary)
}

/// One rendered frame: the render, its depth in millimetres and its annotations.
type Rendered = (RenderOutput, Vec<u16>, ImageAnnotations);

fn write_month(world: &World, month: Month, dir: &Path, progress: bool, summary: &mut WorldSummary) -> Result<usize, SimError> {
    let config = &world.config;
    let scene = MonthScene::new(world, month);
    let frames = path::month_path(config, month);
    // A stale session.json would describe old frames: remove it first, write it last.
    let manifest = dir.join(ksi_core::session::SESSION_FILE);
    if manifest.exists() {
        std::fs::remove_file(&manifest).map_err(|e| SimError::Output { path: manifest.clone(), message: e.to_string() })?;
    }
    let bar = ksi_core::progress::bar(progress, frames.len(), "frames", month.name());
    let ext = &config.image_format;
    let poses = path::stamped(&frames);
    // Wheel odometry with drift: what a robot's sequence localisation gets instead of GT.
    let odometry = path::odometry(&poses, config.seed.wrapping_mul(31).wrapping_add(month.number() as u64));
    // GNSS with a consumer receiver's noise and dropouts: the localiser's prior, as on a robot.
    let fixes = path::gnss(&poses, config.seed.wrapping_mul(37).wrapping_add(month.number() as u64));
    // The robot's own pose (RTK-GNSS/INS), which the recording carries instead of GT.
    let fused = path::rtk(&poses, config.seed.wrapping_mul(41).wrapping_add(month.number() as u64));
    let mut next_fix = fixes.iter().peekable();
    // One robot-like recording per container asked for: `<month>.mcap` (ROS 2) and/or `<month>.bag` (ROS 1).
    let mut recorders = Vec::new();
    for (on, ext) in [(config.mcap, "mcap"), (config.bag, "bag")] {
        if !on {
            continue;
        }
        let opts = ksi_record::RecordingOptions {
            pose_topic: ksi_record::session_writer::topics::ODOMETRY_FUSED.into(),
            wheel_odometry: true,
            with_depth: config.depth,
            image_format: if config.image_format == "jpg" {
                ksi_record::ImageFormat::Jpeg { quality: config.jpeg_quality }
            } else {
                ksi_record::ImageFormat::Raw
            },
            base_from_camera: path::base_from_camera(config),
            ..Default::default()
        };
        recorders.push(ksi_record::SessionWriter::create(&dir.with_extension(ext), &scene.camera, opts)?);
    }
    let mut session_frames = Vec::with_capacity(frames.len());
    let chunk = rayon::current_num_threads().max(1) * 2;
    for (ci, group) in frames.chunks(chunk).enumerate() {
        let rendered: Vec<Result<Rendered, SimError>> = group
            .par_iter()
            .enumerate()
            .map(|(k, f)| {
                let i = ci * chunk + k;
                let stem = format!("{i:06}");
                let image = format!("images/{stem}.{ext}");
                let seed = config.seed ^ ((month.number() as u64) << 40) ^ i as u64;
                // Seconds within the hour: enough precision in f32 for the wind phase.
                let out = scene.render_at(&f.world_from_camera, seed, f.timestamp.rem_euclid(3600.0) as f32);
                image_io::write_rgb(&dir.join(&image), out.width, out.height, &out.rgb, config.jpeg_quality)?;
                let mm = out.depth_mm();
                if config.depth {
                    let d = image_io::DepthImage { width: out.width, height: out.height, mm: mm.clone() };
                    image_io::write_depth(&dir.join(format!("depth/{stem}.png")), &d)?;
                }
                let ann = scene.annotations(&out, &image);
                ann.write(&dir.join(format!("annotations/{stem}.json")))?;
                bar.inc(1);
                Ok((out, mm, ann))
            })
            .collect();
        for (k, r) in rendered.into_iter().enumerate() {
            let (out, mm, ann) = r?;
            let i = ci * chunk + k;
            let f = &group[k];
            for inst in &ann.instances {
                if let Some(e) = summary.instances.iter_mut().find(|(c, _)| *c == inst.class) {
                    e.1 += 1;
                }
            }
            while next_fix.next_if(|x| x.timestamp < f.timestamp).is_some() {}
            let fix = next_fix.next_if(|x| x.timestamp == f.timestamp);
            for w in recorders.iter_mut() {
                let gnss = fix.map(|x| ksi_record::session_writer::GnssReading { world_xyz: x.xyz, sigma_m: x.sigma_m });
                let frame = ksi_record::RecordedFrame {
                    stamp_ns: (f.timestamp * 1e9).round() as u64,
                    width: out.width,
                    height: out.height,
                    rgb: &out.rgb,
                    depth_mm: config.depth.then_some(mm.as_slice()),
                    world_from_camera: fused[i].world_from_camera,
                };
                w.write_robot_frame(
                    &frame,
                    &ksi_record::session_writer::RobotReadings { odom_from_camera: odometry[i].world_from_camera, gnss },
                )?;
            }
            session_frames.push(Frame {
                timestamp: f.timestamp,
                image: format!("images/{i:06}.{ext}"),
                depth: config.depth.then(|| format!("depth/{i:06}.png")),
            });
        }
    }
    bar.finish_and_clear();
    for w in recorders {
        w.finish()?;
    }
    let (y, m, d) = month.date();
    let mut meta = SessionMeta::new(
        month.name(),
        scene.camera.clone(),
        SessionSource {
            kind: "synthetic".into(),
            uri: None,
            generator: Some(concat!("ksi-sim ", env!("CARGO_PKG_VERSION")).into()),
            seed: Some(config.seed),
            description: Some(format!("synthetic vineyard, {} rows x {} m, {}", config.rows, config.row_length, month.name())),
        },
    );
    meta.month = Some(month.name().into());
    meta.date = Some(format!("{y:04}-{m:02}-{d:02}"));
    let b = path::base_from_camera(config);
    let q = b.rotation.quaternion();
    meta.base_from_camera = Some([b.translation.x, b.translation.y, b.translation.z, q.i, q.j, q.k, q.w]);
    meta.frames = session_frames;
    // Poses first, manifest last: a session.json only exists for a complete session.
    ksi_core::pose::write_tum(&dir.join(ksi_core::session::POSES_FILE), &poses)?;
    ksi_core::pose::write_tum(&dir.join(ksi_core::session::ODOMETRY_FILE), &odometry)?;
    ksi_core::gnss::write_gnss(&dir.join(ksi_core::session::GNSS_FILE), &fixes)?;
    Session::create(dir, meta)?;
    Ok(frames.len())
}
