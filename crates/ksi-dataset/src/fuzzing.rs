//! Fuzz entry points on arbitrary bytes, shared by the cargo-fuzz targets in `fuzz/` and the
//! stable `examples/fuzz_smoke.rs` loop. They must never panic; errors are fine.

use std::path::Path;

use ksi_core::mask::Polygon;

use crate::coco::{self, Segmentation};
use crate::yolo;

/// Largest image (pixels) a fuzz input may make us decode a mask for: a COCO file may claim any
/// size, and a 4-billion-pixel mask is an allocation failure, not a bug.
const MAX_PIXELS: u64 = 1 << 20;

/// COCO: parse the bytes as a dataset file and decode every segmentation at its image's size;
/// also parse them as a bare segmentation and decode it at a size taken from the first bytes.
pub fn coco(data: &[u8]) {
    let path = Path::new("fuzz.json");
    if let Ok(ds) = coco::parse_coco(path, data) {
        for a in &ds.annotations {
            let Some(seg) = &a.segmentation else { continue };
            let Some(img) = ds.images.iter().find(|i| i.id == a.image_id) else { continue };
            if img.width as u64 * img.height as u64 <= MAX_PIXELS {
                let _ = coco::decode_segmentation(seg, img.width, img.height);
            }
        }
    }
    if data.len() >= 2 {
        let (w, h) = (data[0] as u32 % 65, data[1] as u32 % 65);
        if let Ok(seg) = serde_json::from_slice::<Segmentation>(&data[2..]) {
            let _ = coco::decode_segmentation(&seg, w, h);
            if let Segmentation::Rle(r) = &seg {
                let [rh, rw] = r.size;
                if rw as u64 * rh as u64 <= MAX_PIXELS {
                    let _ = coco::decode_segmentation(&seg, rw, rh);
                }
            }
        }
    }
}

/// YOLO: the bytes as `data.yaml`, and each line as a label row (rasterised as import does).
pub fn yolo(data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    let _ = yolo::parse_data_yaml(Path::new("data.yaml"), &text);
    let nc = data.first().map_or(6, |b| (*b as usize % 9) + 1);
    for line in text.lines() {
        if let Ok((_, coords)) = yolo::parse_label_line(line, nc) {
            let outer: Vec<[f64; 2]> = coords.chunks_exact(2).map(|c| [c[0] * 64.0, c[1] * 48.0]).collect();
            let _ = Polygon { outer, holes: vec![] }.rasterize(64, 48).area();
        }
    }
}
