#![cfg(feature = "rtl")]
use harrier_rtl::*;
use harrier_sim::{model, Config};

#[test]
fn square() {
    let (w, h) = (64u32, 48u32);
    let mut pixels = vec![10u8; (w * h) as usize];
    for y in 20..40 {
        for x in 20..44 {
            pixels[y * w as usize + x] = 200;
        }
    }
    let cfg = Config::new(w, h);
    let mut core = RtlCore::new().unwrap();
    core.configure(&cfg).unwrap();
    core.capture_taps(w, h);
    let run = core.run_stream(&pixels, &Stall::NONE).unwrap();
    let t = core.take_taps().unwrap();
    let st = model::stages(&pixels, &cfg);
    let (w, h) = (w as usize, h as usize);
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if (3..w - 3).contains(&x)
                && (3..h - 3).contains(&y)
                && (t.ix[i] != st.ix[i] || t.iy[i] != st.iy[i])
            {
                eprintln!(
                    "I mismatch at {x},{y}: rtl {} {} model {} {}",
                    t.ix[i], t.iy[i], st.ix[i], st.iy[i]
                );
            }
            if (5..w - 5).contains(&x)
                && (5..h - 5).contains(&y)
                && (t.sxx[i] != st.sxx[i] || t.sxy[i] != st.sxy[i] || t.score[i] != st.score[i])
            {
                eprintln!(
                    "S mismatch at {x},{y}: rtl {} {} {} model {} {} {}",
                    t.sxx[i], t.sxy[i], t.score[i], st.sxx[i], st.sxy[i], st.score[i]
                );
            }
        }
    }
    let m = model::run_stream(&pixels, &cfg, 0);
    eprintln!("rtl   {:?}", harrier_sim::decode_frame(&run.bytes));
    eprintln!("model {:?}", m);
    eprintln!("measured {}", run.measured_cycles);
    assert!(same_except_cycles(&run.bytes, &m.bytes()));
}
