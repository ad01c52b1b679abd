//! Localises one frame of a session against a map built by `build_map`:
//! `cargo run -p ksi-examples --bin localise_image -- <session> <map.sqlite> [frame]`.

use anyhow::{Context, Result};
use ksi_core::Session;
use ksi_mapdb::MapDb;
use ksi_mapper::{AnnotationMasks, LocalisedMap, QueryOptions, QueryStatus};

fn main() -> Result<()> {
    let mut args = std::env::args().skip(1);
    let (Some(session), Some(map)) = (args.next(), args.next()) else {
        anyhow::bail!("usage: localise_image <session> <map.sqlite> [frame]");
    };
    let frame: usize = args.next().map(|f| f.parse()).transpose().context("frame: not a number")?.unwrap_or(0);
    let session = Session::open(&session)?;
    // KSI descriptors (the map's default), bag-of-words retrieval (no pose prior).
    let opts = QueryOptions { ksi: true, ..QueryOptions::default() };
    let db = MapDb::open_read_only(&map)?;
    let loaded = LocalisedMap::load(&db, opts.ksi)?;
    let r = ksi_mapper::localise_frame(&session, &loaded, &AnnotationMasks, frame, None, &opts)?;
    match (r.status, r.world_from_camera) {
        (QueryStatus::Localised, Some(p)) => {
            let t = p.translation.vector;
            println!(
                "{}: localised with {} inliers of {} matches at ({:.2}, {:.2}, {:.2}) m",
                r.image, r.inliers, r.matches, t.x, t.y, t.z
            );
            if let Some(s) = &r.semantic {
                println!("  nearest trunk of the map: {:?} at {:.2?} m", s.trunk_track, s.distance_m);
            }
        }
        _ => println!("{}: not localised ({})", r.image, r.reason.as_deref().unwrap_or("?")),
    }
    Ok(())
}
