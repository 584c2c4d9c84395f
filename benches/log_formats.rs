//! Reading a bus log, frames per second, by format: the simulator's 8 s step steer
//! (3,997 frames) as candump, ASC, BLF and MF4 written by us (in memory), as BLF written
//! by python-can 4.6 (benches/data/step-steer-8s.blf, zlib containers) and as MF4
//! written by asammdf 8.8 (benches/data/step-steer-8s-asammdf.mf4, deflated, one data
//! group per frame kind), each read from memory through its reader. Then `sideslip
//! replay`'s work (read, estimate, write candump) on the same drive from each file.
//! Targets (issue: log formats): BLF and MF4 read at ≥ 50 % of candump's frames/s;
//! replay of BLF within 1.5× of candump.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use sideslip::car::Car;
use sideslip::estimator::Model;
use sideslip::logs::any::{LogFileReader, LogFormat};
use sideslip::logs::asc::{AscReader, AscWriter};
use sideslip::logs::blf::read::BlfReader;
use sideslip::logs::blf::write::BlfWriter;
use sideslip::logs::candump::{LogReader, LogWriter};
use sideslip::logs::mf4::{Mf4Reader, Mf4Writer};
use sideslip::sim::{MemorySink, Scenario};
use sideslip::tools::replay::replay;
use std::io::Cursor;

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
    let mut blf_ours = BlfWriter::new(Cursor::new(Vec::new())).unwrap();
    let mut mf4 = Mf4Writer::new(Cursor::new(Vec::new())).unwrap();
    for (t, f) in &sink.frames {
        blf_ours.write(*t, "vcan0", f).unwrap();
        mf4.write(*t, "vcan0", f).unwrap();
    }
    let blf_ours = blf_ours.finish().unwrap().into_inner();
    let mf4 = mf4.finish().unwrap().into_inner();
    let mf4_asammdf = std::fs::read("benches/data/step-steer-8s-asammdf.mf4")
        .expect("benches/data/step-steer-8s-asammdf.mf4");
    let blf =
        std::fs::read("benches/data/step-steer-8s.blf").expect("benches/data/step-steer-8s.blf");
    let n = sink.frames.len();
    assert_eq!(LogReader::new(&candump[..], "b").count(), n);
    assert_eq!(AscReader::new(&asc[..], "b").count(), n);
    assert_eq!(BlfReader::new(&blf[..], "b").unwrap().count(), n);
    assert_eq!(BlfReader::new(&blf_ours[..], "b").unwrap().count(), n);
    assert_eq!(Mf4Reader::from_bytes(&mf4, "b").unwrap().count(), n);
    assert_eq!(Mf4Reader::from_bytes(&mf4_asammdf, "b").unwrap().count(), n);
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
    g.bench_function("Vector BLF (ours)", |b| {
        b.iter(|| {
            BlfReader::new(&blf_ours[..], "b")
                .unwrap()
                .filter(|r| r.is_ok())
                .count()
        })
    });
    g.bench_function("MF4 (ours, DT)", |b| {
        b.iter(|| {
            Mf4Reader::from_bytes(&mf4, "b")
                .unwrap()
                .filter(|r| r.is_ok())
                .count()
        })
    });
    g.bench_function("MF4 (asammdf, DZ)", |b| {
        b.iter(|| {
            Mf4Reader::from_bytes(&mf4_asammdf, "b")
                .unwrap()
                .filter(|r| r.is_ok())
                .count()
        })
    });
    g.finish();

    // `sideslip replay` from files, as the command runs it (the shipped car and model).
    let dir = tempfile::tempdir().unwrap();
    let files = [
        ("candump", "drive.log", candump.clone()),
        ("Vector BLF (python-can)", "drive.blf", blf.clone()),
        ("MF4 (asammdf)", "drive.mf4", mf4_asammdf.clone()),
    ];
    let car = Car::load(std::path::Path::new("config/sideslipd.toml")).unwrap();
    let model = Model::load(&car.profile.model).unwrap();
    let mut g = c.benchmark_group("replay");
    g.throughput(Throughput::Elements(n as u64));
    for (name, file, bytes) in files {
        let path = dir.path().join(file);
        std::fs::write(&path, bytes).unwrap();
        g.bench_function(name, |b| {
            b.iter(|| {
                let pipeline = car.profile.pipeline(model.clone(), &car.db).unwrap();
                let reader = LogFileReader::open(&path).unwrap();
                let out = Cursor::new(Vec::with_capacity(1 << 16));
                let (stats, _) = replay(
                    reader,
                    pipeline,
                    &car.db,
                    (&car.profile.output_message, None),
                    out,
                    LogFormat::Candump,
                )
                .unwrap();
                assert_eq!(stats.frames as usize, n);
                stats.estimates
            })
        });
    }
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
