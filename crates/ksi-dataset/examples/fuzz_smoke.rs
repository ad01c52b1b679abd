//! Stable-Rust stand-in for the cargo-fuzz targets in `fuzz/` (which need a nightly toolchain
//! for libFuzzer's sanitizer flags): feeds seeded random and mutated inputs (mutations of valid
//! samples, splices, random bytes) to the same entry points and reports executions and panics.
//!
//! `cargo run --release -p ksi-dataset --example fuzz_smoke -- [ITERS_PER_TARGET] [SECONDS_PER_TARGET] [SEED]`
//! (defaults 200000, 120, 1). With `FUZZ_SMOKE_TRACE=1` each input is first written to
//! `fuzz-smoke-current-<target>.bin`, so a hang or abort leaves its input behind. Each target stops at whichever limit comes first. A panicking
//! input is written to `fuzz-smoke-crash-<target>-<n>.bin` in the current folder.

use std::collections::BTreeMap;
use std::panic::{self, AssertUnwindSafe};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use ksi_record::ros;

static LAST_PANIC: Mutex<Option<String>> = Mutex::new(None);

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        if n == 0 { 0 } else { (self.next() % n as u64) as usize }
    }
}

const INTERESTING: &[&[u8]] = &[
    b"0",
    b"-1",
    b"1e309",
    b"NaN",
    b"4294967296",
    b"18446744073709551616",
    b"-0",
    b"1.5",
    b"[",
    b"]",
    b"{",
    b"}",
    b",",
    b":",
    b"\"",
    b"null",
    b"[]",
    b"[[]]",
    b"\n",
    b" ",
    b"#",
    b"'",
    b"- ",
    b"\xff\xff\xff\xff",
    b"\x00\x00\x00\x00",
    b"\xff\xff\xff\x7f",
    b"\x00\x00\x00\x80",
    b"\x01\x00\x00\x00",
];

fn mutate(rng: &mut Rng, seeds: &[Vec<u8>]) -> Vec<u8> {
    if rng.below(20) == 0 {
        let n = rng.below(256);
        return (0..n).map(|_| rng.next() as u8).collect();
    }
    let mut v = seeds[rng.below(seeds.len())].clone();
    for _ in 0..1 + rng.below(6) {
        let len = v.len();
        match rng.below(9) {
            0 if len > 0 => {
                let i = rng.below(len);
                v[i] ^= 1 << rng.below(8);
            }
            1 if len > 0 => {
                let i = rng.below(len);
                v[i] = rng.next() as u8;
            }
            2 => {
                let i = rng.below(len + 1);
                let ins = INTERESTING[rng.below(INTERESTING.len())];
                v.splice(i..i, ins.iter().copied());
            }
            3 if len > 0 => {
                let i = rng.below(len);
                let n = 1 + rng.below((len - i).min(16));
                v.drain(i..i + n);
            }
            4 => v.truncate(rng.below(len + 1)),
            5 if len > 0 => {
                // Duplicate a chunk.
                let i = rng.below(len);
                let n = 1 + rng.below((len - i).min(64));
                let chunk: Vec<u8> = v[i..i + n].to_vec();
                let at = rng.below(v.len() + 1);
                v.splice(at..at, chunk);
            }
            6 => {
                // Splice with another seed.
                let o = &seeds[rng.below(seeds.len())];
                let (a, b) = (rng.below(len + 1), rng.below(o.len() + 1));
                v.truncate(a);
                v.extend_from_slice(&o[b..]);
            }
            7 if len >= 4 => {
                // Overwrite a little-endian u32 with an extreme value (lengths in binary formats).
                let i = rng.below(len - 3);
                let x: u32 = [0, 1, 0x7fff_ffff, 0xffff_ffff, 0x8000_0000, rng.next() as u32 % 4096][rng.below(6)];
                v[i..i + 4].copy_from_slice(&x.to_le_bytes());
            }
            _ if len > 0 => {
                // Replace a digit run with an interesting number.
                let i = rng.below(len);
                if v[i].is_ascii_digit() {
                    let mut j = i;
                    while j < v.len() && v[j].is_ascii_digit() {
                        j += 1;
                    }
                    let ins = INTERESTING[rng.below(7)];
                    v.splice(i..j, ins.iter().copied());
                }
            }
            _ => {}
        }
    }
    v
}

fn coco_seeds() -> Vec<Vec<u8>> {
    let mask = ksi_core::Mask::from_rle_counts(&[3, 4, 5, 2, 10], 4, 6).expect("mask");
    let rle = mask.to_rle();
    let ds = format!(
        r#"{{"info":{{}},"licenses":[],"images":[{{"id":1,"file_name":"a.png","width":4,"height":6}},{{"id":2,"file_name":"b.png","width":32,"height":24}}],
"annotations":[{{"id":1,"image_id":1,"category_id":5,"segmentation":{{"size":[6,4],"counts":"{}"}},"area":11,"bbox":[0,0,4,6],"iscrowd":0,"track_id":3}},
{{"id":2,"image_id":2,"category_id":1,"segmentation":[[1.5,2,20,2.5,20,18,1,17]],"area":300,"bbox":[1,2,19,16],"iscrowd":0}},
{{"id":3,"image_id":1,"category_id":2,"segmentation":{{"size":[6,4],"counts":[3,4,5,2,10]}},"area":6,"iscrowd":1}}],
"categories":[{{"id":1,"name":"building"}},{{"id":2,"name":"pipe"}},{{"id":5,"name":"trunk","supercategory":"plant"}}]}}"#,
        rle.counts.replace('\\', "\\\\").replace('"', "\\\"")
    );
    let seg_rle = format!("\x08\x06{{\"size\":[6,4],\"counts\":\"{}\"}}", rle.counts.replace('\\', "\\\\").replace('"', "\\\""));
    vec![
        ds.into_bytes(),
        seg_rle.into_bytes(),
        b"\x20\x18[[1,1,30,1,30,20,1,20],[2,2,5,2,5,5]]".to_vec(),
        b"\x04\x06{\"size\":[6,4],\"counts\":[0,24]}".to_vec(),
        b"\x04\x06{\"size\":[6,4],\"counts\":\"0`0\"}".to_vec(),
    ]
}

fn yolo_seeds() -> Vec<Vec<u8>> {
    vec![
        b"\x05 0.1 0.1 0.9 0.1 0.9 0.9 0.1 0.9\n3 0.5 0.5 0.6 0.5 0.6 0.7\n".to_vec(),
        b"# KSI\npath: /tmp/ds\ntrain: images/train\nval: images/val\ntest: images/test\nnc: 6\nnames:\n  0: building\n  1: pipe\n  2: pole\n  3: robot\n  4: trunk\n  5: vehicle\n".to_vec(),
        b"path: 'a b'\ntrain: images/train\nnames: [building, pipe, 'pole', \"robot\"]\n".to_vec(),
        b"names: {0: building, 1: trunk}\nval: ~\n".to_vec(),
        b"names:\n  - building\n  - trunk # comment\ntest: null\n".to_vec(),
        b"5 0 0 1 0 1 1 0 1 0.5 0.5\n0 0.000001 0.999999 0.5 0.5 0.25 0.75\n".to_vec(),
    ]
}

fn ros1_string(v: &mut Vec<u8>, s: &str) {
    v.extend_from_slice(&(s.len() as u32).to_le_bytes());
    v.extend_from_slice(s.as_bytes());
}

fn ros_seeds() -> Vec<Vec<u8>> {
    let header = ros::Header { stamp: ros::Time { sec: 5, nanosec: 7 }, frame_id: "camera".into() };
    let img = ros::Image {
        header: header.clone(),
        height: 2,
        width: 3,
        encoding: "rgb8".into(),
        is_bigendian: 0,
        step: 9,
        data: (0..18).collect(),
    };
    let comp = ros::CompressedImage { header: header.clone(), format: "png".into(), data: vec![0x89, b'P', b'N', b'G'] };
    let mut seeds = vec![
        ros::encode(&img).expect("cdr"),
        ros::encode(&comp).expect("cdr"),
        ros::encode(&ros::CameraInfo { header: header.clone(), ..Default::default() }).expect("cdr"),
        ros::encode(&ros::Odometry { header: header.clone(), ..Default::default() }).expect("cdr"),
        ros::encode(&ros::NavSatFix { header: header.clone(), ..Default::default() }).expect("cdr"),
        ros::encode(&ros::TfMessage::default()).expect("cdr"),
    ];
    // ROS 1 Image by hand: header (seq, sec, nsec, frame_id), height, width, encoding, is_bigendian, step, data.
    let mut r1 = Vec::new();
    for x in [1u32, 5, 7] {
        r1.extend_from_slice(&x.to_le_bytes());
    }
    ros1_string(&mut r1, "camera");
    r1.extend_from_slice(&2u32.to_le_bytes());
    r1.extend_from_slice(&3u32.to_le_bytes());
    ros1_string(&mut r1, "rgb8");
    r1.push(0);
    r1.extend_from_slice(&9u32.to_le_bytes());
    r1.extend_from_slice(&18u32.to_le_bytes());
    r1.extend((0..18u8).collect::<Vec<_>>());
    seeds.push(r1);
    seeds
}

fn ros_target(data: &[u8]) {
    // FUZZ_SMOKE_NO_CDR=1: only the ROS 1 decoders (ksi_record::ros::decode, via the `cdr`
    // crate, allocates a declared string/sequence length up front: a 4-byte length of ~4e9 makes
    // it allocate and zero gigabytes, which stalls the loop; reported, not fixed here).
    if std::env::var_os("FUZZ_SMOKE_NO_CDR").is_none() {
        let _ = ros::decode::<ros::Image>(data);
        let _ = ros::decode::<ros::CompressedImage>(data);
        let _ = ros::decode::<ros::CameraInfo>(data);
        let _ = ros::decode::<ros::Odometry>(data);
        let _ = ros::decode::<ros::NavSatFix>(data);
        let _ = ros::decode::<ros::TfMessage>(data);
    }
    let _ = ksi_record::ros1::decode::<ros::Image>(data);
    let _ = ksi_record::ros1::decode::<ros::CompressedImage>(data);
    let _ = ksi_record::ros1::decode::<ros::CameraInfo>(data);
    let _ = ksi_record::ros1::decode::<ros::Odometry>(data);
    let _ = ksi_record::ros1::decode::<ros::NavSatFix>(data);
    let _ = ksi_record::ros1::decode::<ros::TfMessage>(data);
}

fn run(name: &str, f: fn(&[u8]), seeds: &[Vec<u8>], iters: u64, secs: u64, seed: u64) -> bool {
    // FUZZ_SMOKE_ONLY=<target>: run just that target.
    if std::env::var("FUZZ_SMOKE_ONLY").is_ok_and(|o| o != name) {
        return true;
    }
    let mut rng = Rng(seed ^ (name.len() as u64 * 0x1234_5678));
    let start = Instant::now();
    let budget = Duration::from_secs(secs);
    let (mut execs, mut panics) = (0u64, 0u64);
    let mut sites: BTreeMap<String, u64> = BTreeMap::new();
    // FUZZ_SMOKE_TRACE=1: write each input before running it, to catch hangs and aborts.
    let trace = std::env::var_os("FUZZ_SMOKE_TRACE").is_some();
    // Seeds first, then mutations.
    while execs < iters {
        let input = if (execs as usize) < seeds.len() { seeds[execs as usize].clone() } else { mutate(&mut rng, seeds) };
        execs += 1;
        if trace {
            let _ = std::fs::write(format!("fuzz-smoke-current-{name}.bin"), &input);
        }
        if panic::catch_unwind(AssertUnwindSafe(|| f(&input))).is_err() {
            panics += 1;
            let site = LAST_PANIC.lock().map(|g| g.clone().unwrap_or_default()).unwrap_or_default();
            let known = sites.len();
            let n = sites.entry(site.clone()).or_default();
            if *n == 0 {
                let file = format!("fuzz-smoke-crash-{name}-{}.bin", known + 1);
                let _ = std::fs::write(&file, &input);
                eprintln!("  PANIC in {name}: {site}\n    input ({} bytes) saved to {file}", input.len());
            }
            *n += 1;
        }
        if execs % 1024 == 0 && start.elapsed() > budget {
            break;
        }
    }
    let t = start.elapsed().as_secs_f64();
    println!(
        "{name:<12} {execs:>9} execs in {t:>6.1} s ({:>8.0}/s), {panics} panics at {} distinct sites",
        execs as f64 / t.max(1e-9),
        sites.len()
    );
    panics == 0
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let iters = args.first().and_then(|s| s.parse().ok()).unwrap_or(200_000u64);
    let secs = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(120u64);
    let seed = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1u64);
    panic::set_hook(Box::new(|info| {
        let loc = info.location().map(|l| format!("{}:{}", l.file(), l.line())).unwrap_or_default();
        let msg = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_default();
        if let Ok(mut g) = LAST_PANIC.lock() {
            *g = Some(format!("{loc}: {msg}"));
        }
    }));
    // FUZZ_SMOKE_REPLAY=<file>: run each ROS decoder on the file, naming it first (hang hunting).
    if let Some(f) = std::env::var_os("FUZZ_SMOKE_REPLAY") {
        let d = std::fs::read(f).expect("replay file");
        eprintln!("cdr Image");
        let _ = ros::decode::<ros::Image>(&d);
        eprintln!("cdr CompressedImage");
        let _ = ros::decode::<ros::CompressedImage>(&d);
        eprintln!("cdr CameraInfo");
        let _ = ros::decode::<ros::CameraInfo>(&d);
        eprintln!("cdr Odometry");
        let _ = ros::decode::<ros::Odometry>(&d);
        eprintln!("cdr NavSatFix");
        let _ = ros::decode::<ros::NavSatFix>(&d);
        eprintln!("cdr TfMessage");
        let _ = ros::decode::<ros::TfMessage>(&d);
        eprintln!("ros1 Image");
        let _ = ksi_record::ros1::decode::<ros::Image>(&d);
        eprintln!("ros1 CompressedImage");
        let _ = ksi_record::ros1::decode::<ros::CompressedImage>(&d);
        eprintln!("ros1 CameraInfo");
        let _ = ksi_record::ros1::decode::<ros::CameraInfo>(&d);
        eprintln!("ros1 Odometry");
        let _ = ksi_record::ros1::decode::<ros::Odometry>(&d);
        eprintln!("ros1 NavSatFix");
        let _ = ksi_record::ros1::decode::<ros::NavSatFix>(&d);
        eprintln!("ros1 TfMessage");
        let _ = ksi_record::ros1::decode::<ros::TfMessage>(&d);
        eprintln!("done");
        return;
    }
    let mut ok = true;
    ok &= run("coco_import", ksi_dataset::fuzzing::coco, &coco_seeds(), iters, secs, seed);
    ok &= run("yolo_labels", ksi_dataset::fuzzing::yolo, &yolo_seeds(), iters, secs, seed);
    ok &= run("ros_decode", ros_target, &ros_seeds(), iters, secs, seed);
    if !ok {
        std::process::exit(1);
    }
}
