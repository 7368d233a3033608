//! Reading a recording back: one file, or a folder of rotated files in order. Torn and corrupt
//! frames are skipped and counted, never fatal: a recording cut by kill -9 reads to its last
//! whole frame.

use std::path::{Path, PathBuf};

use crate::frame::{decode, FrameError};
use crate::record::{Header, Record, FORMAT_VERSION};
use crate::writer::files;

/// What reading found.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ReadStats {
    /// Files read.
    pub files: usize,
    /// Whole frames.
    pub frames: u64,
    /// Files whose last frame was cut short (no delimiter): the frame being written when the
    /// writer died.
    pub torn: u64,
    /// Frames with a bad COBS code, CRC or payload.
    pub corrupt: u64,
}

/// A recording read back.
#[derive(Debug, Clone, Default)]
pub struct Recording {
    /// The first file's header.
    pub header: Option<Header>,
    /// Every record but the headers, in file order.
    pub records: Vec<Record>,
    /// Counters.
    pub stats: ReadStats,
}

impl Recording {
    /// The header, or an error naming `path` when there is none (not a recording).
    pub fn header_of(&self, path: &Path) -> Result<&Header, String> {
        self.header.as_ref().ok_or_else(|| format!("{}: no header: not a recording", path.display()))
    }

    /// One line about the recording at `path`: robot, scenario, writer, files and frames.
    pub fn describe(&self, path: &Path) -> String {
        let st = &self.stats;
        let (robot, scenario, run, software) = self
            .header
            .as_ref()
            .map_or(("?", "?", "?", "?"), |h| (&h.robot[..], &h.scenario_name[..], &h.run[..], &h.software[..]));
        format!(
            "{}: robot `{robot}`, scenario `{scenario}` run `{run}`, written by {software}; {} files, {} frames, {} torn, {} corrupt",
            path.display(),
            st.files,
            st.frames,
            st.torn,
            st.corrupt
        )
    }
}

/// The files of `path`: itself, or the recording's files in the folder.
pub fn paths(path: &Path) -> Result<Vec<PathBuf>, String> {
    if path.is_dir() {
        let v: Vec<PathBuf> =
            files(path).map_err(|e| format!("{}: {e}", path.display()))?.into_iter().map(|(_, p)| p).collect();
        if v.is_empty() {
            return Err(format!("{}: no recording files (rec-NNNNN.rec) in this folder", path.display()));
        }
        Ok(v)
    } else if path.exists() {
        Ok(vec![path.to_path_buf()])
    } else {
        Err(format!("{}: no such file or folder", path.display()))
    }
}

/// Splits one file's bytes into records.
pub fn read_bytes(bytes: &mut [u8], rec: &mut Recording) -> Result<(), String> {
    rec.stats.files += 1;
    let mut start = 0;
    let n = bytes.len();
    while start < n {
        let end = bytes[start..].iter().position(|&b| b == 0).map(|i| start + i);
        let Some(end) = end else {
            rec.stats.torn += 1;
            break;
        };
        let frame = &mut bytes[start..end];
        start = end + 1;
        if frame.is_empty() {
            continue;
        }
        match decode(frame) {
            Ok(Record::Header(h)) => {
                if h.format_version > FORMAT_VERSION {
                    return Err(format!(
                        "written in format {} by `{}`; this reader knows format {FORMAT_VERSION}",
                        h.format_version, h.software
                    ));
                }
                rec.stats.frames += 1;
                if rec.header.is_none() {
                    rec.header = Some(h);
                }
            }
            Ok(r) => {
                rec.stats.frames += 1;
                rec.records.push(r);
            }
            Err(FrameError::Cobs | FrameError::Short | FrameError::Crc | FrameError::Decode) => rec.stats.corrupt += 1,
        }
    }
    Ok(())
}

/// Reads a recording (a file or a folder).
pub fn read(path: &Path) -> Result<Recording, String> {
    let mut rec = Recording::default();
    for p in paths(path)? {
        let mut bytes = std::fs::read(&p).map_err(|e| format!("{}: {e}", p.display()))?;
        read_bytes(&mut bytes, &mut rec).map_err(|e| format!("{}: {e}", p.display()))?;
    }
    Ok(rec)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::Encoder;
    use shared_types::VelocityCommand;

    fn cmd(seq: u64) -> Record {
        Record::Command { rx_ns: seq, msg: VelocityCommand { seq, ..Default::default() } }
    }

    #[test]
    fn a_torn_last_frame_is_skipped_and_counted_and_corruption_is_local() {
        let mut enc = Encoder::default();
        let mut bytes = vec![];
        for s in 0..10 {
            bytes.extend_from_slice(enc.frame(&cmd(s)).unwrap());
        }
        // corrupt frame 3, tear frame 9
        let f3 = bytes.iter().enumerate().filter(|(_, b)| **b == 0).nth(2).unwrap().0 + 3;
        bytes[f3] ^= 0x10;
        let cut = bytes.len() - 5;
        let mut rec = Recording::default();
        read_bytes(&mut bytes[..cut], &mut rec).unwrap();
        assert_eq!((rec.stats.frames, rec.stats.corrupt, rec.stats.torn), (8, 1, 1));
        let seqs: Vec<u64> =
            rec.records.iter().map(|r| if let Record::Command { msg, .. } = r { msg.seq } else { 99 }).collect();
        assert_eq!(seqs, [0, 1, 2, 4, 5, 6, 7, 8]);
    }
}
