//! Stewart-platform leader: geometry, kinematics, dynamics (being written).
