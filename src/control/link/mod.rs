//! The radio link between the roadside unit and its vehicles, as the coordinator must live
//! with it: [`faults`] says which vehicle states are lost or late and at which phase each
//! vehicle publishes (the fault injection shared by the offline twin in `eval` and the
//! simulated vehicles over DDS); [`estimate`] carries each vehicle's newest state forward to
//! the decision instant on the prior model (state age compensation) and says when a vehicle
//! is braked or gone; [`grid`] is the wall-clock cycle grid vehicles and coordinator share.
//! See docs/faults.md.

pub mod estimate;
pub mod faults;
pub mod grid;

pub use estimate::{
    carry_forward, cycle_at, AgeRule, Estimate, ReceivedState, Treatment, VehicleTrack, BRAKE_MPS2,
    GONE_AFTER_CYCLES, MAX_CARRY_CYCLES, SERVE_MAX_AGE_CYCLES,
};
pub use faults::{
    Delivery, LinkFaultConfig, LinkFaultError, LinkFaults, VehicleLink, CYCLE_US, LINK_STREAM_BASE,
};
pub use grid::{cycle_of_ns, cycle_start_ns, CYCLE_NS};
