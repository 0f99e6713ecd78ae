//! CDR bytes as ROS 2 puts them on the wire and rosbag2 stores them: a 4-byte encapsulation
//! header (`00 01 00 00` = plain CDR, little endian) followed by the CDR body, aligned from the
//! end of the header. The same `cdr-encoding` serializer ros2-client uses.

use byteorder::{BigEndian, LittleEndian};
use serde::Serialize;
use serde::de::DeserializeOwned;

/// Encapsulation header of plain CDR, little endian (what every ROS 2 RMW sends on x86/ARM).
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Why bytes could not be encoded or decoded.
#[derive(Debug, thiserror::Error)]
pub enum CdrError {
    #[error("{0} bytes is shorter than the 4-byte encapsulation header")]
    TooShort(usize),
    #[error("encapsulation {0:02x?} is not plain CDR (00 00 big endian or 00 01 little endian)")]
    UnsupportedEncapsulation([u8; 2]),
    #[error("{0}")]
    Codec(#[from] cdr_encoding::Error),
}

/// Serializes `value` as little-endian CDR with its encapsulation header.
pub fn serialize<T: Serialize>(value: &T) -> Result<Vec<u8>, CdrError> {
    let mut out = Vec::with_capacity(64);
    out.extend_from_slice(&CDR_LE_HEADER);
    cdr_encoding::to_writer::<T, LittleEndian, _>(&mut out, value)?;
    Ok(out)
}

/// Deserializes CDR bytes (with their encapsulation header, either byte order).
pub fn deserialize<T: DeserializeOwned>(data: &[u8]) -> Result<T, CdrError> {
    let (header, body) = data.split_first_chunk::<4>().ok_or(CdrError::TooShort(data.len()))?;
    // Bytes 2..4 are options (Fast DDS puts its padding count there): not part of the format.
    let value = match [header[0], header[1]] {
        [0x00, 0x01] => cdr_encoding::from_bytes::<T, LittleEndian>(body)?.0,
        [0x00, 0x00] => cdr_encoding::from_bytes::<T, BigEndian>(body)?.0,
        other => return Err(CdrError::UnsupportedEncapsulation(other)),
    };
    Ok(value)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::builtin_interfaces::Time;
    use crate::std_msgs::Header;

    #[test]
    fn header_layout_is_ros_cdr() {
        // Header = Time { int32 sec, uint32 nanosec } then string frame_id
        // (uint32 length incl. NUL, bytes, NUL), little endian after the encapsulation.
        let h = Header { stamp: Time { sec: 1, nanosec: 2 }, frame_id: "ab".into() };
        let bytes = serialize(&h).unwrap();
        assert_eq!(bytes, [0, 1, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 3, 0, 0, 0, b'a', b'b', 0]);
        assert_eq!(deserialize::<Header>(&bytes).unwrap(), h);
        assert!(matches!(deserialize::<Header>(&bytes[..2]), Err(CdrError::TooShort(2))));
        assert!(matches!(deserialize::<Header>(&[0, 2, 0, 0]), Err(CdrError::UnsupportedEncapsulation(_))));
    }
}
