//! The sample assembler: decoded frames → the latest value of each quantity, with the
//! time it arrived, after the frame's length, counter and CRC are checked.
//!
//! Measurement-file rows (CSV exports) enter here too ([`Assembler::accept_values`]),
//! so the differentiators and features downstream are the same for both.
//!
//! A frame that fails its length or CRC check is dropped whole (its values are not
//! trusted); a counter that did not advance by one is flagged but its values are used
//! (a lost frame does not corrupt the next one). Flags accumulate until the next
//! estimate takes them, so every error shows in at least one output frame.

use crate::can::e2e::Protection;
use crate::can::{CanId, Database, Frame, FrameKind, Message};

use crate::signals::field::{BusField, FieldValue};
use crate::signals::map::{MapError, QUANTITIES, Quantity, SignalMap};

/// Counts of what the assembler saw, since it was made.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq)]
pub struct InputCounts {
    /// Frames of a mapped message that were used.
    pub accepted: u64,
    /// Frames of IDs the map does not use (or remote/error frames).
    pub ignored: u64,
    /// Mapped frames whose length differs from the DBC's: dropped.
    pub wrong_length: u64,
    /// Mapped frames with a wrong CRC: dropped.
    pub crc_errors: u64,
    /// Mapped frames whose counter did not advance by one.
    pub counter_errors: u64,
    /// Signal values that were NaN or infinite after scaling: dropped.
    pub not_finite: u64,
    /// Values whose source's quality signal said "not valid" (failure, initialising).
    pub source_invalid: u64,
    /// Values that were a raw "signal not available" value.
    pub not_available: u64,
}

/// Input-integrity flags raised since the last [`Assembler::take_flags`].
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq)]
pub struct InputFlags {
    /// A counter did not advance by one.
    pub counter_error: bool,
    /// A frame was dropped: wrong CRC, wrong length or a value that is not a number.
    pub integrity_error: bool,
}

/// What one frame did.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq)]
pub struct Accepted {
    /// Bit `q.index()` is set for every quantity the frame updated.
    pub updated: u16,
    /// The frame is the reference message (an estimate is due), even if it was dropped.
    pub reference: bool,
}

#[derive(Clone, Debug)]
struct Slot {
    id: CanId,
    message: Message,
    protection: Option<Protection>,
    last_counter: Option<u64>,
    fields: Vec<BusField>,
}

/// The latest value of each quantity, when it came, and how it is stored.
#[derive(Clone, Debug)]
struct Latest {
    values: [f64; QUANTITIES.len()],
    stamps: [Option<i64>; QUANTITIES.len()],
    timeouts_ns: [i64; QUANTITIES.len()],
    /// Time constant of each quantity's low-pass, s (0: none).
    lowpass_tau_s: [f64; QUANTITIES.len()],
}

impl Latest {
    /// The new sample `v` of `q` at `t_ns`, through its low-pass when it has one (which
    /// starts again from the sample after a gap longer than the timeout).
    fn store(&mut self, q: Quantity, t_ns: i64, v: f64) {
        let i = q.index();
        let tau = self.lowpass_tau_s[i];
        self.values[i] = match self.stamps[i] {
            Some(t0) if tau > 0.0 && t_ns - t0 <= self.timeouts_ns[i] => {
                let dt = (t_ns - t0).max(0) as f64 * 1e-9;
                self.values[i] + (1.0 - (-dt / tau).exp()) * (v - self.values[i])
            }
            _ => v,
        };
        self.stamps[i] = Some(t_ns);
    }
}

/// Latest values of every quantity.
#[derive(Clone, Debug)]
pub struct Assembler {
    slots: Vec<Slot>,
    reference: Option<CanId>,
    latest: Latest,
    counts: InputCounts,
    flags: InputFlags,
    /// Quantities whose latest frame said "invalid" or "not available": stale until a
    /// frame brings a valid value.
    invalid: u16,
}

impl Assembler {
    /// An assembler for `map` on `db`; every problem of the map is returned.
    pub fn new(map: &SignalMap, db: &Database) -> Result<Assembler, Vec<MapError>> {
        let problems = map.problems(db);
        if !problems.is_empty() {
            return Err(problems);
        }
        let mut slots: Vec<Slot> = Vec::new();
        let mut timeouts_ns = [0; QUANTITIES.len()];
        let mut lowpass_tau_s = [0.0; QUANTITIES.len()];
        for q in QUANTITIES {
            if let Some(src) = map.source(q) {
                timeouts_ns[q.index()] = (src.timeout_ms * 1e6).round() as i64;
                if let Some(hz) = src.lowpass_hz {
                    lowpass_tau_s[q.index()] = 1.0 / (2.0 * std::f64::consts::PI * hz);
                }
            }
        }
        let slot_of = |slots: &mut Vec<Slot>, message: &Message| -> usize {
            if let Some(i) = slots.iter().position(|s| s.id == message.id) {
                return i;
            }
            let spec = map.e2e.get(&message.name).expect("checked by problems()");
            slots.push(Slot {
                id: message.id,
                message: message.clone(),
                protection: Protection::from_spec(message, spec).expect("checked by problems()"),
                last_counter: None,
                fields: Vec::new(),
            });
            slots.len() - 1
        };
        for q in map.on_bus() {
            let (message, field) = map.field(q, db)?;
            let i = slot_of(&mut slots, message);
            slots[i].fields.push(field);
        }
        // The reference message may carry no mapped signal: still listen to it. A map
        // without one (measurement files only) has no reference ID.
        let reference = match &map.reference {
            Some(r) => {
                let m = db.message_by_name(r).expect("checked by problems()");
                slot_of(&mut slots, m);
                Some(m.id)
            }
            None => None,
        };
        Ok(Assembler {
            slots,
            reference,
            latest: Latest {
                values: [0.0; QUANTITIES.len()],
                stamps: [None; QUANTITIES.len()],
                timeouts_ns,
                lowpass_tau_s,
            },
            counts: InputCounts::default(),
            flags: InputFlags::default(),
            invalid: 0,
        })
    }

    /// Takes one row of a measurement file at `t_ns`: `values[q.index()]` is the SI
    /// value of `q` (None: no sample of `q` in this row). Every row is a reference
    /// instant.
    pub fn accept_values(
        &mut self,
        t_ns: i64,
        values: &[Option<f64>; QUANTITIES.len()],
    ) -> Accepted {
        let mut updated = 0u16;
        for q in QUANTITIES {
            match values[q.index()] {
                Some(v) if v.is_finite() => {
                    self.latest.store(q, t_ns, v);
                    updated |= q.bit();
                }
                Some(_) => {
                    self.counts.not_finite += 1;
                    self.flags.integrity_error = true;
                }
                None => {}
            }
        }
        self.counts.accepted += 1;
        Accepted {
            updated,
            reference: true,
        }
    }

    /// The IDs it listens to (for kernel-side filters).
    pub fn ids(&self) -> Vec<CanId> {
        self.slots.iter().map(|s| s.id).collect()
    }

    /// Takes one frame received at `t_ns`.
    pub fn accept(&mut self, t_ns: i64, frame: &Frame) -> Accepted {
        let Some(slot) = self.slots.iter_mut().find(|s| s.id == frame.id()) else {
            self.counts.ignored += 1;
            return Accepted::default();
        };
        let reference = Some(slot.id) == self.reference;
        if frame.kind() != FrameKind::Data {
            self.counts.ignored += 1;
            return Accepted::default();
        }
        let data = frame.data();
        if data.len() != slot.message.size {
            self.counts.wrong_length += 1;
            self.flags.integrity_error = true;
            return Accepted {
                updated: 0,
                reference,
            };
        }
        if let Some(p) = &slot.protection {
            let check = p.check(&slot.message, data, &mut slot.last_counter);
            if check.crc_error {
                self.counts.crc_errors += 1;
                self.flags.integrity_error = true;
                // The counter of a corrupt frame is not trusted either.
                slot.last_counter = None;
                return Accepted {
                    updated: 0,
                    reference,
                };
            }
            if check.counter_error {
                self.counts.counter_errors += 1;
                self.flags.counter_error = true;
            }
        }
        self.counts.accepted += 1;
        let mut updated = 0u16;
        for field in &slot.fields {
            let q = field.quantity;
            match field.read(&slot.message, data) {
                FieldValue::Value(v) => {
                    self.latest.store(q, t_ns, v);
                    self.invalid &= !q.bit();
                    updated |= q.bit();
                }
                FieldValue::Invalid => {
                    self.counts.source_invalid += 1;
                    self.invalid |= q.bit();
                }
                FieldValue::NotAvailable => {
                    self.counts.not_available += 1;
                    self.invalid |= q.bit();
                }
                FieldValue::NotFinite => {
                    self.counts.not_finite += 1;
                    self.flags.integrity_error = true;
                }
                // A multiplexed signal is data only on the pages that select it.
                FieldValue::Absent => {}
            }
        }
        Accepted { updated, reference }
    }

    /// The latest value of `q` (0 before the first frame).
    #[inline]
    pub fn value(&self, q: Quantity) -> f64 {
        self.latest.values[q.index()]
    }

    /// All latest values, by quantity index.
    pub fn values(&self) -> &[f64; QUANTITIES.len()] {
        &self.latest.values
    }

    /// When `q` last arrived, ns (None: never).
    pub fn stamp(&self, q: Quantity) -> Option<i64> {
        self.latest.stamps[q.index()]
    }

    /// Bit `q.index()` set for each quantity not received within its timeout of `t_ns`
    /// (either way: a clock that stepped back makes fresh values look "future").
    /// A quantity whose source said "invalid" or "not available" in its latest frame is
    /// stale too (see [`Assembler::invalid`]).
    pub fn stale(&self, t_ns: i64) -> u16 {
        let mut mask = self.invalid;
        for q in QUANTITIES {
            let i = q.index();
            let fresh = self.latest.stamps[i]
                .is_some_and(|s| (t_ns - s).unsigned_abs() <= self.latest.timeouts_ns[i] as u64);
            if !fresh {
                mask |= 1 << i;
            }
        }
        mask
    }

    /// Bit `q.index()` set for each quantity whose source's latest frame said its
    /// value is invalid or not available.
    pub fn invalid(&self) -> u16 {
        self.invalid
    }

    /// The counts so far.
    pub fn counts(&self) -> InputCounts {
        self.counts
    }

    /// The flags raised since the last call, clearing them.
    pub fn take_flags(&mut self) -> InputFlags {
        std::mem::take(&mut self.flags)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::assets::SIDESLIP_DBC;

    fn setup() -> (Database, Assembler) {
        let db = Database::parse(SIDESLIP_DBC, "sideslip.dbc").unwrap();
        let a = Assembler::new(&SignalMap::sideslip_dbc(16.0), &db).unwrap();
        (db, a)
    }

    fn imu(db: &Database, yaw_dps: f64, counter: u64) -> Frame {
        let m = db.message_by_name("IMU").unwrap();
        let mut data = m.zeroed();
        m.signal("YAW_RATE")
            .unwrap()
            .encode(&mut data, yaw_dps)
            .unwrap();
        m.signal("AY").unwrap().encode(&mut data, 2.5).unwrap();
        let p = Protection::find(m, "COUNTER", "CRC").unwrap();
        p.seal(m, &mut data, counter);
        Frame::new(m.id, &data).unwrap()
    }

    #[test]
    fn values_in_si_units_with_counter_crc_and_length_checks() {
        let (db, mut a) = setup();
        let r = a.accept(1_000, &imu(&db, 10.0, 0));
        assert!(r.reference);
        assert_ne!(r.updated & (1 << Quantity::YawRate.index()), 0);
        assert!((a.value(Quantity::YawRate) - 10f64.to_radians()).abs() < 1e-4);
        assert_eq!(a.value(Quantity::Ay), 2.5);
        assert_eq!(a.take_flags(), InputFlags::default());
        // Skipped counter: flagged, values used.
        a.accept(2_000, &imu(&db, 20.0, 2));
        assert!((a.value(Quantity::YawRate) - 20f64.to_radians()).abs() < 1e-4);
        let f = a.take_flags();
        assert!(f.counter_error && !f.integrity_error);
        // Corrupt CRC: dropped, flagged.
        let mut bad = imu(&db, 30.0, 3).data().to_vec();
        bad[7] ^= 0x55;
        let r = a.accept(3_000, &Frame::new(CanId::Standard(0x130), &bad).unwrap());
        assert!(r.reference && r.updated == 0);
        assert!((a.value(Quantity::YawRate) - 20f64.to_radians()).abs() < 1e-4);
        assert!(a.take_flags().integrity_error);
        // Wrong length: dropped, flagged; unknown ID: ignored.
        a.accept(4_000, &Frame::new(CanId::Standard(0x130), &[0; 5]).unwrap());
        a.accept(4_000, &Frame::new(CanId::Standard(0x7FF), &[0; 8]).unwrap());
        let c = a.counts();
        assert_eq!(
            (
                c.accepted,
                c.counter_errors,
                c.crc_errors,
                c.wrong_length,
                c.ignored
            ),
            (2, 1, 1, 1, 1)
        );
        assert_eq!(a.stamp(Quantity::YawRate), Some(2_000));
    }

    #[test]
    fn staleness_follows_the_timeouts() {
        let (db, mut a) = setup();
        assert_eq!(
            a.stale(0),
            (1 << QUANTITIES.len()) - 1,
            "nothing received yet"
        );
        a.accept(1_000_000_000, &imu(&db, 1.0, 0));
        let imu_bits = (1 << Quantity::Ax.index())
            | (1 << Quantity::Ay.index())
            | (1 << Quantity::YawRate.index());
        assert_eq!(a.stale(1_040_000_000) & imu_bits, 0);
        assert_eq!(a.stale(1_060_000_000) & imu_bits, imu_bits);
        assert_eq!(
            a.stale(1_000_000_000 - 3_600_000_000_000) & imu_bits,
            imu_bits
        );
    }

    /// `lowpass_hz` filters every sample of its quantity, and starts again from the raw
    /// sample after a gap longer than the timeout; the others stay raw.
    #[test]
    fn a_lowpass_filters_its_quantity_and_restarts_after_a_gap() {
        let db = Database::parse(SIDESLIP_DBC, "sideslip.dbc").unwrap();
        let mut map = SignalMap::sideslip_dbc(16.0);
        map.yaw_rate.as_mut().unwrap().lowpass_hz = Some(2.0);
        let mut a = Assembler::new(&map, &db).unwrap();
        let yaw = |a: &Assembler| a.value(Quantity::YawRate).to_degrees();
        a.accept(0, &imu(&db, 0.0, 0));
        a.accept(10_000_000, &imu(&db, 10.0, 1));
        // One 10 ms step of a 2 Hz first-order low-pass: 1 − exp(−0.01·2π·2) of the step.
        let k = 1.0 - (-0.01 * 2.0 * std::f64::consts::PI * 2.0f64).exp();
        assert!((yaw(&a) - 10.0 * k).abs() < 0.01, "{}", yaw(&a));
        for i in 2..100 {
            a.accept(i * 10_000_000, &imu(&db, 10.0, i as u64));
        }
        assert!((yaw(&a) - 10.0).abs() < 0.01, "{}", yaw(&a));
        // 100 ms later (beyond the 50 ms timeout): the raw sample again.
        a.accept(1_090_000_000, &imu(&db, -5.0, 100));
        assert!((yaw(&a) + 5.0).abs() < 0.01, "{}", yaw(&a));
        let mut bad = SignalMap::sideslip_dbc(16.0);
        bad.ay.as_mut().unwrap().lowpass_hz = Some(0.0);
        let e = Assembler::new(&bad, &db).unwrap_err();
        assert!(
            e.iter().any(|e| e
                .to_string()
                .contains("lowpass_hz must be a positive frequency")),
            "{e:?}"
        );
    }

    /// A car with one multiplexed IMU message (page 0: yaw rate, page 1: ay), its own
    /// 8-bit checksum, and a vehicle-speed signal.
    const MUX_DBC: &str = "VERSION \"\"\nBS_:\nBU_: A\n\
BO_ 100 IMU: 8 A\n SG_ PAGE M : 0|8@1+ (1,0) [0|1] \"\" A\n SG_ YAW m0 : 8|16@1- (0.01,0) [0|0] \"deg/s\" A\n SG_ LAT m1 : 8|16@1- (0.001,0) [0|0] \"m/s2\" A\n SG_ CHK : 56|8@1+ (1,0) [0|255] \"\" A\n\
BO_ 101 SPEED: 8 A\n SG_ VEH : 0|16@1+ (0.01,0) [0|0] \"km/h\" A\n SG_ CHK4 : 60|4@1+ (1,0) [0|15] \"\" A\n SG_ ALIVE : 56|4@1+ (1,0) [0|15] \"\" A\n";

    fn mux_map() -> SignalMap {
        let src = crate::signals::map::SignalSource::new;
        let none = crate::signals::map::E2eSpec::none();
        SignalMap {
            reference: Some("IMU".into()),
            steering_ratio: 1.0,
            vx_wheels: vec![],
            time_column: None,
            e2e: [
                ("IMU".to_string(), none.clone()),
                ("SPEED".to_string(), none),
            ]
            .into_iter()
            .collect(),
            vx: Some(src("SPEED.VEH", 1.0 / 3.6)),
            wheel_fl: None,
            wheel_fr: None,
            wheel_rl: None,
            wheel_rr: None,
            ax: None,
            ay: Some(src("IMU.LAT", 1.0)),
            yaw_rate: Some(src("IMU.YAW", 1.0_f64.to_radians())),
            steering_wheel: None,
            torque_rl: None,
            torque_rr: None,
            beta_reference: None,
        }
    }

    #[test]
    fn multiplexed_signals_count_only_on_their_page_and_e2e_none_accepts_a_foreign_checksum() {
        let db = Database::parse(MUX_DBC, "mux.dbc").unwrap();
        let mut a = Assembler::new(&mux_map(), &db).unwrap();
        let m = db.message_by_name("IMU").unwrap();
        let page = |p: f64, v: f64, sig: &str| {
            let mut d = m.zeroed();
            m.signal("PAGE").unwrap().encode(&mut d, p).unwrap();
            m.signal(sig).unwrap().encode(&mut d, v).unwrap();
            d[7] = 0xA5; // the car's own checksum: not ours to check (profile none)
            Frame::new(m.id, &d).unwrap()
        };
        let r = a.accept(1_000, &page(0.0, 12.5, "YAW"));
        assert!(r.reference);
        // Page 0 carries the yaw rate only: the same bits read as LAT are not data.
        assert_eq!(r.updated, Quantity::YawRate.bit());
        assert!((a.value(Quantity::YawRate) - 12.5f64.to_radians()).abs() < 1e-9);
        assert_eq!(a.stamp(Quantity::Ay), None);
        let r = a.accept(2_000, &page(1.0, 3.25, "LAT"));
        assert_eq!(r.updated, Quantity::Ay.bit());
        assert!((a.value(Quantity::Ay) - 3.25).abs() < 1e-9);
        assert!((a.value(Quantity::YawRate) - 12.5f64.to_radians()).abs() < 1e-9);
        assert_eq!(a.counts().crc_errors, 0);
        assert_eq!(a.take_flags(), InputFlags::default());
        // The vehicle-speed signal feeds vx.
        let s = db.message_by_name("SPEED").unwrap();
        let mut d = s.zeroed();
        s.signal("VEH").unwrap().encode(&mut d, 90.0).unwrap();
        a.accept(3_000, &Frame::new(s.id, &d).unwrap());
        assert!((a.value(Quantity::Vx) - 25.0).abs() < 1e-9);
    }

    #[test]
    fn e2e_is_explicit_per_message_and_a_checksum_that_is_not_a_byte_is_a_config_error() {
        let db = Database::parse(MUX_DBC, "mux.dbc").unwrap();
        let mut map = mux_map();
        map.e2e.remove("SPEED");
        let p: Vec<String> = map.problems(&db).iter().map(|e| e.to_string()).collect();
        assert!(
            p.iter()
                .any(|e| e
                    .starts_with("e2e: message SPEED carries a mapped signal but has no entry")),
            "{p:?}"
        );
        use crate::signals::map::{E2eProfile, E2eSpec};
        map.e2e
            .insert("SPEED".into(), E2eSpec::crc8("ALIVE", "CHK4"));
        let p: Vec<String> = map.problems(&db).iter().map(|e| e.to_string()).collect();
        assert_eq!(
            p,
            vec!["e2e.SPEED: message SPEED: CRC signal CHK4 must be 8 bits on a byte boundary"]
        );
        map.e2e.get_mut("SPEED").unwrap().profile = E2eProfile::None;
        let p: Vec<String> = map.problems(&db).iter().map(|e| e.to_string()).collect();
        assert!(
            p[0].contains("profile \"none\" takes no counter or crc"),
            "{p:?}"
        );
        // Our CRC-8 on a message that has it: a wrong CRC drops the frame.
        let shipped = SignalMap::sideslip_dbc(16.0);
        let (sdb, mut a) = setup();
        assert_eq!(shipped.problems(&sdb), vec![]);
        let mut bad = imu(&sdb, 1.0, 0).data().to_vec();
        bad[7] ^= 1;
        a.accept(1, &Frame::new(CanId::Standard(0x130), &bad).unwrap());
        assert_eq!(a.counts().crc_errors, 1);
    }

    /// A car-like message: a sign-magnitude yaw rate, a coarse/fine steering angle, a
    /// quality nibble and a not-available value from the value table.
    fn car() -> (Database, Assembler) {
        let dbc = "VERSION \"\"\nBS_:\nBU_: A\nBO_ 16 ESC: 8 A\n SG_ YAW : 0|14@1+ (0.01,0) [0|0] \"deg/s\" A\n SG_ YAW_SIGN : 14|1@1+ (1,0) [0|1] \"\" A\n SG_ YAW_STA : 16|4@1+ (1,0) [0|15] \"\" A\n SG_ ANGLE : 24|12@1- (1.5,0) [0|0] \"deg\" A\n SG_ FRACTION : 36|4@1- (0.1,0) [0|0] \"deg\" A\n SG_ CNT : 40|4@1+ (1,0) [0|15] \"\" A\nVAL_ 16 YAW 16382 \"Init\" 16383 \"Fehler\" ;\n";
        let db = Database::parse(dbc, "car.dbc").unwrap();
        let text = r#"
            reference = "ESC"
            steering_ratio = 1.0
            yaw_rate = { signal = "ESC.YAW", sign = "ESC.YAW_SIGN", factor = 0.017453292519943295, quality = { signal = "ESC.YAW_STA", valid = [0, 4] }, not_available = ["Init", 16383] }
            steering_wheel = { signal = "ESC.ANGLE", plus = "ESC.FRACTION", factor = 0.017453292519943295 }
            [e2e]
            ESC = { profile = "counter", counter = "CNT" }
        "#;
        let map: SignalMap = toml::from_str(text).unwrap();
        let a = Assembler::new(&map, &db).unwrap();
        (db, a)
    }

    fn esc(
        db: &Database,
        yaw_raw: u64,
        negative: bool,
        status: u64,
        angle: (i64, i64),
        cnt: u64,
    ) -> Frame {
        let m = db.message_by_name("ESC").unwrap();
        let mut d = m.zeroed();
        let raw = |n: &str, v: u64, d: &mut Vec<u8>| {
            m.signal(n).unwrap().layout.insert(d, v).unwrap();
        };
        raw("YAW", yaw_raw, &mut d);
        raw("YAW_SIGN", u64::from(negative), &mut d);
        raw("YAW_STA", status, &mut d);
        raw("ANGLE", angle.0 as u64 & 0xFFF, &mut d);
        raw("FRACTION", angle.1 as u64 & 0xF, &mut d);
        raw("CNT", cnt, &mut d);
        Frame::new(m.id, &d).unwrap()
    }

    #[test]
    fn sign_magnitude_fine_parts_quality_and_not_available_values() {
        let (db, mut a) = car();
        let (yaw, sw) = (Quantity::YawRate, Quantity::SteeringWheel);
        // -12.34 deg/s as magnitude 1234 with the sign bit; -7.5 + -0.3 deg.
        a.accept(0, &esc(&db, 1234, true, 0, (-5, -3), 0));
        assert!((a.value(yaw) - (-12.34f64).to_radians()).abs() < 1e-12);
        assert!((a.value(sw) - (-7.8f64).to_radians()).abs() < 1e-12);
        assert_eq!(a.stale(0), a.stale(0) & !(yaw.bit() | sw.bit()));
        // Status 4 is listed as valid; 1 (failure) and 2 (initialising) are not.
        a.accept(1, &esc(&db, 500, false, 4, (2, 1), 1));
        assert!((a.value(yaw) - 5f64.to_radians()).abs() < 1e-12);
        for (k, status) in [(2u64, 1u64), (3, 2)] {
            let r = a.accept(k as i64, &esc(&db, 900, false, status, (2, 1), k));
            assert_eq!(r.updated & yaw.bit(), 0, "status {status}: not a value");
            assert_ne!(r.updated & sw.bit(), 0, "the steering angle is still good");
            assert!((a.value(yaw) - 5f64.to_radians()).abs() < 1e-12, "kept");
            // Stale at once, however fresh its last value.
            assert_ne!(a.stale(k as i64) & yaw.bit(), 0);
            assert_ne!(a.invalid() & yaw.bit(), 0);
        }
        assert_eq!(a.counts().source_invalid, 2);
        // A valid frame clears it.
        a.accept(4, &esc(&db, 900, false, 0, (2, 1), 4));
        assert_eq!(a.invalid(), 0);
        assert_eq!(a.stale(4) & yaw.bit(), 0);
        // "Init" (by its label) and 16383 (by number) are not numbers.
        for (k, raw) in [(5u64, 16382u64), (6, 16383)] {
            let r = a.accept(k as i64, &esc(&db, raw, false, 0, (2, 1), k));
            assert_eq!(r.updated & yaw.bit(), 0);
            assert_ne!(a.stale(k as i64) & yaw.bit(), 0);
        }
        assert_eq!(a.counts().not_available, 2);
        assert_eq!(
            a.take_flags(),
            InputFlags::default(),
            "not an integrity error"
        );
        // The counter-only profile: a skipped counter is flagged, there is no CRC.
        a.accept(7, &esc(&db, 1, false, 0, (0, 0), 9));
        assert!(a.take_flags().counter_error);
        assert_eq!(a.counts().crc_errors, 0);
    }

    #[test]
    fn a_sign_signal_must_be_one_bit_and_in_the_values_message() {
        let (db, _) = car();
        let mut map: SignalMap = toml::from_str(
            r#"
            reference = "ESC"
            steering_ratio = 1.0
            yaw_rate = { signal = "ESC.YAW", sign = "ESC.YAW_STA", quality = { signal = "ESC.YAW_STA", valid = [] }, not_available = ["Off"] }
            [e2e]
            ESC = { profile = "counter" }
        "#,
        )
        .unwrap();
        let p: Vec<String> = map.problems(&db).iter().map(|e| e.to_string()).collect();
        assert_eq!(
            p,
            vec![
                "yaw_rate.sign: a sign signal must be one bit; YAW_STA is 4 bits",
                "yaw_rate.quality.valid: lists no valid value: every frame would be invalid",
                "yaw_rate.not_available: ESC.YAW has no value labelled \"Off\" in the DBC's value table (its labels: 16382 \"Init\", 16383 \"Fehler\")",
                "e2e.ESC: message ESC: profile \"counter\" needs counter = \"SIGNAL\"",
            ]
        );
        map.yaw_rate.as_mut().unwrap().sign = None;
        map.yaw_rate.as_mut().unwrap().column = Some("yaw".into());
        map.yaw_rate.as_mut().unwrap().signal = None;
        let p: Vec<String> = map.problems(&db).iter().map(|e| e.to_string()).collect();
        assert!(
            p.iter().any(|e| e.starts_with(
                "yaw_rate: sign, plus, quality and not_available describe a bus signal"
            )),
            "{p:?}"
        );
    }
}
