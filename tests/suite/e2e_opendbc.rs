//! The OEM end-to-end profiles checked against opendbc 0.3.1, the open reference for
//! production cars' checksums: frames packed by opendbc's own `CANPacker` with random
//! signal values (every message opendbc computes a checksum for, in the DBCs of the
//! cars we ship profiles for and of Honda and VW MQB), and frames captured from real
//! cars in opendbc's `test_checksums.py`. Needs what tests/setup.sh installs; without it
//! these tests fail, they do not skip.

use std::collections::HashMap;

use crate::util::{installed, opendbc};

use sideslip::can::e2e::{E2eProfile, E2eSpec, Protection};
use sideslip::can::{Database, Message};

fn python(args: &[&str]) -> String {
    let out = crate::util::python3()
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/opendbc/e2e.py"))
        .args(args)
        .env("PYTHONPATH", opendbc())
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "e2e.py {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// docs/GUIDE.md's counts of the messages opendbc checksums: Hyundai CAN FD, VW MEB, VW
/// MQB with data IDs, Toyota, Honda.
fn guide_counts() -> Vec<usize> {
    crate::util::quoted(
        "docs/GUIDE.md",
        "every message opendbc computes a checksum for: {} Hyundai CAN FD, {} VW MEB and {} VW MQB messages that have data IDs, {} Toyota, {} Honda",
    )
    .into_iter()
    .map(|v| v as usize)
    .collect()
}

fn database(name: &str) -> Database {
    let path = installed(name);
    Database::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn hex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

fn vw_data_ids() -> HashMap<u32, Vec<u8>> {
    let v: serde_json::Value = serde_json::from_str(&python(&["vw-data-ids"])).unwrap();
    v.as_object()
        .unwrap()
        .iter()
        .map(|(k, ids)| {
            let ids = ids
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_u64().unwrap() as u8)
                .collect();
            (k.parse().unwrap(), ids)
        })
        .collect()
}

fn spec(profile: E2eProfile, m: &Message, data_ids: Option<Vec<u8>>) -> E2eSpec {
    E2eSpec {
        profile,
        counter: m.signal("COUNTER").map(|_| "COUNTER".to_string()),
        crc: Some("CHECKSUM".into()),
        data_ids,
    }
}

/// Every frame opendbc packs for `dbc` checks out under `profile`, our seal writes the
/// same bytes, and a flipped bit outside the checksum is caught. Returns the numbers
/// of messages and frames checked.
fn agrees_with_cans_packer(dbc: &str, profile: E2eProfile) -> (usize, usize) {
    let db = database(dbc);
    let ids = vw_data_ids();
    let mut messages: HashMap<String, Protection> = HashMap::new();
    let mut frames = 0;
    for line in python(&["pack", dbc, "*", "20", "7"]).lines() {
        let mut it = line.split(' ');
        let (name, addr, data) = (it.next().unwrap(), it.next().unwrap(), it.next().unwrap());
        let m = db.message_by_name(name).unwrap();
        assert_eq!(format!("{:X}", m.id.raw()), addr, "{dbc} {name}");
        let data = hex(data);
        let p = match messages.get(name) {
            Some(p) => *p,
            None => {
                let data_ids = match profile {
                    E2eProfile::VwMqbMeb => match ids.get(&m.id.raw()) {
                        Some(ids) => Some(ids.clone()),
                        // opendbc applies no data ID to a message it has none for.
                        None => continue,
                    },
                    _ => None,
                };
                let p = Protection::from_spec(m, &spec(profile, m, data_ids))
                    .unwrap_or_else(|e| panic!("{dbc} {name}: {e}"))
                    .unwrap();
                messages.insert(name.to_owned(), p);
                p
            }
        };
        let mut last = None;
        assert!(
            !p.check(m, &data, &mut last).crc_error,
            "{dbc} {name}: opendbc's {data:02X?} fails our {}",
            profile.name()
        );
        let mut ours = data.clone();
        let ci = m.signal_index("CHECKSUM").unwrap();
        m.signals[ci].layout.insert(&mut ours, 0);
        let counter = p
            .counter
            .map_or(0, |c| m.signals[c].layout.extract(&data).unwrap());
        p.seal(m, &mut ours, counter);
        assert_eq!(ours, data, "{dbc} {name}: our seal");
        // A flipped bit outside the checksum is caught.
        let mut probe = vec![0u8; data.len()];
        m.signals[ci].layout.insert(&mut probe, u64::MAX);
        let bit = (frames * 7919) % (data.len() * 8);
        if probe[bit / 8] & (1 << (bit % 8)) == 0 {
            let mut bad = data.clone();
            bad[bit / 8] ^= 1 << (bit % 8);
            assert!(
                p.check(m, &bad, &mut None).crc_error,
                "{dbc} {name}: bit {bit} flipped"
            );
        }
        frames += 1;
    }
    (messages.len(), frames)
}

#[test]
fn hyundai_canfd_crc16_agrees_with_opendbcs_packer() {
    require!(Opendbc, OpendbcPython);
    let (m, f) = agrees_with_cans_packer("hyundai_canfd_generated", E2eProfile::HyundaiCanfdCrc16);
    println!("hyundai_canfd_generated: {m} messages, {f} frames");
    assert_eq!(
        (m, f),
        (guide_counts()[0], guide_counts()[0] * 20),
        "docs/GUIDE.md's count"
    );
}

#[test]
fn vw_meb_and_mqb_agree_with_opendbcs_packer() {
    require!(Opendbc, OpendbcPython);
    let (m, f) = agrees_with_cans_packer("vw_meb", E2eProfile::VwMqbMeb);
    println!("vw_meb: {m} messages, {f} frames");
    assert_eq!(
        (m, f),
        (guide_counts()[1], guide_counts()[1] * 20),
        "docs/GUIDE.md's count"
    );
    let (m, f) = agrees_with_cans_packer("vw_mqb", E2eProfile::VwMqbMeb);
    println!("vw_mqb: {m} messages, {f} frames");
    assert_eq!(
        (m, f),
        (guide_counts()[2], guide_counts()[2] * 20),
        "docs/GUIDE.md's count"
    );
}

#[test]
fn toyota_agrees_with_opendbcs_packer() {
    require!(Opendbc, OpendbcPython);
    let (m, f) = agrees_with_cans_packer("toyota_nodsu_pt_generated", E2eProfile::Toyota);
    println!("toyota_nodsu_pt_generated: {m} messages, {f} frames");
    assert_eq!(
        (m, f),
        (guide_counts()[3], guide_counts()[3] * 20),
        "docs/GUIDE.md's count"
    );
}

#[test]
fn honda_agrees_with_opendbcs_packer() {
    require!(Opendbc, OpendbcPython);
    let (m, f) = agrees_with_cans_packer(
        "honda_civic_hatchback_ex_2017_can_generated",
        E2eProfile::Honda,
    );
    println!("honda_civic_hatchback_ex_2017_can_generated: {m} messages, {f} frames");
    assert_eq!(
        (m, f),
        (guide_counts()[4], guide_counts()[4] * 20),
        "docs/GUIDE.md's count"
    );
}

#[test]
fn frames_captured_from_real_cars_check_out() {
    require!(Opendbc, OpendbcPython);
    let v: serde_json::Value = serde_json::from_str(&python(&["captures"])).unwrap();
    let ids = vw_data_ids();
    // VW MQB: 16 frames (every counter value) per message, captured on cars.
    let db = database("vw_mqb");
    let mut n = 0;
    for c in v["vw_mqb"].as_array().unwrap() {
        let name = c["message"].as_str().unwrap();
        let m = db.message_by_name(name).unwrap();
        assert_eq!(u64::from(m.id.raw()), c["address"].as_u64().unwrap());
        let s = E2eSpec {
            profile: E2eProfile::VwMqbMeb,
            counter: Some(c["counter"].as_str().unwrap().into()),
            crc: Some("CHECKSUM".into()),
            data_ids: Some(ids[&m.id.raw()].clone()),
        };
        let p = Protection::from_spec(m, &s)
            .unwrap_or_else(|e| panic!("{name}: {e}"))
            .unwrap();
        let mut last = None;
        for f in c["frames"].as_array().unwrap() {
            let data = hex(f.as_str().unwrap());
            let check = p.check(m, &data, &mut last);
            assert!(!check.crc_error, "{name}: captured {data:02X?}");
            assert!(!check.counter_error, "{name}: captured {data:02X?}");
            n += 1;
        }
    }
    // 23 messages of 16 frames in opendbc 0.3.1's test_checksums.py.
    assert_eq!(n, 23 * 16, "the VW MQB captures");
    // Honda: the checksums opendbc's test knows the car sends, standard and extended IDs.
    let h = &v["honda"];
    let db = database(h["dbc"].as_str().unwrap());
    let want = |k: &str| -> Vec<u64> {
        h[k].as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_u64().unwrap())
            .collect()
    };
    let (std_, ext) = (want("checksum_std"), want("checksum_ext"));
    let mut got = (Vec::new(), Vec::new());
    for f in h["frames"].as_array().unwrap() {
        let m = db.message_by_name(f["message"].as_str().unwrap()).unwrap();
        let p = Protection::from_spec(m, &spec(E2eProfile::Honda, m, None))
            .unwrap()
            .unwrap();
        let data = hex(f["data"].as_str().unwrap());
        let sum = p.expected(m, &data).unwrap();
        if m.id.is_extended() {
            got.1.push(sum);
        } else {
            got.0.push(sum);
        }
    }
    assert_eq!(got.0, std_, "Honda LKAS_HUD (standard ID)");
    assert_eq!(got.1, ext, "Honda LKAS_HUD_A (extended ID)");
}
