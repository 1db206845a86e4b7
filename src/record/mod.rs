//! Recording and plots; the MCAP recorder comes later.
//!
//! - [`plot`]: PNG figures of time series (stacked panels over a shared time axis, one
//!   colour and legend entry per series, shaded intervals, log-scale panels) and latency
//!   histograms. Text comes from a font compiled into the binary, so plots render on
//!   machines with no system fonts and no fontconfig.

mod canvas;
pub mod plot;
