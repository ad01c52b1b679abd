//! SIFT keypoints of one frame (ksi-features) and their KSI descriptors (ksi-semantic).
//!
//! In: a tiny synthetic March session (made here). Out: prints how many keypoints lie on a
//! trunk or building mask and how far KSI moved their descriptors; background keypoints keep
//! their (L2-normalised) descriptor.

use ksi_core::Session;
use ksi_features::{SiftOptions, sift};
use ksi_semantic::{AssignOptions, ClassSet, EnrichOptions, RandomProjectionConfig, RandomProjectionEncoder, SemanticImage};
use ksi_sim::Month;

fn main() -> anyhow::Result<()> {
    let out = ksi_examples::out_dir("enrich");
    let sessions = ksi_examples::tiny_world(&out, &[Month::March], 1, 0.5)?;
    let session = Session::open(&sessions[0])?;

    // Keypoints and an N x 128 descriptor matrix from the grey image.
    let gray = image::DynamicImage::ImageRgb8(session.read_image(0)?).to_luma8();
    let features = sift(&gray, &SiftOptions { max_keypoints: 1000, ..SiftOptions::default() })?;

    // One embedding per trunk/building mask (training-free random projection of the blurred mask
    // grid; 16 cells of blur as the mapper uses), then d' = L2(L2(d) + e) for the keypoints on a mask.
    let annotations = session.read_annotations(0)?.ok_or_else(|| anyhow::anyhow!("frame 0 has no annotations"))?;
    let encoder = RandomProjectionEncoder::new(RandomProjectionConfig { smoothing: 16, ..RandomProjectionConfig::default() })?;
    let semantic = SemanticImage::from_annotations(&annotations, &ClassSet::default(), &encoder)?;
    let (enriched, assignment) = semantic.enrich(&features, &AssignOptions::default(), &EnrichOptions::default())?;

    let on_mask: Vec<usize> = (0..assignment.len()).filter(|&k| assignment[k].is_some()).collect();
    let row = |d: &[f32], k: usize| d[k * features.dim..(k + 1) * features.dim].to_vec();
    let moved = |k: usize| {
        let mut plain = row(&features.descriptors, k);
        ksi_semantic::l2_normalize(&mut plain);
        plain.iter().zip(row(&enriched.descriptors, k)).map(|(a, b)| (a - b) * (a - b)).sum::<f32>().sqrt()
    };
    let mean_moved = on_mask.iter().map(|&k| moved(k)).sum::<f32>() / on_mask.len().max(1) as f32;
    let background_moved = (0..assignment.len()).filter(|k| assignment[*k].is_none()).map(moved).fold(0.0f32, f32::max);
    println!(
        "{} keypoints, {} on {} trunk/building masks; {}-D descriptors",
        features.len(),
        on_mask.len(),
        semantic.instances.len(),
        enriched.dim
    );
    println!("KSI moved the on-mask descriptors by {mean_moved:.3} (L2, mean); background by at most {background_moved:.1e}");
    Ok(())
}
