//! A small reverse-mode autograd over the `tensor` crate's kernels, and SGD/Adam.
//!
//! A [`Graph`] owns the model's [`Params`] and a tape: each op (`conv2d`, `batch_norm`,
//! `linear`, ...) computes its output into a node and records what its backward needs;
//! [`Graph::backward`] walks the nodes in reverse, adding each input's gradient. Frozen
//! parameters (`requires_grad` off) cost nothing: a backward that wants only BatchNorm
//! gamma/beta computes activation gradients and those, never a conv weight gradient.
//!
//! ```
//! use autograd_lite::{Graph, Params};
//! use tensor::Tensor;
//! let mut p = Params::new();
//! let w = p.add("w", Tensor::from_vec([1, 2], vec![3.0, -1.0]).unwrap());
//! let mut g = Graph::new(p);
//! let x = g.input(&Tensor::from_vec([1, 2], vec![2.0, 5.0]).unwrap(), false).unwrap();
//! let wv = g.param(w);
//! let y = g.linear(x, wv, None).unwrap(); // 3*2 - 1*5 = 1
//! let l = g.sum(y).unwrap();
//! g.backward(l).unwrap();
//! assert_eq!(g.grad(wv).unwrap().data(), &[2.0, 5.0]);
//! ```

#![warn(missing_docs)]

mod graph;
pub mod optim;
mod params;

pub use graph::{BnMode, BnParams, Graph, Var};
pub use optim::{Adam, Sgd};
pub use params::{Param, ParamId, Params};
