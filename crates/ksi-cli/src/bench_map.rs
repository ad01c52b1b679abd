//! `ksi bench map`: map build throughput (images/s, per-stage times, DB bytes/image) and
//! localisation time per query, on a generated March + September world (SIFT, 640x360 by
//! default). A benchmark command, not a timed test: it prints what it measured.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use ksi_mapper::{AnnotationMasks, BuildOptions, Prior, QueryOptions, QueryStatus, SiftSettings};
use ksi_sim::{Month, SimConfig};

/// `ksi bench map`.
#[derive(Debug, Clone, clap::Args)]
pub struct BenchMapArgs {
    /// Frames per month.
    #[arg(long, default_value_t = 40)]
    pub frames: usize,
    /// Image size WIDTHxHEIGHT.
    #[arg(long, default_value = "640x360")]
    pub size: String,
    /// Keypoints per image.
    #[arg(long, default_value_t = 2000)]
    pub max_keypoints: usize,
    /// Map without KSI (plain SIFT only).
    #[arg(long)]
    pub no_ksi: bool,
    /// SIFT first octave (-1: 2x upsampling, OpenCV's default; 0: input resolution).
    #[arg(long, default_value_t = -1, allow_hyphen_values = true)]
    pub first_octave: i32,
    /// SIFT contrast threshold.
    #[arg(long, default_value_t = 0.04)]
    pub contrast_threshold: f64,
    /// Keep the generated world and map here (default: a temporary folder).
    #[arg(long)]
    pub dir: Option<PathBuf>,
}

impl BenchMapArgs {
    /// Runs the benchmark; returns the report text.
    pub fn run(&self) -> Result<String> {
        let (w, h) = self.size.split_once('x').with_context(|| format!("--size `{}`: expected WIDTHxHEIGHT", self.size))?;
        let (width, height): (u32, u32) = (w.parse().context("--size: bad width")?, h.parse().context("--size: bad height")?);
        let tmp = tempfile::tempdir()?;
        let dir = self.dir.clone().unwrap_or_else(|| tmp.path().to_path_buf());
        let cfg = SimConfig {
            months: vec![Month::March, Month::September],
            width,
            height,
            max_frames: self.frames,
            mcap: false,
            ..SimConfig::default()
        };
        cfg.validate().map_err(|e| anyhow::anyhow!(e))?;
        let t = Instant::now();
        let world = ksi_sim::write_world(&cfg, &dir, false)?;
        let gen_s = t.elapsed().as_secs_f64();
        let march = world.sessions.iter().find(|s| s.0 == Month::March).map(|s| s.1.clone()).context("no March session")?;
        let september = world.sessions.iter().find(|s| s.0 == Month::September).map(|s| s.1.clone()).context("no September session")?;
        let map = dir.join("bench.map.sqlite");
        if map.exists() {
            std::fs::remove_file(&map).with_context(|| format!("removing {}", map.display()))?;
        }
        let ksi = !self.no_ksi;
        let sift = SiftSettings { first_octave: self.first_octave, contrast_threshold: self.contrast_threshold };
        sift.validate()?;
        let stats = ksi_mapper::build_map(
            &march,
            &map,
            &AnnotationMasks,
            &BuildOptions { ksi, max_keypoints: self.max_keypoints, sift, ..BuildOptions::default() },
        )?;
        let mut s = format!(
            "ksi bench map: {} March + {} September frames at {width}x{height}, SIFT (max {} keypoints, first octave {}, contrast {}){}, {} threads (world generated in {gen_s:.1} s)\n\n",
            stats.images,
            self.frames,
            self.max_keypoints,
            sift.first_octave,
            sift.contrast_threshold,
            if ksi { " + KSI" } else { "" },
            rayon::current_num_threads()
        );
        s.push_str(&format!("map build:\n{stats}\n"));
        s.push_str(&format!(
            "=> {:.2} images/s, {:.1} ms/image, {:.0} bytes/image in the DB\n\n",
            stats.images_per_s(),
            1000.0 * stats.total_s / stats.images.max(1) as f64,
            stats.db_bytes as f64 / stats.images.max(1) as f64
        ));
        for (label, prior) in [("BoW retrieval", Prior::None), ("GPS prior 1 m", Prior::Gps { sigma_m: 1.0, seed: 0 })] {
            let qo = QueryOptions { ksi, prior, max_keypoints: self.max_keypoints, ..QueryOptions::default() };
            let t = Instant::now();
            let r = ksi_mapper::localise_session(&september, &map, &AnnotationMasks, &qo)?;
            let wall = t.elapsed().as_secs_f64();
            let mut ms: Vec<f64> = r.iter().map(|q| q.time_ms).collect();
            let (med, mean) = crate::bench::stats(&mut ms);
            let ok = r.iter().filter(|q| q.status == QueryStatus::Localised).count();
            s.push_str(&format!(
                "localisation ({label}): {ok}/{} localised, per query median {med:.1} ms, mean {mean:.1} ms (features + retrieval + matching + PnP); {wall:.2} s wall including the map load\n",
                r.len()
            ));
            let part = |f: fn(&ksi_mapper::QueryStages) -> f64| {
                let mut v: Vec<f64> = r.iter().map(|q| f(&q.stages_ms)).collect();
                crate::bench::stats(&mut v).0
            };
            s.push_str(&format!(
                "  median per stage: read {:.1} ms, features + KSI {:.1} ms, retrieval {:.1} ms, matching {:.1} ms, PnP {:.1} ms\n",
                part(|q| q.read),
                part(|q| q.features),
                part(|q| q.retrieval),
                part(|q| q.matching),
                part(|q| q.pnp)
            ));
        }
        Ok(s)
    }
}
