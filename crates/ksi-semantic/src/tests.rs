//! Unit tests of assignment, encoding and enrichment, plus one run on a synthetic session.
#![allow(clippy::needless_range_loop)] // indices address several parallel arrays

use super::*;
use ksi_core::Mask;
use ksi_features::Keypoint;

fn kp(x: f32, y: f32) -> Keypoint {
    Keypoint { x, y, size: 4.0, angle: 0.0, response: 1.0 }
}

/// 40 x 30 raster: instance 0 covers cols 10..20 x rows 10..20, instance 1 cols 26..30 x rows 10..20.
fn two_boxes() -> InstanceRaster {
    let mut r = InstanceRaster::empty(40, 30);
    for y in 10..20 {
        for x in 10..20 {
            r.as_raw_mut()[y * 40 + x] = 1;
        }
        for x in 26..30 {
            r.as_raw_mut()[y * 40 + x] = 2;
        }
    }
    r
}

fn norm(v: &[f32]) -> f32 {
    v.iter().map(|x| x * x).sum::<f32>().sqrt()
}

#[test]
fn keypoint_on_near_and_far_from_a_mask() {
    let r = two_boxes();
    let o = AssignOptions::default();
    let a = assign_keypoints(&r, &[kp(15.0, 15.0), kp(20.4, 15.0), kp(21.0, 14.6), kp(15.0, 24.0), kp(15.0, 5.0), kp(15.2, 8.0)], &o);
    // On; 1 px outside; 2 px outside; 5 px away; far; 2 px above.
    assert_eq!(a, vec![Some(0), Some(0), Some(0), None, None, Some(0)]);
    // Diagonal: (21, 21) is sqrt(8) > 2 from the corner pixel (19, 19); (20, 20) is sqrt(2).
    assert_eq!(assign_keypoints(&r, &[kp(21.0, 21.0), kp(20.0, 20.0)], &o), vec![None, Some(0)]);
    // Radius 0: only the keypoint's own pixel counts.
    assert_eq!(assign_keypoints(&r, &[kp(15.0, 15.0), kp(20.0, 15.0)], &AssignOptions { radius: 0 }), vec![Some(0), None]);
}

#[test]
fn own_pixel_wins_then_nearest() {
    let r = two_boxes();
    let o = AssignOptions::default();
    // Between the boxes (gap cols 20..26): col 24 is 2 from instance 1 (col 26) and 5 from 0.
    assert_eq!(assign_keypoints(&r, &[kp(24.0, 12.0)], &o), vec![Some(1)]);
    // Col 22: 3 from box 0 (col 19), 4 from box 1: neither within 2.
    assert_eq!(assign_keypoints(&r, &[kp(22.0, 12.0)], &o), vec![None]);
    // Overlap handling: put a pixel of instance 1 next to a keypoint sitting on instance 0.
    let mut r2 = r.clone();
    r2.as_raw_mut()[15 * 40 + 20] = 2;
    assert_eq!(assign_keypoints(&r2, &[kp(19.0, 15.0), kp(21.0, 15.0), kp(22.0, 15.0)], &o), vec![Some(0), Some(1), Some(1)]);
    // Equal distances: the first in row-major order wins (same row -> the left one).
    let mut r3 = InstanceRaster::empty(12, 12);
    r3.as_raw_mut()[5 * 12 + 5] = 1;
    r3.as_raw_mut()[5 * 12 + 9] = 2;
    r3.as_raw_mut()[3 * 12 + 7] = 3;
    assert_eq!(assign_keypoints(&r3, &[kp(7.0, 5.0)], &o), vec![Some(2)], "row above comes first");
    r3.as_raw_mut()[3 * 12 + 7] = 0;
    assert_eq!(assign_keypoints(&r3, &[kp(7.0, 5.0)], &o), vec![Some(0)]);
}

#[test]
fn keypoints_at_and_beyond_the_border_do_not_panic() {
    let mut r = InstanceRaster::empty(10, 10);
    r.as_raw_mut()[0] = 1;
    let a = assign_keypoints(
        &r,
        &[kp(0.0, 0.0), kp(-1.5, -0.4), kp(-4.0, 0.0), kp(9.6, 9.6), kp(f32::NAN, 1.0), kp(1e9, -1e9)],
        &AssignOptions::default(),
    );
    assert_eq!(a, vec![Some(0), Some(0), None, None, None, None]);
    assert!(InstanceRaster::from_raw(3, 3, vec![0; 8]).is_err());
    assert_eq!(assign_keypoints(&InstanceRaster::empty(0, 0), &[kp(0.0, 0.0)], &AssignOptions::default()), vec![None]);
}

#[test]
fn area_downsampling_is_exact() {
    let full = Mask::from_raw(1280, 720, vec![1; 1280 * 720]).expect("mask");
    let g = downsample_area(&full, 128, 128).expect("grid");
    assert!(g.iter().all(|&v| (v - 1.0).abs() < 1e-4));
    // Left half: columns 0..640 -> cells 0..64 full, the rest empty.
    let mut half = Mask::new(1280, 720);
    for y in 0..720 {
        for x in 0..640 {
            half.set(x, y, true);
        }
    }
    let g = downsample_area(&half, 128, 128).expect("grid");
    assert!((g[5 * 128 + 63] - 1.0).abs() < 1e-4 && g[5 * 128 + 64] == 0.0);
    // Mass is conserved for awkward ratios and tiny masks (upsampling).
    for (w, h) in [(333u32, 97u32), (7, 5)] {
        let mut m = Mask::new(w, h);
        for (c, r) in [(0, 0), (3, 2), (w as i64 - 1, h as i64 - 1), (1, 4)] {
            m.set(c, r, true);
        }
        let g = downsample_area(&m, 128, 128).expect("grid");
        let mass: f64 = g.iter().map(|&v| v as f64).sum::<f64>() * (w as f64 * h as f64) / (128.0 * 128.0);
        assert!((mass - m.area() as f64).abs() < 1e-3, "{w}x{h}: {mass} vs {}", m.area());
        assert!(g.iter().all(|&v| (0.0..=1.0 + 1e-5).contains(&v)));
    }
    assert!(downsample_area(&Mask::new(0, 0), 128, 128).is_err());
}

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

#[test]
fn random_projection_embeddings() {
    let enc = RandomProjectionEncoder::new(RandomProjectionConfig::default()).expect("encoder");
    assert_eq!(enc.dim(), 128);
    let a = ellipse(640, 360, 200.0, 180.0, 20.0, 120.0);
    let b = ellipse(640, 360, 420.0, 180.0, 20.0, 120.0);
    let ea = enc.encode(&a).expect("a");
    let ea2 = RandomProjectionEncoder::new(RandomProjectionConfig::default()).expect("encoder").encode(&a.clone()).expect("a");
    let eb = enc.encode(&b).expect("b");
    assert_eq!(ea.len(), 128);
    assert_eq!(ea, ea2, "same mask, same seed -> same embedding");
    assert_ne!(ea, eb);
    // Disjoint masks: nearly orthogonal embeddings.
    let cos = ea.iter().zip(&eb).map(|(x, y)| x * y).sum::<f32>() / (norm(&ea) * norm(&eb));
    assert!(cos.abs() < 0.35, "cos {cos}");
    // Norm ~ sqrt(coverage / 0.03).
    let f = a.area() as f32 / (640.0 * 360.0);
    let expect = (f / 0.03).sqrt();
    assert!((norm(&ea) / expect - 1.0).abs() < 0.35, "norm {} expected ~{expect}", norm(&ea));
    // A shifted copy stays closer than a disjoint mask.
    let a_shift = ellipse(640, 360, 206.0, 182.0, 20.0, 120.0);
    let es = enc.encode(&a_shift).expect("shift");
    let d = |x: &[f32], y: &[f32]| x.iter().zip(y).map(|(p, q)| (p - q) * (p - q)).sum::<f32>().sqrt();
    assert!(d(&ea, &es) < 0.6 * d(&ea, &eb));
    // Empty mask -> zero embedding; batch = rows of single encodings; other seed differs.
    assert!(enc.encode(&Mask::new(640, 360)).expect("empty").iter().all(|&v| v == 0.0));
    assert_eq!(enc.encode_batch(&[&a, &b]).expect("batch"), [ea.clone(), eb].concat());
    let other = RandomProjectionEncoder::new(RandomProjectionConfig { seed: 1, ..Default::default() }).expect("encoder");
    assert_ne!(other.encode(&a).expect("a"), ea);
    assert!(RandomProjectionEncoder::new(RandomProjectionConfig { dim: 0, ..Default::default() }).is_err());
    assert!(RandomProjectionEncoder::new(RandomProjectionConfig { reference_coverage: 0.0, ..Default::default() }).is_err());
}

#[test]
fn float_enrichment_rule_and_switches() {
    // Two keypoints: one on instance 0, one background.
    let d = vec![3.0f32, 4.0, 0.0, 0.0, 2.0, 0.0];
    let e = vec![0.0f32, 0.0, 2.0];
    let a = vec![Some(0), None];
    let out = enrich_float(&d, 3, &a, &e, 3, &EnrichOptions::default()).expect("enrich");
    // d' = L2([0.6, 0.8, 0] + [0, 0, 2]) = [0.6, 0.8, 2] / sqrt(5).
    let s = 5f32.sqrt();
    for (x, y) in out[..3].iter().zip([0.6 / s, 0.8 / s, 2.0 / s]) {
        assert!((x - y).abs() < 1e-6);
    }
    assert_eq!(&out[3..], &[0.0, 1.0, 0.0], "background = L2(d)");
    // SN: embedding normalised -> [0.6, 0.8, 1] / sqrt(2); alpha scales after SN.
    let out = enrich_float(&d, 3, &a, &e, 3, &EnrichOptions { normalize_embedding: true, alpha: 0.5, ..Default::default() }).expect("sn");
    let s = (0.36f32 + 0.64 + 0.25).sqrt();
    assert!((out[2] - 0.5 / s).abs() < 1e-6);
    // KN off: raw d + e = [3, 4, 2] / sqrt(29).
    let out = enrich_float(&d, 3, &a, &e, 3, &EnrichOptions { normalize_descriptor: false, ..Default::default() }).expect("kn");
    assert!((out[0] - 3.0 / 29f32.sqrt()).abs() < 1e-6);
    assert_eq!(&out[3..], &[0.0, 1.0, 0.0]);
    // Concatenation: width 2D, background zero-padded, all unit length.
    let o = EnrichOptions { fusion: Fusion::Concat, ..Default::default() };
    let out = enrich_float(&d, 3, &a, &e, 3, &o).expect("concat");
    assert_eq!(o.output_dim(3, 3), 6);
    assert_eq!(out.len(), 12);
    assert!((norm(&out[..6]) - 1.0).abs() < 1e-6 && (norm(&out[6..]) - 1.0).abs() < 1e-6);
    assert_eq!(&out[6..], &[0.0, 1.0, 0.0, 0.0, 0.0, 0.0]);
    // Zero descriptor on background stays zero; errors name the problem.
    let z = enrich_float(&[0.0; 3], 3, &[None], &e, 3, &EnrichOptions::default()).expect("zero");
    assert_eq!(z, vec![0.0; 3]);
    let err = enrich_float(&d, 3, &[Some(1), None], &e, 3, &EnrichOptions::default()).expect_err("unknown");
    assert!(err.to_string().contains("instance 1"), "{err}");
    assert!(enrich_float(&d, 3, &[None], &e, 3, &EnrichOptions::default()).is_err());
    assert!(enrich_float(&d, 3, &a, &[0.0; 4], 4, &EnrichOptions::default()).is_err());
    assert!(enrich_float(&d, 3, &a, &[0.0; 4], 4, &o).is_ok());
}

#[test]
fn enriched_random_descriptors_are_unit_length() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let (n, dim, m) = (300, 128, 4);
    let d: Vec<f32> = (0..n * dim).map(|_| rng.random::<f32>() * 100.0).collect();
    let e: Vec<f32> = (0..m * dim).map(|_| rng.random::<f32>() - 0.5).collect();
    let a: Vec<Option<u32>> = (0..n).map(|i| (i % 3 != 0).then_some((i % m) as u32)).collect();
    for fusion in [Fusion::Add, Fusion::Concat] {
        let o = EnrichOptions { fusion, ..Default::default() };
        let out = enrich_float(&d, dim, &a, &e, dim, &o).expect("enrich");
        let w = o.output_dim(dim, dim);
        for (i, row) in out.chunks_exact(w).enumerate() {
            assert!((norm(row) - 1.0).abs() < 1e-5);
            if a[i].is_none() {
                let mut l2 = d[i * dim..(i + 1) * dim].to_vec();
                l2_normalize(&mut l2);
                assert_eq!(&row[..dim], &l2[..]);
            }
        }
    }
}

#[test]
fn binary_enrichment() {
    let code = SignCode::new(8, 256, 3).expect("code");
    let e = vec![1.0f32, -2.0, 0.5, 0.0, 3.0, -1.0, 0.2, 0.9, -1.0, 2.0, -0.5, 0.0, -3.0, 1.0, -0.2, -0.9];
    let codes = code.codes(&e).expect("codes");
    assert_eq!(codes.len(), 64);
    // Opposite embeddings -> complementary codes (no plane is exactly orthogonal here).
    let h: u32 = codes[..32].iter().zip(&codes[32..]).map(|(a, b)| (a ^ b).count_ones()).sum();
    assert!(h > 240, "{h}");
    let d: Vec<u8> = (0..4 * 32).map(|i| (i * 37 % 251) as u8).collect();
    let a = vec![Some(0), Some(0), None, Some(1)];
    let out = enrich_binary(&d, 32, &a, &codes, 32, BinaryFusion::Xor).expect("xor");
    let ham = |x: &[u8], y: &[u8]| x.iter().zip(y).map(|(p, q)| (p ^ q).count_ones()).sum::<u32>();
    assert_eq!(ham(&out[..32], &out[32..64]), ham(&d[..32], &d[32..64]), "same instance keeps its distance");
    assert_eq!(&out[64..96], &d[64..96], "background unchanged");
    assert_eq!(&out[..32], &d[..32].iter().zip(&codes[..32]).map(|(x, c)| x ^ c).collect::<Vec<_>>()[..]);
    let app = enrich_binary(&d, 32, &a, &codes, 32, BinaryFusion::Append).expect("append");
    assert_eq!(app.len(), 4 * 64);
    assert_eq!(&app[64 * 2 + 32..64 * 3], &[0u8; 32]);
    assert_eq!(&app[64 * 3 + 32..], &codes[32..]);
    assert!(enrich_binary(&d, 32, &a, &codes[..32], 32, BinaryFusion::Xor).is_err(), "instance 1 has no code");
    assert!(enrich_binary(&d, 32, &a, &codes, 16, BinaryFusion::Xor).is_err(), "code length must equal descriptor length");
    assert!(SignCode::new(8, 12, 0).is_err());
}

#[test]
fn class_sets() {
    let s = ClassSet::default();
    assert_eq!(s.classes(), vec![ksi_core::Class::Building, ksi_core::Class::Trunk]);
    assert!(ClassSet::of(&[ksi_core::Class::Pole]).contains(ksi_core::Class::Pole));
    assert!(ClassSet::none().classes().is_empty() && ClassSet::all().classes().len() == 6);
}

#[test]
fn synthetic_session_end_to_end() {
    let dir = tempfile::tempdir().expect("tmp");
    let cfg = ksi_sim::SimConfig { max_frames: 3, months: vec![ksi_sim::Month::March], ..ksi_sim::SimConfig::quick() };
    ksi_sim::write_world(&cfg, dir.path(), false).expect("world");
    let session = ksi_core::Session::open(dir.path().join("march")).expect("session");
    let enc = RandomProjectionEncoder::new(RandomProjectionConfig::default()).expect("encoder");
    let mut on_mask = 0;
    for i in 0..session.len().min(2) {
        let ann = session.read_annotations(i).expect("read").expect("annotations");
        let img = image::DynamicImage::ImageRgb8(session.read_image(i).expect("image")).to_luma8();
        let sem = SemanticImage::from_annotations(&ann, &ClassSet::default(), &enc).expect("semantic");
        assert!(!sem.instances.is_empty(), "frame {i}: no trunk or building");
        assert!(sem.instances.iter().all(|s| s.class.semantic_by_default() && s.track_id.is_some()));
        assert_eq!(sem.embeddings.len(), sem.instances.len() * 128);
        // The raster only marks pixels of selected instances' masks.
        let masks: Vec<_> =
            sem.instances.iter().map(|s| ann.instances[s.annotation_index].mask(ann.width, ann.height).expect("mask")).collect();
        for (p, &v) in sem.raster.as_raw().iter().enumerate().step_by(97) {
            if v != 0 {
                assert_eq!(masks[v as usize - 1].as_raw()[p], 1);
            }
        }
        let f = ksi_features::sift(&img, &ksi_features::SiftOptions { max_keypoints: 1500, ..Default::default() }).expect("sift");
        let (g, a) = sem.enrich(&f, &AssignOptions::default(), &EnrichOptions::default()).expect("enrich");
        assert_eq!((g.len(), g.dim), (f.len(), 128));
        for (k, row) in g.descriptors.chunks_exact(128).enumerate() {
            assert!((norm(row) - 1.0).abs() < 1e-4 || norm(f.descriptor(k)) == 0.0);
            if let Some(s) = a[k] {
                on_mask += 1;
                let (x, y) = (f.keypoints[k].x.round() as i64, f.keypoints[k].y.round() as i64);
                let m = &masks[s as usize];
                assert!((-2..=2).any(|dy| (-2..=2).any(|dx| m.get(x + dx, y + dy))), "keypoint {k} is not near its mask");
            } else {
                let mut l2 = f.descriptor(k).to_vec();
                l2_normalize(&mut l2);
                assert_eq!(row, &l2[..]);
            }
        }
        let o = ksi_features::orb(&img, &ksi_features::OrbOptions::default()).expect("orb");
        let code = SignCode::new(128, 256, 9).expect("code");
        let (ob, oa) = sem.enrich_binary(&o, &AssignOptions::default(), &code, BinaryFusion::Xor).expect("binary");
        assert_eq!((ob.len(), ob.bytes), (o.len(), 32));
        assert!(oa.iter().any(|x| x.is_some()));
    }
    assert!(on_mask > 10, "only {on_mask} SIFT keypoints on trunks/buildings");
}

#[test]
fn smoothing_makes_shifted_masks_correlated() {
    use ksi_core::Mask;
    let bar = |x0: i64| {
        let mut m = Mask::new(640, 360);
        for r in 150..330 {
            for c in x0..x0 + 14 {
                m.set(c, r, true);
            }
        }
        m
    };
    let cos = |a: &[f32], b: &[f32]| {
        let d: f32 = a.iter().zip(b).map(|(x, y)| x * y).sum();
        d / (a.iter().map(|x| x * x).sum::<f32>().sqrt() * b.iter().map(|x| x * x).sum::<f32>().sqrt())
    };
    let plain = RandomProjectionEncoder::new(RandomProjectionConfig::default()).expect("enc");
    let smooth = RandomProjectionEncoder::new(RandomProjectionConfig { smoothing: 6, ..Default::default() }).expect("enc");
    let (a, b) = (bar(300), bar(320));
    let (pa, pb) = (plain.encode(&a).expect("e"), plain.encode(&b).expect("e"));
    let (sa, sb) = (smooth.encode(&a).expect("e"), smooth.encode(&b).expect("e"));
    assert!(cos(&sa, &sb) > cos(&pa, &pb) + 0.3, "plain {} smooth {}", cos(&pa, &pb), cos(&sa, &sb));
    // The norm is kept: blurring does not weaken the embedding.
    let n = |v: &[f32]| v.iter().map(|x| x * x).sum::<f32>().sqrt();
    assert!((n(&sa) / n(&pa) - 1.0).abs() < 0.25, "{} vs {}", n(&sa), n(&pa));
}

#[test]
fn sign_code_enrich_is_codes_plus_enrich_binary() {
    let code = SignCode::new(4, 32, 5).expect("code");
    let desc: Vec<u8> = (0..3 * 4).map(|k| (k * 37) as u8).collect();
    let assignment = [Some(1), None, Some(0)];
    let emb = [0.5f32, -1.0, 2.0, 0.1, -0.3, 0.7, -0.2, 1.5];
    let codes = code.codes(&emb).expect("codes");
    for fusion in [BinaryFusion::Xor, BinaryFusion::Append] {
        let (out, width) = code.enrich(&desc, 4, &assignment, Some(&emb), fusion).expect("enrich");
        assert_eq!(out, enrich_binary(&desc, 4, &assignment, &codes, 4, fusion).expect("reference"));
        assert_eq!(width, if fusion == BinaryFusion::Xor { 4 } else { 8 });
        assert_eq!(out.len(), 3 * width);
    }
    // No semantic instances: background only, the descriptors pass through (XOR) or get zero codes.
    let (plain, width) = code.enrich(&desc, 4, &[None, None, None], None, BinaryFusion::Xor).expect("plain");
    assert_eq!((plain, width), (desc.clone(), 4));
    // An assignment to a missing instance is an error, not a panic.
    assert!(code.enrich(&desc, 4, &[Some(0), None, None], None, BinaryFusion::Xor).is_err());
}

/// Two overlapping boxes: instance A (id 1, z 1, score 0.2) and B (id 2, z 0, score 0.9), plus
/// a rejected one and a pole that must be ignored.
fn overlapping_annotations() -> ksi_core::ImageAnnotations {
    use ksi_core::annotation::{Review, Source};
    let (w, h) = (40, 30);
    let boxed = |x0: i64, x1: i64| {
        let mut m = Mask::new(w, h);
        for y in 5..25 {
            for x in x0..x1 {
                m.set(x, y, true);
            }
        }
        m
    };
    let mut a = ksi_core::Instance::from_mask(1, ksi_core::Class::Trunk, Some(11), Source::Model, &boxed(5, 25));
    a.z_order = 1;
    a.score = Some(0.2);
    let mut b = ksi_core::Instance::from_mask(2, ksi_core::Class::Trunk, Some(12), Source::Model, &boxed(15, 35));
    b.score = Some(0.9);
    let mut rejected = ksi_core::Instance::from_mask(3, ksi_core::Class::Building, Some(13), Source::Model, &boxed(0, 40));
    rejected.review = Review::Rejected;
    rejected.z_order = 5;
    let mut pole = ksi_core::Instance::from_mask(4, ksi_core::Class::Pole, Some(14), Source::Model, &boxed(0, 40));
    pole.z_order = 6;
    let mut ann = ksi_core::ImageAnnotations::new("000000.png", w, h);
    ann.instances = vec![a, b, rejected, pole];
    ann
}

#[test]
fn overlap_rules_front_most_and_most_confident() {
    let ann = overlapping_annotations();
    let enc = RandomProjectionEncoder::new(RandomProjectionConfig { dim: 8, ..Default::default() }).expect("encoder");
    let owner = |sem: &SemanticImage, x: i64, y: i64| {
        let v = sem.raster.get(x, y);
        (v != 0).then(|| sem.instances[v as usize - 1].id)
    };
    let front = SemanticImage::from_annotations(&ann, &ClassSet::default(), &enc).expect("front");
    assert_eq!(front.instances.len(), 2, "rejected and pole instances are left out");
    // The overlap cols 15..25: A is in front (z 1).
    assert_eq!(
        (owner(&front, 20, 10), owner(&front, 10, 10), owner(&front, 30, 10), owner(&front, 38, 10)),
        (Some(1), Some(1), Some(2), None)
    );
    let conf = SemanticImage::from_annotations_with(&ann, &ClassSet::default(), Overlap::MostConfident, &enc).expect("confident");
    assert_eq!((owner(&conf, 20, 10), owner(&conf, 10, 10), owner(&conf, 30, 10)), (Some(2), Some(1), Some(2)));
    // Each instance's embedding is its own full mask's, whatever the overlap rule.
    for sem in [&front, &conf] {
        for (k, inst) in sem.instances.iter().enumerate() {
            let m = ann.instances[inst.annotation_index].mask(40, 30).expect("mask");
            assert_eq!(sem.embedding(k), &enc.encode(&m).expect("encode")[..]);
        }
    }
    // Several encoders: one image each, same raster, masks decoded once and returned.
    let enc2 = RandomProjectionEncoder::new(RandomProjectionConfig { dim: 4, seed: 1, ..Default::default() }).expect("encoder");
    let (images, masks) =
        SemanticImage::from_annotations_multi(&ann, &ClassSet::default(), Overlap::FrontMost, &[&enc, &enc2]).expect("multi");
    assert_eq!((images.len(), masks.len()), (2, 2));
    assert_eq!(images[0].raster, front.raster);
    assert_eq!(images[0].embeddings, front.embeddings);
    assert_eq!((images[1].dim, images[1].embeddings.len()), (4, 8));
    assert!(SemanticImage::from_annotations_multi(&ann, &ClassSet::default(), Overlap::FrontMost, &[]).is_err());
}

/// The full-frame scan `downsample_area` did before masks were cropped: every row of the image,
/// every output cell of the touched grid rows. The cropped resampler must match it bit for bit.
fn downsample_full_scan(mask: &Mask, ow: usize, oh: usize) -> Vec<f32> {
    let (w, h) = (mask.width() as usize, mask.height() as usize);
    let weights = |n: usize, out: usize| -> Vec<Vec<(usize, f32)>> {
        let s = out as f64 / n as f64;
        (0..n)
            .map(|i| {
                let (a, b) = (i as f64 * s, (i + 1) as f64 * s);
                let mut v = Vec::new();
                let mut t = a.floor() as usize;
                while (t as f64) < b && t < out {
                    let ov = (b.min(t as f64 + 1.0) - a.max(t as f64)).max(0.0);
                    if ov > 0.0 {
                        v.push((t, ov as f32));
                    }
                    t += 1;
                }
                v
            })
            .collect()
    };
    let (xs, ys) = (weights(w, ow), weights(h, oh));
    let mut out = vec![0f32; ow * oh];
    for y in 0..h {
        let row = &mask.as_raw()[y * w..(y + 1) * w];
        if row.iter().all(|&v| v == 0) {
            continue;
        }
        let mut profile = vec![0f32; ow];
        for (x, &v) in row.iter().enumerate() {
            if v != 0 {
                for &(t, ov) in &xs[x] {
                    profile[t] += ov;
                }
            }
        }
        for &(t, ov) in &ys[y] {
            for (d, &p) in out[t * ow..(t + 1) * ow].iter_mut().zip(&profile) {
                *d += ov * p;
            }
        }
    }
    out
}

/// Trunk-like, building-like, edge-touching, tiny and scattered masks on a 640 x 360 frame.
fn varied_masks() -> Vec<Mask> {
    let mut v = vec![
        ellipse(640, 360, 200.0, 180.0, 20.0, 120.0),
        ellipse(640, 360, 0.0, 0.0, 90.0, 60.0),
        ellipse(640, 360, 639.0, 359.0, 150.0, 200.0),
        ellipse(640, 360, 320.0, 100.0, 1.0, 1.0),
        Mask::new(640, 360),
    ];
    let mut m = Mask::new(640, 360);
    let mut state = 7u64;
    for _ in 0..300 {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        m.set(((state >> 20) % 640) as i64, ((state >> 40) % 360) as i64, true);
    }
    v.push(m);
    v
}

#[test]
fn cropped_resampling_is_bit_identical_to_the_full_scan() {
    for (k, m) in varied_masks().iter().enumerate() {
        let reference = downsample_full_scan(m, 128, 128);
        assert_eq!(downsample_area(m, 128, 128).expect("grid"), reference, "mask {k}");
        let (grid, s) = downsample_area_cropped(&ksi_core::CroppedMask::from_mask(m), 128, 128).expect("cropped");
        assert_eq!(grid, reference, "mask {k}");
        // Every nonzero cell lies in the reported support.
        for (c, &v) in grid.iter().enumerate() {
            if v != 0.0 {
                let (x, y) = (c % 128, c / 128);
                assert!((s.x0..s.x1).contains(&x) && (s.y0..s.y1).contains(&y), "mask {k}: cell ({x}, {y}) outside {s:?}");
            }
        }
    }
}

#[test]
fn factored_smoothing_matches_blurring_the_grid_first() {
    for r in [1usize, 6, 16, 200] {
        let enc = RandomProjectionEncoder::new(RandomProjectionConfig { smoothing: r, ..Default::default() }).expect("encoder");
        for (k, m) in varied_masks().iter().enumerate() {
            let grid = downsample_area(m, 128, 128).expect("grid");
            let reference = enc.encode_grid(&encoder::blur_keep_norm(&grid, 128, r)).expect("reference");
            let got = enc.encode(m).expect("encode");
            let err = got.iter().zip(&reference).map(|(a, b)| (a - b) * (a - b)).sum::<f32>().sqrt();
            // The reference blurs with f32 running sums; the factored form sums in f64, so they
            // differ by the reference's rounding (largest, ~1e-4 relative, for the widest blur).
            assert!(err <= 3e-4 * norm(&reference).max(1e-6), "r {r}, mask {k}: error {err} of norm {}", norm(&reference));
            if m.area() == 0 {
                assert!(got.iter().all(|&v| v == 0.0));
            }
        }
    }
}

#[test]
fn cropped_and_full_masks_encode_and_rasterise_alike() {
    let enc = RandomProjectionEncoder::new(RandomProjectionConfig { smoothing: 16, ..Default::default() }).expect("encoder");
    let masks = varied_masks();
    let cropped: Vec<_> = masks.iter().map(ksi_core::CroppedMask::from_mask).collect();
    let full_refs: Vec<&Mask> = masks.iter().collect();
    let crop_refs: Vec<_> = cropped.iter().collect();
    assert_eq!(enc.encode_cropped_batch(&crop_refs).expect("cropped"), enc.encode_batch(&full_refs).expect("full"));
    // The trait's default (expand, then encode_batch) agrees with the override.
    struct Plain<'a>(&'a RandomProjectionEncoder);
    impl MaskEncoder for Plain<'_> {
        fn dim(&self) -> usize {
            self.0.dim()
        }
        fn name(&self) -> String {
            "plain".into()
        }
        fn encode(&self, mask: &Mask) -> Result<Vec<f32>> {
            self.0.encode(mask)
        }
    }
    assert_eq!(Plain(&enc).encode_cropped_batch(&crop_refs).expect("default"), enc.encode_cropped_batch(&crop_refs).expect("override"));
    // One decode for both rasters: from_decoded equals decoding inside from_annotations.
    let mut ann = ksi_core::ImageAnnotations::new("images/x.png", 640, 360);
    for (k, m) in masks.iter().enumerate() {
        let class = if k % 2 == 0 { ksi_core::Class::Trunk } else { ksi_core::Class::Pole };
        ann.instances.push(ksi_core::Instance::from_mask(k as u32 + 1, class, Some(k as u64), ksi_core::annotation::Source::Synthetic, m));
    }
    let decoded = ann.masks_cropped().expect("decode");
    assert_eq!(decoded, cropped);
    let a = SemanticImage::from_annotations(&ann, &ClassSet::default(), &enc).expect("semantic");
    let b = SemanticImage::from_decoded(&ann, &decoded, &ClassSet::default(), Overlap::FrontMost, &enc).expect("decoded");
    assert_eq!((a.raster.as_raw(), &a.embeddings, a.instances.len()), (b.raster.as_raw(), &b.embeddings, b.instances.len()));
    assert!(SemanticImage::from_decoded(&ann, &decoded[1..], &ClassSet::default(), Overlap::FrontMost, &enc).is_err());
    // index_raster_of paints the front-most (here: last) instance, like painting full masks.
    let raster = ann.index_raster_of(&decoded).expect("raster");
    let mut expect = vec![0u32; 640 * 360];
    for (i, m) in masks.iter().enumerate() {
        for (o, &v) in expect.iter_mut().zip(m.as_raw()) {
            if v != 0 {
                *o = i as u32 + 1;
            }
        }
    }
    assert_eq!(raster, expect);
    assert_eq!(ann.index_raster().expect("raster"), expect);
}
