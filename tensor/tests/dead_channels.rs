//! Output channels whose weights are all zero: with a key the forward skips them, without one
//! it computes them like any other. Both must give the same bits at every SIMD level, on the
//! direct kernel's geometries and the GEMM's, with and without the epilogue and the raw
//! output; and a dead channel's values must be what its zero sum gives by hand: +0 before the
//! epilogue, `act(shift)` after, and not computed at all (a NaN in the input does not reach
//! them). The input gradient, which leaves them out of its sums, must give the same values.
//! One test: the level cap is process-wide.

use tensor::conv::{
    conv2d_backward_input, conv2d_forward_fused_raw, conv2d_forward_keyed, Conv2dGeom, Epilogue,
};
use tensor::simd::{level, set_max_level, Level};
use tensor::{Scratch, Threads, WeightKey};

mod common;
use common::{bits, geom, rand_vec};

/// Weights with the channels `dead` says zero (some as -0.0), and scattered zeros and -0.0s
/// among the live ones.
fn weights(g: &Conv2dGeom, seed: u64, dead: impl Fn(usize) -> bool) -> Vec<f32> {
    let k = g.k();
    let mut w = rand_vec(g.cout * k, seed);
    for (co, row) in w.chunks_exact_mut(k).enumerate() {
        for (i, v) in row.iter_mut().enumerate() {
            if dead(co) {
                *v = if i % 3 == 0 { -0.0 } else { 0.0 };
            } else if i % 7 == 3 {
                *v = if i % 2 == 0 { 0.0 } else { -0.0 };
            }
        }
    }
    w
}

/// The input gradient for `dy`, with `key` or without, added to `base` and stored.
fn input_grad(g: &Conv2dGeom, w: &[f32], dy: &[f32], key: Option<WeightKey>) -> [Vec<f32>; 2] {
    let mut s = Scratch::new();
    let n = g.n * g.cin * g.h * g.w;
    let (mut added, mut stored) = (rand_vec(n, 21), vec![f32::NAN; n]);
    conv2d_backward_input(g, (w, key), dy, (&mut added, false), &mut s).unwrap();
    conv2d_backward_input(g, (w, key), dy, (&mut stored, true), &mut s).unwrap();
    [added, stored]
}

/// The plain, fused and fused-with-raw forwards of `w`, with `key` or without.
fn run(
    g: &Conv2dGeom,
    x: &[f32],
    w: &[f32],
    ep: &Epilogue,
    key: Option<WeightKey>,
) -> [Vec<f32>; 3] {
    let mut s = Scratch::new();
    let n = g.n * g.cout * g.oh * g.ow;
    let (mut plain, mut y, mut raw) = (vec![f32::NAN; n], vec![f32::NAN; n], vec![f32::NAN; n]);
    // Twice: a second call reads what the first kept under the key.
    for _ in 0..2 {
        conv2d_forward_keyed(g, x, (w, key), &mut plain, &mut s).unwrap();
        conv2d_forward_fused_raw(g, x, (w, key), (&mut raw, &mut y), &mut s, ep).unwrap();
    }
    [plain, y, raw]
}

fn check(name: &str, g: &Conv2dGeom, dead: impl Fn(usize) -> bool + Copy, level: Level) {
    let x = rand_vec(g.n * g.cin * g.h * g.w, 11);
    let w = weights(g, 12, dead);
    let (scale, shift) = (rand_vec(g.cout, 13), rand_vec(g.cout, 14));
    let ep = Epilogue {
        scale: &scale,
        shift: &shift,
        slope: Some(0.1),
    };
    let key = Some(WeightKey {
        slot: 3,
        version: 1,
    });
    let skipped = run(g, &x, &w, &ep, key);
    let computed = run(g, &x, &w, &ep, None);
    for (what, (a, b)) in ["plain", "fused", "raw"]
        .iter()
        .zip(skipped.iter().zip(&computed))
    {
        let (a, b) = (bits(a), bits(b));
        if let Some(i) = (0..a.len()).find(|&i| a[i] != b[i]) {
            let (co, at) = ((i / (g.oh * g.ow)) % g.cout, i % (g.oh * g.ow));
            panic!(
                "{name} at {level:?}: {what} output of channel {co}, pixel {at}, is {:e} when dead \
                 channels are skipped and {:e} when they are computed",
                f32::from_bits(a[i]),
                f32::from_bits(b[i])
            );
        }
    }
    // The input gradient leaves the dead channels out of its sums: the same values, the same
    // bits but for the sign of an exact zero.
    let dy = rand_vec(g.n * g.cout * g.oh * g.ow, 15);
    let (skip, all) = (input_grad(g, &w, &dy, key), input_grad(g, &w, &dy, None));
    for (what, (a, b)) in ["added", "stored"].iter().zip(skip.iter().zip(&all)) {
        let differ = a
            .iter()
            .zip(b)
            .position(|(x, y)| x.to_bits() != y.to_bits() && !(*x == 0.0 && *y == 0.0));
        if let Some(i) = differ {
            panic!("{name} at {level:?}: {what} input gradient [{i}] is {:e} with dead channels left out, {:e} with them", a[i], b[i]);
        }
    }
    // A NaN in a dead channel's output gradient reaches the sums only if they take it in.
    if let Some(co) = (0..g.cout)
        .find(|&c| dead(c))
        .filter(|_| (0..g.cout).any(|c| !dead(c)))
    {
        let mut dy_nan = dy.clone();
        dy_nan[co * g.oh * g.ow] = f32::NAN;
        let [added, _] = input_grad(g, &w, &dy_nan, key);
        assert!(
            added.iter().all(|v| v.is_finite()),
            "{name} at {level:?}: the input gradient summed over dead channel {co}"
        );
    }
    let ohw = g.oh * g.ow;
    // A NaN in the input reaches every channel that is computed: the dead ones must not be.
    let mut x_nan = x.clone();
    x_nan[g.cin * g.h * g.w / 2] = f32::NAN;
    let nan = run(g, &x_nan, &w, &ep, key);
    for co in (0..g.cout).filter(|&c| dead(c)) {
        assert!(
            nan[1][co * ohw..(co + 1) * ohw]
                .iter()
                .all(|v| v.is_finite()),
            "{name} at {level:?}: dead channel {co} was computed"
        );
    }
    for co in (0..g.cout).filter(|&c| dead(c)) {
        let by_hand = if shift[co] > 0.0 {
            shift[co]
        } else {
            0.1 * shift[co]
        };
        for ni in 0..g.n {
            let plane = |v: &[f32]| v[(ni * g.cout + co) * ohw..][..ohw].to_vec();
            let (plain, y, raw) = (plane(&skipped[0]), plane(&skipped[1]), plane(&skipped[2]));
            assert!(
                plain.iter().all(|v| v.to_bits() == 0),
                "{name}: dead channel {co} is not +0"
            );
            assert!(
                raw.iter().all(|v| v.to_bits() == 0),
                "{name}: dead channel {co}'s raw is not +0"
            );
            assert!(
                y.iter().all(|&v| v == by_hand),
                "{name}: dead channel {co} after the epilogue"
            );
        }
    }
}

#[test]
fn skipping_dead_channels_keeps_the_bits() {
    let pool = Threads::new(2).unwrap();
    let cases: Vec<(&str, Conv2dGeom)> = vec![
        // Direct kernel: few output channels; few inputs at stride 2 with 64 columns; deep.
        ("direct 8->16 s2", geom(2, 8, (40, 96), 16, 3, 2)),
        ("direct 16->64 5x5 s2", geom(2, 16, (20, 128), 64, 5, 2)),
        ("direct deep 64->64", geom(2, 64, (10, 36), 64, 3, 1)),
        // A deep layer with too few bands: channel blocks split across the threads.
        ("direct deep 192->64 small", geom(2, 192, (4, 16), 64, 3, 1)),
        // im2col + GEMM at strides 2 and 1.
        ("gemm 64->192 s2", geom(2, 64, (16, 32), 192, 3, 2)),
        ("gemm 24->40 s1", geom(2, 24, (9, 30), 40, 3, 1)),
    ];
    let full = level();
    pool.install(|| {
        for cap in Level::ALL.into_iter().filter(|&l| l <= full) {
            set_max_level(Some(cap));
            let level = tensor::simd::level();
            for (name, g) in &cases {
                // Every third channel, a run of four and the last one dead.
                let dead = |c: usize| c % 3 == 1 || (8..12).contains(&c) || c + 1 == g.cout;
                check(name, g, dead, level);
                check(name, g, |_| true, level);
                // One live channel: the GEMM computes every channel then (see `conv.rs`).
                if !name.starts_with("gemm") {
                    check(name, g, |c| c != 5, level);
                }
            }
        }
        set_max_level(None);
    });
}
