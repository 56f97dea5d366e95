//! The output protocol of every file chanmix writes, in one place.
//!
//! - A file is written as `out.partial` under an exclusive lock and renamed
//!   to `out` only when it is finished, so a reader (or a workflow tool
//!   waiting for a product) never sees a half-written `out`, and two writers
//!   of one output cannot both run.
//! - A writer replaces only a regular file: a symbolic link, a directory, a
//!   FIFO, a socket or a device at the output (or at its partial) is
//!   refused, with `--overwrite` too, as inputs are refused. (Renaming over
//!   `/dev/full` would replace the device node with a regular file.)
//!   Partials are opened without following links and checked with `fstat`
//!   before they are truncated.
//! - Locks are released explicitly ([`FileLock`]), not by closing the file:
//!   a child process forked by another thread holds a copy of every
//!   descriptor until it calls `exec`, and a lock that ended only with the
//!   last descriptor would outlive `suspend()` or `finish()` for that long.
//! - A writer leaves nothing behind that it did not finish: a dropped
//!   [`PartialFile`] removes its partial, [`OutputDir`] removes the empty
//!   directories it made, and [`exit_on_signals`] (for commands without a
//!   resumable state: export, verify, analyze, recover) removes every
//!   registered partial and exits with the stop code when a scheduler or a
//!   person asks the process to stop.

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::Write as _;
use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

pub use crate::error::OutputError;
use crate::error::ReadError;

/// The `.partial` path of an output.
pub fn partial_path(out: &Path) -> PathBuf {
    let mut s = out.as_os_str().to_owned();
    s.push(".partial");
    PathBuf::from(s)
}

/// What a file type is, in words, for the errors (`None` for a regular file).
fn type_words(t: std::fs::FileType) -> Option<&'static str> {
    Some(if t.is_file() {
        return None;
    } else if t.is_symlink() {
        "a symbolic link"
    } else if t.is_dir() {
        "a directory"
    } else if t.is_fifo() {
        "a FIFO (named pipe)"
    } else if t.is_socket() {
        "a socket"
    } else if t.is_char_device() {
        "a character device"
    } else if t.is_block_device() {
        "a block device"
    } else {
        "not a regular file"
    })
}

/// Whether a file may be written at `path`: `Ok(false)` if nothing is
/// there, `Ok(true)` if a regular file is (which a writer may replace, if
/// asked), an error naming what is there otherwise. Links are not followed:
/// a link at the output is refused rather than replaced or written through.
pub fn check_file_target(path: &Path) -> Result<bool, OutputError> {
    match std::fs::symlink_metadata(path) {
        Ok(m) => match type_words(m.file_type()) {
            None => Ok(true),
            Some(what) => Err(OutputError::NotRegular {
                path: path.to_path_buf(),
                what,
            }),
        },
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(false),
        Err(source) => Err(OutputError::Io {
            what: "cannot inspect",
            path: path.to_path_buf(),
            source,
        }),
    }
}

/// Opens `path` for writing without following a link and without blocking
/// on a FIFO, and checks (on the open descriptor, so nothing can be swapped
/// in between) that it is a regular file before anything is written to it.
fn open_regular(path: &Path, create_new: bool) -> Result<File, OutputError> {
    let io = |what, source| OutputError::Io {
        what,
        path: path.to_path_buf(),
        source,
    };
    let mut o = OpenOptions::new();
    o.write(true)
        .read(true)
        .custom_flags(libc::O_NOFOLLOW | libc::O_NONBLOCK);
    if create_new {
        o.create_new(true);
    } else {
        o.create(true).truncate(false);
    }
    let f = match o.open(path) {
        Ok(f) => f,
        // O_NOFOLLOW on a link, or a FIFO without a reader: say what is there.
        Err(e) => {
            check_file_target(path)?;
            return Err(if e.kind() == std::io::ErrorKind::AlreadyExists {
                OutputError::PartialExists {
                    partial: path.to_path_buf(),
                }
            } else {
                io("cannot open", e)
            });
        }
    };
    let m = f.metadata().map_err(|e| io("cannot inspect", e))?;
    if let Some(what) = type_words(m.file_type()) {
        return Err(OutputError::NotRegular {
            path: path.to_path_buf(),
            what,
        });
    }
    Ok(f)
}

/// Syncs the directory that holds `path`, so that a rename in it survives
/// a crash (best effort: some file systems cannot sync a directory).
fn sync_parent(path: &Path) {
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

/// A held advisory lock on an open file, released explicitly when dropped.
///
/// `flock` locks belong to the open file description, which a process
/// forked by another thread shares until it calls `exec`; closing our
/// descriptor then does not end the lock, and a writer that suspended a
/// moment ago would find its own file locked. Unlocking ends it for every
/// copy at once.
#[derive(Debug)]
pub struct FileLock {
    file: File,
}

impl FileLock {
    /// The locked file.
    pub fn file(&self) -> &File {
        &self.file
    }
}

impl Drop for FileLock {
    fn drop(&mut self) {
        let _ = self.file.unlock();
    }
}

/// Checks that an input `path` is a regular file before anything opens it
/// (a FIFO without a writer would block for ever): here, beside the
/// protocol's refusal of outputs that are not regular files, because
/// [`lock_input`] and the reader of a recording both make it.
pub fn check_regular(path: &Path) -> Result<(), ReadError> {
    use std::os::unix::fs::FileTypeExt;
    let m = std::fs::metadata(path).map_err(|source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let t = m.file_type();
    let what = if t.is_file() {
        return Ok(());
    } else if t.is_dir() {
        "a directory"
    } else if t.is_fifo() {
        "a FIFO (named pipe)"
    } else if t.is_socket() {
        "a socket"
    } else if t.is_block_device() || t.is_char_device() {
        "a device"
    } else {
        "not a regular file"
    };
    Err(ReadError::NotAFile {
        path: path.to_path_buf(),
        what,
    })
}

/// Takes a shared lock on an input that is about to be resumed or
/// recovered, refusing one whose writer holds the exclusive lock (it is
/// still being recorded or resumed); the lock is held while the guard lives.
pub fn lock_input(input: &Path) -> Result<FileLock, crate::Error> {
    check_regular(input)?;
    let f = File::open(input).map_err(|e| crate::Error::io("cannot open", input, e))?;
    match f.try_lock_shared() {
        Ok(()) => Ok(FileLock { file: f }),
        Err(std::fs::TryLockError::WouldBlock) => Err(OutputError::Locked {
            partial: input.to_path_buf(),
        }
        .into()),
        // A file system without locks: go on unprotected, as before.
        Err(std::fs::TryLockError::Error(_)) => Ok(FileLock { file: f }),
    }
}

/// How an existing file at the output is treated.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Claim {
    /// Replace an existing output (and partial).
    pub overwrite: bool,
    /// Reuse an existing partial without `overwrite` (a resume that
    /// continues it writes a new one in its place).
    pub reuse_partial: bool,
    /// The partial is worth nothing unfinished (it can be made again from
    /// the input): [`exit_on_signals`] removes it.
    pub disposable: bool,
}

/// An output being written: the locked `.partial` and its final name.
#[derive(Debug)]
pub struct Output {
    out: PathBuf,
    partial: PathBuf,
    disposable: bool,
    /// Holds the lock until the rename or the drop (the writer's handle is a
    /// clone of this one and shares the lock).
    lock: FileLock,
}

impl Output {
    /// Opens `partial` for writing under an exclusive lock (released when
    /// this is dropped, or when the process ends, even by SIGKILL). Refuses
    /// anything but a regular file at `out` or `partial`, an existing `out`
    /// unless `overwrite`, a partial that another process holds, and an
    /// existing partial unless `overwrite` or `reuse_partial`.
    pub fn claim(out: &Path, partial: &Path, c: Claim) -> Result<Output, OutputError> {
        let io = |what, source| OutputError::Io {
            what,
            path: partial.to_path_buf(),
            source,
        };
        // Held from before the partial exists until it is registered, so a
        // stop never finds a partial it does not know of.
        let mut reg = Registry::lock();
        if check_file_target(out)? && !c.overwrite {
            return Err(OutputError::Exists {
                path: out.to_path_buf(),
            });
        }
        let existed = check_file_target(partial)?;
        let f = open_regular(partial, false)?;
        match f.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                return Err(OutputError::Locked {
                    partial: partial.to_path_buf(),
                })
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(io("cannot lock", e)),
        }
        let lock = FileLock { file: f };
        if existed && !c.overwrite && !c.reuse_partial {
            return Err(OutputError::PartialExists {
                partial: partial.to_path_buf(),
            });
        }
        lock.file.set_len(0).map_err(|e| io("cannot truncate", e))?;
        if c.disposable {
            reg.add(partial, Leftover::File);
        }
        drop(reg);
        Ok(Output {
            out: out.to_path_buf(),
            partial: partial.to_path_buf(),
            disposable: c.disposable,
            lock,
        })
    }

    /// A handle for the writer (sharing the lock).
    pub fn file(&self) -> Result<File, OutputError> {
        self.lock
            .file
            .try_clone()
            .map_err(|source| OutputError::Io {
                what: "cannot reopen",
                path: self.partial.clone(),
                source,
            })
    }

    /// The final path.
    pub fn path(&self) -> &Path {
        &self.out
    }

    /// The partial being written.
    pub fn partial(&self) -> &Path {
        &self.partial
    }

    /// Gives up: removes the partial (nothing of it is worth keeping, e.g.
    /// a recover or resume that failed before writing anything of use).
    pub fn discard(self) {
        let mut reg = Registry::lock();
        let _ = std::fs::remove_file(&self.partial);
        reg.remove(&self.partial);
    }

    /// Renames the finished partial to the output (and syncs the directory,
    /// so the rename survives a crash); the lock ends with it. The output is
    /// checked again just before: if something other than a regular file
    /// appeared there meanwhile, the finished partial is kept and named.
    pub fn commit(self) -> Result<PathBuf, OutputError> {
        let mut reg = Registry::lock();
        check_file_target(&self.out)?;
        std::fs::rename(&self.partial, &self.out).map_err(|source| OutputError::Io {
            what: "cannot rename to",
            path: self.out.clone(),
            source,
        })?;
        if self.disposable {
            reg.remove(&self.partial);
        }
        drop(reg);
        sync_parent(&self.out);
        Ok(self.out.clone())
    }
}

/// A file written under `<out>.partial` (by [`Output`]'s rules) and renamed
/// to `out` when complete; dropped unfinished (an error, a panic), the
/// partial is removed, so a failed writer leaves nothing that looks like
/// output. For outputs that can be made again from their input: exports,
/// tables, figures, reports.
pub struct PartialFile {
    /// The final path.
    pub out: PathBuf,
    /// The partial being written.
    pub partial: PathBuf,
    output: Option<Output>,
    w: Option<std::io::BufWriter<File>>,
}

impl PartialFile {
    /// Refuses anything but a regular file at `out`, an existing `out`
    /// unless `overwrite`, and a partial that another writer holds (or,
    /// without `overwrite`, one left behind).
    pub fn create(out: &Path, overwrite: bool) -> Result<Self, OutputError> {
        let partial = partial_path(out);
        let output = Output::claim(
            out,
            &partial,
            Claim {
                overwrite,
                reuse_partial: false,
                disposable: true,
            },
        )
        .map_err(|e| match e {
            // Not a recording: there is nothing to resume.
            OutputError::PartialExists { partial } => OutputError::Leftover { partial },
            e => e,
        })?;
        let f = output.file()?;
        Ok(PartialFile {
            out: out.to_path_buf(),
            partial,
            output: Some(output),
            w: Some(std::io::BufWriter::with_capacity(1 << 20, f)),
        })
    }

    /// Appends bytes.
    pub fn write(&mut self, b: &[u8]) -> Result<(), OutputError> {
        let w = self.w.as_mut().expect("written after commit");
        w.write_all(b).map_err(|source| OutputError::Io {
            what: "cannot write",
            path: self.partial.clone(),
            source,
        })
    }

    /// The writer (for encoders that want `std::io::Write`).
    pub fn writer(&mut self) -> &mut std::io::BufWriter<File> {
        self.w.as_mut().expect("written after commit")
    }

    /// Flushes, syncs and renames the partial to the output.
    pub fn commit(mut self) -> Result<PathBuf, OutputError> {
        let io = |what, path: &Path, source| OutputError::Io {
            what,
            path: path.to_path_buf(),
            source,
        };
        let w = self.w.take().expect("committed once");
        let f = w
            .into_inner()
            .map_err(|e| io("cannot write", &self.partial, e.into_error()))?;
        f.sync_all()
            .map_err(|e| io("cannot sync", &self.partial, e))?;
        drop(f);
        let out = self.output.take().expect("committed once");
        match out.commit() {
            Ok(p) => Ok(p),
            Err(e) => {
                let _ = std::fs::remove_file(&self.partial);
                Err(e)
            }
        }
    }
}

impl Drop for PartialFile {
    fn drop(&mut self) {
        self.w.take();
        if let Some(o) = self.output.take() {
            o.discard();
        }
    }
}

/// Writes `bytes` to `path` by the protocol: a regular file (or nothing) at
/// `path` is replaced once the new content is whole; anything else is refused.
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<PathBuf, OutputError> {
    let mut f = PartialFile::create(path, true)?;
    f.write(bytes)?;
    f.commit()
}

/// An output directory, and the directories that making it created: if the
/// writer fails or is dropped before [`OutputDir::keep`], those are removed
/// again if they are still empty (never anything in them), so a refused
/// export leaves no empty directory behind.
#[derive(Debug)]
pub struct OutputDir {
    path: PathBuf,
    created: Vec<PathBuf>,
}

impl OutputDir {
    /// Makes `dir` (and its missing parents). An existing directory, or a
    /// link to one, is used as it is; anything else there is refused.
    pub fn make(dir: &Path) -> Result<OutputDir, OutputError> {
        // Held until the directories made are registered (see `Output::claim`).
        let mut reg = Registry::lock();
        let mut missing = Vec::new();
        let mut p = dir;
        loop {
            match std::fs::metadata(p) {
                Ok(m) if m.is_dir() => break,
                Ok(m) => {
                    return Err(OutputError::NotDirectory {
                        path: p.to_path_buf(),
                        what: type_words(m.file_type()).unwrap_or("a regular file"),
                    })
                }
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                    // A dangling link is not a place to make a directory.
                    if let Ok(m) = std::fs::symlink_metadata(p) {
                        return Err(OutputError::NotDirectory {
                            path: p.to_path_buf(),
                            what: type_words(m.file_type()).unwrap_or("a regular file"),
                        });
                    }
                    missing.push(p.to_path_buf());
                    match p.parent() {
                        Some(q) if !q.as_os_str().is_empty() => p = q,
                        _ => break,
                    }
                }
                Err(source) => {
                    return Err(OutputError::Io {
                        what: "cannot inspect",
                        path: p.to_path_buf(),
                        source,
                    })
                }
            }
        }
        let mut created = Vec::new();
        for d in missing.iter().rev() {
            match std::fs::create_dir(d) {
                Ok(()) => created.push(d.clone()),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && d.is_dir() => {}
                Err(source) => {
                    for d in created.iter().rev() {
                        let _ = std::fs::remove_dir(d);
                    }
                    return Err(OutputError::Io {
                        what: "cannot create directory",
                        path: d.clone(),
                        source,
                    });
                }
            }
        }
        for d in &created {
            reg.add(d, Leftover::EmptyDir);
        }
        drop(reg);
        Ok(OutputDir {
            path: dir.to_path_buf(),
            created,
        })
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The writer finished: the directories stay.
    pub fn keep(mut self) {
        let mut reg = Registry::lock();
        for d in self.created.drain(..) {
            reg.remove(&d);
        }
    }
}

impl Drop for OutputDir {
    fn drop(&mut self) {
        let mut reg = Registry::lock();
        for d in self.created.drain(..).rev() {
            let _ = std::fs::remove_dir(&d);
            reg.remove(&d);
        }
    }
}

/// How a registered path is removed when the process is asked to stop.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Leftover {
    /// A partial file.
    File,
    /// A partial directory of ours, with everything in it.
    Tree,
    /// A directory made for an output: removed only if empty.
    EmptyDir,
}

/// Partials (and directories made for outputs) to remove if the process is
/// asked to stop; the lock also orders a commit against the stop, so that a
/// stop never removes a partial that is being renamed into place.
static REGISTRY: Mutex<BTreeMap<PathBuf, Leftover>> = Mutex::new(BTreeMap::new());

/// The registry, locked.
struct Registry(std::sync::MutexGuard<'static, BTreeMap<PathBuf, Leftover>>);

impl Registry {
    fn lock() -> Registry {
        Registry(REGISTRY.lock().unwrap_or_else(|e| e.into_inner()))
    }

    fn add(&mut self, p: &Path, how: Leftover) {
        self.0.insert(p.to_path_buf(), how);
    }

    fn remove(&mut self, p: &Path) {
        self.0.remove(p);
    }
}

/// A directory of partial files of ours (VTU frames), published by one
/// rename when complete; dropped unfinished, it is removed with its content.
#[derive(Debug)]
pub struct PartialDir {
    path: Option<PathBuf>,
}

impl PartialDir {
    /// Creates `path` (which must not exist: a leftover is the caller's to
    /// judge and remove first).
    pub fn create(path: &Path) -> Result<PartialDir, OutputError> {
        let mut reg = Registry::lock();
        std::fs::create_dir(path).map_err(|e| {
            if e.kind() == std::io::ErrorKind::AlreadyExists {
                OutputError::Leftover {
                    partial: path.to_path_buf(),
                }
            } else {
                OutputError::Io {
                    what: "cannot create directory",
                    path: path.to_path_buf(),
                    source: e,
                }
            }
        })?;
        reg.add(path, Leftover::Tree);
        Ok(PartialDir {
            path: Some(path.to_path_buf()),
        })
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        self.path.as_deref().expect("not published")
    }

    /// Writes the file `name` in the directory. Under the registry's lock,
    /// so that a stop's cleanup and this write are ordered: a file is never
    /// created in the directory while the cleanup removes it (which would
    /// leave the directory, and the output directory holding it, behind).
    pub fn write(&self, name: &str, bytes: &[u8]) -> Result<PathBuf, OutputError> {
        let _reg = Registry::lock();
        let p = self.path().join(name);
        std::fs::write(&p, bytes).map_err(|source| OutputError::Io {
            what: "cannot write",
            path: p.clone(),
            source,
        })?;
        Ok(p)
    }

    /// Syncs the directory and renames it to `to` (which must not exist).
    /// Until the returned guard is kept ([`Published::keep`]), a stop
    /// removes the published directory as it would have removed the
    /// partial: the writer's output is not whole until what refers to it
    /// (a VTU series' `.pvd`) is written too.
    pub fn publish(mut self, to: &Path) -> Result<Published, OutputError> {
        let p = self.path.take().expect("published once");
        let mut reg = Registry::lock();
        let io = |what, path: &Path, source| OutputError::Io {
            what,
            path: path.to_path_buf(),
            source,
        };
        let r = File::open(&p)
            .and_then(|f| f.sync_all())
            .map_err(|e| io("cannot sync", &p, e))
            .and_then(|()| std::fs::rename(&p, to).map_err(|e| io("cannot rename to", to, e)));
        if r.is_err() {
            let _ = std::fs::remove_dir_all(&p);
        }
        reg.remove(&p);
        if r.is_ok() {
            reg.add(to, Leftover::Tree);
        }
        drop(reg);
        sync_parent(to);
        r.map(|()| Published {
            path: Some(to.to_path_buf()),
        })
    }
}

/// A directory published by [`PartialDir::publish`], still removed by a
/// stop until [`Published::keep`].
#[derive(Debug)]
pub struct Published {
    path: Option<PathBuf>,
}

impl Published {
    /// The output is whole: a stop leaves the directory alone.
    pub fn keep(mut self) {
        if let Some(p) = self.path.take() {
            Registry::lock().remove(&p);
        }
    }
}

impl Drop for Published {
    /// Dropped unkept (the writer failed after publishing): the directory
    /// stays, as a published one, and is no longer the stop's to remove.
    fn drop(&mut self) {
        if let Some(p) = self.path.take() {
            Registry::lock().remove(&p);
        }
    }
}

impl Drop for PartialDir {
    fn drop(&mut self) {
        if let Some(p) = self.path.take() {
            let mut reg = Registry::lock();
            let _ = std::fs::remove_dir_all(&p);
            reg.remove(&p);
        }
    }
}

/// Turns SIGTERM, SIGINT and SIGUSR1 into a clean stop for a command that
/// has no resumable state (export, `replay --verify`, analyze, recover):
/// every registered partial is removed, the directories made for outputs
/// are removed if empty, a one-line message says so, and the process exits
/// with the stop code (75) instead of dying by the signal (exit 143) with
/// its partial left behind. `what` names the command in the message.
pub fn exit_on_signals(what: &'static str) -> std::io::Result<()> {
    use signal_hook::consts::{SIGINT, SIGTERM, SIGUSR1};
    let mut signals = signal_hook::iterator::Signals::new([SIGTERM, SIGINT, SIGUSR1])?;
    std::thread::Builder::new()
        .name("chanmix-stop".into())
        .spawn(move || {
            if let Some(sig) = signals.forever().next() {
                let name = signal_hook::low_level::signal_name(sig).unwrap_or("a signal");
                // Held to the exit: no commit can start after this.
                let reg = Registry::lock();
                let mut removed = 0;
                for (p, how) in reg.0.iter() {
                    let gone = match how {
                        Leftover::File => std::fs::remove_file(p).is_ok(),
                        Leftover::Tree => std::fs::remove_dir_all(p).is_ok(),
                        Leftover::EmptyDir => false,
                    };
                    removed += usize::from(gone);
                }
                // Deepest first (a child sorts after its parent).
                for (p, how) in reg.0.iter().rev() {
                    if *how == Leftover::EmptyDir {
                        let _ = std::fs::remove_dir(p);
                    }
                }
                eprintln!(
                    "chanmix {what}: stopped by {name} before it finished; {} (exit {})",
                    if removed > 0 {
                        "its unfinished output was removed, nothing else was written"
                    } else {
                        "nothing was written"
                    },
                    crate::error::EXIT_STOPPED
                );
                std::process::exit(crate::error::EXIT_STOPPED);
            }
        })?;
    Ok(())
}
