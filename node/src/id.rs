//! Robot and fleet identifiers: `[A-Za-z0-9_-]{1,32}`, as the wire contract requires.

use std::fmt;
use std::str::FromStr;

/// Longest identifier the wire contract allows.
pub const MAX_ID_LEN: usize = 32;

/// A robot identifier. Small, `Copy`, and ordered by its text, so tables keyed by it
/// iterate in a stable order.
#[derive(Clone, Copy)]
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

// Tables look ids up for every state heard, so these are inlined word compares, not
// byte-wise `memcmp` calls. Ids are ASCII without NUL and zero-padded, so comparing the
// padded arrays compares the texts (a prefix sorts first) and equal arrays are equal ids.
impl PartialEq for RobotId {
    #[inline]
    fn eq(&self, other: &Self) -> bool {
        self.bytes == other.bytes
    }
}

impl Eq for RobotId {}

impl std::hash::Hash for RobotId {
    #[inline]
    fn hash<H: std::hash::Hasher>(&self, state: &mut H) {
        state.write(&self.bytes);
    }
}

impl Ord for RobotId {
    #[inline]
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        let word = |id: &Self, k: usize| {
            let mut b = [0u8; 8];
            b.copy_from_slice(&id.bytes[8 * k..8 * k + 8]);
            u64::from_be_bytes(b)
        };
        (0..MAX_ID_LEN / 8)
            .map(|k| word(self, k).cmp(&word(other, k)))
            .find(|o| o.is_ne())
            .unwrap_or(std::cmp::Ordering::Equal)
    }
}

impl PartialOrd for RobotId {
    #[inline]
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
        let texts = [
            "a",
            "a-",
            "aB",
            "ab",
            "b",
            "r1",
            "r10",
            "r2",
            "Z",
            "_",
            &"y".repeat(32),
            &"y".repeat(31),
        ];
        for x in texts {
            for y in texts {
                let (i, j) = (RobotId::new(x).unwrap(), RobotId::new(y).unwrap());
                assert_eq!(i.cmp(&j), x.cmp(y), "{x} vs {y}");
                assert_eq!(i == j, x == y);
            }
        }
    }
}
