//! C identifiers derived from user-controlled names (ONNX names, net name).

pub fn is_c_identifier(s: &str) -> bool {
    let mut chars = s.chars();
    match chars.next() {
        Some(c) if c.is_ascii_alphabetic() || c == '_' => {}
        _ => return false,
    }
    chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// `s` with every character outside `[A-Za-z0-9_]` replaced by `_`,
/// prefixed by `_` when it starts with a digit (or is empty).
pub fn c_identifier(s: &str) -> String {
    let mut o: String = s
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    if o.is_empty() || o.starts_with(|c: char| c.is_ascii_digit()) {
        o.insert(0, '_');
    }
    o
}

/// Distinct identifiers for a list of names, in order: a repeated identifier
/// gets `_<position>` appended.
pub fn unique_identifiers<'a>(names: impl Iterator<Item = &'a str>) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for (i, n) in names.enumerate() {
        let mut id = c_identifier(n);
        if out.contains(&id) {
            id = format!("{id}_{i}");
        }
        out.push(id);
    }
    out
}

/// Text safe inside a C block comment.
pub fn comment_text(s: &str) -> String {
    s.replace("*/", "*_/").replace("/*", "/_*")
}

/// Text safe inside a C string literal (printf format included).
pub fn c_string_text(s: &str) -> String {
    let mut o = String::new();
    for c in s.chars() {
        match c {
            '"' | '\\' => {
                o.push('\\');
                o.push(c);
            }
            '%' => o.push_str("%%"),
            c if c.is_ascii_graphic() || c == ' ' => o.push(c),
            _ => o.push('?'),
        }
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identifiers_are_sanitized_and_unique() {
        assert!(is_c_identifier("net_1"));
        assert!(!is_c_identifier("1net"));
        assert_eq!(c_identifier("input_1:0"), "input_1_0");
        assert_eq!(c_identifier("3x"), "_3x");
        assert_eq!(
            unique_identifiers(["a.b", "a:b", "c"].into_iter()),
            vec!["a_b", "a_b_1", "c"]
        );
        assert_eq!(comment_text("a*/b"), "a*_/b");
        assert_eq!(c_string_text("50%\"x\""), "50%%\\\"x\\\"");
    }
}
