//! SPEC.md §7: the model keeps >= 99% of the float reference's corners both ways, and the
//! matched sub-pixel positions stay within 0.05 px, on every shared image.

use harrier_sim::{agreement, Config};

#[test]
fn model_tracks_float_on_every_shared_image() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/images");
    let mut n = 0;
    for entry in std::fs::read_dir(dir).expect("shared images") {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "png") {
            continue;
        }
        let img = image::open(&path).unwrap().to_luma8();
        let (w, h) = img.dimensions();
        let a = agreement::measure(img.as_raw(), &Config::new(w, h));
        let name = path.display();
        assert!(a.fixed > 0, "{name}: no corners at the default threshold");
        assert!(a.both_ways() >= 0.99, "{name}: agreement {a:?}");
        assert!(a.max_subpixel_error <= 0.05, "{name}: sub-pixel {a:?}");
        n += 1;
    }
    assert!(n >= 20, "expected the shared images, found {n}");
}
