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

/// The weights the benches time, as a checkpoint: the file `ULVIO_WEIGHTS` names, else the
/// embedded default weights (trained, as users run them; printed either way).
pub fn bench_checkpoint() -> vio_model::weights::Checkpoint {
    use vio_model::embedded::{EMBEDDED_NAME, EMBEDDED_WEIGHTS};
    match std::env::var_os("ULVIO_WEIGHTS") {
        Some(p) => {
            let p = std::path::PathBuf::from(p);
            println!("weights: {}", p.display());
            vio_model::weights::read_checkpoint(&p).expect("readable ULVIO_WEIGHTS")
        }
        None => {
            println!("weights: {EMBEDDED_NAME}");
            let at = std::path::Path::new(EMBEDDED_NAME);
            vio_model::weights::parse_safetensors(EMBEDDED_WEIGHTS, at).expect("embedded weights")
        }
    }
}

/// The model the benches time, from [`bench_checkpoint`], with an inertial decoder when asked
/// (freshly initialised if the file has none) and without one otherwise.
pub fn bench_model(inertial_decoder: bool) -> vio_model::UlVio {
    use vio_model::InertialDecoderPolicy as P;
    let policy = if inertial_decoder {
        P::Fresh(0)
    } else {
        P::Absent
    };
    let mut ck = bench_checkpoint();
    if !inertial_decoder {
        ck.tensors
            .retain(|(n, _)| !n.starts_with("inertial_decoder."));
    }
    vio_model::UlVio::from_checkpoint(&ck, policy)
        .expect("UL-VIO weights")
        .0
}

/// `n` samples of a rendered street drive (procedural seed 1) at `h x w`.
pub fn street_samples(h: usize, w: usize, n: usize) -> vio_model::train::InMemorySource {
    use datasets::synth::{street_samples, DriveSpec};
    street_samples(DriveSpec::Procedural(1), None, (h, w), n).expect("the street world renders")
}
