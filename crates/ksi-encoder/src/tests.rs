//! Training, export and inference checks on tiny data.

use ksi_core::Mask;
use ksi_semantic::MaskEncoder;

use super::*;
use crate::onnx_pb as pb;

/// Filled ellipse in a `w` x `h` mask.
fn ellipse(w: u32, h: u32, cx: f32, cy: f32, rx: f32, ry: f32) -> Mask {
    let mut m = Mask::new(w, h);
    for y in 0..h {
        for x in 0..w {
            let (u, v) = ((x as f32 - cx) / rx, (y as f32 - cy) / ry);
            if u * u + v * v <= 1.0 {
                m.set(x as i64, y as i64, true);
            }
        }
    }
    m
}

/// `n` trunk-like masks at different places, as 128 x 128 grids.
fn tiny_set(n: usize) -> MaskSet {
    let mut grids = Vec::new();
    for k in 0..n {
        let m = ellipse(256, 144, 20.0 + 27.0 * k as f32, 60.0 + 5.0 * (k % 3) as f32, 6.0 + k as f32, 30.0 + 4.0 * k as f32);
        grids.extend(ksi_semantic::downsample_area(&m, 128, 128).expect("resample"));
    }
    MaskSet::from_grids(grids).expect("grids")
}

#[test]
fn training_lowers_the_reconstruction_loss() {
    let data = tiny_set(8);
    // A narrower model than the paper's (same layers and code path) keeps the test fast.
    let model = AutoencoderConfig { dim: 32, channels: [8, 16, 32], ..AutoencoderConfig::default() };
    let opts = TrainOptions { model, epochs: 20, batch: 8, lr: 5e-3, seed: 3, ..TrainOptions::default() };
    let (_, report) = train(&data, &opts).expect("train");
    assert_eq!(report.step_losses.len(), 20);
    assert_eq!(report.epoch_losses.len(), 20);
    let l = &report.step_losses;
    let (first, last) = (l[0], l[l.len() - 1]);
    // The same batch every step (deterministic), so the loss must go down clearly, not by noise:
    // measured 0.707 -> 0.671 after 8 steps at lr 2e-3; here 20 steps at 5e-3.
    assert!(last < 0.85 * first, "loss {first} -> {last}: {l:?}");
    let half = l.len() / 2;
    let mean = |s: &[f32]| s.iter().sum::<f32>() / s.len() as f32;
    assert!(mean(&l[half..]) < mean(&l[..half]), "{l:?}");
    // max_steps stops early and still reports the partial epoch.
    let (_, short) = train(&data, &TrainOptions { max_steps: 3, batch: 4, ..opts }).expect("train");
    assert_eq!(short.step_losses.len(), 3);
    assert_eq!(short.epoch_losses.len(), 2);
}

#[test]
fn the_same_seed_gives_the_same_model() {
    let cfg = AutoencoderConfig { dim: 16, channels: [4, 8, 8], ..AutoencoderConfig::default() };
    let data = tiny_set(2);
    let a = Autoencoder::new(cfg, 5).expect("model").embed(&data.grids).expect("embed");
    let b = Autoencoder::new(cfg, 5).expect("model").embed(&data.grids).expect("embed");
    let c = Autoencoder::new(cfg, 6).expect("model").embed(&data.grids).expect("embed");
    assert_eq!(a.len(), 2 * 16);
    assert_eq!(a, b);
    assert_ne!(a, c);
}

#[test]
fn exported_onnx_matches_candle_through_ksi_onnx() {
    let data = tiny_set(5);
    // Briefly trained, so the weights are not just the initialisation.
    let opts = TrainOptions { epochs: 1, batch: 5, seed: 1, ..TrainOptions::default() };
    let (model, report) = train(&data, &opts).expect("train");
    let meta = metadata(&model, &data, &report, &TrainEncoderOptions { train: opts, ..Default::default() });
    let bytes = encoder_onnx(&model, &meta).expect("export");
    let enc = OnnxMaskEncoder::from_bytes(&bytes, "trained.onnx").expect("load");
    assert_eq!(enc.dim(), 128);
    let inputs = enc.model().inputs();
    assert_eq!((inputs[0].name.as_str(), &inputs[0].shape), ("mask", &vec![None, Some(1), Some(128), Some(128)]));
    assert_eq!(enc.model().outputs()[0].name, "embedding");
    assert_eq!(enc.metadata().get("ksi.dim").map(String::as_str), Some("128"));
    assert_eq!(enc.metadata().get("ksi.epochs").map(String::as_str), Some("1"));
    assert!(enc.metadata().get("ksi.architecture").is_some_and(|a| a.contains("Conv3x3/s2 32")));
    let want = model.embed(&data.grids).expect("candle");
    let got = enc.encode_grids(&data.grids).expect("onnx");
    assert_eq!(got.len(), want.len());
    let diff = want.iter().zip(&got).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
    assert!(diff < 1e-4, "max abs diff {diff}");
    // Distinct masks give distinct embeddings (the comparison above is not between zeros).
    assert!(want[..128].iter().zip(&want[128..256]).any(|(a, b)| (a - b).abs() > 1e-3));
    // The MaskEncoder path (full-size masks, resampled inside) agrees with encoding the grids.
    let masks = [ellipse(256, 144, 40.0, 60.0, 8.0, 40.0), ellipse(256, 144, 200.0, 70.0, 30.0, 50.0)];
    let refs: Vec<&Mask> = masks.iter().collect();
    let batch = enc.encode_batch(&refs).expect("batch");
    let one = enc.encode(&masks[1]).expect("one");
    assert_eq!(batch.len(), 256);
    assert!(batch[128..].iter().zip(&one).all(|(a, b)| (a - b).abs() < 1e-5));
    let grid = ksi_semantic::downsample_area(&masks[0], 128, 128).expect("grid");
    let direct = model.embed(&grid).expect("candle");
    assert!(batch[..128].iter().zip(&direct).all(|(a, b)| (a - b).abs() < 1e-4));
    assert!(enc.encode_batch(&[]).expect("empty").is_empty());
    // What produced it.
    assert!(enc.metadata().get("producer").is_some_and(|p| p.starts_with("ksi-encoder ") && p.contains("ksi train-encoder")));
    assert!(enc.metadata().get("ksi.final_loss").is_some_and(|l| l.parse::<f32>().is_ok_and(f32::is_finite)));
    // A buffer that is not whole 128 x 128 grids is a clear error, on both paths.
    let e = enc.encode_grids(&[0.0; 100]).expect_err("wrong size");
    assert!(e.to_string().contains("16384") && e.to_string().contains("100"), "{e}");
    assert!(model.embed(&[0.0; 16385]).is_err());
}

/// A graph `x -> Identity -> y` with the given input and output shapes (None = symbolic).
fn identity_model(input: &[Option<i64>], output: &[Option<i64>]) -> Vec<u8> {
    use prost::Message;
    let vi = |name: &str, dims: &[Option<i64>]| pb::ValueInfoProto {
        name: name.into(),
        r#type: Some(pb::TypeProto {
            tensor_type: Some(pb::TensorTypeProto {
                elem_type: pb::FLOAT,
                shape: Some(pb::TensorShapeProto {
                    dim: dims
                        .iter()
                        .map(|d| match d {
                            Some(v) => pb::Dimension { dim_value: Some(*v), dim_param: None },
                            None => pb::Dimension { dim_value: None, dim_param: Some("N".into()) },
                        })
                        .collect(),
                }),
            }),
        }),
    };
    let graph = pb::GraphProto {
        node: vec![pb::NodeProto { input: vec!["x".into()], output: vec!["y".into()], op_type: "Identity".into(), ..Default::default() }],
        name: "g".into(),
        input: vec![vi("x", input)],
        output: vec![vi("y", output)],
        ..Default::default()
    };
    pb::ModelProto {
        ir_version: 8,
        opset_import: vec![pb::OperatorSetIdProto { domain: String::new(), version: 13 }],
        graph: Some(graph),
        ..Default::default()
    }
    .encode_to_vec()
}

#[test]
fn bad_models_are_clear_errors() {
    let missing = OnnxMaskEncoder::load(std::path::Path::new("/nonexistent/encoder.onnx")).expect_err("missing");
    assert!(missing.to_string().contains("/nonexistent/encoder.onnx"), "{missing}");
    let garbage = OnnxMaskEncoder::from_bytes(b"not a model", "garbage.onnx").expect_err("garbage");
    assert!(garbage.to_string().contains("garbage.onnx"), "{garbage}");
    // An RGB image input is not a mask encoder.
    let rgb = identity_model(&[None, Some(3), Some(128), Some(128)], &[None, Some(3), Some(128), Some(128)]);
    let e = OnnxMaskEncoder::from_bytes(&rgb, "rgb.onnx").expect_err("rgb");
    assert!(e.to_string().contains("rgb.onnx") && e.to_string().contains("[N, 1, 128, 128]"), "{e}");
    // Right input, but a 4-D output.
    let four = identity_model(&[None, Some(1), Some(128), Some(128)], &[None, Some(1), Some(128), Some(128)]);
    let e = OnnxMaskEncoder::from_bytes(&four, "four.onnx").expect_err("4-D output");
    assert!(e.to_string().contains("expected [N, D]"), "{e}");
}

#[test]
fn options_and_data_are_checked() {
    let data = tiny_set(1);
    let e = train(&data, &TrainOptions { batch: 0, ..TrainOptions::default() }).expect_err("batch");
    assert!(e.to_string().contains("batch"), "{e}");
    let e = train(&data, &TrainOptions { lr: f64::NAN, ..TrainOptions::default() }).expect_err("lr");
    assert!(e.to_string().contains("lr"), "{e}");
    let e = Autoencoder::new(AutoencoderConfig { dim: 0, ..Default::default() }, 0).expect_err("dim");
    assert!(e.to_string().contains("dim"), "{e}");
    assert!(MaskSet::from_grids(vec![0.0; 100]).is_err());
    let e = collect_masks(&[std::path::PathBuf::from("/nonexistent/session")], &ksi_semantic::ClassSet::default(), 0, 0, false)
        .expect_err("no session");
    assert!(e.to_string().contains("/nonexistent/session"), "{e}");
}

#[test]
fn train_encoder_on_a_tiny_synthetic_session() {
    let dir = tempfile::tempdir().expect("tempdir");
    let cfg = ksi_sim::SimConfig {
        max_frames: 2,
        months: vec![ksi_sim::Month::March],
        width: 320,
        height: 180,
        depth: false,
        ..ksi_sim::SimConfig::quick()
    };
    ksi_sim::write_world(&cfg, dir.path(), false).expect("world");
    let session = dir.path().join("march");
    let all = collect_masks(std::slice::from_ref(&session), &ksi_semantic::ClassSet::default(), 0, 0, false).expect("masks");
    assert!(all.len() >= 2, "{} masks", all.len());
    assert_eq!(all.available, all.len());
    assert!(all.grids.iter().all(|v| (0.0..=1.0 + 1e-5).contains(v)));
    let capped = collect_masks(std::slice::from_ref(&session), &ksi_semantic::ClassSet::default(), 2, 0, false).expect("masks");
    assert_eq!((capped.len(), capped.available), (2, all.len()));
    // No pipe-only masks? The world has pipes, so asking for a class it lacks fails clearly.
    let none = collect_masks(std::slice::from_ref(&session), &ksi_semantic::ClassSet::of(&[ksi_core::Class::Robot]), 0, 0, false)
        .expect_err("no robot in March");
    assert!(none.to_string().contains("robot"), "{none}");
    let out = dir.path().join("enc.onnx");
    let opts = TrainEncoderOptions {
        train: TrainOptions {
            model: AutoencoderConfig { dim: 32, channels: [8, 16, 16], ..AutoencoderConfig::default() },
            epochs: 2,
            batch: 4,
            ..TrainOptions::default()
        },
        max_masks: 6,
        ..TrainEncoderOptions::default()
    };
    let (outcome, meta) = train_encoder(std::slice::from_ref(&session), &out, &opts).expect("train");
    let TrainOutcome::Reconstruction(report) = outcome else { panic!("reconstruction is the default objective") };
    assert_eq!(report.epoch_losses.len(), 2);
    let enc = OnnxMaskEncoder::load(&out).expect("load");
    assert_eq!(enc.dim(), 32);
    assert_eq!(enc.metadata().get("ksi.sessions"), meta.get("ksi.sessions").map(str::to_string).as_ref());
    assert!(enc.metadata().get("ksi.sessions").is_some_and(|s| s.ends_with("march")));
    assert_eq!(enc.metadata().get("ksi.classes").map(String::as_str), Some("building,trunk"));
}
