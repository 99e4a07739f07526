//! CiA 402 axis drivers over the CANopen master (being written).
