//! OnnxModel, the learned extractor and the LightGlue-style matcher on small models written from
//! Rust. These run on whichever backend the build has (`tract` by default; `--features
//! onnxruntime` with ORT_DYLIB_PATH set runs the same tests on ONNX Runtime).
#![allow(clippy::needless_range_loop)] // indices address several parallel arrays

mod common;

use std::collections::BTreeSet;

use common::*;
use image::{Rgb, RgbImage};
use ksi_features::{Features, Keypoint};
use ksi_onnx::extractor::{ExtractorOptions, Layout, OnnxExtractor};
use ksi_onnx::lightglue::{MatcherOptions, OnnxMatcher};
use ksi_onnx::{OnnxError, OnnxModel};

#[test]
fn model_reports_io_metadata_and_runs() {
    let m = OnnxModel::from_bytes(&affine_model(), "affine").unwrap();
    assert_eq!(m.inputs().len(), 1);
    assert_eq!(m.inputs()[0].name, "x");
    assert_eq!(m.inputs()[0].shape, vec![Some(1), None]);
    assert_eq!(m.inputs()[0].elem, "f32");
    assert_eq!(m.outputs()[0].name, "y");
    assert_eq!(m.metadata().get("answer").map(String::as_str), Some("42"));
    let out = m.run_f32(&[("x", &[1, 4], &[0.0, 1.0, -2.0, 0.5])]).unwrap();
    assert_eq!(out.len(), 1);
    assert_eq!(out[0].0, "y");
    assert_eq!(out[0].1, vec![1, 4]);
    assert_eq!(out[0].2, vec![1.0, 3.0, -3.0, 2.0]);
    assert!(["tract", "onnxruntime"].contains(&OnnxModel::backend()));
}

#[test]
fn model_errors_name_path_and_tensor() {
    let e = OnnxModel::load(std::path::Path::new("/nonexistent/dir/model.onnx")).unwrap_err();
    assert!(matches!(e, OnnxError::NotFound { .. }), "{e}");
    assert!(e.to_string().contains("/nonexistent/dir/model.onnx"), "{e}");

    let e = OnnxModel::from_bytes(b"this is not a protobuf at all", "junk.onnx").unwrap_err();
    assert!(matches!(e, OnnxError::Load { .. }), "{e}");
    assert!(e.to_string().contains("junk.onnx"), "{e}");

    let m = OnnxModel::from_bytes(&affine_model(), "affine.onnx").unwrap();
    let e = m.run_f32(&[("x", &[2, 2], &[0.0; 4])]).unwrap_err();
    assert!(matches!(e, OnnxError::InputShape { .. }), "{e}");
    let msg = e.to_string();
    assert!(msg.contains("affine.onnx") && msg.contains("`x`") && msg.contains("[1, ?]") && msg.contains("[2, 2]"), "{msg}");

    let e = m.run_f32(&[("x", &[1, 3], &[0.0; 2])]).unwrap_err();
    assert!(e.to_string().contains("with 2 values"), "{e}");
    let e = m.run_f32(&[("x", &[1, 1], &[0.0]), ("z", &[1], &[0.0])]).unwrap_err();
    assert!(e.to_string().contains("`z`") && e.to_string().contains("no such input"), "{e}");
    let e = m.run_f32(&[]).unwrap_err();
    assert!(e.to_string().contains("`x`") && e.to_string().contains("not given"), "{e}");
}

/// A black image with white-ish dots of the given intensities.
fn dots(w: u32, h: u32, pts: &[(u32, u32, u8)]) -> RgbImage {
    let mut img = RgbImage::new(w, h);
    for &(x, y, v) in pts {
        img.put_pixel(x, y, Rgb([v, v, v]));
    }
    img
}

#[test]
fn superpoint_heads_find_the_bright_pixels() {
    let ex = OnnxExtractor::from_model(OnnxModel::from_bytes(&superpoint_heads_model(16, 3), "sp").unwrap(), ExtractorOptions::default())
        .unwrap();
    assert_eq!(ex.layout(), Layout::SuperPointHeads);
    assert_eq!(ex.descriptor_dim(), 16);
    let pts = [(12, 10, 255), (40, 21, 153), (25, 37, 77), (57, 6, 255)];
    let img = dots(64, 48, &pts);
    let f = ex.extract(&img).unwrap();
    let got: BTreeSet<(i32, i32)> = f.keypoints.iter().map(|k| (k.x as i32, k.y as i32)).collect();
    let want: BTreeSet<(i32, i32)> = pts.iter().map(|&(x, y, _)| (x as i32, y as i32)).collect();
    assert_eq!(got, want);
    assert_eq!(f.dim, 16);
    assert_eq!(f.descriptors.len(), 4 * 16);
    for i in 0..f.len() {
        let n: f32 = f.descriptor(i).iter().map(|v| v * v).sum();
        assert!((n - 1.0).abs() < 1e-4, "descriptor {i} norm^2 {n}");
    }
    // Strongest first: the two 255 dots, then 153, then 77.
    assert!(f.keypoints.windows(2).all(|w| w[0].response >= w[1].response));
    assert_eq!((f.keypoints[2].x, f.keypoints[2].y), (40.0, 21.0));

    // Threshold, top-k and borders.
    let strict = ex.with_options(ExtractorOptions { detection_threshold: 0.3, ..Default::default() });
    assert_eq!(strict.extract(&img).unwrap().len(), 3);
    let top = strict.with_options(ExtractorOptions { max_keypoints: 2, ..Default::default() });
    assert_eq!(top.extract(&img).unwrap().len(), 2);
    let border = top.with_options(ExtractorOptions { remove_borders: 8, ..Default::default() });
    // (57, 6) is within 8 px of the top border.
    let f = border.extract(&img).unwrap();
    assert!(f.keypoints.iter().all(|k| (k.x, k.y) != (57.0, 6.0)));
    assert_eq!(f.len(), 3);
}

#[test]
fn resized_extraction_reports_input_coordinates() {
    let ex = OnnxExtractor::from_model(
        OnnxModel::from_bytes(&superpoint_heads_model(8, 5), "sp").unwrap(),
        ExtractorOptions { resize_max_side: 64, ..Default::default() },
    )
    .unwrap();
    // 128x96 with 2x2 white blocks at (2x, 2y): at half size they are single pixels (x, y).
    let small = [(12u32, 10u32), (40, 21), (25, 37)];
    let mut img = RgbImage::new(128, 96);
    for &(x, y) in &small {
        for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
            img.put_pixel(2 * x + dx, 2 * y + dy, Rgb([255, 255, 255]));
        }
    }
    let f = ex.extract(&img).unwrap();
    let mut got: Vec<(f32, f32)> = f.keypoints.iter().map(|k| (k.x, k.y)).collect();
    got.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let mut want: Vec<(f32, f32)> = small.iter().map(|&(x, y)| (2.0 * x as f32 + 0.5, 2.0 * y as f32 + 0.5)).collect();
    want.sort_by(|a, b| a.partial_cmp(b).unwrap());
    assert_eq!(got, want);
}

#[test]
fn sparse_layout_keeps_model_keypoints_and_descriptors() {
    let (h, w, k, dim) = (24usize, 32usize, 5usize, 4usize);
    let weights = rand_vec(3 * dim, 11);
    let ex = OnnxExtractor::from_model(
        OnnxModel::from_bytes(&sparse_model(h, w, k, &weights, dim), "sparse").unwrap(),
        ExtractorOptions { remove_borders: 0, detection_threshold: 0.0, ..Default::default() },
    )
    .unwrap();
    assert_eq!(ex.layout(), Layout::Sparse);
    let pts = [(3u32, 4u32, 250u8), (20, 10, 200), (31, 23, 180), (7, 19, 150), (15, 2, 120), (9, 9, 60)];
    let img = dots(w as u32, h as u32, &pts);
    let f = ex.extract(&img).unwrap();
    assert_eq!(f.len(), k);
    for (kp, &(x, y, v)) in f.keypoints.iter().zip(&pts) {
        assert_eq!((kp.x, kp.y), (x as f32, y as f32));
        assert!((kp.response - v as f32 / 255.0).abs() < 1e-3, "{} vs {v}", kp.response);
    }
    for (i, &(x, y, _)) in pts.iter().take(k).enumerate() {
        let raw: Vec<f32> = (0..dim).map(|c| x as f32 * weights[c] + y as f32 * weights[dim + c] + weights[2 * dim + c]).collect();
        let n = raw.iter().map(|v| v * v).sum::<f32>().sqrt();
        for c in 0..dim {
            assert!((f.descriptor(i)[c] - raw[c] / n).abs() < 1e-4, "kp {i} c {c}");
        }
    }
    // Border removal drops (31, 23) (last column/row) and (15, 2).
    let b = ex.with_options(ExtractorOptions { remove_borders: 3, detection_threshold: 0.0, ..Default::default() });
    let f = b.extract(&img).unwrap();
    assert_eq!(f.len(), 3);
}

#[test]
fn extractor_rejects_unexpected_models_and_images() {
    let e =
        OnnxExtractor::from_model(OnnxModel::from_bytes(&affine_model(), "affine.onnx").unwrap(), ExtractorOptions::default()).unwrap_err();
    assert!(matches!(e, OnnxError::InputShape { .. }), "{e}");
    assert!(e.to_string().contains("affine.onnx") && e.to_string().contains("`x`"), "{e}");
    let glue = OnnxModel::from_bytes(&glue_model(8, 0.0, 1.0, 0.0, GlueLayout::Pairs), "glue.onnx").unwrap();
    let e = OnnxExtractor::from_model(glue, ExtractorOptions::default()).unwrap_err();
    assert!(e.to_string().contains("glue.onnx"), "{e}");
    let ex = OnnxExtractor::from_model(OnnxModel::from_bytes(&superpoint_heads_model(8, 1), "sp").unwrap(), ExtractorOptions::default())
        .unwrap();
    let e = ex.extract(&RgbImage::new(4, 4)).unwrap_err();
    assert!(e.to_string().contains("4x4"), "{e}");
}

fn features(kp: &[f32], desc: &[f32], dim: usize) -> Features {
    Features {
        keypoints: kp.chunks(2).map(|p| Keypoint { x: p[0], y: p[1], size: 1.0, angle: 0.0, response: 1.0 }).collect(),
        descriptors: desc.to_vec(),
        dim,
    }
}

fn normalised(mut d: Vec<f32>, dim: usize) -> Vec<f32> {
    for r in d.chunks_mut(dim) {
        let n = r.iter().map(|v| v * v).sum::<f32>().sqrt();
        r.iter_mut().for_each(|v| *v /= n);
    }
    d
}

/// 20 query and 25 train keypoints; train rows `perm[i]` are noisy copies of query rows `i < 15`.
fn glue_problem(dim: usize) -> (Features, Features, Vec<(u32, u32)>) {
    let (m, n) = (20usize, 25usize);
    let d0 = normalised(rand_vec(m * dim, 1), dim);
    let mut d1 = normalised(rand_vec(n * dim, 2), dim);
    let noise = rand_vec(n * dim, 3);
    let perm: Vec<usize> = (0..15).map(|i| (i * 7 + 3) % n).collect();
    for (i, &j) in perm.iter().enumerate() {
        for c in 0..dim {
            d1[j * dim + c] = d0[i * dim + c] + 0.05 * noise[j * dim + c];
        }
    }
    let d1 = normalised(d1, dim);
    let k0: Vec<f32> = rand_vec(m * 2, 4).iter().map(|v| (v + 1.0) * 100.0).collect();
    let k1: Vec<f32> = rand_vec(n * 2, 5).iter().map(|v| (v + 1.0) * 100.0).collect();
    let planted = perm.iter().enumerate().map(|(i, &j)| (i as u32, j as u32)).collect();
    (features(&k0, &d0, dim), features(&k1, &d1, dim), planted)
}

fn check_glue(layout: GlueLayout) {
    let dim = 16;
    let (lambda, temp, thr) = (0.5f32, 10.0f32, 0.05f32);
    let model = OnnxModel::from_bytes(&glue_model(dim, lambda, temp, thr, layout), "glue").unwrap();
    let matcher = OnnxMatcher::from_model(model, MatcherOptions::default()).unwrap();
    assert_eq!(matcher.descriptor_dim(), Some(dim));
    let (f0, f1, planted) = glue_problem(dim);
    let (s0, s1) = ((200, 200), (200, 100));
    let got = matcher.match_features(&f0, s0, &f1, s1).unwrap();
    // Reference: same formula in f64 on LightGlue-normalised keypoints.
    let norm = |f: &Features, (w, h): (u32, u32)| -> Vec<f32> {
        let s = w.max(h) as f32 / 2.0;
        f.keypoints.iter().flat_map(|k| [(k.x - w as f32 / 2.0) / s, (k.y - h as f32 / 2.0) / s]).collect()
    };
    let want = glue_reference(&norm(&f0, s0), &norm(&f1, s1), &f0.descriptors, &f1.descriptors, dim, lambda, temp, thr);
    assert!(!want.is_empty());
    assert_eq!(got.matches.pairs, want.iter().map(|&(i, j, _)| (i, j)).collect::<Vec<_>>());
    for ((&s, &d), &(_, _, ws)) in got.scores.iter().zip(&got.matches.distances).zip(&want) {
        assert!((s - ws).abs() < 1e-4, "score {s} vs {ws}");
        assert!((d - (1.0 - s)).abs() < 1e-6);
    }
    // Without the keypoint term the planted correspondences are exactly the mutual matches.
    let m0 = OnnxMatcher::from_model(
        OnnxModel::from_bytes(&glue_model(dim, 0.0, temp, thr, layout), "glue0").unwrap(),
        MatcherOptions::default(),
    )
    .unwrap();
    let got0 = m0.match_features(&f0, s0, &f1, s1).unwrap();
    let planted_rows: Vec<(u32, u32)> = got0.matches.pairs.iter().copied().filter(|&(i, _)| i < 15).collect();
    assert_eq!(planted_rows, planted);
    // Any other match pairs an unplanted query row with an unplanted train row.
    let used: BTreeSet<u32> = planted.iter().map(|&(_, j)| j).collect();
    assert!(got0.matches.pairs.iter().filter(|&&(i, _)| i >= 15).all(|(_, j)| !used.contains(j)));
    // min_score filters.
    let strict = OnnxMatcher::from_model(
        OnnxModel::from_bytes(&glue_model(dim, 0.0, temp, thr, layout), "glue0").unwrap(),
        MatcherOptions { min_score: 2.0, ..Default::default() },
    )
    .unwrap();
    assert!(strict.match_features(&f0, s0, &f1, s1).unwrap().matches.is_empty());
}

#[test]
fn lightglue_pairs_layout_matches_reference() {
    check_glue(GlueLayout::Pairs);
}

#[test]
fn lightglue_per_query_layout_matches_reference() {
    check_glue(GlueLayout::PerQuery);
}

#[test]
fn lightglue_rejects_bad_inputs() {
    let dim = 8;
    let matcher = OnnxMatcher::from_model(
        OnnxModel::from_bytes(&glue_model(dim, 0.0, 1.0, 0.0, GlueLayout::Pairs), "glue").unwrap(),
        MatcherOptions::default(),
    )
    .unwrap();
    let one = features(&[1.0, 2.0], &normalised(rand_vec(dim, 9), dim), dim);
    let empty = Features { keypoints: vec![], descriptors: vec![], dim };
    let e = matcher.match_features(&empty, (10, 10), &one, (10, 10)).unwrap_err();
    assert!(e.to_string().contains("keypoints0") && e.to_string().contains("empty"), "{e}");
    let e = matcher.match_features(&one, (10, 10), &empty, (10, 10)).unwrap_err();
    assert!(e.to_string().contains("keypoints1"), "{e}");
    let wide = features(&[1.0, 2.0], &rand_vec(16, 9), 16);
    let e = matcher.match_features(&wide, (10, 10), &one, (10, 10)).unwrap_err();
    assert!(e.to_string().contains("16-D") && e.to_string().contains("8-D"), "{e}");
    let e = matcher.match_features(&one, (0, 10), &one, (10, 10)).unwrap_err();
    assert!(e.to_string().contains("size0"), "{e}");
    // A model that is not a matcher.
    let e = OnnxMatcher::from_model(OnnxModel::from_bytes(&affine_model(), "affine.onnx").unwrap(), MatcherOptions::default()).unwrap_err();
    assert!(e.to_string().contains("affine.onnx") && e.to_string().contains("`x`"), "{e}");
}
