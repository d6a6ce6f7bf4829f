//! The world of docs/scenario.md: routes, bodies, conflicts, dynamics, episodes, reward and the
//! simulator. Knows nothing of controllers, learning or ROS 2.

pub mod body;
pub mod conflicts;
pub mod dynamics;
pub mod episode;
pub mod free_flow;
pub mod lanes;
pub mod params;
pub mod route;
pub mod sim;
pub mod traffic;

pub use conflicts::{conflict, share_approach, share_exit, Conflict, ConflictKind};
pub use episode::{EpisodeSpec, InitialVehicle, SLOT_ROUTES};
pub use free_flow::{free_flow_bound, free_flow_steps};
pub use params::WorldParams;
pub use route::{Arm, Point, Pose, Route};
pub use sim::{Outcome, Simulator, StepReport, VehicleState};
