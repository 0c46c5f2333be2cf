//! The experiment stage: many runs in, measured frequency responses out.
//!
//! [`manifest`] reads what was recorded (beam, camera, levels and their runs), its shape
//! checked first by `manifest_schema`, which reports every problem at once; [`batch`]
//! extracts every run that is not up to date; [`steady`] turns one run's per-frame records
//! into one frequency-response point: the excitation frequency measured from the base
//! motion, the steady cycles (transients dropped), the cycle average locked to the base
//! phase and the peak tip amplitudes with their cycle-to-cycle spread. [`frf`] holds the
//! per-experiment table (`frf.csv`). [`ring_down`] measures the first mode's natural
//! frequency and damping from a free decay.

pub mod batch;
pub mod frf;
pub mod manifest;
mod manifest_schema;
pub mod ring_down;
pub mod steady;
