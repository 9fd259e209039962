//! Opening a recording, and reading from it without short reads.

use std::fs::File;
use std::io::Read;
use std::path::Path;

use crate::LogError;

/// Opens `path` for reading if it is a regular file. Anything else (a
/// FIFO, whose open would block until a writer comes; a directory; a
/// device) is refused from its metadata, before any open.
pub fn open_regular(path: &Path) -> Result<File, LogError> {
    let refuse = |what: &str| {
        LogError::io(
            path,
            std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                format!("is {what}: expected a regular file (an MCAP recording)"),
            ),
        )
    };
    let meta = std::fs::metadata(path).map_err(|e| LogError::io(path, e))?;
    if !meta.is_file() {
        return Err(refuse(file_kind(&meta.file_type())));
    }
    let file = File::open(path).map_err(|e| LogError::io(path, e))?;
    // Swapped for something else between the two calls: still refused.
    let meta = file.metadata().map_err(|e| LogError::io(path, e))?;
    if !meta.is_file() {
        return Err(refuse(file_kind(&meta.file_type())));
    }
    Ok(file)
}

/// "a directory", "a FIFO (named pipe)", ...: what a path that is not a regular file is.
fn file_kind(t: &std::fs::FileType) -> &'static str {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if t.is_fifo() {
            return "a FIFO (named pipe)";
        }
        if t.is_socket() {
            return "a socket";
        }
        if t.is_char_device() {
            return "a character device";
        }
        if t.is_block_device() {
            return "a block device";
        }
    }
    if t.is_dir() {
        "a directory"
    } else {
        "not a regular file"
    }
}

/// Reads exactly `buf.len()` bytes or as many as the file still has.
pub(super) fn read_full(r: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}
