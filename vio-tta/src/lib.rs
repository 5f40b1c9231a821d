//! Test-time adaptation (spec section 4). This crate holds the online step: one forward per
//! frame pair, the inertial-only pose as the pseudo-label, and one gradient step on the visual
//! encoder's BatchNorm gamma/beta (1,700 values), everything else frozen and BatchNorm
//! normalising with the source running statistics.
//!
//! The BN dictionary and the ddf matching build on [`Adapter`]: they swap the gamma/beta rows
//! in `model.params_mut()` before calling [`Adapter::step`].

use autograd_lite::{Adam, Sgd};
use tensor::conv::{conv2d_forward, Conv2dGeom};
use tensor::Shape;
use vio_model::net::{pose_loss, ALPHA, IMU_CH, IMU_LEN};
use vio_model::{ForwardOpts, ModelError, UlVio};

/// The optimizer of the adaptation: plain SGD as the paper's Algorithm 1, or Adam.
#[derive(Clone, Debug)]
pub enum Optimizer {
    Sgd(Sgd),
    Adam(Adam),
}

/// What one adaptation step produced.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepResult {
    /// The fused pose the step output (before its update), `[rx, ry, rz, tx, ty, tz]`.
    pub pose_fused: [f32; 6],
    /// The inertial pose used as the pseudo-label.
    pub pose_inertial: [f32; 6],
    /// `L_TTA` before the update.
    pub loss: f32,
}

/// Runs adaptation steps on a model; keeps its buffers between frames (no allocation once warm).
#[derive(Debug)]
pub struct Adapter {
    pub opt: Optimizer,
    pub alpha: f32,
    label: Vec<f32>,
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
        for id in bn {
            p.set_requires_grad(id, true);
        }
        Ok(Adapter {
            opt,
            alpha: ALPHA,
            label: Vec::new(),
        })
    }

    /// One online step on a batch-1 pair `[1, 6, H, W]` and IMU window `11 x 6`: forward with
    /// BatchNorm in eval mode, `L_TTA = ||v_i - v_f||^2 + alpha ||phi_i - phi_f||^2` with the
    /// inertial pose detached, the BN-only backward, one optimizer step. Runs on threads that
    /// flush subnormals ([`tensor::flushed`]).
    pub fn step(
        &mut self,
        model: &mut UlVio,
        pair: &[f32],
        pair_shape: Shape,
        imu: &[f32],
    ) -> Result<StepResult, ModelError> {
        tensor::flushed(|| self.step_here(model, pair, pair_shape, imu))
    }

    fn step_here(
        &mut self,
        model: &mut UlVio,
        pair: &[f32],
        pair_shape: Shape,
        imu: &[f32],
    ) -> Result<StepResult, ModelError> {
        if pair.len() != pair_shape.numel()
            || imu.len() != IMU_LEN * IMU_CH
            || pair_shape.dims().first() != Some(&1)
        {
            return Err(ModelError::Arg(format!("one frame pair [1, 6, H, W] and 66 IMU values, got {} values for {pair_shape} and {}", pair.len(), imu.len())));
        }
        let imu_shape = Shape::from([1, IMU_LEN, IMU_CH]);
        UlVio::check_inputs(pair_shape, imu_shape)?;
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
        let o1 = g.input_from_params(geom.out_shape(), |p, out, s| {
            conv2d_forward(&geom, pair, p.get(l1.w).value.data(), out, s)
        })?;
        let iv = g.input_with(imu_shape, false, |d| d.copy_from_slice(imu))?;
        let out = model.forward_from_conv1(o1, iv, ForwardOpts::eval())?;
        let yi = out.pose_inertial.expect("checked in new");
        // The pseudo-label enters as a constant: no gradient flows into the inertial branch.
        self.label.clear();
        self.label.extend_from_slice(model.graph.value(yi).data());
        let label = &self.label;
        let lv = model
            .graph
            .input_with(Shape::from([1, 6]), false, |d| d.copy_from_slice(label))?;
        let loss = pose_loss(&mut model.graph, out.pose_fused, lv, self.alpha)?;
        let mut r = StepResult {
            pose_fused: [0.0; 6],
            pose_inertial: [0.0; 6],
            loss: model.graph.value(loss).data()[0],
        };
        r.pose_fused
            .copy_from_slice(model.graph.value(out.pose_fused).data());
        r.pose_inertial.copy_from_slice(&self.label);
        model.graph.params.zero_grad();
        model.graph.backward(loss)?;
        match &mut self.opt {
            Optimizer::Sgd(o) => o.step(&mut model.graph.params),
            Optimizer::Adam(o) => o.step(&mut model.graph.params),
        }
        Ok(r)
    }
}
