//! A pseudo-terminal for the firmware emulator: the master stays with us, the slave's name is
//! linked at the path the client opens. The pty survives clients closing and reopening it; we
//! keep a slave descriptor open ourselves so that the master never sees a hang-up, and set the
//! line raw at once (an echoing line would send our SIPs back to us).

use std::ffi::CStr;
use std::io;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The emulator's end of a pty.
pub struct Pty {
    master: OwnedFd,
    _slave: OwnedFd,
    link: PathBuf,
    /// The slave device, e.g. /dev/pts/3.
    pub slave_name: String,
}

fn check(r: libc::c_int, what: &str) -> io::Result<libc::c_int> {
    if r < 0 {
        Err(io::Error::new(io::Error::last_os_error().kind(), format!("{what}: {}", io::Error::last_os_error())))
    } else {
        Ok(r)
    }
}

impl Pty {
    /// Opens a pty and links its slave at `link` (replacing a stale link).
    pub fn open(link: &Path) -> io::Result<Pty> {
        let (mut m, mut s) = (0, 0);
        // SAFETY: openpty writes two descriptors; name, termios and winsize may be null.
        check(
            unsafe { libc::openpty(&mut m, &mut s, std::ptr::null_mut(), std::ptr::null(), std::ptr::null()) },
            "openpty",
        )?;
        // SAFETY: openpty returned two fresh descriptors that we now own.
        let (master, slave) = unsafe { (OwnedFd::from_raw_fd(m), OwnedFd::from_raw_fd(s)) };
        // SAFETY: termios is plain data; tcgetattr fills it, cfmakeraw edits it.
        unsafe {
            let mut t: libc::termios = std::mem::zeroed();
            check(libc::tcgetattr(slave.as_raw_fd(), &mut t), "tcgetattr")?;
            libc::cfmakeraw(&mut t);
            check(libc::tcsetattr(slave.as_raw_fd(), libc::TCSANOW, &t), "tcsetattr")?;
            let flags = check(libc::fcntl(master.as_raw_fd(), libc::F_GETFL), "fcntl")?;
            check(libc::fcntl(master.as_raw_fd(), libc::F_SETFL, flags | libc::O_NONBLOCK), "fcntl")?;
        }
        let mut name = [0 as libc::c_char; 128];
        // SAFETY: ttyname_r writes a NUL-terminated name into our buffer.
        check(unsafe { libc::ttyname_r(slave.as_raw_fd(), name.as_mut_ptr(), name.len()) }, "ttyname_r")?;
        // SAFETY: NUL-terminated by ttyname_r.
        let slave_name = unsafe { CStr::from_ptr(name.as_ptr()) }.to_string_lossy().into_owned();
        let _ = std::fs::remove_file(link);
        std::os::unix::fs::symlink(&slave_name, link)?;
        Ok(Pty { master, _slave: slave, link: link.to_path_buf(), slave_name })
    }

    /// Reads what arrives within `timeout` (0 when nothing).
    pub fn read_timeout(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
        let mut pfd = libc::pollfd { fd: self.master.as_raw_fd(), events: libc::POLLIN, revents: 0 };
        let ms = timeout.as_millis().min(i32::MAX as u128) as libc::c_int;
        // SAFETY: one valid pollfd.
        let r = unsafe { libc::poll(&mut pfd, 1, ms) };
        if r <= 0 {
            return Ok(0);
        }
        // SAFETY: reading into our buffer from our descriptor.
        let n = unsafe { libc::read(self.master.as_raw_fd(), buf.as_mut_ptr().cast(), buf.len()) };
        if n < 0 {
            let e = io::Error::last_os_error();
            return if matches!(e.kind(), io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted)
                || e.raw_os_error() == Some(libc::EIO)
            {
                Ok(0)
            } else {
                Err(e)
            };
        }
        Ok(n as usize)
    }

    /// Writes bytes; when nobody reads and the line's buffer is full they are dropped (a real
    /// robot's UART does not wait either). Returns whether everything was written.
    pub fn write(&mut self, bytes: &[u8]) -> bool {
        // SAFETY: writing our buffer to our descriptor.
        let n = unsafe { libc::write(self.master.as_raw_fd(), bytes.as_ptr().cast(), bytes.len()) };
        n == bytes.len() as isize
    }
}

impl Drop for Pty {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.link);
    }
}
