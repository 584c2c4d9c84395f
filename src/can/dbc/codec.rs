//! The signal codec: a signal's raw bits to a physical value and back, and which
//! signals of a multiplexed message a payload holds.

use super::model::{Message, Mux, Raw, Signal, ValueKind};

/// Why a value could not be encoded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EncodeError {
    /// NaN or infinite input.
    #[error("signal {0}: value is not finite")]
    NotFinite(String),
    /// The payload buffer is shorter than the signal needs.
    #[error("signal {signal}: needs {needed} bytes, buffer has {len}")]
    BufferTooShort {
        /// Signal name.
        signal: String,
        /// Bytes needed.
        needed: usize,
        /// Bytes available.
        len: usize,
    },
}

impl Signal {
    /// The raw value in `data`, `None` when the payload is too short.
    #[inline]
    pub fn decode_raw(&self, data: &[u8]) -> Option<Raw> {
        let bits = self.layout.extract(data)?;
        Some(match self.kind {
            ValueKind::Unsigned => Raw::Unsigned(bits),
            ValueKind::Signed => {
                let size = self.layout.size();
                let v = if size < 64 && bits & (1 << (size - 1)) != 0 {
                    (bits | (u64::MAX << size)) as i64
                } else {
                    bits as i64
                };
                Raw::Signed(v)
            }
            ValueKind::Float32 => Raw::Float(f64::from(f32::from_bits(bits as u32))),
            ValueKind::Float64 => Raw::Float(f64::from_bits(bits)),
        })
    }

    /// Raw to physical: raw × factor + offset.
    #[inline]
    pub fn scale(&self, raw: Raw) -> f64 {
        raw.as_f64() * self.factor + self.offset
    }

    /// The physical value in `data`, `None` when the payload is too short.
    #[inline]
    pub fn decode(&self, data: &[u8]) -> Option<f64> {
        self.decode_raw(data).map(|r| self.scale(r))
    }

    /// Writes a physical value, clamped to the DBC's [min|max] (unless `[0|0]`) and to
    /// what the bits can hold; integers are rounded to the nearest raw step.
    pub fn encode(&self, data: &mut [u8], physical: f64) -> Result<(), EncodeError> {
        let mut v = physical;
        if !(self.min == 0.0 && self.max == 0.0) && self.min <= self.max {
            v = v.clamp(self.min, self.max);
        }
        self.encode_in_bits(data, v)
    }

    /// Writes a physical value clamped only to what the bits can hold. Production DBCs
    /// often give [min|max] in raw units or not at all (opendbc's `[0|255]` on a signal
    /// with offset −18.9), so the simulator writes a car's signals this way, as an ECU
    /// would.
    pub fn encode_in_bits(&self, data: &mut [u8], physical: f64) -> Result<(), EncodeError> {
        if !physical.is_finite() {
            return Err(EncodeError::NotFinite(self.name.clone()));
        }
        let v = physical;
        let scaled = (v - self.offset) / self.factor;
        let size = self.layout.size();
        let bits = match self.kind {
            ValueKind::Unsigned => {
                let max = if size == 64 {
                    u64::MAX as f64
                } else {
                    ((1u64 << size) - 1) as f64
                };
                let r = scaled.round().clamp(0.0, max);
                if r >= u64::MAX as f64 {
                    u64::MAX
                } else {
                    r as u64
                }
            }
            ValueKind::Signed => {
                let (lo, hi) = if size == 64 {
                    (i64::MIN as f64, i64::MAX as f64)
                } else {
                    (
                        -((1i64 << (size - 1)) as f64),
                        ((1i64 << (size - 1)) - 1) as f64,
                    )
                };
                (scaled.round().clamp(lo, hi) as i64) as u64
            }
            ValueKind::Float32 => u64::from((scaled as f32).to_bits()),
            ValueKind::Float64 => scaled.to_bits(),
        };
        let len = data.len();
        self.layout
            .insert(data, bits)
            .ok_or_else(|| EncodeError::BufferTooShort {
                signal: self.name.clone(),
                needed: self.layout.bytes_needed(),
                len,
            })
    }
}

impl Message {
    /// True when signal `idx` is present in `data`: its multiplexer chain selects it
    /// (cantools semantics: only the active multiplexer value's signals are decoded).
    pub fn is_active(&self, idx: usize, data: &[u8]) -> bool {
        self.is_active_depth(idx, data, 0)
    }

    fn is_active_depth(&self, idx: usize, data: &[u8], depth: usize) -> bool {
        match &self.signals[idx].mux {
            Mux::Always => true,
            Mux::Never => false,
            Mux::When { switch, ranges } => {
                // A cycle of switches is malformed; treat as absent instead of recursing forever.
                if depth > self.signals.len() || !self.is_active_depth(*switch, data, depth + 1) {
                    return false;
                }
                match self.signals[*switch].layout.extract(data) {
                    Some(v) => ranges.iter().any(|(lo, hi)| (*lo..=*hi).contains(&v)),
                    None => false,
                }
            }
        }
    }

    /// Every signal present in `data` as (index, signal, raw value): multiplexing
    /// applied, signals beyond a short payload left out.
    pub fn decode_iter<'a>(
        &'a self,
        data: &'a [u8],
    ) -> impl Iterator<Item = (usize, &'a Signal, Raw)> + 'a {
        self.signals.iter().enumerate().filter_map(move |(i, s)| {
            if !self.is_active(i, data) {
                return None;
            }
            s.decode_raw(data).map(|raw| (i, s, raw))
        })
    }

    /// Calls `f(index, signal, raw)` for every signal [`decode_iter`](Self::decode_iter) yields.
    pub fn decode_each(&self, data: &[u8], mut f: impl FnMut(usize, &Signal, Raw)) {
        for (i, s, raw) in self.decode_iter(data) {
            f(i, s, raw);
        }
    }
}
