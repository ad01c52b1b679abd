//! The "done when" bar of the synthetic vineyard: on default 640x360 March frames SIFT finds at
//! least 500 keypoints, and at least 15% of them fall on trunk or building masks.

use ksi_core::{Class, Session};
use ksi_features::{SiftOptions, sift};
use ksi_sim::{Month, SimConfig};

/// Share of keypoints on trunk/building masks for frames of one month: (min count, share).
fn measure(month: Month, frames: usize) -> (usize, f64, Vec<(usize, usize)>) {
    let dir = tempfile::tempdir().expect("tmp");
    // Default world and path; frames spread along alley 1 by a larger spacing.
    let cfg = SimConfig { months: vec![month], frame_spacing: 6.0, max_frames: frames, mcap: false, ..SimConfig::default() };
    ksi_sim::write_world(&cfg, dir.path(), false).expect("sim");
    let s = Session::open(dir.path().join(month.name())).expect("open");
    let (mut total, mut on, mut min_count) = (0usize, 0usize, usize::MAX);
    let mut per = Vec::new();
    for i in 0..s.len() {
        let img = s.read_image(i).expect("image");
        let gray = image::DynamicImage::ImageRgb8(img).to_luma8();
        let f = sift(&gray, &SiftOptions::default()).expect("sift");
        let ann = s.read_annotations(i).expect("ann").expect("some");
        let raster = ann.index_raster().expect("raster");
        let w = ann.width as i64;
        let mut n_on = 0;
        for k in &f.keypoints {
            let (c, r) = (k.x.round() as i64, k.y.round() as i64);
            if c < 0 || r < 0 || c >= w || r >= ann.height as i64 {
                continue;
            }
            let idx = raster[(r * w + c) as usize];
            if idx > 0 && matches!(ann.instances[idx as usize - 1].class, Class::Trunk | Class::Building) {
                n_on += 1;
            }
        }
        per.push((f.len(), n_on));
        min_count = min_count.min(f.len());
        total += f.len();
        on += n_on;
    }
    (min_count, on as f64 / total.max(1) as f64, per)
}

#[test]
fn march_frames_have_enough_keypoints_on_trunks_and_buildings() {
    let (min_count, share, per) = measure(Month::March, 4);
    eprintln!("march: per frame (keypoints, on trunk/building) = {per:?}, share {share:.3}");
    assert!(min_count >= 500, "a March frame has only {min_count} SIFT keypoints: {per:?}");
    assert!(share >= 0.15, "only {:.1}% of SIFT keypoints fall on trunk/building masks: {per:?}", share * 100.0);
}
