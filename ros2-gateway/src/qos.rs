//! QoS as ROS 2's defaults for each kind of topic (rmw's `qos_profile_sensor_data`,
//! `qos_profile_default`, tf's and a latched status):
//!
//! | topic | reliability | durability | history |
//! |---|---|---|---|
//! | `odom`, `cmd_vel_out` (sensor data) | best effort | volatile | keep last 5 |
//! | `tf` | reliable | volatile | keep last 100 |
//! | `diagnostics` (default) | reliable | volatile | keep last 10 |
//! | `mission_status` | reliable | transient local | keep last 1 |
//! | `plan`, `cmd_vel` (subscribed) | reliable | volatile | keep last 4 |
//! | `follow_path`'s services (services default) | reliable | volatile | keep last 10 |
//! | `follow_path`'s feedback (default), status (latched) | as above | | |
//!
//! `plan` and `cmd_vel` are subscribed reliable: Nav2's planner and the teleop tools publish
//! with the default (reliable) QoS, and a path lost on the wire is sent again (a best-effort
//! reader lost one across the veth test's link).

use ros2_client::qos::{Durability, History, Reliability, WhenFull};
use ros2_client::QosProfile;

/// `qos_profile_sensor_data`.
pub fn sensor_data() -> QosProfile {
    QosProfile::publisher_default()
        .reliability(Reliability::BestEffort)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 5 })
}

/// tf's publisher QoS.
pub fn tf() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::Fail)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 100 })
}

/// `qos_profile_default`.
pub fn default() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::Fail)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 10 })
}

/// A status that a late subscriber gets at once.
pub fn latched() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::Fail)
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 1 })
}

/// What the gateway subscribes to (`plan`, `cmd_vel`): reliable, as ROS 2's default
/// publishers are; a few deep (a flood is dropped by the history, not buffered without bound).
pub fn inbound() -> QosProfile {
    QosProfile::subscription_default()
        .reliability_reliable(WhenFull::Fail)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 4 })
}

/// tf2's listeners: `/tf` reliable, volatile, keep last 100; `/tf_static` transient local.
pub fn tf_listener(latched: bool) -> QosProfile {
    QosProfile::subscription_default()
        .reliability_reliable(WhenFull::Fail)
        .durability(if latched { Durability::TransientLocal } else { Durability::Volatile })
        .history(History::KeepLast { depth: 100 })
}

/// `rmw_qos_profile_services_default`: what rcl's action server uses for its goal, cancel and
/// result services.
pub fn services() -> QosProfile {
    QosProfile::subscription_default()
        .reliability_reliable(WhenFull::Fail)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 10 })
}
