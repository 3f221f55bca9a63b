//! Checkpoints: the film of a render in progress, written as a piece file after whole
//! passes, from which the render resumes.
//!
//! A render's passes extend each pixel's sums in sample order from the film they start
//! with, so a render resumed from a checkpoint makes the same film as one that was never
//! stopped, bit for bit (sums and sums of squares).

use super::{read_piece, write_piece, FarmError, JobIdentity};
use crate::film::{Film, Metadata};
use crate::render::RenderJob;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// The checkpoint of a render writing `output`: `NAME.checkpoint.exr` beside it (for
/// `out_0001.exr`, `out_0001.checkpoint.exr`).
pub fn checkpoint_path(output: &Path) -> PathBuf {
    let stem = output
        .file_stem()
        .map_or("render".into(), |s| s.to_string_lossy().into_owned());
    output.with_file_name(format!("{stem}.checkpoint.exr"))
}

/// Loads the checkpoint at `path` for the render `(identity, job)`: `Ok(None)` when there
/// is none, an error when it is of another scene, settings, frame or job.
pub fn resume(
    path: &Path,
    identity: &JobIdentity,
    job: &RenderJob,
) -> Result<Option<Film>, FarmError> {
    if !path.exists() {
        return Ok(None);
    }
    let piece = read_piece(path)?;
    if let Some((what, ours, theirs)) = piece.difference(identity, job) {
        return Err(FarmError::Mismatch {
            path: path.to_path_buf(),
            other: PathBuf::from("this render"),
            what,
            theirs,
            ours,
        });
    }
    Ok(Some(piece.film))
}

/// Writes a render's checkpoint at most every `interval`, after whole passes
/// ([`Checkpointer::after_pass`], for [`crate::render::RenderControl::after_pass`]).
pub struct Checkpointer {
    path: PathBuf,
    identity: JobIdentity,
    job: RenderJob,
    metadata: Metadata,
    interval: Option<Duration>,
    state: Mutex<State>,
}

struct State {
    last: Instant,
    written: u32,
    error: Option<FarmError>,
}

impl Checkpointer {
    /// A checkpointer writing `path` every `interval` (never on its own when `None`: only
    /// [`Checkpointer::write`] writes then).
    pub fn new(
        path: PathBuf,
        identity: JobIdentity,
        job: RenderJob,
        metadata: Metadata,
        interval: Option<Duration>,
    ) -> Checkpointer {
        Checkpointer {
            path,
            identity,
            job,
            metadata,
            interval,
            state: Mutex::new(State {
                last: Instant::now(),
                written: 0,
                error: None,
            }),
        }
    }

    /// The checkpoint file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes `film` if the interval has passed since the last write. A failure is kept
    /// (and the render goes on): [`Checkpointer::take_error`] returns it.
    pub fn after_pass(&self, film: &Film) {
        let due = {
            let s = self.state.lock().expect("not poisoned");
            self.interval.is_some_and(|i| s.last.elapsed() >= i)
        };
        if due && film.samples().end < self.job.samples.end {
            if let Err(e) = self.write(film) {
                self.state.lock().expect("not poisoned").error = Some(e);
            }
        }
    }

    /// Writes `film` now (atomically).
    pub fn write(&self, film: &Film) -> Result<(), FarmError> {
        write_piece(&self.path, film, &self.identity, &self.job, &self.metadata)?;
        let mut s = self.state.lock().expect("not poisoned");
        s.last = Instant::now();
        s.written += 1;
        Ok(())
    }

    /// How many checkpoints were written.
    pub fn written(&self) -> u32 {
        self.state.lock().expect("not poisoned").written
    }

    /// The last failure to write a checkpoint, if any.
    pub fn take_error(&self) -> Option<FarmError> {
        self.state.lock().expect("not poisoned").error.take()
    }
}
