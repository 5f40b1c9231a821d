//! Named parameters (trainable tensors) and buffers (BatchNorm running statistics), each with
//! its gradient and whether it wants one.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use tensor::Tensor;

/// The next [`Param::version`]: one counter for the process, so a version is never reused.
static NEXT_VERSION: AtomicU64 = AtomicU64::new(1);

fn next_version() -> u64 {
    NEXT_VERSION.fetch_add(1, Ordering::Relaxed)
}

/// Index of a parameter in its [`Params`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ParamId(pub usize);

/// One named tensor of the model.
#[derive(Clone, Debug)]
pub struct Param {
    /// The name (PyTorch state_dict style, `visual_encoder.conv1.conv.weight`).
    pub name: String,
    /// The value.
    pub value: Tensor,
    /// The accumulated gradient (same shape as `value` once a backward reached it).
    pub grad: Tensor,
    /// Whether a backward computes this parameter's gradient. Frozen ones cost nothing.
    pub requires_grad: bool,
    /// A buffer (running statistics): never trained, never given a gradient.
    pub buffer: bool,
    /// Whether `grad` holds a gradient since the last [`Params::zero_grad`] (optimizers skip
    /// the others, as PyTorch skips parameters whose `.grad` is `None`).
    pub has_grad: bool,
    /// See [`Param::version`].
    version: u64,
}

impl Param {
    /// A number that changes whenever the value may have changed: each mutable access through
    /// [`Params`] gives a new one, unique in the process, and a clone keeps it (its values are
    /// the same). Equal versions mean equal values, so kernels may keep work derived from a
    /// value (a reordered copy of a convolution's weights) under its version.
    pub fn version(&self) -> u64 {
        self.version
    }
}

/// The parameters and buffers of a model, in insertion order, findable by name.
#[derive(Clone, Debug, Default)]
pub struct Params {
    list: Vec<Param>,
    by_name: HashMap<String, ParamId>,
}

impl Params {
    /// An empty store.
    pub fn new() -> Self {
        Self::default()
    }

    fn insert(&mut self, name: &str, value: Tensor, requires_grad: bool, buffer: bool) -> ParamId {
        let id = ParamId(self.list.len());
        self.list.push(Param {
            name: name.to_string(),
            value,
            grad: Tensor::default(),
            requires_grad,
            buffer,
            has_grad: false,
            version: next_version(),
        });
        self.by_name.insert(name.to_string(), id);
        id
    }

    /// Adds a trainable parameter (requires_grad on).
    pub fn add(&mut self, name: &str, value: Tensor) -> ParamId {
        self.insert(name, value, true, false)
    }

    /// Adds a buffer: state the forward may update (running statistics), never trained.
    pub fn add_buffer(&mut self, name: &str, value: Tensor) -> ParamId {
        self.insert(name, value, false, true)
    }

    /// The parameter `id`.
    pub fn get(&self, id: ParamId) -> &Param {
        &self.list[id.0]
    }

    /// The parameter `id`, for writing (loading weights, swapping BatchNorm rows).
    pub fn get_mut(&mut self, id: ParamId) -> &mut Param {
        let p = &mut self.list[id.0];
        p.version = next_version();
        p
    }

    /// The id of the parameter called `name`.
    pub fn id(&self, name: &str) -> Option<ParamId> {
        self.by_name.get(name).copied()
    }

    /// Every parameter and buffer, in insertion order.
    pub fn iter(&self) -> impl Iterator<Item = (ParamId, &Param)> {
        self.list.iter().enumerate().map(|(i, p)| (ParamId(i), p))
    }

    /// Every parameter and buffer, for writing.
    pub fn iter_mut(&mut self) -> impl Iterator<Item = (ParamId, &mut Param)> {
        self.list.iter_mut().enumerate().map(|(i, p)| {
            p.version = next_version();
            (ParamId(i), p)
        })
    }

    /// How many there are.
    pub fn len(&self) -> usize {
        self.list.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.list.is_empty()
    }

    /// Freezes or unfreezes one parameter (buffers stay frozen).
    pub fn set_requires_grad(&mut self, id: ParamId, on: bool) {
        let p = &mut self.list[id.0];
        p.requires_grad = on && !p.buffer;
    }

    /// Freezes or unfreezes every parameter whose name satisfies `pred`.
    pub fn set_requires_grad_where(&mut self, on: bool, pred: impl Fn(&str) -> bool) {
        for p in self.list.iter_mut().filter(|p| pred(&p.name)) {
            p.requires_grad = on && !p.buffer;
        }
    }

    /// Clears every gradient (keeps the storage).
    pub fn zero_grad(&mut self) {
        for p in &mut self.list {
            p.grad.data_mut().fill(0.0);
            p.has_grad = false;
        }
    }

    /// The number of trainable values (buffers excluded).
    pub fn count(&self) -> usize {
        self.list
            .iter()
            .filter(|p| !p.buffer)
            .map(|p| p.value.numel())
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_mutable_access_gives_a_new_version_and_a_clone_keeps_it() {
        let mut p = Params::new();
        let a = p.add("a", Tensor::zeros([2]));
        let b = p.add_buffer("b", Tensor::zeros([2]));
        let (va, vb) = (p.get(a).version(), p.get(b).version());
        assert_ne!(va, vb);
        assert_eq!(p.get(a).version(), va, "reading changes nothing");
        let c = p.clone();
        assert_eq!(c.get(a).version(), va);
        p.get_mut(a).value.data_mut()[0] = 1.0;
        let va2 = p.get(a).version();
        assert_ne!(va2, va);
        assert_eq!(p.get(b).version(), vb, "only the accessed one");
        assert_eq!(
            c.get(a).version(),
            va,
            "the clone keeps its values' version"
        );
        for _ in p.iter_mut() {}
        assert!(p.get(a).version() != va2 && p.get(b).version() != vb);
    }
}
