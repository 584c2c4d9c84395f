//! Simulator speed: vehicle model + sensors + DBC frame encoding, frames counted in memory.
//! Target: at least 2,000x real time on one core.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use sideslip::can::{Frame, Timestamp};
use sideslip::maneuver::{BuiltinKind, BuiltinManeuver};
use sideslip::sensors::{SensorConfig, SensorSuite};
use sideslip::sim::{FrameEncoder, SimConfig, SimSink, Simulation, TruthRow};
use sideslip::vehicle::{TireModel, Vehicle, VehicleParams};

struct Count(u64);
impl SimSink for Count {
    fn frame(&mut self, _: Timestamp, f: &Frame) -> anyhow::Result<()> {
        self.0 += u64::from(f.data()[0]) + 1;
        Ok(())
    }
    fn truth(&mut self, r: &TruthRow) -> anyhow::Result<()> {
        self.0 += (r.beta_deg > 100.0) as u64;
        Ok(())
    }
}

fn bench(c: &mut Criterion) {
    let p = VehicleParams::default_sedan();
    let encoder = FrameEncoder::builtin();
    let mut g = c.benchmark_group("simulator");
    // 10 simulated seconds per iteration; throughput in simulated seconds.
    g.throughput(Throughput::Elements(10));
    for tire in [TireModel::Dugoff, TireModel::MagicFormula] {
        g.bench_function(
            format!("sine-with-dwell 10 s, {tire}, sensors + frames"),
            |b| {
                b.iter(|| {
                    let m = BuiltinManeuver::new(BuiltinKind::SineWithDwell, None, None, &p);
                    let config = SimConfig {
                        duration_s: Some(10.0),
                        ..SimConfig::default()
                    };
                    let mut sim = Simulation::new(
                        Vehicle::new(p.clone(), tire),
                        Box::new(m),
                        SensorSuite::new(SensorConfig::default(), 1),
                        encoder.clone(),
                        config,
                    );
                    let mut sink = Count(0);
                    sim.run(&mut sink).unwrap();
                    sink.0
                })
            },
        );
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
