//! Builds a KSI map from a session with poses and annotations:
//! `cargo run -p ksi-examples --bin build_map -- <session> <map.sqlite>`
//! (e.g. a session of `ksi sim --months march --out world/`).

use anyhow::{Context, Result};
use ksi_mapper::{AnnotationMasks, BuildOptions};

fn main() -> Result<()> {
    let mut args = std::env::args().skip(1);
    let (Some(session), Some(map)) = (args.next(), args.next()) else {
        anyhow::bail!("usage: build_map <session> <map.sqlite>");
    };
    // SIFT + KSI, 2000 keypoints, guided MNN: the defaults of `ksi-map build`.
    let opts = BuildOptions { progress: true, ..BuildOptions::default() };
    let stats = ksi_mapper::build_map(session.as_ref(), map.as_ref(), &AnnotationMasks, &opts)
        .with_context(|| format!("building {map} from {session}"))?;
    println!("{stats}");
    Ok(())
}
