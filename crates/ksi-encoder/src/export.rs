//! ONNX export of the encoder half of a trained [`Autoencoder`].
//!
//! Gives an ONNX model (IR 8, opset 13) with input `mask` `[N, C, S, S]` float (the paper's
//! full mask: `[N, 1, 128, 128]` coverage 0..1; see [`crate::InputVariant`] for the others) and
//! output `embedding` `[N, D]` float, `N` symbolic; nodes
//! `Conv -> Relu` (x3, 3x3, stride 2, pads 1) `-> Flatten(axis 1) -> Gemm(transB 1)`, and for an
//! identity encoder `-> ReduceL2 -> Add(eps) -> Div -> Mul(a)` (unit embedding times the fusion
//! weight a derived from the data, so the fusion `L2(L2(d) + e)` with a = 1 applies it); weights
//! as float initialisers in raw little-endian form. The metadata (`metadata_props`) records what
//! produced the model ([`ExportMetadata`]). Written with the prost structs of [`crate::onnx_pb`].

use std::path::Path;

use prost::Message;

use crate::model::{Autoencoder, Layer};
use crate::onnx_pb as pb;
use crate::{EncoderError, Result};

/// Name of the model input.
pub const INPUT_NAME: &str = "mask";
/// Name of the model output.
pub const OUTPUT_NAME: &str = "embedding";
/// `producer_name` of exported models.
pub const PRODUCER: &str = "ksi-encoder";
/// Added to the embedding norm before dividing (identity encoders), so an all-zero output stays 0.
pub const NORM_EPS: f32 = 1e-6;

/// Key/value pairs stored in the ONNX `metadata_props`, in order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ExportMetadata(pub Vec<(String, String)>);

impl ExportMetadata {
    /// Adds (or replaces) a key.
    pub fn set(&mut self, key: &str, value: impl ToString) -> &mut Self {
        let value = value.to_string();
        match self.0.iter_mut().find(|(k, _)| k == key) {
            Some(e) => e.1 = value,
            None => self.0.push((key.to_string(), value)),
        }
        self
    }
    /// Value of a key.
    pub fn get(&self, key: &str) -> Option<&str> {
        self.0.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
    }
}

fn tensor(name: &str, dims: &[usize], values: &[f32]) -> pb::TensorProto {
    let mut raw = Vec::with_capacity(values.len() * 4);
    for v in values {
        raw.extend_from_slice(&v.to_le_bytes());
    }
    pb::TensorProto { dims: dims.iter().map(|&d| d as i64).collect(), data_type: pb::FLOAT, name: name.into(), raw_data: raw }
}

fn value_info(name: &str, dims: &[Result<i64, &str>]) -> pb::ValueInfoProto {
    let dim = dims
        .iter()
        .map(|d| match d {
            Ok(v) => pb::Dimension { dim_value: Some(*v), dim_param: None },
            Err(p) => pb::Dimension { dim_value: None, dim_param: Some((*p).into()) },
        })
        .collect();
    pb::ValueInfoProto {
        name: name.into(),
        r#type: Some(pb::TypeProto {
            tensor_type: Some(pb::TensorTypeProto { elem_type: pb::FLOAT, shape: Some(pb::TensorShapeProto { dim }) }),
        }),
    }
}

fn ints(name: &str, v: &[i64]) -> pb::AttributeProto {
    pb::AttributeProto { name: name.into(), r#type: pb::ATTR_INTS, ints: v.to_vec(), ..Default::default() }
}

fn int(name: &str, v: i64) -> pb::AttributeProto {
    pb::AttributeProto { name: name.into(), r#type: pb::ATTR_INT, i: v, ..Default::default() }
}

fn float(name: &str, v: f32) -> pb::AttributeProto {
    pb::AttributeProto { name: name.into(), r#type: pb::ATTR_FLOAT, f: v, ..Default::default() }
}

fn node(op: &str, name: &str, inputs: &[&str], output: &str, attribute: Vec<pb::AttributeProto>) -> pb::NodeProto {
    pb::NodeProto {
        input: inputs.iter().map(|s| s.to_string()).collect(),
        output: vec![output.into()],
        name: name.into(),
        op_type: op.into(),
        domain: String::new(),
        attribute,
    }
}

fn values(l: &Layer) -> Result<(Vec<usize>, Vec<f32>, Vec<f32>)> {
    let w = l.w.as_tensor();
    Ok((w.dims().to_vec(), w.flatten_all()?.to_vec1::<f32>()?, l.b.as_tensor().to_vec1::<f32>()?))
}

/// The encoder of `model` as ONNX bytes.
pub fn encoder_onnx(model: &Autoencoder, metadata: &ExportMetadata) -> Result<Vec<u8>> {
    encoder_onnx_scaled(model, metadata, None)
}

/// The encoder of `model` as ONNX bytes; with `Some(a)` the output is the L2-normalised
/// embedding times `a` (the identity encoder's layout).
pub fn encoder_onnx_scaled(model: &Autoencoder, metadata: &ExportMetadata, unit_scale: Option<f32>) -> Result<Vec<u8>> {
    let dim = model.config().dim;
    let mut nodes = Vec::new();
    let mut init = Vec::new();
    let mut prev = INPUT_NAME.to_string();
    for (k, l) in model.enc.iter().enumerate() {
        let (wd, w, b) = values(l)?;
        let (wn, bn) = (format!("conv{}.weight", k + 1), format!("conv{}.bias", k + 1));
        init.push(tensor(&wn, &wd, &w));
        init.push(tensor(&bn, &[b.len()], &b));
        let conv_out = format!("conv{}", k + 1);
        nodes.push(node(
            "Conv",
            &conv_out,
            &[&prev, &wn, &bn],
            &conv_out,
            vec![
                ints("kernel_shape", &[3, 3]),
                ints("strides", &[2, 2]),
                ints("pads", &[1, 1, 1, 1]),
                ints("dilations", &[1, 1]),
                int("group", 1),
            ],
        ));
        let relu_out = format!("relu{}", k + 1);
        nodes.push(node("Relu", &relu_out, &[&conv_out], &relu_out, Vec::new()));
        prev = relu_out;
    }
    nodes.push(node("Flatten", "flatten", &[&prev], "flat", vec![int("axis", 1)]));
    let (wd, w, b) = values(&model.enc_fc)?;
    init.push(tensor("fc.weight", &wd, &w));
    init.push(tensor("fc.bias", &[b.len()], &b));
    let gemm_out = if unit_scale.is_some() { "raw" } else { OUTPUT_NAME };
    nodes.push(node(
        "Gemm",
        "fc",
        &["flat", "fc.weight", "fc.bias"],
        gemm_out,
        vec![float("alpha", 1.0), float("beta", 1.0), int("transA", 0), int("transB", 1)],
    ));
    if let Some(a) = unit_scale {
        if !(a.is_finite() && a > 0.0) {
            return Err(EncoderError::Option { name: "fusion weight", message: format!("must be positive and finite, got {a}") });
        }
        init.push(tensor("norm.eps", &[1], &[NORM_EPS]));
        init.push(tensor("fusion.weight", &[1], &[a]));
        nodes.push(node("ReduceL2", "norm", &["raw"], "norm", vec![ints("axes", &[1]), int("keepdims", 1)]));
        nodes.push(node("Add", "norm_eps", &["norm", "norm.eps"], "norm_eps", Vec::new()));
        nodes.push(node("Div", "unit", &["raw", "norm_eps"], "unit", Vec::new()));
        nodes.push(node("Mul", "scaled", &["unit", "fusion.weight"], OUTPUT_NAME, Vec::new()));
    }
    let side = model.config().side() as i64;
    let cin = model.config().in_channels() as i64;
    let graph = pb::GraphProto {
        node: nodes,
        name: "ksi_mask_encoder".into(),
        initializer: init,
        doc_string: model.config().describe(),
        input: vec![value_info(INPUT_NAME, &[Err("N"), Ok(cin), Ok(side), Ok(side)])],
        output: vec![value_info(OUTPUT_NAME, &[Err("N"), Ok(dim as i64)])],
    };
    let proto = pb::ModelProto {
        ir_version: 8,
        opset_import: vec![pb::OperatorSetIdProto { domain: String::new(), version: 13 }],
        producer_name: PRODUCER.into(),
        producer_version: env!("CARGO_PKG_VERSION").into(),
        domain: "ksi".into(),
        model_version: 1,
        doc_string: format!("KSI mask encoder: {} -> embedding", model.config().input.describe()),
        graph: Some(graph),
        metadata_props: metadata.0.iter().map(|(k, v)| pb::StringStringEntryProto { key: k.clone(), value: v.clone() }).collect(),
    };
    Ok(proto.encode_to_vec())
}

/// Writes the encoder of `model` to `path` atomically (`unit_scale` as in
/// [`encoder_onnx_scaled`]).
pub fn write_encoder_onnx(path: &Path, model: &Autoencoder, metadata: &ExportMetadata, unit_scale: Option<f32>) -> Result<()> {
    let bytes = encoder_onnx_scaled(model, metadata, unit_scale)?;
    ksi_core::io::write_atomic(path, &bytes)
        .map_err(|e| EncoderError::Data { context: format!("writing {}", path.display()), message: e.to_string() })
}

/// `YYYY-MM-DDTHH:MM:SSZ` of the current UTC time (civil-from-days, no time-zone database).
pub fn utc_now_iso() -> String {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs()) as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Howard Hinnant's days_from_civil inverse.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z", rem / 3600, rem % 3600 / 60, rem % 60)
}
