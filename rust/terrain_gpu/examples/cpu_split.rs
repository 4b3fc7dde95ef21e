use std::path::PathBuf;
use std::time::Instant;
use terrain_features::backbone::{default_weights, Backbone, EfficientNetFeatures};
use terrain_features::efficientnet::EfficientNetLite0;
use terrain_learn::classify::{classify, Abstain};
use terrain_learn::model::{default_classes, Model};
use terrain_learn::samples::Samples;
fn main() {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/rgbd_floor");
    let f = "frame_20121214T142255.814212";
    let img = image::open(dir.join(format!("{f}.png"))).unwrap().to_rgb8();
    let (w, h) = (img.width() as usize, img.height() as usize);
    let px = img.into_raw();
    let bb = EfficientNetFeatures::load(&default_weights()).unwrap();
    let strokes = image::open(dir.join(format!("{f}_strokes.png"))).unwrap().to_luma8().into_raw();
    let mut samples = Samples::default();
    samples.add_frame(&bb.features(&px, w, h), &strokes, w, usize::MAX);
    let model = Model::fit(&bb, &samples, default_classes(), None).unwrap();
    pool.install(|| {
        for _ in 0..6 {
            let x = EfficientNetLite0::input(&px, w, h);
            let net = bb.net();
            let t = Instant::now();
            let mut y = net.stem().forward(&x);
            terrain_features::ops::relu6(&mut y);
            let mut line = format!("stem {:.1}", t.elapsed().as_secs_f64() * 1e3);
            for i in 0..8 {
                let b = net.block(i);
                let t = Instant::now();
                let mut hh = match &b.expand { Some(e) => { let mut h = e.forward(&y); terrain_features::ops::relu6(&mut h); h } None => y.clone() };
                let te = t.elapsed().as_secs_f64() * 1e3;
                hh = b.depthwise.forward(&hh);
                terrain_features::ops::relu6(&mut hh);
                let td = t.elapsed().as_secs_f64() * 1e3 - te;
                let mut p = b.project.forward(&hh);
                if b.skip { p.data.iter_mut().zip(&y.data).for_each(|(o, i)| *o += i); }
                let tp = t.elapsed().as_secs_f64() * 1e3 - te - td;
                y = p;
                line += &format!(" | b{i} e{te:.1} d{td:.1} p{tp:.1}");
            }
            println!("{line}");
            let t = Instant::now();
            let fg = bb.features(&px, w, h);
            let tf = t.elapsed().as_secs_f64() * 1e3;
            let t = Instant::now();
            let _ = classify(&model, &fg, w, h, Abstain::default());
            let tc = t.elapsed().as_secs_f64() * 1e3;
            let t = Instant::now();
            let _ = model.novelty.score_all(&model.head, &fg.data, fg.dim);
            println!("features {tf:.1} ms, classify {tc:.1} ms, novelty {:.1} ms ({} prototypes)", t.elapsed().as_secs_f64() * 1e3, model.novelty.prototypes.len());
        }
    });
}
