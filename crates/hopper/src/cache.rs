//! The files a grid's cases share — settled beds ([`crate::bed`]) and flowing states
//! ([`crate::flow`]) — made once and read by every case that needs them.
//!
//! Two workers that need the same file at once must not both make it (issue 18, lever 4: a
//! bed settled once per grid, not once per worker): the maker holds an exclusive lock on
//! `FILE.lock` (an OS file lock, released when its process ends however it ends), and the
//! other waits on it and then reads the file. The file itself is written atomically, so a
//! reader without the lock still sees a whole file or none.

use std::fs::{File, OpenOptions};
use std::path::Path;

use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::error::{Error, Result};

/// Reads `path` with `load` or, when it is missing or unreadable (`Ok(None)` from `load`: cut
/// short by a crash, from an older format, for another key), makes it with `make` and files
/// it with `save`, all under the lock of `path`.
pub(crate) fn get_or_make<T>(
    path: &Path,
    load: impl Fn(&Path) -> Result<Option<T>>,
    make: impl FnOnce() -> Result<T>,
    save: impl Fn(&T, &Path) -> Result<()>,
) -> Result<T> {
    // Fast path: the file is there (every case of a grid but the first).
    if path.exists() {
        if let Some(v) = load(path)? {
            return Ok(v);
        }
    }
    let dir = parent(path);
    std::fs::create_dir_all(dir)
        .map_err(|e| Error::io(format!("creating {}", dir.display()), e))?;
    let lock_path = path.with_extension("lock");
    let lock = OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&lock_path)
        .map_err(|e| Error::io(format!("opening {}", lock_path.display()), e))?;
    lock_file(&lock, &lock_path)?;
    // Whoever held the lock before may have made it meanwhile.
    if path.exists() {
        if let Some(v) = load(path)? {
            return Ok(v);
        }
    }
    let v = make()?;
    save(&v, path)?;
    // The lock goes with `lock` (dropped here, or with the process).
    Ok(v)
}

fn lock_file(f: &File, path: &Path) -> Result<()> {
    f.lock()
        .map_err(|e| Error::io(format!("locking {}", path.display()), e))
}

fn parent(path: &Path) -> &Path {
    path.parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

/// Writes `value` as JSON to `path` atomically: into a temporary file of its own in the same
/// directory, then renamed over `path`.
pub(crate) fn save_json<T: Serialize>(value: &T, path: &Path) -> Result<()> {
    let text = serde_json::to_string(value).map_err(|e| Error::StateFile {
        path: path.display().to_string(),
        reason: e.to_string(),
    })?;
    let dir = parent(path);
    let mut tmp = tempfile::Builder::new()
        .prefix(".state-")
        .suffix(".tmp")
        .tempfile_in(dir)
        .map_err(|e| Error::io(format!("creating a temporary file in {}", dir.display()), e))?;
    std::io::Write::write_all(&mut tmp, text.as_bytes())
        .map_err(|e| Error::io(format!("writing {}", tmp.path().display()), e))?;
    tmp.persist(path)
        .map_err(|e| Error::io(format!("renaming to {}", path.display()), e.error))?;
    Ok(())
}

/// Reads a JSON state file; a file that is not UTF-8 or does not parse is
/// [`Error::StateFile`], a file that cannot be read an I/O error.
pub(crate) fn load_json<T: DeserializeOwned>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(|e| {
        if e.kind() == std::io::ErrorKind::InvalidData {
            Error::StateFile {
                path: path.display().to_string(),
                reason: "not UTF-8 text".into(),
            }
        } else {
            Error::io(format!("reading {}", path.display()), e)
        }
    })?;
    serde_json::from_str(&text).map_err(|e| Error::StateFile {
        path: path.display().to_string(),
        reason: e.to_string(),
    })
}

/// `load`'s answer for a file that exists but must be made again: a [`Error::StateFile`]
/// (unreadable, another format) or a file for another key becomes `None`; any other error
/// (the disk) stays an error.
pub(crate) fn remake_unreadable<T>(r: Result<T>, fits: impl Fn(&T) -> bool) -> Result<Option<T>> {
    match r {
        Ok(v) if fits(&v) => Ok(Some(v)),
        Ok(_) | Err(Error::StateFile { .. }) => Ok(None),
        Err(e) => Err(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::sync::Arc;

    /// Four threads that need the same file at once: it is made once, and all four get it.
    #[test]
    fn a_shared_file_is_made_once() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = Arc::new(dir.path().join("bed-x.json"));
        let made = Arc::new(AtomicUsize::new(0));
        let handles: Vec<_> = (0..4)
            .map(|_| {
                let (path, made) = (path.clone(), made.clone());
                std::thread::spawn(move || {
                    get_or_make(
                        &path,
                        |p| remake_unreadable(load_json::<Vec<u32>>(p), |_| true),
                        || {
                            made.fetch_add(1, Ordering::SeqCst);
                            std::thread::sleep(std::time::Duration::from_millis(200));
                            Ok(vec![1, 2, 3])
                        },
                        save_json,
                    )
                })
            })
            .collect();
        for h in handles {
            let v = h.join().expect("thread").expect("made or read");
            assert_eq!(v, vec![1, 2, 3]);
        }
        assert_eq!(made.load(Ordering::SeqCst), 1);
    }

    /// A file cut short (a crash while writing, without the atomic rename) is made again.
    #[test]
    fn an_unreadable_file_is_made_again() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("flow-x.json");
        std::fs::write(&path, "[1, 2").expect("write");
        let v = get_or_make(
            &path,
            |p| remake_unreadable(load_json::<Vec<u32>>(p), |_| true),
            || Ok(vec![7]),
            save_json,
        )
        .expect("made");
        assert_eq!(v, vec![7]);
        assert_eq!(load_json::<Vec<u32>>(&path).expect("read"), vec![7]);
    }
}
