//! Writing outputs without destroying anything: a file appears complete or not at all
//! ([`AtomicFile`]: a temporary sibling, synced, then renamed over the target), an existing
//! file is only replaced when the caller was told to (`--force`, [`refuse_overwrite`]), a new
//! recording never takes an existing name ([`next_free`]) and a conversion never writes over
//! its own input ([`same_file`]).
//!
//! # The rule every writer follows ([`Policy`])
//! Every command that writes (run, render, convert, fit, compare and diagnose reports, sweeps,
//! the thesis table, bridge recordings, the app's screenshots, figures and saves) makes one
//! [`Policy`] from the files it reads and `--force`, and checks each output with it before any
//! work is done:
//! - an output is never one of the command's inputs: the same file by identity (device and
//!   inode: links, `./a.csv` against `a.csv`, hard links), `--force` or not; an output folder
//!   never holds an input;
//! - an existing file is replaced, and an existing non-empty folder written into, only with
//!   `--force` (a sweep resuming into its own folder excepted, and a recording, which takes the
//!   next free name `NAME.1.mcap` instead);
//! - the place is tried first: missing parent folders are made and a probe file is created and
//!   removed there, so a read-only or impossible place (a path under a file, `/proc`) fails
//!   before the work with the path and the OS error;
//! - files are written atomically ([`AtomicFile`]): a temporary sibling renamed over the target.

use std::fs::File;
use std::io::{self, Write};
use std::path::{Path, PathBuf};

/// Why an output was not written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// An output folder holds one of the inputs.
    #[error("{folder} holds the input {input}: write the results to another folder")]
    HoldsInput {
        /// The input.
        input: String,
        /// The output folder.
        folder: String,
    },
    /// The output folder exists and holds files.
    #[error("{path}: folder exists and is not empty; pass --force to write into it, or give a new folder")]
    NotEmpty {
        /// The folder.
        path: String,
    },
    /// A file was given where a folder is written, or a folder where a file is.
    #[error("{path}: is a {what}; {want}")]
    WrongKind {
        /// The path.
        path: String,
        /// What it is.
        what: &'static str,
        /// What is needed.
        want: &'static str,
    },
    /// The target exists and overwriting was not asked for.
    #[error("{path}: exists; pass --force to replace it")]
    Exists {
        /// The target.
        path: String,
    },
    /// Input and output are the same file.
    #[error("{output} is the input {input}: write the result to another file")]
    SameFile {
        /// The input.
        input: String,
        /// The output.
        output: String,
    },
    /// The file system refused.
    #[error("{path}: {cause}")]
    Io {
        /// The file.
        path: String,
        /// Cause (printed, not returned as the source).
        cause: io::Error,
    },
}

impl OutputError {
    /// Shorthand for an [`OutputError::Io`].
    pub fn io(path: &Path, cause: io::Error) -> OutputError {
        OutputError::Io {
            path: path.display().to_string(),
            cause,
        }
    }
}

/// Whether `a` and `b` name the same existing file (same device and inode, so links and
/// `./a.csv` vs `a.csv` are caught). A path that does not exist is nobody's input.
pub fn same_file(a: &Path, b: &Path) -> bool {
    match (std::fs::metadata(a), std::fs::metadata(b)) {
        (Ok(ma), Ok(mb)) => {
            #[cfg(unix)]
            {
                use std::os::unix::fs::MetadataExt;
                ma.dev() == mb.dev() && ma.ino() == mb.ino()
            }
            #[cfg(not(unix))]
            {
                let _ = (ma, mb);
                matches!((a.canonicalize(), b.canonicalize()), (Ok(x), Ok(y)) if x == y)
            }
        }
        _ => false,
    }
}

/// Refuses `output` when it is `input` (always) or exists (unless `force`).
pub fn check_output(input: Option<&Path>, output: &Path, force: bool) -> Result<(), OutputError> {
    if let Some(i) = input
        && same_file(i, output)
    {
        return Err(OutputError::SameFile {
            input: i.display().to_string(),
            output: output.display().to_string(),
        });
    }
    refuse_overwrite(output, force)
}

/// `Err(Exists)` when `path` exists and `force` is false.
pub fn refuse_overwrite(path: &Path, force: bool) -> Result<(), OutputError> {
    if !force && std::fs::symlink_metadata(path).is_ok() {
        return Err(OutputError::Exists {
            path: path.display().to_string(),
        });
    }
    Ok(())
}

/// `path` itself if free, else `STEM.1.EXT`, `STEM.2.EXT`, … — the first name not taken
/// (recordings are numbered, never overwritten).
pub fn next_free(path: &Path) -> PathBuf {
    if std::fs::symlink_metadata(path).is_err() {
        return path.to_path_buf();
    }
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "output".into());
    let ext = path.extension().map(|e| e.to_string_lossy().into_owned());
    (1u64..)
        .map(|k| match &ext {
            Some(e) => path.with_file_name(format!("{stem}.{k}.{e}")),
            None => path.with_file_name(format!("{stem}.{k}")),
        })
        .find(|p| std::fs::symlink_metadata(p).is_err())
        .unwrap_or_else(|| path.to_path_buf())
}

/// Creates `path` only if it does not exist yet (no race with another writer).
pub fn create_new(path: &Path) -> Result<File, OutputError> {
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(path)
        .map_err(|e| {
            if e.kind() == io::ErrorKind::AlreadyExists {
                OutputError::Exists {
                    path: path.display().to_string(),
                }
            } else {
                OutputError::io(path, e)
            }
        })
}

/// A file written under a temporary name beside its target and renamed over it by
/// [`AtomicFile::commit`] after an fsync: readers see the old file or the complete new one,
/// never half a file. Dropped without commit, the temporary file is removed.
#[derive(Debug)]
pub struct AtomicFile {
    target: PathBuf,
    tmp: PathBuf,
    file: File,
    committed: bool,
}

impl AtomicFile {
    /// Opens the temporary sibling of `target`.
    pub fn create(target: &Path) -> Result<AtomicFile, OutputError> {
        let name = target
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "output".into());
        let tmp = target.with_file_name(format!(".{name}.{}.tmp", std::process::id()));
        let file = File::create(&tmp).map_err(|e| OutputError::io(&tmp, e))?;
        Ok(AtomicFile {
            target: target.to_path_buf(),
            tmp,
            file,
            committed: false,
        })
    }

    /// The open temporary file.
    pub fn file(&mut self) -> &mut File {
        &mut self.file
    }

    /// Syncs the data, renames the file over the target and syncs the directory.
    pub fn commit(mut self) -> Result<(), OutputError> {
        self.file.sync_all().map_err(|e| OutputError::io(&self.tmp, e))?;
        std::fs::rename(&self.tmp, &self.target).map_err(|e| OutputError::io(&self.target, e))?;
        self.committed = true;
        sync_dir(&self.target);
        Ok(())
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Syncs the directory holding `path` so a rename or a new file survives a power cut
/// (best effort: not every platform can open a directory).
pub fn sync_dir(path: &Path) {
    if let Some(dir) = path.parent() {
        let dir = if dir.as_os_str().is_empty() {
            Path::new(".")
        } else {
            dir
        };
        if let Ok(d) = File::open(dir) {
            let _ = d.sync_all();
        }
    }
}

/// Writes `bytes` to `path` atomically ([`AtomicFile`]), refusing to replace an existing file
/// unless `force`.
pub fn write_bytes(path: &Path, bytes: &[u8], force: bool) -> Result<(), OutputError> {
    refuse_overwrite(path, force)?;
    let mut f = AtomicFile::create(path)?;
    f.file().write_all(bytes).map_err(|e| OutputError::io(path, e))?;
    f.commit()
}

/// Identity of an existing file: (device, inode) on Unix, the canonical path elsewhere.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Id(#[cfg(unix)] (u64, u64), #[cfg(not(unix))] PathBuf);

fn id_of(path: &Path) -> Option<Id> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        std::fs::metadata(path).ok().map(|m| Id((m.dev(), m.ino())))
    }
    #[cfg(not(unix))]
    {
        path.canonicalize().ok().map(Id)
    }
}

/// The one output rule (module header): made from the command's inputs and `--force`, it checks
/// every output before the work and again where a file is opened.
#[derive(Debug, Clone, Default)]
pub struct Policy {
    inputs: Vec<(PathBuf, Id)>,
    force: bool,
}

impl Policy {
    /// A policy for a command that reads `inputs` (files that do not exist are nobody's input)
    /// and was given `force`.
    pub fn new<P: AsRef<Path>>(inputs: impl IntoIterator<Item = P>, force: bool) -> Policy {
        let mut p = Policy {
            inputs: Vec::new(),
            force,
        };
        for i in inputs {
            p.add_input(i.as_ref());
        }
        p
    }

    /// Adds an input found later (a scene's model or wave log, a replay source).
    pub fn add_input(&mut self, path: &Path) {
        if let Some(id) = id_of(path)
            && !self.inputs.iter().any(|(_, j)| *j == id)
        {
            self.inputs.push((path.to_path_buf(), id));
        }
    }

    /// Whether `--force` was given.
    pub fn force(&self) -> bool {
        self.force
    }

    /// The input that `path` is (by identity), if any.
    pub fn input_at(&self, path: &Path) -> Option<&Path> {
        let id = id_of(path)?;
        self.inputs.iter().find(|(_, j)| *j == id).map(|(p, _)| p.as_path())
    }

    /// `Err(SameFile)` when `path` is one of the inputs; nothing else is checked (a writer that
    /// opens a file checks this at the open, whatever was checked before).
    pub fn not_an_input(&self, path: &Path) -> Result<(), OutputError> {
        match self.input_at(path) {
            Some(i) => Err(OutputError::SameFile {
                input: i.display().to_string(),
                output: path.display().to_string(),
            }),
            None => Ok(()),
        }
    }

    /// Checks a file output before the work: not an input, not a folder, not existing unless
    /// `--force`; its folder made and tried with a probe file.
    pub fn file(&self, path: &Path) -> Result<(), OutputError> {
        self.not_an_input(path)?;
        if let Ok(m) = std::fs::metadata(path)
            && m.is_dir()
        {
            return Err(OutputError::WrongKind {
                path: path.display().to_string(),
                what: "folder",
                want: "give a file name",
            });
        }
        refuse_overwrite(path, self.force)?;
        let dir = parent_of(path);
        std::fs::create_dir_all(&dir).map_err(|e| OutputError::io(&dir, e))?;
        probe(&dir)
    }

    /// Checks a file output that may exist already (a recording taking the next free name, a
    /// file a writer keeps appending to): not an input, not a folder, its place writable.
    pub fn file_numbered(&self, path: &Path) -> Result<(), OutputError> {
        Policy {
            inputs: self.inputs.clone(),
            force: true,
        }
        .file(path)
    }

    /// Checks a folder output before the work: not a file, holding no input, new or empty
    /// unless `--force`; made and tried with a probe file.
    pub fn folder(&self, dir: &Path) -> Result<(), OutputError> {
        self.folder_where(dir, |_| false)
    }

    /// [`Policy::folder`] for a writer that resumes its own earlier output: a non-empty folder
    /// for which `is_own` holds is written into without `--force` (a sweep's folder with its
    /// plan).
    pub fn folder_where(&self, dir: &Path, is_own: impl Fn(&Path) -> bool) -> Result<(), OutputError> {
        self.not_an_input(dir)?;
        match std::fs::metadata(dir) {
            Ok(m) if !m.is_dir() => {
                return Err(OutputError::WrongKind {
                    path: dir.display().to_string(),
                    what: "file",
                    want: "give a folder",
                });
            }
            Ok(_) => {
                if let Some(input) = self.input_inside(dir) {
                    return Err(OutputError::HoldsInput {
                        input: input.display().to_string(),
                        folder: dir.display().to_string(),
                    });
                }
                let empty = std::fs::read_dir(dir)
                    .map_err(|e| OutputError::io(dir, e))?
                    .next()
                    .is_none();
                if !empty && !self.force && !is_own(dir) {
                    return Err(OutputError::NotEmpty {
                        path: dir.display().to_string(),
                    });
                }
            }
            Err(_) => {}
        }
        std::fs::create_dir_all(dir).map_err(|e| OutputError::io(dir, e))?;
        probe(dir)
    }

    /// The first input that lies somewhere under `dir` (by the identity of its folders).
    fn input_inside(&self, dir: &Path) -> Option<&Path> {
        let d = id_of(dir)?;
        self.inputs.iter().map(|(p, _)| p.as_path()).find(|p| {
            let Ok(full) = p.canonicalize() else { return false };
            full.ancestors().skip(1).any(|a| id_of(a).as_ref() == Some(&d))
        })
    }

    /// Writes `bytes` to the file `path` under this policy: checked ([`Policy::file`] without the
    /// probe) and written atomically.
    pub fn write(&self, path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
        self.not_an_input(path)?;
        write_bytes(path, bytes, self.force)
    }

    /// Writes `bytes` to a file inside an output folder already checked with
    /// [`Policy::folder`]: never an input, replaced atomically.
    pub fn write_in_folder(&self, path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
        self.not_an_input(path)?;
        write_bytes(path, bytes, true)
    }
}

/// The folder a file is written in (`.` for a bare name).
fn parent_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// Creates and removes a probe file in `dir`: a place that cannot be written fails here, with
/// its OS error, before the work.
fn probe(dir: &Path) -> Result<(), OutputError> {
    let p = dir.join(format!(".crowntwin-probe.{}", std::process::id()));
    match std::fs::OpenOptions::new().write(true).create_new(true).open(&p) {
        Ok(_) => {
            let _ = std::fs::remove_file(&p);
            Ok(())
        }
        Err(e) if e.kind() == io::ErrorKind::AlreadyExists => Ok(()),
        Err(e) => Err(OutputError::io(dir, e)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_replaces_only_when_forced_and_leaves_no_temporary() {
        let d = tempfile::tempdir().expect("tempdir");
        let p = d.path().join("a.txt");
        write_bytes(&p, b"one", false).expect("first write");
        assert!(matches!(
            write_bytes(&p, b"two", false),
            Err(OutputError::Exists { .. })
        ));
        assert_eq!(std::fs::read(&p).expect("read"), b"one");
        write_bytes(&p, b"two", true).expect("forced");
        assert_eq!(std::fs::read(&p).expect("read"), b"two");
        let names: Vec<_> = std::fs::read_dir(d.path()).expect("dir").flatten().collect();
        assert_eq!(names.len(), 1, "temporary file left behind");
    }

    #[test]
    fn an_uncommitted_file_leaves_the_old_one_alone() {
        let d = tempfile::tempdir().expect("tempdir");
        let p = d.path().join("a.txt");
        std::fs::write(&p, b"old").expect("write");
        {
            let mut f = AtomicFile::create(&p).expect("create");
            f.file().write_all(b"half").expect("write");
        }
        assert_eq!(std::fs::read(&p).expect("read"), b"old");
        assert_eq!(std::fs::read_dir(d.path()).expect("dir").count(), 1);
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(48))]
        /// The output rule over random folders: whatever the inputs, the target (an input, an
        /// existing file, a link to one, a folder or a new name) and `--force`, a file is written
        /// only where the rule allows, and no file other than the target ever changes.
        #[test]
        fn nothing_but_the_allowed_target_changes(
            n_files in 1usize..5,
            inputs in proptest::collection::vec(proptest::prelude::any::<bool>(), 5),
            pick in 0usize..8,
            force in proptest::prelude::any::<bool>(),
            via_link in proptest::prelude::any::<bool>(),
        ) {
            let d = tempfile::tempdir().expect("tempdir");
            let files: Vec<PathBuf> = (0..n_files).map(|k| d.path().join(format!("f{k}.csv"))).collect();
            for (k, f) in files.iter().enumerate() {
                std::fs::write(f, format!("content {k}")).expect("write");
            }
            let sub = d.path().join("sub");
            std::fs::create_dir(&sub).expect("dir");
            let ins: Vec<&PathBuf> = files.iter().zip(&inputs).filter(|(_, i)| **i).map(|(f, _)| f).collect();
            let policy = Policy::new(ins.iter().copied(), force);
            let mut target = match pick {
                k if k < n_files => files[k].clone(),
                5 => sub.clone(),
                _ => d.path().join(format!("new{pick}.out")),
            };
            if via_link && pick < n_files {
                let l = d.path().join("link.csv");
                #[cfg(unix)]
                std::os::unix::fs::symlink(&target, &l).expect("link");
                target = l;
            }
            let before: Vec<(PathBuf, Vec<u8>)> = files.iter().map(|f| (f.clone(), std::fs::read(f).expect("read"))).collect();
            let allowed = policy.file(&target).and_then(|()| policy.write(&target, b"written"));
            let is_input = pick < n_files && inputs[pick];
            let existed = pick < n_files || pick == 5 || via_link && pick < n_files;
            if is_input || pick == 5 || (existed && !force) {
                proptest::prop_assert!(allowed.is_err(), "{:?} written (input {}, force {})", target, is_input, force);
            } else {
                proptest::prop_assert!(allowed.is_ok(), "{:?}: {:?}", target, allowed);
                proptest::prop_assert_eq!(std::fs::read(&target).expect("read"), b"written");
            }
            for (f, bytes) in &before {
                let changed = std::fs::read(f).expect("read") != *bytes;
                let is_target = allowed.is_ok() && same_file(f, &target);
                proptest::prop_assert!(!changed || is_target, "{:?} changed", f);
                if changed {
                    proptest::prop_assert!(!ins.contains(&f), "input {:?} changed", f);
                }
            }
            let tmp_left = std::fs::read_dir(d.path()).expect("dir").flatten().any(|e| e.file_name().to_string_lossy().ends_with(".tmp"));
            proptest::prop_assert!(!tmp_left);
        }
    }

    #[test]
    fn names_are_numbered_and_same_file_sees_through_spelling() {
        let d = tempfile::tempdir().expect("tempdir");
        let p = d.path().join("rec.mcap");
        assert_eq!(next_free(&p), p);
        std::fs::write(&p, b"x").expect("write");
        assert_eq!(next_free(&p), d.path().join("rec.1.mcap"));
        std::fs::write(d.path().join("rec.1.mcap"), b"x").expect("write");
        assert_eq!(next_free(&p), d.path().join("rec.2.mcap"));
        let dotted = d.path().join(".").join("rec.mcap");
        assert!(same_file(&p, &dotted));
        assert!(!same_file(&p, &d.path().join("rec.1.mcap")));
        assert!(matches!(
            check_output(Some(&p), &dotted, true),
            Err(OutputError::SameFile { .. })
        ));
    }
}
