//! Issue 18 item 11: a session of mixed image sizes (a plain image folder) loads, edits and
//! saves each frame at its own size.

use std::time::Instant;

use ksi_annotate_core::{Autosave, AutosavePaths, Doc, recover};
use ksi_core::annotation::ImageStatus;
use ksi_core::mask::Polygon;
use ksi_core::session::{Frame, SessionMeta, SessionSource};
use ksi_core::{Camera, Class, ImageAnnotations, Session};

#[test]
fn frames_of_their_own_size_load_edit_and_save_at_that_size() {
    let tmp = tempfile::tempdir().expect("tmp");
    let root = tmp.path().join("s");
    for (name, w, h) in [("a", 32u32, 24u32), ("b", 20, 10)] {
        ksi_core::image_io::write_rgb(&root.join(format!("images/{name}.png")), w, h, &vec![128; (w * h * 3) as usize], 90).expect("png");
    }
    let src = SessionSource { kind: "images".into(), uri: None, generator: None, seed: None, description: None };
    let mut meta = SessionMeta::new("s", Camera::pinhole(32, 24, 32.0, 32.0, 16.0, 12.0), src);
    meta.push_frame_sized(Frame { timestamp: 0.0, image: "images/a.png".into(), depth: None }, 32, 24);
    meta.push_frame_sized(Frame { timestamp: 1.0, image: "images/b.png".into(), depth: None }, 20, 10);
    let s = Session::create(&root, meta).expect("create");
    let s = Session::open(s.root()).expect("reopen");
    assert_eq!(s.frame_size(1), (20, 10));
    assert_eq!(s.read_image(1).expect("image").dimensions(), (20, 10));

    // Status change on a frame without a file creates one of the frame's size.
    ksi_annotate_core::nav::set_frame_status(&s, 1, ImageStatus::Annotated).expect("status");
    let loaded = recover(&s, 1).expect("the frame's file is recovered (it is not the camera's size)");
    assert_eq!((loaded.width, loaded.height), (20, 10));

    let mut doc = Doc::new(loaded);
    let square = Polygon { outer: vec![[2.0, 2.0], [12.0, 2.0], [12.0, 8.0], [2.0, 8.0]], holes: vec![] };
    doc.add_polygon_instance(Class::Trunk, vec![square]).expect("polygon");
    let mut auto = Autosave::new(AutosavePaths::for_frame(&s, 1));
    auto.edit(Instant::now());
    auto.flush(Instant::now(), doc.annotations()).expect("save");
    let a = s.read_annotations(1).expect("read").expect("file");
    assert_eq!(a.instances.len(), 1);
    assert_eq!(a.instances[0].mask(20, 10).expect("mask").area(), 60);

    // A journal of the camera's size for this frame is stale and not taken.
    let stale = ImageAnnotations::new("images/b.png", 32, 24);
    std::fs::write(AutosavePaths::for_frame(&s, 1).journal, serde_json::to_vec(&stale).expect("json")).expect("journal");
    assert_eq!(recover(&s, 1).map(|a| a.width), Some(20));
}
