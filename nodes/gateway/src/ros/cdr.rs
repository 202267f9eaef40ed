//! The bytes a message has on the wire: exactly what ros2-client's publishers write
//! (RustDDS's `CDRSerializerAdapter`, little-endian) behind the 4-byte encapsulation
//! header of an RTPS serialized payload (`00 01 00 00`: CDR_LE, no options). For tests,
//! fixtures and benchmarks; the process publishes through ros2-client itself.

use ros2_client::dds::rustdds::{
    CDRDeserializerAdapter, CDRSerializerAdapter, RepresentationIdentifier,
    no_key::{DeserializerAdapter, SerializerAdapter},
};
use serde::Serialize;
use serde::de::DeserializeOwned;

/// Why a message could not be encoded or decoded.
#[derive(Debug, thiserror::Error)]
pub enum CdrError {
    /// The CDR serializer refused the value.
    #[error("CDR encoding failed")]
    Encode(#[source] ros2_client::dds::rustdds::serialization::Error),
    /// Fewer than the 4 bytes of the encapsulation header.
    #[error("payload of {0} bytes is shorter than the 4-byte encapsulation header")]
    Truncated(usize),
    /// The header names a representation other than plain CDR.
    #[error("unsupported representation identifier {0:02x?}")]
    Representation([u8; 2]),
    /// The body does not decode as the type.
    #[error("CDR decoding failed")]
    Decode(#[source] ros2_client::dds::rustdds::serialization::Error),
}

/// Encapsulation header + CDR body of `message`, as a ros2-client publisher sends it.
pub fn to_payload<M: Serialize>(message: &M) -> Result<Vec<u8>, CdrError> {
    let body = <CDRSerializerAdapter<M> as SerializerAdapter<M>>::to_bytes(message)
        .map_err(CdrError::Encode)?;
    let rep = <CDRSerializerAdapter<M> as SerializerAdapter<M>>::output_encoding();
    let mut out = Vec::with_capacity(4 + body.len());
    out.extend_from_slice(&rep.to_bytes());
    out.extend_from_slice(&[0, 0]);
    out.extend_from_slice(&body);
    Ok(out)
}

/// Decodes a payload (encapsulation header + body, either byte order) as ros2-client's
/// subscriptions do.
pub fn from_payload<M: DeserializeOwned + 'static>(payload: &[u8]) -> Result<M, CdrError> {
    let Some((header, body)) = payload.split_first_chunk::<4>() else {
        return Err(CdrError::Truncated(payload.len()));
    };
    let rep = RepresentationIdentifier::from_bytes(&header[..2])
        .map_err(|_| CdrError::Representation([header[0], header[1]]))?;
    if rep != RepresentationIdentifier::CDR_LE && rep != RepresentationIdentifier::CDR_BE {
        return Err(CdrError::Representation([header[0], header[1]]));
    }
    <CDRDeserializerAdapter<M> as DeserializerAdapter<M>>::from_bytes(body, rep)
        .map_err(CdrError::Decode)
}
