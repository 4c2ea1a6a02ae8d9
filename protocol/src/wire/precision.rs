//! The codec of an update's tensors (agent → BS) and gradients (BS → agent) at the run's
//! `wire.precision`. A payload is its parts (four tensors, or two gradients) encoded one
//! after the other, each on its own, little-endian:
//!
//! - `f32`: 4 bytes a value, exact;
//! - `bf16`: 2 bytes a value, rounded to the nearest (ties to even): within `2⁻⁸·|x|` of
//!   `x` for a normal value;
//! - `int8`: per block of [`INT8_BLOCK`] values of a part (the last one shorter), an f32
//!   scale `s = max |x| / 127` and one `i8` per value `round(x / s)` in ±127: within
//!   `s / 2` of `x`. A block holding a value that is not finite gets a NaN scale, so that its
//!   values decode as NaN and the receiver skips the round as it does for an f32 NaN.
//!
//! The sender encodes and the receiver decodes; a payload of the wrong length, an int8
//! value of −128 or a scale that is negative or infinite is refused by name.

use crate::codes::Precision;

/// Values per int8 block, each block with its own scale.
pub const INT8_BLOCK: usize = 64;

/// A payload that is not an encoding of its parts.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PrecisionError {
    #[error("{precision} payload of {got} bytes where its parts take {expected}")]
    Length {
        precision: Precision,
        got: usize,
        expected: usize,
    },
    #[error("int8 value −128 at byte {at}: the encoding uses ±127 only")]
    Int8Value { at: usize },
    #[error("int8 block scale {scale} at byte {at}: a scale is ≥ 0 and finite, or NaN")]
    Scale { at: usize, scale: f32 },
}

impl Precision {
    /// Bytes of one part of `n` values.
    pub fn part_bytes(self, n: usize) -> usize {
        match self {
            Precision::F32 => 4 * n,
            Precision::Bf16 => 2 * n,
            Precision::Int8 => n + 4 * n.div_ceil(INT8_BLOCK),
        }
    }

    /// Bytes of a payload of parts of `lens` values.
    pub fn payload_bytes(self, lens: &[usize]) -> usize {
        lens.iter().map(|&n| self.part_bytes(n)).sum()
    }

    /// Appends the encoding of `parts`, one after the other, to `out` (cleared first).
    pub fn encode(self, parts: &[&[f32]], out: &mut Vec<u8>) {
        out.clear();
        for part in parts {
            match self {
                Precision::F32 => out.extend(part.iter().flat_map(|v| v.to_le_bytes())),
                Precision::Bf16 => out.extend(
                    part.iter()
                        .flat_map(|&v| half::bf16::from_f32(v).to_bits().to_le_bytes()),
                ),
                Precision::Int8 => {
                    for block in part.chunks(INT8_BLOCK) {
                        encode_int8_block(block, out);
                    }
                }
            }
        }
    }

    /// Decodes a payload of parts of `lens` values into `out` (cleared first), the parts
    /// one after the other.
    pub fn decode(
        self,
        bytes: &[u8],
        lens: &[usize],
        out: &mut Vec<f32>,
    ) -> Result<(), PrecisionError> {
        let expected = self.payload_bytes(lens);
        if bytes.len() != expected {
            return Err(PrecisionError::Length {
                precision: self,
                got: bytes.len(),
                expected,
            });
        }
        out.clear();
        out.reserve(lens.iter().sum());
        match self {
            Precision::F32 => out.extend(
                bytes
                    .chunks_exact(4)
                    .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            ),
            Precision::Bf16 => out.extend(
                bytes
                    .chunks_exact(2)
                    .map(|b| half::bf16::from_bits(u16::from_le_bytes([b[0], b[1]])).to_f32()),
            ),
            Precision::Int8 => {
                let mut at = 0;
                for &n in lens {
                    let mut left = n;
                    while left > 0 {
                        let k = left.min(INT8_BLOCK);
                        at = decode_int8_block(bytes, at, k, out)?;
                        left -= k;
                    }
                }
            }
        }
        Ok(())
    }
}

fn encode_int8_block(block: &[f32], out: &mut Vec<u8>) {
    let finite = block.iter().all(|v| v.is_finite());
    let max = block.iter().fold(0f32, |m, v| m.max(v.abs()));
    let scale = if !finite {
        f32::NAN
    } else if max > 0.0 {
        max / 127.0
    } else {
        0.0
    };
    out.extend(scale.to_le_bytes());
    out.extend(block.iter().map(|&v| {
        let q = if finite && scale > 0.0 {
            (v / scale).round().clamp(-127.0, 127.0)
        } else {
            0.0
        };
        (q as i8) as u8
    }));
}

/// Decodes the block of `k` values at byte `at`; returns where the next one begins.
fn decode_int8_block(
    bytes: &[u8],
    at: usize,
    k: usize,
    out: &mut Vec<f32>,
) -> Result<usize, PrecisionError> {
    let s = &bytes[at..at + 4];
    let scale = f32::from_le_bytes([s[0], s[1], s[2], s[3]]);
    if scale.is_infinite() || scale < 0.0 {
        return Err(PrecisionError::Scale { at, scale });
    }
    let values = &bytes[at + 4..at + 4 + k];
    if let Some(i) = values.iter().position(|&b| b as i8 == i8::MIN) {
        return Err(PrecisionError::Int8Value { at: at + 4 + i });
    }
    out.extend(values.iter().map(|&b| f32::from(b as i8) * scale));
    Ok(at + 4 + k)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn round_trip(p: Precision, parts: &[Vec<f32>]) -> Vec<f32> {
        let refs: Vec<&[f32]> = parts.iter().map(Vec::as_slice).collect();
        let lens: Vec<usize> = parts.iter().map(Vec::len).collect();
        let mut bytes = Vec::new();
        p.encode(&refs, &mut bytes);
        assert_eq!(bytes.len(), p.payload_bytes(&lens));
        let mut out = Vec::new();
        p.decode(&bytes, &lens, &mut out).unwrap();
        out
    }

    proptest! {
        #[test]
        fn each_precision_decodes_within_its_stated_bound(
            parts in prop::collection::vec(prop::collection::vec(-1e4f32..1e4, 0..200), 1..5),
        ) {
            let all: Vec<f32> = parts.concat();
            prop_assert_eq!(round_trip(Precision::F32, &parts), all.clone());
            for (x, y) in all.iter().zip(round_trip(Precision::Bf16, &parts)) {
                prop_assert!((x - y).abs() <= x.abs() * 2f32.powi(-8) + 1e-30, "{} → {}", x, y);
            }
            let decoded = round_trip(Precision::Int8, &parts);
            let mut i = 0;
            for part in &parts {
                for block in part.chunks(INT8_BLOCK) {
                    let max = block.iter().fold(0f32, |m, v| m.max(v.abs()));
                    for x in block {
                        // s/2, and the f32 rounding of s·q.
                        let bound = max / 254.0 * (1.0 + 1e-5) + 1e-30;
                        prop_assert!((x - decoded[i]).abs() <= bound, "{} → {}", x, decoded[i]);
                        i += 1;
                    }
                }
            }
        }
    }

    #[test]
    fn the_sizes_are_four_two_and_about_one_byte_a_value() {
        assert_eq!(Precision::F32.part_bytes(100), 400);
        assert_eq!(Precision::Bf16.part_bytes(100), 200);
        // Two blocks: 64 and 36 values, each with its 4-byte scale.
        assert_eq!(Precision::Int8.part_bytes(100), 108);
        assert_eq!(Precision::Int8.payload_bytes(&[64, 64, 0]), 136);
    }

    #[test]
    fn a_non_finite_value_decodes_as_nan_in_every_precision() {
        let parts = vec![vec![1.0, f32::NAN, 3.0], vec![2.0; 70]];
        for p in Precision::ALL {
            let out = round_trip(*p, &parts);
            assert!(out[1].is_nan(), "{p}: {out:?}");
            assert!(out[3..].iter().all(|v| (v - 2.0).abs() < 0.02), "{p}");
        }
        let inf = round_trip(Precision::Int8, &[vec![f32::INFINITY, 1.0]]);
        assert!(inf.iter().all(|v| v.is_nan()), "{inf:?}");
    }

    #[test]
    fn a_corrupted_payload_is_refused_by_name() {
        let parts: [&[f32]; 2] = [&[1.0, -2.0], &[0.5; 3]];
        let lens = [2, 3];
        let mut bytes = Vec::new();
        let mut out = Vec::new();
        for p in Precision::ALL {
            p.encode(&parts, &mut bytes);
            let short = p.decode(&bytes[..bytes.len() - 1], &lens, &mut out);
            assert!(
                matches!(short, Err(PrecisionError::Length { got, expected, .. }) if got + 1 == expected),
                "{p}: {short:?}"
            );
        }
        Precision::Int8.encode(&parts, &mut bytes);
        let mut minus = bytes.clone();
        minus[5] = 0x80;
        let e = Precision::Int8.decode(&minus, &lens, &mut out).unwrap_err();
        assert_eq!(e, PrecisionError::Int8Value { at: 5 });
        assert!(e.to_string().contains("−128"), "{e}");
        let mut negative = bytes.clone();
        negative[..4].copy_from_slice(&(-1.0f32).to_le_bytes());
        let e = Precision::Int8
            .decode(&negative, &lens, &mut out)
            .unwrap_err();
        assert!(matches!(e, PrecisionError::Scale { at: 0, .. }), "{e}");
        let mut infinite = bytes.clone();
        infinite[6..10].copy_from_slice(&f32::INFINITY.to_le_bytes());
        let e = Precision::Int8
            .decode(&infinite, &lens, &mut out)
            .unwrap_err();
        assert!(matches!(e, PrecisionError::Scale { at: 6, .. }), "{e}");
    }
}
