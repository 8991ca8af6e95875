//! Name globs for per-node options (`--engine`, `--precision`, `--block`):
//! `*` matches any run of characters (including `/`), `?` one character,
//! everything else itself. One matcher, so every flag that takes a glob
//! agrees on what it selects.

/// Whether `pattern` matches all of `name`.
pub fn glob_match(pattern: &str, name: &str) -> bool {
    let p: Vec<char> = pattern.chars().collect();
    let t: Vec<char> = name.chars().collect();
    // Iterative matching, backtracking to the last `*` on a mismatch.
    let (mut pi, mut ti) = (0, 0);
    let mut star: Option<(usize, usize)> = None;
    while ti < t.len() {
        if pi < p.len() && (p[pi] == '?' || p[pi] == t[ti]) {
            pi += 1;
            ti += 1;
        } else if pi < p.len() && p[pi] == '*' {
            star = Some((pi, ti));
            pi += 1;
        } else if let Some((sp, st)) = star {
            pi = sp + 1;
            ti = st + 1;
            star = Some((sp, st + 1));
        } else {
            return false;
        }
    }
    p[pi..].iter().all(|&c| c == '*')
}

#[cfg(test)]
mod tests {
    use super::glob_match;

    #[test]
    fn stars_cross_slashes_and_question_marks_take_one_char() {
        assert!(glob_match("/fnet/*", "/fnet/layer1/Conv"));
        assert!(glob_match("*Conv", "/fnet/conv1/Conv"));
        assert!(glob_match("/f?et/*", "/fnet/x"));
        assert!(!glob_match("/fnet/*", "/inet/x"));
        assert!(glob_match("*", ""));
        assert!(!glob_match("a", ""));
        assert!(glob_match("a**b", "ab"));
        assert!(!glob_match("a*b", "a/c"));
    }
}
