//! The checksum algorithms of the end-to-end profiles, each over a payload whose own
//! checksum field reads zero (how opendbc's `CANPacker` computes them). The OEM ones
//! follow opendbc 0.3.1 (`opendbc/car/*/…can.py`), the open reference for production
//! cars; tests/suite/e2e_opendbc.rs checks each against opendbc's packer and against frames
//! captured from real cars.

use crate::can::CanId;

/// Which algorithm a checksum field holds.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum Algorithm {
    /// CRC-8/SAE-J1850 over every byte but the CRC byte (ours: dbc/sideslip.dbc).
    Crc8SaeJ1850 {
        /// The byte holding the CRC.
        crc_byte: usize,
    },
    /// Hyundai/Kia CAN FD: CRC-16/XMODEM over bytes 2.., then the ID's two low bytes,
    /// then an XOR that depends on the length (opendbc `hkg_can_fd_checksum`).
    HyundaiCanfdCrc16,
    /// Volkswagen MQB/MEB: AUTOSAR E2E profile 2, CRC-8 polynomial 0x2F over bytes 1..
    /// and the message's data ID for the counter (opendbc `volkswagen_mqb_meb_checksum`).
    VwMqbMeb {
        /// Data ID by counter value (the 16 "magic bytes" of the message).
        data_ids: [u8; 16],
    },
    /// Toyota: length + the ID's bytes + every byte but the last, modulo 256
    /// (opendbc `toyota_checksum`).
    Toyota,
    /// Honda: 8 − (the ID's nibbles + the payload's nibbles but the checksum's), + 3
    /// for an extended ID, modulo 16 (opendbc `honda_checksum`).
    Honda,
}

const fn crc8_table(poly: u8) -> [u8; 256] {
    let mut t = [0u8; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u8;
        let mut k = 0;
        while k < 8 {
            c = if c & 0x80 != 0 {
                (c << 1) ^ poly
            } else {
                c << 1
            };
            k += 1;
        }
        t[i] = c;
        i += 1;
    }
    t
}

const CRC8_2F: [u8; 256] = crc8_table(0x2F);

/// CRC-8/SAE-J1850.
pub const CRC8: crc::Crc<u8> = crc::Crc::<u8>::new(&crc::CRC_8_SAE_J1850);

/// CRC-16/XMODEM (polynomial 0x1021, init 0, no reflection).
const CRC16_XMODEM: crc::Crc<u16> = crc::Crc::<u16>::new(&crc::CRC_16_XMODEM);

impl Algorithm {
    /// The checksum of `data` (its checksum field zero) sent under `id`.
    pub fn compute(&self, id: CanId, data: &[u8]) -> u64 {
        match self {
            Algorithm::Crc8SaeJ1850 { crc_byte } => {
                let mut d = CRC8.digest();
                d.update(&data[..(*crc_byte).min(data.len())]);
                if crc_byte + 1 < data.len() {
                    d.update(&data[crc_byte + 1..]);
                }
                u64::from(d.finalize())
            }
            Algorithm::HyundaiCanfdCrc16 => {
                let raw = id.raw();
                let mut d = CRC16_XMODEM.digest();
                d.update(data.get(2..).unwrap_or(&[]));
                d.update(&[raw as u8, (raw >> 8) as u8]);
                let xor = match data.len() {
                    8 => 0x5F29,
                    16 => 0x041D,
                    24 => 0x819D,
                    32 => 0x9F5B,
                    _ => 0,
                };
                u64::from(d.finalize() ^ xor)
            }
            Algorithm::VwMqbMeb { data_ids } => {
                let mut crc = 0xFFu8;
                for b in data.iter().skip(1) {
                    crc = CRC8_2F[usize::from(crc ^ b)];
                }
                let counter = data.get(1).map_or(0, |b| b & 0x0F);
                crc = CRC8_2F[usize::from(crc ^ data_ids[usize::from(counter)])];
                u64::from(crc ^ 0xFF)
            }
            Algorithm::Toyota => {
                let mut s = data.len() as u64 + id_bytes(id.raw(), 8, 0xFF);
                for b in &data[..data.len().saturating_sub(1)] {
                    s += u64::from(*b);
                }
                s & 0xFF
            }
            Algorithm::Honda => {
                let mut s = id_bytes(id.raw(), 4, 0xF) as i64;
                for (i, &b) in data.iter().enumerate() {
                    let x = if i + 1 == data.len() { b >> 4 } else { b };
                    s += i64::from(x & 0xF) + i64::from(x >> 4);
                }
                let mut s = 8 - s;
                if id.is_extended() {
                    s += 3;
                }
                (s & 0xF) as u64
            }
        }
    }

    /// The profile's name in car profiles.
    pub fn name(&self) -> &'static str {
        match self {
            Algorithm::Crc8SaeJ1850 { .. } => "crc8-sae-j1850",
            Algorithm::HyundaiCanfdCrc16 => "hyundai-canfd-crc16",
            Algorithm::VwMqbMeb { .. } => "vw-mqb-meb",
            Algorithm::Toyota => "toyota",
            Algorithm::Honda => "honda",
        }
    }
}

/// The sum of `id`'s digits of `bits` bits (bytes or nibbles).
fn id_bytes(mut id: u32, bits: u32, mask: u32) -> u64 {
    let mut s = 0u64;
    while id != 0 {
        s += u64::from(id & mask);
        id >>= bits;
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc16_xmodem_and_crc8_2f_check_values() {
        assert_eq!(CRC16_XMODEM.checksum(b"123456789"), 0x31C3);
        // CRC-8/AUTOSAR (poly 0x2F, init 0xFF, xorout 0xFF): check value 0xDF.
        let mut c = 0xFFu8;
        for b in b"123456789" {
            c = CRC8_2F[usize::from(c ^ b)];
        }
        assert_eq!(c ^ 0xFF, 0xDF);
    }
}
