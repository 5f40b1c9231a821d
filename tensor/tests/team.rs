//! A frame's team (`with_team`): the same outputs, bit for bit, as rayon's fork per kernel on
//! the same pool, over many kernels in a row; close to one thread's; and against the f64 direct
//! convolution.

use tensor::conv::{conv2d_backward_input, conv2d_forward, Conv2dGeom};
use tensor::dropout::SplitMix64;
use tensor::{join, with_team, Scratch, Shape, Threads};

fn rand_vec(n: usize, seed: u64) -> Vec<f32> {
    let mut r = SplitMix64(seed);
    (0..n).map(|_| r.uniform() - 0.5).collect()
}

/// A small encoder: (cin, cout, k, stride) per layer, thin and GEMM paths, strided and not.
const LAYERS: [(usize, usize, usize, usize); 5] = [
    (6, 8, 5, 2),
    (8, 16, 3, 2),
    (16, 32, 3, 1),
    (32, 64, 3, 2),
    (64, 24, 3, 1),
];

/// Every layer's output and the first layer's input gradient, `reps` times over.
fn encoder(h: usize, w: usize, reps: usize, s: &mut Scratch) -> Vec<Vec<f32>> {
    let mut x = rand_vec(6 * h * w, 1);
    let mut shape = Shape::from([1, 6, h, w]);
    let mut outs = Vec::new();
    for (i, &(cin, cout, k, st)) in LAYERS.iter().enumerate() {
        let g =
            Conv2dGeom::new(shape, Shape::from([cout, cin, k, k]), [st; 2], [k / 2; 2]).unwrap();
        let wt = rand_vec(cout * cin * k * k, 10 + i as u64);
        let mut y = vec![0.0; g.out_shape().numel()];
        for _ in 0..reps {
            // Every pass must write every output.
            y.fill(f32::NAN);
            conv2d_forward(&g, &x, &wt, &mut y, s).unwrap();
        }
        if i == 0 {
            let mut dx = vec![0.0; x.len()];
            conv2d_backward_input(&g, (&wt, None), &y, (&mut dx, false), s).unwrap();
            outs.push(dx);
        }
        outs.push(y.clone());
        x = y;
        shape = g.out_shape();
    }
    outs
}

#[test]
fn a_team_gives_the_forked_and_the_single_thread_outputs() {
    let (h, w) = (70, 94);
    let one = Threads::new(1)
        .unwrap()
        .install(|| encoder(h, w, 1, &mut Scratch::new()));
    for threads in [2, 3] {
        let pool = Threads::new(threads).unwrap();
        let forked = pool.install(|| encoder(h, w, 1, &mut Scratch::new()));
        // 40 passes: hundreds of jobs through the team's two body slots.
        let teamed = pool.install(|| with_team(|| encoder(h, w, 40, &mut Scratch::new())));
        // The same bands as the fork on this pool: the same bits.
        assert!(
            teamed == forked,
            "{threads} threads: a team changed a value"
        );
        assert!(teamed.iter().flatten().all(|v| v.is_finite()));
        // Other thread counts band differently, so sums may round differently.
        for (a, b) in teamed.iter().zip(&one) {
            let d = a
                .iter()
                .zip(b)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f32::max);
            let m = b.iter().map(|y| y.abs()).fold(0.0, f32::max);
            assert!(d <= 1e-5 * m, "{threads} threads: max diff {d} of {m}");
        }
    }
}

#[test]
fn the_first_layer_matches_the_f64_direct_convolution_in_a_team() {
    let (h, w) = (33, 47);
    let g = Conv2dGeom::new(
        Shape::from([1, 6, h, w]),
        Shape::from([8, 6, 5, 5]),
        [2, 2],
        [2, 2],
    )
    .unwrap();
    let (x, wt) = (rand_vec(6 * h * w, 3), rand_vec(8 * 6 * 25, 4));
    let mut y = vec![0.0; g.out_shape().numel()];
    Threads::new(2).unwrap().install(|| {
        with_team(|| conv2d_forward(&g, &x, &wt, &mut y, &mut Scratch::new()).unwrap())
    });
    for co in 0..8 {
        for oy in 0..g.oh {
            for ox in 0..g.ow {
                let mut want = 0f64;
                for ci in 0..6 {
                    for ky in 0..5 {
                        for kx in 0..5 {
                            let (iy, ix) = ((oy * 2 + ky) as isize - 2, (ox * 2 + kx) as isize - 2);
                            if iy >= 0 && ix >= 0 && (iy as usize) < h && (ix as usize) < w {
                                want += x[(ci * h + iy as usize) * w + ix as usize] as f64
                                    * wt[((co * 6 + ci) * 5 + ky) * 5 + kx] as f64;
                            }
                        }
                    }
                }
                let got = y[(co * g.oh + oy) * g.ow + ox] as f64;
                assert!(
                    (got - want).abs() < 1e-5,
                    "({co}, {oy}, {ox}): {got} vs {want}"
                );
            }
        }
    }
}

#[test]
fn outside_a_pool_or_nested_a_team_is_a_plain_call() {
    assert_eq!(with_team(|| 7), 7);
    let pool = Threads::new(2).unwrap();
    assert_eq!(pool.install(|| with_team(|| with_team(|| 8))), 8);
}

/// `join` inside a team: both sides' kernels (each on one thread, with a scratch of its own)
/// give the outputs they give alone, many joins in a row, and nested joins run in turn.
#[test]
fn the_two_sides_of_a_join_give_their_outputs_alone() {
    let alone = encoder(30, 46, 1, &mut Scratch::new());
    let other = encoder(18, 22, 1, &mut Scratch::new());
    let pool = Threads::new(2).unwrap();
    pool.install(|| {
        with_team(|| {
            let (mut sa, mut sb) = (Scratch::new(), Scratch::new());
            for _ in 0..20 {
                let (a, b) = join(
                    || encoder(30, 46, 1, &mut sa),
                    || encoder(18, 22, 1, &mut sb),
                );
                assert_eq!((&a, &b), (&alone, &other));
            }
            assert_eq!(join(|| join(|| 1, || 2), || 3), ((1, 2), 3));
        })
    });
    assert_eq!(join(|| 4, || 5), (4, 5));
}

/// A panic on one side reaches the caller, after the other side has finished.
#[test]
fn a_panic_in_a_join_is_resumed_once_both_sides_are_done() {
    use std::sync::atomic::{AtomicBool, Ordering};
    let pool = Threads::new(2).unwrap();
    for panicking_side in [0, 1] {
        let done = AtomicBool::new(false);
        let slow = || {
            std::thread::sleep(std::time::Duration::from_millis(30));
            done.store(true, Ordering::SeqCst);
        };
        let r = pool.install(|| {
            with_team(|| {
                std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    if panicking_side == 0 {
                        join(|| panic!("side a"), slow);
                    } else {
                        join(slow, || panic!("side b"));
                    }
                }))
            })
        });
        assert!(r.is_err(), "the panic was not resumed");
        assert!(
            done.load(Ordering::SeqCst),
            "returned before the other side finished"
        );
        // The team is still usable afterwards.
        let ok = pool.install(|| with_team(|| join(|| 1, || 2)));
        assert_eq!(ok, (1, 2));
    }
}
