//! PUMA 560 follower: DH chain, kinematics, DLS, dynamics (being written).
