//! End-to-end protection of a frame: a rolling 4-bit counter and a CRC-8, as
//! production ECUs put on safety-relevant frames, and the per-message profile a car's
//! signal map states (`[signals.e2e]`).
//!
//! The CRC is CRC-8/SAE-J1850 (polynomial 0x1D, initial value 0xFF, no reflection,
//! final XOR 0xFF; check value 0x4B) over every payload byte except the CRC byte
//! itself, in payload order. The CRC signal must be one whole, byte-aligned byte.

use serde::{Deserialize, Serialize};

use super::dbc::Message;

/// End-to-end protection of one message.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct E2eSpec {
    /// Which protection.
    pub profile: E2eProfile,
    /// Rolling counter signal (`crc8-sae-j1850` only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub counter: Option<String>,
    /// CRC signal, one whole byte (`crc8-sae-j1850` only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub crc: Option<String>,
}

/// The protection profiles.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum E2eProfile {
    /// Not checked (a car's own checksum we do not implement is also `none`).
    None,
    /// CRC-8/SAE-J1850 over the payload and a rolling counter (below).
    Crc8SaeJ1850,
}

/// CRC-8/SAE-J1850.
pub const CRC8: crc::Crc<u8> = crc::Crc::<u8>::new(&crc::CRC_8_SAE_J1850);

/// Where a message keeps its counter and CRC.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub struct Protection {
    /// Signal index of the rolling counter.
    pub counter: usize,
    /// Signal index of the CRC.
    pub crc: usize,
    /// Byte offset of the CRC.
    crc_byte: usize,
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
    /// The e2e entry of the signal map is incomplete or contradictory.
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

impl Protection {
    /// The protection a signal map's e2e entry asks for (None for profile `none`).
    pub fn from_spec(
        message: &Message,
        spec: &E2eSpec,
    ) -> Result<Option<Protection>, ProtectionError> {
        let problem = |p: &str| ProtectionError::Spec {
            message: message.name.clone(),
            problem: p.to_owned(),
        };
        match (spec.profile, &spec.counter, &spec.crc) {
            (E2eProfile::None, None, None) => Ok(None),
            (E2eProfile::None, _, _) => Err(problem(
                "profile \"none\" takes no counter or crc (did you mean \"crc8-sae-j1850\"?)",
            )),
            (E2eProfile::Crc8SaeJ1850, Some(counter), Some(crc)) => {
                Protection::find(message, counter, crc).map(Some)
            }
            (E2eProfile::Crc8SaeJ1850, _, _) => Err(problem(
                "profile \"crc8-sae-j1850\" needs counter = \"SIGNAL\" and crc = \"SIGNAL\"",
            )),
        }
    }

    /// Finds the counter and CRC signals of `message` by name.
    pub fn find(
        message: &Message,
        counter: &str,
        crc: &str,
    ) -> Result<Protection, ProtectionError> {
        let missing = |s: &str| ProtectionError::Missing {
            message: message.name.clone(),
            signal: s.to_owned(),
        };
        let ci = message
            .signal_index(counter)
            .ok_or_else(|| missing(counter))?;
        let ki = message.signal_index(crc).ok_or_else(|| missing(crc))?;
        let layout = message.signals[ki].layout;
        // A byte-aligned 8-bit field covers exactly one byte: find which by probing.
        let mut probe = vec![0u8; message.size.max(layout.bytes_needed())];
        layout.insert(&mut probe, 0xFF);
        let set: Vec<usize> = probe
            .iter()
            .enumerate()
            .filter(|(_, b)| **b != 0)
            .map(|(i, _)| i)
            .collect();
        if layout.size() != 8 || set.len() != 1 || probe[set[0]] != 0xFF {
            return Err(ProtectionError::CrcNotByte {
                message: message.name.clone(),
                signal: crc.to_owned(),
            });
        }
        Ok(Protection {
            counter: ci,
            crc: ki,
            crc_byte: set[0],
            mask: u64::MAX >> (64 - message.signals[ci].layout.size().clamp(1, 64)),
        })
    }

    /// The CRC of `data` (all bytes but the CRC byte).
    pub fn crc_of(&self, data: &[u8]) -> u8 {
        let mut d = CRC8.digest();
        d.update(&data[..self.crc_byte.min(data.len())]);
        if self.crc_byte + 1 < data.len() {
            d.update(&data[self.crc_byte + 1..]);
        }
        d.finalize()
    }

    /// Writes `counter` (taken modulo the field size) and then the CRC into `data`.
    pub fn seal(&self, message: &Message, data: &mut [u8], counter: u64) {
        let c = message.signals[self.counter].layout;
        c.insert(data, counter & self.mask);
        let crc = self.crc_of(data);
        if let Some(b) = data.get_mut(self.crc_byte) {
            *b = crc;
        }
    }

    /// Checks a received payload; `last_counter` is the previous frame's counter (None
    /// for the first frame) and is updated.
    pub fn check(&self, message: &Message, data: &[u8], last_counter: &mut Option<u64>) -> Check {
        let crc_error = data.get(self.crc_byte) != Some(&self.crc_of(data));
        let counter = message.signals[self.counter].layout.extract(data);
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
