//! Frames far below the training size run as in PyTorch: the released weights on pairs of
//! 47 x 127 (both odd), 5 x 9 (a batch of two) and 1 x 1, against the fused
//! poses PyTorch 2.15 gives for the same inputs (`../shared/peers/torch_ulvio.py`, eval mode,
//! the script in the test's comment below), through both forward paths.

use tensor::{Shape, Tensor};
use vio_model::infer::Session;
use vio_model::{ForwardOpts, UlVio};

// import sys, torch; sys.path.insert(0, "../shared/peers")
// from torch_ulvio import ULVIO, load_weights
// m = ULVIO().eval(); load_weights(m, "../shared/weights/ulvio_v1.safetensors")
// pair = torch.tensor([((i * 7919) % 1000) / 1000.0 - 0.5 for i in range(n*6*h*w)]).reshape(n, 6, h, w)
// imu = torch.tensor([((j * 31) % 97) / 97.0 - 0.5 for j in range(n * 66)]).reshape(n, 11, 6)
// print(m(pair, imu)[0])
/// `(N, H, W)` of a pair batch and PyTorch's fused poses for it, `N x 6`.
type Case = ((usize, usize, usize), &'static [f32]);

// PyTorch's printed digits, kept as printed.
#[allow(clippy::excessive_precision)]
#[rustfmt::skip]
const TORCH: [Case; 3] = [
    ((1, 47, 127), &[6.8994509e-03, 3.4196102e-03, -2.0933766e-02, -2.6396494e-02, -2.7769713e-02, 9.0900528e-01]),
    ((2, 5, 9), &[3.1757690e-03, 9.7467368e-03, -2.0041067e-02, -1.8037405e-02, -2.2845758e-02, 9.9602425e-01,
                  5.9031816e-03, 9.4038686e-03, -9.7213872e-03, 8.3145685e-04, -2.1142285e-02, 1.0132655e+00]),
    ((1, 1, 1), &[3.1241030e-03, 9.8596951e-03, -2.0023689e-02, -1.7995298e-02, -2.2977903e-02, 1.0026412e+00]),
];

#[test]
fn small_frames_match_pytorch() {
    let Some(w) = test_support::shared("weights/ulvio_v1.safetensors") else {
        return;
    };
    let mut m = UlVio::load(&w).unwrap();
    let mut s = Session::new();
    for ((n, h, wd), want) in TORCH {
        let pair: Vec<f32> = (0..n * 6 * h * wd)
            .map(|i| ((i * 7919) % 1000) as f32 / 1000.0 - 0.5)
            .collect();
        let imu: Vec<f32> = (0..n * 66)
            .map(|j| ((j * 31) % 97) as f32 / 97.0 - 0.5)
            .collect();
        let shape = Shape::from([n, 6, h, wd]);
        let session = s.run(&m, &pair, shape, &imu).unwrap().fused.to_vec();
        m.graph.reset();
        let pv = m
            .graph
            .input(&Tensor::from_vec(shape, pair).unwrap(), false)
            .unwrap();
        let iv = m
            .graph
            .input(&Tensor::from_vec([n, 11, 6], imu).unwrap(), false)
            .unwrap();
        let out = m.forward(pv, iv, ForwardOpts::eval()).unwrap();
        let tape = m.graph.value(out.pose_fused).data().to_vec();
        for (path, got) in [("session", &session), ("tape", &tape)] {
            assert_eq!(got.len(), want.len());
            let d = got
                .iter()
                .zip(want)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f32::max);
            assert!(
                d < 1e-4,
                "{n}x6x{h}x{wd} {path}: {got:?} vs PyTorch {want:?} (by {d})"
            );
        }
    }
}
