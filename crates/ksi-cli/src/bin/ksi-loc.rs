//! `ksi-loc`: 6-DoF localisation of a session's frames against a KSI map (`ksi-mapper`); the
//! work is in `ksi_cli::mapper_cmd`.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "ksi-loc", version, about = "Localise a session against a KSI map: retrieval, 2D-3D matching, PnP RANSAC")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Localise every frame of a session; failed queries are reported as failures, never given a pose.
    Query(ksi_cli::mapper_cmd::QueryArgs),
}

fn main() -> ExitCode {
    ksi_core::pipe::exit_quietly_on_broken_pipe();
    let Cmd::Query(a) = Cli::parse().cmd;
    match a.run() {
        Ok(text) => {
            print!("{text}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
