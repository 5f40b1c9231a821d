//! Where a data-pipeline pair's time goes: rendering a street frame, each corruption (severity
//! 3, u8 in and out) and the conversion to the network's input, median ms of each over the
//! same frames, on 2 threads at 256 x 512 (`ULVIO_THREADS` to change).
//! `cargo run --release -p ulvio-benches --example data_phases`.

use datasets::corrupt::{Corruption, Kind};
use datasets::resize::to_network_input;
use datasets::synth::{rendered_sequence, DriveSpec, SynthOptions, World};
use std::time::Instant;
use tensor::Threads;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let threads = benches::bench_threads();
    let pool = Threads::new(threads).unwrap();
    let opts = SynthOptions::new(World::Street, DriveSpec::Procedural(1), "unused");
    let (_, mut frames) = rendered_sequence(&opts).unwrap();
    let kinds = [Kind::GaussianBlur, Kind::Rain, Kind::Snow];
    let (mut render, mut input) = (vec![], vec![]);
    let mut corrupt = vec![vec![]; kinds.len()];
    let mut out = vec![0.0f32; 3 * 256 * 512];
    pool.install(|| {
        for f in 0..200 {
            let t = Instant::now();
            let img = frames.frame(f).unwrap();
            render.push(t.elapsed().as_secs_f64() * 1e3);
            for (k, times) in kinds.iter().zip(&mut corrupt) {
                let c = Corruption::new(*k, 3, 7, false).unwrap();
                let t = Instant::now();
                std::hint::black_box(c.apply(&img, f as u64).unwrap());
                times.push(t.elapsed().as_secs_f64() * 1e3);
            }
            let t = Instant::now();
            to_network_input(&img, &mut out).unwrap();
            input.push(t.elapsed().as_secs_f64() * 1e3);
        }
    });
    println!("{threads} threads, 256 x 512, median ms over 200 frames");
    println!("render          {:.3}", median(render));
    for (k, t) in kinds.iter().zip(corrupt) {
        println!("{:<15} {:.3}", k.to_string(), median(t));
    }
    println!("network input   {:.3}", median(input));
}
