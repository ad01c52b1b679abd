//! Pixel conversion of the ingested messages: raw `sensor_msgs/Image` (colour and depth),
//! `CompressedImage` (JPEG / PNG) and image_transport `compressedDepth`.
//!
//! In: decoded ROS messages. Out: RGB8 or millimetre buffers, or an error saying what is wrong
//! with the message. A JPEG must pass two checks: [`super::jpeg_check::check_jpeg`], which
//! Huffman-decodes every block of the entropy-coded data and reports what libjpeg warns about as
//! "Corrupt JPEG data" (bad Huffman code, premature end of data segment, extraneous bytes before
//! a marker, a wrong RSTn, a missing EOI), and a zune-jpeg decode in **strict** mode. The `image`
//! crate's default decode conceals corrupt data (it fills the rest of the image and returns Ok);
//! zune-jpeg's strict mode alone reported 35 of 200 scrambles of the entropy-coded data, the
//! check reports them as libjpeg does (see the test below and `tools/check_jpeg_corruption.py`),
//! so a scrambled frame is skipped or stops the ingest instead of entering a session with wrong
//! pixels (issue 17 item 6).

use crate::ros;

/// Converts a raw `sensor_msgs/Image` to RGB8.
pub fn image_to_rgb(img: &ros::Image) -> std::result::Result<Vec<u8>, String> {
    let (w, h) = (img.width as usize, img.height as usize);
    let bpp = match img.encoding.as_str() {
        "rgb8" | "bgr8" => 3,
        "rgba8" | "bgra8" => 4,
        "mono8" | "8UC1" => 1,
        "mono16" | "16UC1" => 2,
        e => return Err(format!("image encoding `{e}` is not supported (rgb8, bgr8, rgba8, bgra8, mono8, mono16)")),
    };
    check_layout(img, bpp)?;
    let mut out = Vec::with_capacity(w * h * 3);
    for r in 0..h {
        let row = &img.data[r * img.step as usize..][..w * bpp];
        for px in row.chunks_exact(bpp) {
            match img.encoding.as_str() {
                "rgb8" | "rgba8" => out.extend_from_slice(&px[..3]),
                "bgr8" | "bgra8" => out.extend_from_slice(&[px[2], px[1], px[0]]),
                "mono8" | "8UC1" => out.extend_from_slice(&[px[0]; 3]),
                _ => {
                    let v = if img.is_bigendian != 0 { px[0] } else { px[1] };
                    out.extend_from_slice(&[v; 3]);
                }
            }
        }
    }
    Ok(out)
}

fn check_layout(img: &ros::Image, bpp: usize) -> std::result::Result<(), String> {
    let (w, h) = (img.width as usize, img.height as usize);
    if (img.step as usize) < w * bpp {
        return Err(format!("step {} < width {w} * {bpp} bytes", img.step));
    }
    let need = (img.step as usize).saturating_mul(h.saturating_sub(1)) + w * bpp;
    if h > 0 && img.data.len() < need {
        return Err(format!("{} data bytes for {w}x{h} with step {} (need {need})", img.data.len(), img.step));
    }
    Ok(())
}

/// Converts a raw depth `sensor_msgs/Image` (16UC1 mm or 32FC1 m) to millimetres.
pub fn depth_image_to_mm(img: &ros::Image) -> std::result::Result<Vec<u16>, String> {
    let (w, h) = (img.width as usize, img.height as usize);
    let bpp = match img.encoding.as_str() {
        "16UC1" | "mono16" => 2,
        "32FC1" => 4,
        e => return Err(format!("depth encoding `{e}` is not supported (16UC1, 32FC1)")),
    };
    check_layout(img, bpp)?;
    let be = img.is_bigendian != 0;
    let mut out = Vec::with_capacity(w * h);
    for r in 0..h {
        let row = &img.data[r * img.step as usize..][..w * bpp];
        for px in row.chunks_exact(bpp) {
            out.push(if bpp == 2 {
                let b = [px[0], px[1]];
                if be { u16::from_be_bytes(b) } else { u16::from_le_bytes(b) }
            } else {
                let b = [px[0], px[1], px[2], px[3]];
                metres_to_mm(f64::from(if be { f32::from_be_bytes(b) } else { f32::from_le_bytes(b) }))
            });
        }
    }
    Ok(out)
}

fn metres_to_mm(m: f64) -> u16 {
    let mm = (m * 1000.0).round();
    if mm.is_finite() && mm > 0.0 && mm <= 65535.0 { mm as u16 } else { 0 }
}

fn guarded_decode(data: &[u8]) -> std::result::Result<image::DynamicImage, String> {
    let reader = image::ImageReader::new(std::io::Cursor::new(data)).with_guessed_format().map_err(|e| e.to_string())?;
    let (w, h) = reader.into_dimensions().map_err(|e| e.to_string())?;
    if w > ksi_core::image_io::MAX_IMAGE_SIDE || h > ksi_core::image_io::MAX_IMAGE_SIDE {
        return Err(format!("{w}x{h} exceeds the {} px limit", ksi_core::image_io::MAX_IMAGE_SIDE));
    }
    image::load_from_memory(data).map_err(|e| e.to_string())
}

/// Decodes a `CompressedImage` (JPEG or PNG) to (width, height, RGB8). JPEG goes through
/// [`decode_jpeg_strict`], so corrupt data is an error, not silently concealed pixels.
pub fn compressed_to_rgb(img: &ros::CompressedImage) -> std::result::Result<(u32, u32, Vec<u8>), String> {
    if img.data.starts_with(&[0xFF, 0xD8]) {
        return decode_jpeg_strict(&img.data).map_err(|e| format!("format `{}`: {e}", img.format));
    }
    let d = guarded_decode(&img.data).map_err(|e| format!("format `{}`: {e}", img.format))?;
    let rgb = d.to_rgb8();
    Ok((rgb.width(), rgb.height(), rgb.into_raw()))
}

/// Decodes a JPEG to (width, height, RGB8), refusing corrupt data: after zune-jpeg reads the
/// headers (those above [`ksi_core::image_io::MAX_IMAGE_SIDE`] are refused there),
/// [`check_jpeg`](super::jpeg_check::check_jpeg) validates the entropy-coded data as libjpeg
/// does (`corrupt JPEG data at byte N: ...`), then zune-jpeg decodes in strict mode. The
/// lenient decoder the `image` crate uses logs such damage and returns grey or garbled pixels.
pub fn decode_jpeg_strict(data: &[u8]) -> std::result::Result<(u32, u32, Vec<u8>), String> {
    use zune_core::bytestream::ZCursor;
    use zune_core::colorspace::ColorSpace;
    use zune_core::options::DecoderOptions;
    let max = ksi_core::image_io::MAX_IMAGE_SIDE as usize;
    let options =
        DecoderOptions::default().set_strict_mode(true).jpeg_set_out_colorspace(ColorSpace::RGB).set_max_width(max).set_max_height(max);
    let mut dec = zune_jpeg::JpegDecoder::new_with_options(ZCursor::new(data), options);
    dec.decode_headers().map_err(|e| format!("corrupt JPEG header: {e:?}"))?;
    super::jpeg_check::check_jpeg(data).map_err(|e| e.to_string())?;
    let info = dec.info().ok_or("JPEG without dimensions")?;
    let (w, h) = (usize::from(info.width), usize::from(info.height));
    // zune-jpeg 0.5 was seen to panic (idct/avx2.rs) on some valid multi-scan 4-component files:
    // a decoder panic is this frame's error, never the ingest's crash.
    let rgb = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| dec.decode()))
        .map_err(|_| "the JPEG decoder panicked on this frame (zune-jpeg); OpenCV may decode it".to_string())?
        .map_err(|e| format!("corrupt JPEG data: {e:?}"))?;
    if rgb.len() != w * h * 3 {
        return Err(format!("JPEG decoded to {} bytes for {w}x{h} RGB", rgb.len()));
    }
    Ok((w as u32, h as u32, rgb))
}

/// Decodes image_transport `compressedDepth` (12-byte ConfigHeader `i32 format, f32 quantA,
/// f32 quantB`, then a 16-bit PNG) or a plain 16-bit PNG depth to (width, height, millimetres).
/// `32FC1; compressedDepth` stores inverse depth: `depth_m = quantA / (v - quantB)`.
pub fn compressed_depth_to_mm(img: &ros::CompressedImage) -> std::result::Result<(u32, u32, Vec<u16>), String> {
    let fmt = img.format.as_str();
    if fmt.contains("rvl") {
        return Err(format!("compressedDepth format `{fmt}` (RVL) is not supported, only PNG"));
    }
    let (payload, inv) = if fmt.contains("compressedDepth") {
        if img.data.len() < 12 {
            return Err(format!("compressedDepth payload has {} bytes, shorter than its 12-byte header", img.data.len()));
        }
        let qa = f32::from_le_bytes(img.data[4..8].try_into().unwrap_or_default());
        let qb = f32::from_le_bytes(img.data[8..12].try_into().unwrap_or_default());
        (&img.data[12..], fmt.starts_with("32FC1").then_some((f64::from(qa), f64::from(qb))))
    } else {
        (&img.data[..], None)
    };
    let d = guarded_decode(payload).map_err(|e| format!("format `{fmt}`: {e}"))?;
    let (w, h) = (d.width(), d.height());
    let raw = match d {
        image::DynamicImage::ImageLuma16(b) => b.into_raw(),
        other => return Err(format!("format `{fmt}`: depth PNG is {:?}, expected 16-bit grey", other.color())),
    };
    let mm = match inv {
        None => raw,
        Some((qa, qb)) => raw.iter().map(|&v| if v == 0 { 0 } else { metres_to_mm(qa / (f64::from(v) - qb)) }).collect(),
    };
    Ok((w, h, mm))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn img(encoding: &str, w: u32, h: u32, step: u32, be: u8, data: Vec<u8>) -> ros::Image {
        ros::Image { header: ros::Header::default(), height: h, width: w, encoding: encoding.into(), is_bigendian: be, step, data }
    }

    #[test]
    fn raw_encodings_convert_to_rgb_with_row_padding() {
        // 2x1 bgra8 with 2 bytes of padding per row.
        let i = img("bgra8", 2, 1, 10, 0, vec![1, 2, 3, 255, 4, 5, 6, 255, 0, 0]);
        assert_eq!(image_to_rgb(&i).unwrap(), vec![3, 2, 1, 6, 5, 4]);
        let i = img("mono16", 1, 2, 2, 1, vec![0xAB, 0x01, 0x12, 0x34]);
        assert_eq!(image_to_rgb(&i).unwrap(), vec![0xAB; 3].into_iter().chain([0x12; 3]).collect::<Vec<_>>());
        assert!(image_to_rgb(&img("rgb8", 2, 2, 6, 0, vec![0; 11])).is_err(), "short data");
        assert!(image_to_rgb(&img("yuv422", 1, 1, 2, 0, vec![0; 2])).is_err());
    }

    #[test]
    fn depth_32fc1_and_inverse_compressed_depth() {
        let data: Vec<u8> = [1.5f32, f32::NAN, -1.0, 70.0].iter().flat_map(|v| v.to_le_bytes()).collect();
        assert_eq!(depth_image_to_mm(&img("32FC1", 4, 1, 16, 0, data)).unwrap(), vec![1500, 0, 0, 0]);
        // 32FC1 compressedDepth: v = qa / depth + qb.
        let (qa, qb) = (100.0f32, -10.0f32);
        let vals: Vec<u16> = vec![0, ((qa / 2.0) + qb) as u16];
        let buf = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(2, 1, vals).unwrap();
        let mut png = Vec::new();
        buf.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png).unwrap();
        let mut data = Vec::new();
        data.extend_from_slice(&0i32.to_le_bytes());
        data.extend_from_slice(&qa.to_le_bytes());
        data.extend_from_slice(&qb.to_le_bytes());
        data.extend_from_slice(&png);
        let c = ros::CompressedImage { header: ros::Header::default(), format: "32FC1; compressedDepth png".into(), data };
        assert_eq!(compressed_depth_to_mm(&c).unwrap(), (2, 1, vec![0, 2000]));
        let short = ros::CompressedImage { format: "16UC1; compressedDepth".into(), data: vec![0; 5], ..Default::default() };
        assert!(compressed_depth_to_mm(&short).is_err());
    }

    /// A textured test JPEG (stripes + noise) of 160 x 90.
    fn test_jpeg() -> Vec<u8> {
        let (w, h) = (160u32, 90u32);
        let mut state = 7u32;
        let rgb: Vec<u8> = (0..w * h * 3)
            .map(|i| {
                state ^= state << 13;
                state ^= state >> 17;
                state ^= state << 5;
                (((i / 3) % w / 10 % 2) as u8 * 90).saturating_add((state & 63) as u8)
            })
            .collect();
        let mut out = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 90).encode(&rgb, w, h, image::ExtendedColorType::Rgb8).unwrap();
        out
    }

    #[test]
    fn strict_jpeg_decoding_reports_what_the_lenient_decoder_conceals() {
        let good = test_jpeg();
        let (w, h, rgb) = decode_jpeg_strict(&good).expect("a clean JPEG decodes");
        assert_eq!((w, h, rgb.len()), (160, 90, 160 * 90 * 3));
        // 200 scrambles of 64 bytes in the entropy-coded data, at varying offsets (the same
        // scrambles tests/jpeg_check.rs writes for the OpenCV cross-check).
        let (mut caught, mut checker_caught, mut zune_caught, mut lenient_ok) = (0, 0, 0, 0);
        let mut state = 0x1234_5678u32;
        for k in 0..200 {
            let mut bad = good.clone();
            let start = good.len() / 4 + (k * 37) % (good.len() / 2);
            for b in &mut bad[start..(start + 64).min(good.len() - 2)] {
                state ^= state << 13;
                state ^= state >> 17;
                state ^= state << 5;
                *b ^= (state & 0xff) as u8 | 1;
            }
            caught += usize::from(decode_jpeg_strict(&bad).is_err());
            checker_caught += usize::from(super::super::jpeg_check::check_jpeg(&bad).is_err());
            zune_caught += usize::from(zune_strict_only(&bad).is_err());
            lenient_ok += usize::from(image::load_from_memory(&bad).is_ok());
        }
        eprintln!(
            "scrambled JPEGs: decode_jpeg_strict reports {caught}/200 (entropy check {checker_caught}, zune-jpeg strict alone \
             {zune_caught}), the image crate's default decode accepts {lenient_ok}/200"
        );
        // Measured 17 Dec 2026: zune-jpeg strict alone 35/200, the lenient decode accepts 198/200.
        // With the entropy check (issue 17 item 6): 200/200, as OpenCV (libjpeg-turbo) reports
        // 200/200 (tests/jpeg_check.rs runs tools/check_jpeg_corruption.py on these files).
        assert!(lenient_ok >= 150, "the lenient decoder is expected to conceal most: {lenient_ok}/200");
        assert!(zune_caught < 100, "zune-jpeg strict alone was measured at 35/200: {zune_caught}");
        assert!(caught >= SCRAMBLE_FLOOR, "decode_jpeg_strict must report (nearly) every scramble: {caught}/200");
        assert!(checker_caught >= SCRAMBLE_FLOOR, "the entropy check alone: {checker_caught}/200");
        // Truncation is reported too, by both.
        assert!(decode_jpeg_strict(&good[..good.len() / 2]).is_err());
        assert!(super::super::jpeg_check::check_jpeg(&good[..good.len() / 2]).is_err());
        assert!(zune_strict_only(&good[..good.len() / 2]).is_err());
    }

    /// Scrambles of the 200 that decode_jpeg_strict must report (measured 200; the margin is for
    /// a change of the `image` crate's encoder output).
    const SCRAMBLE_FLOOR: usize = 195;

    /// zune-jpeg's strict decode without the entropy check, for the comparison.
    fn zune_strict_only(data: &[u8]) -> std::result::Result<(), String> {
        use zune_core::bytestream::ZCursor;
        use zune_core::options::DecoderOptions;
        let mut dec = zune_jpeg::JpegDecoder::new_with_options(ZCursor::new(data), DecoderOptions::default().set_strict_mode(true));
        dec.decode().map(|_| ()).map_err(|e| format!("{e:?}"))
    }
}
