//! `gemm` over shapes across the block and tile edges, all four transpose combinations, both
//! accumulate modes and row strides past the columns: against the f64 product everywhere, and
//! on aarch64 bit for bit against one fused multiply-add chain per output over k in order.

use tensor::dropout::SplitMix64;
use tensor::gemm::{gemm, View};

/// A stored operand: `rows x cols` with row stride `stride`, `data` exactly as long as the
/// last row reaches, so that a read past it panics.
struct Stored {
    data: Vec<f32>,
    rows: usize,
    cols: usize,
    stride: usize,
}

impl Stored {
    fn random(rows: usize, cols: usize, pad: usize, r: &mut SplitMix64) -> Self {
        let stride = cols + pad;
        let len = if rows == 0 {
            0
        } else {
            (rows - 1) * stride + cols
        };
        let data = (0..len).map(|_| r.uniform() - 0.5).collect();
        Stored {
            data,
            rows,
            cols,
            stride,
        }
    }

    fn view(&self) -> View<'_> {
        View {
            data: &self.data,
            rows: self.rows,
            cols: self.cols,
            stride: self.stride,
        }
    }

    /// Element `(i, j)` of the operand this view stores, transposed when `t`.
    fn at(&self, t: bool, i: usize, j: usize) -> f32 {
        let (i, j) = if t { (j, i) } else { (i, j) };
        self.data[i * self.stride + j]
    }
}

/// One product: `dst (m x n, stride n + pad) (+)= op(a) op(b)`, `a` and `b` stored transposed
/// when `ta` / `tb`.
struct Case {
    m: usize,
    n: usize,
    k: usize,
    ta: bool,
    tb: bool,
    accumulate: bool,
    pad: [usize; 3],
}

impl std::fmt::Display for Case {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let c = self;
        write!(
            f,
            "({}, {}, {}) ta={} tb={} acc={}",
            c.m, c.n, c.k, c.ta, c.tb, c.accumulate
        )
    }
}

struct Run {
    a: Stored,
    b: Stored,
    old: Vec<f32>,
    got: Vec<f32>,
    ldc: usize,
}

fn run(c: &Case, seed: u64) -> Run {
    let mut r = SplitMix64(seed);
    let (m, n, k) = (c.m, c.n, c.k);
    let a = if c.ta {
        Stored::random(k, m, c.pad[0], &mut r)
    } else {
        Stored::random(m, k, c.pad[0], &mut r)
    };
    let b = if c.tb {
        Stored::random(n, k, c.pad[1], &mut r)
    } else {
        Stored::random(k, n, c.pad[1], &mut r)
    };
    let ldc = n + c.pad[2];
    let old: Vec<f32> = (0..m * ldc).map(|_| r.uniform() - 0.5).collect();
    let mut got = old.clone();
    gemm(&mut got, ldc, a.view(), c.ta, b.view(), c.tb, c.accumulate);
    // The padding past each row is left alone.
    for i in 0..m {
        assert_eq!(
            got[i * ldc + n..(i + 1) * ldc],
            old[i * ldc + n..(i + 1) * ldc]
        );
    }
    Run {
        a,
        b,
        old,
        got,
        ldc,
    }
}

/// Within the rounding bound of a k-term sum against the product in f64.
fn check_f64(c: &Case, r: &Run) {
    for i in 0..c.m {
        for j in 0..c.n {
            let start = if c.accumulate {
                r.old[i * r.ldc + j] as f64
            } else {
                0.0
            };
            let (mut want, mut mag) = (start, start.abs());
            for p in 0..c.k {
                let t = r.a.at(c.ta, i, p) as f64 * r.b.at(c.tb, p, j) as f64;
                want += t;
                mag += t.abs();
            }
            let got = r.got[i * r.ldc + j] as f64;
            let tol = (c.k + 2) as f64 * f32::EPSILON as f64 * mag + 1e-30;
            assert!(
                (got - want).abs() <= tol,
                "{c}: [{i}][{j}] = {got}, want {want}"
            );
        }
    }
}

/// Output `(i, j)` as one fused multiply-add chain over k in order, from 0 or the old value.
fn chain(c: &Case, r: &Run, i: usize, j: usize) -> f32 {
    let mut acc = if c.accumulate {
        r.old[i * r.ldc + j]
    } else {
        0.0
    };
    for p in 0..c.k {
        acc = r.a.at(c.ta, i, p).mul_add(r.b.at(c.tb, p, j), acc);
    }
    acc
}

#[cfg(target_arch = "aarch64")]
fn check_bits(c: &Case, r: &Run) {
    for i in 0..c.m {
        for j in 0..c.n {
            let (got, want) = (r.got[i * r.ldc + j], chain(c, r, i, j));
            assert_eq!(
                got.to_bits(),
                want.to_bits(),
                "{c}: [{i}][{j}] = {got}, chain gives {want}"
            );
        }
    }
}

fn check(c: &Case, seed: u64) {
    let r = run(c, seed);
    check_f64(c, &r);
    #[cfg(target_arch = "aarch64")]
    check_bits(c, &r);
}

/// Every transpose combination and accumulate mode of `m x n x k`, the strides padded by
/// `pad` (0 for dense).
fn all_ways(m: usize, n: usize, k: usize, pad: usize, seed: u64) {
    for (w, (ta, tb, accumulate)) in (0..8)
        .map(|w| (w & 1 != 0, w & 2 != 0, w & 4 != 0))
        .enumerate()
    {
        let pad = [pad, (pad * 3) % 7, (pad * 5) % 11];
        let c = Case {
            m,
            n,
            k,
            ta,
            tb,
            accumulate,
            pad,
        };
        check(&c, seed.wrapping_mul(31).wrapping_add(w as u64));
    }
}

/// Sizes at and around the micro-tile (8 x 12) and block (128 rows, 256 deep, 504 columns)
/// edges.
const M: [usize; 10] = [1, 2, 7, 8, 9, 13, 24, 127, 129, 200];
const N: [usize; 10] = [1, 3, 11, 12, 13, 25, 36, 100, 503, 505];
const K: [usize; 9] = [1, 2, 3, 8, 17, 255, 256, 257, 300];

#[test]
fn small_shapes_every_way() {
    let mut seed = 1;
    for m in [1, 2, 5, 8, 9, 12, 16, 17] {
        for n in [1, 4, 7, 11, 12, 13, 24, 25] {
            for k in [1, 2, 3, 4, 9, 16] {
                all_ways(m, n, k, seed as usize % 3, seed);
                seed += 1;
            }
        }
    }
}

#[test]
fn shapes_across_the_block_edges() {
    // A seeded sample of the grid, keeping the scalar checks' work bounded.
    let mut r = SplitMix64(7);
    let mut pick = |len: usize| (r.next_u64() % len as u64) as usize;
    for s in 0..40 {
        let (m, n, k) = (M[pick(M.len())], N[pick(N.len())], K[pick(K.len())]);
        let (m, n) = if m * n * k > 4_000_000 {
            (m.min(24), n)
        } else {
            (m, n)
        };
        all_ways(m, n, k, pick(4), 100 + s);
    }
}

#[test]
fn large_shapes() {
    // Several panels deep and wide, with full and partial blocks every way.
    for (s, &(m, n, k, pad)) in [
        (300, 300, 300, 0),
        (129, 505, 513, 3),
        (257, 37, 600, 1),
        (9, 1010, 260, 0),
    ]
    .iter()
    .enumerate()
    {
        all_ways(m, n, k, pad, 1000 + s as u64);
    }
}

#[test]
fn empty_sizes() {
    for (m, n, k) in [(0, 5, 3), (4, 0, 3), (4, 5, 0), (0, 0, 0)] {
        for accumulate in [false, true] {
            let ldc = n + 2;
            let old: Vec<f32> = (0..m * ldc).map(|x| x as f32 + 1.0).collect();
            let mut dst = old.clone();
            let (a, b) = (vec![1.0; m * k], vec![1.0; k * n]);
            gemm(
                &mut dst,
                ldc,
                View::new(&a, m, k),
                false,
                View::new(&b, k, n),
                false,
                accumulate,
            );
            for i in 0..m {
                for j in 0..ldc {
                    let want = if j < n && !accumulate {
                        0.0
                    } else {
                        old[i * ldc + j]
                    };
                    assert_eq!(dst[i * ldc + j], want, "({m}, {n}, {k}) acc={accumulate}");
                }
            }
        }
    }
}

/// The data tell the summation orders apart: the chain in reverse order differs from the
/// chain in order somewhere, so bit equality with the in-order chain means something.
#[test]
fn the_order_shows_in_the_bits() {
    let c = Case {
        m: 16,
        n: 16,
        k: 300,
        ta: false,
        tb: false,
        accumulate: true,
        pad: [0; 3],
    };
    let r = run(&c, 5);
    let mut differ = 0;
    for i in 0..c.m {
        for j in 0..c.n {
            let mut back = r.old[i * r.ldc + j];
            for p in (0..c.k).rev() {
                back = r.a.at(false, i, p).mul_add(r.b.at(false, p, j), back);
            }
            differ += (back.to_bits() != chain(&c, &r, i, j).to_bits()) as usize;
        }
    }
    assert!(differ > c.m * c.n / 4, "only {differ} outputs differ");
}
