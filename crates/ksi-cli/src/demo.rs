//! `ksi demo`: the main job on the embedded synthetic default. It generates a small two-month
//! world (March and September), validates it, prints a summary, runs the matching-accuracy
//! experiment with and without KSI (`matching.md`) and the relative-pose evaluation (RPE/APE,
//! `pose.md`), builds the March map twice (matched with KSI, and with plain SIFT), localises every
//! September frame against them (plain and KSI, bag-of-words retrieval and a synthetic 1 m GPS
//! prior), prints the localisation table (`localisation.md`) and writes `report.html` with its
//! figures. [`run_with`] is the library entry point (tested on a tiny world).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use ksi_core::{Class, Session};
use ksi_eval::html::{MatchExample, ReportInput, Run, write_report};
use ksi_eval::world::WorldInfo;
use ksi_mapper::{AnnotationMasks, BuildOptions, BuildStats, LocalisedMap, Prior, QueryOptions, QueryStatus};
use ksi_sim::SimConfig;

/// What the demo runs on.
#[derive(Debug, Clone)]
pub struct DemoOptions {
    /// The synthetic world (months must include March and September).
    pub sim: SimConfig,
    /// Keypoints per image for mapping and localisation.
    pub max_keypoints: usize,
    /// Progress bars on stderr.
    pub progress: bool,
}

impl DemoOptions {
    /// The README's demo: the quick world (24 m loop, 1 m between frames, 640x360).
    pub fn quick(seed: u64) -> Self {
        Self { sim: SimConfig { seed, ..SimConfig::quick() }, max_keypoints: 2000, progress: true }
    }
}

/// What the demo produced.
#[derive(Debug, Clone)]
pub struct DemoSummary {
    /// Matching-accuracy tables (Markdown).
    pub matching_md: String,
    /// RPE/APE tables (Markdown).
    pub pose_md: String,
    /// Localisation table (Markdown).
    pub localisation_md: String,
    /// Map builds: (label, statistics).
    pub builds: Vec<(String, BuildStats)>,
    /// Localisation runs: (label, localised, queries).
    pub runs: Vec<(String, usize, usize)>,
    /// Files of the HTML report.
    pub report_files: Vec<PathBuf>,
}

/// Runs the demo into `out` (the README's `ksi demo`).
pub fn run(out: &Path, seed: u64) -> Result<()> {
    run_with(out, &DemoOptions::quick(seed)).map(|_| ())
}

fn remove_map(path: &Path) -> Result<()> {
    for ext in ["", "-wal", "-shm", "-journal"] {
        let mut p = path.as_os_str().to_owned();
        p.push(ext);
        let p = PathBuf::from(p);
        if p.exists() {
            std::fs::remove_file(&p).with_context(|| format!("removing the previous demo map {}", p.display()))?;
        }
    }
    Ok(())
}

/// Runs the demo with explicit options; prints as it goes and returns the tables.
pub fn run_with(out: &Path, opts: &DemoOptions) -> Result<DemoSummary> {
    let config = &opts.sim;
    println!(
        "generating a synthetic world (seed {}, {} m loop, {} m between frames, {}x{}, {} months) in {}",
        config.seed,
        config.loop_length,
        config.frame_spacing,
        config.width,
        config.height,
        config.months.len(),
        out.display()
    );
    let t = std::time::Instant::now();
    let summary = ksi_sim::write_world(config, out, opts.progress)?;
    println!("generated in {:.1} s", t.elapsed().as_secs_f64());
    println!();
    println!("| session | frames | instances | trunk | building | pole | pipe | vehicle | robot | mean trunk px |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for (month, dir, _) in &summary.sessions {
        let s = Session::open(dir)?;
        let report = s.validate_files()?;
        let mut per = [0usize; 6];
        let (mut trunk_px, mut trunk_n) = (0u64, 0u64);
        for i in 0..s.len() {
            if let Some(a) = s.read_annotations(i)? {
                for inst in &a.instances {
                    per[inst.class.index()] += 1;
                    if inst.class == Class::Trunk {
                        trunk_px += inst.area.unwrap_or(0);
                        trunk_n += 1;
                    }
                }
            }
        }
        println!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {:.0} |",
            month.name(),
            report.frames,
            report.instances,
            per[Class::Trunk.index()],
            per[Class::Building.index()],
            per[Class::Pole.index()],
            per[Class::Pipe.index()],
            per[Class::Vehicle.index()],
            per[Class::Robot.index()],
            trunk_px as f64 / trunk_n.max(1) as f64
        );
    }
    println!();
    println!("sessions validated against schemas/session.schema.json and schemas/annotations.schema.json");
    println!();
    println!("matching accuracy on consecutive frames, with and without KSI (random-projection mask encoder):");
    let sessions: Vec<PathBuf> = summary.sessions.iter().map(|(_, d, _)| d.clone()).collect();
    let t = std::time::Instant::now();
    let eval_opts = ksi_eval::EvalOptions { progress: opts.progress, ..ksi_eval::EvalOptions::default() };
    let matching_md = ksi_eval::eval_matching_cmd_with(&sessions, Some(out), &eval_opts)?;
    println!("{matching_md}");
    println!("(evaluated in {:.1} s; tables written to {})", t.elapsed().as_secs_f64(), out.join("matching.md").display());
    let find = |m: ksi_sim::Month| summary.sessions.iter().find(|s| s.0 == m).map(|s| s.1.clone());
    let (Some(march), Some(september)) = (find(ksi_sim::Month::March), find(ksi_sim::Month::September)) else {
        anyhow::bail!("the demo world lacks March or September");
    };
    println!();
    println!("relative pose (5-point RANSAC on consecutive frames, GT scale, chained), with and without KSI:");
    let t = std::time::Instant::now();
    let pose_dir = out.join("pose");
    let pose_opts = ksi_eval::pose::PoseOptions { progress: opts.progress, ..Default::default() };
    let pose_md = ksi_eval::pose::eval_pose_cmd(&sessions, Some(&pose_dir), &pose_opts)?;
    println!("{pose_md}");
    println!("(evaluated in {:.1} s; trajectories and pose.md in {})", t.elapsed().as_secs_f64(), pose_dir.display());
    map_and_localise(out, &march, &september, opts, matching_md, pose_md)
}

/// Builds the March maps, localises September, prints and writes the localisation table and the
/// HTML report.
fn map_and_localise(
    out: &Path,
    march: &Path,
    september: &Path,
    opts: &DemoOptions,
    matching_md: String,
    pose_md: String,
) -> Result<DemoSummary> {
    let mut builds = Vec::new();
    let mut maps = Vec::new();
    let mut points = Vec::new();
    for (ksi, name) in [(false, "march-plain.map.sqlite"), (true, "march-ksi.map.sqlite")] {
        let map_path = out.join(name);
        remove_map(&map_path)?;
        let label = if ksi { "SIFT + KSI (matched with KSI; plain descriptors stored too)" } else { "SIFT (plain)" };
        println!();
        println!("building the March map, {label}, in {}:", map_path.display());
        let bo = BuildOptions { ksi, max_keypoints: opts.max_keypoints, progress: opts.progress, ..BuildOptions::default() };
        let stats = ksi_mapper::build_map(march, &map_path, &AnnotationMasks, &bo)?;
        println!("{stats}");
        let db = ksi_mapdb::MapDb::open_read_only(&map_path)?;
        let check = db.check()?;
        anyhow::ensure!(check.is_ok(), "{}: ksi-map check failed: {check}", map_path.display());
        println!("ksi-map check: ok");
        maps.push(LocalisedMap::load(&db, ksi)?);
        if ksi {
            points = db.points3d()?.into_iter().map(|p| (p.record.xyz, p.record.class)).collect();
        }
        builds.push((label.to_string(), stats));
    }
    let session = Session::open(september)?;
    let world = WorldInfo::find(september)?;
    let gt_stamped = session.read_poses()?;
    let gt: Vec<ksi_core::Pose> = gt_stamped.iter().flatten().map(|s| s.world_from_camera).collect();
    let gps = Prior::Gps { sigma_m: 1.0, seed: 0 };
    let configs = [
        ("SIFT, BoW retrieval", false, Prior::None, [255u8, 140, 0]),
        ("SIFT + KSI, BoW retrieval", true, Prior::None, [0u8, 170, 0]),
        ("SIFT, GPS prior 1 m", false, gps, [200u8, 0, 200]),
        ("SIFT + KSI, GPS prior 1 m", true, gps, [0u8, 120, 255]),
    ];
    println!();
    println!("localising {} September frames against the March maps:", session.len());
    let mut all_rows = Vec::new();
    let mut runs_results = Vec::new();
    let mut runs_scores = Vec::new();
    let mut runs = Vec::new();
    for (label, ksi, prior, _) in &configs {
        let qo = QueryOptions {
            ksi: *ksi,
            prior: *prior,
            max_keypoints: opts.max_keypoints,
            progress: opts.progress,
            ..QueryOptions::default()
        };
        let results = ksi_mapper::localise_with(&session, &maps[*ksi as usize], &AnnotationMasks, &qo)?;
        let scores = ksi_eval::loc::score_queries(&results, gt_stamped.as_deref(), world.as_ref());
        let slug: String = label.chars().map(|c| if c.is_ascii_alphanumeric() { c.to_ascii_lowercase() } else { '-' }).collect();
        let log = ksi_eval::loc::scored_query_log(&results, &scores);
        ksi_core::io::write_atomic(&out.join(format!("queries-{slug}.jsonl")), log.as_bytes())?;
        ksi_core::pose::write_tum(&out.join(format!("september-{slug}.tum")), &ksi_mapper::localised_poses(&results))?;
        all_rows.extend(ksi_eval::loc::loc_rows(label, &results, &scores));
        let ok = results.iter().filter(|r| r.status == QueryStatus::Localised).count();
        runs.push((label.to_string(), ok, results.len()));
        runs_results.push(results);
        runs_scores.push(scores);
    }
    let localisation_md = ksi_eval::loc::loc_markdown(&all_rows);
    println!();
    println!(
        "localisation of September against the March map (median errors over localised queries; recall over all queries, failures count as misses):"
    );
    println!("{localisation_md}");
    ksi_core::io::write_atomic(&out.join("localisation.md"), localisation_md.as_bytes())?;
    ksi_core::io::write_json_atomic(&out.join("localisation.json"), &all_rows)?;
    let ms: Vec<f64> = runs_results.iter().flatten().map(|r| r.time_ms).collect();
    println!("mean query time {:.0} ms over {} queries", ms.iter().sum::<f64>() / ms.len().max(1) as f64, ms.len());

    // Example match: the localised query with the most inliers (preferring the KSI + BoW run,
    // then the other runs in order), against the map image that contributed most of them.
    let pick = [1usize, 0, 3, 2].into_iter().find(|&k| runs_results[k].iter().any(|r| r.status == QueryStatus::Localised)).unwrap_or(1);
    let map_of_pick = &maps[configs[pick].1 as usize];
    let example = runs_results[pick].iter().filter(|r| r.status == QueryStatus::Localised).max_by_key(|r| r.inliers).and_then(|r| {
        let mut counts = std::collections::HashMap::<usize, usize>::new();
        for p in &r.inlier_pairs {
            *counts.entry(p.1).or_default() += 1;
        }
        let (best, _) = counts.into_iter().max_by_key(|c| (c.1, std::cmp::Reverse(c.0)))?;
        let (name, _) = map_of_pick.image(best);
        let query = session.read_image(r.frame).ok()?;
        let reference = ksi_core::image_io::read_rgb(&march.join(name)).ok()?;
        let pairs: Vec<_> = r.inlier_pairs.iter().filter(|p| p.1 == best).map(|p| (p.0, p.2)).collect();
        Some(MatchExample {
            caption: format!(
                "Left: September query {}; right: March map image {}; {} PnP inlier correspondences through this image (of {} for the query, {}).",
                r.image,
                name,
                pairs.len(),
                r.inliers,
                configs[pick].0
            ),
            query,
            reference,
            pairs,
        })
    });
    let report_runs: Vec<Run<'_>> = configs
        .iter()
        .zip(runs_results.iter().zip(&runs_scores))
        .map(|(c, (r, s))| Run { label: c.0.to_string(), results: r, scores: s, colour: c.3 })
        .collect();
    let build_md: String = builds.iter().map(|(l, s)| format!("### {l}\n{s}\n")).collect();
    let input = ReportInput {
        title: "KSI demo: March map, September localisation".into(),
        sections: vec![
            ("Localisation (September against March)".into(), localisation_md.clone()),
            ("Relative pose (RPE / APE)".into(), pose_md.clone()),
            ("Matching accuracy (consecutive frames)".into(), matching_md.clone()),
            ("Map builds (March)".into(), build_md),
        ],
        map_points: points,
        map_centres: (0..maps[1].num_images()).map(|k| nalgebra::Point3::from(maps[1].image(k).1.translation.vector)).collect(),
        gt,
        runs: report_runs,
        example,
    };
    let report_files = write_report(out, &input)?;
    println!();
    println!("report: {} ({} files)", out.join("report.html").display(), report_files.len());
    Ok(DemoSummary { matching_md, pose_md, localisation_md, builds, runs, report_files })
}
