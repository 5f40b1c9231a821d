//! BatchNorm train and eval against values worked out by hand.

use tensor::batchnorm::{batch_norm_eval, batch_norm_train};
use tensor::{Shape, TensorError};

fn close(a: &[f32], b: &[f32]) {
    for (x, y) in a.iter().zip(b) {
        assert!((x - y).abs() < 1e-6, "{a:?} vs {b:?}");
    }
}

#[test]
fn train_mode_normalises_with_batch_stats_and_moves_running_stats() {
    // x [N=2, C=2, S=2]; channel 0 holds 1, 2 | 3, 4 and channel 1 holds 0, 0 | 0, 8.
    let x = [1.0, 2.0, 0.0, 0.0, 3.0, 4.0, 0.0, 8.0];
    let shape = Shape::from([2, 2, 2]);
    let (gamma, beta) = ([2.0, 1.0], [0.5, -1.0]);
    let (mut rm, mut rv) = ([0.0, 1.0], [1.0, 2.0]);
    let (mut mean, mut invstd) = ([0.0; 2], [0.0; 2]);
    let mut y = [0.0; 8];
    batch_norm_train(
        &x,
        shape,
        &gamma,
        &beta,
        &mut rm,
        &mut rv,
        0.0,
        0.1,
        None,
        &mut y,
        &mut mean,
        &mut invstd,
    )
    .unwrap();
    // Channel 0: mean 2.5, biased variance 1.25, unbiased 5/3.
    // Channel 1: mean 2, biased variance (4+4+4+36)/4 = 12, unbiased 16.
    close(&mean, &[2.5, 2.0]);
    close(&invstd, &[1.0 / 1.25f32.sqrt(), 1.0 / 12f32.sqrt()]);
    let s0 = 2.0 / 1.25f32.sqrt();
    let s1 = 1.0 / 12f32.sqrt();
    close(
        &y,
        &[
            -1.5 * s0 + 0.5,
            -0.5 * s0 + 0.5,
            -2.0 * s1 - 1.0,
            -2.0 * s1 - 1.0,
            0.5 * s0 + 0.5,
            1.5 * s0 + 0.5,
            -2.0 * s1 - 1.0,
            6.0 * s1 - 1.0,
        ],
    );
    // running = 0.9 running + 0.1 batch (mean; unbiased variance).
    close(&rm, &[0.25, 0.9 + 0.2]);
    close(&rv, &[0.9 + 0.1 * 5.0 / 3.0, 1.8 + 1.6]);
}

#[test]
fn eval_mode_uses_running_stats() {
    let x = [1.0, 3.0, -2.0, 5.0];
    let mut y = [0.0; 4];
    // [N=1, C=2, S=2]: (x - rm) / sqrt(rv + eps) * gamma + beta with rv + eps = 4 and 0.25.
    batch_norm_eval(
        &x,
        Shape::from([1, 2, 2]),
        &[3.0, 1.0],
        &[1.0, 0.0],
        &[1.0, -2.0],
        &[4.0 - 1e-3, 0.25 - 1e-3],
        1e-3,
        None,
        &mut y,
    )
    .unwrap();
    close(&y, &[1.0, 4.0, 0.0, 14.0]);
    // With beta [-2, 0] and a LeakyReLU of slope 0.1 fused in: [-2, 1, 0, 14] -> [-0.2, 1, 0, 14].
    batch_norm_eval(
        &x,
        Shape::from([1, 2, 2]),
        &[3.0, 1.0],
        &[-2.0, 0.0],
        &[1.0, -2.0],
        &[4.0 - 1e-3, 0.25 - 1e-3],
        1e-3,
        Some(0.1),
        &mut y,
    )
    .unwrap();
    close(&y, &[-0.2, 1.0, 0.0, 14.0]);
}

#[test]
fn one_value_per_channel_in_training_is_an_error() {
    let mut y = [0.0; 3];
    let (mut rm, mut rv, mut m, mut s) = ([0.0; 3], [1.0; 3], [0.0; 3], [0.0; 3]);
    let r = batch_norm_train(
        &[1.0, 2.0, 3.0],
        Shape::from([1, 3, 1, 1]),
        &[1.0; 3],
        &[0.0; 3],
        &mut rm,
        &mut rv,
        1e-5,
        0.1,
        None,
        &mut y,
        &mut m,
        &mut s,
    );
    assert!(
        matches!(r, Err(TensorError::SingleValueChannel(1, _))),
        "{r:?}"
    );
    // A mismatched parameter is a shape error naming it.
    let r = batch_norm_eval(
        &[1.0; 4],
        Shape::from([1, 2, 2]),
        &[1.0; 3],
        &[0.0; 2],
        &[0.0; 2],
        &[1.0; 2],
        1e-5,
        None,
        &mut [0.0; 4],
    );
    assert!(r.unwrap_err().to_string().contains("gamma has 3 values"));
}
