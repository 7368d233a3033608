//! Missions: the work a running controller is given, as a file (TOML or JSON), as the
//! controller's request on the bus, and as its status.
//!
//! A [`MissionSpec`] says what to follow and in which frame; exactly one of its kinds is set:
//! a built-in `trajectory` (eight, circle, line, point), a waypoint `path`, a `timed` trajectory
//! (`t, x, y` rows, as a CSV gives them), a `goto` pose, or a `hold`. On the bus it travels
//! postcard-encoded inside a fixed-size [`MissionRequest`], so that a client can never make the
//! controller read past what it sent; the controller validates every field again.
//!
//! ```toml
//! name = "square"
//! frame = "relative"          # relative to the robot's pose at the start (default) | absolute
//! queue = false               # false: preempt the mission in force (default); true: queue it
//! [path]
//! waypoints = [[1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.0, 0.0, 3.14159]]   # (x, y[, heading])
//! ```

//!
//! `spec.rs` holds the mission itself and its validation; `messages.rs` the fixed-size messages
//! that carry it and its state on the bus.

mod messages;
mod spec;

pub use messages::*;
pub use spec::*;

#[cfg(test)]
mod tests {
    use super::*;

    fn square() -> MissionSpec {
        MissionSpec {
            name: "square".into(),
            path: Some(PathSpec { waypoints: vec![vec![1.0, 0.0], vec![1.0, 1.0], vec![0.0, 1.0, 3.0]] }),
            ..Default::default()
        }
    }

    #[test]
    fn a_mission_round_trips_through_a_request() {
        let r = MissionRequest::send(7, &square()).unwrap();
        assert_eq!(MissionSpec::decode(r.mission_bytes()).unwrap(), square());
        // a built-in trajectory too (`mission send --eight`): a tagged enum postcard cannot read
        let eight = MissionSpec {
            trajectory: Some(crate::config::TrajectoryConfig::Eight { radius: 1.0, omega: 0.25, start: [0.0, 0.0] }),
            ..Default::default()
        };
        let r = MissionRequest::send(7, &eight).unwrap();
        assert_eq!(MissionSpec::decode(r.mission_bytes()).unwrap(), eight);
    }

    #[test]
    fn bad_missions_are_refused_naming_the_field() {
        let mut m = square();
        m.path.as_mut().unwrap().waypoints[1][0] = f64::NAN;
        assert!(m.validate().unwrap_err().to_string().contains("path.waypoints[1][0]"));
        let mut m = square();
        m.hold = Some(HoldSpec::default());
        assert_eq!(m.validate().unwrap_err(), MissionError::Kinds(2));
        let m = MissionSpec {
            timed: Some(TimedSpec { points: vec![[0.0, 0.0, 0.0], [0.0, 1.0, 0.0]] }),
            ..Default::default()
        };
        assert!(m.validate().unwrap_err().to_string().contains("timed.points[1].t"));
        let m = MissionSpec {
            path: Some(PathSpec { waypoints: vec![vec![0.0, 0.0]; MAX_POINTS + 1] }),
            ..Default::default()
        };
        assert!(matches!(m.validate(), Err(MissionError::TooMany { .. })));
    }

    #[test]
    fn garbage_bytes_are_refused_not_panicked_on() {
        for bytes in [&[][..], &[1, 2, 3][..], &[0xff; 64][..]] {
            assert!(MissionSpec::decode(bytes).is_err());
        }
        let mut r = MissionRequest::simple(1, op::SEND);
        r.len = u32::MAX;
        assert_eq!(r.mission_bytes().len(), MISSION_BYTES, "len is bounded by the buffer");
    }

    #[test]
    fn a_mission_file_in_toml_and_json() {
        let dir = std::env::temp_dir();
        let t = dir.join(format!("m-{}.toml", std::process::id()));
        std::fs::write(&t, "name = \"sq\"\n[path]\nwaypoints = [[1.0, 0.0], [1.0, 1.0]]\n").unwrap();
        assert_eq!(MissionSpec::from_file(&t).unwrap().kind(), MissionKind::Path);
        let j = dir.join(format!("m-{}.json", std::process::id()));
        std::fs::write(&j, r#"{"goto": {"x": 1.0, "y": 2.0}}"#).unwrap();
        assert_eq!(MissionSpec::from_file(&j).unwrap().kind(), MissionKind::Goto);
        std::fs::write(&j, r#"{"goto": {"x": 1.0}}"#).unwrap();
        assert!(MissionSpec::from_file(&j).unwrap_err().to_string().contains(".json"));
        let _ = (std::fs::remove_file(t), std::fs::remove_file(j));
    }

    #[test]
    fn text_is_cut_at_a_character_boundary() {
        let long = "é".repeat(200);
        let t = Text::new(&long);
        assert!(t.as_str().len() <= TEXT_BYTES && t.as_str().chars().all(|c| c == 'é'));
    }
}
