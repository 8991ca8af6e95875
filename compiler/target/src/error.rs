//! Errors of loading, validating and querying a target description.

use crate::{Level, Ne16Mode};

/// Everything that can go wrong with a target description or a query against it.
#[derive(Debug, thiserror::Error)]
pub enum TargetError {
    #[error("cannot read target file '{path}': {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("target description is not valid TOML for the schema: {0}")]
    Parse(#[from] toml::de::Error),
    #[error("unknown builtin target '{0}' (builtin targets: gap9, gap8)")]
    UnknownBuiltin(String),
    #[error("target '{target}': {field} = {value} is impossible: {why}")]
    Invalid {
        target: String,
        field: &'static str,
        value: String,
        why: String,
    },
    #[error("target '{0}' has no [ne16] section, but an NE16 cost was requested")]
    NoNe16(String),
    #[error("target '{target}': NE16 does not support {what}")]
    Ne16Unsupported { target: String, what: String },
    #[error("target '{target}': no DMA path from {from:?} to {to:?} (only L2<->L1 and L3<->L2)")]
    NoDmaPath {
        target: String,
        from: Level,
        to: Level,
    },
}

impl TargetError {
    pub(crate) fn invalid(
        target: &str,
        field: &'static str,
        value: impl ToString,
        why: impl Into<String>,
    ) -> Self {
        TargetError::Invalid {
            target: target.to_string(),
            field,
            value: value.to_string(),
            why: why.into(),
        }
    }

    pub(crate) fn ne16_unsupported(target: &str, what: impl Into<String>) -> Self {
        TargetError::Ne16Unsupported {
            target: target.to_string(),
            what: what.into(),
        }
    }

    pub(crate) fn mode_unsupported(target: &str, mode: Ne16Mode) -> Self {
        Self::ne16_unsupported(target, format!("mode {mode:?}"))
    }
}
