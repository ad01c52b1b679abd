//! One image's semantic side: the selected instances, their raster and their embeddings.
//!
//! Takes [`ImageAnnotations`], a [`ClassSet`] and a [`MaskEncoder`]; gives a [`SemanticImage`]
//! whose raster holds `k + 1` for selected instance `k`, with each mask decoded and encoded
//! exactly once (per encoder). Where masks overlap, [`Overlap`] decides which instance a pixel
//! belongs to: front-most by `z_order` (later instances winning ties, as
//! `ImageAnnotations::index_raster`; the default, right for GT and human labels), or the most
//! confident by `score` (for segmentation-network output). Unselected classes and instances a
//! reviewer rejected are left out, so they neither enrich nor hide selected instances.

use ksi_core::{Class, CroppedMask, ImageAnnotations, annotation::Review};
use ksi_features::{BinaryFeatures, Features, Keypoint};

use crate::{
    AssignOptions, BinaryFusion, ClassSet, EnrichOptions, InstanceRaster, MaskEncoder, Result, SemanticError, SignCode, assign_keypoints,
    enrich_binary, enrich_float,
};

/// Which instance owns a pixel where selected masks overlap.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Overlap {
    /// Highest `z_order` wins; ties go to the later instance in the file. Default.
    #[default]
    FrontMost,
    /// Highest `score` wins (instances without a score rank lowest); ties fall back to
    /// [`Overlap::FrontMost`].
    MostConfident,
}

/// A selected instance.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SemanticInstance {
    /// Index into `ImageAnnotations::instances`.
    pub annotation_index: usize,
    /// Instance id within the image.
    pub id: u32,
    /// Class.
    pub class: Class,
    /// Identity of the physical object across frames, if known.
    pub track_id: Option<u64>,
}

/// Selected instances of one image with their raster and embeddings.
#[derive(Debug, Clone)]
pub struct SemanticImage {
    /// Pixel -> selected instance (`k + 1`), 0 for none.
    pub raster: InstanceRaster,
    /// The selected instances, indexed by `k`.
    pub instances: Vec<SemanticInstance>,
    /// Row-major `instances.len()` x `dim` embeddings.
    pub embeddings: Vec<f32>,
    /// Embedding length.
    pub dim: usize,
}

impl SemanticImage {
    /// Selects, rasterises and encodes the instances of `classes` (rejected ones excluded;
    /// front-most wins overlaps).
    pub fn from_annotations(ann: &ImageAnnotations, classes: &ClassSet, encoder: &dyn MaskEncoder) -> Result<Self> {
        Self::from_annotations_with(ann, classes, Overlap::FrontMost, encoder)
    }

    /// [`from_annotations`](Self::from_annotations) with an explicit overlap rule.
    pub fn from_annotations_with(ann: &ImageAnnotations, classes: &ClassSet, overlap: Overlap, encoder: &dyn MaskEncoder) -> Result<Self> {
        let (mut images, _) = Self::from_annotations_multi(ann, classes, overlap, &[encoder])?;
        Ok(images.remove(0))
    }

    /// Selects and rasterises once, decodes each mask once and encodes it with every encoder:
    /// one [`SemanticImage`] per encoder (same raster and instances, that encoder's embeddings),
    /// plus the decoded masks (each within its bounding box) in instance order.
    pub fn from_annotations_multi(
        ann: &ImageAnnotations,
        classes: &ClassSet,
        overlap: Overlap,
        encoders: &[&dyn MaskEncoder],
    ) -> Result<(Vec<Self>, Vec<CroppedMask>)> {
        let selected = Self::select(ann, classes, overlap);
        let masks =
            selected.iter().map(|&i| ann.instances[i].mask_cropped(ann.width, ann.height)).collect::<std::result::Result<Vec<_>, _>>()?;
        let images = Self::build(ann, &selected, &masks.iter().collect::<Vec<_>>(), encoders)?;
        Ok((images, masks))
    }

    /// [`from_annotations_with`](Self::from_annotations_with) from masks already decoded, one per
    /// annotation instance in file order (as [`ImageAnnotations::masks_cropped`] gives them), so a
    /// caller that also needs [`ImageAnnotations::index_raster_of`] decodes each mask once.
    pub fn from_decoded(
        ann: &ImageAnnotations,
        masks: &[CroppedMask],
        classes: &ClassSet,
        overlap: Overlap,
        encoder: &dyn MaskEncoder,
    ) -> Result<Self> {
        if masks.len() != ann.instances.len() {
            return Err(SemanticError::Shape {
                what: format!("decoded masks of {}", ann.image),
                expected: ann.instances.len(),
                got: masks.len(),
            });
        }
        let selected = Self::select(ann, classes, overlap);
        let refs: Vec<&CroppedMask> = selected.iter().map(|&i| &masks[i]).collect();
        Ok(Self::build(ann, &selected, &refs, &[encoder])?.remove(0))
    }

    /// Indices of the selected instances in paint order (the last painted wins a pixel).
    fn select(ann: &ImageAnnotations, classes: &ClassSet, overlap: Overlap) -> Vec<usize> {
        let mut selected: Vec<usize> = (0..ann.instances.len())
            .filter(|&i| classes.contains(ann.instances[i].class) && ann.instances[i].review != Review::Rejected)
            .collect();
        // Stable sorts: equal keys keep file order, so later instances paint over earlier ones.
        match overlap {
            Overlap::FrontMost => selected.sort_by_key(|&i| ann.instances[i].z_order),
            Overlap::MostConfident => selected.sort_by(|&a, &b| {
                let key = |i: usize| ann.instances[i].score.filter(|s| s.is_finite()).unwrap_or(f32::NEG_INFINITY);
                key(a).total_cmp(&key(b)).then(ann.instances[a].z_order.cmp(&ann.instances[b].z_order))
            }),
        }
        selected
    }

    /// Raster and embeddings of the `selected` instances (paint order) with masks `masks`.
    fn build(ann: &ImageAnnotations, selected: &[usize], masks: &[&CroppedMask], encoders: &[&dyn MaskEncoder]) -> Result<Vec<Self>> {
        let (w, h) = (ann.width, ann.height);
        let mut raster = InstanceRaster::empty(w, h);
        for (k, m) in masks.iter().enumerate() {
            if (m.full_width, m.full_height) != (w, h) {
                return Err(SemanticError::Shape {
                    what: format!("mask of instance {} of {}: pixels", ann.instances[selected[k]].id, ann.image),
                    expected: w as usize * h as usize,
                    got: m.full_width as usize * m.full_height as usize,
                });
            }
            m.paint(raster.as_raw_mut(), k as u32 + 1);
        }
        let instances: Vec<SemanticInstance> = selected
            .iter()
            .map(|&i| {
                let inst = &ann.instances[i];
                SemanticInstance { annotation_index: i, id: inst.id, class: inst.class, track_id: inst.track_id }
            })
            .collect();
        let mut out = Vec::with_capacity(encoders.len());
        for encoder in encoders {
            let embeddings = encoder.encode_cropped_batch(masks)?;
            let dim = encoder.dim();
            if embeddings.len() != masks.len() * dim {
                return Err(SemanticError::Encoder {
                    encoder: encoder.name(),
                    message: format!("batch of {} masks gave {} values, expected {}", masks.len(), embeddings.len(), masks.len() * dim),
                });
            }
            out.push(Self { raster: raster.clone(), instances: instances.clone(), embeddings, dim });
        }
        if out.is_empty() {
            return Err(SemanticError::Option { name: "encoders", message: "at least one mask encoder is needed".into() });
        }
        Ok(out)
    }

    /// Embedding of selected instance `k` (panics if `k` is out of range, like slice indexing).
    pub fn embedding(&self, k: usize) -> &[f32] {
        &self.embeddings[k * self.dim..(k + 1) * self.dim]
    }

    /// Selected instance of each keypoint (see [`assign_keypoints`]).
    pub fn assign(&self, keypoints: &[Keypoint], opts: &AssignOptions) -> Vec<Option<u32>> {
        assign_keypoints(&self.raster, keypoints, opts)
    }

    /// Assigns and enriches float features; returns the enriched features (same keypoints) and
    /// the assignment.
    pub fn enrich(&self, features: &Features, assign: &AssignOptions, opts: &EnrichOptions) -> Result<(Features, Vec<Option<u32>>)> {
        if features.descriptors.len() != features.keypoints.len() * features.dim {
            return Err(SemanticError::Shape {
                what: format!("features: descriptor values for {} keypoints of width {}", features.keypoints.len(), features.dim),
                expected: features.keypoints.len() * features.dim,
                got: features.descriptors.len(),
            });
        }
        let a = self.assign(&features.keypoints, assign);
        let descriptors = enrich_float(&features.descriptors, features.dim, &a, &self.embeddings, self.dim, opts)?;
        let dim = opts.output_dim(features.dim, self.dim);
        Ok((Features { keypoints: features.keypoints.clone(), descriptors, dim }, a))
    }

    /// Assigns and enriches binary features with `code` (built for this image's embedding width).
    pub fn enrich_binary(
        &self,
        features: &BinaryFeatures,
        assign: &AssignOptions,
        code: &SignCode,
        fusion: BinaryFusion,
    ) -> Result<(BinaryFeatures, Vec<Option<u32>>)> {
        if features.descriptors.len() != features.keypoints.len() * features.bytes {
            return Err(SemanticError::Shape {
                what: format!("binary features: descriptor bytes for {} keypoints of {} bytes", features.keypoints.len(), features.bytes),
                expected: features.keypoints.len() * features.bytes,
                got: features.descriptors.len(),
            });
        }
        let a = self.assign(&features.keypoints, assign);
        let codes = code.codes(&self.embeddings)?;
        let descriptors = enrich_binary(&features.descriptors, features.bytes, &a, &codes, code.bits() / 8, fusion)?;
        let bytes = descriptors.len().checked_div(features.keypoints.len()).unwrap_or(match fusion {
            BinaryFusion::Xor => features.bytes,
            BinaryFusion::Append => features.bytes + code.bits() / 8,
        });
        Ok((BinaryFeatures { keypoints: features.keypoints.clone(), octaves: features.octaves.clone(), descriptors, bytes }, a))
    }
}
