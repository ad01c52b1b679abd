//! A map database from a session with GT poses (ksi-mapper).
//!
//! In: a tiny synthetic March session (made here). Out: `OUT/march.map.sqlite` (keypoints, plain
//! and KSI descriptors, triangulated points with their class and track id, a BoW vocabulary);
//! prints the build statistics.

use ksi_mapper::{AnnotationMasks, BuildOptions};
use ksi_sim::Month;

fn main() -> anyhow::Result<()> {
    let out = ksi_examples::out_dir("build_map");
    let sessions = ksi_examples::tiny_world(&out, &[Month::March], 8, 0.5)?;
    let map = out.join("march.map.sqlite");
    // Masks from the session's annotations; KSI and SIFT as `ksi-map build` has them.
    let stats =
        ksi_mapper::build_map(&sessions[0], &map, &AnnotationMasks, &BuildOptions { max_keypoints: 1000, ..BuildOptions::default() })?;
    println!("{stats}");
    println!("map: {}", map.display());
    Ok(())
}
