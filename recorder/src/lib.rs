//! The flight recorder of a robot: every message that crossed its services, kept so that a run
//! can be read back, replayed and exported after the fact, even after a crash.
//!
//! - [`record`]: what is recorded: a [`record::Header`] (format version, robot id, scenario,
//!   software version), then the messages, each with the time the recorder received it.
//! - [`frame`]: the file format. Each record is encoded with postcard, followed by its CRC-32,
//!   COBS-encoded and terminated by a zero byte. A frame is written with one `write(2)`, so a
//!   kill -9 at any moment loses at most the frame being written. The reader skips a torn last
//!   frame (and a corrupt one anywhere) and counts it.
//! - [`writer`]: the files of a recording, rotated by size and by time under a total size
//!   bound (the oldest files go first).
//! - [`reader`]: a recording (one file or a folder of rotated files) back as records.
//! - [`tap`]: the subscribers to a robot's services, drained as records.
//! - [`fields`]: every message's fields in one table, for the CSV and MCAP exports.
//! - [`channels`]: the JSON channels of the MCAP export and the live view, allocation-free.
//! - [`mcap_export`]: a recording as MCAP with Foxglove's well-known schemas.

pub mod channels;
pub mod continuity;
pub mod fields;
pub mod frame;
pub mod mcap_export;
pub mod mcap_ros2;
pub mod reader;
pub mod record;
#[cfg(feature = "bus")]
pub mod tap;
pub mod writer;
