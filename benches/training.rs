//! Twenty Levenberg–Marquardt epochs of an 11-18-1 net on 50,000 samples. Target: 500
//! epochs in at most 60 s on this 2-core machine, i.e. at most 2.4 s here.
//! `cargo run --release --example lm_split` prints the Jacobian / JᵀJ / solve split.

use criterion::{Criterion, criterion_group, criterion_main};
use rand::SeedableRng;
use sideslip::estimator::mlp::Mlp;
use sideslip::train::lm::{LmConfig, Samples, train};

fn bench(c: &mut Criterion) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let data = Samples::synthetic(50_000, &mut rng);
    let net0 = Mlp::random(11, 18, &mut rng);
    let cfg = LmConfig {
        max_epochs: 20,
        ..LmConfig::default()
    };
    let mut g = c.benchmark_group("training");
    g.sample_size(10);
    g.bench_function("20 LM epochs, 11-18-1, 50k samples", |b| {
        b.iter(|| {
            let mut net = net0.clone();
            train(&mut net, &data, &Samples::default(), &cfg, |_, _, _| {}).train_mse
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
