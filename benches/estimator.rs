//! One estimate: an IMU (reference) frame through the assembler (decode, counter, CRC),
//! the differentiators, normalisation, the shipped 5-member 13-18-1 ensemble with its
//! rear-axle prior and the
//! fused estimate's filter (prediction, loss-of-grip check and the network's
//! measurement: the other inputs are fresh), plus the SIDESLIP frame encode. Target: at
//! most 2 µs. The same with the friction estimator (its grid updated every fifth
//! estimate, then a GRIP frame encoded) and the adaptive physical model (which a model
//! with car parameters carries; target ≤ 3 µs, issue 37), as shipped with and without
//! the physical model, without the friction estimator, and one grid update alone. And the daemon's pipeline over a whole log, in frames/s.

use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use sideslip::can::{Database, Frame, Timestamp};
use sideslip::estimator::grip::{GripEstimator, GripInputs};
use sideslip::estimator::output_frame::{GripEncoder, OutputEncoder};
use sideslip::estimator::{FusionConfig, Model, Pipeline, Publish};
use sideslip::signals::SignalMap;
use sideslip::sim::{MemorySink, Scenario};

fn bench(c: &mut Criterion) {
    let model = Model::load("models/default.json".as_ref()).expect("models/default.json");
    let db = Database::parse(sideslip::assets::SIDESLIP_DBC, "dbc/sideslip.dbc").unwrap();
    let map =
        SignalMap::sideslip_dbc(sideslip::vehicle::VehicleParams::default_sedan().steering_ratio);
    let mut sc = Scenario::named("single-lane-change");
    sc.duration_s = Some(3.0);
    let mut sink = MemorySink::default();
    sc.build().unwrap().run(&mut sink).unwrap();
    let mut out = OutputEncoder::new(&db, "SIDESLIP").unwrap();
    let mut grip_out = GripEncoder::new(&db, "GRIP").unwrap();
    let warmed_with = |model: Model, fusion: FusionConfig| {
        let mut p = Pipeline::new(model, &map, &db)
            .unwrap()
            .with_fusion(fusion, Publish::Fused);
        for (t, f) in &sink.frames {
            p.push(*t, f);
        }
        p
    };
    let warmed = |model: Model| warmed_with(model, FusionConfig::default());
    // As before issue 24 (no friction, no σ model), with the friction estimator, and
    // as shipped (the friction estimator and BETA_SIGMA per situation).
    let mut with_grip = model.clone();
    with_grip.published_sigma = None;
    let mut without_grip = with_grip.clone();
    without_grip.grip = None;
    let mut p_no_physical = warmed_with(
        model.clone(),
        FusionConfig {
            physical_model: false,
            ..FusionConfig::default()
        },
    );
    let mut p_shipped = warmed(model);
    let mut p = warmed(with_grip);
    let mut p_plain = warmed(without_grip);
    // The frames of the last 10 ms, replayed with advancing stamps; one is the IMU frame.
    let last = sink.frames.last().unwrap().0.0;
    let period: Vec<(i64, Frame)> = sink
        .frames
        .iter()
        .filter(|(t, _)| t.0 > last - 10_000_000)
        .map(|(t, f)| (t.0 - (last - 10_000_000), *f))
        .collect();
    assert_eq!(
        period.iter().filter(|(_, f)| f.id().raw() == 0x130).count(),
        1
    );
    let mut g = c.benchmark_group("estimator");
    let imu = *period.iter().find(|(_, f)| f.id().raw() == 0x130).unwrap();
    // Each pipeline on its own clock, so neither sees a gap in its inputs.
    let (mut base_plain, mut base, mut base_shipped) = (last, last, last);
    let mut base_no_physical = last;
    for (name, p, base) in [
        (
            "one fused estimate: IMU frame -> network, filter -> SIDESLIP frame",
            &mut p_plain,
            &mut base_plain,
        ),
        (
            "one fused estimate with grip: IMU frame -> network, filter, friction -> SIDESLIP (+ GRIP every 5th)",
            &mut p,
            &mut base,
        ),
        (
            "one fused estimate as shipped: grip and the published sigma model",
            &mut p_shipped,
            &mut base_shipped,
        ),
        (
            "one fused estimate as shipped without the physical model",
            &mut p_no_physical,
            &mut base_no_physical,
        ),
    ] {
        g.bench_function(name, |b| {
            // The period's other frames go in untimed, so every input is fresh and the
            // filter takes the network's measurement, as on a live bus.
            b.iter_custom(|iters| {
                let mut timed = std::time::Duration::ZERO;
                for _ in 0..iters {
                    *base += 10_000_000;
                    for (dt, f) in period.iter().filter(|(_, f)| f.id().raw() != 0x130) {
                        p.push(Timestamp(*base + dt), f);
                    }
                    let start = std::time::Instant::now();
                    let e = p
                        .push(Timestamp(*base + imu.0), &imu.1)
                        .expect("reference frame");
                    let frame = out.encode(&e);
                    let grip = e.grip.filter(|g| g.fresh).map(|g| grip_out.encode(&g));
                    timed += start.elapsed();
                    assert!(e.valid, "every input fresh: {e:?}");
                    std::hint::black_box((frame, grip));
                }
                timed
            })
        });
    }
    // One update of the friction grid (what every fifth estimate adds), on the inputs
    // of a steady turn near the limit.
    let params = p
        .model()
        .grip
        .clone()
        .expect("the shipped model carries grip");
    let mut grip = GripEstimator::new(params);
    let x = GripInputs {
        vx: 20.0,
        ax: 0.0,
        ay: 6.0,
        yaw_rate: 0.3,
        delta: 0.04,
        torque_rl: 50.0,
        torque_rr: 60.0,
        stale: false,
        beta_deg: -1.0,
        beta_sigma_deg: 0.3,
        beta_valid: true,
    };
    let mut t_ns = 0i64;
    g.bench_function("friction grid update (every 50 ms)", |b| {
        b.iter(|| {
            t_ns += 50_000_000;
            let e = grip.update(t_ns, &x);
            assert!(e.fresh);
            e
        })
    });
    g.bench_function("one 10 ms period: 5 input frames -> 1 estimate", |b| {
        b.iter(|| {
            base += 10_000_000;
            let mut n = 0;
            for (dt, f) in &period {
                if let Some(e) = p.push(Timestamp(base + dt), f) {
                    out.encode(&e);
                    n += 1;
                }
            }
            n
        })
    });
    g.finish();

    // The daemon's whole pipeline fed from memory: every frame of an 8 s lane change
    // (4,001 input frames, real counters and CRCs) decoded, assembled, estimated on each
    // IMU frame and encoded. Target: at least 1 M input frames/s.
    let mut sc = Scenario::named("single-lane-change");
    sc.duration_s = Some(8.0);
    let mut sink = MemorySink::default();
    sc.build().unwrap().run(&mut sink).unwrap();
    let frames = sink.frames;
    let fresh = Pipeline::new(p_shipped.model().clone(), &map, &db).unwrap();
    let mut g = c.benchmark_group("daemon");
    g.throughput(Throughput::Elements(frames.len() as u64));
    g.bench_function("pipeline from memory: 8 s of input frames", |b| {
        b.iter_batched_ref(
            || fresh.clone(),
            |p| {
                let mut n = 0;
                for (t, f) in &frames {
                    if let Some(e) = p.push(*t, f) {
                        n += out.encode(&e).len();
                    }
                }
                n
            },
            BatchSize::SmallInput,
        )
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
