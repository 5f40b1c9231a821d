//! What the criterion benches in `benches/` share.

use tensor::dropout::SplitMix64;
use tensor::{Shape, Tensor};

/// The bench thread count: `ULVIO_THREADS`, default 2 (the target machine's cores).
pub fn bench_threads() -> usize {
    std::env::var("ULVIO_THREADS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2)
}

/// A tensor of uniform values in [-0.5, 0.5).
pub fn rand_tensor(shape: &[usize], rng: &mut SplitMix64) -> Tensor {
    let s = Shape::new(shape).expect("bench shapes have at most 4 dimensions");
    Tensor::from_vec(s, (0..s.numel()).map(|_| rng.uniform() - 0.5).collect()).expect("sized")
}

/// The weights the benches time: `ULVIO_WEIGHTS`, else the released ones in `../shared`, else
/// none (a fresh initialisation; printed, since trained weights are what users run).
pub fn bench_weights() -> Option<std::path::PathBuf> {
    let p = std::env::var_os("ULVIO_WEIGHTS")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| {
            std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../../shared/weights/ulvio_v1.safetensors")
        });
    if p.exists() {
        println!("weights: {}", p.display());
        Some(p)
    } else {
        println!("weights: fresh initialisation ({} is absent)", p.display());
        None
    }
}

/// The model the benches time, from [`bench_weights`], with an inertial decoder when asked
/// (freshly initialised if the file has none).
pub fn bench_model(inertial_decoder: bool) -> vio_model::UlVio {
    use vio_model::InertialDecoderPolicy as P;
    let policy = if inertial_decoder {
        P::Fresh(0)
    } else {
        P::Absent
    };
    match bench_weights() {
        Some(p) => {
            let ck = vio_model::weights::read_checkpoint(&p).expect("readable weights");
            vio_model::UlVio::from_checkpoint(&ck, policy)
                .expect("UL-VIO weights")
                .0
        }
        None => vio_model::UlVio::new(0, inertial_decoder),
    }
}

/// `n` samples of a rendered street drive (procedural seed 1) at `h x w`.
pub fn street_samples(h: usize, w: usize, n: usize) -> vio_model::train::InMemorySource {
    use datasets::synth::{rendered_samples, DriveSpec, SynthOptions, World};
    let mut o = SynthOptions::new(World::Street, DriveSpec::Procedural(1), "unused");
    (o.height, o.width) = (Some(h), Some(w));
    rendered_samples(&o, n).expect("the street world renders")
}
