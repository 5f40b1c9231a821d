//! The run-time SIMD levels give the same bits: the convolutions (direct kernel, chained pair,
//! im2col at strides 1 and 2, both gradients, the fused forward that keeps its own output) and
//! BatchNorm (train forward, backward) under
//! each cap of `tensor::simd::set_max_level` against the uncapped run. (The uncapped kernels
//! are checked against an f64 direct convolution in `conv_vs_direct.rs`.) One test: the cap
//! is process-wide.

use tensor::batchnorm::{batch_norm_backward, batch_norm_eval, batch_norm_train, eval_affine};
use tensor::conv::{
    conv2d_backward_input, conv2d_backward_weight, conv2d_chain_forward_fused, conv2d_forward,
    conv2d_forward_fused_raw, Epilogue,
};
use tensor::simd::{level, set_max_level, Level};

mod common;
use common::{bits, geom, rand_vec};
use tensor::{Scratch, Shape, Threads};

/// Every output of the kernels under test, concatenated.
fn outputs() -> Vec<f32> {
    let mut s = Scratch::new();
    let mut all = Vec::new();
    // The chained direct pair, 100 output columns: 16-pixel vectors and a masked rest.
    let g1 = geom(1, 6, (64, 200), 8, 5, 2);
    let g2 = geom(1, 8, (g1.oh, g1.ow), 16, 3, 2);
    let x = rand_vec(6 * 64 * 200, 1);
    let (w1, w2) = (rand_vec(8 * g1.k(), 2), rand_vec(16 * g2.k(), 3));
    let (k1, b1, k2, b2) = (
        rand_vec(8, 4),
        rand_vec(8, 5),
        rand_vec(16, 6),
        rand_vec(16, 7),
    );
    let e1 = Epilogue {
        scale: &k1,
        shift: &b1,
        slope: Some(0.1),
    };
    let e2 = Epilogue {
        scale: &k2,
        shift: &b2,
        slope: Some(0.1),
    };
    let mut y2 = vec![0.0; 16 * g2.oh * g2.ow];
    let (l1, l2) = ((&g1, &w1[..], &e1), (&g2, &w2[..], &e2));
    conv2d_chain_forward_fused(l1, l2, &x, &mut y2, &mut s, [None; 2]).unwrap();
    all.extend_from_slice(&y2);
    // The direct kernel's deep layers at strides 2 and 1 (rows of 20 and 10: vectors across
    // rows; rows of 8 and 5: two rows to a vector), im2col + GEMM at strides 2 and 1 (more than 64 outputs), the direct kernel at few
    // input channels, and both gradients of each.
    for (i, g) in [
        geom(1, 64, (16, 40), 64, 3, 2),
        geom(1, 64, (9, 20), 32, 3, 1),
        geom(1, 64, (9, 20), 96, 3, 2),
        geom(1, 48, (7, 12), 80, 3, 1),
        geom(1, 192, (4, 8), 64, 3, 1),
        geom(1, 64, (9, 10), 40, 3, 2),
        geom(1, 16, (20, 70), 24, 5, 2),
    ]
    .into_iter()
    .enumerate()
    {
        let seed = 10 * i as u64;
        let x = rand_vec(g.cin * g.h * g.w, seed + 1);
        let w = rand_vec(g.cout * g.k(), seed + 2);
        let dy = rand_vec(g.cout * g.oh * g.ow, seed + 3);
        let mut y = vec![0.0; dy.len()];
        conv2d_forward(&g, &x, &w, &mut y, &mut s).unwrap();
        let mut dx = vec![0.0; x.len()];
        conv2d_backward_input(&g, (&w, None), &dy, (&mut dx, false), &mut s).unwrap();
        // The overwriting input gradient never reads what its buffer held.
        let mut dx_over = vec![f32::NAN; x.len()];
        conv2d_backward_input(&g, (&w, None), &dy, (&mut dx_over, true), &mut s).unwrap();
        let mut dw = vec![0.0; w.len()];
        conv2d_backward_weight(&g, &x, &dy, &mut dw, false, &mut s).unwrap();
        // The fused forward that keeps its own output: that output is the plain forward's,
        // and the activation eval-mode BatchNorm + LeakyReLU's of it, to the bit.
        let c = g.cout;
        let (gamma, beta, rm) = (
            rand_vec(c, seed + 4),
            rand_vec(c, seed + 5),
            rand_vec(c, seed + 6),
        );
        let rv: Vec<f32> = rand_vec(c, seed + 7)
            .iter()
            .map(|v| v.abs() + 0.1)
            .collect();
        let (mut scale, mut shift) = (vec![0.0; c], vec![0.0; c]);
        eval_affine(&gamma, &beta, &rm, &rv, 1e-5, &mut scale, &mut shift).unwrap();
        let ep = Epilogue {
            scale: &scale,
            shift: &shift,
            slope: Some(0.1),
        };
        let (mut raw, mut act) = (vec![0.0; y.len()], vec![0.0; y.len()]);
        conv2d_forward_fused_raw(&g, &x, (&w, None), (&mut raw, &mut act), &mut s, &ep).unwrap();
        let mut want = vec![0.0; y.len()];
        let shape = Shape::from([1, c, g.oh, g.ow]);
        batch_norm_eval(
            &y,
            shape,
            &gamma,
            &beta,
            &rm,
            &rv,
            1e-5,
            Some(0.1),
            &mut want,
        )
        .unwrap();
        assert_eq!(bits(&raw), bits(&y), "raw output of {g:?} at {:?}", level());
        assert_eq!(
            bits(&act),
            bits(&want),
            "activation of {g:?} at {:?}",
            level()
        );
        assert_eq!(
            bits(&dx_over),
            bits(&dx),
            "overwritten input gradient of {g:?}"
        );
        all.extend(y.into_iter().chain(dx).chain(dw).chain(act));
    }
    // BatchNorm in training mode with LeakyReLU, and its backward.
    let (c, hw) = (12, 37 * 19);
    let shape = Shape::from([2, c, 37, 19]);
    let x = rand_vec(2 * c * hw, 40);
    let (gamma, beta) = (rand_vec(c, 41), rand_vec(c, 42));
    let (mut rm, mut rv) = (vec![0.0; c], vec![1.0; c]);
    let (mut y, mut mean, mut invstd) = (vec![0.0; x.len()], vec![0.0; c], vec![0.0; c]);
    batch_norm_train(
        &x,
        shape,
        &gamma,
        &beta,
        &mut rm,
        &mut rv,
        1e-5,
        0.1,
        Some(0.1),
        &mut y,
        &mut mean,
        &mut invstd,
    )
    .unwrap();
    let dy = rand_vec(x.len(), 43);
    let (mut dx, mut dg, mut db) = (vec![0.0; x.len()], vec![0.0; c], vec![0.0; c]);
    batch_norm_backward(
        &x,
        &dy,
        shape,
        &gamma,
        &mean,
        &invstd,
        true,
        Some((0.1, &y)),
        Some((&mut dx, false)),
        Some(&mut dg),
        Some(&mut db),
    )
    .unwrap();
    all.extend(
        y.into_iter()
            .chain(rm)
            .chain(rv)
            .chain(dx)
            .chain(dg)
            .chain(db),
    );
    all
}

#[test]
fn every_level_gives_the_same_bits() {
    let pool = Threads::new(2).unwrap();
    let full = level();
    let reference = pool.install(outputs);
    for cap in Level::ALL.into_iter().filter(|&l| l < full) {
        set_max_level(Some(cap));
        assert!(level() <= cap, "{:?} under the cap {cap:?}", level());
        let got = pool.install(outputs);
        set_max_level(None);
        assert_eq!(got.len(), reference.len());
        let differ = got
            .iter()
            .zip(&reference)
            .filter(|(a, b)| a.to_bits() != b.to_bits())
            .count();
        assert_eq!(
            differ,
            0,
            "{differ} of {} values differ at {cap:?}",
            got.len()
        );
    }
    assert_eq!(level(), full);
    println!("levels checked against {full:?}");
}
