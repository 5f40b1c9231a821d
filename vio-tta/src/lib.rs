//! Test-time adaptation of UL-VIO (spec section 4): the part a robot links.
//!
//! Only the visual encoder's BatchNorm gamma/beta adapt (1,700 floats a domain); every other
//! weight and every running statistic stays frozen, BatchNorm normalising with the source
//! statistics. The inertial-only pose is the pseudo-label.
//!
//! - [`adapter`]: the online step, [`Adapter`]: conv1, then (after the caller picks the row)
//!   the rest of the forward and one SGD (or Adam) step on `L_TTA`; non-finite steps skipped.
//! - [`ddf`]: the 32-value domain distinctive feature from conv1's output.
//! - [`matching`]: ddf proxies, nearest-proxy matching and open-set domain creation.

#![warn(missing_docs)]

pub mod adapter;
pub mod ddf;
mod error;
pub mod matching;

pub use adapter::{Adapter, Conv1Out, Optimizer, StepResult, Update};
pub use ddf::{Ddf, DDF_LEN};
pub use error::{DictionaryProblem, TtaError};
pub use matching::{Domains, Match, OpenSet, Origin, Proxy, CALIBRATION_FRAMES};
