//! The launchers' shared part: starting and stopping the processes of a robot.
//!
//! - [`launch`]: the sibling binaries, children bound to the launcher's life, the operator's
//!   stop, the recorder started first and stopped last.

pub mod launch;
