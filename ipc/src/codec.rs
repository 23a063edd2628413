//! The one place that knows bincode (pinned to 2.0.x; 3.0.0 is an empty tombstone release).
//! Swap the encoding here and nowhere else.

use serde::Serialize;
use serde::de::DeserializeOwned;

/// Largest record accepted when reading (a corrupt length cannot make us allocate more).
pub const MAX_RECORD: usize = 1 << 30;

fn config() -> impl bincode::config::Config {
    bincode::config::standard().with_little_endian().with_limit::<MAX_RECORD>()
}

/// Appends the encoding of `value` to `buf`.
pub fn encode_into<T: Serialize>(value: &T, buf: &mut Vec<u8>) -> Result<(), String> {
    bincode::serde::encode_into_std_write(value, buf, config()).map(|_| ()).map_err(|e| e.to_string())
}

/// What is wrong with a record, in words (bincode's own text of some errors is its debug form).
fn describe(e: &bincode::error::DecodeError) -> String {
    use bincode::error::DecodeError as E;
    match e {
        E::UnexpectedEnd { additional } => format!("it ends {additional} bytes too early"),
        E::LimitExceeded => format!("a length above the {MAX_RECORD}-byte limit"),
        E::Utf8 { .. } => "a string that is not UTF-8".into(),
        E::InvalidCharEncoding(_) => "a character that is not UTF-8".into(),
        E::InvalidBooleanValue(v) => format!("a boolean byte of {v} (expected 0 or 1)"),
        E::UnexpectedVariant { found, .. } => format!("an unknown variant {found}"),
        E::OutsideUsizeRange(v) => format!("a length of {v}, beyond this machine's memory"),
        other => {
            let text = other.to_string();
            // Keep the words before any debug-formatted detail.
            text.split(['{', '(']).next().unwrap_or("undecodable").trim().to_string()
        }
    }
}

/// Decodes a whole record.
pub fn decode<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, String> {
    let (v, used) = bincode::serde::decode_from_slice(bytes, config()).map_err(|e| describe(&e))?;
    if used != bytes.len() {
        return Err(format!("{} trailing bytes", bytes.len() - used));
    }
    Ok(v)
}
