//! One image localised against a map (ksi-mapper).
//!
//! In: two drives through the same March vineyard (made here): frames every 0.5 m build the map,
//! and the second drive, with frames every 0.7 m, gives the query (its second frame, 0.7 m along,
//! between two map images). Out: `OUT/map.sqlite`; prints the query's status and the error of its
//! pose against the drive's GT pose.

use ksi_core::Session;
use ksi_mapper::{AnnotationMasks, BuildOptions, QueryOptions, QueryStatus};
use ksi_sim::Month;

fn main() -> anyhow::Result<()> {
    let out = ksi_examples::out_dir("localise");
    let mapped = ksi_examples::tiny_world(&out.join("drive-1"), &[Month::March], 8, 0.5)?;
    let query = ksi_examples::tiny_world(&out.join("drive-2"), &[Month::March], 2, 0.7)?;
    let map = out.join("map.sqlite");
    ksi_mapper::build_map(&mapped[0], &map, &AnnotationMasks, &BuildOptions { max_keypoints: 1000, ..BuildOptions::default() })?;

    // Bag-of-words retrieval, 2D-3D matching, PnP RANSAC; `frames: 2` stops after frame 1.
    let results = ksi_mapper::localise_session(&query[0], &map, &AnnotationMasks, &QueryOptions { frames: 2, ..QueryOptions::default() })?;
    let r = results.last().ok_or_else(|| anyhow::anyhow!("no query result"))?;
    println!("query {}: {:?}, {} matches, {} PnP inliers, retrieved {:?}", r.image, r.status, r.matches, r.inliers, r.retrieved);
    match (r.status, r.world_from_camera) {
        (QueryStatus::Localised, Some(world_from_camera)) => {
            let gt = Session::open(&query[0])?.read_poses()?.ok_or_else(|| anyhow::anyhow!("query drive has no poses"))?;
            let error = (world_from_camera.translation.vector - gt[r.frame].world_from_camera.translation.vector).norm();
            println!("localised {error:.3} m from the GT camera centre");
        }
        _ => println!("not localised: {}", r.reason.as_deref().unwrap_or("no reason given")),
    }
    Ok(())
}
