//! Training: the loss falls on a small fixed set, stage 2 touches only the inertial decoder,
//! a resumed run continues exactly where it stopped, and the flip augmentation mirrors.

#![cfg(feature = "training")]

use tensor::dropout::SplitMix64;
use tensor::Threads;
use vio_model::train::{hflip, InMemorySource, Stage, TrainConfig, Trainer};
use vio_model::UlVio;

fn source(n: usize, h: usize, w: usize, seed: u64) -> InMemorySource {
    let mut rng = SplitMix64(seed);
    InMemorySource {
        h,
        w,
        pairs: (0..n)
            .map(|_| (0..6 * h * w).map(|_| rng.uniform() - 0.5).collect())
            .collect(),
        imus: (0..n)
            .map(|_| std::array::from_fn(|_| rng.normal()))
            .collect(),
        targets: (0..n)
            .map(|_| std::array::from_fn(|c| rng.normal() * if c < 3 { 0.02 } else { 0.5 }))
            .collect(),
    }
}

fn cfg(stage: Stage, epochs: usize) -> TrainConfig {
    let mut c = if stage == Stage::One {
        TrainConfig::stage1(epochs)
    } else {
        TrainConfig::stage2(epochs)
    };
    c.batch = 4;
    c.lr = 1e-3;
    c
}

#[test]
fn loss_falls_tenfold_within_a_few_hundred_steps() {
    let pool = Threads::new(2).unwrap();
    pool.install(|| {
        let mut data = source(8, 64, 64, 1);
        let mut m = UlVio::new(5, false);
        let mut c = cfg(Stage::One, 200);
        c.max_steps = Some(300);
        let mut t = Trainer::new(c, &mut m).unwrap();
        let mut logs = vec![];
        t.fit(&mut m, &mut data, None, |l| logs.push(l.clone()))
            .unwrap();
        let (first, last) = (logs[0].mean_loss, logs.last().unwrap().mean_loss);
        println!("loss {first} -> {last} in {} steps", t.step);
        assert!(t.step <= 300);
        assert!(
            last * 10.0 <= first,
            "loss fell only from {first} to {last}"
        );
    });
}

#[test]
fn stage_two_trains_only_the_inertial_decoder() {
    let mut data = source(8, 64, 64, 2);
    let mut m = UlVio::new(6, true);
    let before = m.params().clone();
    let mut c = cfg(Stage::Two, 1);
    c.batch = 8;
    let mut t = Trainer::new(c, &mut m).unwrap();
    t.epoch(&mut m, &mut data, None).unwrap();
    for ((_, p), (_, q)) in before.iter().zip(m.params().iter()) {
        assert_eq!(
            p.value != q.value,
            p.name.starts_with("inertial_decoder.") && !p.buffer,
            "{}",
            p.name
        );
    }
    // A model without an inertial decoder cannot run stage 2.
    assert!(Trainer::new(cfg(Stage::Two, 1), &mut UlVio::new(1, false)).is_err());
}

#[test]
fn a_resumed_run_continues_exactly() {
    let dir = std::env::temp_dir().join(format!("ulvio-resume-{}", std::process::id()));
    let mut data = source(8, 64, 64, 3);
    let mut val = source(3, 64, 64, 4);
    // Three epochs straight through.
    let mut a = UlVio::new(7, false);
    let mut ta = Trainer::new(cfg(Stage::One, 3), &mut a).unwrap();
    let mut la = vec![];
    ta.fit(&mut a, &mut data, Some(&mut val), |l| la.push(l.clone()))
        .unwrap();
    // One epoch, a checkpoint, then a fresh model and trainer resume for the other two.
    let mut c = cfg(Stage::One, 1);
    c.checkpoint_dir = Some(dir.clone());
    let mut b = UlVio::new(7, false);
    let mut tb = Trainer::new(c, &mut b).unwrap();
    let mut lb = vec![];
    tb.fit(&mut b, &mut data, Some(&mut val), |l| lb.push(l.clone()))
        .unwrap();
    let mut b2 = UlVio::new(99, false);
    let mut tb2 = Trainer::new(cfg(Stage::One, 3), &mut b2).unwrap();
    tb2.resume(&mut b2, &dir).unwrap();
    assert_eq!((tb2.epoch, tb2.step), (1, 2));
    tb2.fit(&mut b2, &mut data, Some(&mut val), |l| lb.push(l.clone()))
        .unwrap();
    assert_eq!(
        la, lb,
        "the same losses and validation numbers, epoch by epoch"
    );
    for ((_, p), (_, q)) in a.params().iter().zip(b2.params().iter()) {
        assert_eq!(p.value, q.value, "{}", p.name);
    }
    assert!(la[2].val.is_some());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn flip_mirrors_frames_and_negates_the_mirrored_components() {
    let mut pair: Vec<f32> = (0..6 * 2 * 3).map(|v| v as f32).collect(); // [6, 2, 3]
    let mut imu: Vec<f32> = (0..66).map(|v| v as f32).collect();
    let mut target = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
    hflip(&mut pair, 3, &mut imu, &mut target);
    assert_eq!(&pair[..6], &[2.0, 1.0, 0.0, 5.0, 4.0, 3.0]);
    assert_eq!(&imu[..6], &[0.0, -1.0, 2.0, -3.0, 4.0, -5.0]);
    assert_eq!(target, [1.0, -2.0, -3.0, -4.0, 5.0, 6.0]);
}

#[test]
fn a_source_rejects_buffers_of_the_wrong_size() {
    use vio_model::train::DataSource;
    let mut s = source(2, 8, 16, 1);
    let (mut pair, mut imu, mut t) = (vec![0.0; 6 * 8 * 16], vec![0.0; 66], vec![0.0; 6]);
    assert!(s.fill(1, &mut pair, &mut imu, &mut t).is_ok());
    let e = s.fill(1, &mut pair, &mut imu[..65], &mut t).unwrap_err();
    assert!(e.to_string().contains("buffers of 768, 65 and 6"), "{e}");
    assert!(s.fill(1, &mut pair[1..], &mut imu, &mut t).is_err());
    assert!(s.fill(1, &mut pair, &mut imu, &mut t[..5]).is_err());
    assert!(s.fill(2, &mut pair, &mut imu, &mut t).is_err());
}

#[test]
fn the_joint_inertial_loss_adds_the_decoders_loss_and_trains_it() {
    let mut data = source(4, 64, 64, 9);
    let idx = [0, 1, 2, 3];
    // The same step with and without the inertial term, from the same model: the joint loss
    // is the fused loss plus w times the inertial one, and only then does D_i move.
    let mut run = |w: f32| {
        let mut m = UlVio::new(6, true);
        let mut c = cfg(Stage::One, 1);
        (c.dropout, c.flip, c.inertial_weight) = (false, false, w);
        let before = m.params().clone();
        let mut t = Trainer::new(c, &mut m).unwrap();
        let loss = t.step_on(&mut m, &mut data, &idx).unwrap();
        let moved = |pre: &str| {
            before
                .iter()
                .zip(m.params().iter())
                .filter(|((_, p), _)| p.name.starts_with(pre))
                .any(|((_, p), (_, q))| p.value.data() != q.value.data())
        };
        (loss, moved("inertial_decoder."), moved("pose_net."))
    };
    let (l0, d0, f0) = run(0.0);
    let (l1, d1, f1) = run(1.0);
    let (l2, _, _) = run(2.0);
    assert!(!d0 && f0 && d1 && f1, "{d0} {f0} {d1} {f1}");
    // l_w = l_f + w l_i: the inertial loss read two ways agrees.
    let (li_a, li_b) = (l1 - l0, (l2 - l0) / 2.0);
    assert!(
        li_a > 0.0 && (li_a - li_b).abs() <= 1e-4 * li_a,
        "{l0} {l1} {l2}"
    );
    let mut m = UlVio::new(6, true);
    let mut c = cfg(Stage::Two, 1);
    c.inertial_weight = 1.0;
    assert!(Trainer::new(c, &mut m).is_err());
}
