//! The inference path: the network's forward straight on the kernels, no tape. A [`Session`]
//! keeps every buffer between calls, so once warm a frame pair costs no allocation.
//!
//! BatchNorm runs in eval mode with the model's current gamma/beta (so a swapped adaptation
//! row takes effect at once): in the visual encoder as a per-channel scale and shift, with the
//! LeakyReLU after it, that each convolution applies as it stores its output.

use crate::net::{Mlp, UlVio, BN_EPS, IMU_CH, IMU_LEN, INERTIAL_DIM, LEAKY, VISUAL_DIM};
use crate::ModelError;
use autograd_lite::{BnParams, ParamId, Params};
use tensor::batchnorm::{batch_norm_eval_act_inplace, eval_affine};
use tensor::conv::{
    can_chain, conv2d_chain_forward_fused, conv2d_forward, conv2d_forward_fused, Conv2dGeom,
    Epilogue,
};
use tensor::elementwise::{add_channel_bias, leaky_relu_inplace};
use tensor::layout::{concat_channels, transpose_last2};
use tensor::linear::linear_forward;
use tensor::reduce::global_avg_pool;
use tensor::{Scratch, Shape, WeightKey};

/// Buffers for running the model frame after frame.
#[derive(Debug, Default)]
pub struct Session {
    /// Activations: one buffer per visual layer, then the inertial ones.
    acts: Vec<Vec<f32>>,
    scratch: Scratch,
    /// The inertial encoder's, which runs beside the visual head.
    scratch_inertial: Scratch,
    pooled: Vec<f32>,
    visual: Vec<f32>,
    imu_t: Vec<f32>,
    inertial: Vec<f32>,
    fused_in: Vec<f32>,
    mlp: [Vec<f32>; 2],
    mlp_inertial: [Vec<f32>; 2],
    pose_fused: Vec<f32>,
    pose_inertial: Vec<f32>,
    /// The current layer's (or chained pair's) eval BatchNorm as scale and shift per channel.
    bn_scale: Vec<f32>,
    bn_shift: Vec<f32>,
}

/// The poses of one run, `[N, 6]` each, borrowed from the session.
#[derive(Debug)]
pub struct Poses<'a> {
    /// `y_f`, `N * 6` values row-major: per pair `[rx, ry, rz, tx, ty, tz]`, Euler angles in
    /// radians and translation in metres, frame t to t+1 in the camera frame.
    pub fused: &'a [f32],
    /// `y_i`, the inertial-only pose in the same layout; `None` when the model has no
    /// inertial decoder.
    pub inertial: Option<&'a [f32]>,
}

fn val(p: &Params, id: ParamId) -> &[f32] {
    p.get(id).value.data()
}

/// Names a weight's current values, so that the session's scratch keeps the direct kernel's
/// reordered copy from frame to frame (redone when the weights change: training, loading).
fn key(p: &Params, id: ParamId) -> Option<WeightKey> {
    Some(WeightKey {
        slot: id.0,
        version: p.get(id).version(),
    })
}

fn bn_act(p: &Params, bn: &BnParams, y: &mut [f32], shape: Shape) -> Result<(), ModelError> {
    Ok(batch_norm_eval_act_inplace(
        y,
        shape,
        val(p, bn.gamma),
        val(p, bn.beta),
        val(p, bn.running_mean),
        val(p, bn.running_var),
        BN_EPS,
        Some(LEAKY),
    )?)
}

/// Eval BatchNorm `bn` and the LeakyReLU after it as a convolution epilogue, its scale and
/// shift written into `scale` and `shift`.
fn eval_epilogue<'a>(
    p: &Params,
    bn: &BnParams,
    scale: &'a mut [f32],
    shift: &'a mut [f32],
) -> Result<Epilogue<'a>, ModelError> {
    eval_affine(
        val(p, bn.gamma),
        val(p, bn.beta),
        val(p, bn.running_mean),
        val(p, bn.running_var),
        BN_EPS,
        scale,
        shift,
    )?;
    Ok(Epilogue {
        scale,
        shift,
        slope: Some(LEAKY),
    })
}

fn ensure_len(v: &mut Vec<f32>, n: usize) -> &mut [f32] {
    v.resize(n, 0.0);
    &mut v[..n]
}

impl Session {
    /// An empty session; the first run sizes its buffers.
    pub fn new() -> Self {
        Self::default()
    }

    /// Bytes held by the session's buffers.
    pub fn bytes(&self) -> usize {
        let v = |b: &Vec<f32>| 4 * b.capacity();
        self.acts.iter().map(v).sum::<usize>()
            + self.scratch.bytes()
            + self.scratch_inertial.bytes()
            + [
                &self.pooled,
                &self.visual,
                &self.imu_t,
                &self.inertial,
                &self.fused_in,
                &self.mlp[0],
                &self.mlp[1],
                &self.mlp_inertial[0],
                &self.mlp_inertial[1],
                &self.pose_fused,
                &self.pose_inertial,
                &self.bn_scale,
                &self.bn_shift,
            ]
            .into_iter()
            .map(v)
            .sum::<usize>()
    }

    /// Runs `pair [N, 6, H, W]` (pixels `value/255 - 0.5`, frame t first) and `imu [N, 11, 6]`
    /// through `m` in eval mode, on threads that flush subnormals ([`tensor::flushed`]), held
    /// as one team for the whole frame ([`tensor::with_team`]).
    pub fn run<'a>(
        &'a mut self,
        m: &UlVio,
        pair: &[f32],
        pair_shape: Shape,
        imu: &[f32],
    ) -> Result<Poses<'a>, ModelError> {
        tensor::flushed(|| tensor::with_team(|| self.run_here(m, pair, pair_shape, imu)))
    }

    fn run_here<'a>(
        &'a mut self,
        m: &UlVio,
        pair: &[f32],
        pair_shape: Shape,
        imu: &[f32],
    ) -> Result<Poses<'a>, ModelError> {
        let (n, _, _) = UlVio::check_inputs(
            pair_shape,
            Shape::from([
                pair_shape.dims().first().copied().unwrap_or(0),
                IMU_LEN,
                IMU_CH,
            ]),
        )?;
        if pair.len() != pair_shape.numel() || imu.len() != n * IMU_LEN * IMU_CH {
            return Err(ModelError::Arg(format!(
                "{} pixel values for {pair_shape} and {} IMU values for {n} windows",
                pair.len(),
                imu.len()
            )));
        }
        let p = m.params();
        let nl = m.visual.layers.len();
        if self.acts.len() < nl + 3 {
            self.acts.resize_with(nl + 3, Vec::new);
        }
        // Visual encoder.
        let layers = &m.visual.layers;
        let geom = |shape: Shape, l: &crate::net::ConvBn| {
            Conv2dGeom::new(
                shape,
                p.get(l.w).value.shape(),
                [l.stride, l.stride],
                [l.pad, l.pad],
            )
        };
        let mut shape = pair_shape;
        let mut i = 0;
        while i < nl {
            let g = geom(shape, &layers[i])?;
            // conv1 and conv2 run chained, so conv1's 4 MB output is never stored.
            let next = match (i, layers.get(1)) {
                (0, Some(l2)) => Some(geom(g.out_shape(), l2)?).filter(|g2| can_chain(&g, g2)),
                _ => None,
            };
            let c2 = next.map_or(0, |g2| g2.cout);
            let scale = ensure_len(&mut self.bn_scale, g.cout + c2);
            let shift = ensure_len(&mut self.bn_shift, g.cout + c2);
            let (s1, s2) = scale.split_at_mut(g.cout);
            let (b1, b2) = shift.split_at_mut(g.cout);
            let ep1 = eval_epilogue(p, &layers[i].bn, s1, b1)?;
            let (before, rest) = self.acts.split_at_mut(i);
            let x: &[f32] = if i == 0 { pair } else { &before[i - 1] };
            if let Some(g2) = next {
                let ep2 = eval_epilogue(p, &layers[1].bn, s2, b2)?;
                let y2 = ensure_len(&mut rest[1], g2.out_shape().numel());
                conv2d_chain_forward_fused(
                    (&g, val(p, layers[0].w), &ep1),
                    (&g2, val(p, layers[1].w), &ep2),
                    x,
                    y2,
                    &mut self.scratch,
                    [key(p, layers[0].w), key(p, layers[1].w)],
                )?;
                shape = g2.out_shape();
                i += 2;
            } else {
                let y = ensure_len(&mut rest[0], g.out_shape().numel());
                let w = (val(p, layers[i].w), key(p, layers[i].w));
                conv2d_forward_fused(&g, x, w, y, &mut self.scratch, &ep1)?;
                shape = g.out_shape();
                i += 1;
            }
        }
        // The visual head and the inertial encoder are independent and small (a tenth of a
        // millisecond each): one on each of two threads.
        let Session {
            acts,
            scratch_inertial,
            pooled,
            visual,
            imu_t,
            inertial,
            fused_in,
            mlp,
            mlp_inertial,
            pose_fused,
            pose_inertial,
            ..
        } = self;
        let (visual_acts, inertial_acts) = acts.split_at_mut(nl);
        let (rv, ri) = tensor::join(
            || visual_head(m, &visual_acts[nl - 1], n, shape, pooled, visual),
            || inertial_encoder(m, imu, n, inertial_acts, imu_t, scratch_inertial, inertial),
        );
        rv?;
        ri?;
        concat_channels(
            visual,
            VISUAL_DIM,
            inertial,
            INERTIAL_DIM,
            n,
            1,
            ensure_len(fused_in, n * (VISUAL_DIM + INERTIAL_DIM)),
        )?;
        let (rf, ri) = tensor::join(
            || decode(p, &m.pose_net, fused_in, n, mlp, pose_fused),
            || match &m.inertial_decoder {
                Some(d) => decode(p, d, inertial, n, mlp_inertial, pose_inertial),
                None => Ok(()),
            },
        );
        rf?;
        ri?;
        Ok(Poses {
            fused: &self.pose_fused,
            inertial: m.inertial_decoder.map(|_| &self.pose_inertial[..]),
        })
    }
}

/// Global average pool of conv6's output `[N, C, h, w]` (`shape`), then `visual_head`.
fn visual_head(
    m: &UlVio,
    conv6: &[f32],
    n: usize,
    shape: Shape,
    pooled: &mut Vec<f32>,
    visual: &mut Vec<f32>,
) -> Result<(), ModelError> {
    let p = m.params();
    let (c, s) = (shape.dim(1), shape.dim(2) * shape.dim(3));
    global_avg_pool(conv6, n, c, s, ensure_len(pooled, n * c))?;
    linear(p, pooled, n, (m.visual.head_w, m.visual.head_b), visual)
}

/// The inertial encoder: `imu [N, 11, 6]` -> `[N, 6, 11]` -> three Conv1d layers (into
/// `acts`) -> `proj`, into `out [N, 128]`.
fn inertial_encoder(
    m: &UlVio,
    imu: &[f32],
    n: usize,
    acts: &mut [Vec<f32>],
    imu_t: &mut Vec<f32>,
    scratch: &mut Scratch,
    out: &mut Vec<f32>,
) -> Result<(), ModelError> {
    let p = m.params();
    transpose_last2(
        imu,
        n,
        IMU_LEN,
        IMU_CH,
        ensure_len(imu_t, n * IMU_LEN * IMU_CH),
        false,
    )?;
    let mut shape = Shape::from([n, IMU_CH, IMU_LEN]);
    for (j, cv) in m.inertial.convs.iter().enumerate() {
        let g = Conv2dGeom::conv1d(shape, p.get(cv.w).value.shape(), 1, 1)?;
        let (before, rest) = acts.split_at_mut(j);
        let x: &[f32] = if j == 0 { imu_t } else { &before[j - 1] };
        let y = ensure_len(&mut rest[0], n * g.cout * g.ow);
        conv2d_forward(&g, x, val(p, cv.w), y, scratch)?;
        add_channel_bias(y, g.cout, g.ow, val(p, cv.b))?;
        shape = Shape::from([n, g.cout, g.ow]);
        bn_act(p, &cv.bn, y, shape)?;
    }
    let last = &acts[m.inertial.convs.len() - 1];
    linear(p, last, n, (m.inertial.proj_w, m.inertial.proj_b), out)
}

/// `y [N, out] = x [N, in] W^T + b` for the parameters `(W, b)`, sized by `W`'s shape.
fn linear(
    p: &Params,
    x: &[f32],
    n: usize,
    (w, b): (ParamId, ParamId),
    y: &mut Vec<f32>,
) -> Result<(), ModelError> {
    let d = p.get(w).value.dims();
    let y = ensure_len(y, n * d[0]);
    Ok(linear_forward(
        x,
        n,
        d[1],
        val(p, w),
        d[0],
        Some(val(p, b)),
        y,
    )?)
}

/// The pose MLP in eval mode (dropout is the identity).
fn decode(
    p: &Params,
    mlp: &Mlp,
    x: &[f32],
    n: usize,
    tmp: &mut [Vec<f32>; 2],
    out: &mut Vec<f32>,
) -> Result<(), ModelError> {
    let [a, b] = tmp;
    let run = |x: &[f32],
               wb: (ParamId, ParamId),
               y: &mut Vec<f32>,
               act: bool|
     -> Result<(), ModelError> {
        linear(p, x, n, wb, y)?;
        if act {
            leaky_relu_inplace(y, LEAKY);
        }
        Ok(())
    };
    run(x, mlp.layers[0], a, true)?;
    run(a, mlp.layers[1], b, false)?;
    run(b, mlp.layers[2], a, true)?;
    run(a, mlp.layers[3], out, false)
}
