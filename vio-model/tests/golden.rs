//! Parity with PyTorch: the released weights run through this crate must reproduce every tensor
//! of the golden file made by `peers/torch_ulvio.py` (or the fixture at `$ULVIO_GOLDEN`), to
//! the golden README's tolerances: outputs within 1e-4 absolute, gradients within 1e-3
//! relative to each tensor's largest magnitude.

use autograd_lite::{BnMode, Var};
use tensor::{Tensor, Threads};
use test_support::shared;
use vio_model::net::{pose_loss, ALPHA};
use vio_model::weights::{read_safetensors, Checkpoint, Value};
use vio_model::{ForwardOpts, InertialDecoderPolicy, UlVio};

mod common;
use common::f32t;

fn golden() -> Option<(Checkpoint, UlVio)> {
    let (Some(g), Some(w)) = (
        test_support::golden(),
        shared("weights/ulvio_v1.safetensors"),
    ) else {
        return None;
    };
    let gold = read_safetensors(&g).unwrap();
    let (model, report) = UlVio::from_checkpoint(
        &read_safetensors(&w).unwrap(),
        InertialDecoderPolicy::Absent,
    )
    .unwrap();
    assert!(report.inertial_decoder_missing && model.inertial_decoder.is_none());
    Some((gold, model))
}

fn close_abs(what: &str, got: &Tensor, want: &Tensor, tol: f32) {
    assert_eq!(got.dims(), want.dims(), "{what}: shape");
    let d = got.max_abs_diff(want);
    assert!(d <= tol, "{what}: max abs diff {d:e} > {tol:e}");
}

fn close_rel(what: &str, got: &Tensor, want: &Tensor) {
    assert_eq!(got.dims(), want.dims(), "{what}: shape");
    let d = got.max_abs_diff(want);
    let scale = want.max_abs();
    // Plus 1e-7 absolute: the bias of a conv feeding training-mode BatchNorm has an exactly zero
    // gradient, which both sides only approximate by rounding noise (about 1e-9).
    assert!(
        d <= 1e-3 * scale + 1e-7,
        "{what}: max abs diff {d:e} > 1e-3 x {scale:e} + 1e-7"
    );
}

fn inputs(m: &mut UlVio, pair: &Tensor, imu: &Tensor) -> (Var, Var) {
    m.graph.reset();
    (
        m.graph.input(pair, false).unwrap(),
        m.graph.input(imu, false).unwrap(),
    )
}

#[test]
fn eval_forward_ddf_and_tta_gradients() {
    let Some((gold, mut m)) = golden() else {
        return;
    };
    let pool = Threads::new(2).unwrap();
    pool.install(|| {
        // Only the visual BatchNorm gamma/beta learn during adaptation.
        m.params_mut().set_requires_grad_where(false, |_| true);
        for id in m.visual_bn_params() {
            m.params_mut().set_requires_grad(id, true);
        }
        let (pair, imu) = inputs(&mut m, f32t(&gold, "input.pair"), f32t(&gold, "input.imu"));
        let out = m
            .forward(
                pair,
                imu,
                ForwardOpts {
                    ddf: true,
                    ..ForwardOpts::eval()
                },
            )
            .unwrap();
        close_abs(
            "eval.visual_feature",
            m.graph.value(out.visual_feature),
            f32t(&gold, "eval.visual_feature"),
            1e-4,
        );
        close_abs(
            "eval.inertial_feature",
            m.graph.value(out.inertial_feature),
            f32t(&gold, "eval.inertial_feature"),
            1e-4,
        );
        close_abs(
            "eval.pose_fused",
            m.graph.value(out.pose_fused),
            f32t(&gold, "eval.pose_fused"),
            1e-4,
        );
        close_abs(
            "eval.ddf",
            m.graph.value(out.ddf.unwrap()),
            f32t(&gold, "eval.ddf"),
            1e-4,
        );

        let label = m
            .graph
            .input(f32t(&gold, "tta.pseudo_label"), false)
            .unwrap();
        let loss = pose_loss(&mut m.graph, out.pose_fused, label, ALPHA).unwrap();
        let want = f32t(&gold, "tta.loss").data()[0];
        let got = m.graph.value(loss).data()[0];
        assert!(
            (got - want).abs() <= 1e-4 * want.abs().max(1.0),
            "tta.loss {got} vs {want}"
        );
        m.graph.backward(loss).unwrap();
        let mut checked = 0;
        for (name, v) in &gold.tensors {
            let Some(pname) = name.strip_prefix("tta.grad.") else {
                continue;
            };
            let Value::F32(want) = v else { continue };
            let id = m
                .params()
                .id(pname)
                .unwrap_or_else(|| panic!("no parameter {pname}"));
            close_rel(name, &m.params().get(id).grad, want);
            checked += 1;
        }
        assert_eq!(checked, 16, "gamma and beta of the eight visual BatchNorms");
        // Frozen weights got no gradient at all.
        let w1 = m.visual.layers[0].w;
        assert!(!m.params().get(w1).has_grad);
    });
}

#[test]
fn the_inference_session_reproduces_the_eval_pose() {
    // The tape-free path (BatchNorm fused into the convolutions' stores) on the real weights.
    let Some((gold, m)) = golden() else {
        return;
    };
    let (pair, imu) = (f32t(&gold, "input.pair"), f32t(&gold, "input.imu"));
    for threads in [1, 2] {
        let mut s = vio_model::infer::Session::new();
        let got = Threads::new(threads).unwrap().install(|| {
            s.run(&m, pair.data(), pair.shape(), imu.data())
                .unwrap()
                .fused
                .to_vec()
        });
        let want = f32t(&gold, "eval.pose_fused");
        let got = Tensor::from_vec(want.shape(), got).unwrap();
        close_abs("session pose_fused", &got, want, 1e-4);
    }
}

#[test]
fn training_loss_gradients_and_running_stats() {
    let Some((gold, mut m)) = golden() else {
        return;
    };
    let pool = Threads::new(2).unwrap();
    pool.install(|| {
        let (pair, imu) = inputs(&mut m, f32t(&gold, "train.pair"), f32t(&gold, "train.imu"));
        let out = m.forward(pair, imu, ForwardOpts::train(None)).unwrap();
        let target = m.graph.input(f32t(&gold, "train.target"), false).unwrap();
        let loss = pose_loss(&mut m.graph, out.pose_fused, target, ALPHA).unwrap();
        let want = f32t(&gold, "train.loss").data()[0];
        let got = m.graph.value(loss).data()[0];
        assert!(
            (got - want).abs() <= 1e-4 * want.abs().max(1.0),
            "train.loss {got} vs {want}"
        );
        m.graph.backward(loss).unwrap();
        let (mut grads, mut stats) = (0, 0);
        for (name, v) in &gold.tensors {
            let Value::F32(want) = v else { continue };
            if let Some(pname) = name.strip_prefix("train.grad.") {
                let id = m
                    .params()
                    .id(pname)
                    .unwrap_or_else(|| panic!("no parameter {pname}"));
                close_rel(name, &m.params().get(id).grad, want);
                grads += 1;
            } else if let Some(bname) = name.strip_prefix("train.after.") {
                let id = m
                    .params()
                    .id(bname)
                    .unwrap_or_else(|| panic!("no buffer {bname}"));
                close_abs(name, &m.params().get(id).value, want, 1e-4);
                stats += 1;
            }
        }
        let trainable = m.params().iter().filter(|(_, p)| !p.buffer).count();
        assert_eq!(
            grads, trainable,
            "a gradient for every parameter of E_v, E_i, D_f"
        );
        assert_eq!(
            stats, 22,
            "running mean and variance of the eleven BatchNorms"
        );
    });
}

#[test]
fn eval_mode_leaves_bn_state_alone_and_train_mode_counts() {
    let Some((gold, mut m)) = golden() else {
        return;
    };
    let before = m.bn_counters.clone();
    let rm = m.visual.layers[0].bn.running_mean;
    let rm0 = m.params().get(rm).value.clone();
    let (pair, imu) = inputs(&mut m, f32t(&gold, "train.pair"), f32t(&gold, "train.imu"));
    m.forward(pair, imu, ForwardOpts::eval()).unwrap();
    assert_eq!(m.params().get(rm).value, rm0);
    assert_eq!(m.bn_counters, before);
    m.forward(
        pair,
        imu,
        ForwardOpts {
            bn: BnMode::Train,
            dropout: None,
            ddf: false,
        },
    )
    .unwrap();
    assert!(m
        .bn_counters
        .iter()
        .zip(&before)
        .all(|(a, b)| a.1 == b.1 + 1));
    assert_ne!(m.params().get(rm).value, rm0);
}
