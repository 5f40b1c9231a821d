//! The UL-VIO network: its parameters under the release's state_dict names, and its forward on
//! the `autograd-lite` tape, stage by stage.

use crate::weights::{Checkpoint, Value};
use crate::ModelError;
use autograd_lite::{BnMode, BnParams, Graph, ParamId, Params, Var};
use tensor::dropout::SplitMix64;
use tensor::{Shape, Tensor};

/// LeakyReLU's negative slope, everywhere in the network.
pub const LEAKY: f32 = 0.1;
/// BatchNorm's epsilon, added to the variance (PyTorch's default).
pub const BN_EPS: f32 = 1e-5;
/// BatchNorm's momentum, the batch statistics' weight in the running update (PyTorch's
/// default).
pub const BN_MOMENTUM: f32 = 0.1;
/// The fused decoder's dropout probability.
pub const DROPOUT: f32 = 0.2;
pub use vio_data::{IMU_CH, IMU_LEN};
/// Smallest accepted input side: any non-empty frame runs, as in PyTorch (each stride-2 layer
/// maps a side n to ceil(n / 2), so the global pool always has a pixel).
pub const MIN_SIDE: usize = 1;

/// The visual encoder's layers: name, input and output channels, kernel, stride.
pub const VISUAL_LAYERS: [(&str, usize, usize, usize, usize); 8] = [
    ("conv1", 6, 8, 5, 2),
    ("conv2", 8, 16, 3, 2),
    ("conv3", 16, 64, 5, 2),
    ("conv4", 64, 64, 3, 2),
    ("conv4_1", 64, 64, 3, 1),
    ("conv5", 64, 192, 3, 2),
    ("conv5_1", 192, 64, 3, 1),
    ("conv6", 64, 378, 3, 2),
];
/// Size of the visual feature (conv6's channels, and `visual_head`'s output).
pub const VISUAL_DIM: usize = 378;
/// Size of the inertial feature (`inertial_encoder.proj`'s output).
pub const INERTIAL_DIM: usize = 128;

/// A convolution (no bias) followed by BatchNorm and LeakyReLU.
#[derive(Clone, Copy, Debug)]
pub struct ConvBn {
    /// `<layer>.conv.weight`, `[out, in, k, k]`.
    pub w: ParamId,
    /// `<layer>.norm.*`, `[out]` each.
    pub bn: BnParams,
    /// The convolution's stride, in both directions (1 or 2).
    pub stride: usize,
    /// Zero padding on every side, `k / 2`.
    pub pad: usize,
}

/// `E_v`: eight conv layers, global average pooling, and `visual_head`.
#[derive(Clone, Debug)]
pub struct VisualEncoder {
    /// conv1 .. conv6 in the order of [`VISUAL_LAYERS`].
    pub layers: Vec<ConvBn>,
    /// `visual_encoder.visual_head.weight`, `[378, 378]` (`[out, in]`).
    pub head_w: ParamId,
    /// `visual_encoder.visual_head.bias`, `[378]`.
    pub head_b: ParamId,
}

/// A Conv1d (with bias) followed by BatchNorm1d and LeakyReLU.
#[derive(Clone, Copy, Debug)]
pub struct Conv1dBn {
    /// `inertial_encoder.encoder_conv.{0,4,8}.weight`, `[out, in, 3]`.
    pub w: ParamId,
    /// `inertial_encoder.encoder_conv.{0,4,8}.bias`, `[out]`.
    pub b: ParamId,
    /// `inertial_encoder.encoder_conv.{1,5,9}.*`, `[out]` each.
    pub bn: BnParams,
}

/// `E_i`: three Conv1d layers over the IMU window, then `proj`.
#[derive(Clone, Debug)]
pub struct InertialEncoder {
    /// The three Conv1d layers, 6 -> 32 -> 64 -> 64 channels (kernel 3, padding 1).
    pub convs: Vec<Conv1dBn>,
    /// `inertial_encoder.proj.weight`, `[128, 704]`: over the last conv's output flattened
    /// channel-major (index `c * 11 + l`).
    pub proj_w: ParamId,
    /// `inertial_encoder.proj.bias`, `[128]`.
    pub proj_b: ParamId,
}

/// A pose decoder: `mlp.0`, LeakyReLU, `mlp.2`, dropout, `regressor.0`, LeakyReLU,
/// `regressor.2`; each entry is a Linear's (weight, bias).
#[derive(Clone, Copy, Debug)]
pub struct Mlp {
    /// `mlp.0`, `mlp.2`, `regressor.0`, `regressor.2` in that order: weights `[out, in]`
    /// (in -> 128 -> 128 -> 128 -> 6), biases `[out]`.
    pub layers: [(ParamId, ParamId); 4],
}

/// What to do when a checkpoint has no inertial decoder (the release has none).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InertialDecoderPolicy {
    /// Leave the model without one: `pose_inertial` is then unavailable.
    Absent,
    /// Give the model a freshly initialised one (seeded), to train in stage 2.
    Fresh(u64),
}

/// What loading found beyond the tensors it expected.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct LoadReport {
    /// The checkpoint had no `inertial_decoder.*` tensors.
    pub inertial_decoder_missing: bool,
    /// ... and the model got a fresh one (else it has none).
    pub inertial_decoder_initialised: bool,
    /// Subnormal floats (magnitude below `f32::MIN_POSITIVE`) set to zero of the same sign on
    /// loading: trained weights hold many, arithmetic on them is 10-100x slower on current
    /// CPUs, and the kernels flush them anyway (see [`tensor::flushed`]).
    pub subnormals_flushed: usize,
}

/// The network: parameters (inside the tape's [`Graph`]) and where each layer's are.
#[derive(Debug)]
pub struct UlVio {
    // The layers are for the crates of this project that drive the tape themselves (the
    // adaptation, the benches); applications use the methods. Hidden rather than private so
    // that those crates need no accessor per split borrow.
    /// The tape and the parameters; the per-layer ids below index `graph.params`.
    #[doc(hidden)]
    pub graph: Graph,
    /// The visual encoder's layers.
    #[doc(hidden)]
    pub visual: VisualEncoder,
    /// The inertial encoder's layers.
    #[doc(hidden)]
    pub inertial: InertialEncoder,
    /// The fused decoder `D_f`.
    #[doc(hidden)]
    pub pose_net: Mlp,
    /// The inertial decoder `D_i`, when the weights have one.
    #[doc(hidden)]
    pub inertial_decoder: Option<Mlp>,
    /// BatchNorm `num_batches_tracked` counters, by the BatchNorm's name prefix.
    #[doc(hidden)]
    pub bn_counters: Vec<(String, i64)>,
}

/// What a forward on the tape should do.
#[derive(Clone, Copy, Debug)]
pub struct ForwardOpts {
    /// BatchNorm in training mode (batch statistics) or eval mode (running statistics).
    pub bn: BnMode,
    /// Dropout in the decoders with this mask seed; `None` turns it off.
    pub dropout: Option<u64>,
    /// Also compute the 32-value ddf from conv1.
    pub ddf: bool,
}

impl ForwardOpts {
    /// Eval mode: running statistics, no dropout.
    pub fn eval() -> Self {
        ForwardOpts {
            bn: BnMode::Eval,
            dropout: None,
            ddf: false,
        }
    }

    /// Training mode with dropout masks from `seed` (`None`: dropout off).
    pub fn train(seed: Option<u64>) -> Self {
        ForwardOpts {
            bn: BnMode::Train,
            dropout: seed,
            ddf: false,
        }
    }
}

/// The values a forward produced, as graph values.
#[derive(Clone, Copy, Debug)]
pub struct Outputs {
    /// `y_f [N, 6]`: `[rx, ry, rz, tx, ty, tz]`.
    pub pose_fused: Var,
    /// `y_i [N, 6]`, when the model has an inertial decoder.
    pub pose_inertial: Option<Var>,
    /// `[N, 378]`.
    pub visual_feature: Var,
    /// `[N, 128]`.
    pub inertial_feature: Var,
    /// conv1's output before BatchNorm, `o1 [N, 8, H/2, W/2]`.
    pub conv1_out: Var,
    /// conv1 after BatchNorm and LeakyReLU, `i2`.
    pub conv1_act: Var,
    /// `[N, 32]`: mean(o1), std(o1), mean(i2), std(i2), when asked.
    pub ddf: Option<Var>,
}

/// PyTorch's default initialisation of a Linear or Conv weight and bias:
/// `U(-1/sqrt(fan_in), 1/sqrt(fan_in))` (kaiming_uniform with a = sqrt(5)).
fn uniform(shape: &[usize], fan_in: usize, rng: &mut SplitMix64) -> Tensor {
    let bound = 1.0 / (fan_in as f32).sqrt();
    let s = Shape::new(shape).expect("model shapes have at most 4 dimensions");
    Tensor::from_vec(
        s,
        (0..s.numel())
            .map(|_| (rng.uniform() * 2.0 - 1.0) * bound)
            .collect(),
    )
    .expect("numel matches")
}

fn add_bn(p: &mut Params, prefix: &str, c: usize) -> BnParams {
    BnParams {
        gamma: p.add(&format!("{prefix}.weight"), Tensor::full([c], 1.0)),
        beta: p.add(&format!("{prefix}.bias"), Tensor::zeros([c])),
        running_mean: p.add_buffer(&format!("{prefix}.running_mean"), Tensor::zeros([c])),
        running_var: p.add_buffer(&format!("{prefix}.running_var"), Tensor::full([c], 1.0)),
        eps: BN_EPS,
        momentum: BN_MOMENTUM,
    }
}

fn add_linear(
    p: &mut Params,
    prefix: &str,
    fin: usize,
    fout: usize,
    rng: &mut SplitMix64,
) -> (ParamId, ParamId) {
    (
        p.add(&format!("{prefix}.weight"), uniform(&[fout, fin], fin, rng)),
        p.add(&format!("{prefix}.bias"), uniform(&[fout], fin, rng)),
    )
}

fn add_mlp(p: &mut Params, prefix: &str, fin: usize, rng: &mut SplitMix64) -> Mlp {
    Mlp {
        layers: [
            add_linear(p, &format!("{prefix}.mlp.0"), fin, 128, rng),
            add_linear(p, &format!("{prefix}.mlp.2"), 128, 128, rng),
            add_linear(p, &format!("{prefix}.regressor.0"), 128, 128, rng),
            add_linear(p, &format!("{prefix}.regressor.2"), 128, 6, rng),
        ],
    }
}

/// The name prefixes of the four modules, for per-module counts.
pub const MODULES: [&str; 4] = [
    "visual_encoder",
    "inertial_encoder",
    "pose_net",
    "inertial_decoder",
];

impl UlVio {
    /// A copy of the weights (every parameter and buffer, with its gradient and flags) with an
    /// empty tape: the way to run several adapters over one model, each on its own copy.
    ///
    /// An adapter writes its dictionary row into the visual BatchNorm parameters before each
    /// forward and keeps the forward's tape and scratch in the model's [`Graph`], so the model
    /// it runs is state of its own; only the frozen weights could be shared. They are
    /// 893,976 floats (3.6 MB) for this network, so a copy per adapter costs that once and
    /// keeps every adapter free of locks and of any way to reach another's state. The tape and scratch are not copied: they are rebuilt by the copy's
    /// first forward.
    pub fn clone_weights(&self) -> UlVio {
        UlVio {
            graph: Graph::new(self.graph.params.clone()),
            visual: self.visual.clone(),
            inertial: self.inertial.clone(),
            pose_net: self.pose_net,
            inertial_decoder: self.inertial_decoder,
            bn_counters: self.bn_counters.clone(),
        }
    }

    /// A freshly initialised network (PyTorch's default initialisation, from `seed`), with or
    /// without the inertial decoder.
    pub fn new(seed: u64, inertial_decoder: bool) -> Self {
        let mut rng = SplitMix64(seed);
        let mut p = Params::new();
        let mut counters = Vec::new();
        let layers = VISUAL_LAYERS
            .iter()
            .map(|&(name, cin, cout, k, s)| {
                let pre = format!("visual_encoder.{name}");
                let w = p.add(
                    &format!("{pre}.conv.weight"),
                    uniform(&[cout, cin, k, k], cin * k * k, &mut rng),
                );
                let bn = add_bn(&mut p, &format!("{pre}.norm"), cout);
                counters.push((format!("{pre}.norm"), 0));
                ConvBn {
                    w,
                    bn,
                    stride: s,
                    pad: k / 2,
                }
            })
            .collect();
        let (head_w, head_b) = add_linear(
            &mut p,
            "visual_encoder.visual_head",
            VISUAL_DIM,
            VISUAL_DIM,
            &mut rng,
        );
        let visual = VisualEncoder {
            layers,
            head_w,
            head_b,
        };
        let convs = [(6, 32, 0), (32, 64, 4), (64, 64, 8)]
            .iter()
            .map(|&(cin, cout, idx)| {
                let pre = "inertial_encoder.encoder_conv";
                let w = p.add(
                    &format!("{pre}.{idx}.weight"),
                    uniform(&[cout, cin, 3], cin * 3, &mut rng),
                );
                let b = p.add(
                    &format!("{pre}.{idx}.bias"),
                    uniform(&[cout], cin * 3, &mut rng),
                );
                let bn = add_bn(&mut p, &format!("{pre}.{}", idx + 1), cout);
                counters.push((format!("{pre}.{}", idx + 1), 0));
                Conv1dBn { w, b, bn }
            })
            .collect();
        let (proj_w, proj_b) = add_linear(
            &mut p,
            "inertial_encoder.proj",
            64 * IMU_LEN,
            INERTIAL_DIM,
            &mut rng,
        );
        let inertial = InertialEncoder {
            convs,
            proj_w,
            proj_b,
        };
        let pose_net = add_mlp(&mut p, "pose_net", VISUAL_DIM + INERTIAL_DIM, &mut rng);
        let inertial_decoder =
            inertial_decoder.then(|| add_mlp(&mut p, "inertial_decoder", INERTIAL_DIM, &mut rng));
        UlVio {
            graph: Graph::new(p),
            visual,
            inertial,
            pose_net,
            inertial_decoder,
            bn_counters: counters,
        }
    }

    /// The parameters.
    pub fn params(&self) -> &Params {
        &self.graph.params
    }

    /// The parameters, for writing.
    pub fn params_mut(&mut self) -> &mut Params {
        &mut self.graph.params
    }

    /// Multiplies the fused pose's translation by `s`, exactly: the rows `tx, ty, tz` of
    /// `D_f`'s last layer (weight and bias). A least-squares scale refitted on training
    /// drives takes out a systematic bias of the distances (`ulvio train --fit-scale`).
    pub fn scale_fused_translation(&mut self, s: f32) -> Result<(), ModelError> {
        if !(s.is_finite() && s > 0.0) {
            return Err(ModelError::Arg(format!(
                "translation scale {s} must be positive"
            )));
        }
        let (w, b) = self.pose_net.layers[3];
        let w = &mut self.graph.params.get_mut(w).value;
        let cols = w.numel() / 6;
        w.data_mut()[3 * cols..].iter_mut().for_each(|v| *v *= s);
        let b = &mut self.graph.params.get_mut(b).value;
        b.data_mut()[3..].iter_mut().for_each(|v| *v *= s);
        Ok(())
    }

    /// Trainable values in the module whose name prefix is `module` (see [`MODULES`]).
    pub fn module_count(&self, module: &str) -> usize {
        let pre = format!("{module}.");
        self.params()
            .iter()
            .filter(|(_, p)| !p.buffer && p.name.starts_with(&pre))
            .map(|(_, p)| p.value.numel())
            .sum()
    }

    /// The model as named tensors in state_dict order (parameters, buffers, counters).
    pub fn to_checkpoint(&self) -> Checkpoint {
        let mut tensors = Vec::new();
        for (_, p) in self.params().iter() {
            tensors.push((p.name.clone(), Value::F32(p.value.clone())));
            if let Some(pre) = p.name.strip_suffix(".running_var") {
                if let Some((_, c)) = self.bn_counters.iter().find(|(n, _)| n == pre) {
                    tensors.push((
                        format!("{pre}.num_batches_tracked"),
                        Value::I64 {
                            shape: vec![],
                            data: vec![*c],
                        },
                    ));
                }
            }
        }
        Checkpoint {
            tensors,
            ..Default::default()
        }
    }

    /// The model in a weights file, `.safetensors` (f32, f16 or bf16) or PyTorch `.pth`
    /// (feature `pth`), told apart by their first bytes: every tensor of the network under
    /// its PyTorch name, the inertial decoder if the file has one (the released checkpoint
    /// has none). Subnormal values are flushed to zero ([`UlVio::from_checkpoint`] reports
    /// how many).
    pub fn load(path: impl AsRef<std::path::Path>) -> Result<Self, ModelError> {
        let ck = crate::weights::read_checkpoint(path.as_ref())?;
        Ok(Self::from_checkpoint(&ck, InertialDecoderPolicy::Absent)?.0)
    }

    /// [`UlVio::load`] of a weights file's bytes (e.g. from `include_bytes!`).
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, ModelError> {
        let ck = crate::weights::parse_checkpoint(bytes, "<weights bytes>")?;
        Ok(Self::from_checkpoint(&ck, InertialDecoderPolicy::Absent)?.0)
    }

    /// Whether the model has the inertial decoder `D_i`, whose inertial-only pose the
    /// adaptation learns from (the released checkpoint has none; the embedded weights do).
    pub fn has_inertial_decoder(&self) -> bool {
        self.inertial_decoder.is_some()
    }

    /// Learnt parameters (weights, biases, BatchNorm gamma/beta; not the running
    /// statistics): 944,286 with the inertial decoder, 893,976 without.
    pub fn parameter_count(&self) -> usize {
        self.params()
            .iter()
            .filter(|(_, p)| !p.name.contains(".running_"))
            .map(|(_, p)| p.value.numel())
            .sum()
    }

    /// A model with the values of `ck`. Every tensor must be present with its shape, except the
    /// inertial decoder's, which `policy` decides about; anything else in `ck` is an error.
    /// Subnormal values are flushed to zero (counted in the report).
    pub fn from_checkpoint(
        ck: &Checkpoint,
        policy: InertialDecoderPolicy,
    ) -> Result<(Self, LoadReport), ModelError> {
        let has_decoder = ck
            .tensors
            .iter()
            .any(|(n, _)| n.starts_with("inertial_decoder."));
        let seed = match policy {
            InertialDecoderPolicy::Fresh(s) => s,
            InertialDecoderPolicy::Absent => 0,
        };
        let mut m = UlVio::new(seed, has_decoder || policy != InertialDecoderPolicy::Absent);
        let mut report = LoadReport {
            inertial_decoder_missing: !has_decoder,
            inertial_decoder_initialised: !has_decoder && m.inertial_decoder.is_some(),
            subnormals_flushed: 0,
        };
        let mut seen = std::collections::HashSet::new();
        for (name, v) in &ck.tensors {
            seen.insert(name.as_str());
            if let Some(pre) = name.strip_suffix(".num_batches_tracked") {
                let slot = m
                    .bn_counters
                    .iter_mut()
                    .find(|(n, _)| n == pre)
                    .ok_or_else(|| ModelError::Unexpected(name.clone()))?;
                slot.1 = match v {
                    Value::I64 { data, .. } if data.len() == 1 => data[0],
                    Value::F32(t) if t.numel() == 1 => t.data()[0] as i64,
                    _ => {
                        return Err(ModelError::BadTensor {
                            name: name.clone(),
                            msg: "expected one integer".into(),
                        })
                    }
                };
                continue;
            }
            let id = m
                .params()
                .id(name)
                .ok_or_else(|| ModelError::Unexpected(name.clone()))?;
            let Value::F32(t) = v else {
                return Err(ModelError::BadTensor {
                    name: name.clone(),
                    msg: "integer tensor where floats are expected".into(),
                });
            };
            let p = m.params_mut().get_mut(id);
            if t.dims() != p.value.dims() {
                return Err(ModelError::BadTensor {
                    name: name.clone(),
                    msg: format!("shape {:?}, the model wants {:?}", t.dims(), p.value.dims()),
                });
            }
            for (d, &v) in p.value.data_mut().iter_mut().zip(t.data()) {
                let flush = v.is_subnormal();
                report.subnormals_flushed += usize::from(flush);
                *d = if flush { 0.0f32.copysign(v) } else { v };
            }
        }
        for (_, p) in m.params().iter() {
            let fresh_decoder =
                report.inertial_decoder_initialised && p.name.starts_with("inertial_decoder.");
            if !fresh_decoder && !seen.contains(p.name.as_str()) {
                return Err(ModelError::Missing {
                    name: p.name.clone(),
                    shape: p.value.dims().to_vec(),
                });
            }
        }
        Ok((m, report))
    }

    /// Checks a pair `[N, 6, H, W]` and an IMU window `[N, 11, 6]`; returns `(N, H, W)`.
    pub fn check_inputs(pair: Shape, imu: Shape) -> Result<(usize, usize, usize), ModelError> {
        let d = pair.dims();
        if d.len() != 4 || d[1] != 6 || d[2] < MIN_SIDE || d[3] < MIN_SIDE || d[0] == 0 {
            return Err(ModelError::Arg(format!(
                "frame pair must be [N, 6, H, W] with H, W >= {MIN_SIDE}, got {pair}"
            )));
        }
        if imu.dims() != [d[0], IMU_LEN, IMU_CH] {
            return Err(ModelError::Arg(format!(
                "IMU window must be [{}, {IMU_LEN}, {IMU_CH}], got {imu}",
                d[0]
            )));
        }
        Ok((d[0], d[2], d[3]))
    }

    /// conv1 of the visual encoder, before its BatchNorm: `o1`.
    pub fn conv1(&mut self, pair: Var) -> Result<Var, ModelError> {
        let l = self.visual.layers[0];
        let w = self.graph.param(l.w);
        Ok(self.graph.conv2d(pair, w, l.stride, l.pad)?)
    }

    /// BatchNorm (with `bn`'s parameters) and LeakyReLU of a conv output.
    pub fn bn_act(&mut self, x: Var, bn: BnParams, mode: BnMode) -> Result<Var, ModelError> {
        Ok(self.graph.batch_norm_act(x, bn, mode, Some(LEAKY))?)
    }

    /// The ddf from `o1` and `i2`: `[mean(o1), std(o1), mean(i2), std(i2)]`, `[N, 32]`.
    pub fn ddf(&mut self, o1: Var, i2: Var) -> Result<Var, ModelError> {
        let a = self.graph.mean_std(o1)?;
        let b = self.graph.mean_std(i2)?;
        Ok(self.graph.concat(a, b)?)
    }

    /// The visual encoder from `i2` (conv1's activation) on: conv2 .. conv6, pool, head.
    pub fn visual_rest(&mut self, i2: Var, mode: BnMode) -> Result<Var, ModelError> {
        let mut h = i2;
        for i in 1..self.visual.layers.len() {
            let l = self.visual.layers[i];
            let w = self.graph.param(l.w);
            h = self
                .graph
                .conv2d_bn_act(h, w, (l.stride, l.pad), l.bn, mode, Some(LEAKY))?;
        }
        let h = self.graph.avg_pool(h)?;
        let (w, b) = (
            self.graph.param(self.visual.head_w),
            self.graph.param(self.visual.head_b),
        );
        Ok(self.graph.linear(h, w, Some(b))?)
    }

    /// The inertial encoder of `imu [N, 11, 6]`: `[N, 128]`.
    pub fn inertial_feature(&mut self, imu: Var, mode: BnMode) -> Result<Var, ModelError> {
        let n = self.graph.value(imu).dims()[0];
        let mut h = self.graph.transpose(imu)?;
        for j in 0..self.inertial.convs.len() {
            let c = self.inertial.convs[j];
            let (w, b) = (self.graph.param(c.w), self.graph.param(c.b));
            h = self.graph.conv1d(h, w, 1, 1)?;
            h = self.graph.channel_bias(h, b)?;
            h = self.bn_act(h, c.bn, mode)?;
        }
        let h = self.graph.reshape(h, [n, 64 * IMU_LEN])?;
        let (w, b) = (
            self.graph.param(self.inertial.proj_w),
            self.graph.param(self.inertial.proj_b),
        );
        Ok(self.graph.linear(h, w, Some(b))?)
    }

    /// A pose decoder on `f`; dropout after `mlp.2` when `dropout` gives a seed.
    pub fn decode(&mut self, mlp: Mlp, f: Var, dropout: Option<u64>) -> Result<Var, ModelError> {
        let g = &mut self.graph;
        let lin = |g: &mut Graph, x: Var, (w, b): (ParamId, ParamId)| -> Result<Var, ModelError> {
            let (w, b) = (g.param(w), g.param(b));
            Ok(g.linear(x, w, Some(b))?)
        };
        let h = lin(g, f, mlp.layers[0])?;
        let h = g.leaky_relu(h, LEAKY)?;
        let mut h = lin(g, h, mlp.layers[1])?;
        if let Some(seed) = dropout {
            h = g.dropout(h, DROPOUT, seed)?;
        }
        let h = lin(g, h, mlp.layers[2])?;
        let h = g.leaky_relu(h, LEAKY)?;
        lin(g, h, mlp.layers[3])
    }

    /// The whole forward of `pair [N, 6, H, W]` and `imu [N, 11, 6]` (already on the tape, e.g.
    /// from `graph.input_with`). Call `graph.reset()` first to reuse the tape's buffers.
    pub fn forward(
        &mut self,
        pair: Var,
        imu: Var,
        opts: ForwardOpts,
    ) -> Result<Outputs, ModelError> {
        Self::check_inputs(
            self.graph.value(pair).shape(),
            self.graph.value(imu).shape(),
        )?;
        let o1 = self.conv1(pair)?;
        self.forward_from_conv1(o1, imu, opts)
    }

    /// The forward from conv1's output `o1 [N, 8, H/2, W/2]` on: for callers that compute conv1
    /// themselves (its weight frozen and its input needing no gradient, as in the adaptation,
    /// `o1` can enter the tape as a leaf and the frame pair need not be copied in).
    pub fn forward_from_conv1(
        &mut self,
        o1: Var,
        imu: Var,
        opts: ForwardOpts,
    ) -> Result<Outputs, ModelError> {
        if opts.bn == BnMode::Train {
            self.bn_counters.iter_mut().for_each(|(_, c)| *c += 1);
        }
        let i2 = self.bn_act(o1, self.visual.layers[0].bn, opts.bn)?;
        let ddf = if opts.ddf {
            Some(self.ddf(o1, i2)?)
        } else {
            None
        };
        let v = self.visual_rest(i2, opts.bn)?;
        let i = self.inertial_feature(imu, opts.bn)?;
        let f = self.graph.concat(v, i)?;
        let pose_fused = self.decode(self.pose_net, f, opts.dropout)?;
        let pose_inertial = match self.inertial_decoder {
            Some(d) => Some(self.decode(d, i, opts.dropout.map(|s| s ^ 0x5EED))?),
            None => None,
        };
        Ok(Outputs {
            pose_fused,
            pose_inertial,
            visual_feature: v,
            inertial_feature: i,
            conv1_out: o1,
            conv1_act: i2,
            ddf,
        })
    }

    /// The names of the visual encoder's BatchNorm gamma/beta, the parameters the adaptation
    /// changes (1,700 values).
    pub fn visual_bn_params(&self) -> Vec<ParamId> {
        self.visual
            .layers
            .iter()
            .flat_map(|l| [l.bn.gamma, l.bn.beta])
            .collect()
    }
}

/// The pose loss: `mean_j(||v - v_hat||^2 + alpha ||phi - phi_hat||^2)` with rotation first in
/// the 6-vector (`[rx, ry, rz, tx, ty, tz]`).
pub fn pose_loss(g: &mut Graph, pred: Var, target: Var, alpha: f32) -> Result<Var, ModelError> {
    Ok(g.weighted_sq_err(pred, target, &[alpha, alpha, alpha, 1.0, 1.0, 1.0])?)
}

/// alpha of the spec's losses.
pub const ALPHA: f32 = 100.0;
