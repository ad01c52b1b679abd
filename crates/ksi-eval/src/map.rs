//! Map points scored against GT depth (`ksi eval map`): how sound the triangulated points are,
//! per class.
//!
//! Takes a map and the session it was built from (its depth images are the GT); gives per class
//! (the point's label, `unlabelled` for none) the number of points, the median relative depth
//! error, the share within 10 % and beyond 50 % of the GT depth, and the points below the
//! ground (world z < -0.1 m; the synthetic world's ground is z = 0). A point's relative error is
//! the median over its observations of |z_map - z_gt| / z_gt, where z_map is the point's depth
//! in the observing camera and z_gt the GT depth at the keypoint's pixel (observations without
//! GT depth are skipped; a point with none is counted as `no GT`).

use std::collections::{BTreeMap, HashMap};
use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context as _, Result};
use ksi_core::stats::median;
use ksi_mapdb::MapDb;
use serde::Serialize;

/// Height below which a point is under the ground, metres (world z).
pub const BELOW_GROUND_M: f64 = -0.1;

/// One class's row of [`map_depth_report`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MapDepthRow {
    /// Class name, `unlabelled`, or `all`.
    pub class: String,
    /// Points of the class.
    pub points: usize,
    /// Points with at least one observation with GT depth.
    pub with_gt: usize,
    /// Median relative depth error over those.
    pub median_rel_error: Option<f64>,
    /// Share of them within 10 % of the GT depth.
    pub within_10: Option<f64>,
    /// Share of them more than 50 % off.
    pub beyond_50: Option<f64>,
    /// Points below the ground.
    pub below_ground: usize,
}

/// Per-class depth errors of the points of `map` against the GT depth of `session` (the
/// session the map was built from: images are matched by name).
pub fn map_depth_report(map: &Path, session: &Path) -> Result<Vec<MapDepthRow>> {
    let db = MapDb::open_read_only(map).with_context(|| format!("opening {}", map.display()))?;
    let s = ksi_core::Session::open(session).with_context(|| format!("opening {}", session.display()))?;
    let frame_of: HashMap<&str, usize> = s.meta.frames.iter().enumerate().map(|(i, f)| (f.image.as_str(), i)).collect();
    // Per map image: its camera_from_world, keypoints and GT depth.
    let mut views = HashMap::new();
    for im in db.images()? {
        let Some(&i) = frame_of.get(im.record.name.as_str()) else {
            anyhow::bail!(
                "{}: map image `{}` is not a frame of {} (give the session the map was built from)",
                map.display(),
                im.record.name,
                session.display()
            );
        };
        let depth = s.read_depth(i).with_context(|| format!("{}: depth of frame {i}", session.display()))?;
        views.insert(im.id, (im.record.world_from_camera.inverse(), db.keypoints(im.id)?, depth));
    }
    let mut per_class: BTreeMap<String, (usize, Vec<f64>, usize)> = BTreeMap::new();
    for p in db.points3d()? {
        let r = &p.record;
        let mut errs: Vec<f64> = r
            .observations
            .iter()
            .filter_map(|o| {
                let (cam_from_world, kps, depth) = views.get(&o.image)?;
                let (kp, d) = (kps.get(o.keypoint as usize)?, depth.as_ref()?);
                let (c, row) = (kp.x.round() as i64, kp.y.round() as i64);
                if c < 0 || row < 0 || c >= i64::from(d.width) || row >= i64::from(d.height) {
                    return None;
                }
                let gt = f64::from(d.mm[row as usize * d.width as usize + c as usize]) / 1000.0;
                let z = (cam_from_world * r.xyz).z;
                (gt > 0.0).then(|| (z - gt).abs() / gt)
            })
            .collect();
        let class = r.class.map_or("unlabelled".to_string(), |c| c.name().to_string());
        for key in [class, "all".to_string()] {
            let e = per_class.entry(key).or_default();
            e.0 += 1;
            e.2 += usize::from(r.xyz.z < BELOW_GROUND_M);
            if let Some(m) = median(&mut errs) {
                e.1.push(m);
            }
        }
    }
    let mut rows: Vec<MapDepthRow> = per_class
        .into_iter()
        .map(|(class, (points, mut errs, below_ground))| {
            let n = errs.len();
            let share = |f: &dyn Fn(f64) -> bool| (n > 0).then(|| errs.iter().filter(|&&e| f(e)).count() as f64 / n as f64);
            let (within_10, beyond_50) = (share(&|e| e <= 0.1), share(&|e| e > 0.5));
            MapDepthRow { class, points, with_gt: n, median_rel_error: median(&mut errs), within_10, beyond_50, below_ground }
        })
        .collect();
    // `all` last.
    rows.sort_by_key(|r| r.class == "all");
    Ok(rows)
}

/// The rows as a Markdown table.
pub fn map_depth_markdown(rows: &[MapDepthRow]) -> String {
    let pct = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{:.1} %", 100.0 * x));
    let mut s = String::from(
        "| class | points | with GT depth | median depth error | within 10 % | more than 50 % off | below ground |\n|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} |",
            r.class,
            r.points,
            r.with_gt,
            pct(r.median_rel_error),
            pct(r.within_10),
            pct(r.beyond_50),
            r.below_ground
        );
    }
    s
}

/// `ksi eval map <session> --map m.sqlite [--table t.md]`: the table (also written to `table`,
/// with its rows as JSON beside it).
pub fn eval_map_cmd(session: &Path, map: &Path, table: Option<&Path>) -> Result<String> {
    let rows = map_depth_report(map, session)?;
    let md = map_depth_markdown(&rows);
    if let Some(t) = table {
        ksi_core::io::write_atomic(t, md.as_bytes()).with_context(|| format!("writing {}", t.display()))?;
        ksi_core::io::write_json_atomic(&t.with_extension("json"), &rows).with_context(|| format!("writing {}", t.display()))?;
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
        let rows = map_depth_report(&map, &session).expect("report");
        let all = rows.last().expect("rows");
        assert_eq!(all.class, "all");
        let stored = MapDb::open_read_only(&map).expect("open").points3d().expect("points").len();
        assert_eq!(all.points, stored, "every point counted once in `all`");
        assert_eq!(rows[..rows.len() - 1].iter().map(|r| r.points).sum::<usize>(), stored, "and once in its class");
        assert!(all.with_gt * 10 >= all.points * 9, "the synthetic session has depth everywhere: {all:?}");
        // Most triangulated points are where the GT depth says.
        assert!(all.median_rel_error.expect("median") < 0.1 && all.within_10.expect("share") > 0.5, "{all:?}");
        let md = map_depth_markdown(&rows);
        assert!(md.contains("| all | ") && md.contains("within 10 %"), "{md}");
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
