//! Reading a bus log, frames per second, by format: the simulator's 8 s step steer
//! (3,997 frames) as candump and ASC (written by us, in memory) and as BLF (written by
//! python-can 4.6: benches/data/step-steer-8s.blf, zlib containers), each read from
//! memory through its reader. Target (issue: log formats): BLF at ≥ 50 % of candump's
//! frames/s.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use sideslip::can::asc::{AscReader, AscWriter};
use sideslip::can::blf::BlfReader;
use sideslip::can::candump::{LogReader, LogWriter};
use sideslip::sim::{MemorySink, Scenario};

fn bench(c: &mut Criterion) {
    let mut sc = Scenario::named("step-steer");
    sc.duration_s = Some(8.0);
    let mut sink = MemorySink::default();
    sc.build().unwrap().run(&mut sink).unwrap();
    let (mut candump, mut asc) = (LogWriter::new(Vec::new()), AscWriter::new(Vec::new()));
    for (t, f) in &sink.frames {
        candump.write(*t, "vcan0", f).unwrap();
        asc.write(*t, "vcan0", f).unwrap();
    }
    let (candump, asc) = (candump.finish().unwrap(), asc.finish().unwrap());
    let blf =
        std::fs::read("benches/data/step-steer-8s.blf").expect("benches/data/step-steer-8s.blf");
    let n = sink.frames.len();
    assert_eq!(LogReader::new(&candump[..], "b").count(), n);
    assert_eq!(AscReader::new(&asc[..], "b").count(), n);
    assert_eq!(BlfReader::new(&blf[..], "b").unwrap().count(), n);
    let mut g = c.benchmark_group("log read");
    g.throughput(Throughput::Elements(n as u64));
    g.bench_function("candump", |b| {
        b.iter(|| {
            LogReader::new(&candump[..], "b")
                .filter(|r| r.is_ok())
                .count()
        })
    });
    g.bench_function("Vector ASC", |b| {
        b.iter(|| AscReader::new(&asc[..], "b").filter(|r| r.is_ok()).count())
    });
    g.bench_function("Vector BLF (zlib)", |b| {
        b.iter(|| {
            BlfReader::new(&blf[..], "b")
                .unwrap()
                .filter(|r| r.is_ok())
                .count()
        })
    });
    g.finish();
}

// No HTML/PDF plots: plotters is built with our font feature, which criterion's
// plots do not expect.
criterion_group! {
    name = benches;
    config = Criterion::default().without_plots();
    targets = bench
}
criterion_main!(benches);
