//! Reading inputs within bounds: every file crowntwin reads (rig logs in CSV or MCAP, wave
//! logs, models, scenes, bridge and rig-simulator configs, tag maps, sweep specs and fleet
//! manifests, a sweep's own plan files) is opened here, and only when it is a regular file no
//! larger than the bound of its kind. A device (`/dev/zero`, `/dev/urandom`), a FIFO, a socket
//! or a directory is refused with its path before a byte is read; a file that grows past its
//! bound while being read (or reports a wrong size, as `/proc` files do) is cut at the bound and
//! refused.
//!
//! The bounds ([`Kind::limit`]):
//! - a log ([`Kind::Log`]): [`MAX_LOG_BYTES`], 8 GiB. A day at the PLC's 500 Hz with every
//!   channel of `data::channels` is 4.3·10⁷ rows, about 6 GB of CSV text (≈ 140 bytes a row) and
//!   less in MCAP; a replay runs through at most a day (`data::MAX_REPLAY_SPAN_S`).
//! - a text file ([`Kind::Text`]: TOML, JSON): [`MAX_TEXT_BYTES`], 16 MiB. The largest shipped
//!   scene, model or sweep spec is a few kB; a fleet manifest of a thousand rigs is under 1 MB.

use std::fs::File;
use std::io::{self, Read};
use std::path::Path;

/// Largest log file read (CSV or MCAP), bytes: 8 GiB (a day of 500 Hz logging, module header).
pub const MAX_LOG_BYTES: u64 = 8 << 30;
/// Largest text file read (TOML, JSON), bytes: 16 MiB.
pub const MAX_TEXT_BYTES: u64 = 16 << 20;

/// What a file is read as; gives the bound and the word in errors.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// A rig log or recording (CSV, MCAP).
    Log,
    /// A TOML or JSON file (model, scene, config, tag map, sweep spec, plan).
    Text,
}

impl Kind {
    /// The largest file of this kind, bytes.
    pub fn limit(self) -> u64 {
        match self {
            Kind::Log => MAX_LOG_BYTES,
            Kind::Text => MAX_TEXT_BYTES,
        }
    }

    /// The kind in words.
    pub fn as_str(self) -> &'static str {
        match self {
            Kind::Log => "log",
            Kind::Text => "text file",
        }
    }
}

/// Why an input was not read.
#[derive(Debug, thiserror::Error)]
pub enum InputError {
    /// The path is not a regular file.
    #[error("{path}: is a {what}, not a regular file; give a file")]
    NotAFile {
        /// The path.
        path: String,
        /// What it is (directory, FIFO, character device, ...).
        what: &'static str,
    },
    /// The file is larger than its kind allows.
    #[error("{path}: more than {limit} bytes ({}), the most a {kind} may have", human(*limit))]
    TooLarge {
        /// The path.
        path: String,
        /// The bound, bytes.
        limit: u64,
        /// The kind.
        kind: &'static str,
    },
    /// The file system refused.
    #[error("{path}: cannot read: {cause}")]
    Io {
        /// The path.
        path: String,
        /// Cause (printed, not returned as the source).
        cause: io::Error,
    },
}

impl InputError {
    /// The message without the path (for errors that name the file themselves).
    pub fn detail(&self) -> String {
        match self {
            InputError::NotAFile { what, .. } => format!("is a {what}, not a regular file; give a file"),
            InputError::TooLarge { limit, kind, .. } => {
                format!(
                    "more than {limit} bytes ({}), the most a {kind} may have",
                    human(*limit)
                )
            }
            InputError::Io { cause, .. } => format!("cannot read: {cause}"),
        }
    }
}

fn human(b: u64) -> String {
    if b >= 1 << 30 {
        format!("{} GiB", b >> 30)
    } else if b >= 1 << 20 {
        format!("{} MiB", b >> 20)
    } else {
        format!("{b} B")
    }
}

#[cfg(unix)]
fn file_type_name(ft: std::fs::FileType) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    if ft.is_dir() {
        "directory"
    } else if ft.is_fifo() {
        "FIFO (named pipe)"
    } else if ft.is_char_device() {
        "character device"
    } else if ft.is_block_device() {
        "block device"
    } else if ft.is_socket() {
        "socket"
    } else {
        "special file"
    }
}

#[cfg(not(unix))]
fn file_type_name(ft: std::fs::FileType) -> &'static str {
    if ft.is_dir() { "directory" } else { "special file" }
}

/// A reader that fails with [`io::ErrorKind::FileTooLarge`] once more than its bound was read
/// (the file grew while being read, or its size was misreported).
#[derive(Debug)]
pub struct Bounded<R> {
    inner: R,
    left: u64,
    limit: u64,
}

impl<R: Read> Read for Bounded<R> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        if self.left == 0 {
            // One byte more tells a file of exactly the bound from a longer one.
            let mut probe = [0u8; 1];
            return match self.inner.read(&mut probe)? {
                0 => Ok(0),
                _ => Err(io::Error::new(
                    io::ErrorKind::FileTooLarge,
                    format!("more than {} bytes", self.limit),
                )),
            };
        }
        let n = buf.len().min(usize::try_from(self.left).unwrap_or(usize::MAX));
        let got = self.inner.read(&mut buf[..n])?;
        self.left -= got as u64;
        Ok(got)
    }
}

/// Opens `path` for reading as a `kind`: a regular file (symbolic links followed) of at most
/// `kind.limit()` bytes. The reader stops with an error past the bound whatever the file does.
pub fn open(path: &Path, kind: Kind) -> Result<Bounded<File>, InputError> {
    open_limited(path, kind, kind.limit())
}

/// [`open`] with an explicit bound (tests, and readers with a tighter bound of their own).
pub fn open_limited(path: &Path, kind: Kind, limit: u64) -> Result<Bounded<File>, InputError> {
    let name = || path.display().to_string();
    let io_err = |cause| InputError::Io { path: name(), cause };
    // Look before opening: opening a FIFO blocks until a writer comes.
    let meta = std::fs::metadata(path).map_err(io_err)?;
    if !meta.is_file() {
        return Err(InputError::NotAFile {
            path: name(),
            what: file_type_name(meta.file_type()),
        });
    }
    let file = open_nonblocking(path).map_err(io_err)?;
    // What was opened is what counts (the path may have been replaced in between).
    let meta = file.metadata().map_err(io_err)?;
    if !meta.is_file() {
        return Err(InputError::NotAFile {
            path: name(),
            what: file_type_name(meta.file_type()),
        });
    }
    if meta.len() > limit {
        return Err(too_large(path, kind, limit));
    }
    Ok(Bounded {
        inner: file,
        left: limit,
        limit,
    })
}

#[cfg(unix)]
fn open_nonblocking(path: &Path) -> io::Result<File> {
    use std::os::unix::fs::OpenOptionsExt;
    // O_NONBLOCK: a FIFO swapped in after the look above does not hang the open; on a regular
    // file the flag changes nothing.
    std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK)
        .open(path)
}

#[cfg(not(unix))]
fn open_nonblocking(path: &Path) -> io::Result<File> {
    File::open(path)
}

fn too_large(path: &Path, kind: Kind, limit: u64) -> InputError {
    InputError::TooLarge {
        path: path.display().to_string(),
        limit,
        kind: kind.as_str(),
    }
}

/// Maps an error of a [`Bounded`] reader on `path`: past the bound it is [`InputError::TooLarge`].
pub fn read_error(path: &Path, kind: Kind, e: io::Error) -> InputError {
    if e.kind() == io::ErrorKind::FileTooLarge {
        too_large(path, kind, kind.limit())
    } else {
        InputError::Io {
            path: path.display().to_string(),
            cause: e,
        }
    }
}

/// The bytes of `path` read as a `kind` ([`open`]).
pub fn read(path: &Path, kind: Kind) -> Result<Vec<u8>, InputError> {
    read_limited(path, kind, kind.limit())
}

/// [`read`] with an explicit bound.
pub fn read_limited(path: &Path, kind: Kind, limit: u64) -> Result<Vec<u8>, InputError> {
    let mut r = open_limited(path, kind, limit)?;
    let mut v = Vec::new();
    r.read_to_end(&mut v).map_err(|e| {
        if e.kind() == io::ErrorKind::FileTooLarge {
            too_large(path, kind, limit)
        } else {
            InputError::Io {
                path: path.display().to_string(),
                cause: e,
            }
        }
    })?;
    Ok(v)
}

/// The text of `path` (UTF-8), read as [`Kind::Text`].
pub fn read_text(path: &Path) -> Result<String, InputError> {
    let bytes = read(path, Kind::Text)?;
    String::from_utf8(bytes).map_err(|e| InputError::Io {
        path: path.display().to_string(),
        cause: io::Error::new(
            io::ErrorKind::InvalidData,
            format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to()),
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn devices_directories_and_fifos_are_refused_by_path() {
        let d = tempfile::tempdir().expect("tempdir");
        for (p, what) in [(Path::new("/dev/zero"), "character device"), (d.path(), "directory")] {
            match read_text(p) {
                Err(InputError::NotAFile { path, what: w }) => {
                    assert_eq!(path, p.display().to_string());
                    assert_eq!(w, what);
                }
                other => panic!("{}: {other:?}", p.display()),
            }
        }
        #[cfg(unix)]
        {
            let fifo = d.path().join("pipe");
            let c = std::ffi::CString::new(fifo.as_os_str().as_encoded_bytes()).expect("path");
            // SAFETY: a valid NUL-terminated path.
            assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
            assert!(matches!(read(&fifo, Kind::Log), Err(InputError::NotAFile { .. })));
        }
    }

    #[test]
    fn a_file_over_its_bound_is_refused_and_one_at_it_is_read() {
        let d = tempfile::tempdir().expect("tempdir");
        let p = d.path().join("a.toml");
        std::fs::write(&p, b"0123456789").expect("write");
        assert_eq!(read_limited(&p, Kind::Text, 10).expect("at the bound").len(), 10);
        let e = read_limited(&p, Kind::Text, 9).expect_err("over");
        assert!(e.to_string().contains("more than 9 bytes"), "{e}");
        assert!(e.to_string().contains(&p.display().to_string()), "{e}");
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
        /// Any file either loads whole (within its bound) or is refused naming the file and the
        /// bound; nothing in between.
        #[test]
        fn any_file_is_read_whole_or_refused_by_name(len in 0usize..3000, limit in 0u64..3000, byte in 0u8..=255) {
            let d = tempfile::tempdir().expect("tempdir");
            let p = d.path().join("x.bin");
            std::fs::write(&p, vec![byte; len]).expect("write");
            match read_limited(&p, Kind::Log, limit) {
                Ok(v) => {
                    proptest::prop_assert!(len as u64 <= limit);
                    proptest::prop_assert_eq!(v.len(), len);
                }
                Err(e) => {
                    proptest::prop_assert!(len as u64 > limit);
                    let m = e.to_string();
                    proptest::prop_assert!(m.contains(&p.display().to_string()) && m.contains(&limit.to_string()), "{}", m);
                }
            }
        }
    }

    #[test]
    fn a_reader_stops_at_its_bound_whatever_the_size_said() {
        let mut r = Bounded {
            inner: io::repeat(7),
            left: 100,
            limit: 100,
        };
        let mut v = Vec::new();
        let e = r.read_to_end(&mut v).expect_err("endless");
        assert_eq!(e.kind(), io::ErrorKind::FileTooLarge);
        assert_eq!(v.len(), 100);
    }
}
