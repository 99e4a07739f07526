//! # tether-models
//!
//! Plant models for Tether, pure computation with no I/O: the DC motor (paper eqs. 48–51),
//! the Stewart-platform **leader** (Section II-A/B) and the PUMA 560 **follower**
//! (Section III, dynamics after Armstrong, Khatib and Burdick 1986), with the rig
//! descriptions they are built from ([`config`]).
//!
//! The simulator (`tether-sim`) steps the plants through the [`plant::Plant`] trait; the
//! host controller uses the kinematics (Stewart IK and Jacobian, PUMA FK, Jacobian and the
//! damped-least-squares inverse).
#![cfg_attr(not(test), deny(clippy::unwrap_used))]

pub mod config;
pub mod math;
pub mod motor;
pub mod plant;
pub mod puma;
pub mod rng;
pub mod spd6;
pub mod stewart;
