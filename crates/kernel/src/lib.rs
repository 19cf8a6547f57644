//! telestab-kernel: the stability mathematics of a telehandler, `no_std` and allocation-free.
#![cfg_attr(not(test), no_std)]
#![forbid(unsafe_code)]
#![deny(missing_docs)]

mod input;

pub use input::Input;
