//! Samples as they arrive: one small tokio task per DDS reader.
//!
//! Each task owns its raw reader and awaits RustDDS's async sample stream
//! (`SimpleDataReader::as_async_stream`: RustDDS's receive thread wakes the task when the
//! reader's cache changes), stamps every sample with its arrival time and forwards it into
//! the one channel the coordinator's loop awaits. Vehicles come and go at run time: a task is
//! spawned when a vehicle topic is discovered and aborted (dropping its reader) when its
//! [`ReaderTask`] is dropped. Samples already forwarded carry the subscription's generation,
//! so those of a dropped subscription are recognised and ignored.

use std::time::Instant;

use futures::StreamExt;
use tokio::sync::mpsc;
use tokio::task::JoinHandle;

use super::raw::RawReader;
use crate::ros::msgs::Time;

/// Capacity of the input channel. A full channel makes the reader tasks wait, and the
/// readers' keep-last history then drops the oldest states: memory stays bounded.
pub const INPUT_QUEUE: usize = 256;

/// Which reader a sample came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Source {
    /// A vehicle state topic.
    Vehicle {
        /// Vehicle id (from the topic name).
        id: String,
        /// Which subscription to that topic (a new one after the vehicle was lost and found).
        generation: u64,
    },
    /// The simulator's episode events.
    Episode,
}

/// One received sample.
#[derive(Debug)]
pub struct Input {
    /// Its reader.
    pub source: Source,
    /// Encapsulation header and CDR payload, as received.
    pub bytes: Vec<u8>,
    /// When it was taken from the reader (monotonic).
    pub received: Instant,
    /// The same instant on the wall clock.
    pub wall: Time,
}

/// A running reader task; dropping it aborts the task, and the reader goes with it.
#[derive(Debug)]
pub struct ReaderTask(JoinHandle<()>);

impl Drop for ReaderTask {
    fn drop(&mut self) {
        self.0.abort();
    }
}

/// Spawns (on the current tokio runtime) the task forwarding every sample of `reader`,
/// tagged with `source`, into `tx`. The task ends when the channel closes.
pub fn forward(reader: RawReader, source: Source, tx: mpsc::Sender<Input>) -> ReaderTask {
    ReaderTask(tokio::spawn(async move {
        let samples = reader.as_async_stream();
        futures::pin_mut!(samples);
        while let Some(sample) = samples.next().await {
            let received = Instant::now();
            let wall = Time::now();
            match sample {
                Ok(s) => {
                    let input = Input {
                        source: source.clone(),
                        bytes: s.sample.0,
                        received,
                        wall,
                    };
                    if tx.send(input).await.is_err() {
                        break;
                    }
                }
                Err(e) => tracing::debug!(source = ?source, error = ?e, "read error"),
            }
        }
    }))
}
