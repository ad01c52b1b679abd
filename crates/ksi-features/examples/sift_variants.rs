//! Times kornia's SIFT variants on a folder of images: first octave -1 (2x upsampling, OpenCV's
//! and COLMAP's default) or 0 (VLFeat's default), exact or symmetric ("fast") row blur, and
//! contrast thresholds.
//!
//! `cargo run --release -p ksi-features --example sift_variants -- <images_dir> [frames] [max_keypoints]`

use std::time::Instant;

use ksi_features::{SiftOptions, sift};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let dir = args.next().ok_or("usage: sift_variants <images_dir> [frames] [max_keypoints]")?;
    let frames: usize = args.next().map(|v| v.parse()).transpose()?.unwrap_or(10);
    let max_keypoints: usize = args.next().map(|v| v.parse()).transpose()?.unwrap_or(2000);
    let mut paths: Vec<_> = std::fs::read_dir(&dir)?.filter_map(|e| e.ok().map(|e| e.path())).collect();
    paths.sort();
    paths.truncate(frames);
    let images: Vec<image::GrayImage> = paths.iter().map(|p| image::open(p).map(|i| i.to_luma8())).collect::<Result<_, _>>()?;
    if images.is_empty() {
        return Err(format!("{dir}: no images").into());
    }
    println!(
        "{} images of {}x{}, max {max_keypoints} keypoints, {} threads",
        images.len(),
        images[0].width(),
        images[0].height(),
        std::thread::available_parallelism().map_or(1, |n| n.get())
    );
    for (upsample, fast_blur, contrast_threshold) in [
        (true, false, 0.04),
        (true, true, 0.04),
        (false, false, 0.04),
        (false, true, 0.04),
        (false, false, 0.02),
        (false, false, 0.01),
        (false, false, 0.005),
    ] {
        let opts = SiftOptions { max_keypoints, upsample, fast_blur, contrast_threshold, ..SiftOptions::default() };
        let _ = sift(&images[0], &opts)?;
        let mut ms = Vec::new();
        let mut kp = 0usize;
        for img in &images {
            let t = Instant::now();
            kp += sift(img, &opts)?.len();
            ms.push(t.elapsed().as_secs_f64() * 1e3);
        }
        ms.sort_by(f64::total_cmp);
        println!(
            "first octave {:>2}, contrast {contrast_threshold:<5}, {:<9} median {:7.1} ms/image, {:6.0} keypoints/image",
            if upsample { -1 } else { 0 },
            if fast_blur { "fast blur" } else { "exact" },
            ms[ms.len() / 2],
            kp as f64 / images.len() as f64
        );
    }
    Ok(())
}
