//! The online step (spec section 4): one forward per frame pair, the inertial-only pose as the
//! pseudo-label, and one gradient step on the visual encoder's BatchNorm gamma/beta (1,700
//! values), everything else frozen and BatchNorm normalising with the source running statistics.
//!
//! The step runs in two halves so that a caller can pick the BatchNorm row between them, as the
//! paper's Algorithm 1 does: [`Adapter::conv1`] runs conv1 (whose output gives the ddf), the
//! caller loads the row it matched into the model's parameters, and [`Adapter::finish`] runs the
//! rest of the forward and, when asked, the update. [`Adapter::step`] is both halves with the
//! update, for a single row.

use crate::dictionary::BnDictionary;
use crate::TtaError;
use autograd_lite::{Adam, ParamId, Params, Sgd, Var};
use tensor::conv::{conv2d_forward, Conv2dGeom};
use tensor::Shape;
use vio_model::net::{ALPHA, IMU_CH, IMU_LEN};
use vio_model::{ForwardOpts, ModelError, UlVio};

/// The optimizer of the adaptation: plain SGD as the paper's Algorithm 1, or Adam.
#[derive(Clone, Debug)]
pub enum Optimizer {
    /// `p -= lr * grad` (with the momentum and weight decay of [`Sgd`] if set).
    Sgd(Sgd),
    /// PyTorch's Adam.
    Adam(Adam),
}

impl Optimizer {
    /// Plain SGD at learning rate `lr` (no momentum, no weight decay).
    pub fn sgd(lr: f32) -> Self {
        Optimizer::Sgd(Sgd::new(lr))
    }

    /// Adam at learning rate `lr` with PyTorch's defaults and no weight decay.
    pub fn adam(lr: f32) -> Self {
        Optimizer::Adam(Adam::new(lr, 0.0))
    }

    /// The learning rate.
    pub fn lr(&self) -> f32 {
        match self {
            Optimizer::Sgd(o) => o.lr,
            Optimizer::Adam(o) => o.lr,
        }
    }

    fn step(&mut self, p: &mut Params) {
        match self {
            Optimizer::Sgd(o) => o.step(p),
            Optimizer::Adam(o) => o.step(p),
        }
    }
}

/// What a step did to the parameters.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Update {
    /// No update was asked for (the source domain, k = 0): no backward, no parameter changed.
    Frozen,
    /// One optimizer step on the visual BatchNorm gamma/beta.
    Applied,
    /// An update was asked for but skipped because the loss, a gradient or an updated value
    /// was not finite; the parameters keep the values they had before the step.
    Skipped,
}

/// What one adaptation step produced.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepResult {
    /// The fused pose the step output (before its update), `[rx, ry, rz, tx, ty, tz]`: radians
    /// and metres, frame t to t+1, camera frame (x right, y down, z forward).
    pub pose_fused: [f32; 6],
    /// The inertial decoder's pose, same layout.
    pub pose_inertial: [f32; 6],
    /// The pseudo-label the loss used: the inertial pose, its translation rescaled to
    /// [`Adapter::label_distance`] when that was set.
    pub label: [f32; 6],
    /// `L_TTA` before the update.
    pub loss: f32,
    /// Whether the parameters moved.
    pub update: Update,
}

/// conv1's output `o1 [1, 8, H/2, W/2]` (before BatchNorm) of the pair [`Adapter::conv1`] ran.
#[derive(Clone, Copy, Debug)]
pub struct Conv1Out<'a> {
    /// Its shape, `[1, 8, H/2, W/2]`.
    pub shape: Shape,
    /// Its values, channel-major.
    pub values: &'a [f32],
}

/// Runs adaptation steps on a model; keeps its buffers between frames (no allocation once warm).
#[derive(Debug)]
pub struct Adapter {
    /// The optimizer of the BatchNorm gamma/beta.
    pub opt: Optimizer,
    /// The rotation weight of `L_TTA` (spec: 100).
    pub alpha: f32,
    /// The translation weight of `L_TTA`, `beta ||v_i - v_f||^2 + alpha ||phi_i - phi_f||^2`
    /// (spec: 1; see [`crate::Config::beta`]).
    pub beta: f32,
    /// A loss above this skips the step ([`Update::Skipped`]); `None`: no ceiling. Set per row
    /// by [`crate::Odometry`] from its [`crate::LossGuard`].
    pub loss_ceiling: Option<f32>,
    /// When set, the pseudo-label's translation is rescaled to this length (m),
    /// its direction and rotation staying the inertial pose's. Set per pair by
    /// [`crate::Odometry`] from its speed filter ([`crate::speed`]).
    pub label_distance: Option<f32>,
    /// The visual BatchNorm gamma/beta, the parameters a step may change.
    bn: Vec<ParamId>,
    /// conv1's output on the tape, between [`Adapter::conv1`] and [`Adapter::finish`].
    pending: Option<Var>,
    label: Vec<f32>,
    /// The BatchNorm values before an update, to put back if it gives non-finite values.
    backup: Vec<f32>,
}

impl Adapter {
    /// Freezes every parameter of `model` but the visual BatchNorm gamma/beta and returns an
    /// adapter with `opt`. The model needs an inertial decoder (the pseudo-label's source).
    pub fn new(model: &mut UlVio, opt: Optimizer) -> Result<Self, ModelError> {
        if model.inertial_decoder.is_none() {
            return Err(ModelError::Arg("adaptation needs the inertial decoder (its pose is the pseudo-label); train it with stage 2".into()));
        }
        let bn = model.visual_bn_params();
        let p = model.params_mut();
        p.set_requires_grad_where(false, |_| true);
        for &id in &bn {
            p.set_requires_grad(id, true);
        }
        Ok(Adapter {
            opt,
            alpha: ALPHA,
            beta: 1.0,
            loss_ceiling: None,
            label_distance: None,
            bn,
            pending: None,
            label: Vec::new(),
            backup: Vec::new(),
        })
    }

    /// One online step on a batch-1 pair `[1, 6, H, W]` and IMU window `11 x 6`: forward with
    /// BatchNorm in eval mode, `L_TTA = beta ||v_i - v_f||^2 + alpha ||phi_i - phi_f||^2` with
    /// the inertial pose detached, the BN-only backward, one optimizer step. Runs on threads that
    /// flush subnormals ([`tensor::flushed`]), held as one team ([`tensor::with_team`]).
    pub fn step(
        &mut self,
        model: &mut UlVio,
        pair: &[f32],
        pair_shape: Shape,
        imu: &[f32],
    ) -> Result<StepResult, ModelError> {
        tensor::flushed(|| {
            tensor::with_team(|| {
                self.conv1(model, pair, pair_shape)?;
                self.finish(model, imu, true)
            })
        })
    }

    /// The first half of a step: starts a new forward on the model's tape with conv1 of the
    /// batch-1 pair `[1, 6, H, W]` (pixels `value/255 - 0.5`, frame t first) and returns its
    /// output `o1`. Change the BatchNorm gamma/beta if you will (load a dictionary row), but
    /// run nothing else on the model's tape before [`Adapter::finish`].
    pub fn conv1<'m>(
        &mut self,
        model: &'m mut UlVio,
        pair: &[f32],
        pair_shape: Shape,
    ) -> Result<Conv1Out<'m>, ModelError> {
        self.pending = None;
        if pair.len() != pair_shape.numel() || pair_shape.dims().first() != Some(&1) {
            return Err(ModelError::Arg(format!(
                "one frame pair [1, 6, H, W], got {} values for {pair_shape}",
                pair.len()
            )));
        }
        UlVio::check_inputs(pair_shape, Shape::from([1, IMU_LEN, IMU_CH]))?;
        // conv1 is frozen and the pair needs no gradient: run conv1 straight into a leaf, so the
        // pair is never copied onto the tape.
        let l1 = model.visual.layers[0];
        let geom = Conv2dGeom::new(
            pair_shape,
            model.params().get(l1.w).value.shape(),
            [l1.stride; 2],
            [l1.pad; 2],
        )?;
        let g = &mut model.graph;
        g.reset();
        let o1 = tensor::flushed(|| {
            g.input_from_params(geom.out_shape(), |p, out, s| {
                conv2d_forward(&geom, pair, p.get(l1.w).value.data(), out, s)
            })
        })?;
        self.pending = Some(o1);
        let v = model.graph.value(o1);
        Ok(Conv1Out {
            shape: v.shape(),
            values: v.data(),
        })
    }

    /// The second half of a step, after [`Adapter::conv1`]: the rest of the forward with the
    /// model's current BatchNorm gamma/beta and the IMU window `imu` (`11 x 6`, row-major:
    /// sample, then `[ax, ay, az, wx, wy, wz]`), then `L_TTA`. With `update`, the BN-only
    /// backward and one optimizer step; without, no backward and no parameter changes.
    ///
    /// A step whose loss or gradients are not finite, or whose update would leave a non-finite
    /// value, is skipped ([`Update::Skipped`]) and the parameters keep their values.
    pub fn finish(
        &mut self,
        model: &mut UlVio,
        imu: &[f32],
        update: bool,
    ) -> Result<StepResult, ModelError> {
        tensor::flushed(|| self.finish_here(model, imu, update))
    }

    /// The fused pose of the batch-1 pair (as [`Adapter::step`] takes it) under dictionary
    /// row `k`, no backward and no step; the model holds row `back` again after. The speed
    /// teacher's source-row distance (`k = 0`) on a pair adapted with row `back`.
    pub fn pose_with_row(
        &mut self,
        model: &mut UlVio,
        dict: &BnDictionary,
        (k, back): (usize, usize),
        pair: &[f32],
        pair_shape: Shape,
        imu: &[f32],
    ) -> Result<[f32; 6], TtaError> {
        dict.load(k, model.params_mut())?;
        let r = self
            .conv1(model, pair, pair_shape)
            .map(|_| ())
            .and_then(|()| self.finish(model, imu, false));
        dict.load(back, model.params_mut())?;
        Ok(r?.pose_fused)
    }

    fn finish_here(
        &mut self,
        model: &mut UlVio,
        imu: &[f32],
        update: bool,
    ) -> Result<StepResult, ModelError> {
        if imu.len() != IMU_LEN * IMU_CH {
            return Err(ModelError::Arg(format!(
                "an IMU window of {} values, got {}",
                IMU_LEN * IMU_CH,
                imu.len()
            )));
        }
        let o1 = self
            .pending
            .take()
            .ok_or_else(|| ModelError::Arg("Adapter::finish needs Adapter::conv1 first".into()))?;
        let iv = model
            .graph
            .input_with(Shape::from([1, IMU_LEN, IMU_CH]), false, |d| {
                d.copy_from_slice(imu)
            })?;
        let out = model.forward_from_conv1(o1, iv, ForwardOpts::eval())?;
        let yi = out.pose_inertial.expect("checked in new");
        // The pseudo-label enters as a constant: no gradient flows into the inertial branch.
        self.label.clear();
        self.label.extend_from_slice(model.graph.value(yi).data());
        if let Some(d) = self.label_distance.filter(|d| d.is_finite() && *d >= 0.0) {
            rescale_translation(&mut self.label[3..], d);
        }
        let label = &self.label;
        let lv = model
            .graph
            .input_with(Shape::from([1, 6]), false, |d| d.copy_from_slice(label))?;
        let (a, b) = (self.alpha, self.beta);
        let loss = model
            .graph
            .weighted_sq_err(out.pose_fused, lv, &[a, a, a, b, b, b])?;
        let mut r = StepResult {
            pose_fused: [0.0; 6],
            pose_inertial: [0.0; 6],
            label: [0.0; 6],
            loss: model.graph.value(loss).data()[0],
            update: Update::Frozen,
        };
        r.pose_fused
            .copy_from_slice(model.graph.value(out.pose_fused).data());
        r.pose_inertial
            .copy_from_slice(model.graph.value(yi).data());
        r.label.copy_from_slice(&self.label);
        if !update {
            return Ok(r);
        }
        r.update = Update::Skipped;
        if !r.loss.is_finite() || self.loss_ceiling.is_some_and(|c| r.loss > c) {
            return Ok(r);
        }
        model.graph.params.zero_grad();
        model.graph.backward(loss)?;
        if !self.bn_all_finite(model.params(), |p| p.grad.data()) {
            return Ok(r);
        }
        self.backup.clear();
        for &id in &self.bn {
            self.backup
                .extend_from_slice(model.params().get(id).value.data());
        }
        self.opt.step(model.params_mut());
        if !self.bn_all_finite(model.params(), |p| p.value.data()) {
            let mut rest = &self.backup[..];
            for &id in &self.bn {
                let v = model.params_mut().get_mut(id).value.data_mut();
                let (old, tail) = rest.split_at(v.len());
                v.copy_from_slice(old);
                rest = tail;
            }
            return Ok(r);
        }
        r.update = Update::Applied;
        Ok(r)
    }

    fn bn_all_finite(&self, p: &Params, vals: impl Fn(&autograd_lite::Param) -> &[f32]) -> bool {
        self.bn
            .iter()
            .all(|&id| vals(p.get(id)).iter().all(|v| v.is_finite()))
    }
}

/// Scales the translation `t` to length `d`; a translation of (about) no length becomes `d`
/// straight ahead (camera z).
fn rescale_translation(t: &mut [f32], d: f32) {
    let n = t.iter().map(|v| v * v).sum::<f32>().sqrt();
    if n > 1e-6 && n.is_finite() {
        t.iter_mut().for_each(|v| *v *= d / n);
    } else {
        t.copy_from_slice(&[0.0, 0.0, d]);
    }
}

#[cfg(test)]
mod tests {
    use super::rescale_translation;

    #[test]
    fn rescaled_translations_keep_their_direction() {
        let mut t = [0.3, -0.4, 1.2];
        rescale_translation(&mut t, 2.6);
        // |(0.3, -0.4, 1.2)| = 1.3, so each component doubles.
        for (got, want) in t.iter().zip([0.6, -0.8, 2.4]) {
            assert!((got - want).abs() < 1e-6, "{t:?}");
        }
        let mut z = [0.0; 3];
        rescale_translation(&mut z, 0.5);
        assert_eq!(z, [0.0, 0.0, 0.5]);
    }
}
