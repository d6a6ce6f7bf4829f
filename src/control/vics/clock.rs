//! The budget of one solve, measured on the controller's [`Clock`](crate::control::clock::Clock)
//! (the wall clock by default, a recorded one in a replay: see [`super::Vics::set_clock`]).
//! The deadline type is shared with other budgeted controllers.

pub use crate::control::clock::Deadline;
