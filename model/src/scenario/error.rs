//! Errors of reading, overriding and validating a scenario. Each names the file or flag, the
//! field, and what was expected, in one line.

/// Why a scenario was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScenarioError {
    /// The TOML text does not parse, or a field has the wrong type or an unknown name.
    #[error("{origin}: line {line}, column {column}: {message}")]
    Syntax { origin: String, line: usize, column: usize, message: String },
    /// The table does not fit the schema (no position known, e.g. after an override).
    #[error("{origin}: {message}")]
    Schema { origin: String, message: String },
    /// A `--set` flag without `=`.
    #[error("--set {flag}: expected key=value, e.g. --set dt=0.1")]
    SetSyntax { flag: String },
    /// An override names a key the scenario does not have.
    #[error("{origin}: unknown key `{key}`{hint}")]
    UnknownKey { origin: String, key: String, hint: String },
    /// An override gives a value of the wrong type.
    #[error("{origin}: `{key}` expects {expected}, got {got}")]
    SetType { origin: String, key: String, expected: String, got: String },
    /// A value is non-physical or out of range.
    #[error("{origin}: {field} = {value}: expected {expected}")]
    Invalid { origin: String, field: String, value: String, expected: String },
    /// `--variant NAME` names no variant of the scenario.
    #[error("{origin}: no variant `{name}`; this scenario has: {known}")]
    UnknownVariant { origin: String, name: String, known: String },
}
