//! Writing small ONNX models from Rust: a thin builder over ONNX's protobuf types (the prost
//! structs `tract-onnx` ships in `tract_onnx::pb`), so that tests, benchmarks and trainers can
//! emit models without Python.
//!
//! Takes nodes, initialisers and typed inputs/outputs; gives the serialised `ModelProto` bytes
//! (IR version 8, default-domain opset 17 unless changed). Nothing is validated here: the
//! backend validates when the model is loaded.

use prost::Message;
pub use tract_onnx::pb;

/// One axis of a declared input/output shape.
#[derive(Debug, Clone, PartialEq)]
pub enum Dim {
    /// A fixed size.
    Fixed(i64),
    /// A named dynamic axis.
    Sym(String),
}

impl From<i64> for Dim {
    fn from(v: i64) -> Self {
        Dim::Fixed(v)
    }
}

impl From<&str> for Dim {
    fn from(v: &str) -> Self {
        Dim::Sym(v.to_string())
    }
}

/// ONNX element type codes used here.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Elem {
    /// float32
    F32,
    /// int64
    I64,
    /// bool
    Bool,
}

impl Elem {
    fn code(self) -> i32 {
        match self {
            Elem::F32 => pb::tensor_proto::DataType::Float as i32,
            Elem::I64 => pb::tensor_proto::DataType::Int64 as i32,
            Elem::Bool => pb::tensor_proto::DataType::Bool as i32,
        }
    }
}

/// Builds one ONNX model.
#[derive(Debug, Clone)]
pub struct GraphBuilder {
    graph: pb::GraphProto,
    metadata: Vec<(String, String)>,
    opset: i64,
    producer: String,
    counter: usize,
}

fn value_info(name: &str, elem: Elem, dims: &[Dim]) -> pb::ValueInfoProto {
    let dim = dims
        .iter()
        .map(|d| pb::tensor_shape_proto::Dimension {
            value: Some(match d {
                Dim::Fixed(v) => pb::tensor_shape_proto::dimension::Value::DimValue(*v),
                Dim::Sym(s) => pb::tensor_shape_proto::dimension::Value::DimParam(s.clone()),
            }),
            ..Default::default()
        })
        .collect();
    pb::ValueInfoProto {
        name: name.to_string(),
        r#type: Some(pb::TypeProto {
            value: Some(pb::type_proto::Value::TensorType(pb::type_proto::Tensor {
                elem_type: elem.code(),
                shape: Some(pb::TensorShapeProto { dim }),
            })),
            ..Default::default()
        }),
        ..Default::default()
    }
}

impl GraphBuilder {
    /// An empty graph named `name`.
    pub fn new(name: &str) -> Self {
        Self {
            graph: pb::GraphProto { name: name.to_string(), ..Default::default() },
            metadata: Vec::new(),
            opset: 17,
            producer: "ksi-onnx".into(),
            counter: 0,
        }
    }

    /// Sets the default-domain opset version.
    pub fn opset(&mut self, version: i64) -> &mut Self {
        self.opset = version;
        self
    }

    /// Sets `producer_name`.
    pub fn producer(&mut self, name: &str) -> &mut Self {
        self.producer = name.to_string();
        self
    }

    /// Declares a graph input.
    pub fn input(&mut self, name: &str, elem: Elem, dims: &[Dim]) -> &mut Self {
        self.graph.input.push(value_info(name, elem, dims));
        self
    }

    /// Declares a graph output.
    pub fn output(&mut self, name: &str, elem: Elem, dims: &[Dim]) -> &mut Self {
        self.graph.output.push(value_info(name, elem, dims));
        self
    }

    /// Adds an `f32` initialiser (weights), row-major.
    pub fn init_f32(&mut self, name: &str, dims: &[i64], data: Vec<f32>) -> &mut Self {
        self.graph.initializer.push(pb::TensorProto {
            name: name.to_string(),
            dims: dims.to_vec(),
            data_type: Elem::F32.code(),
            float_data: data,
            ..Default::default()
        });
        self
    }

    /// Adds an `i64` initialiser (shapes, axes, indices).
    pub fn init_i64(&mut self, name: &str, dims: &[i64], data: Vec<i64>) -> &mut Self {
        self.graph.initializer.push(pb::TensorProto {
            name: name.to_string(),
            dims: dims.to_vec(),
            data_type: Elem::I64.code(),
            int64_data: data,
            ..Default::default()
        });
        self
    }

    /// A fresh tensor name with the given prefix.
    pub fn fresh(&mut self, prefix: &str) -> String {
        self.counter += 1;
        format!("{prefix}_{}", self.counter)
    }

    /// Adds a node of the default domain.
    pub fn node(&mut self, op: &str, inputs: &[&str], outputs: &[&str], attributes: Vec<pb::AttributeProto>) -> &mut Self {
        self.counter += 1;
        self.graph.node.push(pb::NodeProto {
            op_type: op.to_string(),
            name: format!("{op}_{}", self.counter),
            input: inputs.iter().map(|s| s.to_string()).collect(),
            output: outputs.iter().map(|s| s.to_string()).collect(),
            attribute: attributes,
            ..Default::default()
        });
        self
    }

    /// Adds a single-output node and returns its (fresh) output name.
    pub fn op(&mut self, op: &str, inputs: &[&str], attributes: Vec<pb::AttributeProto>) -> String {
        let out = self.fresh(&op.to_ascii_lowercase());
        self.node(op, inputs, &[&out], attributes);
        out
    }

    /// Adds an `f32` constant initialiser with a fresh name and returns the name.
    pub fn constant_f32(&mut self, dims: &[i64], data: Vec<f32>) -> String {
        let name = self.fresh("c");
        self.init_f32(&name, dims, data);
        name
    }

    /// Adds an `i64` constant initialiser with a fresh name and returns the name.
    pub fn constant_i64(&mut self, dims: &[i64], data: Vec<i64>) -> String {
        let name = self.fresh("c");
        self.init_i64(&name, dims, data);
        name
    }

    /// Adds a `metadata_props` entry.
    pub fn metadata(&mut self, key: &str, value: &str) -> &mut Self {
        self.metadata.push((key.to_string(), value.to_string()));
        self
    }

    /// The `ModelProto`.
    pub fn to_model(&self) -> pb::ModelProto {
        pb::ModelProto {
            ir_version: 8,
            opset_import: vec![pb::OperatorSetIdProto { domain: String::new(), version: self.opset }],
            producer_name: self.producer.clone(),
            producer_version: env!("CARGO_PKG_VERSION").to_string(),
            graph: Some(self.graph.clone()),
            metadata_props: self.metadata.iter().map(|(k, v)| pb::StringStringEntryProto { key: k.clone(), value: v.clone() }).collect(),
            ..Default::default()
        }
    }

    /// The serialised model.
    pub fn to_bytes(&self) -> Vec<u8> {
        self.to_model().encode_to_vec()
    }
}

/// An `int` attribute.
pub fn attr_int(name: &str, v: i64) -> pb::AttributeProto {
    pb::AttributeProto { name: name.into(), r#type: pb::attribute_proto::AttributeType::Int as i32, i: v, ..Default::default() }
}

/// An `ints` attribute.
pub fn attr_ints(name: &str, v: &[i64]) -> pb::AttributeProto {
    pb::AttributeProto {
        name: name.into(),
        r#type: pb::attribute_proto::AttributeType::Ints as i32,
        ints: v.to_vec(),
        ..Default::default()
    }
}

/// A `float` attribute.
pub fn attr_float(name: &str, v: f32) -> pb::AttributeProto {
    pb::AttributeProto { name: name.into(), r#type: pb::attribute_proto::AttributeType::Float as i32, f: v, ..Default::default() }
}

/// A `string` attribute.
pub fn attr_string(name: &str, v: &str) -> pb::AttributeProto {
    pb::AttributeProto {
        name: name.into(),
        r#type: pb::attribute_proto::AttributeType::String as i32,
        s: v.as_bytes().to_vec(),
        ..Default::default()
    }
}

/// Deterministic pseudo-random weights in `[-scale, scale)` (xorshift; for test and benchmark models).
pub fn random_weights(n: usize, seed: u64, scale: f32) -> Vec<f32> {
    let mut s = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407) | 1;
    (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (((s >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0) * scale
        })
        .collect()
}

/// The SuperPoint network (VGG-style encoder, 65-channel detector head, `dim`-channel descriptor
/// head; Magic Leap's layer sizes) with random weights: `image [1, 1, H, W]` -> `semi
/// [1, 65, H/8, W/8]`, `desc [1, dim, H/8, W/8]`. For benchmarks: the compute of the real model
/// without its weights.
pub fn superpoint_like(dim: usize, seed: u64) -> Vec<u8> {
    let mut g = GraphBuilder::new("superpoint-like");
    g.input("image", Elem::F32, &[1.into(), 1.into(), "h".into(), "w".into()]);
    let mut layer = 0u64;
    let mut conv = |g: &mut GraphBuilder, x: &str, cin: usize, cout: usize, k: usize, relu: bool| -> String {
        layer += 1;
        let w = g.constant_f32(
            &[cout as i64, cin as i64, k as i64, k as i64],
            random_weights(cout * cin * k * k, seed + layer, (6.0 / (cin * k * k) as f32).sqrt()),
        );
        let b = g.constant_f32(&[cout as i64], vec![0.0; cout]);
        let p = (k / 2) as i64;
        let y = g.op("Conv", &[x, &w, &b], vec![attr_ints("kernel_shape", &[k as i64, k as i64]), attr_ints("pads", &[p, p, p, p])]);
        if relu { g.op("Relu", &[&y], vec![]) } else { y }
    };
    let pool =
        |g: &mut GraphBuilder, x: &str| g.op("MaxPool", &[x], vec![attr_ints("kernel_shape", &[2, 2]), attr_ints("strides", &[2, 2])]);
    let mut x = "image".to_string();
    let mut cin = 1;
    for (i, c) in [64usize, 64, 128, 128].into_iter().enumerate() {
        x = conv(&mut g, &x, cin, c, 3, true);
        x = conv(&mut g, &x, c, c, 3, true);
        if i < 3 {
            x = pool(&mut g, &x);
        }
        cin = c;
    }
    let pa = conv(&mut g, &x, 128, 256, 3, true);
    let semi = conv(&mut g, &pa, 256, 65, 1, false);
    let da = conv(&mut g, &x, 128, 256, 3, true);
    let desc = conv(&mut g, &da, 256, dim, 1, false);
    g.node("Identity", &[&semi], &["semi"], vec![]);
    g.node("Identity", &[&desc], &["desc"], vec![]);
    g.output("semi", Elem::F32, &[1.into(), 65.into(), "hc".into(), "wc".into()]);
    g.output("desc", Elem::F32, &[1.into(), (dim as i64).into(), "hc".into(), "wc".into()]);
    g.to_bytes()
}
