//! The paper's mask autoencoder in candle (CPU, f32).
//!
//! Takes masks as `[N, 1, 128, 128]` coverage grids (values 0..1, see
//! [`ksi_semantic::downsample_area`]); the encoder gives `[N, D]` embeddings, the decoder
//! `[N, 1, 128, 128]` logits (the sigmoid is applied by the loss, or by [`Autoencoder::reconstruct`]).
//!
//! Encoder: three `Conv 3x3, stride 2, pad 1` layers (1 -> 32 -> 64 -> 128 channels, each
//! followed by ReLU; 128 -> 64 -> 32 -> 16 pixels), flatten (C, H, W order, as ONNX `Flatten`),
//! a linear layer to D with no activation. Decoder, mirrored: linear D -> 128 x 16 x 16 + ReLU,
//! three `ConvTranspose 3x3, stride 2, pad 1, output_padding 1` (128 -> 64 -> 32 -> 1; ReLU
//! between) and a sigmoid. Weights are plain [`Var`]s initialised from a seeded ChaCha8 stream
//! (He-uniform for layers followed by ReLU, LeCun-uniform otherwise, zero biases), so a seed
//! gives the same model on every machine; candle's own initialisers draw from an unseedable
//! CPU generator.

use candle_core::{DType, Device, Tensor, Var};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::{EncoderError, InputVariant, Result};

/// Side of the square mask grid the paper's autoencoder sees (the full-mask input).
pub const SIDE: usize = ksi_semantic::ENCODER_SIDE as usize;

/// Sizes of the autoencoder.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AutoencoderConfig {
    /// Embedding length D (128 for SIFT, 256 for SuperPoint).
    pub dim: usize,
    /// Channels of the three encoder convolutions (the paper: 32, 64, 128).
    pub channels: [usize; 3],
    /// What the network sees (the paper's full-image mask by default); sets the input channels
    /// and grid side.
    pub input: InputVariant,
}

impl Default for AutoencoderConfig {
    fn default() -> Self {
        Self { dim: 128, channels: [32, 64, 128], input: InputVariant::FullMask }
    }
}

impl AutoencoderConfig {
    /// Values of the flattened encoder feature map (last channels x 16 x 16).
    pub fn flat_len(&self) -> usize {
        let s = self.side() / 8;
        self.channels[2] * s * s
    }
    /// Side of the input grid.
    pub fn side(&self) -> usize {
        self.input.side()
    }
    /// Input channels.
    pub fn in_channels(&self) -> usize {
        self.input.channels()
    }
    /// One-line description, recorded in the ONNX metadata.
    pub fn describe(&self) -> String {
        let [a, b, c] = self.channels;
        let (side, cin) = (self.side(), self.in_channels());
        format!(
            "mask [N,{cin},{side},{side}] -> Conv3x3/s2 {a} ReLU -> Conv3x3/s2 {b} ReLU -> Conv3x3/s2 {c} ReLU -> Flatten -> Linear {} \
             (no activation); decoder mirrored: Linear {} -> {c}x{s}x{s} ReLU -> ConvT3x3/s2 {b} ReLU -> ConvT3x3/s2 {a} ReLU -> \
             ConvT3x3/s2 1 -> Sigmoid",
            self.dim,
            self.flat_len(),
            s = side / 8
        )
    }
    fn check(&self) -> Result<()> {
        if self.dim == 0 || self.dim > 4096 {
            return Err(EncoderError::Option { name: "dim", message: format!("must be in 1..=4096, got {}", self.dim) });
        }
        if self.channels.iter().any(|&c| c == 0 || c > 1024) {
            return Err(EncoderError::Option { name: "channels", message: format!("must be in 1..=1024, got {:?}", self.channels) });
        }
        Ok(())
    }
}

/// A convolution (or transposed convolution, or linear) layer's parameters.
#[derive(Debug, Clone)]
pub(crate) struct Layer {
    pub(crate) w: Var,
    pub(crate) b: Var,
}

/// The autoencoder with its trainable parameters.
#[derive(Debug, Clone)]
pub struct Autoencoder {
    cfg: AutoencoderConfig,
    pub(crate) enc: [Layer; 3],
    pub(crate) enc_fc: Layer,
    dec_fc: Layer,
    dec: [Layer; 3],
}

fn uniform(rng: &mut ChaCha8Rng, shape: &[usize], bound: f64) -> Result<Var> {
    let n: usize = shape.iter().product();
    let data: Vec<f32> = (0..n).map(|_| rng.random_range(-bound..bound) as f32).collect();
    Ok(Var::from_tensor(&Tensor::from_vec(data, shape, &Device::Cpu)?)?)
}

fn zeros(n: usize) -> Result<Var> {
    Ok(Var::zeros(n, DType::F32, &Device::Cpu)?)
}

impl Autoencoder {
    /// A freshly initialised model (deterministic in `seed`).
    pub fn new(cfg: AutoencoderConfig, seed: u64) -> Result<Self> {
        cfg.check()?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let he = |fan_in: usize| (6.0 / fan_in as f64).sqrt();
        let lecun = |fan_in: usize| (3.0 / fan_in as f64).sqrt();
        let [c1, c2, c3] = cfg.channels;
        let conv = |rng: &mut ChaCha8Rng, cin: usize, cout: usize| -> Result<Layer> {
            Ok(Layer { w: uniform(rng, &[cout, cin, 3, 3], he(cin * 9))?, b: zeros(cout)? })
        };
        // Transposed: weight [c_in, c_out, 3, 3]; with stride 2 each output sees ~ c_in * 9 / 4 inputs.
        let convt = |rng: &mut ChaCha8Rng, cin: usize, cout: usize, relu: bool| -> Result<Layer> {
            let fan = (cin * 9 / 4).max(1);
            Ok(Layer { w: uniform(rng, &[cin, cout, 3, 3], if relu { he(fan) } else { lecun(fan) })?, b: zeros(cout)? })
        };
        let enc = [conv(&mut rng, cfg.in_channels(), c1)?, conv(&mut rng, c1, c2)?, conv(&mut rng, c2, c3)?];
        let flat = cfg.flat_len();
        let enc_fc = Layer { w: uniform(&mut rng, &[cfg.dim, flat], lecun(flat))?, b: zeros(cfg.dim)? };
        let dec_fc = Layer { w: uniform(&mut rng, &[flat, cfg.dim], he(cfg.dim))?, b: zeros(flat)? };
        let dec = [convt(&mut rng, c3, c2, true)?, convt(&mut rng, c2, c1, true)?, convt(&mut rng, c1, 1, false)?];
        Ok(Self { cfg, enc, enc_fc, dec_fc, dec })
    }

    /// Its sizes.
    pub fn config(&self) -> &AutoencoderConfig {
        &self.cfg
    }

    /// All trainable parameters.
    pub fn vars(&self) -> Vec<Var> {
        let mut v = Vec::new();
        for l in self.enc.iter().chain([&self.enc_fc, &self.dec_fc]).chain(self.dec.iter()) {
            v.push(l.w.clone());
            v.push(l.b.clone());
        }
        v
    }

    /// Number of encoder parameters (what the ONNX file holds).
    pub fn encoder_parameters(&self) -> usize {
        self.enc.iter().chain([&self.enc_fc]).map(|l| l.w.elem_count() + l.b.elem_count()).sum()
    }

    /// `[N, 1, 128, 128]` -> `[N, D]`.
    pub fn encode(&self, x: &Tensor) -> Result<Tensor> {
        let mut h = x.clone();
        for l in &self.enc {
            h = h.conv2d(l.w.as_tensor(), 1, 2, 1, 1)?;
            h = h.broadcast_add(&l.b.as_tensor().reshape((1, l.b.elem_count(), 1, 1))?)?.relu()?;
        }
        let h = h.flatten_from(1)?;
        Ok(h.matmul(&self.enc_fc.w.as_tensor().t()?)?.broadcast_add(self.enc_fc.b.as_tensor())?)
    }

    /// `[N, D]` -> `[N, 1, 128, 128]` logits.
    pub fn decode_logits(&self, z: &Tensor) -> Result<Tensor> {
        let n = z.dim(0)?;
        let s = self.cfg.side() / 8;
        let h = z.matmul(&self.dec_fc.w.as_tensor().t()?)?.broadcast_add(self.dec_fc.b.as_tensor())?.relu()?;
        let mut h = h.reshape((n, self.cfg.channels[2], s, s))?;
        for (k, l) in self.dec.iter().enumerate() {
            h = h.conv_transpose2d(l.w.as_tensor(), 1, 1, 2, 1)?;
            h = h.broadcast_add(&l.b.as_tensor().reshape((1, l.b.elem_count(), 1, 1))?)?;
            if k + 1 < self.dec.len() {
                h = h.relu()?;
            }
        }
        Ok(h)
    }

    /// Reconstruction (sigmoid of the decoder logits).
    pub fn reconstruct(&self, x: &Tensor) -> Result<Tensor> {
        Ok(candle_nn::ops::sigmoid(&self.decode_logits(&self.encode(x)?)?)?)
    }

    /// Embeddings of `n` row-major inputs (`channels x side x side` each, see
    /// [`InputVariant`]), as a row-major `n` x D buffer.
    pub fn embed(&self, grids: &[f32]) -> Result<Vec<f32>> {
        let (side, cin) = (self.cfg.side(), self.cfg.in_channels());
        let cells = cin * side * side;
        if !grids.len().is_multiple_of(cells) {
            return Err(EncoderError::Shape {
                what: format!("encoder inputs: values, a multiple of {cin} x {side} x {side}"),
                expected: cells,
                got: grids.len(),
            });
        }
        let n = grids.len() / cells;
        if n == 0 {
            return Ok(Vec::new());
        }
        let x = Tensor::from_slice(grids, (n, cin, side, side), &Device::Cpu)?;
        Ok(self.encode(&x)?.flatten_all()?.to_vec1::<f32>()?)
    }

    /// Mean binary cross-entropy between the reconstruction of `x` and its mask channel (channel
    /// 0; all of `x` for the full-mask input), the reconstruction loss, computed stably from
    /// logits: `max(l, 0) - l t + ln(1 + exp(-|l|))`.
    pub fn loss(&self, x: &Tensor) -> Result<Tensor> {
        let logits = self.decode_logits(&self.encode(x)?)?;
        let target = if self.cfg.in_channels() == 1 { x.clone() } else { x.narrow(1, 0, 1)? };
        bce_with_logits(&logits, &target)
    }

    /// The encoder's trainable parameters (what the identity objective optimises).
    pub fn encoder_vars(&self) -> Vec<Var> {
        let mut v = Vec::new();
        for l in self.enc.iter().chain([&self.enc_fc]) {
            v.push(l.w.clone());
            v.push(l.b.clone());
        }
        v
    }
}

/// Numerically stable mean BCE of `sigmoid(logits)` against targets in 0..1.
pub(crate) fn bce_with_logits(logits: &Tensor, target: &Tensor) -> Result<Tensor> {
    let pos = logits.relu()?;
    let soft = logits.abs()?.neg()?.exp()?.affine(1.0, 1.0)?.log()?;
    Ok((pos - (logits * target)?)?.add(&soft)?.mean_all()?)
}
