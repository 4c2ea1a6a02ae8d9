//! One message as bytes, for the hop between hosts ([`super::relay`]): a 24-byte envelope
//! that says how the bytes are laid out, the header's bytes, the payload's bytes.
//!
//! On one host a message is the header struct and the payload slice in shared memory; the
//! relay carries those same bytes to another host, so both hosts must lay them out alike.
//! The envelope makes that checked instead of assumed: a receiver refuses, naming the
//! service and both values, a message of another envelope version, another byte order, or
//! a header or payload value of another size than its own build's. What the header and
//! payload then say is checked by the role that reads them, as on one host (`wire::validate`).
//!
//! | bytes | field |
//! | --- | --- |
//! | 0..4 | `ARMZ` |
//! | 4..6 | envelope version (little-endian u16), [`ENVELOPE_VERSION`] |
//! | 6 | byte order of the header and payload: 1 little-endian, 2 big-endian |
//! | 7 | 0 |
//! | 8..12 | the header's size in bytes (u32 LE) |
//! | 12..16 | one payload value's size in bytes (u32 LE) |
//! | 16..24 | the number of payload values (u64 LE) |

/// A type whose value is its bytes: every bit pattern is a valid value and it has no
/// padding, so its bytes can be sent and a value rebuilt from bytes received.
///
/// # Safety
/// Implement only for `#[repr(C)]` structs of integers, floats and arrays of them, laid
/// out without implicit padding (the wire's layout tests check each header's fields fill
/// its size), and for those primitives themselves.
pub unsafe trait Plain: Copy + Default + 'static {}

// SAFETY: primitives: every bit pattern is a value, no padding.
unsafe impl Plain for u8 {}
unsafe impl Plain for u32 {}
unsafe impl Plain for u64 {}
unsafe impl Plain for f32 {}
unsafe impl Plain for f64 {}

pub const MAGIC: [u8; 4] = *b"ARMZ";
/// Raised when the envelope's own layout changes.
pub const ENVELOPE_VERSION: u16 = 1;
/// The envelope's size: what the relay adds to each message.
pub const ENVELOPE_BYTES: usize = 24;

const LITTLE_ENDIAN: u8 = 1;
const BIG_ENDIAN: u8 = 2;
const HOST_ORDER: u8 = if cfg!(target_endian = "little") {
    LITTLE_ENDIAN
} else {
    BIG_ENDIAN
};

/// Why a message's bytes were refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EnvelopeError {
    #[error("{service}: {got} bytes, shorter than the {ENVELOPE_BYTES}-byte envelope")]
    Short { service: String, got: usize },
    #[error("{service}: the message does not start with `ARMZ` (it starts with {got:02x?})")]
    Magic { service: String, got: [u8; 4] },
    #[error("{service}: {field} is {got} where this build has {expected}")]
    Mismatch {
        service: String,
        field: &'static str,
        got: u64,
        expected: u64,
    },
    #[error("{service}: {got} bytes where the envelope says {expected}")]
    Length {
        service: String,
        got: usize,
        expected: u128,
    },
}

fn bytes_of<T: Plain>(values: &[T]) -> &[u8] {
    // SAFETY: `Plain` types have no padding, so every byte of the slice is initialised.
    unsafe { std::slice::from_raw_parts(values.as_ptr().cast::<u8>(), size_of_val(values)) }
}

/// A message's bytes: the envelope, `header`, then `parts` one after another.
pub fn encode<P: Plain, H: Plain>(header: &H, parts: &[&[P]]) -> Vec<u8> {
    let values: usize = parts.iter().map(|p| p.len()).sum();
    let mut out = Vec::with_capacity(ENVELOPE_BYTES + size_of::<H>() + values * size_of::<P>());
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&ENVELOPE_VERSION.to_le_bytes());
    out.extend_from_slice(&[HOST_ORDER, 0]);
    out.extend_from_slice(&(size_of::<H>() as u32).to_le_bytes());
    out.extend_from_slice(&(size_of::<P>() as u32).to_le_bytes());
    out.extend_from_slice(&(values as u64).to_le_bytes());
    out.extend_from_slice(bytes_of(std::slice::from_ref(header)));
    for part in parts {
        out.extend_from_slice(bytes_of(part));
    }
    out
}

/// The header and payload of a message `service` received as `bytes`, or why not.
pub fn decode<P: Plain, H: Plain>(
    service: &str,
    bytes: &[u8],
) -> Result<(H, Vec<P>), EnvelopeError> {
    let service = || service.to_string();
    if bytes.len() < ENVELOPE_BYTES {
        return Err(EnvelopeError::Short {
            service: service(),
            got: bytes.len(),
        });
    }
    let magic: [u8; 4] = bytes[0..4].try_into().expect("4 bytes");
    if magic != MAGIC {
        return Err(EnvelopeError::Magic {
            service: service(),
            got: magic,
        });
    }
    let u32_at = |at: usize| u32::from_le_bytes(bytes[at..at + 4].try_into().expect("4 bytes"));
    let fields: [(&'static str, u64, u64); 4] = [
        (
            "the envelope version",
            u16::from_le_bytes([bytes[4], bytes[5]]) as u64,
            ENVELOPE_VERSION as u64,
        ),
        (
            "the byte order (1 little-endian, 2 big-endian)",
            bytes[6] as u64,
            HOST_ORDER as u64,
        ),
        ("the header size", u32_at(8) as u64, size_of::<H>() as u64),
        (
            "the payload value size",
            u32_at(12) as u64,
            size_of::<P>() as u64,
        ),
    ];
    for (field, got, expected) in fields {
        if got != expected {
            return Err(EnvelopeError::Mismatch {
                service: service(),
                field,
                got,
                expected,
            });
        }
    }
    let values = u64::from_le_bytes(bytes[16..24].try_into().expect("8 bytes"));
    let expected =
        (ENVELOPE_BYTES + size_of::<H>()) as u128 + values as u128 * size_of::<P>() as u128;
    if bytes.len() as u128 != expected {
        return Err(EnvelopeError::Length {
            service: service(),
            got: bytes.len(),
            expected,
        });
    }
    let body = &bytes[ENVELOPE_BYTES..];
    let mut header = H::default();
    // SAFETY: `H: Plain`, so any `size_of::<H>()` bytes are a valid `H`; the length was
    // checked above, and the source and destination do not overlap.
    unsafe {
        std::ptr::copy_nonoverlapping(
            body.as_ptr(),
            (&mut header as *mut H).cast::<u8>(),
            size_of::<H>(),
        );
    }
    let mut payload = vec![P::default(); values as usize];
    let payload_bytes = &body[size_of::<H>()..];
    // SAFETY: as for the header: `P: Plain`, and `payload_bytes` holds exactly
    // `values * size_of::<P>()` bytes (checked above).
    unsafe {
        std::ptr::copy_nonoverlapping(
            payload_bytes.as_ptr(),
            payload.as_mut_ptr().cast::<u8>(),
            payload_bytes.len(),
        );
    }
    Ok((header, payload))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::Stamp;

    fn stamp() -> Stamp {
        Stamp {
            run_id: 0x0123_4567_89ab_cdef,
            version: 6,
            sender: 3,
        }
    }

    #[test]
    fn a_message_comes_back_as_it_was_sent() {
        let bytes = encode::<f32, Stamp>(&stamp(), &[&[1.0, -2.5], &[], &[f32::NAN, 7.0]]);
        assert_eq!(bytes.len(), ENVELOPE_BYTES + 16 + 4 * 4);
        let (h, p) = decode::<f32, Stamp>("s", &bytes).unwrap();
        assert_eq!(h, stamp());
        let bits: Vec<u32> = p.iter().map(|v| v.to_bits()).collect();
        let sent: Vec<u32> = [1.0f32, -2.5, f32::NAN, 7.0]
            .iter()
            .map(|v| v.to_bits())
            .collect();
        assert_eq!(bits, sent);
        let (_, empty) = decode::<u8, Stamp>("s", &encode::<u8, Stamp>(&stamp(), &[])).unwrap();
        assert!(empty.is_empty());
    }

    #[test]
    fn bytes_of_another_layout_are_refused_by_name() {
        let good = encode::<f32, Stamp>(&stamp(), &[&[1.0, 2.0]]);
        let err = |bytes: &[u8]| decode::<f32, Stamp>("armarl/x/obs/0", bytes).unwrap_err();

        assert!(matches!(
            err(&good[..10]),
            EnvelopeError::Short { got: 10, .. }
        ));
        let mut b = good.clone();
        b[0] = b'X';
        assert!(err(&b).to_string().contains("does not start with `ARMZ`"));
        let mut b = good.clone();
        b[4] = 9;
        assert!(
            err(&b)
                .to_string()
                .contains("the envelope version is 9 where this build has 1")
        );
        let mut b = good.clone();
        b[6] = if HOST_ORDER == LITTLE_ENDIAN {
            BIG_ENDIAN
        } else {
            LITTLE_ENDIAN
        };
        assert!(err(&b).to_string().contains("byte order"));
        // A header of another size (another build's struct) and another value type.
        let e = decode::<f32, u64>("armarl/x/obs/0", &good).unwrap_err();
        assert!(
            e.to_string()
                .contains("the header size is 16 where this build has 8"),
            "{e}"
        );
        let e = decode::<u64, Stamp>("armarl/x/obs/0", &good).unwrap_err();
        assert!(
            e.to_string()
                .contains("the payload value size is 4 where this build has 8")
        );
        // One byte too many or too few, and a count that would overflow.
        let mut b = good.clone();
        b.push(0);
        assert!(matches!(err(&b), EnvelopeError::Length { .. }));
        assert!(matches!(
            err(&good[..good.len() - 1]),
            EnvelopeError::Length { .. }
        ));
        let mut b = good.clone();
        b[16..24].copy_from_slice(&u64::MAX.to_le_bytes());
        assert!(matches!(err(&b), EnvelopeError::Length { .. }));
        assert!(err(&b).to_string().starts_with("armarl/x/obs/0: "));
    }
}
