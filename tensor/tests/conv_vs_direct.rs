//! The tiled im2col convolution and its two gradients against a naive direct convolution
//! computed in f64 (an independent formula: one loop nest per output, no columns).

use proptest::prelude::*;
use tensor::conv::{
    conv2d_backward_input, conv2d_backward_weight, conv2d_chain_forward_fused, conv2d_forward,
    conv2d_forward_fused, Conv2dGeom, Epilogue,
};
use tensor::{Scratch, Shape, Threads, WeightKey};

mod common;
use common::rand_vec;

/// For each output and each tap, the input index it reads (None in the padding).
fn taps(g: &Conv2dGeom, mut f: impl FnMut(usize, usize, Option<usize>)) {
    for n in 0..g.n {
        for co in 0..g.cout {
            for oy in 0..g.oh {
                for ox in 0..g.ow {
                    let yi = ((n * g.cout + co) * g.oh + oy) * g.ow + ox;
                    for ci in 0..g.cin {
                        for ky in 0..g.kh {
                            for kx in 0..g.kw {
                                let wi = ((co * g.cin + ci) * g.kh + ky) * g.kw + kx;
                                let iy = (oy * g.sh + ky) as isize - g.ph as isize;
                                let ix = (ox * g.sw + kx) as isize - g.pw as isize;
                                let inside = iy >= 0
                                    && ix >= 0
                                    && (iy as usize) < g.h
                                    && (ix as usize) < g.w;
                                let xi = inside.then(|| {
                                    ((n * g.cin + ci) * g.h + iy as usize) * g.w + ix as usize
                                });
                                f(yi, wi, xi);
                            }
                        }
                    }
                }
            }
        }
    }
}

fn direct(g: &Conv2dGeom, x: &[f32], w: &[f32], dy: &[f32]) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut y = vec![0f64; g.n * g.cout * g.oh * g.ow];
    let mut dx = vec![0f64; x.len()];
    let mut dw = vec![0f64; w.len()];
    taps(g, |yi, wi, xi| {
        if let Some(xi) = xi {
            y[yi] += x[xi] as f64 * w[wi] as f64;
            dx[xi] += dy[yi] as f64 * w[wi] as f64;
            dw[wi] += dy[yi] as f64 * x[xi] as f64;
        }
    });
    (y, dx, dw)
}

/// `t > 0 ? t : 0.1 t` of `t = y * scale[c] + shift[c]`, by hand in f64, for the outputs `y`
/// of `g`.
fn affine_leaky(g: &Conv2dGeom, y: &[f64], scale: &[f32], shift: &[f32]) -> Vec<f64> {
    let ohw = g.oh * g.ow;
    y.iter()
        .enumerate()
        .map(|(i, &v)| {
            let c = i / ohw % g.cout;
            let t = v * scale[c] as f64 + shift[c] as f64;
            if t > 0.0 {
                t
            } else {
                0.1 * t
            }
        })
        .collect()
}

fn max_err(a: &[f32], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(&p, &q)| (p as f64 - q).abs())
        .fold(0.0, f64::max)
}

fn check(g: Conv2dGeom, seed: u64, threads: usize) {
    let x = rand_vec(g.n * g.cin * g.h * g.w, seed);
    let w = rand_vec(g.cout * g.k(), seed + 1);
    let dy = rand_vec(g.n * g.cout * g.oh * g.ow, seed + 2);
    let (ry, rdx, rdw) = direct(&g, &x, &w, &dy);
    let pool = Threads::new(threads).unwrap();
    let mut s = Scratch::new();
    let mut y = vec![f32::NAN; ry.len()];
    let mut dx = vec![0.0; x.len()];
    let mut dw = vec![f32::NAN; w.len()];
    // The fused epilogue: a per-channel affine map then LeakyReLU 0.1, by hand in f64.
    let (scale, shift) = (rand_vec(g.cout, seed + 3), rand_vec(g.cout, seed + 4));
    let rfused = affine_leaky(&g, &ry, &scale, &shift);
    let mut fused = vec![f32::NAN; ry.len()];
    pool.install(|| {
        let ep = Epilogue {
            scale: &scale,
            shift: &shift,
            slope: Some(0.1),
        };
        conv2d_forward_fused(&g, &x, (&w, None), &mut fused, &mut s, &ep).unwrap();
        conv2d_forward(&g, &x, &w, &mut y, &mut s).unwrap();
        conv2d_backward_input(&g, (&w, None), &dy, (&mut dx, false), &mut s).unwrap();
        conv2d_backward_weight(&g, &x, &dy, &mut dw, false, &mut s).unwrap();
    });
    // Sums of up to a few thousand products of values in [-1, 1]: f32 rounding stays below 1e-5
    // relative to the sum's scale.
    let tol = |k: usize| 1e-5 * (k as f64).sqrt().max(1.0) * 4.0;
    assert!(
        max_err(&y, &ry) < tol(g.k()),
        "forward {g:?}: {}",
        max_err(&y, &ry)
    );
    assert!(
        max_err(&fused, &rfused) < tol(g.k()) + 1e-6,
        "fused forward {g:?}: {}",
        max_err(&fused, &rfused)
    );
    assert!(
        max_err(&dx, &rdx) < tol(g.cout * g.kh * g.kw),
        "input grad {g:?}: {}",
        max_err(&dx, &rdx)
    );
    let pix = g.n * g.oh * g.ow;
    assert!(
        max_err(&dw, &rdw) < tol(pix),
        "weight grad {g:?}: {}",
        max_err(&dw, &rdw)
    );
}

#[allow(clippy::too_many_arguments)]
fn geom(
    n: usize,
    cin: usize,
    h: usize,
    w: usize,
    cout: usize,
    k: usize,
    s: usize,
    p: usize,
) -> Conv2dGeom {
    Conv2dGeom::new(
        Shape::from([n, cin, h, w]),
        Shape::from([cout, cin, k, k]),
        [s, s],
        [p, p],
    )
    .unwrap()
}

#[test]
fn ulvio_layer_shapes_at_small_size() {
    // The eight visual-encoder layers (channels, kernel, stride) on a 32 x 64 input chain.
    let layers = [
        (6, 8, 5, 2),
        (8, 16, 3, 2),
        (16, 64, 5, 2),
        (64, 64, 3, 2),
        (64, 64, 3, 1),
        (64, 192, 3, 2),
        (192, 64, 3, 1),
        (64, 378, 3, 2),
    ];
    let (mut h, mut w) = (37, 75);
    for (i, &(cin, cout, k, s)) in layers.iter().enumerate() {
        let g = geom(1, cin, h, w, cout, k, s, k / 2);
        check(g, i as u64, 2);
        (h, w) = (g.oh, g.ow);
    }
}

#[test]
fn many_bands_and_batch() {
    // Wide enough for several bands per image: exercises the even/odd scatter of the backward.
    check(geom(3, 2, 41, 300, 8, 5, 1, 2), 7, 2);
    check(geom(2, 6, 64, 256, 8, 5, 2, 2), 8, 2);
    check(geom(2, 3, 30, 400, 4, 3, 1, 0), 9, 1);
    // Wide strided rows of few input channels (the direct kernel, as conv3), with output
    // channel counts that are not multiples of its 8-channel blocks.
    check(geom(2, 3, 20, 140, 40, 5, 2, 2), 10, 2);
    check(geom(1, 5, 9, 131, 19, 3, 2, 1), 11, 3);
    // Many input channels, 3x3 (the direct kernel's pixel vectors running across rows, as
    // conv4-conv6): rows of 42 outputs (16 + 16 + 10 lanes), 21 output channels, a batch of
    // two; and rows of 7 at stride 1 on three threads.
    check(geom(2, 40, 13, 83, 21, 3, 2, 1), 12, 2);
    check(geom(1, 33, 9, 7, 10, 3, 1, 1), 13, 3);
    // Rows of 8 or fewer outputs go two to a vector (conv5_1 at 128 x 256: 4 rows of 8), also
    // strided and with a band's last row alone.
    check(geom(1, 192, 4, 8, 64, 3, 1, 1), 14, 2);
    check(geom(2, 64, 9, 16, 24, 3, 2, 1), 15, 3);
}

#[test]
fn conv1d_as_height_one() {
    let g = Conv2dGeom::conv1d(Shape::from([3, 6, 11]), Shape::from([32, 6, 3]), 1, 1).unwrap();
    assert_eq!((g.oh, g.ow), (1, 11));
    check(g, 3, 2);
}

#[test]
fn bad_shapes_are_errors() {
    assert!(Conv2dGeom::new(
        Shape::from([1, 3, 8, 8]),
        Shape::from([4, 2, 3, 3]),
        [1, 1],
        [1, 1]
    )
    .is_err());
    assert!(Conv2dGeom::new(
        Shape::from([1, 3, 2, 2]),
        Shape::from([4, 3, 5, 5]),
        [1, 1],
        [0, 0]
    )
    .is_err());
    assert!(Conv2dGeom::new(
        Shape::from([1, 3, 8, 8]),
        Shape::from([4, 3, 3, 3]),
        [0, 1],
        [1, 1]
    )
    .is_err());
    let g = geom(1, 3, 8, 8, 4, 3, 1, 1);
    let mut s = Scratch::new();
    let err = conv2d_forward(&g, &[0.0; 10], &[0.0; 108], &mut [0.0; 256], &mut s).unwrap_err();
    assert!(err.to_string().contains("input has 10 values"), "{err}");
    let ep = Epilogue {
        scale: &[1.0; 3],
        shift: &[0.0; 4],
        slope: None,
    };
    let (x, w) = (vec![0.0; 192], vec![0.0; 108]);
    let err = conv2d_forward_fused(&g, &x, (&w, None), &mut [0.0; 256], &mut s, &ep).unwrap_err();
    assert!(err.to_string().contains("scale has 3 values"), "{err}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]
    #[test]
    fn random_geometries(n in 1usize..4, cin in 1usize..5, h in 1usize..23, w in 1usize..23,
                         cout in 1usize..20, k in 1usize..6, s in 1usize..4, p in 0usize..4,
                         threads in 1usize..4, seed in 0u64..1000) {
        prop_assume!(h + 2 * p >= k && w + 2 * p >= k);
        check(geom(n, cin, h, w, cout, k, s, p), seed, threads);
    }
}

#[test]
fn the_forward_is_bitwise_the_same_on_any_thread_count() {
    // Workers take tasks first come, first served: which worker runs a band must not matter.
    for g in [
        geom(1, 6, 64, 128, 8, 5, 2, 2),
        geom(1, 16, 32, 130, 64, 5, 2, 2),
        geom(2, 64, 16, 32, 64, 3, 1, 1),
    ] {
        let x = rand_vec(g.n * g.cin * g.h * g.w, 1);
        let w = rand_vec(g.cout * g.k(), 2);
        let on = |threads| {
            let mut y = vec![0.0; g.n * g.cout * g.oh * g.ow];
            let mut s = Scratch::new();
            Threads::new(threads).unwrap().install(|| {
                for _ in 0..3 {
                    conv2d_forward(&g, &x, &w, &mut y, &mut s).unwrap();
                }
            });
            y
        };
        let one = on(1);
        for threads in [2, 3] {
            let other = on(threads);
            // Every kernel sums each output in one order whatever the bands and blocks: the
            // GEMMs too (faer's on x86-64, the crate's own on aarch64).
            assert!(
                one.iter()
                    .zip(&other)
                    .all(|(a, b)| a.to_bits() == b.to_bits()),
                "{g:?} on {threads} threads"
            );
        }
    }
}

#[test]
fn the_chained_pair_equals_two_fused_convolutions_bitwise() {
    // UL-VIO's conv1 (6 -> 8, 5x5 s2) and conv2 (8 -> 16, 3x3 s2) at several sizes, odd ones
    // and a batch of two included, on 1 to 3 threads; and a stride-1 pair.
    let cases = [
        (1, 6, 64, 128, (8, 5, 2, 2), (16, 3, 2, 1)),
        (2, 6, 37, 75, (8, 5, 2, 2), (16, 3, 2, 1)),
        (1, 6, 256, 512, (8, 5, 2, 2), (16, 3, 2, 1)),
        (1, 3, 23, 41, (5, 3, 1, 1), (12, 3, 1, 0)),
    ];
    for (n, cin, h, w, (c1, k1, s1, p1), (c2, k2, s2, p2)) in cases {
        let g1 = geom(n, cin, h, w, c1, k1, s1, p1);
        let g2 = geom(n, c1, g1.oh, g1.ow, c2, k2, s2, p2);
        let x = rand_vec(n * cin * h * w, 5);
        let (w1, w2) = (rand_vec(c1 * g1.k(), 6), rand_vec(c2 * g2.k(), 7));
        let (k1s, b1s) = (rand_vec(c1, 8), rand_vec(c1, 9));
        let (k2s, b2s) = (rand_vec(c2, 10), rand_vec(c2, 11));
        let e1 = Epilogue {
            scale: &k1s,
            shift: &b1s,
            slope: Some(0.1),
        };
        let e2 = Epilogue {
            scale: &k2s,
            shift: &b2s,
            slope: Some(0.1),
        };
        let mut s = Scratch::new();
        let mut y1 = vec![0.0; n * c1 * g1.oh * g1.ow];
        let mut want = vec![0.0; n * c2 * g2.oh * g2.ow];
        conv2d_forward_fused(&g1, &x, (&w1, None), &mut y1, &mut s, &e1).unwrap();
        conv2d_forward_fused(&g2, &y1, (&w2, None), &mut want, &mut s, &e2).unwrap();
        if h * w <= 64 * 128 {
            // And both against the direct convolution in f64 with the epilogues by hand.
            let no_dy = |g: &Conv2dGeom| vec![0.0; g.n * g.cout * g.oh * g.ow];
            let r1 = affine_leaky(&g1, &direct(&g1, &x, &w1, &no_dy(&g1)).0, &k1s, &b1s);
            let r1: Vec<f32> = r1.iter().map(|&v| v as f32).collect();
            let r2 = affine_leaky(&g2, &direct(&g2, &r1, &w2, &no_dy(&g2)).0, &k2s, &b2s);
            assert!(
                max_err(&want, &r2) < 1e-4,
                "{g1:?} then {g2:?}: {}",
                max_err(&want, &r2)
            );
        }
        // Without keys, then with keys: the first keyed call reorders the weights, the next
        // ones (other thread counts) reuse that copy.
        let keys = [
            Some(WeightKey {
                slot: 0,
                version: 1,
            }),
            Some(WeightKey {
                slot: 1,
                version: 1,
            }),
        ];
        for (threads, keys) in [
            (1, [None; 2]),
            (2, [None; 2]),
            (1, keys),
            (2, keys),
            (3, keys),
        ] {
            let mut got = vec![f32::NAN; want.len()];
            Threads::new(threads).unwrap().install(|| {
                let (l1, l2) = ((&g1, &w1[..], &e1), (&g2, &w2[..], &e2));
                conv2d_chain_forward_fused(l1, l2, &x, &mut got, &mut s, keys).unwrap()
            });
            assert!(
                got.iter()
                    .zip(&want)
                    .all(|(a, b)| a.to_bits() == b.to_bits()),
                "{g1:?} then {g2:?} on {threads} threads"
            );
        }
    }
    // A second layer that does not read the first's output is an error.
    let g1 = geom(1, 6, 32, 64, 8, 5, 2, 2);
    let g2 = geom(1, 8, 15, 32, 16, 3, 2, 1);
    let e = Epilogue {
        scale: &[1.0; 16],
        shift: &[0.0; 16],
        slope: None,
    };
    let e8 = Epilogue {
        scale: &[1.0; 8],
        shift: &[0.0; 8],
        slope: None,
    };
    let (x, w1, w2) = (
        vec![0.0; 6 * 32 * 64],
        vec![0.0; 8 * 150],
        vec![0.0; 16 * 72],
    );
    let mut y = vec![0.0; 16 * g2.oh * g2.ow];
    let err = conv2d_chain_forward_fused(
        (&g1, &w1, &e8),
        (&g2, &w2, &e),
        &x,
        &mut y,
        &mut Scratch::new(),
        [None; 2],
    )
    .unwrap_err();
    assert!(err.to_string().contains("cannot chain"), "{err}");
}

/// A keyed call keeps the direct kernel's reordered weights: the same key gives the same
/// output (even if the caller broke the contract and changed the values, which shows the copy
/// was reused), a new version of the slot is reordered again, and a key never used before
/// (another slot) gets a copy of its own.
#[test]
fn keyed_weights_are_reordered_once_per_version() {
    let g = geom(1, 64, 12, 20, 64, 3, 1, 1); // a deep layer: the direct kernel
    let x = rand_vec(g.cin * g.h * g.w, 7);
    let (w1, w2) = (rand_vec(g.cout * g.k(), 8), rand_vec(g.cout * g.k(), 9));
    let ep = Epilogue {
        scale: &[1.0; 64],
        shift: &[0.0; 64],
        slope: None,
    };
    let mut s = Scratch::new();
    let run = |w: &[f32], key, s: &mut Scratch| {
        let mut y = vec![f32::NAN; g.cout * g.oh * g.ow];
        conv2d_forward_fused(&g, &x, (w, key), &mut y, s, &ep).unwrap();
        y
    };
    let key = |slot, version| Some(WeightKey { slot, version });
    let (want1, want2) = (run(&w1, None, &mut s), run(&w2, None, &mut s));
    assert_ne!(want1, want2);
    let v1 = key(3, 10);
    assert_eq!(run(&w1, v1, &mut s), want1);
    assert_eq!(run(&w1, v1, &mut s), want1);
    // Same key, other values: the kept copy (of w1) is used.
    assert_eq!(run(&w2, v1, &mut s), want1);
    // A new version of slot 3 is reordered again.
    let v2 = key(3, 11);
    assert_eq!(run(&w2, v2, &mut s), want2);
    // Another slot beside it, and slot 3 still kept.
    let other = key(4, 12);
    assert_eq!(run(&w1, other, &mut s), want1);
    assert_eq!(run(&w1, v2, &mut s), want2);
    // Unkeyed calls in between neither use nor disturb the kept copies.
    assert_eq!(run(&w1, None, &mut s), want1);
    assert_eq!(run(&w2, other, &mut s), want1);
}
