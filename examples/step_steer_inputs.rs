//! Why the estimate leads the car in the paper's step steer (90 km/h, μ 0.4, Dugoff,
//! sensor seed 1): at instants after the step, the shipped model's β split into the
//! rear-axle prior and the network's correction, and each input's share of the change
//! since before the step (the network's β with that one input held at its value 0.1 s
//! before the step, against the network's β with every input as it is).
//!
//! `cargo run --release --example step_steer_inputs`

use std::path::Path;

use sideslip::estimator::prior::Prior;
use sideslip::estimator::{FusionConfig, Model, Pipeline, Publish};
use sideslip::signals::SignalMap;
use sideslip::sim::{MemorySink, Scenario};
use sideslip::vehicle::VehicleParams;

/// The network's β (prior + ensemble mean) of one raw feature row, deg.
fn network_beta(m: &Model, row: &[f64]) -> f64 {
    let x: Vec<f64> = m
        .inputs
        .iter()
        .zip(row)
        .map(|(i, &v)| {
            let v = v.clamp(i.min, i.max);
            if i.max > i.min {
                2.0 * (v - i.min) / (i.max - i.min) - 1.0
            } else {
                0.0
            }
        })
        .collect();
    let mean = m.nets.iter().map(|n| n.forward(&x)).sum::<f64>() / m.nets.len() as f64;
    let out = (mean + 1.0) * 0.5 * (m.output.max - m.output.min) + m.output.min;
    out + prior_beta(m, row)
}

fn prior_beta(m: &Model, row: &[f64]) -> f64 {
    let names: Vec<_> = m.inputs.iter().map(|i| i.spec.name).collect();
    match &m.prior {
        Some(p) => p.of_row(row, &Prior::locate(&names).expect("the prior's inputs")),
        None => 0.0,
    }
}

fn main() -> anyhow::Result<()> {
    let model = Model::load(Path::new("models/default.json"))?;
    let params = VehicleParams::default_sedan();
    let map = SignalMap::sideslip_dbc(params.steering_ratio);
    let db = sideslip::assets::sideslip_db();
    let mut sc = Scenario::named("step-steer");
    sc.sensor_seed = Some(1);
    sc.speed_kmh = Some(90.0);
    sc.mu = Some(0.4);
    let mut sink = MemorySink::default();
    sc.build()?.run(&mut sink)?;
    let mut p = Pipeline::new(model.clone(), &map, &db)?
        .with_fusion(FusionConfig::default(), Publish::Fused);
    let t0 = sink.frames[0].0.0;
    let mut rows: Vec<(f64, Vec<f64>, f64)> = Vec::new();
    for (t, f) in &sink.frames {
        if let Some(e) = p.push(*t, f) {
            rows.push(((t.0 - t0) as f64 * 1e-9, p.features().to_vec(), e.beta_deg));
        }
    }
    let truth = |t: f64| {
        sink.truth
            .iter()
            .min_by(|a, b| (a.t - t).abs().total_cmp(&(b.t - t).abs()))
            .map_or(f64::NAN, |r| r.beta_deg)
    };
    let at = |t: f64| {
        rows.iter()
            .min_by(|a, b| (a.0 - t).abs().total_cmp(&(b.0 - t).abs()))
            .unwrap()
    };
    let before = at(0.9).1.clone();
    let names: Vec<String> = model
        .inputs
        .iter()
        .map(|i| i.spec.name.to_string())
        .collect();
    println!(
        "t s | truth | published | network | prior | network − prior | largest shares of the network's change since 0.9 s (input: deg)"
    );
    for t in [1.05, 1.1, 1.2, 1.4, 1.7, 2.0, 2.5, 3.0, 4.0, 6.0] {
        let (_, row, published) = at(t);
        let nn = network_beta(&model, row);
        let mut shares: Vec<(String, f64)> = names
            .iter()
            .enumerate()
            .map(|(k, n)| {
                let mut held = row.clone();
                held[k] = before[k];
                (n.clone(), nn - network_beta(&model, &held))
            })
            .collect();
        shares.sort_by(|a, b| b.1.abs().total_cmp(&a.1.abs()));
        let top: Vec<String> = shares[..4]
            .iter()
            .map(|(n, d)| format!("{n}: {d:+.2}"))
            .collect();
        let pr = prior_beta(&model, row);
        println!(
            "{t:.2} | {:+.2} | {published:+.2} | {nn:+.2} | {pr:+.2} | {:+.2} | {}",
            truth(t),
            nn - pr,
            top.join(", ")
        );
    }
    Ok(())
}
