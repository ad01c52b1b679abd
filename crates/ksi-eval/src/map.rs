//! Map points scored against GT depth (`ksi eval map`): how sound the triangulated points are,
//! per class and per track length.
//!
//! Takes a map and the session it was built from (its depth images are the GT); gives per class
//! (the point's label, `unlabelled` for none) the number of points, the median relative depth
//! error, the share within 10 % and beyond 50 % of the GT depth, and the points below the
//! ground (world z < -0.1 m; the synthetic world's ground is z = 0). A point's relative error is
//! the median over its observations of |z_map - z_gt| / z_gt, where z_map is the point's depth
//! in the observing camera and z_gt the GT depth at the keypoint's pixel (observations without
//! GT depth are skipped; a point with none is counted as `no GT`).
//!
//! The same rows are also given per track length (2, 3, 4-5, 6 or more views): two views along
//! an epipolar line cannot check a match's depth, and the split shows where the wrong depths
//! come from.

use std::collections::{BTreeMap, HashMap};
use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context as _, Result};
use ksi_core::stats::median;
use ksi_mapdb::MapDb;
use serde::Serialize;

/// Height below which a point is under the ground, metres (world z).
pub const BELOW_GROUND_M: f64 = -0.1;

/// One group's row of [`map_depth_report`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MapDepthRow {
    /// Class name, `unlabelled`, or `all` (by class); `2 views`, `3 views`, `4-5 views`,
    /// `6+ views` (by track length).
    pub group: String,
    /// Points of the class.
    pub points: usize,
    /// Points with at least one observation with GT depth.
    pub with_gt: usize,
    /// Median relative depth error over those.
    pub median_rel_error: Option<f64>,
    /// Share of them within 10 % of the GT depth.
    pub within_10: Option<f64>,
    /// Share within 10 % of the GT depth of some pixel of the 3x3 window around the keypoint
    /// (a keypoint on a depth edge, e.g. a thin pipe, may carry the depth behind it).
    pub within_10_3x3: Option<f64>,
    /// Share of them more than 50 % off.
    pub beyond_50: Option<f64>,
    /// Points below the ground.
    pub below_ground: usize,
}

/// [`map_depth_report`]: the rows by class (`all` last) and by track length, and the trunk
/// positions when the world's GT is at hand.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MapDepthReport {
    /// Per class, then `all`.
    pub by_class: Vec<MapDepthRow>,
    /// Per track length.
    pub by_track_length: Vec<MapDepthRow>,
    /// The map's trunk positions against `world.json` (none without it).
    pub trunks: Option<TrunkReport>,
}

/// The map's trunk instances (the positions `ksi-loc` answers with,
/// [`ksi_mapper::trunk_positions`]) against the GT trunk positions of `world.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrunkReport {
    /// Trunk instances in the map.
    pub mapped: usize,
    /// Trunks in the world.
    pub in_world: usize,
    /// Median horizontal distance of a mapped trunk to its GT position, metres.
    pub median_error_m: Option<f64>,
    /// Share of mapped trunks within 0.1 m of their GT position.
    pub within_0_1_m: Option<f64>,
    /// Largest horizontal error, metres.
    pub max_error_m: Option<f64>,
    /// At the GT pose of each map image: whether the map's nearest trunk is the GT nearest
    /// trunk (right / checked). This is the nearest-trunk answer with no pose error at all.
    pub nearest_right_at_gt_pose: (usize, usize),
}

fn trunk_report(db: &MapDb, world: &crate::world::WorldInfo) -> Result<TrunkReport> {
    let records: Vec<ksi_mapdb::Point3dRecord> = db.points3d()?.into_iter().map(|p| p.record).collect();
    let mapped = ksi_mapper::trunk_positions(&records);
    let gt: HashMap<u64, [f64; 2]> = world.objects.iter().filter(|o| o.class == "trunk").map(|o| (o.track_id, o.position)).collect();
    let mut errs: Vec<f64> =
        mapped.iter().filter_map(|(t, p)| gt.get(t).map(|g| ((p.x - g[0]).powi(2) + (p.y - g[1]).powi(2)).sqrt())).collect();
    let n = errs.len();
    let within = (n > 0).then(|| errs.iter().filter(|&&e| e <= 0.1).count() as f64 / n as f64);
    let max = errs.iter().copied().reduce(f64::max);
    let (mut right, mut checked) = (0, 0);
    for im in db.images()? {
        let c = im.record.world_from_camera.translation.vector;
        let near = mapped.iter().map(|(t, p)| (*t, (p.x - c.x).powi(2) + (p.y - c.y).powi(2))).min_by(|a, b| a.1.total_cmp(&b.1));
        if let (Some((t, _)), Some((g, _))) = (near, world.nearest_trunk(c.x, c.y)) {
            checked += 1;
            right += usize::from(t == g.track_id);
        }
    }
    Ok(TrunkReport {
        mapped: mapped.len(),
        in_world: gt.len(),
        median_error_m: median(&mut errs),
        within_0_1_m: within,
        max_error_m: max,
        nearest_right_at_gt_pose: (right, checked),
    })
}

/// Accumulated per-point errors of one table row.
#[derive(Default)]
struct Group {
    points: usize,
    errs: Vec<f64>,
    errs_3x3: Vec<f64>,
    below: usize,
}

fn track_length_group(n: usize) -> &'static str {
    match n {
        0..=2 => "2 views",
        3 => "3 views",
        4 | 5 => "4-5 views",
        _ => "6+ views",
    }
}

/// Per-class and per-track-length depth errors of the points of `map` against the GT depth of
/// `session` (the GT session of the frames the map was built from). Map images are matched to
/// its frames by time stamp (within 1 us), so a map built from a recording's thinned ingest
/// (other frame names) is scored against the full GT session.
pub fn map_depth_report(map: &Path, session: &Path) -> Result<MapDepthReport> {
    let db = MapDb::open_read_only(map).with_context(|| format!("opening {}", map.display()))?;
    let s = ksi_core::Session::open(session).with_context(|| format!("opening {}", session.display()))?;
    let stamps: Vec<f64> = s.meta.frames.iter().map(|f| f.timestamp).collect();
    // Per map image: its camera_from_world, keypoints and GT depth.
    let mut views = HashMap::new();
    for im in db.images()? {
        let Some(i) = crate::loc::frame_at_stamp(&stamps, im.record.stamp) else {
            anyhow::bail!(
                "{}: map image `{}` (stamp {:.6}) is not a frame of {} (give the GT session of the map's month)",
                map.display(),
                im.record.name,
                im.record.stamp,
                session.display()
            );
        };
        let depth = s.read_depth(i).with_context(|| format!("{}: depth of frame {i}", session.display()))?;
        views.insert(im.id, (im.record.world_from_camera.inverse(), db.keypoints(im.id)?, depth));
    }
    let mut per_class: BTreeMap<String, Group> = BTreeMap::new();
    let mut per_length: BTreeMap<String, Group> = BTreeMap::new();
    for p in db.points3d()? {
        let r = &p.record;
        let (mut errs, mut errs_3x3): (Vec<f64>, Vec<f64>) = r
            .observations
            .iter()
            .filter_map(|o| {
                let (cam_from_world, kps, depth) = views.get(&o.image)?;
                let (kp, d) = (kps.get(o.keypoint as usize)?, depth.as_ref()?);
                let (c, row) = (kp.x.round() as i64, kp.y.round() as i64);
                let gt_at = |c: i64, row: i64| -> Option<f64> {
                    if c < 0 || row < 0 || c >= i64::from(d.width) || row >= i64::from(d.height) {
                        return None;
                    }
                    let gt = f64::from(d.mm[row as usize * d.width as usize + c as usize]) / 1000.0;
                    (gt > 0.0).then_some(gt)
                };
                let z = (cam_from_world * r.xyz).z;
                let exact = (z - gt_at(c, row)?).abs() / gt_at(c, row)?;
                let window = (-1..=1)
                    .flat_map(|dy| (-1..=1).map(move |dx| (dx, dy)))
                    .filter_map(|(dx, dy)| gt_at(c + dx, row + dy).map(|g| (z - g).abs() / g))
                    .fold(exact, f64::min);
                Some((exact, window))
            })
            .unzip();
        let class = r.class.map_or("unlabelled".to_string(), |c| c.name().to_string());
        let (m, m3) = (median(&mut errs), median(&mut errs_3x3));
        let below = usize::from(r.xyz.z < BELOW_GROUND_M);
        let add = |table: &mut BTreeMap<String, Group>, key: String| {
            let e = table.entry(key).or_default();
            e.points += 1;
            e.below += below;
            e.errs.extend(m);
            e.errs_3x3.extend(m3);
        };
        add(&mut per_class, class);
        add(&mut per_class, "all".to_string());
        add(&mut per_length, track_length_group(r.observations.len()).to_string());
    }
    let rows = |t: BTreeMap<String, Group>| -> Vec<MapDepthRow> {
        t.into_iter()
            .map(|(group, mut g)| {
                let n = g.errs.len();
                let share = |v: &[f64], f: &dyn Fn(f64) -> bool| (n > 0).then(|| v.iter().filter(|&&e| f(e)).count() as f64 / n as f64);
                let (within_10, beyond_50) = (share(&g.errs, &|e| e <= 0.1), share(&g.errs, &|e| e > 0.5));
                let within_10_3x3 = share(&g.errs_3x3, &|e| e <= 0.1);
                MapDepthRow {
                    group,
                    points: g.points,
                    with_gt: n,
                    median_rel_error: median(&mut g.errs),
                    within_10,
                    within_10_3x3,
                    beyond_50,
                    below_ground: g.below,
                }
            })
            .collect()
    };
    let mut by_class = rows(per_class);
    // `all` last.
    by_class.sort_by_key(|r| r.group == "all");
    let trunks = match crate::world::WorldInfo::find(session)? {
        Some(w) => Some(trunk_report(&db, &w)?),
        None => None,
    };
    Ok(MapDepthReport { by_class, by_track_length: rows(per_length), trunks })
}

/// The report as two Markdown tables (by class, by track length).
pub fn map_depth_markdown(report: &MapDepthReport) -> String {
    let mut s = rows_markdown("class", &report.by_class);
    s.push('\n');
    s.push_str(&rows_markdown("track length", &report.by_track_length));
    if let Some(t) = &report.trunks {
        let m = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.3} m"));
        let (r, c) = t.nearest_right_at_gt_pose;
        let _ = write!(
            s,
            "\n| trunks mapped | in the world | median position error | within 0.1 m | largest error | nearest trunk right at the GT pose |\n|---|---|---|---|---|---|\n| {} | {} | {} | {} | {} | {r}/{c} ({:.1} %) |\n",
            t.mapped,
            t.in_world,
            m(t.median_error_m),
            t.within_0_1_m.map_or("-".to_string(), |x| format!("{:.1} %", 100.0 * x)),
            m(t.max_error_m),
            100.0 * r as f64 / c.max(1) as f64
        );
    }
    s
}

fn rows_markdown(what: &str, rows: &[MapDepthRow]) -> String {
    let pct = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{:.1} %", 100.0 * x));
    let mut s = format!(
        "| {what} | points | with GT depth | median depth error | within 10 % | within 10 % (3x3) | more than 50 % off | below ground |\n|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {} |",
            r.group,
            r.points,
            r.with_gt,
            pct(r.median_rel_error),
            pct(r.within_10),
            pct(r.within_10_3x3),
            pct(r.beyond_50),
            r.below_ground
        );
    }
    s
}

/// `ksi eval map <session> --map m.sqlite [--table t.md]`: the table (also written to `table`,
/// with its rows as JSON beside it).
pub fn eval_map_cmd(session: &Path, map: &Path, table: Option<&Path>) -> Result<String> {
    let report = map_depth_report(map, session)?;
    let md = map_depth_markdown(&report);
    if let Some(t) = table {
        ksi_core::io::write_atomic(t, md.as_bytes()).with_context(|| format!("writing {}", t.display()))?;
        ksi_core::io::write_json_atomic(&t.with_extension("json"), &report).with_context(|| format!("writing {}", t.display()))?;
    }
    Ok(format!(
        "map points against the GT depth of {} (a point's error: the median over its observations of |z_map - z_gt| / z_gt; below ground: z < {BELOW_GROUND_M} m):\n{md}",
        session.display()
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn map_points_are_scored_against_the_gt_depth_per_class() {
        let dir = tempfile::tempdir().expect("tmp");
        let cfg = ksi_sim::SimConfig {
            months: vec![ksi_sim::Month::March],
            max_frames: 6,
            frame_spacing: 0.5,
            loop_length: 20.0,
            ..ksi_sim::SimConfig::quick()
        };
        ksi_sim::write_world(&cfg, dir.path(), false).expect("sim");
        let session = dir.path().join("march");
        let map = dir.path().join("m.sqlite");
        let bo = ksi_mapper::BuildOptions { max_keypoints: 1000, ..ksi_mapper::BuildOptions::default() };
        ksi_mapper::build_map(&session, &map, &ksi_mapper::AnnotationMasks, &bo).expect("build");
        let report = map_depth_report(&map, &session).expect("report");
        let rows = &report.by_class;
        let all = rows.last().expect("rows");
        assert_eq!(all.group, "all");
        let points = MapDb::open_read_only(&map).expect("open").points3d().expect("points");
        let stored = points.len();
        assert_eq!(all.points, stored, "every point counted once in `all`");
        assert_eq!(rows[..rows.len() - 1].iter().map(|r| r.points).sum::<usize>(), stored, "and once in its class");
        assert_eq!(report.by_track_length.iter().map(|r| r.points).sum::<usize>(), stored, "and once by track length");
        let two = points.iter().filter(|p| p.record.observations.len() == 2).count();
        assert_eq!(report.by_track_length.iter().find(|r| r.group == "2 views").map_or(0, |r| r.points), two);
        assert!(all.with_gt * 10 >= all.points * 9, "the synthetic session has depth everywhere: {all:?}");
        assert_eq!(all.below_ground, 0, "the build drops points below the ground under the path: {all:?}");
        // Most triangulated points are where the GT depth says.
        assert!(all.median_rel_error.expect("median") < 0.1 && all.within_10.expect("share") > 0.5, "{all:?}");
        let trunks = report.trunks.as_ref().expect("the synthetic world has world.json");
        assert!(trunks.mapped > 0 && trunks.mapped <= trunks.in_world, "{trunks:?}");
        assert!(trunks.median_error_m.expect("matched") < 0.3, "{trunks:?}");
        assert_eq!(trunks.nearest_right_at_gt_pose.1, 6, "one check per map image");
        let md = map_depth_markdown(&report);
        assert!(md.contains("| all | ") && md.contains("within 10 %") && md.contains("| track length |"), "{md}");
        // Another session's frames are refused by name.
        let other = dir.path().join("other");
        ksi_sim::write_world(&ksi_sim::SimConfig { months: vec![ksi_sim::Month::September], ..cfg }, &other, false).expect("sim");
        std::fs::rename(other.join("september/images/000000.png"), other.join("september/images/x.png")).expect("rename");
        let mut meta: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(other.join("september/session.json")).expect("read")).expect("json");
        meta["frames"][0]["image"] = "images/x.png".into();
        std::fs::write(other.join("september/session.json"), meta.to_string()).expect("write");
        let e = map_depth_report(&map, &other.join("september")).expect_err("not the map's session").to_string();
        assert!(e.contains("000000.png") && e.contains("not a frame"), "{e}");
    }
}
