//! SGD and Adam with PyTorch's update rules, over the parameters that require a gradient and
//! have one.

use crate::{ParamId, Params};

/// Plain SGD with optional momentum and weight decay, as `torch.optim.SGD`
/// (`g += wd * p; buf = momentum * buf + g` (the first step `buf = g`); `p -= lr * buf`).
#[derive(Clone, Debug)]
pub struct Sgd {
    /// Learning rate: the step is `lr` times the (momentum-averaged) gradient.
    pub lr: f32,
    /// Momentum factor; 0 (the default) is plain SGD.
    pub momentum: f32,
    /// L2 penalty: `weight_decay * p` is added to each gradient before the step.
    pub weight_decay: f32,
    bufs: Vec<Vec<f32>>,
}

impl Sgd {
    /// SGD at learning rate `lr`, no momentum, no decay.
    pub fn new(lr: f32) -> Self {
        Sgd {
            lr,
            momentum: 0.0,
            weight_decay: 0.0,
            bufs: Vec::new(),
        }
    }

    /// One step on every parameter that requires and has a gradient.
    pub fn step(&mut self, params: &mut Params) {
        if self.bufs.len() < params.len() {
            self.bufs.resize_with(params.len(), Vec::new);
        }
        for id in (0..params.len()).map(ParamId) {
            // Read first: a mutable access renews a parameter's version, and a frozen one
            // (the convolutions' weights while BatchNorm adapts) must keep it, so that the
            // kernels keep what they derived from its values.
            if !params.get(id).requires_grad || !params.get(id).has_grad {
                continue;
            }
            let p = params.get_mut(id);
            let buf = &mut self.bufs[id.0];
            let first = buf.is_empty();
            if self.momentum != 0.0 && first {
                buf.resize(p.value.numel(), 0.0);
            }
            let (wd, mom, lr) = (self.weight_decay, self.momentum, self.lr);
            let grad = p.grad.data();
            for (i, (w, &g)) in p.value.data_mut().iter_mut().zip(grad).enumerate() {
                let mut d = g + wd * *w;
                if mom != 0.0 {
                    buf[i] = if first { d } else { mom * buf[i] + d };
                    d = buf[i];
                }
                *w -= lr * d;
            }
        }
    }
}

/// Adam as `torch.optim.Adam` (L2 weight decay added to the gradient, not AdamW), with its
/// bias corrections: `p -= lr / bc1 * m / (sqrt(v) / sqrt(bc2) + eps)`.
#[derive(Clone, Debug)]
pub struct Adam {
    /// Learning rate.
    pub lr: f32,
    /// Decay rate of the first-moment (mean) estimate; 0.9 by default.
    pub beta1: f32,
    /// Decay rate of the second-moment (uncentred variance) estimate; 0.999 by default.
    pub beta2: f32,
    /// Added to the bias-corrected `sqrt(v)` in the denominator; 1e-8 by default.
    pub eps: f32,
    /// L2 penalty: `weight_decay * p` is added to each gradient (not decoupled as in AdamW).
    pub weight_decay: f32,
    state: Vec<AdamState>,
}

/// One parameter's moments and step count.
#[derive(Clone, Debug, Default)]
pub struct AdamState {
    /// First moment (running mean of the gradient), one value per parameter element.
    pub m: Vec<f32>,
    /// Second moment (running mean of the squared gradient), one value per parameter element.
    pub v: Vec<f32>,
    /// Steps taken so far; the bias corrections are `1 - beta^t`.
    pub t: u64,
}

impl Adam {
    /// Adam at `lr` with PyTorch's defaults (0.9, 0.999, 1e-8) and `weight_decay`.
    pub fn new(lr: f32, weight_decay: f32) -> Self {
        Adam {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay,
            state: Vec::new(),
        }
    }

    /// The moments of every parameter (for checkpoints), indexed by parameter id.
    pub fn state(&self) -> &[AdamState] {
        &self.state
    }

    /// Restores moments saved from [`Adam::state`].
    pub fn set_state(&mut self, state: Vec<AdamState>) {
        self.state = state;
    }

    /// One step on every parameter that requires and has a gradient.
    pub fn step(&mut self, params: &mut Params) {
        if self.state.len() < params.len() {
            self.state.resize_with(params.len(), AdamState::default);
        }
        for id in (0..params.len()).map(ParamId) {
            // As in `Sgd::step`: only what it changes gets a new version.
            if !params.get(id).requires_grad || !params.get(id).has_grad {
                continue;
            }
            let p = params.get_mut(id);
            let st = &mut self.state[id.0];
            if st.m.len() != p.value.numel() {
                st.m = vec![0.0; p.value.numel()];
                st.v = vec![0.0; p.value.numel()];
                st.t = 0;
            }
            st.t += 1;
            let bc1 = 1.0 - self.beta1.powi(st.t as i32);
            let bc2_sqrt = (1.0 - self.beta2.powi(st.t as i32)).sqrt();
            let step = self.lr / bc1;
            let (b1, b2, eps, wd) = (self.beta1, self.beta2, self.eps, self.weight_decay);
            let grad = p.grad.data();
            for (((w, &g), m), v) in p
                .value
                .data_mut()
                .iter_mut()
                .zip(grad)
                .zip(&mut st.m)
                .zip(&mut st.v)
            {
                let g = g + wd * *w;
                *m += (1.0 - b1) * (g - *m); // PyTorch: exp_avg.lerp_(grad, 1 - beta1)
                *v = b2 * *v + (1.0 - b2) * g * g;
                *w -= step * *m / (v.sqrt() / bc2_sqrt + eps);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tensor::Tensor;

    #[test]
    fn a_step_renews_the_versions_of_what_it_changes_only() {
        let mut p = Params::new();
        let (frozen, trained, untouched) = (
            p.add("w", Tensor::zeros([3])),
            p.add("gamma", Tensor::zeros([3])),
            p.add("beta", Tensor::zeros([3])),
        );
        p.set_requires_grad(frozen, false);
        {
            let t = p.get_mut(trained);
            t.grad = Tensor::zeros([3]);
            t.grad.data_mut().fill(1.0);
            t.has_grad = true;
        }
        let versions = |p: &Params| [frozen, trained, untouched].map(|id| p.get(id).version());
        let before = versions(&p);
        Sgd::new(0.5).step(&mut p);
        let sgd = versions(&p);
        assert_eq!(sgd[0], before[0], "the frozen weights keep their version");
        assert_ne!(sgd[1], before[1], "the stepped ones get a new one");
        assert_eq!(sgd[2], before[2], "one without a gradient is not touched");
        assert_eq!(p.get(trained).value.data(), &[-0.5; 3]);
        Adam::new(0.1, 0.0).step(&mut p);
        let adam = versions(&p);
        assert_eq!((adam[0], adam[2]), (sgd[0], sgd[2]));
        assert_ne!(adam[1], sgd[1]);
    }
}
