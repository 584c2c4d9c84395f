//! The daemon's whole loop in-process, on a memory bus: one 10 ms period of input
//! frames (five, one of them the IMU's) injected, its output frame awaited. On top of
//! the pipeline (benches/estimator.rs) this is the loop's own cost: select!, stats,
//! the latency sketch, the bus seam and the memory wire's channels.

use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use sideslip::bus::memory;
use sideslip::can::Frame;
use sideslip::daemon::{Loaded, control, serve};
use sideslip::sim::{MemorySink, Scenario};

fn bench(c: &mut Criterion) {
    let mut sc = Scenario::named("single-lane-change");
    sc.duration_s = Some(3.0);
    let mut sink = MemorySink::default();
    sc.build().unwrap().run(&mut sink).unwrap();
    let last = sink.frames.last().unwrap().0.0;
    let period: Vec<(i64, Frame)> = sink
        .frames
        .iter()
        .filter(|(t, _)| t.0 > last - 10_000_000)
        .map(|(t, f)| (t.0 - (last - 10_000_000), *f))
        .collect();
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let loaded = Loaded::load(Path::new("config/sideslipd.toml")).unwrap();
    let (net, mut tap) = memory::network("vcan0");
    let (remote, ctl) = control::channel();
    let task = rt.spawn(serve(loaded, net, ctl));
    rt.block_on(tap.wait_opened(1));
    let mut base = 1_700_000_000_000_000_000i64;
    // Warm up: the differentiators settle.
    rt.block_on(async {
        for _ in 0..200 {
            base += 10_000_000;
            for (dt, f) in &period {
                tap.frame(base + dt, f);
            }
            tap.sent().await.unwrap();
        }
    });
    c.bench_function(
        "daemon loop on a memory bus: one 10 ms period, 5 frames in, 1 out",
        |b| {
            b.iter(|| {
                rt.block_on(async {
                    base += 10_000_000;
                    for (dt, f) in &period {
                        tap.frame(base + dt, f);
                    }
                    tap.sent().await.unwrap()
                })
            })
        },
    );
    remote.shutdown.cancel();
    rt.block_on(task).unwrap().unwrap();
}

criterion_group! {
    name = benches;
    config = Criterion::default().without_plots();
    targets = bench
}
criterion_main!(benches);
