//! Files that appear whole or not at all: written and synced under a
//! hidden temporary name beside their target, then renamed into place, so
//! a reader (or a resumed sweep) never sees half a file.

use std::fs::{self, File};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, Sender, SyncSender, channel, sync_channel};
use std::sync::{Arc, Mutex, OnceLock};

use super::OutputError;

/// A file written under a temporary name and synced (or, from
/// [`stage_aside`], being synced), not yet in place: several can be synced
/// side by side and then renamed in the order that readers rely on (the
/// manifest last). Dropped uncommitted, it is removed.
#[must_use = "a staged file is only in place once committed"]
pub struct Staged {
    tmp: PathBuf,
    path: PathBuf,
    committed: bool,
    /// Where the sync of a file staged by [`stage_aside`] reports.
    syncing: Option<Receiver<std::io::Result<()>>>,
}

impl Staged {
    /// Rename the file into place, once it is synced.
    pub fn commit(mut self) -> Result<(), OutputError> {
        self.synced()?;
        fs::rename(&self.tmp, &self.path).map_err(|e| OutputError::io(&self.path, e))?;
        self.committed = true;
        Ok(())
    }

    /// Wait for a sync going on aside.
    fn synced(&mut self) -> Result<(), OutputError> {
        match self.syncing.take() {
            Some(sync) => sync
                .recv()
                .expect("a sync thread answers every file it takes")
                .map_err(|e| OutputError::io(&self.tmp, e)),
            None => Ok(()),
        }
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        if !self.committed {
            let _ = self.synced();
            let _ = fs::remove_file(&self.tmp);
        }
    }
}

/// Create a temporary sibling of `path`, let `write` fill it, and sync it.
/// `write` names the temporary file in its I/O errors.
pub fn stage(
    path: &Path,
    write: impl FnOnce(&mut File, &Path) -> Result<(), OutputError>,
) -> Result<Staged, OutputError> {
    let (staged, file) = stage_unsynced(path, write)?;
    sync_here(&staged, file)?;
    Ok(staged)
}

/// [`stage`], with the sync on one of a few threads kept for syncs, which
/// [`Staged::commit`] waits for. For a file committed later beside other
/// work: an fsync is several round trips to the device (the data, the
/// inode, a cache flush), some 0.5 to 1 ms each time here, that the
/// caller need not wait for, and files synced side by side wait for the
/// device together rather than one after another.
pub fn stage_aside(
    path: &Path,
    write: impl FnOnce(&mut File, &Path) -> Result<(), OutputError>,
) -> Result<Staged, OutputError> {
    let (mut staged, file) = stage_unsynced(path, write)?;
    let (done, syncing) = sync_channel(1);
    let job = SyncJob { file, done };
    let unsent = match syncers() {
        Some(queue) => queue.send(job).err().map(|unsent| unsent.0.file),
        None => Some(job.file),
    };
    match unsent {
        None => staged.syncing = Some(syncing),
        // No thread to sync on: sync here, as `stage` does.
        Some(file) => sync_here(&staged, file)?,
    }
    Ok(staged)
}

/// [`stage`] without the sync: for a file whose loss in a crash costs
/// nothing, such as a shard's first manifest, which only marks that an
/// attempt began. Left unsynced, its blocks are never allocated before it
/// is replaced; replacing a file whose blocks are allocated costs the
/// replacing rename 70-100 µs more here (the freed blocks are discarded on
/// the device before the rename returns). A crash may leave it empty.
pub fn stage_without_sync(
    path: &Path,
    write: impl FnOnce(&mut File, &Path) -> Result<(), OutputError>,
) -> Result<Staged, OutputError> {
    Ok(stage_unsynced(path, write)?.0)
}

/// Start the threads of [`stage_aside`] now, rather than on its first call:
/// for a caller that knows files will be staged aside soon, from a thread
/// that has the time.
pub fn start_sync_threads() {
    let _ = syncers();
}

/// Sync `staged`'s file on this thread.
fn sync_here(staged: &Staged, file: File) -> Result<(), OutputError> {
    file.sync_all().map_err(|e| OutputError::io(&staged.tmp, e))
}

/// Threads for [`stage_aside`]'s syncs. Two: the device here takes one
/// flush at a time, so more syncs at once barely overlap (four files of
/// 80-200 KB written and synced from one thread, two or four: 1.22, 1.07
/// and 1.20 ms, medians of 40), and each thread costs its start and its
/// end. W1 10.27 → 10.10 ms against four (300 alternations, medians).
const SYNC_THREADS: usize = 2;

struct SyncJob {
    file: File,
    done: SyncSender<std::io::Result<()>>,
}

/// The queue of the sync threads, started on first use and kept. A
/// thread of its own for each file cost its stager some 0.1 to 0.2 ms
/// (the stack's mapping and the clone, `perf trace`), four times at the
/// end of every sweep. None when no thread could be started.
fn syncers() -> Option<&'static Sender<SyncJob>> {
    static QUEUE: OnceLock<Option<Sender<SyncJob>>> = OnceLock::new();
    QUEUE
        .get_or_init(|| {
            let (queue, jobs) = channel::<SyncJob>();
            let jobs = Arc::new(Mutex::new(jobs));
            let mut started = 0;
            for _ in 0..SYNC_THREADS {
                let jobs = Arc::clone(&jobs);
                let thread = std::thread::Builder::new()
                    .name("sync".into())
                    // A sync needs little stack.
                    .stack_size(64 << 10)
                    .spawn(move || {
                        loop {
                            // The lock is held only while waiting for a job.
                            let job = jobs.lock().expect("sync jobs").recv();
                            let Ok(job) = job else { return };
                            let _ = job.done.send(job.file.sync_all());
                        }
                    });
                started += usize::from(thread.is_ok());
            }
            (started > 0).then_some(queue)
        })
        .as_ref()
}

fn stage_unsynced(
    path: &Path,
    write: impl FnOnce(&mut File, &Path) -> Result<(), OutputError>,
) -> Result<(Staged, File), OutputError> {
    let staged = Staged {
        tmp: temporary_path(path),
        path: path.to_path_buf(),
        committed: false,
        syncing: None,
    };
    let tmp = &staged.tmp;
    let mut file = File::create(tmp).map_err(|e| OutputError::io(tmp, e))?;
    write(&mut file, tmp)?;
    Ok((staged, file))
}

/// A hidden sibling of `path` that no reader globs for, distinct for every
/// call: two writes of one file may be in flight at once (a shard manifest
/// is synced beside the compute and again at the end).
pub fn temporary_path(path: &Path) -> PathBuf {
    static NEXT: AtomicU64 = AtomicU64::new(0);
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let seq = NEXT.fetch_add(1, Ordering::Relaxed);
    path.with_file_name(format!(".{name}.tmp-{}-{seq}", std::process::id()))
}

#[cfg(test)]
mod tests {
    use std::io::Write;

    use super::*;

    fn names(dir: &Path) -> Vec<String> {
        let mut names: Vec<String> = fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    }

    fn text(s: &'static str) -> impl FnOnce(&mut File, &Path) -> Result<(), OutputError> {
        move |f, tmp| {
            f.write_all(s.as_bytes())
                .map_err(|e| OutputError::io(tmp, e))
        }
    }

    #[test]
    fn staged_files_appear_only_when_committed_and_vanish_when_dropped() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("a.json"), dir.path().join("b.json"));
        // Two writes of one file in flight at once get their own names.
        let first = stage(&a, text("1")).unwrap();
        let second = stage_aside(&a, text("2")).unwrap();
        let other = stage_aside(&b, text("3")).unwrap();
        assert!(!a.exists() && !b.exists());
        assert_eq!(names(dir.path()).len(), 3);
        first.commit().unwrap();
        second.commit().unwrap();
        assert_eq!(fs::read_to_string(&a).unwrap(), "2");
        drop(other);
        assert_eq!(names(dir.path()), ["a.json"]);
    }

    #[test]
    fn files_staged_aside_from_many_threads_are_all_synced_and_committed() {
        let dir = tempfile::tempdir().unwrap();
        // More files than sync threads, from several threads at once.
        let contents: Vec<String> = (0..3 * SYNC_THREADS).map(|i| format!("file {i}")).collect();
        std::thread::scope(|scope| {
            for (i, content) in contents.iter().enumerate() {
                let path = dir.path().join(format!("{i}.json"));
                scope.spawn(move || {
                    stage_aside(&path, move |f, tmp| {
                        f.write_all(content.as_bytes())
                            .map_err(|e| OutputError::io(tmp, e))
                    })
                    .unwrap()
                    .commit()
                    .unwrap()
                });
            }
        });
        for (i, content) in contents.iter().enumerate() {
            let path = dir.path().join(format!("{i}.json"));
            assert_eq!(&fs::read_to_string(path).unwrap(), content);
        }
        assert_eq!(names(dir.path()).len(), contents.len());
    }

    #[test]
    fn a_failed_write_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let a = dir.path().join("a.parquet");
        let refuse = |_: &mut File, tmp: &Path| {
            Err(OutputError::Invalid {
                path: tmp.to_path_buf(),
                message: "no".into(),
            })
        };
        assert!(stage(&a, refuse).is_err());
        assert!(stage_aside(&a, refuse).is_err());
        assert!(names(dir.path()).is_empty());
    }
}
