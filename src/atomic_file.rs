//! Atomic file writes, the one way this crate replaces a file on disk.
//!
//! A leaf module on purpose: the motion core (BVH, dataset cache), the model
//! (checkpoints), the file formats in `io` and the studio (projects,
//! autosave) all write through it, and none of them has to depend on another
//! to do so.

use std::io::Write;
use std::path::Path;

/// Writes `bytes` to a temporary file beside `path`, syncs it, then renames
/// it over `path`, so a crash never leaves a half-written file behind. On
/// any failure (a full disk, a folder that vanished) the temporary file is
/// removed and `path` is as it was.
pub fn write(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_through(path, bytes, |tmp| std::fs::File::create(tmp))
}

/// Where the bytes go before the rename: a file, or in tests one that fails.
trait Sink: Write {
    fn sync(&mut self) -> std::io::Result<()>;
}

impl Sink for std::fs::File {
    fn sync(&mut self) -> std::io::Result<()> {
        self.sync_all()
    }
}

fn write_through<S: Sink>(path: &Path, bytes: &[u8], create: impl FnOnce(&Path) -> std::io::Result<S>) -> std::io::Result<()> {
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "out".into());
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let written = create(&tmp).and_then(|mut f| {
        f.write_all(bytes)?;
        f.sync()
    });
    written.and_then(|_| std::fs::rename(&tmp, path)).inspect_err(|_| {
        let _ = std::fs::remove_file(&tmp);
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A disk that fills up after `room` bytes.
    struct FullDisk {
        file: std::fs::File,
        room: usize,
    }

    impl Write for FullDisk {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            if self.room == 0 {
                return Err(std::io::Error::new(std::io::ErrorKind::StorageFull, "no space left on device"));
            }
            let n = buf.len().min(self.room);
            self.room -= n;
            self.file.write(&buf[..n])
        }
        fn flush(&mut self) -> std::io::Result<()> {
            self.file.flush()
        }
    }

    impl Sink for FullDisk {
        fn sync(&mut self) -> std::io::Result<()> {
            self.file.sync_all()
        }
    }

    #[test]
    fn a_full_disk_keeps_the_old_file_and_leaves_no_temporary_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("shot.nemf.json");
        write(&p, b"old version").unwrap();
        let e = write_through(&p, &[7u8; 10_000], |tmp| Ok(FullDisk { file: std::fs::File::create(tmp)?, room: 4096 })).unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::StorageFull);
        assert_eq!(std::fs::read(&p).unwrap(), b"old version");
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().flatten().map(|e| e.file_name()).collect();
        assert_eq!(names.len(), 1, "left behind: {names:?}");
        // With room, the same write lands.
        write_through(&p, &[7u8; 10_000], |tmp| Ok(FullDisk { file: std::fs::File::create(tmp)?, room: 1 << 20 })).unwrap();
        assert_eq!(std::fs::read(&p).unwrap().len(), 10_000);
    }
}
