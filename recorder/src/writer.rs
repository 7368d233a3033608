//! The files of a recording, in one folder: `rec-00000.rec`, `rec-00001.rec`, ... Each starts
//! with the [`Header`] (its `file_index` set) and takes frames until it is larger than
//! [`Rotation::max_file_bytes`] or older than [`Rotation::max_file_s`]; then the next file
//! begins. When the folder's files together exceed [`Rotation::max_total_bytes`], the oldest go.
//!
//! The frames that are waiting are written with one `write(2)` on an unbuffered file (a batch:
//! what the recorder took from the bus in one drain, a millisecond's worth): what returned is in
//! the kernel's page cache and survives the recorder's death; only the frame being written when
//! it died can be torn, and the reader skips it. A batch costs one system call however many
//! frames it holds, which is how the recorder keeps up with a lock-step burst.

use std::collections::VecDeque;
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::frame::Encoder;
use crate::record::{Header, Record};

/// When files rotate and how much a recording keeps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rotation {
    /// A file grows to about this size [bytes].
    pub max_file_bytes: u64,
    /// A file covers at most this long [s].
    pub max_file_s: f64,
    /// The files of the recording together stay under this [bytes] (oldest deleted first; the
    /// current file always stays).
    pub max_total_bytes: u64,
}

impl Default for Rotation {
    fn default() -> Self {
        Self { max_file_bytes: 64 << 20, max_file_s: 3600.0, max_total_bytes: 1 << 30 }
    }
}

/// The file name of a recording's file `index`.
pub fn file_name(index: u32) -> String {
    format!("rec-{index:05}.rec")
}

/// The recording's files in `dir`, oldest first: (index, path).
pub fn files(dir: &Path) -> std::io::Result<Vec<(u32, PathBuf)>> {
    let mut v = vec![];
    for e in std::fs::read_dir(dir)? {
        let p = e?.path();
        let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if let Some(i) = name.strip_prefix("rec-").and_then(|r| r.strip_suffix(".rec")).and_then(|n| n.parse().ok()) {
            v.push((i, p));
        }
    }
    v.sort();
    Ok(v)
}

/// Writes a recording.
pub struct Writer {
    dir: PathBuf,
    rotation: Rotation,
    header: Header,
    encoder: Encoder,
    /// The frames of the batch being written (reused).
    batch: Vec<u8>,
    file: File,
    file_bytes: u64,
    file_started_ns: u64,
    index: u32,
    /// Closed files still kept: (path, size).
    kept: VecDeque<(PathBuf, u64)>,
    /// Frames written, files started, files deleted by the size bound.
    pub frames: u64,
    /// Files started.
    pub files_started: u64,
    /// Files removed by the total size bound.
    pub files_deleted: u64,
    /// The clock mapping written after every header.
    clock: Option<Record>,
}

impl Writer {
    /// Starts a recording in `dir` (created if needed). A folder that already holds a
    /// recording continues after its last file, so nothing recorded is overwritten.
    pub fn create(dir: &Path, header: Header, rotation: Rotation, now_ns: u64) -> Result<Writer, String> {
        std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        let existing = files(dir).map_err(|e| format!("cannot list {}: {e}", dir.display()))?;
        let index = existing.last().map_or(0, |(i, _)| i + 1);
        let kept = existing
            .into_iter()
            .map(|(_, p)| {
                let n = std::fs::metadata(&p).map_or(0, |m| m.len());
                (p, n)
            })
            .collect();
        let (file, path) = open(dir, index)?;
        let mut w = Writer {
            dir: dir.to_path_buf(),
            rotation,
            header,
            encoder: Encoder::default(),
            batch: Vec::with_capacity(1 << 16),
            file,
            file_bytes: 0,
            file_started_ns: now_ns,
            index,
            kept,
            frames: 0,
            files_started: 1,
            files_deleted: 0,
            clock: None,
        };
        w.write_header().map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        w.enforce_total();
        Ok(w)
    }

    /// The current file.
    pub fn path(&self) -> PathBuf {
        self.dir.join(file_name(self.index))
    }

    fn write_header(&mut self) -> std::io::Result<()> {
        self.header.file_index = self.index;
        let h = Record::Header(self.header.clone());
        self.put(&h)?;
        if let Some(c) = self.clock.clone() {
            self.put(&c)?;
        }
        Ok(())
    }

    /// Keeps the mapping of the monotonic clock `mono_ns` onto the Unix clock `unix_ns`, read
    /// once: written now and after the header of every file that follows.
    pub fn set_clock(&mut self, mono_ns: u64, unix_ns: u64) -> std::io::Result<()> {
        let c = Record::Clock { mono_ns, unix_ns };
        self.put(&c)?;
        self.clock = Some(c);
        Ok(())
    }

    fn put(&mut self, r: &Record) -> std::io::Result<()> {
        let f = self.encoder.frame(r).map_err(std::io::Error::other)?;
        // one write per frame: no user-space buffer to lose
        self.file.write_all(f)?;
        self.file_bytes += f.len() as u64;
        self.frames += 1;
        Ok(())
    }

    /// Writes one record at `now_ns`, rotating first when the file is full or old.
    pub fn write(&mut self, now_ns: u64, r: &Record) -> std::io::Result<()> {
        self.write_batch(now_ns, std::slice::from_ref(r))
    }

    /// Writes `records` at `now_ns` with one `write(2)`, rotating first when the file is full
    /// or old. A record that cannot be encoded is skipped and counted as an error.
    pub fn write_batch(&mut self, now_ns: u64, records: &[Record]) -> std::io::Result<()> {
        if records.is_empty() {
            return Ok(());
        }
        let age_s = now_ns.saturating_sub(self.file_started_ns) as f64 * 1e-9;
        if self.file_bytes >= self.rotation.max_file_bytes || age_s >= self.rotation.max_file_s {
            self.rotate(now_ns)?;
        }
        self.batch.clear();
        let mut bad = None;
        let mut n = 0;
        for r in records {
            match self.encoder.frame(r) {
                Ok(f) => {
                    self.batch.extend_from_slice(f);
                    n += 1;
                }
                Err(e) => bad = Some(e),
            }
        }
        self.file.write_all(&self.batch)?;
        self.file_bytes += self.batch.len() as u64;
        self.frames += n;
        match bad {
            Some(e) => Err(std::io::Error::other(e)),
            None => Ok(()),
        }
    }

    fn rotate(&mut self, now_ns: u64) -> std::io::Result<()> {
        self.file.sync_data()?;
        self.kept.push_back((self.path(), self.file_bytes));
        self.index += 1;
        let (file, _) = open(&self.dir, self.index).map_err(std::io::Error::other)?;
        self.file = file;
        self.file_bytes = 0;
        self.file_started_ns = now_ns;
        self.files_started += 1;
        self.write_header()?;
        self.enforce_total();
        Ok(())
    }

    fn enforce_total(&mut self) {
        let mut total: u64 = self.kept.iter().map(|k| k.1).sum::<u64>() + self.file_bytes;
        while total > self.rotation.max_total_bytes {
            let Some((p, n)) = self.kept.pop_front() else { break };
            if std::fs::remove_file(&p).is_ok() {
                self.files_deleted += 1;
            }
            total -= n;
        }
    }

    /// Flushes the current file to the disk (on a clean stop).
    pub fn finish(self) -> std::io::Result<()> {
        self.file.sync_data()
    }
}

fn open(dir: &Path, index: u32) -> Result<(File, PathBuf), String> {
    let path = dir.join(file_name(index));
    let f = OpenOptions::new()
        .create_new(true)
        .append(true)
        .open(&path)
        .map_err(|e| format!("cannot create {}: {e}", path.display()))?;
    Ok((f, path))
}
