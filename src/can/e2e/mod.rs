//! End-to-end protection of a frame: a rolling counter and a checksum, as production
//! ECUs put on safety-relevant frames, and the per-message profile a car's signal map
//! states (`[signals.e2e]`).
//!
//! Profiles: `none`; `counter` (a rolling counter of any width, no checksum);
//! `crc8-sae-j1850` (ours, dbc/sideslip.dbc: CRC-8/SAE-J1850, polynomial 0x1D, initial
//! value 0xFF, no reflection, final XOR 0xFF, check value 0x4B, over every payload byte
//! except the CRC byte, which must be one whole byte); and the OEM checksums opendbc
//! implements (`checksums.rs`): `hyundai-canfd-crc16`, `vw-mqb-meb`, `toyota`, `honda`.
//! Each OEM checksum sits where its algorithm expects it, which is checked when the
//! profile is loaded, so a misplaced one is a config error rather than every frame lost.

mod checksums;

use serde::{Deserialize, Serialize};

pub use self::checksums::{Algorithm, CRC8};
use super::bits::BitLayout;
use super::dbc::Message;

/// End-to-end protection of one message.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct E2eSpec {
    /// Which protection.
    pub profile: E2eProfile,
    /// Rolling counter signal.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub counter: Option<String>,
    /// Checksum (CRC) signal.
    #[serde(default, alias = "checksum", skip_serializing_if = "Option::is_none")]
    pub crc: Option<String>,
    /// `vw-mqb-meb` only: the message's data ID per counter value (16 values, or one
    /// used for every counter value).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub data_ids: Option<Vec<u8>>,
}

impl E2eSpec {
    /// Profile `none`.
    pub fn none() -> E2eSpec {
        E2eSpec {
            profile: E2eProfile::None,
            counter: None,
            crc: None,
            data_ids: None,
        }
    }

    /// Profile `crc8-sae-j1850` with these signals.
    pub fn crc8(counter: &str, crc: &str) -> E2eSpec {
        E2eSpec {
            profile: E2eProfile::Crc8SaeJ1850,
            counter: Some(counter.into()),
            crc: Some(crc.into()),
            data_ids: None,
        }
    }
}

/// The protection profiles.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum E2eProfile {
    /// Not checked.
    None,
    /// A rolling counter only.
    Counter,
    /// CRC-8/SAE-J1850 over the payload and a rolling counter.
    Crc8SaeJ1850,
    /// Hyundai/Kia CAN FD CRC-16 (16 bits in bytes 0-1), counter optional.
    HyundaiCanfdCrc16,
    /// Volkswagen MQB/MEB CRC-8 (byte 0) with the message's data IDs, chosen by the
    /// 4-bit counter in the low half of byte 1.
    VwMqbMeb,
    /// Toyota's additive checksum (the last byte), counter optional.
    Toyota,
    /// Honda's nibble checksum (low 4 bits of the last byte), counter optional.
    Honda,
}

impl E2eProfile {
    /// The name in car profiles.
    pub fn name(self) -> &'static str {
        match self {
            E2eProfile::None => "none",
            E2eProfile::Counter => "counter",
            E2eProfile::Crc8SaeJ1850 => "crc8-sae-j1850",
            E2eProfile::HyundaiCanfdCrc16 => "hyundai-canfd-crc16",
            E2eProfile::VwMqbMeb => "vw-mqb-meb",
            E2eProfile::Toyota => "toyota",
            E2eProfile::Honda => "honda",
        }
    }
}

/// Where a message keeps its counter and checksum, and how the checksum is computed.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub struct Protection {
    /// Signal index of the rolling counter.
    pub counter: Option<usize>,
    /// Signal index of the checksum and its algorithm.
    pub checksum: Option<(usize, Algorithm)>,
    /// Counter mask (2^bits − 1; all ones for a 64-bit counter, whose modulus 2^64
    /// does not fit a u64).
    mask: u64,
}

/// A message whose counter/CRC signals are missing or unusable.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ProtectionError {
    /// A named signal is not in the message.
    #[error("message {message} has no signal {signal}")]
    Missing {
        /// Message name.
        message: String,
        /// Signal name.
        signal: String,
    },
    /// The CRC signal is not one whole byte.
    #[error("message {message}: CRC signal {signal} must be 8 bits on a byte boundary")]
    CrcNotByte {
        /// Message name.
        message: String,
        /// Signal name.
        signal: String,
    },
    /// The e2e entry of the signal map is incomplete, contradictory, or its signals are
    /// not where the profile's algorithm puts them.
    #[error("message {message}: {problem}")]
    Spec {
        /// Message name.
        message: String,
        /// What is wrong.
        problem: String,
    },
}

/// Result of checking a received frame.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Default)]
pub struct Check {
    /// The CRC does not match the payload.
    pub crc_error: bool,
    /// The counter did not advance by exactly one since the previous frame.
    pub counter_error: bool,
}

/// The bytes a field covers, as a mask over a zero payload of `len` bytes.
fn footprint(layout: BitLayout, len: usize) -> Vec<u8> {
    let mut probe = vec![0u8; len.max(layout.bytes_needed())];
    layout.insert(&mut probe, u64::MAX);
    probe
}

/// Checks one message's e2e entry against its profile; errors name the message.
struct SpecCheck<'a> {
    message: &'a Message,
    /// The profile's name.
    name: &'static str,
}

impl SpecCheck<'_> {
    fn problem(&self, p: String) -> ProtectionError {
        ProtectionError::Spec {
            message: self.message.name.clone(),
            problem: p,
        }
    }

    fn needs(&self, what: &str) -> ProtectionError {
        self.problem(format!("profile \"{}\" needs {what}", self.name))
    }

    /// Index of a named signal.
    fn find(&self, s: &str) -> Result<usize, ProtectionError> {
        self.message
            .signal_index(s)
            .ok_or_else(|| ProtectionError::Missing {
                message: self.message.name.clone(),
                signal: s.to_owned(),
            })
    }

    /// The checksum field must cover exactly these bits (by byte, over the payload).
    fn at(&self, ki: usize, expected: &[(usize, u8)], where_: &str) -> Result<(), ProtectionError> {
        let message = self.message;
        let got = footprint(message.signals[ki].layout, message.size);
        let mut want = vec![0u8; got.len()];
        for &(i, m) in expected {
            if let Some(b) = want.get_mut(i) {
                *b = m;
            }
        }
        if got == want && expected.iter().all(|(i, _)| *i < message.size) {
            Ok(())
        } else {
            Err(self.problem(format!(
                "profile \"{}\": checksum signal {} must be {where_}",
                self.name, message.signals[ki].name
            )))
        }
    }

    /// The checksum signal and algorithm of a profile other than `none` (checked by
    /// the caller), its signals where the algorithm expects them.
    fn checksum(
        &self,
        spec: &E2eSpec,
        counter: Option<usize>,
        crc: Option<usize>,
    ) -> Result<Option<(usize, Algorithm)>, ProtectionError> {
        let last = self.message.size.saturating_sub(1);
        let crc_signal = || crc.ok_or_else(|| self.needs("crc = \"SIGNAL\""));
        Ok(match spec.profile {
            E2eProfile::None => None,
            E2eProfile::Counter => {
                if crc.is_some() {
                    return Err(self.problem("profile \"counter\" takes no crc".into()));
                }
                if counter.is_none() {
                    return Err(self.needs("counter = \"SIGNAL\""));
                }
                None
            }
            E2eProfile::Crc8SaeJ1850 => {
                let (Some(_), Some(ki)) = (counter, crc) else {
                    return Err(self.needs("counter = \"SIGNAL\" and crc = \"SIGNAL\""));
                };
                Some((ki, self.crc8_byte(ki)?))
            }
            E2eProfile::HyundaiCanfdCrc16 => {
                let ki = crc_signal()?;
                self.at(
                    ki,
                    &[(0, 0xFF), (1, 0xFF)],
                    "16 bits in bytes 0-1 (0|16@1+)",
                )?;
                Some((ki, Algorithm::HyundaiCanfdCrc16))
            }
            E2eProfile::VwMqbMeb => {
                let ki = crc_signal()?;
                self.at(ki, &[(0, 0xFF)], "byte 0 (0|8@1+)")?;
                Some((ki, self.vw_mqb_meb(spec, counter)?))
            }
            E2eProfile::Toyota => {
                let ki = crc_signal()?;
                self.at(ki, &[(last, 0xFF)], "the last byte")?;
                Some((ki, Algorithm::Toyota))
            }
            E2eProfile::Honda => {
                let ki = crc_signal()?;
                self.at(ki, &[(last, 0x0F)], "the low 4 bits of the last byte")?;
                Some((ki, Algorithm::Honda))
            }
        })
    }

    /// Our CRC-8: the CRC signal must be one whole byte.
    fn crc8_byte(&self, ki: usize) -> Result<Algorithm, ProtectionError> {
        let message = self.message;
        let probe = footprint(message.signals[ki].layout, message.size);
        let set: Vec<usize> = (0..probe.len()).filter(|i| probe[*i] != 0).collect();
        if message.signals[ki].layout.size() != 8 || set.len() != 1 || probe[set[0]] != 0xFF {
            return Err(ProtectionError::CrcNotByte {
                message: message.name.clone(),
                signal: message.signals[ki].name.clone(),
            });
        }
        Ok(Algorithm::Crc8SaeJ1850 { crc_byte: set[0] })
    }

    /// VW MQB/MEB: the counter's place and the data IDs.
    fn vw_mqb_meb(
        &self,
        spec: &E2eSpec,
        counter: Option<usize>,
    ) -> Result<Algorithm, ProtectionError> {
        let message = self.message;
        // The data ID follows the low half of byte 1 whether or not a counter
        // signal is named there (VW's Getriebe_11 keeps a fixed one).
        if let Some(ci) = counter
            && footprint(message.signals[ci].layout, message.size).get(..2) != Some(&[0, 0x0F][..])
        {
            return Err(self.problem(format!(
                "profile \"vw-mqb-meb\": counter signal {} must be the low 4 bits of byte 1 (8|4@1+)",
                message.signals[ci].name
            )));
        }
        let ids = match spec.data_ids.as_deref() {
            Some([one]) => [*one; 16],
            Some(ids) if ids.len() == 16 => ids.try_into().expect("16 values"),
            Some(ids) => {
                return Err(self.problem(format!(
                    "data_ids: expected 16 values (one per counter value) or one, got {}",
                    ids.len()
                )));
            }
            None => return Err(self.needs("data_ids = [...] (the message's 16 data IDs)")),
        };
        Ok(Algorithm::VwMqbMeb { data_ids: ids })
    }
}

impl Protection {
    /// The protection a signal map's e2e entry asks for (None for profile `none`).
    pub fn from_spec(
        message: &Message,
        spec: &E2eSpec,
    ) -> Result<Option<Protection>, ProtectionError> {
        let check = SpecCheck {
            message,
            name: spec.profile.name(),
        };
        let name = check.name;
        if spec.data_ids.is_some() && spec.profile != E2eProfile::VwMqbMeb {
            return Err(check.problem(format!(
                "profile \"{name}\" takes no data_ids (only \"vw-mqb-meb\" does)"
            )));
        }
        let counter = spec.counter.as_deref().map(|s| check.find(s)).transpose()?;
        let crc = spec.crc.as_deref().map(|s| check.find(s)).transpose()?;
        if spec.profile == E2eProfile::None {
            if counter.is_some() || crc.is_some() {
                return Err(check.problem(
                    "profile \"none\" takes no counter or crc (did you mean \"counter\" or a checksum profile?)".into(),
                ));
            }
            return Ok(None);
        }
        let algorithm = check.checksum(spec, counter, crc)?;
        Ok(Some(Protection {
            counter,
            checksum: algorithm,
            mask: counter.map_or(0, |ci| {
                u64::MAX >> (64 - message.signals[ci].layout.size().clamp(1, 64))
            }),
        }))
    }

    /// Our CRC-8/SAE-J1850 protection with the counter and CRC signals of `message`.
    pub fn find(
        message: &Message,
        counter: &str,
        crc: &str,
    ) -> Result<Protection, ProtectionError> {
        Ok(
            Protection::from_spec(message, &E2eSpec::crc8(counter, crc))?
                .expect("a checksum profile"),
        )
    }

    /// The checksum `data` should carry (None without a checksum).
    pub fn expected(&self, message: &Message, data: &[u8]) -> Option<u64> {
        let (ki, algorithm) = self.checksum?;
        let mut buf = [0u8; 64];
        let buf = buf.get_mut(..data.len())?;
        buf.copy_from_slice(data);
        message.signals[ki].layout.insert(buf, 0)?;
        Some(algorithm.compute(message.id, buf))
    }

    /// Writes `counter` (taken modulo the field size) and then the checksum into `data`.
    pub fn seal(&self, message: &Message, data: &mut [u8], counter: u64) {
        if let Some(ci) = self.counter {
            message.signals[ci].layout.insert(data, counter & self.mask);
        }
        if let (Some((ki, _)), Some(sum)) = (self.checksum, self.expected(message, data)) {
            message.signals[ki].layout.insert(data, sum);
        }
    }

    /// Checks a received payload; `last_counter` is the previous frame's counter (None
    /// for the first frame) and is updated.
    pub fn check(&self, message: &Message, data: &[u8], last_counter: &mut Option<u64>) -> Check {
        let crc_error = match self.checksum {
            Some((ki, _)) => {
                let got = message.signals[ki].layout.extract(data);
                got.is_none() || got != self.expected(message, data)
            }
            None => false,
        };
        let Some(ci) = self.counter else {
            return Check {
                crc_error,
                counter_error: false,
            };
        };
        let counter = message.signals[ci].layout.extract(data);
        let counter_error = match (counter, *last_counter) {
            (Some(now), Some(prev)) => now != prev.wrapping_add(1) & self.mask,
            (None, _) => true,
            (Some(_), None) => false,
        };
        *last_counter = counter;
        Check {
            crc_error,
            counter_error,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc8_sae_j1850_check_value() {
        assert_eq!(CRC8.checksum(b"123456789"), 0x4B);
    }

    fn message_with_counter(bits: u32) -> Message {
        let dbc = format!(
            "VERSION \"\"\nBS_:\nBU_: A\nBO_ 16 M: 16 A\n SG_ CNT : 0|{bits}@1+ (1,0) [0|0] \"\" A\n SG_ CRC : 64|8@1+ (1,0) [0|0] \"\" A\n"
        );
        crate::can::Database::parse(&dbc, "m.dbc")
            .unwrap()
            .message_by_name("M")
            .unwrap()
            .clone()
    }

    #[test]
    fn counters_wrap_at_their_width_up_to_64_bits() {
        for bits in [1u32, 4, 8, 63, 64] {
            let m = message_with_counter(bits);
            let p = Protection::find(&m, "CNT", "CRC").unwrap();
            let max = u64::MAX >> (64 - bits);
            let mut last = None;
            for c in [max - 1, max, max.wrapping_add(1) & max, 1] {
                let mut data = m.zeroed();
                p.seal(&m, &mut data, c);
                let check = p.check(&m, &data, &mut last);
                assert!(!check.crc_error, "{bits} bits, counter {c}");
                assert!(
                    !check.counter_error,
                    "{bits} bits: {c} follows the previous"
                );
                assert_eq!(last, Some(c & max));
            }
            // A skipped value is an error, also across the wrap.
            let mut data = m.zeroed();
            p.seal(&m, &mut data, 3);
            assert!(p.check(&m, &data, &mut last).counter_error, "{bits} bits");
        }
    }
}
