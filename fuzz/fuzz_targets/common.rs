//! What every fuzz target asserts of a reply.

/// No number in the reply is NaN or infinite (issue 8: replies carry no inf or NaN, ever): read
/// off the message's `Debug` text, which prints every field, repeated and nested ones included,
/// and the text of every reason and detail.
pub fn assert_finite(what: &str, reply: &impl std::fmt::Debug) {
    let text = format!("{reply:?}");
    let bad = text
        .split(|c: char| !(c.is_ascii_alphanumeric() || c == '-' || c == '.' || c == '_'))
        .find(|t| matches!(*t, "NaN" | "inf" | "-inf"));
    assert!(bad.is_none(), "{what} carries {bad:?}: {text}");
}

/// Every solve of one input ends within this time (the service's budget is 10 s; a fuzz input
/// that needs more is a finding of its own, reported by libFuzzer's timeout).
pub const SOLVE_BUDGET: std::time::Duration = std::time::Duration::from_millis(500);
