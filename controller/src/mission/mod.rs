//! Missions at runtime: the reference a mission gives, and its lifecycle.
//!
//! - [`executor`]: the mission in force, the queue, requests, the lifecycle and progress.
//! - [`timing`]: mission time against session time (pause and resume as a ramp of the time
//!   rate), and the trapezoidal profiles.
//! - [`path`]: a waypoint path timed within the limits, corners turned in place.
//! - [`reference`]: a mission's reference from where the robot is: its frame, an approach, a
//!   soft start, and the checks that refuse what the robot cannot follow.

pub mod executor;
pub mod path;
pub mod reference;
pub mod timing;
