//! SGD and Adam steps against values worked out by hand (PyTorch's update rules).

use autograd_lite::{Adam, Params, Sgd};
use tensor::Tensor;

fn one(v: f32) -> (Params, autograd_lite::ParamId) {
    let mut p = Params::new();
    let id = p.add("p", Tensor::from_vec([1], vec![v]).unwrap());
    (p, id)
}

fn set_grad(p: &mut Params, id: autograd_lite::ParamId, g: f32) {
    let prm = p.get_mut(id);
    prm.grad = Tensor::from_vec([1], vec![g]).unwrap();
    prm.has_grad = true;
}

#[test]
fn sgd_momentum_and_decay() {
    let (mut p, id) = one(1.0);
    let mut opt = Sgd::new(0.1);
    (opt.momentum, opt.weight_decay) = (0.9, 0.1);
    set_grad(&mut p, id, 0.5);
    opt.step(&mut p);
    // d = 0.5 + 0.1 * 1 = 0.6; buf = 0.6; p = 1 - 0.1 * 0.6
    assert!((p.get(id).value.data()[0] - 0.94).abs() < 1e-6);
    opt.step(&mut p);
    // d = 0.5 + 0.094 = 0.594; buf = 0.9 * 0.6 + 0.594 = 1.134; p = 0.94 - 0.1134
    assert!((p.get(id).value.data()[0] - 0.8266).abs() < 1e-6);
}

#[test]
fn adam_two_steps() {
    let (mut p, id) = one(1.0);
    let mut opt = Adam::new(0.1, 0.1);
    set_grad(&mut p, id, 0.5);
    opt.step(&mut p);
    // g = 0.6, m = 0.06, v = 0.00036, step = 0.1 / 0.1, denom = sqrt(0.00036 / 0.001) + 1e-8 = 0.6
    assert!((p.get(id).value.data()[0] - 0.9).abs() < 1e-6);
    opt.step(&mut p);
    // g = 0.5 + 0.09 = 0.59; m = 0.113; v = 0.00070774; bc1 = 0.19; bc2 = 0.001999:
    // p = 0.9 - (0.1 / 0.19) * 0.113 / (sqrt(0.00070774) / sqrt(0.001999) + 1e-8) = 0.80004734
    assert!(
        (p.get(id).value.data()[0] - 0.800_047_34).abs() < 2e-6,
        "{}",
        p.get(id).value.data()[0]
    );
}

#[test]
fn frozen_and_gradless_parameters_are_left_alone() {
    let (mut p, id) = one(1.0);
    let b = p.add_buffer("running_mean", Tensor::from_vec([1], vec![3.0]).unwrap());
    set_grad(&mut p, id, 0.5);
    p.set_requires_grad(id, false);
    p.set_requires_grad(b, true); // buffers stay frozen
    assert!(!p.get(b).requires_grad);
    let mut opt = Adam::new(0.1, 0.1);
    opt.step(&mut p);
    assert_eq!(p.get(id).value.data()[0], 1.0);
    // Requiring a gradient but having none since zero_grad: skipped, decay included.
    p.set_requires_grad(id, true);
    p.zero_grad();
    opt.step(&mut p);
    assert_eq!(p.get(id).value.data()[0], 1.0);
}
