//! Where one Levenberg–Marquardt run's time goes: 20 epochs of an 11-18-1 net on
//! 50,000 samples, split into Jacobian, JᵀJ and solve (the training bench's setup).
use rand::SeedableRng;
use sideslip::estimator::mlp::Mlp;
use sideslip::train::lm::{LmConfig, Samples, train};

fn main() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let data = Samples::synthetic(50_000, &mut rng);
    let mut net = Mlp::random(11, 18, &mut rng);
    let epochs = 20;
    let cfg = LmConfig {
        max_epochs: epochs,
        ..LmConfig::default()
    };
    let t = std::time::Instant::now();
    let r = train(&mut net, &data, &Samples::default(), &cfg, |_, _, _| {});
    let wall = t.elapsed().as_secs_f64();
    let per = wall / r.epochs as f64;
    println!(
        "{} epochs in {wall:.2} s: {:.1} epochs/s, {:.1} ms/epoch (500 epochs: {:.0} s)",
        r.epochs,
        1.0 / per,
        per * 1e3,
        500.0 * per
    );
    println!(
        "CPU time per epoch: Jacobian {:.1} ms, JtJ/Jte {:.1} ms; wall per epoch: solve + trial errors {:.1} ms",
        r.timing.jacobian_s / r.epochs as f64 * 1e3,
        r.timing.jtj_s / r.epochs as f64 * 1e3,
        r.timing.solve_s / r.epochs as f64 * 1e3
    );
}
