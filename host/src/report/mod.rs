//! What a run leaves behind for people: tracking metrics and the Fig. 7 plot.

pub mod metrics;
pub mod plot;
