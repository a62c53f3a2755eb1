//! Robot and fleet identifiers: `[A-Za-z0-9_-]{1,32}`, as the wire contract requires.

use std::fmt;
use std::str::FromStr;

/// Longest identifier the wire contract allows.
pub const MAX_ID_LEN: usize = 32;

/// A robot identifier. Small, `Copy`, and ordered by its text, so tables keyed by it
/// iterate in a stable order.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct RobotId {
    len: u8,
    bytes: [u8; MAX_ID_LEN],
}

/// Why a text is not a valid identifier.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum IdError {
    /// Empty text.
    #[error("an id must not be empty")]
    Empty,
    /// More than [`MAX_ID_LEN`] bytes.
    #[error("an id has at most {MAX_ID_LEN} characters, {0:?} has more")]
    TooLong(String),
    /// A character outside `[A-Za-z0-9_-]`.
    #[error("an id uses only A-Z, a-z, 0-9, '_' and '-', {0:?} does not")]
    BadCharacter(String),
}

impl RobotId {
    /// Parses and validates an identifier.
    pub fn new(text: &str) -> Result<Self, IdError> {
        if text.is_empty() {
            return Err(IdError::Empty);
        }
        if text.len() > MAX_ID_LEN {
            return Err(IdError::TooLong(text.to_owned()));
        }
        if !text
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
        {
            return Err(IdError::BadCharacter(text.to_owned()));
        }
        let mut bytes = [0u8; MAX_ID_LEN];
        bytes[..text.len()].copy_from_slice(text.as_bytes());
        Ok(Self {
            len: text.len() as u8,
            bytes,
        })
    }

    /// The identifier's text.
    pub fn as_str(&self) -> &str {
        // Only ASCII bytes are ever stored (checked in `new`).
        std::str::from_utf8(&self.bytes[..usize::from(self.len)]).unwrap_or_default()
    }
}

impl Ord for RobotId {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        // ASCII only, so byte order is text order.
        self.bytes[..usize::from(self.len)].cmp(&other.bytes[..usize::from(other.len)])
    }
}

impl PartialOrd for RobotId {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl FromStr for RobotId {
    type Err = IdError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::new(s)
    }
}

impl fmt::Display for RobotId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl fmt::Debug for RobotId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "RobotId({})", self.as_str())
    }
}

impl serde::Serialize for RobotId {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

impl<'de> serde::Deserialize<'de> for RobotId {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let text = <std::borrow::Cow<'de, str>>::deserialize(d)?;
        Self::new(&text).map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accepts_the_wire_alphabet() {
        let id = RobotId::new("Robot_7-a").unwrap();
        assert_eq!(id.as_str(), "Robot_7-a");
        assert!(RobotId::new(&"x".repeat(32)).is_ok());
    }

    #[test]
    fn rejects_what_the_wire_forbids() {
        assert_eq!(RobotId::new(""), Err(IdError::Empty));
        assert!(matches!(RobotId::new(&"x".repeat(33)), Err(IdError::TooLong(_))));
        assert!(matches!(RobotId::new("a/b"), Err(IdError::BadCharacter(_))));
        assert!(matches!(RobotId::new("é"), Err(IdError::BadCharacter(_))));
    }

    #[test]
    fn orders_by_text() {
        let a = RobotId::new("r10").unwrap();
        let b = RobotId::new("r2").unwrap();
        assert!(a < b, "ordering must follow the text, as a BTreeMap of strings would");
    }
}
