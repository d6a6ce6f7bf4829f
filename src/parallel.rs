//! Fan-out over scoped threads with results in a fixed order, for every layer (training
//! rollouts, gradients and model rollouts, evaluation episodes).
//!
//! Two shapes:
//! - [`run_parts`]: the caller cuts the work into parts (typically one per thread, from
//!   [`share_len`]) and gets one result per part, in part order;
//! - [`map_ordered`]: items are handed out one at a time to `threads` workers (slow items do
//!   not hold up a share), each worker with its own state, and the results are delivered in
//!   item order.
//!
//! Both return (or deliver) results in a fixed order, so a reduction over them is the same
//! whatever thread finished first. When each result depends only on its item, which the
//! callers ensure (per-item random streams, a reset per episode), the results do not depend
//! on the thread count either. A panic in any thread is propagated to the caller.
//!
//! ```
//! use crossway::parallel::{map_ordered, run_parts, share_len};
//!
//! let xs: Vec<u64> = (1..=10).collect();
//! // One part per thread: sums of contiguous shares, reduced in part order.
//! let per = share_len(xs.len(), 3);
//! let sums = run_parts(xs.chunks(per), |_, share| share.iter().sum::<u64>());
//! assert_eq!(sums, vec![10, 26, 19]);
//! // Item by item on two workers, each counting what it did; results in item order.
//! let mut squares = Vec::new();
//! map_ordered(&xs, 2, || Ok::<_, ()>(0u32), |seen, &x| {
//!     *seen += 1;
//!     Ok(x * x)
//! }, |k, sq| {
//!     assert_eq!(sq, xs[k] * xs[k]);
//!     squares.push(sq);
//!     Ok(())
//! }).unwrap();
//! assert_eq!(squares.len(), 10);
//! ```

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc;

/// Size of each of `parts` contiguous shares of `len` items (at least 1; the last share may
/// be shorter and, with more parts than items, some parts get none).
pub fn share_len(len: usize, parts: usize) -> usize {
    len.div_ceil(parts.max(1)).max(1)
}

/// Runs `f(k, part)` for every part `k`: part 0 on the calling thread, the others on scoped
/// threads, all at once. Returns the results in part order.
pub fn run_parts<P, R, I>(parts: I, f: impl Fn(usize, P) -> R + Sync) -> Vec<R>
where
    I: IntoIterator<Item = P>,
    P: Send,
    R: Send,
{
    let f = &f;
    std::thread::scope(|scope| {
        let mut parts = parts.into_iter().enumerate();
        let first = parts.next();
        let handles: Vec<_> = parts
            .map(|(k, part)| scope.spawn(move || f(k, part)))
            .collect();
        let mut out = Vec::with_capacity(handles.len() + 1);
        if let Some((k, part)) = first {
            out.push(f(k, part));
        }
        for h in handles {
            match h.join() {
                Ok(r) => out.push(r),
                Err(panic) => std::panic::resume_unwind(panic),
            }
        }
        out
    })
}

/// Runs `work(state, item)` for every item on `threads` scoped worker threads (at most one
/// per item), each worker with its own state from `init`, and calls `deliver(k, result)` on
/// the calling thread in item order `k = 0, 1, ...`.
///
/// The first error stops the work (workers finish the item at hand): the error returned is
/// that of the earliest item that failed or could not be delivered, or of `init`.
pub fn map_ordered<T, S, R, E>(
    items: &[T],
    threads: usize,
    init: impl Fn() -> Result<S, E> + Sync,
    work: impl Fn(&mut S, &T) -> Result<R, E> + Sync,
    mut deliver: impl FnMut(usize, R) -> Result<(), E>,
) -> Result<(), E>
where
    T: Sync,
    R: Send,
    E: Send,
{
    let threads = threads.clamp(1, items.len().max(1));
    let next = AtomicUsize::new(0);
    let stop = AtomicBool::new(false);
    let (init, work) = (&init, &work);
    // An `init` failure is reported as the error of item 0 (nothing is delivered before it).
    let (tx, rx) = mpsc::channel::<(usize, Result<R, E>)>();
    std::thread::scope(|scope| {
        for _ in 0..threads {
            let tx = tx.clone();
            let (next, stop) = (&next, &stop);
            scope.spawn(move || {
                let mut state = match init() {
                    Ok(s) => s,
                    Err(e) => {
                        stop.store(true, Ordering::Relaxed);
                        let _ = tx.send((0, Err(e)));
                        return;
                    }
                };
                while !stop.load(Ordering::Relaxed) {
                    let k = next.fetch_add(1, Ordering::Relaxed);
                    let Some(item) = items.get(k) else { return };
                    let r = work(&mut state, item);
                    if r.is_err() {
                        stop.store(true, Ordering::Relaxed);
                    }
                    if tx.send((k, r)).is_err() {
                        return;
                    }
                }
            });
        }
        drop(tx);
        // Reorder buffer: deliver in item order; keep the earliest error.
        let mut pending: BTreeMap<usize, R> = BTreeMap::new();
        let mut next_to_deliver = 0;
        let mut first_error: Option<(usize, E)> = None;
        for (k, r) in rx {
            match r {
                Ok(res) => {
                    pending.insert(k, res);
                }
                Err(e) => {
                    if first_error.as_ref().is_none_or(|(k0, _)| k < *k0) {
                        first_error = Some((k, e));
                    }
                }
            }
            while first_error
                .as_ref()
                .is_none_or(|(k0, _)| next_to_deliver < *k0)
            {
                let Some(res) = pending.remove(&next_to_deliver) else {
                    break;
                };
                if let Err(e) = deliver(next_to_deliver, res) {
                    first_error = Some((next_to_deliver, e));
                    stop.store(true, Ordering::Relaxed);
                    break;
                }
                next_to_deliver += 1;
            }
        }
        match first_error {
            Some((_, e)) => Err(e),
            None => Ok(()),
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parts_come_back_in_order_whatever_the_thread_count() {
        let xs: Vec<f64> = (0..1000).map(|k| 1.0 / (1.0 + f64::from(k))).collect();
        for parts in [1, 2, 3, 7] {
            let per = share_len(xs.len(), parts);
            let r = run_parts(xs.chunks(per), |k, s| (k, s.len()));
            assert_eq!(r.len(), xs.len().div_ceil(per));
            assert!(r.iter().enumerate().all(|(i, (k, _))| i == *k));
            assert_eq!(r.iter().map(|(_, n)| n).sum::<usize>(), xs.len());
        }
        assert!(run_parts(std::iter::empty::<u8>(), |_, x| x).is_empty());
    }

    #[test]
    fn ordered_results_do_not_depend_on_the_thread_count() {
        let xs: Vec<u64> = (0..200).collect();
        let run = |threads| {
            let mut out = Vec::new();
            map_ordered(
                &xs,
                threads,
                || Ok::<_, String>(()),
                |_, &x| Ok(x.wrapping_mul(0x9E37_79B9)),
                |k, r| {
                    out.push((k, r));
                    Ok(())
                },
            )
            .map(|()| out)
        };
        let one = run(1).expect("runs");
        assert_eq!(one.len(), 200);
        assert!(one.iter().enumerate().all(|(i, (k, _))| i == *k));
        assert_eq!(run(2), Ok(one.clone()));
        assert_eq!(run(5), Ok(one));
    }

    #[test]
    fn the_earliest_error_stops_the_work() {
        let xs: Vec<u64> = (0..100).collect();
        let mut delivered = 0;
        let r = map_ordered(
            &xs,
            3,
            || Ok(()),
            |_, &x| if x == 40 || x == 60 { Err(x) } else { Ok(x) },
            |_, _| {
                delivered += 1;
                Ok(())
            },
        );
        assert_eq!(r, Err(40));
        assert!(delivered <= 40);
        let r = map_ordered(&xs, 2, || Err::<(), _>(7u64), |_, &x| Ok(x), |_, _| Ok(()));
        assert_eq!(r, Err(7));
        let r = map_ordered(
            &xs,
            2,
            || Ok(()),
            |_, &x| Ok(x),
            |k, _| if k == 5 { Err(99) } else { Ok(()) },
        );
        assert_eq!(r, Err(99));
    }
}
