//! `ksi-map`: KSI reference maps. `build` runs the mapper (`ksi-mapper`, through
//! `ksi_cli::mapper_cmd`) on a session with known poses; `info`, `check` and `export` work on any
//! map file written through `ksi-mapdb`.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::{Parser, Subcommand};
use ksi_mapdb::{MapDb, PlyColour};

#[derive(Parser)]
#[command(name = "ksi-map", version, about = "KSI reference maps (SQLite): build, inspect, check, export")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Build a map from a session with known poses (poses.tum) and instance masks (annotations).
    Build(Box<ksi_cli::mapper_cmd::BuildArgs>),
    /// Counts, metadata, build state and instances per class.
    Info {
        /// Map file.
        map: PathBuf,
    },
    /// SQLite integrity, foreign keys and map consistency; exits non-zero on any problem.
    Check {
        /// Map file.
        map: PathBuf,
    },
    /// Export as a COLMAP text model and/or a PLY point cloud.
    Export {
        /// Map file.
        map: PathBuf,
        /// Folder for cameras.txt, images.txt, points3D.txt.
        #[arg(long)]
        colmap: Option<PathBuf>,
        /// PLY output file.
        #[arg(long)]
        ply: Option<PathBuf>,
        /// Colour PLY points by class instead of their own colour.
        #[arg(long)]
        by_class: bool,
    },
}

fn run(cli: Cli) -> Result<ExitCode> {
    match cli.cmd {
        Cmd::Build(a) => {
            println!("{}", a.run()?);
            Ok(ExitCode::SUCCESS)
        }
        Cmd::Info { map } => {
            print!("{}", ksi_cli::mapper_cmd::info(&map)?);
            Ok(ExitCode::SUCCESS)
        }
        Cmd::Check { map } => {
            let db = MapDb::open_read_only(&map)?;
            let report = db.check()?;
            println!("{report}");
            Ok(if report.is_ok() { ExitCode::SUCCESS } else { ExitCode::FAILURE })
        }
        Cmd::Export { map, colmap, ply, by_class } => {
            anyhow::ensure!(colmap.is_some() || ply.is_some(), "nothing to export: give --colmap DIR and/or --ply FILE");
            let db = MapDb::open_read_only(&map)?;
            if let Some(dir) = colmap {
                let s = db.export_colmap(&dir)?;
                println!("COLMAP text model in {}: {} cameras, {} images, {} points", dir.display(), s.cameras, s.images, s.points);
            }
            if let Some(p) = ply {
                let n = db.export_ply(&p, if by_class { PlyColour::Class } else { PlyColour::Rgb })?;
                println!("PLY {}: {n} points", p.display());
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}

fn main() -> ExitCode {
    ksi_core::pipe::exit_quietly_on_broken_pipe();
    match run(Cli::parse()) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
