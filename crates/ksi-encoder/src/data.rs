//! Training data: the instance masks of sessions, as 128 x 128 coverage grids.
//!
//! Takes session folders and a class set; gives a [`MaskSet`] with one grid per selected
//! instance (annotation RLE or polygons decoded by `ksi_core`, area-resampled by
//! [`ksi_semantic::downsample_area`], the same input the inference path feeds the encoder).
//! Instances a reviewer rejected and empty masks are skipped. With a cap, a seeded uniform
//! subset is kept; masks are decoded only for that subset.

use std::path::{Path, PathBuf};

use indicatif::ProgressBar;
use ksi_core::Session;
use ksi_core::annotation::Review;
use ksi_semantic::{ClassSet, ENCODER_SIDE, downsample_area};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::{EncoderError, Result};

/// Masks to train on.
#[derive(Debug, Clone, Default)]
pub struct MaskSet {
    /// Row-major `len()` x 128 x 128 coverage values in 0..1.
    pub grids: Vec<f32>,
    /// Session folders they came from.
    pub sessions: Vec<String>,
    /// Selected instances found before the cap.
    pub available: usize,
}

impl MaskSet {
    /// Values per mask.
    pub const CELLS: usize = (ENCODER_SIDE * ENCODER_SIDE) as usize;

    /// Number of masks.
    pub fn len(&self) -> usize {
        self.grids.len() / Self::CELLS
    }
    /// Whether there is none.
    pub fn is_empty(&self) -> bool {
        self.grids.is_empty()
    }
    /// Grid of mask `k`.
    pub fn grid(&self, k: usize) -> &[f32] {
        &self.grids[k * Self::CELLS..(k + 1) * Self::CELLS]
    }
    /// A set from ready-made grids (tests, other sources).
    pub fn from_grids(grids: Vec<f32>) -> Result<Self> {
        if !grids.len().is_multiple_of(Self::CELLS) {
            return Err(EncoderError::Shape {
                what: "mask grids: values, a multiple of 128 x 128".into(),
                expected: Self::CELLS,
                got: grids.len(),
            });
        }
        let available = grids.len() / Self::CELLS;
        Ok(Self { grids, sessions: Vec::new(), available })
    }
}

fn frame_context(s: &Session, i: usize) -> String {
    format!("{}: frame {i} ({})", s.root().display(), s.meta.frames.get(i).map_or("?", |f| f.image.as_str()))
}

/// Opens the training sessions (at least one), naming the one that fails.
pub(crate) fn open_sessions(sessions: &[PathBuf]) -> Result<Vec<Session>> {
    if sessions.is_empty() {
        return Err(EncoderError::Option { name: "sessions", message: "no session given".into() });
    }
    sessions
        .iter()
        .map(|p| {
            Session::open(p).map_err(|e| EncoderError::Data { context: format!("opening session {}", p.display()), message: e.to_string() })
        })
        .collect()
}

/// Collects the masks of `classes` from every annotated frame of `sessions`; keeps at most
/// `max_masks` (0 = all), chosen with `seed`.
pub fn collect_masks(sessions: &[PathBuf], classes: &ClassSet, max_masks: usize, seed: u64, progress: bool) -> Result<MaskSet> {
    let opened = open_sessions(sessions)?;
    // Pass 1: which (session, frame, instance) are selected.
    let mut refs: Vec<(usize, usize, usize)> = Vec::new();
    for (si, s) in opened.iter().enumerate() {
        let per_frame: Vec<Vec<(usize, usize, usize)>> = (0..s.len())
            .into_par_iter()
            .map(|i| {
                let ann = s.read_annotations(i).map_err(|e| EncoderError::Data { context: frame_context(s, i), message: e.to_string() })?;
                Ok(ann.map_or(Vec::new(), |a| {
                    a.instances
                        .iter()
                        .enumerate()
                        .filter(|(_, x)| classes.contains(x.class) && x.review != Review::Rejected && x.area != Some(0))
                        .map(|(k, _)| (si, i, k))
                        .collect()
                }))
            })
            .collect::<Result<_>>()?;
        refs.extend(per_frame.into_iter().flatten());
    }
    let available = refs.len();
    if available == 0 {
        return Err(EncoderError::NoMasks {
            sessions: sessions.iter().map(|p| p.display().to_string()).collect(),
            classes: classes.classes().iter().map(|c| c.name()).collect::<Vec<_>>().join(","),
        });
    }
    if max_masks > 0 && refs.len() > max_masks {
        refs.shuffle(&mut ChaCha8Rng::seed_from_u64(seed ^ 0x4D41_534B));
        refs.truncate(max_masks);
        refs.sort_unstable();
    }
    // Pass 2: decode and resample, grouped by frame so each annotation file is read once.
    let mut frames: Vec<((usize, usize), Vec<usize>)> = Vec::new();
    for &(si, i, k) in &refs {
        match frames.last_mut() {
            Some((f, ks)) if *f == (si, i) => ks.push(k),
            _ => frames.push(((si, i), vec![k])),
        }
    }
    let pb = if progress { ProgressBar::new(frames.len() as u64) } else { ProgressBar::hidden() };
    pb.set_style(ksi_core::progress::style("frames"));
    pb.set_message("masks");
    let side = ENCODER_SIDE;
    let chunks: Vec<Vec<f32>> = frames
        .par_iter()
        .map(|(frame, ks)| {
            let (si, i) = *frame;
            let s = &opened[si];
            let ctx = || frame_context(s, i);
            let ann = s
                .read_annotations(i)
                .map_err(|e| EncoderError::Data { context: ctx(), message: e.to_string() })?
                .ok_or_else(|| EncoderError::Data { context: ctx(), message: "annotation file disappeared".into() })?;
            let mut out = Vec::with_capacity(ks.len() * MaskSet::CELLS);
            for &k in ks.iter() {
                let inst = &ann.instances[k];
                let m = inst
                    .mask(ann.width, ann.height)
                    .map_err(|e| EncoderError::Data { context: format!("{}: instance {}", ctx(), inst.id), message: e.to_string() })?;
                if m.area() == 0 {
                    continue;
                }
                out.extend(downsample_area(&m, side, side)?);
            }
            pb.inc(1);
            Ok(out)
        })
        .collect::<Result<_>>()?;
    pb.finish_and_clear();
    let grids = chunks.concat();
    if grids.is_empty() {
        return Err(EncoderError::NoMasks {
            sessions: sessions.iter().map(|p| p.display().to_string()).collect(),
            classes: "(all selected masks are empty)".into(),
        });
    }
    Ok(MaskSet { grids, sessions: sessions.iter().map(|p| display(p)).collect(), available })
}

fn display(p: &Path) -> String {
    p.display().to_string()
}
