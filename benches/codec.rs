//! Codec speed. Targets: decoding an 8-byte frame with 4 signals by ID
//! <= 50 ns; parsing and decoding candump lines >= 5 M lines/s.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use sideslip::assets::SIDESLIP_DBC;
use sideslip::can::{CanId, Database, Frame, Timestamp};
use sideslip::logs::candump::{format_line, parse_line};

fn bench(c: &mut Criterion) {
    let db = Database::parse(SIDESLIP_DBC, "dbc/sideslip.dbc").unwrap();
    let data = [0x68, 0x2B, 0x45, 0x9A, 0x4E, 0xCE, 0x45, 0x5A];
    let id = CanId::Standard(0xA0);
    let mut g = c.benchmark_group("codec");
    g.throughput(Throughput::Elements(1));
    g.bench_function("decode WHEEL_SPEEDS (4 Motorola signals) by ID", |b| {
        b.iter(|| {
            let m = db.message(black_box(id)).unwrap();
            let mut sum = 0.0;
            for s in &m.signals[..4] {
                sum += s.decode(black_box(&data)).unwrap();
            }
            sum
        })
    });

    // A realistic log: the simulator's five input messages, repeated.
    let mut text = String::new();
    let ids = [0xA0u16, 0xC0, 0x130, 0x1A1, 0x1A2];
    for i in 0..10_000i64 {
        let f = Frame::new(
            CanId::Standard(ids[(i % 5) as usize]),
            &[(i & 0xFF) as u8, 0x2B, 0x45, 0x9A, 0x4E, 0xCE, 0x45, 0x5A],
        )
        .unwrap();
        format_line(
            Timestamp(1_700_000_000_000_000_000 + i * 2_000_000),
            "vcan0",
            &f,
            &mut text,
        );
    }
    let lines: Vec<&str> = text.lines().collect();
    g.throughput(Throughput::Elements(lines.len() as u64));
    g.bench_function("parse + decode candump lines (all signals)", |b| {
        b.iter(|| {
            let mut sum = 0.0;
            for l in &lines {
                let line = parse_line(l).unwrap().unwrap();
                if let Some(m) = db.message(line.frame.id()) {
                    m.decode_each(line.frame.data(), |_, s, raw| sum += s.scale(raw));
                }
            }
            sum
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
