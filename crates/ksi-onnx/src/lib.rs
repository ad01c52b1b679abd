//! ONNX inference for the KSI suite: every model (segmenter, learned features, matcher, mask
//! encoder) runs through [`OnnxModel`].
//!
//! Takes an ONNX file (or its bytes) and named `f32` input tensors; gives the named output
//! tensors as `f32` (integer and boolean outputs are converted, so `int64` keypoints and match
//! indices come out exact up to 2^24).
//!
//! This wraps `ort` 2.0 (the maintained Rust binding of ONNX Runtime's C API) instead of
//! binding ONNX Runtime or tract by hand. `ort` talks to whatever `OrtApi` table it is given, so
//! the backend is a cargo feature:
//! - `tract` (default): the pure-Rust `ort-tract` table (tract 0.23), with graph optimisation
//!   level 3; nothing to install, `cargo test` just works;
//! - `onnxruntime`: ONNX Runtime's own table, loaded at run time from the shared library named by
//!   `ORT_DYLIB_PATH` (`tools/fetch_onnxruntime.sh` fetches it from the PyPI wheel). It needs
//!   ONNX Runtime >= 1.24 (C API version 24).
//!
//! When both features end up enabled (cargo unifies features across the crates that depend on
//! this one), onnxruntime is used unless `KSI_ONNX_BACKEND=tract` is set; [`OnnxModel::backend`]
//! says which one runs. The library is loaded once per process with `libloading` and its table
//! handed to `ort::set_api`, which is why both can live in one build (ort's own `load-dynamic`
//! feature cannot be combined with an alternative backend).
//!
//! Model metadata (`metadata_props`, e.g. ultralytics' `names`) is read from the ONNX protobuf
//! directly, because the tract table does not implement ONNX Runtime's metadata calls.
//!
//! Modules: [`extractor`] (SuperPoint / ALIKED / DISK style keypoint extractors), [`yolo`]
//! (ultralytics YOLO-seg post-processing), [`segment`] (writing predictions into a session),
//! [`lightglue`] (LightGlue-style matchers), [`graph`] (writing small ONNX models from Rust).

// Range checks are written `!(a < b)` on purpose: a NaN takes the rejecting branch.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

#[cfg(not(any(feature = "tract", feature = "onnxruntime")))]
compile_error!("ksi-onnx needs a backend: enable the `tract` (default) or the `onnxruntime` feature");

mod backend;
pub mod bench;
pub mod dense;
pub mod extractor;
pub mod graph;
pub mod lightglue;
mod model;
pub mod segment;
pub mod yolo;

pub use model::{OnnxModel, TensorInfo};

/// Errors of ONNX inference. Each names the model (its path or label) and the tensor or field.
#[derive(Debug, thiserror::Error)]
pub enum OnnxError {
    /// The model file does not exist.
    #[error("ONNX model {path}: no such file")]
    NotFound {
        /// The path given.
        path: String,
    },
    /// The file could not be read or parsed as an ONNX model.
    #[error("ONNX model {path}: cannot load: {msg}")]
    Load {
        /// Path or label of the model.
        path: String,
        /// What went wrong.
        msg: String,
    },
    /// The backend could not be initialised (e.g. ONNX Runtime library missing).
    #[error("ONNX backend {backend}: {msg}")]
    Backend {
        /// `tract` or `onnxruntime`.
        backend: &'static str,
        /// What went wrong.
        msg: String,
    },
    /// An input tensor does not have the shape the model declares (or the caller requires).
    #[error("ONNX model {model}: input `{input}`: expected shape {expected}, got {got}")]
    InputShape {
        /// Model path or label.
        model: String,
        /// Input name.
        input: String,
        /// Declared shape, `?` for dynamic axes.
        expected: String,
        /// Shape given.
        got: String,
    },
    /// An input is missing, unknown, or of the wrong element type.
    #[error("ONNX model {model}: input `{input}`: {msg}")]
    Input {
        /// Model path or label.
        model: String,
        /// Input name.
        input: String,
        /// What is wrong.
        msg: String,
    },
    /// The model's declared or produced outputs do not fit what the caller expects.
    #[error("ONNX model {model}: output `{output}`: {msg}")]
    Output {
        /// Model path or label.
        model: String,
        /// Output name (or `*` for the output list).
        output: String,
        /// What is wrong.
        msg: String,
    },
    /// The backend failed while running the model.
    #[error("ONNX model {model}: inference failed: {msg}")]
    Run {
        /// Model path or label.
        model: String,
        /// Backend message.
        msg: String,
    },
    /// A metadata entry is missing or malformed (e.g. ultralytics `names`).
    #[error("ONNX model {model}: metadata `{key}`: {msg}")]
    Metadata {
        /// Model path or label.
        model: String,
        /// Metadata key.
        key: String,
        /// What is wrong.
        msg: String,
    },
    /// An argument given by the caller is unusable (empty keypoint set, wrong mask size, ...).
    #[error("{what}: {msg}")]
    Invalid {
        /// The argument (e.g. `keypoints0`, `image`).
        what: String,
        /// What is wrong.
        msg: String,
    },
    /// Reading or writing a session failed.
    #[error(transparent)]
    Core(#[from] ksi_core::CoreError),
}

/// Formats a shape as `[1, 3, ?, ?]`.
pub(crate) fn fmt_shape<T: std::fmt::Display>(dims: impl IntoIterator<Item = Option<T>>) -> String {
    let parts: Vec<String> = dims.into_iter().map(|d| d.map_or("?".to_string(), |d| d.to_string())).collect();
    format!("[{}]", parts.join(", "))
}
