//! EDS (CiA 306) generation from the drive's object dictionary (being written).
