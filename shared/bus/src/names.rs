//! Service names: `remora/<namespace>/<topic>`.

use crate::BusError;

/// First component of every remora service name.
pub const SERVICE_PREFIX: &str = "remora";

/// Longest namespace or topic, bytes.
const MAX_NAME_LEN: usize = 64;

/// Checks that `value` is a valid namespace or topic: 1–64 characters of `[a-z0-9_-]`.
/// `what` names the value in the error ("namespace", "topic").
pub fn validate_name(what: &'static str, value: &str) -> Result<(), BusError> {
    let reason = if value.is_empty() {
        Some("must not be empty")
    } else if value.len() > MAX_NAME_LEN {
        Some("must be at most 64 characters")
    } else if !value
        .bytes()
        .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_' || b == b'-')
    {
        Some("may only contain a-z, 0-9, '_' and '-'")
    } else {
        None
    };
    match reason {
        Some(reason) => Err(BusError::InvalidName {
            what,
            value: value.to_owned(),
            reason,
        }),
        None => Ok(()),
    }
}

/// `remora/<namespace>/<topic>`, both validated with [`validate_name`].
pub fn service_name(namespace: &str, topic: &str) -> Result<String, BusError> {
    validate_name("namespace", namespace)?;
    validate_name("topic", topic)?;
    Ok(format!("{SERVICE_PREFIX}/{namespace}/{topic}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_namespaced_and_validated() {
        assert_eq!(
            service_name("main", "follower_state").unwrap(),
            "remora/main/follower_state"
        );
        assert_eq!(
            service_name("test-42_a", "marker").unwrap(),
            "remora/test-42_a/marker"
        );
        for bad in ["", "Main", "a/b", "a b", "ü", "x.y", &"a".repeat(65)] {
            assert!(service_name(bad, "marker").is_err(), "namespace {bad:?}");
            assert!(service_name("main", bad).is_err(), "topic {bad:?}");
        }
        for topic in remora_msgs::ALL_TOPICS {
            validate_name("topic", topic).unwrap();
        }
    }
}
