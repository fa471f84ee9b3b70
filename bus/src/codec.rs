//! Framing and encoding. Every message travels as a [`Frame`]: the schema version, the
//! run's id, then the message. Project agents send postcard (compact, fast); external
//! peers (a real drifter's firmware, a Python script) send the same frame as JSON with
//! the Zenoh encoding `application/json`, and the receiver decodes by that encoding. A
//! frame with another version or another run's id is refused with an error that says so,
//! never decoded into something else.

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// The version of every message's schema; a frame with another is refused.
pub const SCHEMA_VERSION: u32 = 1;

/// How a payload was encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Postcard,
    Json,
}

#[derive(Serialize)]
struct FrameRef<'a, T> {
    version: u32,
    run: &'a str,
    body: &'a T,
}

#[derive(Deserialize)]
struct Frame<T> {
    version: u32,
    run: String,
    body: T,
}

/// Only the head, to tell a wrong version or run from a wrong body.
#[derive(Deserialize)]
struct Head {
    version: u32,
    run: String,
}

#[derive(Debug, Error, Clone, PartialEq, Eq)]
pub enum CodecError {
    #[error("not a driftfleet message ({format:?}): {reason}")]
    Garbage { format: Format, reason: String },
    #[error("schema version {got}, expected {SCHEMA_VERSION}")]
    Version { got: u32 },
    #[error("message of run `{got}`, expected run `{expected}`")]
    ForeignRun { got: String, expected: String },
    #[error("could not encode: {0}")]
    Encode(String),
}

impl CodecError {
    /// A short name for counting by kind.
    pub fn kind(&self) -> &'static str {
        match self {
            CodecError::Garbage { .. } => "garbage",
            CodecError::Version { .. } => "version",
            CodecError::ForeignRun { .. } => "foreign-run",
            CodecError::Encode(_) => "encode",
        }
    }
}

pub fn encode_postcard<T: Serialize>(run: &str, body: &T) -> Result<Vec<u8>, CodecError> {
    postcard::to_stdvec(&FrameRef {
        version: SCHEMA_VERSION,
        run,
        body,
    })
    .map_err(|e| CodecError::Encode(e.to_string()))
}

pub fn encode_json<T: Serialize>(run: &str, body: &T) -> Result<Vec<u8>, CodecError> {
    serde_json::to_vec(&FrameRef {
        version: SCHEMA_VERSION,
        run,
        body,
    })
    .map_err(|e| CodecError::Encode(e.to_string()))
}

/// A message nested in another as opaque bytes (postcard), so that a layer that keeps,
/// logs or sends it again handles it without decoding: the reliability layer's payloads.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Blob(pub std::sync::Arc<[u8]>);

impl Blob {
    pub fn encode<T: Serialize>(body: &T) -> Result<Self, CodecError> {
        postcard::to_stdvec(body)
            .map(|v| Blob(v.into()))
            .map_err(|e| CodecError::Encode(e.to_string()))
    }

    pub fn decode<T: DeserializeOwned>(&self) -> Result<T, CodecError> {
        postcard::from_bytes(&self.0).map_err(|e| CodecError::Garbage {
            format: Format::Postcard,
            reason: e.to_string(),
        })
    }

    pub fn len(&self) -> usize {
        self.0.len()
    }

    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

impl Serialize for Blob {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(&self.0)
    }
}

impl<'de> Deserialize<'de> for Blob {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = Blob;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("bytes")
            }
            fn visit_bytes<E: serde::de::Error>(self, v: &[u8]) -> Result<Blob, E> {
                Ok(Blob(v.into()))
            }
            fn visit_byte_buf<E: serde::de::Error>(self, v: Vec<u8>) -> Result<Blob, E> {
                Ok(Blob(v.into()))
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<Blob, A::Error> {
                let mut v = Vec::with_capacity(seq.size_hint().unwrap_or(0));
                while let Some(b) = seq.next_element::<u8>()? {
                    v.push(b);
                }
                Ok(Blob(v.into()))
            }
        }
        d.deserialize_byte_buf(V)
    }
}

/// Decodes a frame of run `run`.
pub fn decode<T: DeserializeOwned>(run: &str, format: Format, bytes: &[u8]) -> Result<T, CodecError> {
    let garbage = |e: &dyn std::fmt::Display| CodecError::Garbage {
        format,
        reason: e.to_string(),
    };
    let check = |version: u32, got: &str| {
        if version != SCHEMA_VERSION {
            Err(CodecError::Version { got: version })
        } else if got != run {
            Err(CodecError::ForeignRun {
                got: got.to_string(),
                expected: run.to_string(),
            })
        } else {
            Ok(())
        }
    };
    match format {
        Format::Postcard => match postcard::from_bytes::<Frame<T>>(bytes) {
            Ok(f) => check(f.version, &f.run).map(|()| f.body),
            Err(e) => {
                // A frame of another version or run may have a body this one cannot read:
                // say which, not just that it failed.
                if let Ok((h, _)) = postcard::take_from_bytes::<Head>(bytes) {
                    check(h.version, &h.run)?;
                }
                Err(garbage(&e))
            }
        },
        Format::Json => match serde_json::from_slice::<Frame<T>>(bytes) {
            Ok(f) => check(f.version, &f.run).map(|()| f.body),
            Err(e) => {
                if let Ok(h) = serde_json::from_slice::<Head>(bytes) {
                    check(h.version, &h.run)?;
                }
                Err(garbage(&e))
            }
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    enum Msg {
        Fix { t_s: f64, x_m: f64, y_m: f64 },
        Ack { through: u64 },
    }

    #[test]
    fn both_formats_round_trip_and_refuse_what_is_not_theirs() {
        let m = Msg::Fix {
            t_s: 5.0,
            x_m: 1.5,
            y_m: -2.0,
        };
        for (format, bytes) in [
            (Format::Postcard, encode_postcard("r1", &m).unwrap()),
            (Format::Json, encode_json("r1", &m).unwrap()),
        ] {
            assert_eq!(decode::<Msg>("r1", format, &bytes).unwrap(), m);
            assert_eq!(
                decode::<Msg>("r2", format, &bytes).unwrap_err(),
                CodecError::ForeignRun {
                    got: "r1".into(),
                    expected: "r2".into()
                }
            );
        }
        let json = br#"{"version":2,"run":"r1","body":{"Ack":{"through":3}}}"#;
        assert_eq!(
            decode::<Msg>("r1", Format::Json, json).unwrap_err(),
            CodecError::Version { got: 2 }
        );
        let json = br#"{"version":1,"run":"r1","body":{"Ack":{"through":3}}}"#;
        assert_eq!(
            decode::<Msg>("r1", Format::Json, json).unwrap(),
            Msg::Ack { through: 3 }
        );
        let blob = Blob::encode(&m).unwrap();
        for (format, bytes) in [
            (Format::Postcard, encode_postcard("r1", &blob).unwrap()),
            (Format::Json, encode_json("r1", &blob).unwrap()),
        ] {
            let back: Blob = decode("r1", format, &bytes).unwrap();
            assert_eq!(back.decode::<Msg>().unwrap(), m);
        }
        for junk in [&b""[..], b"\xff\xff\xff", b"hello"] {
            let e = decode::<Msg>("r1", Format::Postcard, junk).unwrap_err();
            assert_eq!(e.kind(), "garbage", "{junk:?}: {e}");
        }
        // A later version's postcard frame is named as such even if its body is unreadable.
        let mut later = postcard::to_stdvec(&(7u32, "r1")).unwrap();
        later.extend([0xff, 0xff]);
        assert_eq!(
            decode::<Msg>("r1", Format::Postcard, &later).unwrap_err(),
            CodecError::Version { got: 7 }
        );
    }
}
