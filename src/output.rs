//! Output files written whole or not at all: data goes to a temporary file in the
//! target's directory and is renamed over the target only when complete, so a failed
//! run never leaves a truncated log or CSV behind.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::Context;

/// A file being written; becomes visible at its path on [`commit`](AtomicFile::commit).
/// A target that exists and is not a regular file (`/dev/stdout`, `/dev/null`, a FIFO)
/// is written directly: renaming over it would replace the device node itself.
pub struct AtomicFile {
    path: PathBuf,
    target: Target,
}

enum Target {
    Temp(tempfile::NamedTempFile),
    Direct(File),
}

impl AtomicFile {
    /// Starts writing `path` (its directory must exist).
    pub fn create(path: impl AsRef<Path>) -> anyhow::Result<AtomicFile> {
        let path = path.as_ref().to_owned();
        if let Ok(meta) = std::fs::metadata(&path)
            && !meta.is_file()
        {
            if meta.is_dir() {
                anyhow::bail!("{}: is a directory, expected a file", path.display());
            }
            let f = std::fs::OpenOptions::new()
                .write(true)
                .open(&path)
                .with_context(|| format!("{}: cannot open for writing", path.display()))?;
            return Ok(AtomicFile {
                path,
                target: Target::Direct(f),
            });
        }
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.to_owned(),
            _ => PathBuf::from("."),
        };
        let tmp = tempfile::Builder::new()
            .prefix(".sideslip-")
            .tempfile_in(&dir)
            .with_context(|| {
                format!(
                    "{}: cannot create a file in {}",
                    path.display(),
                    dir.display()
                )
            })?;
        Ok(AtomicFile {
            path,
            target: Target::Temp(tmp),
        })
    }

    /// A buffered writer into the temporary file.
    pub fn writer(&self) -> anyhow::Result<BufWriter<File>> {
        let f = match &self.target {
            Target::Temp(t) => t.as_file(),
            Target::Direct(f) => f,
        }
        .try_clone()
        .with_context(|| format!("{}: cannot write", self.path.display()))?;
        Ok(BufWriter::with_capacity(1 << 16, f))
    }

    /// The final path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Renames the finished file into place. `writer` must have been flushed.
    pub fn commit(self) -> anyhow::Result<()> {
        let tmp = match self.target {
            Target::Temp(t) => t,
            Target::Direct(_) => return Ok(()),
        };
        tmp.as_file().sync_all().ok();
        let path = self.path;
        tmp.persist(&path).map_err(|e| e.error).with_context(|| {
            format!(
                "{}: cannot move the finished file into place",
                path.display()
            )
        })?;
        Ok(())
    }
}

/// Flushes a writer, naming the file on failure.
pub fn flush(w: &mut impl Write, path: &Path) -> anyhow::Result<()> {
    w.flush()
        .with_context(|| format!("{}: write failed", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_device_or_fifo_target_is_written_in_place_not_replaced() {
        // Found when `sideslip replay --out /dev/null` (run as root) renamed its
        // temporary file over /dev/null. A FIFO stands in for the device here.
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("out.fifo");
        let st = std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap();
        assert!(st.success());
        let reader = {
            let fifo = fifo.clone();
            std::thread::spawn(move || std::fs::read_to_string(fifo).unwrap())
        };
        let f = AtomicFile::create(&fifo).unwrap();
        let mut w = f.writer().unwrap();
        w.write_all(b"through the pipe\n").unwrap();
        flush(&mut w, &fifo).unwrap();
        drop(w);
        f.commit().unwrap();
        assert_eq!(reader.join().unwrap(), "through the pipe\n");
        use std::os::unix::fs::FileTypeExt;
        let kind = std::fs::symlink_metadata(&fifo).unwrap().file_type();
        assert!(kind.is_fifo(), "the FIFO was replaced: {kind:?}");
        let leftovers: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(leftovers.len(), 1, "no temporary file left behind");
        let e = AtomicFile::create(dir.path()).err().expect("a directory");
        assert!(e.to_string().contains("is a directory"), "{e}");
    }

    #[test]
    fn a_regular_file_appears_only_on_commit() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("o.txt");
        std::fs::write(&p, "old").unwrap();
        let f = AtomicFile::create(&p).unwrap();
        let mut w = f.writer().unwrap();
        w.write_all(b"new").unwrap();
        flush(&mut w, &p).unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "old");
        f.commit().unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "new");
    }
}
