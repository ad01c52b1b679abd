//! Library side of the `ksi` command line: the subcommands' work lives here so it can be tested
//! and reused; the binaries only parse arguments and print.

pub mod bench;
pub mod bench_data;
pub mod bench_map;
pub mod bench_onnx;
pub mod demo;
pub mod encoder_cmd;
pub mod eval_pairing;
pub mod ksi_bench;
pub mod mapper_cmd;
pub mod pipeline;
pub mod pose_cmd;
pub mod segment;
pub mod sheet;

use std::path::Path;

use anyhow::Result;
use ksi_core::Session;
use ksi_core::session::ValidationReport;

/// Opens a session and checks every file it names, decoding every image and depth file.
pub fn validate_session(dir: &Path) -> Result<ValidationReport> {
    let s = Session::open(dir)?;
    Ok(s.validate(true)?)
}
