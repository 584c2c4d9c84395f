//! The optional Prometheus scrape endpoint (`metrics_listen` in the config; off by
//! default). metrics-exporter-prometheus serves the text format over HTTP; the daemon
//! copies its counts into it once a second, so the frame path touches it only to record
//! each frame's latency into a summary (p50/p90/p99 over a sliding window).

use std::net::SocketAddr;
use std::time::Duration;

use metrics::Histogram;
use metrics_exporter_prometheus::{PrometheusBuilder, PrometheusRecorder};

use super::stats::RunStats;
use crate::estimator::assembler::InputCounts;
use crate::estimator::physical::identify::Axles;

/// A running endpoint.
pub struct Metrics {
    recorder: PrometheusRecorder,
    task: tokio::task::JoinHandle<()>,
    latency: Histogram,
}

impl Metrics {
    /// Binds `addr` and serves it on the current tokio runtime.
    pub fn start(addr: SocketAddr) -> Result<Metrics, String> {
        let (recorder, exporter) = PrometheusBuilder::new()
            .with_http_listener(addr)
            .set_quantiles(&[0.5, 0.9, 0.99])
            .and_then(|b| b.set_bucket_duration(Duration::from_secs(10)))
            .and_then(|b| b.build())
            .map_err(|e| format!("metrics endpoint {addr}: {e}"))?;
        let task = tokio::spawn(async move {
            if let Err(e) = exporter.await {
                tracing::error!(error = ?e, "metrics endpoint stopped");
            }
        });
        tracing::info!(listen = %addr, "metrics endpoint up");
        let latency =
            metrics::with_local_recorder(&recorder, || metrics::histogram!("sideslipd_latency_us"));
        Ok(Metrics {
            recorder,
            task,
            latency,
        })
    }

    /// Records one frame's latency, µs.
    #[inline]
    pub fn latency(&self, us: f64) {
        self.latency.record(us);
    }

    /// Publishes the counts, and the physical model's learned axles (None: it has none).
    pub fn publish(&self, stats: &RunStats, inputs: &InputCounts, axles: Option<&Axles>) {
        use metrics::{counter, gauge};
        metrics::with_local_recorder(&self.recorder, || {
            for (id, n) in &stats.frames {
                counter!("sideslipd_frames_received_total", "id" => format!("0x{id}")).absolute(*n);
            }
            counter!("sideslipd_estimates_total").absolute(stats.estimates);
            counter!("sideslipd_estimates_valid_total").absolute(stats.valid);
            counter!("sideslipd_fusion_restarts_total").absolute(stats.fusion_restarts);
            counter!("sideslipd_frames_sent_total").absolute(stats.sent);
            counter!("sideslipd_frames_unsent_total").absolute(stats.unsent);
            counter!("sideslipd_grip_frames_sent_total").absolute(stats.grip.sent);
            counter!("sideslipd_grip_frames_unsent_total").absolute(stats.grip.unsent);
            // The last GRIP frame's values (none before the first).
            if let Some(g) = stats.grip.last {
                gauge!("sideslipd_grip_mu").set(g.mu);
                gauge!("sideslipd_grip_mu_sigma").set(g.mu_sigma);
                gauge!("sideslipd_grip_utilisation").set(g.utilisation);
                gauge!("sideslipd_grip_valid").set(f64::from(u8::from(g.valid)));
            }
            counter!("sideslipd_bus_fault_episodes_total").absolute(stats.faults);
            counter!("sideslipd_interface_outages_total").absolute(stats.outages);
            counter!("sideslipd_clock_steps_total").absolute(stats.clock_steps);
            counter!("sideslipd_reloads_total", "result" => "applied")
                .absolute(stats.reloads.applied);
            counter!("sideslipd_reloads_total", "result" => "rejected")
                .absolute(stats.reloads.rejected);
            for (why, n) in [
                ("ignored", inputs.ignored),
                ("wrong_length", inputs.wrong_length),
                ("crc", inputs.crc_errors),
                ("not_finite", inputs.not_finite),
            ] {
                counter!("sideslipd_input_frames_dropped_total", "reason" => why).absolute(n);
            }
            counter!("sideslipd_input_counter_errors_total").absolute(inputs.counter_errors);
            // Values the source ECU itself flagged (quality signal, not-available raw).
            for (why, n) in [
                ("source_invalid", inputs.source_invalid),
                ("not_available", inputs.not_available),
            ] {
                counter!("sideslipd_input_values_unusable_total", "reason" => why).absolute(n);
            }
            if let Some(a) = axles {
                for (axle, c, share) in [
                    ("front", a.c_front_n_per_rad, a.front_share_sigma),
                    ("rear", a.c_rear_n_per_rad, a.rear_share_sigma),
                ] {
                    gauge!("sideslipd_axle_stiffness_n_per_rad", "axle" => axle).set(c);
                    gauge!("sideslipd_axle_stiffness_share_sigma", "axle" => axle).set(share);
                }
                gauge!("sideslipd_steering_offset_deg").set(a.delta_offset_rad.to_degrees());
                counter!("sideslipd_axle_updates_total").absolute(a.updates);
            }
            gauge!("sideslipd_up").set(1.0);
        });
    }
}

impl Drop for Metrics {
    fn drop(&mut self) {
        self.task.abort();
    }
}

#[cfg(test)]
mod tests {
    use std::io::{Read, Write};

    use super::*;
    use crate::can::CanId;

    fn scrape(addr: SocketAddr) -> String {
        let mut s = std::net::TcpStream::connect(addr).expect("connect");
        s.write_all(b"GET /metrics HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n")
            .unwrap();
        let mut body = String::new();
        s.read_to_string(&mut body).unwrap();
        body
    }

    #[tokio::test(flavor = "current_thread")]
    async fn the_endpoint_serves_the_counts_in_the_text_format() {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let addr: SocketAddr = ([127, 0, 0, 1], port).into();
        let m = Metrics::start(addr).expect("binds");
        let mut stats = RunStats::default();
        stats.frames.insert(CanId::standard(0x130).unwrap(), 1234);
        stats.estimates = 1234;
        stats.valid = 1200;
        stats.fusion_restarts = 3;
        stats.grip.sent = 617;
        stats.grip.last = Some(crate::estimator::grip::GripEstimate {
            mu: 0.85,
            mu_sigma: 0.04,
            utilisation: 0.5,
            valid: true,
            status: 0,
            fresh: true,
        });
        let inputs = InputCounts {
            crc_errors: 7,
            ..Default::default()
        };
        for us in [10.0, 20.0, 30.0] {
            m.latency(us);
        }
        let axles = Axles {
            c_front_n_per_rad: 131_000.0,
            c_rear_n_per_rad: 95_500.0,
            delta_offset_rad: 0.5f64.to_radians(),
            front_share_sigma: 0.08,
            rear_share_sigma: 0.12,
            updates: 42,
        };
        m.publish(&stats, &inputs, Some(&axles));
        let body = tokio::task::spawn_blocking(move || scrape(addr))
            .await
            .unwrap();
        assert!(body.starts_with("HTTP/1.1 200"), "{body}");
        for line in [
            "sideslipd_estimates_total 1234",
            "sideslipd_estimates_valid_total 1200",
            "sideslipd_fusion_restarts_total 3",
            "sideslipd_frames_received_total{id=\"0x130\"} 1234",
            "sideslipd_input_frames_dropped_total{reason=\"crc\"} 7",
            "sideslipd_latency_us_count 3",
            "sideslipd_grip_frames_sent_total 617",
            "sideslipd_grip_mu 0.85",
            "sideslipd_grip_mu_sigma 0.04",
            "sideslipd_grip_utilisation 0.5",
            "sideslipd_grip_valid 1",
            "sideslipd_axle_stiffness_n_per_rad{axle=\"front\"} 131000",
            "sideslipd_axle_stiffness_n_per_rad{axle=\"rear\"} 95500",
            "sideslipd_axle_stiffness_share_sigma{axle=\"rear\"} 0.12",
            "sideslipd_steering_offset_deg 0.5",
            "sideslipd_axle_updates_total 42",
        ] {
            assert!(body.contains(line), "no `{line}` in\n{body}");
        }
        // A second endpoint on the same port is refused with the address named.
        let e = Metrics::start(addr).err().expect("port taken");
        assert!(e.contains(&addr.to_string()), "{e}");
    }
}
