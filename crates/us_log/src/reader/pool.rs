//! The byte buffers the two stages of the pipeline pass back and forth.

use std::sync::Mutex;

use super::BATCH_CHUNKS;

/// Buffers of decompressed chunks and of record bodies, recycled: both
/// stages of the pipeline take and return them.
#[derive(Default)]
pub(super) struct Pool(Mutex<Vec<Vec<u8>>>);

impl Pool {
    /// An empty buffer, recycled when one is free.
    pub(super) fn take(&self) -> Vec<u8> {
        self.0
            .lock()
            .map(|mut p| p.pop())
            .ok()
            .flatten()
            .unwrap_or_default()
    }

    /// Returns a buffer for reuse (kept only while few are free).
    pub(super) fn give(&self, mut b: Vec<u8>) {
        if b.capacity() == 0 {
            return;
        }
        if let Ok(mut p) = self.0.lock() {
            // Bounded: two batches of chunks and bodies in flight, plus the loose records.
            if p.len() < 4 * BATCH_CHUNKS + 2 {
                b.clear();
                p.push(b);
            }
        }
    }
}
