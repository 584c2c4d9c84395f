//! The per-epoch sums on worker threads, bit-identical whatever the thread count: the
//! samples are cut into a fixed number of groups and the groups' results are added in
//! group order, whatever thread ran them.

use std::ops::Range;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Fixed number of sample groups: the per-group sums are added in group order, so the
/// result (and a whole training run) is bit-identical whatever the core count.
pub const GROUPS: usize = 16;

/// `f` over the [`GROUPS`] contiguous sample ranges of `n`, on `threads` worker threads
/// (0: one per core); results in group order.
pub fn per_group<T: Send>(
    threads: usize,
    n: usize,
    f: impl Fn(Range<usize>) -> T + Sync,
) -> Vec<T> {
    let ranges: Vec<_> = (0..GROUPS)
        .map(|g| n * g / GROUPS..n * (g + 1) / GROUPS)
        .collect();
    let threads = match threads {
        0 => std::thread::available_parallelism().map_or(1, |t| t.get()),
        n => n,
    }
    .min(GROUPS);
    let next = AtomicUsize::new(0);
    let mut slots: Vec<Option<T>> = (0..GROUPS).map(|_| None).collect();
    std::thread::scope(|scope| {
        let workers: Vec<_> = (0..threads)
            .map(|_| {
                scope.spawn(|| {
                    let mut done = Vec::new();
                    loop {
                        let g = next.fetch_add(1, Ordering::Relaxed);
                        if g >= GROUPS {
                            break done;
                        }
                        done.push((g, f(ranges[g].clone())));
                    }
                })
            })
            .collect();
        for w in workers {
            for (g, t) in w.join().expect("training worker thread") {
                slots[g] = Some(t);
            }
        }
    });
    slots
        .into_iter()
        .map(|s| s.expect("every group ran"))
        .collect()
}
