//! Reading an input file whole, safely: only a regular file (a FIFO, a device or a directory
//! would block or never end), and only up to a size the caller bounds before anything is read.

use std::io::Read;
use std::path::Path;

/// Reads the regular file `path` whole if it holds at most `max_bytes` bytes; the error says
/// what the path is when it is not a regular file, or its size and the bound.
pub fn read_input(path: &Path, max_bytes: u64) -> std::io::Result<Vec<u8>> {
    use std::io::{Error, ErrorKind};
    let meta = std::fs::metadata(path)?;
    if !meta.is_file() {
        let kind = if meta.is_dir() {
            "a directory"
        } else {
            "not a regular file (a pipe, socket or device)"
        };
        return Err(Error::new(
            ErrorKind::InvalidInput,
            format!("{kind}: expected a regular file"),
        ));
    }
    if meta.len() > max_bytes {
        return Err(Error::new(
            ErrorKind::InvalidData,
            format!(
                "{} bytes: expected at most {max_bytes} bytes for this kind of file",
                meta.len()
            ),
        ));
    }
    let mut bytes = Vec::new();
    // The file may grow between the check and the read: never read past the bound.
    std::fs::File::open(path)?
        .take(max_bytes + 1)
        .read_to_end(&mut bytes)?;
    if bytes.len() as u64 > max_bytes {
        return Err(Error::new(
            ErrorKind::InvalidData,
            format!("grew past {max_bytes} bytes while being read"),
        ));
    }
    Ok(bytes)
}

/// [`read_input`] as UTF-8 text.
pub fn read_input_text(path: &Path, max_bytes: u64) -> std::io::Result<String> {
    String::from_utf8(read_input(path, max_bytes)?).map_err(|e| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to()),
        )
    })
}

/// Bound of a text file that describes something small (a config, an objects or split file, a
/// report, a hand description): 256 MiB.
pub const MAX_TEXT_BYTES: u64 = 256 << 20;

/// Bound of an archive or array file (npz, npy, pickle, a PyTorch checkpoint): 4 GiB.
pub const MAX_ARCHIVE_BYTES: u64 = 4 << 30;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_regular_files_within_the_bound_are_read() {
        let tmp = tempfile::tempdir().unwrap();
        let f = tmp.path().join("a.txt");
        std::fs::write(&f, "hello").unwrap();
        assert_eq!(read_input_text(&f, 5).unwrap(), "hello");
        let e = read_input(&f, 4).unwrap_err().to_string();
        assert!(e.contains("5 bytes") && e.contains("at most 4"), "{e}");
        let e = read_input(tmp.path(), 100).unwrap_err().to_string();
        assert!(e.contains("a directory"), "{e}");
        let fifo = tmp.path().join("fifo");
        assert!(std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success());
        let e = read_input(&fifo, 100).unwrap_err().to_string();
        assert!(e.contains("not a regular file"), "{e}");
    }
}
