//! The data pipeline that feeds training and adaptation: render a synthetic street frame,
//! corrupt it, resize and normalise it into the network's input, pair by pair in order (each
//! frame is rendered once and serves two pairs). Reports frame pairs a second at 256 x 512 on
//! 2 threads (`ULVIO_THREADS` to change). `cargo bench -p ulvio-benches --bench data`.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use datasets::corrupt::{Corruption, Kind};
use datasets::kitti::KittiSource;
use datasets::schedule::{Schedule, ScheduledFrames};
use datasets::synth::{rendered_sequence, DriveSpec, SynthOptions, World};
use tensor::Threads;
use vio_model::train::DataSource;

fn source(kind: Option<Kind>) -> KittiSource {
    let opts = SynthOptions::new(World::Street, DriveSpec::Procedural(1), "unused");
    let (seq, frames) = rendered_sequence(&opts).unwrap();
    let schedule = match kind {
        Some(k) => Schedule::Stationary(Corruption::new(k, 3, 7, false).unwrap()),
        None => Schedule::Clean,
    };
    let times = seq.times().map(|t| t.to_vec()).unwrap_or_default();
    let frames = Box::new(ScheduledFrames {
        inner: frames,
        schedule,
        times,
    });
    KittiSource::new(vec![(seq, frames)], 256, 512).unwrap()
}

fn bench(c: &mut Criterion) {
    let threads = benches::bench_threads();
    let pool = Threads::new(threads).unwrap();
    let (mut pair, mut imu, mut target) = (vec![0.0; 6 * 256 * 512], vec![0.0; 66], vec![0.0; 6]);
    let mut g = c.benchmark_group("data_pipeline_256x512");
    g.throughput(Throughput::Elements(1)).sample_size(20);
    for kind in [
        None,
        Some(Kind::GaussianBlur),
        Some(Kind::Rain),
        Some(Kind::Snow),
    ] {
        let mut src = source(kind);
        let n = src.len();
        let mut i = 0;
        let name = kind.map_or("clean".to_string(), |k| k.to_string());
        g.bench_function(format!("{name}_{threads}t"), |b| {
            b.iter(|| {
                pool.install(|| src.fill(i % n, &mut pair, &mut imu, &mut target).unwrap());
                i += 1;
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
