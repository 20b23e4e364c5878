//! All-or-nothing outputs.
//!
//! - [`write_atomically`]: one file, written to a temporary file next to the
//!   target, flushed, synced and renamed over it, so an interrupted write leaves
//!   the old file or the complete new one, never a truncated file;
//! - [`OutputDir`]: a run's whole output folder, written into a staging folder
//!   beside it and moved into place only when every file was written, so a run
//!   that fails part-way (a full disk, a bad parameter found late, a file that
//!   cannot be replaced) leaves no outputs that look valid — every subcommand that
//!   writes a folder goes through it.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// Writes `path` through `f`, atomically.
///
/// The data goes to a temporary file in the same directory (a rename is only atomic
/// within one file system), which is flushed, synced and then renamed over `path`.
/// If `f` or any step fails, `path` is left as it was and the temporary file is
/// removed. On Unix the new file gets the usual permissions (`0o666` less the umask)
/// rather than the owner-only mode of temporary files.
///
/// # Example
/// ```
/// use std::io::Write;
/// let dir = tempfile::tempdir()?;
/// let path = dir.path().join("out.txt");
/// emslam_io::write_atomically(&path, |w| writeln!(w, "hello"))?;
/// assert_eq!(std::fs::read_to_string(&path)?, "hello\n");
/// # Ok::<(), std::io::Error>(())
/// ```
pub fn write_atomically(
    path: &Path,
    f: impl FnOnce(&mut BufWriter<File>) -> io::Result<()>,
) -> io::Result<()> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let mut builder = tempfile::Builder::new();
    builder.prefix(".emslam-tmp-");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(0o666));
    }
    let temp = builder.tempfile_in(dir)?;
    // The TempPath removes the file when dropped, which covers every early return.
    let (file, temp_path) = temp.into_parts();
    let mut writer = BufWriter::new(file);
    f(&mut writer)?;
    writer.flush()?;
    let file = writer.into_inner().map_err(|e| e.into_error())?;
    file.sync_all()?;
    drop(file);
    temp_path.persist(path).map_err(|e| e.error)?;
    // Make the rename itself durable; failing to sync a directory (some file systems
    // refuse) does not make the write less complete, so it is not an error.
    #[cfg(unix)]
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

/// A run's output folder, staged: files are written under [`OutputDir::path`] (a
/// hidden folder created beside the target, on the same file system) and appear
/// in the target only at [`OutputDir::commit`]. Dropping it without committing
/// removes everything staged and leaves the target as it was.
///
/// Committing into a target that does not exist renames the staging folder to it
/// (one atomic step). Into an existing folder, each staged entry replaces the
/// entry of the same name, by rename; other entries of the folder are kept. Every
/// destination is checked first (a staged file where a folder stands, or the
/// reverse, fails before anything moves), and if a rename still fails, those done
/// are undone, so the target ends as it was or with every new file.
///
/// # Example
/// ```
/// use emslam_io::OutputDir;
/// let dir = tempfile::tempdir()?;
/// let target = dir.path().join("run");
/// let out = OutputDir::create(&target)?;
/// std::fs::write(out.path().join("a.txt"), "a")?;
/// assert!(!target.exists());
/// out.commit()?;
/// assert_eq!(std::fs::read_to_string(target.join("a.txt"))?, "a");
/// # Ok::<(), std::io::Error>(())
/// ```
#[derive(Debug)]
pub struct OutputDir {
    target: PathBuf,
    staging: tempfile::TempDir,
}

impl OutputDir {
    /// Stages the output folder `target` (created, with its parents, at commit).
    ///
    /// # Errors
    /// When `target` exists and is not a folder, or the staging folder cannot be
    /// made beside it.
    pub fn create(target: &Path) -> io::Result<OutputDir> {
        if target.exists() && !target.is_dir() {
            return Err(io::Error::new(
                io::ErrorKind::AlreadyExists,
                format!("{} exists and is not a directory", target.display()),
            ));
        }
        let parent = match target.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        std::fs::create_dir_all(parent).map_err(|e| {
            io::Error::new(
                e.kind(),
                format!("cannot create directory {}: {e}", parent.display()),
            )
        })?;
        let name = target
            .file_name()
            .map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned());
        let prefix = format!(".{name}.emslam-partial-");
        let mut builder = tempfile::Builder::new();
        builder.prefix(&prefix);
        // An ordinary folder once in place: 0o777 less the umask, not owner-only.
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            builder.permissions(std::fs::Permissions::from_mode(0o777));
        }
        let staging = builder.tempdir_in(parent).map_err(|e| {
            io::Error::new(
                e.kind(),
                format!(
                    "cannot create a staging directory in {}: {e}",
                    parent.display()
                ),
            )
        })?;
        Ok(OutputDir {
            target: target.to_path_buf(),
            staging,
        })
    }

    /// Where the run writes its files.
    pub fn path(&self) -> &Path {
        self.staging.path()
    }

    /// The folder the files go to at commit.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Moves every staged file into the target (see the type's docs).
    ///
    /// # Errors
    /// When a destination's kind conflicts with a staged entry (nothing is moved),
    /// or a rename fails (those done are undone); the error names the path.
    pub fn commit(self) -> io::Result<PathBuf> {
        let target = self.target.clone();
        if !target.exists() {
            let staging = self.staging.keep();
            if let Err(e) = std::fs::rename(&staging, &target) {
                let _ = std::fs::remove_dir_all(&staging);
                return Err(io::Error::new(
                    e.kind(),
                    format!("cannot move the outputs to {}: {e}", target.display()),
                ));
            }
            sync_dir(target.parent().unwrap_or(Path::new(".")));
            return Ok(target);
        }
        let mut moves = Vec::new();
        plan_moves(self.staging.path(), &target, &mut moves)?;
        // Replaced files wait in the staging folder until every move succeeded.
        let backup = self.staging.path().join(".replaced");
        let mut done: Vec<(PathBuf, PathBuf, Option<PathBuf>)> = Vec::new();
        for (k, (from, to)) in moves.into_iter().enumerate() {
            let result = (|| -> io::Result<Option<PathBuf>> {
                let saved = if to.exists() {
                    std::fs::create_dir_all(&backup)?;
                    let b = backup.join(k.to_string());
                    std::fs::rename(&to, &b)?;
                    Some(b)
                } else {
                    None
                };
                if let Err(e) = std::fs::rename(&from, &to) {
                    if let Some(b) = &saved {
                        let _ = std::fs::rename(b, &to);
                    }
                    return Err(e);
                }
                Ok(saved)
            })();
            match result {
                Ok(saved) => done.push((from, to, saved)),
                Err(e) => {
                    for (from, to, saved) in done.into_iter().rev() {
                        let _ = std::fs::rename(&to, &from);
                        if let Some(b) = saved {
                            let _ = std::fs::rename(b, &to);
                        }
                    }
                    return Err(io::Error::new(
                        e.kind(),
                        format!("cannot move the outputs to {}: {e}", to.display()),
                    ));
                }
            }
        }
        sync_dir(&target);
        Ok(target)
    }
}

/// Pairs (staged entry, destination) for every file under `from`, descending into
/// folders that already exist at the destination; refuses kind conflicts.
fn plan_moves(from: &Path, to: &Path, moves: &mut Vec<(PathBuf, PathBuf)>) -> io::Result<()> {
    let mut entries: Vec<_> = std::fs::read_dir(from)?.collect::<Result<_, _>>()?;
    entries.sort_by_key(|e| e.file_name());
    for entry in entries {
        let (src, dst) = (entry.path(), to.join(entry.file_name()));
        let src_is_dir = entry.file_type()?.is_dir();
        match std::fs::symlink_metadata(&dst) {
            Ok(meta) if meta.is_dir() && src_is_dir => plan_moves(&src, &dst, moves)?,
            Ok(meta) if meta.is_dir() != src_is_dir => {
                return Err(io::Error::new(
                    io::ErrorKind::AlreadyExists,
                    format!(
                        "cannot replace {}: it is a {}, the output is a {}",
                        dst.display(),
                        if meta.is_dir() { "directory" } else { "file" },
                        if src_is_dir { "directory" } else { "file" }
                    ),
                ));
            }
            _ => moves.push((src, dst)),
        }
    }
    Ok(())
}

/// Makes renames in `dir` durable where the file system allows (a failure does
/// not make the outputs less complete, so it is not an error).
fn sync_dir(dir: &Path) {
    #[cfg(unix)]
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
    #[cfg(not(unix))]
    let _ = dir;
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(super) fn entries(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn replaces_the_target_on_success() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.txt");
        std::fs::write(&path, "old").unwrap();
        write_atomically(&path, |w| w.write_all(b"new")).unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "new");
        assert_eq!(entries(dir.path()), vec!["a.txt".to_string()]);
    }

    #[test]
    fn leaves_the_target_and_no_temp_file_on_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.txt");
        std::fs::write(&path, "old").unwrap();
        let err = write_atomically(&path, |w| {
            w.write_all(b"half of the new content")?;
            Err(io::Error::other("simulated failure"))
        })
        .unwrap_err();
        assert_eq!(err.to_string(), "simulated failure");
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "old");
        assert_eq!(entries(dir.path()), vec!["a.txt".to_string()]);
    }

    #[test]
    fn creates_a_missing_target_with_ordinary_permissions() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("new.txt");
        write_atomically(&path, |w| w.write_all(b"x")).unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"x");
        #[cfg(unix)]
        {
            // Compared with a plainly created file, so the test holds under any umask.
            use std::os::unix::fs::PermissionsExt;
            let plain = dir.path().join("plain.txt");
            std::fs::write(&plain, "y").unwrap();
            let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
            assert_eq!(mode(&path), mode(&plain));
        }
    }

    #[test]
    fn fails_cleanly_when_the_directory_is_missing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("no/such/dir/a.txt");
        assert!(write_atomically(&path, |w| w.write_all(b"x")).is_err());
        assert!(entries(dir.path()).is_empty());
    }
}

#[cfg(test)]
mod output_dir_tests {
    use super::*;
    use tests::entries as names;

    #[test]
    fn a_new_folder_appears_whole_at_commit() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("run");
        let out = OutputDir::create(&target).unwrap();
        std::fs::write(out.path().join("a"), "1").unwrap();
        std::fs::create_dir(out.path().join("sub")).unwrap();
        std::fs::write(out.path().join("sub/b"), "2").unwrap();
        assert_eq!(names(dir.path()).len(), 1, "only the hidden staging folder");
        assert!(!target.exists());
        out.commit().unwrap();
        assert_eq!(names(&target), vec!["a", "sub"]);
        assert_eq!(std::fs::read_to_string(target.join("sub/b")).unwrap(), "2");
        assert_eq!(names(dir.path()), vec!["run"]);
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let plain = dir.path().join("plain");
            std::fs::create_dir(&plain).unwrap();
            let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
            assert_eq!(mode(&target), mode(&plain));
        }
    }

    #[test]
    fn a_failed_run_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("run");
        {
            let out = OutputDir::create(&target).unwrap();
            std::fs::write(out.path().join("a"), "1").unwrap();
            // The run fails here: the staging folder is dropped.
        }
        assert!(names(dir.path()).is_empty());
    }

    #[test]
    fn an_existing_folder_keeps_other_files_and_gets_every_new_one() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("run");
        std::fs::create_dir_all(target.join("sub")).unwrap();
        std::fs::write(target.join("old"), "kept").unwrap();
        std::fs::write(target.join("a"), "old a").unwrap();
        std::fs::write(target.join("sub/c"), "kept too").unwrap();
        let out = OutputDir::create(&target).unwrap();
        std::fs::write(out.path().join("a"), "new a").unwrap();
        std::fs::create_dir(out.path().join("sub")).unwrap();
        std::fs::write(out.path().join("sub/b"), "b").unwrap();
        out.commit().unwrap();
        assert_eq!(names(&target), vec!["a", "old", "sub"]);
        assert_eq!(std::fs::read_to_string(target.join("a")).unwrap(), "new a");
        assert_eq!(names(&target.join("sub")), vec!["b", "c"]);
        assert_eq!(names(dir.path()), vec!["run"], "no staging folder left");
    }

    #[test]
    fn a_conflict_moves_nothing() {
        // map.png blocked by a directory: not even map.pgm may land.
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("run");
        std::fs::create_dir_all(target.join("map.png")).unwrap();
        let out = OutputDir::create(&target).unwrap();
        std::fs::write(out.path().join("map.pgm"), "P5").unwrap();
        std::fs::write(out.path().join("map.png"), "png").unwrap();
        let err = out.commit().unwrap_err();
        assert!(err.to_string().contains("map.png"), "{err}");
        assert_eq!(names(&target), vec!["map.png"]);
        assert!(target.join("map.png").is_dir());
        assert_eq!(names(dir.path()), vec!["run"]);
    }

    #[test]
    fn a_file_in_the_way_of_the_folder_is_refused_at_once() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("run");
        std::fs::write(&target, "a file").unwrap();
        assert!(OutputDir::create(&target).is_err());
    }

    #[test]
    fn the_current_directory_can_be_the_target() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join(".");
        let out = OutputDir::create(&target).unwrap();
        std::fs::write(out.path().join("fig.png"), "png").unwrap();
        out.commit().unwrap();
        assert_eq!(names(dir.path()), vec!["fig.png"]);
    }
}
