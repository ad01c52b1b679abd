//! [`OnnxModel`]: one loaded ONNX graph with validated `f32` in/out.
//!
//! Concurrent runs: onnxruntime parallelises inside one run, so its one session serves every
//! caller in turn. tract runs a graph on one thread, so on tract a model keeps a small pool of
//! sessions (up to [`OnnxModel::max_sessions`], one per core by default), built from the model's
//! bytes the first time that many callers run it at once: two frames segmented on two threads
//! then take the time of one.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::{Condvar, Mutex};

use ort::session::Session;
use ort::session::builder::GraphOptimizationLevel;
use ort::value::{DynValue, Tensor, TensorElementType};

use crate::{OnnxError, backend, fmt_shape};

/// Name, shape and element type of a model input or output.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TensorInfo {
    /// Tensor name as in the graph.
    pub name: String,
    /// Declared shape; `None` is a dynamic (symbolic or unknown) axis.
    pub shape: Vec<Option<usize>>,
    /// Element type as ONNX names it (`f32`, `i64`, ...).
    pub elem: String,
}

impl TensorInfo {
    /// Shape as text, `?` for dynamic axes.
    pub fn shape_string(&self) -> String {
        fmt_shape(self.shape.iter().copied())
    }
}

/// Sessions of one model not in use, and how many exist.
struct Pool {
    idle: Vec<Session>,
    built: usize,
}

/// A loaded ONNX model. `Send + Sync`; concurrent runs share a pool of sessions (see the module
/// docs), and wait for one when all are busy.
pub struct OnnxModel {
    label: String,
    pool: Mutex<Pool>,
    freed: Condvar,
    /// The serialised model, to build more sessions (empty when the pool holds one at most).
    bytes: Vec<u8>,
    max_sessions: usize,
    inputs: Vec<TensorInfo>,
    outputs: Vec<TensorInfo>,
    metadata: BTreeMap<String, String>,
}

impl std::fmt::Debug for OnnxModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnnxModel").field("label", &self.label).field("inputs", &self.inputs).field("outputs", &self.outputs).finish()
    }
}

/// Just the `metadata_props` of an ONNX `ModelProto` (prost skips every other field).
#[derive(Clone, PartialEq, prost::Message)]
struct ModelMetadataOnly {
    #[prost(message, repeated, tag = "14")]
    metadata_props: Vec<StringEntry>,
}

#[derive(Clone, PartialEq, prost::Message)]
struct StringEntry {
    #[prost(string, tag = "1")]
    key: String,
    #[prost(string, tag = "2")]
    value: String,
}

impl OnnxModel {
    /// Loads a model file.
    pub fn load(path: &Path) -> Result<Self, OnnxError> {
        let label = path.display().to_string();
        if !path.is_file() {
            return Err(OnnxError::NotFound { path: label });
        }
        let bytes = std::fs::read(path).map_err(|e| OnnxError::Load { path: label.clone(), msg: e.to_string() })?;
        Self::from_bytes(&bytes, &label)
    }

    /// Loads a model from its serialised bytes; `label` names it in errors.
    pub fn from_bytes(bytes: &[u8], label: &str) -> Result<Self, OnnxError> {
        let load_err = |msg: String| OnnxError::Load { path: label.to_string(), msg };
        let meta = <ModelMetadataOnly as prost::Message>::decode(bytes).map_err(|e| load_err(format!("not an ONNX protobuf: {e}")))?;
        let metadata = meta.metadata_props.into_iter().map(|e| (e.key, e.value)).collect();
        let session = build_session(bytes, label)?;
        let info = |o: &ort::value::Outlet| {
            let dtype = o.dtype();
            TensorInfo {
                name: o.name().to_string(),
                shape: dtype.tensor_shape().map(|s| s.iter().map(|&d| usize::try_from(d).ok()).collect()).unwrap_or_default(),
                elem: dtype.tensor_type().map_or_else(|| dtype.to_string(), |t| t.to_string()),
            }
        };
        let inputs = session.inputs().iter().map(info).collect();
        let outputs = session.outputs().iter().map(info).collect();
        let max_sessions = if backend::selected() == "tract" { std::thread::available_parallelism().map_or(1, |n| n.get()) } else { 1 };
        Ok(Self {
            label: label.to_string(),
            pool: Mutex::new(Pool { idle: vec![session], built: 1 }),
            freed: Condvar::new(),
            bytes: if max_sessions > 1 { bytes.to_vec() } else { Vec::new() },
            max_sessions,
            inputs,
            outputs,
            metadata,
        })
    }

    /// Most sessions this model runs at once (1 on onnxruntime, the number of cores on tract).
    pub fn max_sessions(&self) -> usize {
        self.max_sessions
    }

    /// Caps the pool at `n` sessions (at least 1, at most [`Self::max_sessions`]), e.g. to keep
    /// a model to one core.
    pub fn limit_sessions(&mut self, n: usize) {
        self.max_sessions = n.clamp(1, self.max_sessions);
    }

    /// An idle session, a new one if the pool may grow, or the next one freed.
    fn acquire(&self) -> Result<Session, OnnxError> {
        let mut pool = self.pool.lock().unwrap_or_else(|p| p.into_inner());
        loop {
            if let Some(s) = pool.idle.pop() {
                return Ok(s);
            }
            if pool.built < self.max_sessions && !self.bytes.is_empty() {
                pool.built += 1;
                drop(pool);
                let built = build_session(&self.bytes, &self.label);
                if built.is_err() {
                    self.pool.lock().unwrap_or_else(|p| p.into_inner()).built -= 1;
                }
                return built;
            }
            pool = self.freed.wait(pool).unwrap_or_else(|p| p.into_inner());
        }
    }

    fn release(&self, session: Session) {
        self.pool.lock().unwrap_or_else(|p| p.into_inner()).idle.push(session);
        self.freed.notify_one();
    }

    /// Path or label the model was loaded from.
    pub fn label(&self) -> &str {
        &self.label
    }

    /// Declared inputs, in graph order.
    pub fn inputs(&self) -> &[TensorInfo] {
        &self.inputs
    }

    /// Declared outputs, in graph order.
    pub fn outputs(&self) -> &[TensorInfo] {
        &self.outputs
    }

    /// ONNX `metadata_props` (ultralytics' `names`, `imgsz`, `task`; our `producer` info).
    pub fn metadata(&self) -> &BTreeMap<String, String> {
        &self.metadata
    }

    /// The backend this process runs models on: `"tract"` or `"onnxruntime"`.
    pub fn backend() -> &'static str {
        backend::selected()
    }

    /// The declared input named `name`.
    pub fn input(&self, name: &str) -> Option<&TensorInfo> {
        self.inputs.iter().find(|t| t.name == name)
    }

    /// The declared output named `name`.
    pub fn output(&self, name: &str) -> Option<&TensorInfo> {
        self.outputs.iter().find(|t| t.name == name)
    }

    /// Runs the model on `(name, shape, data)` inputs (every declared input, `f32`) and returns
    /// every output as `(name, shape, data)` in graph order, converted to `f32`.
    ///
    /// Shapes are checked against the declaration first (rank, fixed axes, data length), so a
    /// wrong tensor is an [`OnnxError::InputShape`] naming the input, not a backend crash.
    #[allow(clippy::type_complexity)]
    pub fn run_f32(&self, inputs: &[(&str, &[usize], &[f32])]) -> Result<Vec<(String, Vec<usize>, Vec<f32>)>, OnnxError> {
        let model = || self.label.clone();
        for (name, _, _) in inputs {
            if self.input(name).is_none() {
                let known: Vec<&str> = self.inputs.iter().map(|t| t.name.as_str()).collect();
                return Err(OnnxError::Input {
                    model: model(),
                    input: name.to_string(),
                    msg: format!("no such input (model has {known:?})"),
                });
            }
        }
        let mut values: Vec<(String, ort::session::SessionInputValue<'static>)> = Vec::with_capacity(self.inputs.len());
        for decl in &self.inputs {
            let Some((_, shape, data)) = inputs.iter().find(|(n, _, _)| *n == decl.name) else {
                return Err(OnnxError::Input { model: model(), input: decl.name.clone(), msg: "not given".into() });
            };
            if decl.elem != TensorElementType::Float32.to_string() {
                return Err(OnnxError::Input {
                    model: model(),
                    input: decl.name.clone(),
                    msg: format!("declared as {}, only f32 inputs are supported", decl.elem),
                });
            }
            let fits = decl.shape.len() == shape.len() && decl.shape.iter().zip(shape.iter()).all(|(d, s)| d.is_none_or(|d| d == *s));
            let numel: usize = shape.iter().product();
            if !fits || numel != data.len() {
                let got = if numel == data.len() {
                    fmt_shape(shape.iter().map(|&s| Some(s)))
                } else {
                    format!("{} with {} values", fmt_shape(shape.iter().map(|&s| Some(s))), data.len())
                };
                return Err(OnnxError::InputShape { model: model(), input: decl.name.clone(), expected: decl.shape_string(), got });
            }
            let tensor = Tensor::from_array((shape.to_vec(), data.to_vec())).map_err(|e| OnnxError::Input {
                model: model(),
                input: decl.name.clone(),
                msg: e.to_string(),
            })?;
            values.push((decl.name.clone(), tensor.into()));
        }
        let mut session = self.acquire()?;
        let out = (|| {
            let outputs = session.run(values).map_err(|e| OnnxError::Run { model: model(), msg: e.to_string() })?;
            let mut out = Vec::with_capacity(outputs.len());
            for (name, value) in outputs.iter() {
                let (shape, data) = to_f32(&value).map_err(|msg| OnnxError::Output { model: model(), output: name.to_string(), msg })?;
                out.push((name.to_string(), shape, data));
            }
            Ok(out)
        })();
        self.release(session);
        out
    }

    /// Like [`run_f32`](Self::run_f32) but returns the outputs by name.
    #[allow(clippy::type_complexity)]
    pub fn run_named(&self, inputs: &[(&str, &[usize], &[f32])]) -> Result<BTreeMap<String, (Vec<usize>, Vec<f32>)>, OnnxError> {
        Ok(self.run_f32(inputs)?.into_iter().map(|(n, s, d)| (n, (s, d))).collect())
    }
}

/// One session of the model in `bytes`, fully optimised.
fn build_session(bytes: &[u8], label: &str) -> Result<Session, OnnxError> {
    let load_err = |msg: String| OnnxError::Load { path: label.to_string(), msg };
    let env = backend::environment()?;
    let mut builder = Session::builder(env)
        .map_err(|e| load_err(e.to_string()))?
        .with_optimization_level(GraphOptimizationLevel::Level3)
        .map_err(|e| load_err(e.to_string()))?;
    builder.commit_from_memory(bytes).map_err(|e| load_err(e.to_string()))
}

/// Copies a tensor output as `f32`.
fn to_f32(value: &DynValue) -> Result<(Vec<usize>, Vec<f32>), String> {
    let ty = value.dtype().tensor_type().ok_or_else(|| format!("not a tensor ({})", value.dtype()))?;
    // An empty tensor may have a null data pointer, which `try_extract_tensor` would turn into
    // a slice (undefined behaviour): answer it from the shape alone.
    if let ort::value::ValueType::Tensor { shape, .. } = value.dtype()
        && shape.contains(&0)
    {
        return Ok((shape.iter().map(|&d| d.max(0) as usize).collect(), Vec::new()));
    }
    macro_rules! conv {
        ($t:ty) => {{
            let (shape, data) = value.try_extract_tensor::<$t>().map_err(|e| e.to_string())?;
            (shape.iter().map(|&d| d.max(0) as usize).collect(), data.iter().map(|&v| v as f32).collect())
        }};
    }
    Ok(match ty {
        TensorElementType::Float32 => {
            let (shape, data) = value.try_extract_tensor::<f32>().map_err(|e| e.to_string())?;
            (shape.iter().map(|&d| d.max(0) as usize).collect(), data.to_vec())
        }
        TensorElementType::Float64 => conv!(f64),
        TensorElementType::Int64 => conv!(i64),
        TensorElementType::Int32 => conv!(i32),
        TensorElementType::Int8 => conv!(i8),
        TensorElementType::Uint8 => conv!(u8),
        TensorElementType::Bool => {
            let (shape, data) = value.try_extract_tensor::<bool>().map_err(|e| e.to_string())?;
            (shape.iter().map(|&d| d.max(0) as usize).collect(), data.iter().map(|&b| if b { 1.0 } else { 0.0 }).collect())
        }
        other => return Err(format!("element type {other} cannot be converted to f32")),
    })
}
