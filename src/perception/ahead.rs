//! Working ahead on a second thread: while this thread runs the network on frame `n`, a worker
//! decodes and preprocesses frames `n + 1 ..= n + depth`. Frames come out in their order,
//! never reordered; the worker is at most `depth` frames ahead (a bounded channel), so memory
//! stays bounded, and it stops as soon as the consumer stops.
//!
//! Errors are values: the worker hands each item's result (say, a file that does not decode)
//! to the consumer in its place in the sequence, and the consumer decides what it means.

use std::ops::ControlFlow;
use std::sync::mpsc;

/// Makes the calling thread yield to the others (nice 10): the network uses every core, and
/// the work ahead should fill its idle moments, not take cores from it. Best effort.
fn lower_this_threads_priority() {
    #[cfg(target_os = "linux")]
    // SAFETY: gettid and setpriority take and return plain integers; on Linux a thread ID
    // names one thread for setpriority, and failure (no permission) only leaves the priority.
    unsafe {
        let tid = libc::syscall(libc::SYS_gettid) as libc::id_t;
        libc::setpriority(libc::PRIO_PROCESS, tid, 10);
    }
}

/// Runs `produce` on each item on a worker thread, at most `depth` items ahead, and `consume`
/// on each result on this thread, in the items' order. `consume` returning `Break(v)` stops
/// both (the worker finishes the item in hand) and `run_ahead` returns `Some(v)`; `None` when
/// every item was consumed. `depth` 0 runs everything on this thread, one item at a time.
pub fn run_ahead<I, T, B>(
    items: impl IntoIterator<Item = I> + Send,
    depth: usize,
    mut produce: impl FnMut(I) -> T + Send,
    mut consume: impl FnMut(T) -> ControlFlow<B>,
) -> Option<B>
where
    T: Send,
{
    if depth == 0 {
        for item in items {
            if let ControlFlow::Break(b) = consume(produce(item)) {
                return Some(b);
            }
        }
        return None;
    }
    std::thread::scope(|scope| {
        let (tx, rx) = mpsc::sync_channel::<T>(depth);
        scope.spawn(move || {
            lower_this_threads_priority();
            for item in items {
                if tx.send(produce(item)).is_err() {
                    break; // the consumer stopped
                }
            }
        });
        for value in rx {
            if let ControlFlow::Break(b) = consume(value) {
                return Some(b); // dropping `rx` on return stops the worker
            }
        }
        None
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::time::Duration;

    #[test]
    fn results_come_in_order_even_when_work_takes_uneven_time() {
        for depth in [0, 1, 2, 5] {
            let mut seen = Vec::new();
            let out = run_ahead(
                0..40u64,
                depth,
                |i| {
                    // Uneven work: later items are sometimes faster.
                    std::thread::sleep(Duration::from_micros((40 - i) % 7 * 100));
                    i * 10
                },
                |v| {
                    seen.push(v);
                    ControlFlow::<()>::Continue(())
                },
            );
            assert_eq!(out, None);
            assert_eq!(seen, (0..40).map(|i| i * 10).collect::<Vec<_>>(), "depth {depth}");
        }
    }

    #[test]
    fn the_worker_runs_ahead_on_another_thread_and_stays_bounded() {
        let produced = AtomicUsize::new(0);
        let main = std::thread::current().id();
        let mut max_ahead = 0;
        let mut consumed = 0;
        run_ahead(
            0..20,
            2,
            |i| {
                produced.fetch_add(1, Ordering::SeqCst);
                (i, std::thread::current().id())
            },
            |(i, thread)| {
                assert_ne!(thread, main, "produced on the worker");
                assert_eq!(i, consumed);
                consumed += 1;
                std::thread::sleep(Duration::from_millis(3)); // the "network"
                // In the channel (2) + in the worker's hand (1), beyond the one consumed.
                max_ahead = max_ahead.max(produced.load(Ordering::SeqCst) - consumed);
                ControlFlow::<()>::Continue(())
            },
        );
        assert_eq!(consumed, 20);
        assert!(max_ahead >= 1, "the worker was ahead");
        assert!(max_ahead <= 3, "at most depth + 1 ahead, got {max_ahead}");
    }

    #[test]
    fn a_break_stops_the_worker_and_returns_the_value() {
        let produced = AtomicUsize::new(0);
        let out = run_ahead(
            0..1000,
            2,
            |i| {
                produced.fetch_add(1, Ordering::SeqCst);
                if i == 5 { Err(format!("item {i} is bad")) } else { Ok(i) }
            },
            |r| match r {
                Ok(_) => ControlFlow::Continue(()),
                Err(e) => ControlFlow::Break(e),
            },
        );
        assert_eq!(out.as_deref(), Some("item 5 is bad"));
        assert!(produced.load(Ordering::SeqCst) <= 9, "the worker stopped soon after");
    }
}
