//! Descriptor enrichment: fuse each keypoint's descriptor with its instance's mask embedding.
//!
//! Takes an N x D descriptor matrix, the per-keypoint assignment (instance index or `None`) and
//! the M x E embedding matrix of the image's instances; gives a new N x D' matrix. Pure
//! functions, parallel over rows with rayon.
//!
//! Float descriptors ([`enrich_float`]), the paper's rule with its ablation switches:
//! `d' = L2(KN(d) + a * SN(e))` for keypoints on an instance, `d' = L2(d)` for background, where
//! `KN = L2` if [`EnrichOptions::normalize_descriptor`] (default on) else identity, and
//! `SN = L2` if [`EnrichOptions::normalize_embedding`] (default off: the embedding's magnitude is
//! kept) else identity. With [`Fusion::Concat`] the sum becomes the concatenation
//! `[KN(d), a * SN(e)]` (D' = D + E); background rows are `[L2(d), 0]`, still unit length.
//! A zero descriptor stays zero (no NaN).
//!
//! Binary descriptors ([`enrich_binary`]) cannot be added to; the enrichment defined here is a
//! sign code of the embedding (SimHash: bit k = `p_k . e > 0` for fixed seeded Gaussian
//! hyperplanes `p_k`, [`SignCode`]), so that codes of two instances differ in a fraction of bits
//! close to angle(e1, e2) / pi:
//! - [`BinaryFusion::Xor`] (default): `d' = d XOR code(e)` with a code as long as the
//!   descriptor, background unchanged. Keypoints on the same instance keep their Hamming
//!   distance exactly (the code cancels), while pairs on different instances, or one on an
//!   instance and one on background, are scrambled towards the random-pair distance (half the
//!   bits). This is the binary analogue of pulling same-mask descriptors together relative to
//!   everything else.
//! - [`BinaryFusion::Append`]: `d' = [d, code(e)]` (background: `[d, 0...]`), so the Hamming
//!   distance becomes `H(d1, d2) + H(c1, c2)`: a soft penalty whose weight is the code length.

use rayon::prelude::*;

use crate::encoder::gaussian;
use crate::{Result, SemanticError};

/// How descriptor and embedding are combined (float descriptors).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Fusion {
    /// `KN(d) + a * SN(e)` (requires E == D). The paper's choice.
    #[default]
    Add,
    /// `[KN(d), a * SN(e)]`, D' = D + E.
    Concat,
}

/// Options of float enrichment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnrichOptions {
    /// Weight `a` of the embedding. Default 1.
    pub alpha: f32,
    /// SN: L2-normalise the embedding before weighting. Default false.
    pub normalize_embedding: bool,
    /// KN: L2-normalise the descriptor before fusing. Default true.
    pub normalize_descriptor: bool,
    /// Addition or concatenation. Default addition.
    pub fusion: Fusion,
}

impl Default for EnrichOptions {
    fn default() -> Self {
        Self { alpha: 1.0, normalize_embedding: false, normalize_descriptor: true, fusion: Fusion::Add }
    }
}

impl EnrichOptions {
    /// Output width for descriptors of width `dim` and embeddings of width `emb_dim`.
    pub fn output_dim(&self, dim: usize, emb_dim: usize) -> usize {
        match self.fusion {
            Fusion::Add => dim,
            Fusion::Concat => dim + emb_dim,
        }
    }
}

/// Scales `v` to unit L2 norm in place; leaves a zero (or non-finite-norm) vector unchanged.
pub fn l2_normalize(v: &mut [f32]) {
    let n = v.iter().map(|x| x * x).sum::<f32>().sqrt();
    if n > 0.0 && n.is_finite() {
        let inv = 1.0 / n;
        v.iter_mut().for_each(|x| *x *= inv);
    }
}

fn check_assignment(n: usize, assignment: &[Option<u32>], m: usize) -> Result<()> {
    if assignment.len() != n {
        return Err(SemanticError::Shape { what: "assignment: keypoints".into(), expected: n, got: assignment.len() });
    }
    if let Some((k, &Some(i))) = assignment.iter().enumerate().find(|(_, a)| a.is_some_and(|i| i as usize >= m)) {
        return Err(SemanticError::UnknownInstance { keypoint: k, instance: i, instances: m });
    }
    Ok(())
}

fn rows_of(what: &str, len: usize, width: usize) -> Result<usize> {
    if width == 0 {
        return Err(SemanticError::Option { name: "dim", message: format!("{what} width is 0") });
    }
    if !len.is_multiple_of(width) {
        return Err(SemanticError::Shape {
            what: format!("{what}: buffer length, a multiple of the width {width}"),
            expected: len / width * width,
            got: len,
        });
    }
    Ok(len / width)
}

/// Enriches float descriptors (row-major N x `dim`) with embeddings (row-major M x `emb_dim`)
/// according to `assignment` (one entry per row); returns N x `opts.output_dim(dim, emb_dim)`.
pub fn enrich_float(
    descriptors: &[f32],
    dim: usize,
    assignment: &[Option<u32>],
    embeddings: &[f32],
    emb_dim: usize,
    opts: &EnrichOptions,
) -> Result<Vec<f32>> {
    let n = rows_of("descriptors", descriptors.len(), dim)?;
    let m = rows_of("embeddings", embeddings.len(), emb_dim)?;
    check_assignment(n, assignment, m)?;
    if !opts.alpha.is_finite() {
        return Err(SemanticError::Option { name: "alpha", message: format!("must be finite, got {}", opts.alpha) });
    }
    if opts.fusion == Fusion::Add && emb_dim != dim {
        return Err(SemanticError::Shape {
            what: "embedding width for additive fusion (descriptor width)".into(),
            expected: dim,
            got: emb_dim,
        });
    }
    // Embeddings are shared by many keypoints: scale (and normalise) each once.
    let mut emb = embeddings.to_vec();
    for e in emb.chunks_exact_mut(emb_dim) {
        if opts.normalize_embedding {
            l2_normalize(e);
        }
        e.iter_mut().for_each(|x| *x *= opts.alpha);
    }
    let out_dim = opts.output_dim(dim, emb_dim);
    let mut out = vec![0f32; n * out_dim];
    out.par_chunks_mut(out_dim).zip(descriptors.par_chunks(dim)).zip(assignment.par_iter()).for_each(|((o, d), a)| {
        o[..dim].copy_from_slice(d);
        match a {
            None => {}
            Some(i) => {
                if opts.normalize_descriptor {
                    l2_normalize(&mut o[..dim]);
                }
                let e = &emb[*i as usize * emb_dim..(*i as usize + 1) * emb_dim];
                match opts.fusion {
                    Fusion::Add => o.iter_mut().zip(e).for_each(|(x, y)| *x += y),
                    Fusion::Concat => o[dim..].copy_from_slice(e),
                }
            }
        }
        l2_normalize(o);
    });
    Ok(out)
}

/// How binary descriptors absorb the embedding's sign code.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BinaryFusion {
    /// `d XOR code(e)`, code as long as the descriptor; background unchanged.
    #[default]
    Xor,
    /// `[d, code(e)]`; background `[d, 0...]`.
    Append,
}

/// Seeded random hyperplanes turning an embedding into a packed sign code (SimHash).
#[derive(Debug, Clone)]
pub struct SignCode {
    emb_dim: usize,
    bits: usize,
    /// Row-major bits x emb_dim hyperplane normals.
    planes: Vec<f32>,
}

impl SignCode {
    /// `bits` hyperplanes (a multiple of 8, e.g. 256 for ORB) in `emb_dim` dimensions.
    pub fn new(emb_dim: usize, bits: usize, seed: u64) -> Result<Self> {
        if emb_dim == 0 {
            return Err(SemanticError::Option { name: "emb_dim", message: "must be at least 1".into() });
        }
        if bits == 0 || !bits.is_multiple_of(8) {
            return Err(SemanticError::Option { name: "bits", message: format!("must be a positive multiple of 8, got {bits}") });
        }
        Ok(Self { emb_dim, bits, planes: gaussian(seed, bits * emb_dim, 1.0) })
    }
    /// Code length in bits.
    pub fn bits(&self) -> usize {
        self.bits
    }
    /// Embedding width it expects.
    pub fn emb_dim(&self) -> usize {
        self.emb_dim
    }
    /// Packed code of one embedding (bit k is bit k % 8 of byte k / 8; set iff `p_k . e > 0`).
    pub fn code(&self, e: &[f32]) -> Result<Vec<u8>> {
        if e.len() != self.emb_dim {
            return Err(SemanticError::Shape { what: "embedding for sign code: values".into(), expected: self.emb_dim, got: e.len() });
        }
        let mut out = vec![0u8; self.bits / 8];
        for (k, p) in self.planes.chunks_exact(self.emb_dim).enumerate() {
            let dot: f32 = p.iter().zip(e).map(|(a, b)| a * b).sum();
            if dot > 0.0 {
                out[k / 8] |= 1 << (k % 8);
            }
        }
        Ok(out)
    }
    /// Codes of a row-major M x emb_dim embedding matrix, row-major M x bits/8.
    pub fn codes(&self, embeddings: &[f32]) -> Result<Vec<u8>> {
        rows_of("embeddings", embeddings.len(), self.emb_dim)?;
        let mut out = Vec::with_capacity(embeddings.len() / self.emb_dim * self.bits / 8);
        for e in embeddings.chunks_exact(self.emb_dim) {
            out.extend(self.code(e)?);
        }
        Ok(out)
    }
}

impl SignCode {
    /// The whole binary KSI step: sign codes of `embeddings` (row-major M x `emb_dim`; `None`
    /// when the image has no semantic instances) fused into the descriptors by
    /// [`enrich_binary`]. Returns the descriptors and their width in bytes (`bytes` for XOR,
    /// `bytes + bits / 8` for append).
    pub fn enrich(
        &self,
        descriptors: &[u8],
        bytes: usize,
        assignment: &[Option<u32>],
        embeddings: Option<&[f32]>,
        fusion: BinaryFusion,
    ) -> Result<(Vec<u8>, usize)> {
        let codes = match embeddings {
            Some(e) => self.codes(e)?,
            None => Vec::new(),
        };
        let code_bytes = self.bits / 8;
        let out = enrich_binary(descriptors, bytes, assignment, &codes, code_bytes, fusion)?;
        let width = match fusion {
            BinaryFusion::Xor => bytes,
            BinaryFusion::Append => bytes + code_bytes,
        };
        Ok((out, width))
    }
}

/// Enriches binary descriptors (row-major N x `bytes`) with per-instance sign codes (row-major
/// M x `code_bytes`, from [`SignCode::codes`]) according to `assignment`. Returns N x `bytes`
/// for [`BinaryFusion::Xor`] (which needs `code_bytes == bytes`) and N x (`bytes + code_bytes`)
/// for [`BinaryFusion::Append`].
pub fn enrich_binary(
    descriptors: &[u8],
    bytes: usize,
    assignment: &[Option<u32>],
    codes: &[u8],
    code_bytes: usize,
    fusion: BinaryFusion,
) -> Result<Vec<u8>> {
    let n = rows_of("descriptors", descriptors.len(), bytes)?;
    let m = rows_of("sign codes", codes.len(), code_bytes)?;
    check_assignment(n, assignment, m)?;
    let out_bytes = match fusion {
        BinaryFusion::Xor => {
            if code_bytes != bytes {
                return Err(SemanticError::Shape {
                    what: "sign code bytes for XOR fusion (descriptor bytes)".into(),
                    expected: bytes,
                    got: code_bytes,
                });
            }
            bytes
        }
        BinaryFusion::Append => bytes + code_bytes,
    };
    let mut out = vec![0u8; n * out_bytes];
    out.par_chunks_mut(out_bytes).zip(descriptors.par_chunks(bytes)).zip(assignment.par_iter()).for_each(|((o, d), a)| {
        o[..bytes].copy_from_slice(d);
        if let Some(i) = a {
            let c = &codes[*i as usize * code_bytes..(*i as usize + 1) * code_bytes];
            match fusion {
                BinaryFusion::Xor => o.iter_mut().zip(c).for_each(|(x, y)| *x ^= y),
                BinaryFusion::Append => o[bytes..].copy_from_slice(c),
            }
        }
    });
    Ok(out)
}
