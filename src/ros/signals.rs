//! Signal handling that keeps RustDDS alive.
//!
//! RustDDS's threads exit for good when a system call returns EINTR, after
//! which publishing still returns Ok but nothing flows. So: asynchronous
//! signals are blocked while the DDS context is created (its threads inherit
//! the mask and never run a handler), and SIGINT/SIGTERM are received on a
//! thread of our own ([`ShutdownSignal`]), which wakes synchronous waiters
//! ([`ShutdownSignal::wait_timeout`]) and asynchronous ones
//! ([`ShutdownSignal::wait`], the coordinator's tokio loop) alike.

use std::{
    sync::{Arc, Condvar, Mutex},
    time::Duration,
};

use signal_hook::consts::{SIGINT, SIGTERM};
use tokio::sync::watch;

/// Failure to change the signal mask or install handlers.
#[derive(Debug, thiserror::Error)]
pub enum SignalError {
    /// `pthread_sigmask` failed.
    #[error("pthread_sigmask failed: {0}")]
    Mask(std::io::Error),
    /// Registering SIGINT/SIGTERM handlers failed.
    #[error("cannot install SIGINT/SIGTERM handling: {0}")]
    Install(std::io::Error),
    /// Spawning the signal thread failed.
    #[error("cannot spawn signal thread: {0}")]
    Thread(std::io::Error),
}

/// Synchronous signals that must stay deliverable (blocking them is undefined).
const SYNCHRONOUS: [libc::c_int; 6] = [
    libc::SIGSEGV,
    libc::SIGBUS,
    libc::SIGFPE,
    libc::SIGILL,
    libc::SIGTRAP,
    libc::SIGSYS,
];

/// Restores the calling thread's previous signal mask when dropped.
pub struct SignalMaskGuard {
    previous: libc::sigset_t,
}

impl Drop for SignalMaskGuard {
    fn drop(&mut self) {
        // SAFETY: `previous` was filled in by pthread_sigmask.
        unsafe {
            libc::pthread_sigmask(libc::SIG_SETMASK, &self.previous, std::ptr::null_mut());
        }
    }
}

/// Blocks all asynchronous signals in the calling thread until the guard is
/// dropped; threads spawned meanwhile inherit the blocked mask.
pub fn block_async_signals() -> Result<SignalMaskGuard, SignalError> {
    // SAFETY: sigset_t is plain data; the libc calls only write to our locals.
    unsafe {
        let mut set: libc::sigset_t = std::mem::zeroed();
        libc::sigfillset(&mut set);
        for s in SYNCHRONOUS {
            libc::sigdelset(&mut set, s);
        }
        let mut previous: libc::sigset_t = std::mem::zeroed();
        let rc = libc::pthread_sigmask(libc::SIG_BLOCK, &set, &mut previous);
        if rc != 0 {
            return Err(SignalError::Mask(std::io::Error::from_raw_os_error(rc)));
        }
        Ok(SignalMaskGuard { previous })
    }
}

/// Runs `f` with asynchronous signals blocked in this thread, so every thread
/// `f` spawns (RustDDS's) never handles a signal.
pub fn with_signals_blocked<R>(f: impl FnOnce() -> R) -> Result<R, SignalError> {
    let _guard = block_async_signals()?;
    Ok(f())
}

/// Whether `signal` is blocked in the calling thread.
pub fn is_blocked_in_current_thread(signal: libc::c_int) -> Result<bool, SignalError> {
    // SAFETY: querying the mask only writes to our local.
    unsafe {
        let mut current: libc::sigset_t = std::mem::zeroed();
        let rc = libc::pthread_sigmask(libc::SIG_BLOCK, std::ptr::null(), &mut current);
        if rc != 0 {
            return Err(SignalError::Mask(std::io::Error::from_raw_os_error(rc)));
        }
        Ok(libc::sigismember(&current, signal) == 1)
    }
}

type Shared = Arc<(Mutex<Option<i32>>, Condvar)>;

/// SIGINT/SIGTERM received on a dedicated thread; the node polls or waits on it.
#[derive(Clone)]
pub struct ShutdownSignal {
    shared: Shared,
    watch: watch::Receiver<Option<i32>>,
    handle: signal_hook::iterator::Handle,
}

impl ShutdownSignal {
    /// Installs SIGINT/SIGTERM handling (replacing the default "terminate").
    pub fn install() -> Result<ShutdownSignal, SignalError> {
        let mut signals =
            signal_hook::iterator::Signals::new([SIGINT, SIGTERM]).map_err(SignalError::Install)?;
        let handle = signals.handle();
        let shared: Shared = Arc::new((Mutex::new(None), Condvar::new()));
        let for_thread = Arc::clone(&shared);
        let (notify, watch) = watch::channel(None);
        std::thread::Builder::new()
            .name("crossway-signals".into())
            .spawn(move || {
                for signal in signals.forever() {
                    tracing::info!(signal, "shutdown signal received");
                    let (lock, cvar) = &*for_thread;
                    if let Ok(mut got) = lock.lock() {
                        got.get_or_insert(signal);
                    }
                    cvar.notify_all();
                    notify.send_if_modified(|first| {
                        let unset = first.is_none();
                        first.get_or_insert(signal);
                        unset
                    });
                }
            })
            .map_err(SignalError::Thread)?;
        Ok(ShutdownSignal {
            shared,
            watch,
            handle,
        })
    }

    /// The first signal received, if any.
    pub fn received(&self) -> Option<i32> {
        self.shared.0.lock().map(|g| *g).unwrap_or(None)
    }

    /// Waits up to `timeout` for a signal; returns it if one came.
    pub fn wait_timeout(&self, timeout: Duration) -> Option<i32> {
        let (lock, cvar) = &*self.shared;
        let Ok(guard) = lock.lock() else { return None };
        match cvar.wait_timeout_while(guard, timeout, |got| got.is_none()) {
            Ok((got, _)) => *got,
            Err(_) => None,
        }
    }

    /// Waits (asynchronously, on any runtime) for the first signal. Never completes when
    /// the signal thread has stopped without one.
    pub async fn wait(&self) -> i32 {
        let mut rx = self.watch.clone();
        let first = rx.wait_for(Option::is_some).await.ok().and_then(|got| *got);
        match first {
            Some(signal) => signal,
            None => std::future::pending().await,
        }
    }

    /// Stops the signal thread (handlers stay installed).
    pub fn close(&self) {
        self.handle.close();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn threads_spawned_while_blocked_inherit_the_mask() {
        let inner = with_signals_blocked(|| {
            std::thread::spawn(|| is_blocked_in_current_thread(libc::SIGINT).unwrap())
                .join()
                .unwrap()
        })
        .unwrap();
        assert!(inner, "SIGINT not blocked in spawned thread");
        // The guard restored the mask of this thread.
        assert!(!is_blocked_in_current_thread(libc::SIGINT).unwrap());
        assert!(
            !with_signals_blocked(|| is_blocked_in_current_thread(libc::SIGSEGV).unwrap()).unwrap()
        );
    }

    #[test]
    fn a_signal_wakes_async_and_sync_waiters() {
        let shutdown = ShutdownSignal::install().unwrap();
        assert_eq!(shutdown.received(), None);
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_time()
            .build()
            .unwrap();
        // To this thread only; the handler (signal-hook's) just wakes the signal thread.
        // SAFETY: raise(3) with a signal whose handler is installed.
        assert_eq!(unsafe { libc::raise(SIGTERM) }, 0);
        let got = rt.block_on(async {
            tokio::time::timeout(Duration::from_secs(5), shutdown.wait()).await
        });
        assert_eq!(got.ok(), Some(SIGTERM));
        assert_eq!(shutdown.wait_timeout(Duration::from_secs(1)), Some(SIGTERM));
        assert_eq!(shutdown.received(), Some(SIGTERM));
        shutdown.close();
    }
}
