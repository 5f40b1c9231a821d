//! What the convolution kernels derive from a weight tensor `[Cout, K]`, kept in the
//! [`Scratch`] between calls by key: which output channels have a nonzero weight, and those
//! channels' weights as each path reads them.
//!
//! A channel whose weights are all zero puts out +0 at every pixel for finite inputs: its
//! every multiply-add adds ±0 to a sum that starts at +0 and so stays +0. For weights named by
//! a key the forward computes only the live channels and stores the dead ones' value
//! directly, with the same bits as computing them; the input gradient sums over the live
//! channels only, with the same values (a dropped term could only have turned a -0 sum into
//! +0). Training drives some filters' weights to zero (the released weights' subnormal ones
//! are flushed on load): 17 of conv3's 64 output channels and 90 of conv5's 192, about 15 % of
//! the network's multiply-adds.

use crate::conv::{Conv2dGeom, Epilogue};
use crate::scratch::{Scratch, SyncPtr, WeightKey};

/// Output channels of a block of the direct kernel's weights.
pub(crate) const LANES: usize = 8;

/// The layout a caller reads the live channels' weights in.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(crate) enum Form {
    /// `[block][K][8 channels]`, zero past the last live channel: the direct kernel's.
    Blocks,
    /// The live channels' rows of `w`, row-major `[live][K]`: the GEMM's (left empty when every
    /// channel is live, the GEMM then reading `w` itself).
    Rows,
}

/// A weight tensor's live channels and their weights, built for one version of its values.
#[derive(Default, Debug)]
pub(crate) struct Derived {
    /// The output channels computed, in order: those with a nonzero weight, or all of them
    /// when `dense`.
    pub(crate) live: Vec<usize>,
    /// Every channel counted as live (callers that cannot skip channels, and weights without
    /// a key, which are not scanned).
    dense: bool,
    /// [`Form::Blocks`]; empty until asked for.
    pub(crate) blocks: Vec<f32>,
    /// [`Form::Rows`]; empty until asked for.
    pub(crate) rows: Vec<f32>,
}

impl Derived {
    /// Whether some channel is skipped.
    pub(crate) fn skips(&self, g: &Conv2dGeom) -> bool {
        self.live.len() < g.cout
    }

    /// Floats held, for memory reports.
    pub(crate) fn floats(&self) -> usize {
        self.blocks.capacity() + self.rows.capacity() + 2 * self.live.capacity()
    }
}

/// `w`'s derived weights in `form`, taken out of the scratch for the call (give them back with
/// [`give_back`]): with a key, the ones kept under its slot, rebuilt only if its version
/// changed; without one, `shared[which]` rebuilt now, every channel live. `dense` counts every
/// channel live with a key too.
pub(crate) fn take(
    g: &Conv2dGeom,
    w: &[f32],
    key: Option<WeightKey>,
    (which, form, dense): (usize, Form, bool),
    scratch: &mut Scratch,
) -> Derived {
    let k = g.k();
    let dense = dense || key.is_none();
    let kept = key.and_then(|k| scratch.kept.iter().position(|(kk, _)| kk.slot == k.slot));
    // Removed while in use, so that a call that does not finish leaves no stale entry.
    let (mut d, valid) = match kept {
        Some(i) => {
            let (kk, d) = scratch.kept.swap_remove(i);
            (d, Some(kk) == key)
        }
        None => (std::mem::take(&mut scratch.shared[which]), false),
    };
    if !valid || d.dense != dense {
        d.live.clear();
        let any = |co: usize| w[co * k..][..k].iter().any(|&v| v != 0.0);
        d.live.extend((0..g.cout).filter(|&co| dense || any(co)));
        d.dense = dense;
        d.blocks.clear();
        d.rows.clear();
    }
    match form {
        Form::Blocks if d.blocks.is_empty() && !d.live.is_empty() => {
            d.blocks
                .resize(d.live.len().div_ceil(LANES) * k * LANES, 0.0);
            reorder_weights(g, w, &d.live, &mut d.blocks, scratch);
        }
        Form::Rows if d.rows.is_empty() && d.skips(g) => {
            for &co in &d.live {
                d.rows.extend_from_slice(&w[co * k..][..k]);
            }
        }
        _ => {}
    }
    d
}

/// Returns what [`take`] took: kept under `key`, or as `shared[which]`.
pub(crate) fn give_back(scratch: &mut Scratch, key: Option<WeightKey>, which: usize, d: Derived) {
    match key {
        Some(k) => scratch.kept.push((k, d)),
        None => scratch.shared[which] = d,
    }
}

/// Channels `live` of `w` as `[block][tap][8 channels]`, zero past the last: one contiguous
/// row per tap. The large ones (conv4 and on: 37-110 K floats) are reordered by the team, a
/// run of blocks a task, rather than by the leader alone while the other threads wait.
fn reorder_weights(g: &Conv2dGeom, w: &[f32], live: &[usize], wt: &mut [f32], s: &mut Scratch) {
    let (k, nblk) = (g.k(), live.len().div_ceil(LANES));
    if w.len() < 16 * 1024 {
        return reorder_blocks(k, w, live, wt, 0);
    }
    let tasks = nblk.min(2 * rayon::current_num_threads());
    let out = SyncPtr(wt.as_mut_ptr());
    s.run_dynamic(tasks, 0, 0, |t, _| {
        let (b0, b1) = (t * nblk / tasks, (t + 1) * nblk / tasks);
        // SAFETY: task t alone writes blocks b0..b1 of `wt`, which holds `nblk` blocks.
        let part = unsafe {
            std::slice::from_raw_parts_mut(out.get().add(b0 * k * LANES), (b1 - b0) * k * LANES)
        };
        reorder_blocks(k, w, live, part, b0);
    });
}

/// Blocks `first..` of [`reorder_weights`] into `wt`: written in order, eight rows of `w`
/// read side by side.
fn reorder_blocks(k: usize, w: &[f32], live: &[usize], wt: &mut [f32], first: usize) {
    for (b, out) in wt.chunks_exact_mut(k * LANES).enumerate() {
        let chans = &live[(first + b) * LANES..((first + b + 1) * LANES).min(live.len())];
        if chans.len() == LANES {
            let r: [&[f32]; LANES] = std::array::from_fn(|c| &w[chans[c] * k..][..k]);
            for (tap, o) in out.chunks_exact_mut(LANES).enumerate() {
                for (v, rc) in o.iter_mut().zip(&r) {
                    *v = rc[tap];
                }
            }
        } else {
            // The last block, short of channels: zeros past them.
            out.fill(0.0);
            for (c, &co) in chans.iter().enumerate() {
                for (tap, &v) in w[co * k..][..k].iter().enumerate() {
                    out[tap * LANES + c] = v;
                }
            }
        }
    }
}

/// Where a band of the full output goes: image `ni`'s `y [Cout, OH, OW]` at `y`, and its
/// values before the epilogue at `raw` when given.
#[derive(Clone, Copy)]
pub(crate) struct Out<'a> {
    pub(crate) y: SyncPtr,
    pub(crate) raw: Option<SyncPtr>,
    pub(crate) ep: Option<&'a Epilogue<'a>>,
}

/// Stores output rows `oy0..oy1` of live channels `chans` (indices into `live`), computed
/// into `band` (the `i`-th of them at `band[i * cstride..]`, before any epilogue): channel
/// `live[c]` gets them through the epilogue, and `raw` as they are. Then the dead channels
/// numbered `dead` (in channel order among the dead) get the value their +0 takes through the
/// epilogue, and +0 in `raw`.
///
/// # Safety
/// The output pointers must hold `[Cout, OH, OW]` for the geometry, and no other thread may
/// touch these channels' rows `oy0..oy1` meanwhile.
pub(crate) unsafe fn store_live(
    g: &Conv2dGeom,
    live: &[usize],
    (chans, dead): (std::ops::Range<usize>, std::ops::Range<usize>),
    (band, cstride): (&[f32], usize),
    (oy0, oy1): (usize, usize),
    out: Out,
) {
    let (ohw, p) = (g.oh * g.ow, (oy1 - oy0) * g.ow);
    let rows = |base: SyncPtr, co: usize| {
        std::slice::from_raw_parts_mut(base.get().add(co * ohw + oy0 * g.ow), p)
    };
    for (i, c) in chans.enumerate() {
        let (co, src) = (live[c], &band[i * cstride..][..p]);
        if let Some(r) = out.raw {
            rows(r, co).copy_from_slice(src);
        }
        match out.ep {
            Some(ep) => ep.apply_from(co, src, rows(out.y, co)),
            None => rows(out.y, co).copy_from_slice(src),
        }
    }
    let mut next = live.iter().peekable();
    let mut n = 0;
    for co in 0..g.cout {
        if next.next_if_eq(&&co).is_some() {
            continue;
        }
        if dead.contains(&n) {
            if let Some(r) = out.raw {
                rows(r, co).fill(0.0);
            }
            let y = rows(out.y, co);
            y.fill(0.0);
            if let Some(ep) = out.ep {
                ep.apply(co, y);
            }
        }
        n += 1;
    }
}

/// The `part`-th of `parts` shares of the dead channels, by their numbers among the dead.
pub(crate) fn dead_share(
    g: &Conv2dGeom,
    live: usize,
    part: usize,
    parts: usize,
) -> std::ops::Range<usize> {
    let dead = g.cout - live;
    part * dead / parts..(part + 1) * dead / parts
}
