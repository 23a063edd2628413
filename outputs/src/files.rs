//! Files written whole or not at all, and write errors that name the file and say the cause
//! once. A file is written under a temporary name beside its final one and renamed into place
//! when whole, so a full disk, a read-only folder or an interrupt never leaves a 0-byte or half
//! file under the name a user (or a script) reads.

use std::io;
use std::path::{Path, PathBuf};

/// A file could not be written. One line: the file, then the cause (the cause is not also a
/// `source`, so a printed chain says it once).
#[derive(Debug, thiserror::Error)]
#[error("{}: {cause}", path.display())]
pub struct WriteError {
    pub path: PathBuf,
    pub cause: io::Error,
}

impl WriteError {
    pub fn new(path: &Path, cause: io::Error) -> Self {
        Self { path: path.to_path_buf(), cause }
    }

    /// Something that is not a file stands at the final name: the target is foreign input
    /// (exit 2), not a failure of the machine.
    pub fn in_the_way(&self) -> bool {
        self.cause.kind() == io::ErrorKind::IsADirectory
    }
}

/// A file on its way to `path`: written at [`Staged::tmp`], renamed by [`Staged::commit`], and
/// removed if dropped uncommitted (an error or an interrupt on the way).
#[derive(Debug)]
pub struct Staged {
    path: PathBuf,
    tmp: PathBuf,
    done: bool,
}

impl Staged {
    /// Refuses a directory at `path` up front (a rename onto it would fail after all the work).
    pub fn new(path: &Path) -> Result<Self, WriteError> {
        if path.is_dir() {
            return Err(WriteError::new(
                path,
                io::Error::new(
                    io::ErrorKind::IsADirectory,
                    "a folder stands where this file goes; expected a file or nothing",
                ),
            ));
        }
        let tmp = temp_beside(path);
        let _ = std::fs::remove_file(&tmp);
        // A read-only folder is said up front, naming the file the user asked for (the writers
        // behind this, plotters and the MCAP writer, would name the temporary or hide the cause).
        std::fs::File::create(&tmp).map_err(|e| WriteError::new(path, e))?;
        let _ = std::fs::remove_file(&tmp);
        Ok(Self { path: path.to_path_buf(), tmp, done: false })
    }

    /// Where to write.
    pub fn tmp(&self) -> &Path {
        &self.tmp
    }

    /// The final name.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Moves the whole file into place.
    pub fn commit(mut self) -> Result<PathBuf, WriteError> {
        std::fs::rename(&self.tmp, &self.path).map_err(|e| WriteError::new(&self.path, e))?;
        self.done = true;
        Ok(std::mem::take(&mut self.path))
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        if !self.done {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// `.<stem>.<pid>.partial.<ext>` beside `path`: hidden, unique to this process, and with the
/// final extension kept (plotters picks the image format from it).
pub fn temp_beside(path: &Path) -> PathBuf {
    let stem = path.file_stem().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let ext = path.extension().map(|e| format!(".{}", e.to_string_lossy())).unwrap_or_default();
    path.with_file_name(format!(".{stem}.{}.partial{ext}", std::process::id()))
}

/// The file a [`temp_beside`] name stands in for (`.run.4711.partial.mcap` → `run.mcap`), for
/// messages: a user knows the file they asked for, not its staging name.
pub fn staged_name(tmp: &Path) -> PathBuf {
    let name = tmp.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let Some(rest) = name.strip_prefix('.') else { return tmp.to_path_buf() };
    let Some((stem, tail)) = rest.split_once('.') else { return tmp.to_path_buf() };
    match tail.split_once(".partial") {
        Some((pid, ext)) if pid.chars().all(|c| c.is_ascii_digit()) => tmp.with_file_name(format!("{stem}{ext}")),
        _ => tmp.to_path_buf(),
    }
}

/// Writes `bytes` to `path` whole or not at all.
pub fn write_whole(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    let staged = Staged::new(path)?;
    std::fs::write(staged.tmp(), bytes).map_err(|e| WriteError::new(path, e))?;
    staged.commit().map(|_| ())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_staging_name_is_said_as_the_file_it_stands_for() {
        let p = Path::new("/out/run/run.mcap");
        assert_eq!(staged_name(&temp_beside(p)), p);
        assert_eq!(staged_name(&temp_beside(Path::new("summary.json"))), Path::new("summary.json"));
        assert_eq!(staged_name(Path::new("/out/.hidden.file")), Path::new("/out/.hidden.file"));
    }

    #[test]
    fn a_file_appears_whole_or_not_at_all() {
        let dir = std::env::temp_dir().join(format!("mrv-files-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("a.json");
        write_whole(&p, b"{}").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"{}");
        {
            let s = Staged::new(&dir.join("b.png")).unwrap();
            std::fs::write(s.tmp(), b"half").unwrap();
            assert!(s.tmp().to_string_lossy().ends_with(".partial.png"));
        }
        let left: Vec<_> = std::fs::read_dir(&dir).unwrap().flatten().map(|e| e.file_name()).collect();
        assert_eq!(left, vec![std::ffi::OsString::from("a.json")], "an uncommitted file leaves nothing");
        let ro = dir.join("ro");
        std::fs::create_dir(&ro).unwrap();
        let mut perm = std::fs::metadata(&ro).unwrap().permissions();
        std::os::unix::fs::PermissionsExt::set_mode(&mut perm, 0o555);
        std::fs::set_permissions(&ro, perm).unwrap();
        // Root writes anyway; elsewhere a read-only folder is refused, naming the final file.
        if let Err(e) = Staged::new(&ro.join("d.json")) {
            assert!(e.to_string().starts_with(&format!("{}: ", ro.join("d.json").display())), "{e}");
        }
        std::fs::remove_dir(&ro).unwrap();
        // A folder that is not there fails the same probe for root too: the final name is said.
        let e = Staged::new(&dir.join("gone/e.png")).unwrap_err();
        assert!(e.to_string().starts_with(&format!("{}: ", dir.join("gone/e.png").display())), "{e}");
        std::fs::create_dir(dir.join("c.mcap")).unwrap();
        let e = Staged::new(&dir.join("c.mcap")).unwrap_err();
        assert!(e.in_the_way() && e.to_string().contains("c.mcap: a folder stands"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
