//! World v2 end to end: realistic labels, world.json through its type, v1 still selectable.

use ksi_core::Session;
use ksi_sim::{Month, SimConfig, WorldDescription};

fn quick(months: Vec<Month>, frames: usize) -> SimConfig {
    SimConfig { months, max_frames: frames, world_version: 2, ..SimConfig::quick() }
}

#[test]
fn realistic_labels_are_simplified_jittered_polygons() {
    let (a, b) = (tempfile::tempdir().expect("a"), tempfile::tempdir().expect("b"));
    let exact = SimConfig { seed: 11, ..quick(vec![Month::March], 2) };
    ksi_sim::write_world(&exact, a.path(), false).expect("exact");
    ksi_sim::write_world(&SimConfig { realistic_labels: true, ..exact.clone() }, b.path(), false).expect("human");
    let (sa, sb) = (Session::open(a.path().join("march")).expect("a"), Session::open(b.path().join("march")).expect("b"));
    sb.validate_files().expect("valid session with realistic labels");
    let (mut ious, mut dropped) = (Vec::new(), 0usize);
    for i in 0..sa.len() {
        let (ea, eb) = (sa.read_annotations(i).expect("a").expect("a"), sb.read_annotations(i).expect("b").expect("b"));
        // Same pixels: only the labels differ.
        assert_eq!(sa.read_image(i).expect("img a").as_raw(), sb.read_image(i).expect("img b").as_raw());
        for inst in &ea.instances {
            let Some(h) = eb.instances.iter().find(|x| x.track_id == inst.track_id) else {
                dropped += 1;
                assert!(inst.area.expect("area") < 200, "a {} px instance lost its label", inst.area.unwrap_or(0));
                continue;
            };
            assert!(!h.polygons.is_empty() && h.class == inst.class);
            let (m1, m2) = (inst.mask(ea.width, ea.height).expect("m1"), h.mask(eb.width, eb.height).expect("m2"));
            ious.push(m1.iou(&m2).expect("iou"));
        }
    }
    ious.sort_by(|x, y| x.total_cmp(y));
    let median = ious[ious.len() / 2];
    eprintln!("realistic labels: {} instances, median IoU {median:.3}, {dropped} tiny ones dropped", ious.len());
    assert!(ious.len() >= 10, "{} instances", ious.len());
    assert!(median > 0.4 && median < 0.99, "median IoU against the exact masks {median}");
}

#[test]
fn world_json_reads_back_through_its_type_and_v1_differs_from_v2() {
    let (a, b) = (tempfile::tempdir().expect("a"), tempfile::tempdir().expect("b"));
    let v2 = SimConfig { seed: 23, ..quick(vec![Month::June], 1) };
    let v1 = SimConfig { world_version: 1, ..v2.clone() };
    ksi_sim::write_world(&v2, a.path(), false).expect("v2");
    ksi_sim::write_world(&v1, b.path(), false).expect("v1");
    let (da, db) = (
        WorldDescription::read(&a.path().join("world.json")).expect("a"),
        WorldDescription::read(&b.path().join("world.json")).expect("b"),
    );
    assert_eq!(da.config, v2);
    assert_eq!(db.config.world_version, 1);
    // v2 posts carry their kind, v1 posts do not.
    assert!(da.objects.iter().any(|o| o.kind.is_some()) && db.objects.iter().all(|o| o.kind.is_none()));
    let img = |d: &std::path::Path| std::fs::read(d.join("june/images/000000.png")).expect("png");
    assert_ne!(img(a.path()), img(b.path()), "world_version selects the look");
}
