//! The tape: every op appends a node holding its output; `backward` walks the nodes in reverse.
//!
//! A graph is re-run by [`Graph::reset`] and the same calls again: node `i` reuses node `i`'s
//! buffers from the last run, so once warm a forward and backward allocate nothing.
//! Buffers are moved out of the graph while an op writes them (`std::mem::take`, which costs
//! nothing), so ops read everything else through plain shared borrows.

use crate::{ParamId, Params};
use std::mem::take;
use tensor::batchnorm::{batch_norm_backward, batch_norm_eval, batch_norm_train, eval_affine};
use tensor::conv::{
    conv2d_backward_input, conv2d_backward_weight, conv2d_forward_fused_raw, conv2d_forward_keyed,
    Conv2dGeom, Epilogue,
};
use tensor::{dropout, elementwise as ew, layout, linear, reduce};
use tensor::{Result, Scratch, Shape, Tensor, TensorError, WeightKey};

/// A value in the graph: a node's output or a parameter.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Var {
    /// Node `i` of the tape (an input or an op's output), numbered in recording order since the
    /// last reset.
    Node(usize),
    /// A parameter of the graph's [`Params`], read in place.
    Param(ParamId),
}

/// BatchNorm mode: batch statistics (and running-statistics update) or running statistics.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BnMode {
    /// Normalise with the batch's statistics (biased variance) and move the running statistics
    /// towards them.
    Train,
    /// Normalise with the running statistics, leaving them unchanged.
    Eval,
}

/// A BatchNorm layer's parameters and buffers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BnParams {
    /// Per-channel scale, shape `[C]`.
    pub gamma: ParamId,
    /// Per-channel shift, shape `[C]`.
    pub beta: ParamId,
    /// Running per-channel mean `[C]`, a buffer updated in [`BnMode::Train`].
    pub running_mean: ParamId,
    /// Running per-channel unbiased variance `[C]`, a buffer updated in [`BnMode::Train`].
    pub running_var: ParamId,
    /// Added to the variance before its square root (PyTorch's default is 1e-5).
    pub eps: f32,
    /// Weight of the batch statistics in the running update (PyTorch's default is 0.1):
    /// `running = (1 - momentum) * running + momentum * batch`.
    pub momentum: f32,
}

#[derive(Clone, Copy, Debug)]
enum Op {
    Leaf,
    Conv {
        x: Var,
        w: Var,
        g: Conv2dGeom,
    },
    Linear {
        x: Var,
        w: Var,
        b: Option<Var>,
        n: usize,
        fin: usize,
        fout: usize,
    },
    BatchNorm {
        x: Var,
        bn: BnParams,
        mode: BnMode,
        act: Option<f32>,
    },
    LeakyRelu {
        x: Var,
        slope: f32,
    },
    AvgPool {
        x: Var,
    },
    Concat {
        a: Var,
        b: Var,
    },
    Add {
        a: Var,
        b: Var,
    },
    Mul {
        a: Var,
        b: Var,
    },
    Scale {
        x: Var,
        s: f32,
    },
    ChannelBias {
        x: Var,
        b: Var,
    },
    MeanStd {
        x: Var,
    },
    Dropout {
        x: Var,
    },
    Reshape {
        x: Var,
    },
    Transpose {
        x: Var,
    },
    Sum {
        x: Var,
    },
    WeightedSqErr {
        pred: Var,
        target: Var,
    },
}

#[derive(Debug)]
struct Node {
    op: Op,
    value: Tensor,
    grad: Tensor,
    /// Saved for the backward: BatchNorm mean, dropout mask, MeanStd mean, loss weights.
    aux: Tensor,
    /// BatchNorm invstd, MeanStd std.
    aux2: Tensor,
    needs_grad: bool,
    /// During a backward: `grad` is sized but holds nothing yet (zeroed only when its first
    /// writer adds rather than stores).
    unwritten: bool,
}

/// Parameters plus the tape of the current forward.
#[derive(Debug, Default)]
pub struct Graph {
    /// The model's parameters and buffers.
    pub params: Params,
    nodes: Vec<Node>,
    len: usize,
    scratch: Scratch,
}

fn shape_err<T>(op: &'static str, msg: String) -> Result<T> {
    Err(TensorError::Shape { op, msg })
}

impl Graph {
    /// A graph over `params`.
    pub fn new(params: Params) -> Self {
        Graph {
            params,
            ..Default::default()
        }
    }

    /// Starts a new forward, keeping every buffer for reuse.
    pub fn reset(&mut self) {
        self.len = 0;
    }

    /// The number of nodes recorded since the last reset.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether nothing was recorded since the last reset.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Bytes of every node buffer and the scratch, for memory reports.
    pub fn buffer_bytes(&self) -> usize {
        let t = |t: &Tensor| 4 * t.numel();
        self.nodes
            .iter()
            .map(|n| t(&n.value) + t(&n.grad) + t(&n.aux) + t(&n.aux2))
            .sum::<usize>()
            + self.scratch.bytes()
    }

    /// The parameter `id` as a graph value.
    pub fn param(&self, id: ParamId) -> Var {
        Var::Param(id)
    }

    /// The value of `v`.
    pub fn value(&self, v: Var) -> &Tensor {
        match v {
            Var::Node(i) => &self.nodes[i].value,
            Var::Param(p) => &self.params.get(p).value,
        }
    }

    /// The gradient of `v` from the last backward (a parameter's accumulates across backwards).
    pub fn grad(&self, v: Var) -> Option<&Tensor> {
        match v {
            Var::Node(i) if self.nodes[i].needs_grad && i < self.len => Some(&self.nodes[i].grad),
            Var::Param(p) if self.params.get(p).has_grad => Some(&self.params.get(p).grad),
            _ => None,
        }
    }

    fn needs_grad(&self, v: Var) -> bool {
        match v {
            Var::Node(i) => self.nodes[i].needs_grad,
            Var::Param(p) => self.params.get(p).requires_grad,
        }
    }

    fn shape(&self, v: Var) -> Shape {
        self.value(v).shape()
    }

    /// Appends a node whose value buffer (shape `shape`) is handed to `fill` to compute.
    fn push(
        &mut self,
        op: Op,
        shape: Shape,
        inputs: &[Var],
        fill: impl FnOnce(&Self, &mut Node, &mut Scratch) -> Result<()>,
    ) -> Result<Var> {
        let needs_grad = inputs.iter().any(|&v| self.needs_grad(v));
        let i = self.len;
        if i == self.nodes.len() {
            self.nodes.push(Node {
                op,
                value: Tensor::default(),
                grad: Tensor::default(),
                aux: Tensor::default(),
                aux2: Tensor::default(),
                needs_grad,
                unwritten: false,
            });
        }
        let mut node = take(&mut self.nodes[i]);
        node.op = op;
        node.needs_grad = needs_grad;
        node.value.reset_for_overwrite(shape);
        let mut scratch = take(&mut self.scratch);
        let r = fill(self, &mut node, &mut scratch);
        self.scratch = scratch;
        self.nodes[i] = node;
        r?;
        self.len += 1;
        Ok(Var::Node(i))
    }

    /// A leaf holding a copy of `t`; `requires_grad` asks for its gradient.
    pub fn input(&mut self, t: &Tensor, requires_grad: bool) -> Result<Var> {
        self.input_with(t.shape(), requires_grad, |d| d.copy_from_slice(t.data()))
    }

    /// A leaf of `shape` whose values `fill` writes in place (no copy of the caller's data).
    pub fn input_with(
        &mut self,
        shape: Shape,
        requires_grad: bool,
        fill: impl FnOnce(&mut [f32]),
    ) -> Result<Var> {
        let v = self.push(Op::Leaf, shape, &[], |_, n, _| {
            fill(n.value.data_mut());
            Ok(())
        })?;
        if let Var::Node(i) = v {
            self.nodes[i].needs_grad = requires_grad;
        }
        Ok(v)
    }

    /// A leaf of `shape` computed by `fill` from the parameters, with the graph's scratch: e.g.
    /// a frozen first layer run outside the tape, so that its input never enters it.
    pub fn input_from_params(
        &mut self,
        shape: Shape,
        fill: impl FnOnce(&Params, &mut [f32], &mut Scratch) -> Result<()>,
    ) -> Result<Var> {
        let v = self.push(Op::Leaf, shape, &[], |gr, n, s| {
            fill(&gr.params, n.value.data_mut(), s)
        })?;
        if let Var::Node(i) = v {
            self.nodes[i].needs_grad = false;
        }
        Ok(v)
    }

    /// 2-D convolution, no bias, of `x [N, Cin, H, W]` with `w [Cout, Cin, kh, kw]`.
    pub fn conv2d(&mut self, x: Var, w: Var, stride: usize, pad: usize) -> Result<Var> {
        let g = Conv2dGeom::new(self.shape(x), self.shape(w), [stride, stride], [pad, pad])?;
        self.conv(x, w, g)
    }

    /// 1-D convolution, no bias, of `x [N, Cin, L]` with `w [Cout, Cin, k]`.
    pub fn conv1d(&mut self, x: Var, w: Var, stride: usize, pad: usize) -> Result<Var> {
        let g = Conv2dGeom::conv1d(self.shape(x), self.shape(w), stride, pad)?;
        let v = self.conv(x, w, g)?;
        if let Var::Node(i) = v {
            self.nodes[i].value.reshape([g.n, g.cout, g.ow])?;
        }
        Ok(v)
    }

    fn conv(&mut self, x: Var, w: Var, g: Conv2dGeom) -> Result<Var> {
        let key = self.weight_key(w);
        self.push(Op::Conv { x, w, g }, g.out_shape(), &[x, w], |gr, n, s| {
            conv2d_forward_keyed(
                &g,
                gr.value(x).data(),
                (gr.value(w).data(), key),
                n.value.data_mut(),
                s,
            )
        })
    }

    /// `x [N, in] W^T + b`, `w [out, in]`, `b [out]`.
    pub fn linear(&mut self, x: Var, w: Var, b: Option<Var>) -> Result<Var> {
        let (xs, ws) = (self.shape(x), self.shape(w));
        if xs.rank() != 2 || ws.rank() != 2 || xs.dim(1) != ws.dim(1) {
            return shape_err(
                "linear",
                format!("input {xs} and weight {ws} do not fit [N, in] x [out, in]"),
            );
        }
        let (n, fin, fout) = (xs.dim(0), xs.dim(1), ws.dim(0));
        let inputs: &[Var] = match b {
            Some(b) => &[x, w, b],
            None => &[x, w],
        };
        self.push(
            Op::Linear {
                x,
                w,
                b,
                n,
                fin,
                fout,
            },
            Shape::from([n, fout]),
            inputs,
            |gr, nd, _| {
                let b = b.map(|b| gr.value(b).data());
                linear::linear_forward(
                    gr.value(x).data(),
                    n,
                    fin,
                    gr.value(w).data(),
                    fout,
                    b,
                    nd.value.data_mut(),
                )
            },
        )
    }

    /// BatchNorm over `[N, C, ...]`. In [`BnMode::Train`] it normalises with the batch
    /// statistics and updates the running statistics (PyTorch's semantics).
    pub fn batch_norm(&mut self, x: Var, bn: BnParams, mode: BnMode) -> Result<Var> {
        self.batch_norm_act(x, bn, mode, None)
    }

    /// A convolution (as [`Graph::conv2d`]) followed by [`Graph::batch_norm_act`]: the same
    /// two nodes, values and backward, to the bit. In [`BnMode::Eval`] the convolution applies
    /// the BatchNorm and activation as it stores its output (and keeps its own output for the
    /// backward), instead of a pass of their own over it.
    #[allow(clippy::too_many_arguments)]
    pub fn conv2d_bn_act(
        &mut self,
        x: Var,
        w: Var,
        (stride, pad): (usize, usize),
        bn: BnParams,
        mode: BnMode,
        slope: Option<f32>,
    ) -> Result<Var> {
        if mode != BnMode::Eval {
            let h = self.conv2d(x, w, stride, pad)?;
            return self.batch_norm_act(h, bn, mode, slope);
        }
        let g = Conv2dGeom::new(self.shape(x), self.shape(w), [stride, stride], [pad, pad])?;
        let key = self.weight_key(w);
        let c = g.cout;
        let conv = self.push(Op::Conv { x, w, g }, g.out_shape(), &[x, w], |gr, n, s| {
            let p = |id: ParamId| gr.params.get(id).value.data();
            let (gamma, beta, rm, rv) = (
                p(bn.gamma),
                p(bn.beta),
                p(bn.running_mean),
                p(bn.running_var),
            );
            // The epilogue's scale and shift, then the activation, held in the node's spare
            // buffers until the BatchNorm node takes the activation as its value.
            n.aux2.reset_for_overwrite(Shape::from([2 * c]));
            let (scale, shift) = n.aux2.data_mut().split_at_mut(c);
            eval_affine(gamma, beta, rm, rv, bn.eps, scale, shift)?;
            n.aux.reset_for_overwrite(g.out_shape());
            let ep = Epilogue {
                scale,
                shift,
                slope,
            };
            conv2d_forward_fused_raw(
                &g,
                gr.value(x).data(),
                (gr.value(w).data(), key),
                (n.value.data_mut(), n.aux.data_mut()),
                s,
                &ep,
            )
        })?;
        self.batch_norm_node(conv, bn, mode, slope, true)
    }

    /// The name of a parameter's weights for the direct kernel's kept copy (by slot and
    /// version, so that the copy is kept while they do not change: adaptation, inference).
    fn weight_key(&self, w: Var) -> Option<WeightKey> {
        match w {
            Var::Param(p) => Some(WeightKey {
                slot: p.0,
                version: self.params.get(p).version(),
            }),
            Var::Node(_) => None,
        }
    }

    /// BatchNorm followed, when `slope` is given, by LeakyReLU of that slope: one node, one
    /// pass forward, and the activation's backward folded into BatchNorm's.
    pub fn batch_norm_act(
        &mut self,
        x: Var,
        bn: BnParams,
        mode: BnMode,
        slope: Option<f32>,
    ) -> Result<Var> {
        self.batch_norm_node(x, bn, mode, slope, false)
    }

    /// [`Graph::batch_norm_act`]; with `computed`, `x` is a convolution node of
    /// [`Graph::conv2d_bn_act`] that has computed the eval-mode values already.
    fn batch_norm_node(
        &mut self,
        x: Var,
        bn: BnParams,
        mode: BnMode,
        slope: Option<f32>,
        computed: bool,
    ) -> Result<Var> {
        let shape = self.shape(x);
        let (_, c, _) = shape.ncs("batch_norm")?;
        let (g, b) = (Var::Param(bn.gamma), Var::Param(bn.beta));
        // Running statistics are written in training mode: move them out while the op runs.
        let mut rm = take(&mut self.params.get_mut(bn.running_mean).value);
        let mut rv = take(&mut self.params.get_mut(bn.running_var).value);
        let r = self.push(
            Op::BatchNorm {
                x,
                bn,
                mode,
                act: slope,
            },
            shape,
            &[x, g, b],
            |gr, n, _| {
                let (gamma, beta, xv) =
                    (gr.value(g).data(), gr.value(b).data(), gr.value(x).data());
                n.aux.reset_for_overwrite(Shape::from([c]));
                n.aux2.reset_for_overwrite(Shape::from([c]));
                match mode {
                    BnMode::Train => batch_norm_train(
                        xv,
                        shape,
                        gamma,
                        beta,
                        rm.data_mut(),
                        rv.data_mut(),
                        bn.eps,
                        bn.momentum,
                        slope,
                        n.value.data_mut(),
                        n.aux.data_mut(),
                        n.aux2.data_mut(),
                    ),
                    BnMode::Eval => {
                        if rm.numel() != c || rv.numel() != c {
                            return shape_err(
                                "batch_norm",
                                format!(
                                    "running statistics of {} and {} values for {c} channels",
                                    rm.numel(),
                                    rv.numel()
                                ),
                            );
                        }
                        n.aux.data_mut().copy_from_slice(rm.data());
                        n.aux2
                            .data_mut()
                            .iter_mut()
                            .zip(rv.data())
                            .for_each(|(o, &v)| *o = 1.0 / (v + bn.eps).sqrt());
                        if computed {
                            return Ok(());
                        }
                        batch_norm_eval(
                            xv,
                            shape,
                            gamma,
                            beta,
                            rm.data(),
                            rv.data(),
                            bn.eps,
                            slope,
                            n.value.data_mut(),
                        )
                    }
                }
            },
        );
        self.params.get_mut(bn.running_mean).value = rm;
        self.params.get_mut(bn.running_var).value = rv;
        if let (true, Ok(Var::Node(i)), Var::Node(from)) = (computed, &r, x) {
            // The convolution's epilogue wrote this node's values: take them (a swap of
            // buffers, no copy; the convolution's spare buffer gets this one's for the next run).
            let (lo, hi) = self.nodes.split_at_mut(*i);
            std::mem::swap(&mut hi[0].value, &mut lo[from].aux);
        }
        r
    }

    /// LeakyReLU with negative slope `slope`.
    pub fn leaky_relu(&mut self, x: Var, slope: f32) -> Result<Var> {
        self.push(
            Op::LeakyRelu { x, slope },
            self.shape(x),
            &[x],
            |gr, n, _| ew::leaky_relu(gr.value(x).data(), slope, n.value.data_mut()),
        )
    }

    /// Global average pool `[N, C, ...]` to `[N, C]`.
    pub fn avg_pool(&mut self, x: Var) -> Result<Var> {
        let (n, c, s) = self.shape(x).ncs("avg_pool")?;
        self.push(Op::AvgPool { x }, Shape::from([n, c]), &[x], |gr, nd, _| {
            reduce::global_avg_pool(gr.value(x).data(), n, c, s, nd.value.data_mut())
        })
    }

    /// Concatenation on the channel axis (axis 1) of two `[N, C, ...]` values.
    pub fn concat(&mut self, a: Var, b: Var) -> Result<Var> {
        let (sa, sb) = (self.shape(a), self.shape(b));
        let (n, ca, s) = sa.ncs("concat")?;
        let (nb, cb, s2) = sb.ncs("concat")?;
        if n != nb || s != s2 || sa.dims()[2..] != sb.dims()[2..] {
            return shape_err(
                "concat",
                format!("{sa} and {sb} differ off the channel axis"),
            );
        }
        let mut d = [0usize; tensor::MAX_RANK];
        d[..sa.rank()].copy_from_slice(sa.dims());
        d[1] = ca + cb;
        self.push(
            Op::Concat { a, b },
            Shape::new(&d[..sa.rank()])?,
            &[a, b],
            |gr, nd, _| {
                layout::concat_channels(
                    gr.value(a).data(),
                    ca,
                    gr.value(b).data(),
                    cb,
                    n,
                    s,
                    nd.value.data_mut(),
                )
            },
        )
    }

    fn same_shape(&self, op: &'static str, a: Var, b: Var) -> Result<Shape> {
        let (sa, sb) = (self.shape(a), self.shape(b));
        if sa != sb {
            return shape_err(op, format!("shapes {sa} and {sb} differ"));
        }
        Ok(sa)
    }

    /// `a + b`, same shapes.
    pub fn add(&mut self, a: Var, b: Var) -> Result<Var> {
        let s = self.same_shape("add", a, b)?;
        self.push(Op::Add { a, b }, s, &[a, b], |gr, n, _| {
            ew::add(gr.value(a).data(), gr.value(b).data(), n.value.data_mut())
        })
    }

    /// `a * b` elementwise, same shapes.
    pub fn mul(&mut self, a: Var, b: Var) -> Result<Var> {
        let s = self.same_shape("mul", a, b)?;
        self.push(Op::Mul { a, b }, s, &[a, b], |gr, n, _| {
            ew::mul(gr.value(a).data(), gr.value(b).data(), n.value.data_mut())
        })
    }

    /// `s * x`.
    pub fn scale(&mut self, x: Var, s: f32) -> Result<Var> {
        self.push(Op::Scale { x, s }, self.shape(x), &[x], |gr, n, _| {
            n.value
                .data_mut()
                .iter_mut()
                .zip(gr.value(x).data())
                .for_each(|(o, &v)| *o = s * v);
            Ok(())
        })
    }

    /// Adds `b [C]` to every value of channel `c` of `x [N, C, ...]` (a Conv1d bias).
    pub fn channel_bias(&mut self, x: Var, b: Var) -> Result<Var> {
        let (_, c, s) = self.shape(x).ncs("channel_bias")?;
        self.push(
            Op::ChannelBias { x, b },
            self.shape(x),
            &[x, b],
            |gr, n, _| {
                n.value.data_mut().copy_from_slice(gr.value(x).data());
                ew::add_channel_bias(n.value.data_mut(), c, s, gr.value(b).data())
            },
        )
    }

    /// Per-channel mean and population std of `x [N, C, ...]` over the rest: `[N, 2C]`, means
    /// first (the ddf's layout).
    pub fn mean_std(&mut self, x: Var) -> Result<Var> {
        let (n, c, s) = self.shape(x).ncs("mean_std")?;
        self.push(
            Op::MeanStd { x },
            Shape::from([n, 2 * c]),
            &[x],
            |gr, nd, _| {
                nd.aux.reset_for_overwrite(Shape::from([n, c]));
                nd.aux2.reset_for_overwrite(Shape::from([n, c]));
                reduce::channel_mean_std(
                    gr.value(x).data(),
                    n,
                    c,
                    s,
                    nd.aux.data_mut(),
                    nd.aux2.data_mut(),
                )?;
                for ((row, m), sd) in nd
                    .value
                    .data_mut()
                    .chunks_exact_mut(2 * c)
                    .zip(nd.aux.data().chunks_exact(c))
                    .zip(nd.aux2.data().chunks_exact(c))
                {
                    row[..c].copy_from_slice(m);
                    row[c..].copy_from_slice(sd);
                }
                Ok(())
            },
        )
    }

    /// Training-mode dropout: zeroes each value with probability `p` (mask from `seed`) and
    /// scales the rest by `1 / (1 - p)`.
    pub fn dropout(&mut self, x: Var, p: f32, seed: u64) -> Result<Var> {
        self.push(Op::Dropout { x }, self.shape(x), &[x], |gr, n, _| {
            n.aux.reset_for_overwrite(gr.shape(x));
            dropout::dropout_mask(p, seed, n.aux.data_mut())?;
            ew::mul(gr.value(x).data(), n.aux.data(), n.value.data_mut())
        })
    }

    /// The same values under another shape of the same element count.
    pub fn reshape(&mut self, x: Var, shape: impl Into<Shape>) -> Result<Var> {
        let shape = shape.into();
        if shape.numel() != self.shape(x).numel() {
            return shape_err("reshape", format!("{} to {shape}", self.shape(x)));
        }
        self.push(Op::Reshape { x }, shape, &[x], |gr, n, _| {
            n.value.data_mut().copy_from_slice(gr.value(x).data());
            Ok(())
        })
    }

    /// `[N, R, C]` to `[N, C, R]`.
    pub fn transpose(&mut self, x: Var) -> Result<Var> {
        let s = self.shape(x);
        if s.rank() != 3 {
            return shape_err("transpose", format!("needs [N, R, C], got {s}"));
        }
        let (n, r, c) = (s.dim(0), s.dim(1), s.dim(2));
        self.push(
            Op::Transpose { x },
            Shape::from([n, c, r]),
            &[x],
            |gr, nd, _| {
                layout::transpose_last2(gr.value(x).data(), n, r, c, nd.value.data_mut(), false)
            },
        )
    }

    /// The sum of every value, as a scalar `[1]`.
    pub fn sum(&mut self, x: Var) -> Result<Var> {
        self.push(Op::Sum { x }, Shape::from([1]), &[x], |gr, n, _| {
            n.value.data_mut()[0] =
                gr.value(x).data().iter().map(|&v| v as f64).sum::<f64>() as f32;
            Ok(())
        })
    }

    /// `mean_n sum_d w_d (pred[n, d] - target[n, d])^2`, a scalar: the UL-VIO pose loss with
    /// `w = [alpha, alpha, alpha, 1, 1, 1]`.
    pub fn weighted_sq_err(&mut self, pred: Var, target: Var, w: &[f32]) -> Result<Var> {
        let s = self.same_shape("weighted_sq_err", pred, target)?;
        if s.rank() != 2 || s.dim(1) != w.len() {
            return shape_err("weighted_sq_err", format!("{s} for {} weights", w.len()));
        }
        let d = w.len();
        self.push(
            Op::WeightedSqErr { pred, target },
            Shape::from([1]),
            &[pred, target],
            |gr, n, _| {
                n.aux.reset_for_overwrite(Shape::from([d]));
                n.aux.data_mut().copy_from_slice(w);
                let (p, t) = (gr.value(pred).data(), gr.value(target).data());
                let sum: f64 = p
                    .chunks_exact(d)
                    .zip(t.chunks_exact(d))
                    .map(|(pr, tr)| {
                        (0..d)
                            .map(|j| (w[j] * (pr[j] - tr[j]).powi(2)) as f64)
                            .sum::<f64>()
                    })
                    .sum();
                n.value.data_mut()[0] = (sum / s.dim(0) as f64) as f32;
                Ok(())
            },
        )
    }
}

impl Default for Node {
    fn default() -> Self {
        Node {
            op: Op::Leaf,
            value: Tensor::default(),
            grad: Tensor::default(),
            aux: Tensor::default(),
            aux2: Tensor::default(),
            needs_grad: false,
            unwritten: false,
        }
    }
}

/// Where a gradient goes: a node's or a parameter's buffer, moved out while it is written.
impl Graph {
    /// `v`'s gradient buffer, to add into.
    fn take_grad(&mut self, v: Var) -> Option<Tensor> {
        let (mut g, unwritten) = self.take_grad_unwritten(v)?;
        if unwritten {
            g.reset_zeroed(g.shape());
        }
        Some(g)
    }

    /// `v`'s gradient buffer, and whether nothing has been written to it yet in this backward
    /// (then the caller stores all of it instead of adding).
    fn take_grad_unwritten(&mut self, v: Var) -> Option<(Tensor, bool)> {
        if !self.needs_grad(v) {
            return None;
        }
        Some(match v {
            Var::Node(i) => {
                let n = &mut self.nodes[i];
                (
                    take(&mut n.grad),
                    std::mem::replace(&mut n.unwritten, false),
                )
            }
            Var::Param(p) => {
                let prm = self.params.get_mut(p);
                if prm.grad.shape() != prm.value.shape() {
                    prm.grad.reset_zeroed(prm.value.shape());
                }
                prm.has_grad = true;
                (take(&mut prm.grad), false)
            }
        })
    }

    fn put_grad(&mut self, v: Var, g: Tensor) {
        match v {
            Var::Node(i) => self.nodes[i].grad = g,
            Var::Param(p) => self.params.get_mut(p).grad = g,
        }
    }

    /// Runs `f(graph, grad_of_v)` if `v` wants a gradient; `f` adds its contribution.
    fn accumulate(
        &mut self,
        v: Var,
        f: impl FnOnce(&Self, &mut [f32], &mut Scratch) -> Result<()>,
    ) -> Result<()> {
        self.with_grad(v, false, |gr, g, _, s| f(gr, g, s))
    }

    /// [`Graph::accumulate`] for ops that can also store: `f(graph, grad_of_v, store, ..)`
    /// overwrites the whole buffer when `store` (nothing has been written to it yet), else adds.
    fn accumulate_or_store(
        &mut self,
        v: Var,
        f: impl FnOnce(&Self, &mut [f32], bool, &mut Scratch) -> Result<()>,
    ) -> Result<()> {
        self.with_grad(v, true, f)
    }

    /// `f(graph, grad_of_v, store, scratch)` if `v` wants a gradient, `store` telling that
    /// nothing has been written to the buffer yet; unless `can_store`, such a buffer is zeroed
    /// first and `store` is false.
    fn with_grad(
        &mut self,
        v: Var,
        can_store: bool,
        f: impl FnOnce(&Self, &mut [f32], bool, &mut Scratch) -> Result<()>,
    ) -> Result<()> {
        let Some((mut g, unwritten)) = self.take_grad_unwritten(v) else {
            return Ok(());
        };
        if unwritten && !can_store {
            g.reset_zeroed(g.shape());
        }
        let mut scratch = take(&mut self.scratch);
        let r = f(self, g.data_mut(), unwritten && can_store, &mut scratch);
        self.scratch = scratch;
        self.put_grad(v, g);
        r
    }

    /// Back-propagates from the scalar `loss`: fills the gradient of every node on a path from
    /// a value that wants one, and adds into the gradients of parameters that require them.
    /// Conv weight gradients of frozen weights, and input gradients no one wants, are skipped.
    pub fn backward(&mut self, loss: Var) -> Result<()> {
        let Var::Node(top) = loss else {
            return shape_err(
                "backward",
                "the loss is a parameter, not a computed value".into(),
            );
        };
        if top >= self.len || self.nodes[top].value.numel() != 1 {
            return shape_err(
                "backward",
                format!(
                    "the loss must be a scalar node of this run, got shape {}",
                    self.nodes[top].value.shape()
                ),
            );
        }
        // Sized, not zeroed: a buffer is zeroed when its first writer adds into it, or when no
        // one has written it by the time its node's turn comes.
        for n in &mut self.nodes[..=top] {
            if n.needs_grad {
                n.grad.reset_for_overwrite(n.value.shape());
                n.unwritten = true;
            }
        }
        if !self.nodes[top].needs_grad {
            return Ok(());
        }
        self.nodes[top].grad.data_mut()[0] = 1.0;
        self.nodes[top].unwritten = false;
        for i in (0..=top).rev() {
            if self.nodes[i].needs_grad {
                let n = &mut self.nodes[i];
                if std::mem::replace(&mut n.unwritten, false) {
                    n.grad.reset_zeroed(n.value.shape());
                }
                // The node's own output gradient is read while inputs' gradients are written.
                let dy = take(&mut self.nodes[i].grad);
                let r = self.backward_node(i, dy.data());
                self.nodes[i].grad = dy;
                r?;
            }
        }
        Ok(())
    }

    fn backward_node(&mut self, i: usize, dy: &[f32]) -> Result<()> {
        let op = self.nodes[i].op;
        match op {
            Op::Leaf => Ok(()),
            Op::Conv { x, w, g } => {
                self.accumulate(w, |gr, dw, s| {
                    conv2d_backward_weight(&g, gr.value(x).data(), dy, dw, true, s)
                })?;
                self.accumulate_or_store(x, |gr, dx, store, s| {
                    conv2d_backward_input(
                        &g,
                        (gr.value(w).data(), gr.weight_key(w)),
                        dy,
                        (dx, store),
                        s,
                    )
                })
            }
            Op::Linear {
                x,
                w,
                b,
                n,
                fin,
                fout,
            } => {
                self.accumulate(x, |gr, dx, _| {
                    linear::linear_backward_input(dy, n, fout, gr.value(w).data(), fin, dx)
                })?;
                self.accumulate(w, |gr, dw, _| {
                    linear::linear_backward_params(
                        dy,
                        gr.value(x).data(),
                        n,
                        fin,
                        fout,
                        Some(dw),
                        None,
                    )
                })?;
                match b {
                    Some(b) => self.accumulate(b, |_, db, _| {
                        linear::linear_backward_params(dy, &[], n, fin, fout, None, Some(db))
                    }),
                    None => Ok(()),
                }
            }
            Op::BatchNorm { x, bn, mode, act } => {
                // One call for all three gradients: the per-channel sums are shared.
                let (g, b) = (Var::Param(bn.gamma), Var::Param(bn.beta));
                let (mut dg, mut db, mut dx) = (
                    self.take_grad(g),
                    self.take_grad(b),
                    self.take_grad_unwritten(x),
                );
                let n = &self.nodes[i];
                let r = batch_norm_backward(
                    self.value(x).data(),
                    dy,
                    self.shape(x),
                    self.value(g).data(),
                    n.aux.data(),
                    n.aux2.data(),
                    mode == BnMode::Train,
                    act.map(|a| (a, n.value.data())),
                    dx.as_mut().map(|(t, unwritten)| (t.data_mut(), *unwritten)),
                    dg.as_mut().map(|t| t.data_mut()),
                    db.as_mut().map(|t| t.data_mut()),
                );
                let dx = dx.map(|(t, _)| t);
                for (v, t) in [(g, dg), (b, db), (x, dx)] {
                    if let Some(t) = t {
                        self.put_grad(v, t);
                    }
                }
                r
            }
            Op::LeakyRelu { x, slope } => self.accumulate(x, |gr, dx, _| {
                ew::leaky_relu_backward(gr.value(x).data(), dy, slope, dx)
            }),
            Op::AvgPool { x } => {
                let (n, c, s) = self.shape(x).ncs("avg_pool")?;
                self.accumulate(x, |_, dx, _| {
                    reduce::global_avg_pool_backward(dy, n, c, s, dx)
                })
            }
            Op::Concat { a, b } => {
                let (n, ca, s) = self.shape(a).ncs("concat")?;
                let cb = self.shape(b).dim(1);
                self.accumulate(a, |_, da, _| {
                    layout::concat_channels_backward(dy, ca, cb, n, s, Some(da), None)
                })?;
                self.accumulate(b, |_, db, _| {
                    layout::concat_channels_backward(dy, ca, cb, n, s, None, Some(db))
                })
            }
            Op::Add { a, b } => {
                self.accumulate(a, |_, da, _| ew::add_scaled(dy, 1.0, da))?;
                self.accumulate(b, |_, db, _| ew::add_scaled(dy, 1.0, db))
            }
            Op::Mul { a, b } => {
                self.accumulate(a, |gr, da, _| ew::add_product(dy, gr.value(b).data(), da))?;
                self.accumulate(b, |gr, db, _| ew::add_product(dy, gr.value(a).data(), db))
            }
            Op::Scale { x, s } => self.accumulate(x, |_, dx, _| ew::add_scaled(dy, s, dx)),
            Op::ChannelBias { x, b } => {
                let (_, c, s) = self.shape(x).ncs("channel_bias")?;
                self.accumulate(x, |_, dx, _| ew::add_scaled(dy, 1.0, dx))?;
                self.accumulate(b, |_, db, _| ew::channel_bias_backward(dy, c, s, db))
            }
            Op::MeanStd { x } => {
                let (_, c, s) = self.shape(x).ncs("mean_std")?;
                self.accumulate(x, |gr, dx, _| {
                    let nd = &gr.nodes[i];
                    for (ni, (rows, d)) in dy
                        .chunks_exact(2 * c)
                        .zip(dx.chunks_exact_mut(c * s))
                        .enumerate()
                    {
                        let r = ni * c..(ni + 1) * c;
                        let xs = &gr.value(x).data()[ni * c * s..(ni + 1) * c * s];
                        reduce::channel_mean_std_backward(
                            xs,
                            1,
                            c,
                            s,
                            &nd.aux.data()[r.clone()],
                            &nd.aux2.data()[r],
                            &rows[..c],
                            &rows[c..],
                            d,
                        )?;
                    }
                    Ok(())
                })
            }
            Op::Dropout { x } => self.accumulate(x, |gr, dx, _| {
                ew::add_product(dy, gr.nodes[i].aux.data(), dx)
            }),
            Op::Reshape { x } => self.accumulate(x, |_, dx, _| ew::add_scaled(dy, 1.0, dx)),
            Op::Transpose { x } => {
                let s = self.shape(x);
                self.accumulate(x, |_, dx, _| {
                    layout::transpose_last2(dy, s.dim(0), s.dim(2), s.dim(1), dx, true)
                })
            }
            Op::Sum { x } => self.accumulate(x, |_, dx, _| {
                dx.iter_mut().for_each(|d| *d += dy[0]);
                Ok(())
            }),
            Op::WeightedSqErr { pred, target } => {
                let n = self.shape(pred).dim(0) as f32;
                let grad = |gr: &Self, d: &mut [f32], sign: f32| {
                    let w = gr.nodes[i].aux.data();
                    let (p, t) = (gr.value(pred).data(), gr.value(target).data());
                    for (j, o) in d.iter_mut().enumerate() {
                        *o += sign * dy[0] * 2.0 * w[j % w.len()] * (p[j] - t[j]) / n;
                    }
                    Ok(())
                };
                self.accumulate(pred, |gr, d, _| grad(gr, d, 1.0))?;
                self.accumulate(target, |gr, d, _| grad(gr, d, -1.0))
            }
        }
    }
}
