//! Matching on made-up proxies, against distances worked out by hand; the calibration's mean
//! and radius; the open-set rule and the running mean of a created proxy.

use vio_tta::{Domains, Metric, OpenSet, Origin, Proxy, TtaError, DDF_LEN, RIDGE};

/// A ddf that is `v` in its first entries and 0 after.
fn d(v: &[f32]) -> [f32; DDF_LEN] {
    let mut x = [0.0; DDF_LEN];
    x[..v.len()].copy_from_slice(v);
    x
}

fn proxy(v: &[f32], radius: f32) -> Proxy {
    Proxy {
        ddf: d(v),
        radius,
        origin: Origin::Calibrated,
        frames: 16,
    }
}

#[test]
fn the_nearest_proxy_by_euclidean_distance() {
    let mut ds = Domains::new();
    assert!(ds.nearest(&d(&[1.0])).is_none());
    assert!(matches!(
        ds.observe(&d(&[1.0]), None),
        Err(TtaError::NotCalibrated)
    ));
    ds.push(proxy(&[0.0, 0.0], 0.1)); // source
    ds.push(proxy(&[3.0, 4.0], 0.1)); // |(3, 4)| = 5 from the source
    ds.push(proxy(&[0.0, 0.0, 2.0], 0.1));
    // (1, 1): sqrt(2) = 1.414 from 0, sqrt(4 + 9) = 3.606 from 1, sqrt(1 + 1 + 4) = 2.449 from 2.
    let (k, dist) = ds.nearest(&d(&[1.0, 1.0])).unwrap();
    assert_eq!(k, 0);
    assert!((dist - 2f32.sqrt()).abs() < 1e-6);
    // (2, 3): sqrt(13) = 3.606 from 0, sqrt(2) from 1, sqrt(4 + 9 + 4) = 4.123 from 2.
    let m = ds.observe(&d(&[2.0, 3.0]), None).unwrap();
    assert_eq!((m.k, m.created), (1, false));
    assert!((m.distance - 2f32.sqrt()).abs() < 1e-6);
    // (0, 0, 1.5): 1.5 from 0, sqrt(9 + 16 + 2.25) = 5.220 from 1, 0.5 from 2.
    assert_eq!(ds.nearest(&d(&[0.0, 0.0, 1.5])).unwrap(), (2, 0.5));
    // Beyond the first entries too: entry 31 counts like any other.
    let mut far = d(&[0.0, 0.0, 2.0]);
    far[31] = 10.0;
    let (k, dist) = ds.nearest(&far).unwrap();
    assert_eq!(k, 2);
    assert!((dist - 10.0).abs() < 1e-6);
    // A tie (1.5, 2, 0) is 2.5 from 0 and from 1: the lower index.
    assert_eq!(ds.nearest(&d(&[1.5, 2.0])).unwrap().0, 0);
    // Closed set: nothing moves, however far the frame.
    let before = ds.clone();
    ds.observe(&d(&[100.0]), None).unwrap();
    assert_eq!(ds, before);
}

#[test]
fn a_calibrated_proxy_is_the_mean_with_the_largest_distance_as_radius() {
    let p = Proxy::calibrate(&[d(&[0.0, 0.0]), d(&[2.0, 0.0]), d(&[1.0, 3.0])]).unwrap();
    // Mean (1, 1); distances sqrt(2), sqrt(2), 2.
    assert_eq!(p.ddf, d(&[1.0, 1.0]));
    assert!((p.radius - 2.0).abs() < 1e-6);
    assert_eq!((p.origin, p.frames), (Origin::Calibrated, 3));
    // One frame: radius 0 floored at 1 % of the proxy's norm, |(3, 4)| = 5.
    let p = Proxy::calibrate(&[d(&[3.0, 4.0])]).unwrap();
    assert!((p.radius - 0.05).abs() < 1e-7);
    assert!(Proxy::calibrate(&[]).is_err());
}

#[test]
fn open_set_creates_beyond_factor_times_radius_then_follows() {
    let mut ds = Domains::new();
    ds.push(proxy(&[0.0], 1.0));
    ds.push(proxy(&[10.0], 0.5));
    let open = Some(OpenSet::new(2.0, 2));
    // Thresholds: 2 x 1 = 2 around 0, 2 x 0.5 = 1 around 10.
    // 1.9 is within 2 of proxy 0: matched, not novel; 8.5 is 1.5 > 1 from proxy 1 and 8.5 > 2
    // from proxy 0: novel.
    assert!(!ds.is_novel(&d(&[1.9]), 2.0));
    assert!(ds.is_novel(&d(&[8.5]), 2.0));
    assert_eq!(ds.observe(&d(&[1.9]), open).unwrap().k, 0);
    assert_eq!(ds.observe(&d(&[9.2]), open).unwrap().k, 1);
    let m = ds.observe(&d(&[5.0]), open).unwrap();
    assert_eq!((m.k, m.created), (2, true));
    assert!(
        (m.distance - 5.0).abs() < 1e-6,
        "the distance to the nearest before creation"
    );
    let p = ds.proxies()[2];
    assert_eq!((p.ddf, p.origin, p.frames), (d(&[5.0]), Origin::Created, 1));
    assert!((p.radius - 0.75).abs() < 1e-7, "the mean calibrated radius");
    // 5.9 is 0.9 from the created proxy (threshold 1.5): it matches and pulls it to 5.45.
    let m = ds.observe(&d(&[5.9]), open).unwrap();
    assert_eq!((m.k, m.created), (2, false));
    assert!((ds.proxies()[2].ddf[0] - 5.45).abs() < 1e-6);
    let m = ds.observe(&d(&[5.3]), open).unwrap();
    assert_eq!(m.k, 2);
    let p = ds.proxies()[2];
    assert!((p.ddf[0] - (5.0 + 5.9 + 5.3) / 3.0).abs() < 1e-6);
    assert_eq!(p.frames, 3);
    // Calibrated proxies did not move with the frames matched to them.
    assert_eq!(ds.proxies()[0].ddf, d(&[0.0]));
    assert_eq!(ds.proxies()[1].ddf, d(&[10.0]));
    // Up to the cap: -20 creates row 3, then -40 (novel too) takes its nearest, row 3.
    assert_eq!(ds.observe(&d(&[-20.0]), open).unwrap().k, 3);
    let m = ds.observe(&d(&[-40.0]), open).unwrap();
    assert_eq!((m.k, m.created), (3, false));
    assert_eq!(ds.created(), 2);
    assert_eq!(ds.proxies().len(), 4);
}

/// A calibration set about `mean`: 16 ddfs whose first two entries deviate by `+-s0` and
/// `+-s1` in a balanced pattern (each pattern's mean 0, variance `s^2` over the set).
fn spread(mean: &[f32], s0: f32, s1: f32) -> Vec<[f32; DDF_LEN]> {
    (0..16)
        .map(|i| {
            let mut x = d(mean);
            x[0] += if i % 2 == 0 { s0 } else { -s0 };
            x[1] += if (i / 2) % 2 == 0 { s1 } else { -s1 };
            x
        })
        .collect()
}

#[test]
fn whitened_matching_discounts_what_varies_within_a_domain() {
    // Domains A at (0, 0) and B at (0.5, 2): entry 0 varies by 0.05 within a domain, entry 1
    // by 4. A ddf at (0.45, 0) is 0.45 from A and sqrt(0.05^2 + 2^2) = 2.0 from B by the
    // Euclidean distance, so A; but 0.45 is 9 of entry 0's deviations from A, while B is 1
    // deviation of entry 0 and half of entry 1's away: whitened, B.
    let q = d(&[0.45, 0.0]);
    let mut e = Domains::with_metric(Metric::Euclidean);
    let mut w = Domains::with_metric(Metric::Whitened);
    for ds in [&mut e, &mut w] {
        ds.calibrate(0, &spread(&[0.0, 0.0], 0.05, 4.0)).unwrap();
        ds.calibrate(1, &spread(&[0.5, 2.0], 0.05, 4.0)).unwrap();
    }
    assert_eq!(e.nearest(&q).unwrap().0, 0);
    assert_eq!(w.nearest(&q).unwrap().0, 1);
    // The Euclidean radius is the largest calibration distance: sqrt(0.05^2 + 4^2).
    let r = (0.05f32.powi(2) + 16.0).sqrt();
    assert!((e.proxies()[0].radius - r).abs() < 1e-5);
    // Proxies must be set in row order.
    assert!(w.calibrate(3, &spread(&[0.0], 0.1, 0.1)).is_err());
}

#[test]
fn the_whitened_distance_is_the_mahalanobis_one_with_the_ridge() {
    // Two sets with correlated deviations in the first three entries; the distance squared
    // must be x^T C^-1 x for C the pooled covariance plus RIDGE x its mean variance, here
    // solved by Gaussian elimination (not by the Cholesky factor the matching uses).
    let set = |m: f32, k: usize| -> Vec<[f32; DDF_LEN]> {
        (0..12)
            .map(|i| {
                let t = (i as f32 * 0.7 + k as f32).sin();
                let u = (i as f32 * 1.3 + 2.0 * k as f32).cos();
                d(&[m + 0.1 * t, 0.05 * t + 0.2 * u, -0.3 * u, 0.01 * t * u])
            })
            .collect()
    };
    let (a, b) = (set(0.0, 0), set(1.0, 1));
    let mut w = Domains::with_metric(Metric::Whitened);
    w.calibrate(0, &a).unwrap();
    w.calibrate(1, &b).unwrap();
    let n = DDF_LEN;
    let mut c = vec![0.0f64; n * n];
    for s in [&a, &b] {
        let mean: Vec<f64> = (0..n)
            .map(|i| s.iter().map(|x| x[i] as f64).sum::<f64>() / s.len() as f64)
            .collect();
        for x in s {
            for i in 0..n {
                for j in 0..n {
                    c[i * n + j] += (x[i] as f64 - mean[i]) * (x[j] as f64 - mean[j]);
                }
            }
        }
    }
    let dof = (a.len() + b.len() - 2) as f64;
    c.iter_mut().for_each(|v| *v /= dof);
    let ridge = RIDGE * (0..n).map(|i| c[i * n + i]).sum::<f64>() / n as f64;
    (0..n).for_each(|i| c[i * n + i] += ridge);
    let q = d(&[0.4, -0.1, 0.2, 0.03]);
    let p = w.proxies()[1].ddf;
    let x: Vec<f64> = (0..n).map(|i| q[i] as f64 - p[i] as f64).collect();
    // Solve C y = x, then d^2 = x . y.
    let mut m: Vec<Vec<f64>> = (0..n)
        .map(|i| {
            let mut r = c[i * n..(i + 1) * n].to_vec();
            r.push(x[i]);
            r
        })
        .collect();
    for col in 0..n {
        let piv = (col..n)
            .max_by(|&i, &j| m[i][col].abs().total_cmp(&m[j][col].abs()))
            .unwrap();
        m.swap(col, piv);
        let pivot = m[col].clone();
        for (r, row) in m.iter_mut().enumerate() {
            if r != col {
                let f = row[col] / pivot[col];
                for (v, p) in row[col..].iter_mut().zip(&pivot[col..]) {
                    *v -= f * p;
                }
            }
        }
    }
    let d2: f64 = (0..n).map(|i| x[i] * m[i][n] / m[i][i]).sum();
    let got = w.distance(&q, &p) as f64;
    assert!(
        (got - d2.sqrt()).abs() < 1e-3 * d2.sqrt(),
        "{got} vs {}",
        d2.sqrt()
    );
    // The radius is measured in the same metric.
    let far = b.iter().map(|x| w.distance(x, &p)).fold(0.0f32, f32::max);
    assert_eq!(
        w.proxies()[1].radius,
        far.max(0.01 * w.distance(&p, &d(&[])))
    );
}
