//! `sideslip identify`: the single-track model's axle cornering stiffnesses, and the yaw
//! inertia, fitted to recorded drives with a reference β, written into a vehicle file
//! the simulator, the baselines and training can use.
//!
//! With the mass and CG position of a base vehicle file, the linear single-track model
//! gives at every instant (β from the reference sensor):
//!   m·ay = Cf·αf + Cr·αr,   αf = δ − β − lf·γ/vx,   αr = −β + lr·γ/vx,
//! linear in (Cf, Cr): least squares over the instants in the tyres' linear range
//! (|ay| ≤ `max_ay`), together with the yaw balance Iz·γ̇ = lf·Cf·αf − lr·Cr·αr, γ̇
//! from the feature stage's own differentiator (the one d_yaw_rate uses).

use std::fmt;
use std::path::Path;

use anyhow::bail;
use nalgebra::{Matrix3, Vector3};

use crate::car::Car;
use crate::cli::Summary;
use crate::cli::sideslip::IdentifyArgs;
use crate::estimator::FeatureStage;
use crate::estimator::differentiator::DifferentiatorSpec;
use crate::estimator::features::{Channel, InputName, InputSpec};
use crate::recorded::{self, DriveFile, Window};
use crate::vehicle::VehicleParams;

/// What to fit.
#[derive(Clone, Debug)]
pub struct IdentifyOptions {
    /// Instants with |ay| above this are left out (outside the linear range), m/s².
    pub max_ay_mps2: f64,
    /// Minimum speed, m/s.
    pub min_speed_mps: f64,
    /// Window of each drive.
    pub window: Window,
}

/// The fit.
#[derive(Clone, Debug, serde::Serialize)]
pub struct IdentifyReport {
    /// Axle cornering stiffness, front and rear, N/rad.
    pub axle_cornering_stiffness_n_per_rad: [f64; 2],
    /// Yaw inertia, kg m².
    pub yaw_inertia_kgm2: f64,
    /// Instants used.
    pub samples: usize,
    /// Share of the lateral force's variance the fit explains.
    pub lateral_r2: f64,
    /// RMS residual of the lateral fit, as an acceleration, m/s².
    pub lateral_rms_mps2: f64,
    /// Share of the yaw acceleration's variance the fit explains.
    pub yaw_r2: f64,
    /// The vehicle file written.
    pub params: VehicleParams,
}

impl fmt::Display for IdentifyReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let [cf, cr] = self.axle_cornering_stiffness_n_per_rad;
        writeln!(f, "{} instants in the linear range", self.samples)?;
        writeln!(
            f,
            "axle cornering stiffness: front {cf:.0} N/rad, rear {cr:.0} N/rad (lateral fit R^2 {:.3}, residual {:.3} m/s^2 RMS)",
            self.lateral_r2, self.lateral_rms_mps2
        )?;
        write!(
            f,
            "yaw inertia {:.0} kg m^2 (yaw fit R^2 {:.3})",
            self.yaw_inertia_kgm2, self.yaw_r2
        )
    }
}

/// The instants of the drives `files` of `car` in the tyres' linear range, each as
/// [αf, αr, m·ay, γ̇] with the mass and geometry of `base`; an error if too few.
fn linear_range_rows(
    car: &Car,
    files: &[DriveFile],
    base: &VehicleParams,
    opts: &IdentifyOptions,
) -> anyhow::Result<Vec<[f64; 4]>> {
    let (m, lf, lr) = (base.mass_kg, base.lf_m, base.lr_m);
    let specs = [
        InputSpec {
            name: InputName::value(Channel::Ay),
            differentiator: None,
        },
        InputSpec {
            name: InputName::rate(Channel::YawRate),
            differentiator: Some(DifferentiatorSpec::FilteredDifference { tau_s: 0.03 }),
        },
    ];
    // Per instant: αf, αr, m·ay, γ̇.
    let mut rows: Vec<[f64; 4]> = Vec::new();
    for file in files {
        let mut stage = FeatureStage::new(&specs, car.map(), &car.db)?;
        recorded::walk(
            file,
            car.map(),
            opts.window,
            opts.min_speed_mps,
            None,
            &mut stage,
            |i| {
                if !i.scored || i.out.stale {
                    return Ok(());
                }
                let s = i.stage;
                let (vx, ay, r, delta) = (
                    s.channel(Channel::Vx),
                    s.channel(Channel::Ay),
                    s.channel(Channel::YawRate),
                    s.channel(Channel::Delta),
                );
                if ay.abs() > opts.max_ay_mps2 {
                    return Ok(());
                }
                let beta = i.beta_reference_deg.to_radians();
                let af = delta - beta - lf * r / vx;
                let ar = -beta + lr * r / vx;
                rows.push([af, ar, m * ay, s.features()[1]]);
                Ok(())
            },
        )?;
    }
    if rows.len() < 100 {
        bail!(
            "only {} instants in the linear range (|ay| <= {} m/s^2, above {} m/s, reference fresh): too few to fit",
            rows.len(),
            opts.max_ay_mps2,
            opts.min_speed_mps
        );
    }
    Ok(rows)
}

/// Fits the drives `files` of `car` with the mass and geometry of `base`.
pub fn identify(
    car: &Car,
    files: &[DriveFile],
    base: &VehicleParams,
    opts: &IdentifyOptions,
) -> anyhow::Result<IdentifyReport> {
    let (m, lf, lr) = (base.mass_kg, base.lf_m, base.lr_m);
    let rows = linear_range_rows(car, files, base, opts)?;
    // One least-squares problem in (Cf, Cr, Iz) over both equations: the lateral one
    // alone cannot tell Cf from Cr (αf − αr = δ − L·γ/vx stays near zero in steady
    // cornering, so the two columns are nearly collinear); the yaw moment separates
    // them. Yaw rows are divided by √(lf·lr) so both are forces.
    let w = 1.0 / (lf * lr).sqrt();
    let mut ata = Matrix3::zeros();
    let mut atb = Vector3::zeros();
    for r in &rows {
        let lat = Vector3::new(r[0], r[1], 0.0);
        let yaw = Vector3::new(lf * r[0], -lr * r[1], -r[3]) * w;
        ata += lat * lat.transpose() + yaw * yaw.transpose();
        atb += lat * r[2];
    }
    let c = ata
        .try_inverse()
        .map(|inv| inv * atb)
        .filter(|c| c.iter().all(|v| v.is_finite() && *v > 0.0));
    let Some(c) = c else {
        bail!(
            "the fit gives no positive cornering stiffnesses and yaw inertia: do the drives steer both ways, and are the signs ISO 8855 (y left, positive steering left)?"
        );
    };
    let (cf, cr, iz) = (c[0], c[1], c[2]);
    let n = rows.len() as f64;
    let r2 = |pred: &dyn Fn(&[f64; 4]) -> f64, actual: &dyn Fn(&[f64; 4]) -> f64| {
        let mean = rows.iter().map(actual).sum::<f64>() / n;
        let res: f64 = rows.iter().map(|r| (actual(r) - pred(r)).powi(2)).sum();
        let tot: f64 = rows.iter().map(|r| (actual(r) - mean).powi(2)).sum();
        (1.0 - res / tot, (res / n).sqrt())
    };
    let (lateral_r2, lat_rms) = r2(&|r| cf * r[0] + cr * r[1], &|r| r[2]);
    let (yaw_r2, _) = r2(&|r| (lf * cf * r[0] - lr * cr * r[1]) / iz, &|r| r[3]);
    let mut params = base.clone();
    params.cornering_stiffness_front_n_per_rad = cf / 2.0;
    params.cornering_stiffness_rear_n_per_rad = cr / 2.0;
    params.yaw_inertia_kgm2 = iz;
    Ok(IdentifyReport {
        axle_cornering_stiffness_n_per_rad: [cf, cr],
        yaw_inertia_kgm2: iz,
        samples: rows.len(),
        lateral_r2,
        lateral_rms_mps2: lat_rms / m,
        yaw_r2,
        params,
    })
}

/// Writes the identified vehicle file (atomically), with a header saying where it came
/// from.
pub fn write_vehicle(report: &IdentifyReport, base: &Path, out: &Path) -> anyhow::Result<()> {
    let body = toml::to_string(&report.params)?;
    let text = format!(
        "# Identified by `sideslip identify` from recorded drives with a reference beta, on\n\
         # the mass and geometry of {}: {}\n\
         # Cornering stiffnesses here are per tyre (half the axle values).\n{body}",
        base.display(),
        report.to_string().replace('\n', "; ")
    );
    let file = crate::output::AtomicFile::create(out)?;
    {
        use std::io::Write;
        let mut w = file.writer()?;
        w.write_all(text.as_bytes())?;
        w.flush()?;
    }
    file.commit()
}

/// `sideslip identify`: the car profile, base vehicle and drives `args` name, the fit
/// written as a vehicle file to `out`, reported as text or JSON.
pub fn run(args: &IdentifyArgs) -> anyhow::Result<Summary> {
    let car = Car::load(&args.config)?;
    let base = VehicleParams::load(&args.vehicle)?;
    let files = args.drives.files();
    if files.is_empty() {
        bail!("identify: give at least one --log or --csv drive");
    }
    let opts = IdentifyOptions {
        max_ay_mps2: args.max_ay,
        min_speed_mps: recorded::MIN_SPEED_MPS,
        window: args.drives.window()?,
    };
    let report = identify(&car, &files, &base, &opts)?;
    write_vehicle(&report, &args.vehicle, &args.out)?;
    if args.json {
        Summary::json(&report)
    } else {
        Ok(Summary::Stderr(format!(
            "{report}\nwrote {}",
            args.out.display()
        )))
    }
}
