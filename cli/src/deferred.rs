//! A recorder whose lines are formatted where it costs least: as background work on the
//! demo's physics worker when there is one (in the time it waits for the next SYNC, off
//! the control loop's path), else right here. Used by the telemetry and the bus logs.

use std::sync::{Arc, Mutex, MutexGuard};

use tether_firmware_sim::sim::worker::PhysicsWorker;
use tether_host::telemetry::{RecordError, RecordStats, Recorder};

fn lock(m: &Mutex<Recorder>) -> MutexGuard<'_, Recorder> {
    // A panic while a line was recorded leaves the recorder as it was between two lines.
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// A [`Recorder`] written here or on a worker, in the order of the writes either way.
pub struct DeferredRecorder {
    recorder: Arc<Mutex<Recorder>>,
    worker: Option<Arc<PhysicsWorker>>,
}

impl DeferredRecorder {
    /// Writes go to `worker` when given.
    pub fn new(recorder: Recorder, worker: Option<Arc<PhysicsWorker>>) -> Self {
        DeferredRecorder {
            recorder: Arc::new(Mutex::new(recorder)),
            worker,
        }
    }

    /// Run `write` on the recorder: queued on the worker, or now. Keep it to
    /// microseconds: a physics job that comes while it runs waits for it.
    pub fn write(&self, write: impl FnOnce(&mut Recorder) + Send + 'static) {
        match &self.worker {
            Some(w) => {
                let recorder = self.recorder.clone();
                w.background(move || write(&mut lock(&recorder)));
            }
            None => write(&mut lock(&self.recorder)),
        }
    }

    /// Wait for every queued write, then flush and close the file.
    pub fn finish(&self) -> Result<RecordStats, RecordError> {
        if let Some(w) = &self.worker {
            w.wait_background();
        }
        lock(&self.recorder).finish()
    }
}
