//! The letterbox resize against OpenCV's `cv2.resize(INTER_LINEAR)` bit for bit (issue 18 item 7):
//! the fixture (tools/check_letterbox_resize.py) holds a hash of OpenCV's output for each input
//! size and test pattern; the inputs are regenerated here from the same integer formula. With
//! `KSI_RESIZE_DUMP=DIR` the outputs are also written as raw RGB for the script's `--compare`.

use ksi_onnx::yolo::resize_linear_u8;

fn pattern(w: usize, h: usize, kind: &str) -> Vec<u8> {
    let mut out = Vec::with_capacity(w * h * 3);
    for y in 0..h as u32 {
        for x in 0..w as u32 {
            for c in 0..3u32 {
                let v = if kind == "noise" {
                    let mut v = x.wrapping_mul(73_856_093) ^ y.wrapping_mul(19_349_663) ^ c.wrapping_mul(83_492_791);
                    v ^= v >> 13;
                    v = v.wrapping_mul(0x5BD1_E995);
                    v ^= v >> 15;
                    v & 0xFF
                } else {
                    (x * 3 + y * 2 + c * 50 + ((x / 37 + y / 37) % 2) * 90) % 256
                };
                out.push(v as u8);
            }
        }
    }
    out
}

fn fnv64(b: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &x in b {
        h = (h ^ x as u64).wrapping_mul(0x0100_0000_01b3);
    }
    h
}

#[test]
fn letterbox_resize_matches_opencv_at_any_scale() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/opencv_resize.json");
    let text = std::fs::read_to_string(path).expect("fixture");
    let v: serde_json::Value = serde_json::from_str(&text).expect("json");
    let dump = std::env::var_os("KSI_RESIZE_DUMP").map(std::path::PathBuf::from);
    let cases = v["cases"].as_array().expect("cases");
    assert!(cases.len() >= 6);
    let mut wrong = Vec::new();
    for c in cases {
        let n = |k: &str| c[k].as_u64().expect(k) as usize;
        let (w, h, dw, dh) = (n("w"), n("h"), n("dw"), n("dh"));
        let kind = c["pattern"].as_str().expect("pattern");
        let src = pattern(w, h, kind);
        let out = if (w, h) == (dw, dh) { src.clone() } else { resize_linear_u8(&src, w, h, dw, dh) };
        if let Some(d) = &dump {
            std::fs::create_dir_all(d).expect("dump dir");
            std::fs::write(d.join(format!("{w}x{h}-{dw}x{dh}-{kind}.rgb")), &out).expect("dump");
        }
        let row0: Vec<u8> = c["row0"].as_array().expect("row0").iter().map(|x| x.as_u64().expect("u8") as u8).collect();
        let got = format!("{:016x}", fnv64(&out));
        if got != c["fnv64"].as_str().expect("hash") || out[..row0.len()] != row0[..] {
            wrong.push(format!("{w}x{h} -> {dw}x{dh} {kind}: first values {:?} vs OpenCV {row0:?}", &out[..row0.len()]));
        }
    }
    assert!(wrong.is_empty(), "differs from OpenCV {}:\n{}", v["opencv"], wrong.join("\n"));
}
