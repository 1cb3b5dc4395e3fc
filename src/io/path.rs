//! Names that become one component of a path the program writes to.

/// `name` if it can be joined to a directory as exactly one component: not empty, not `.` or
/// `..`, no path separator (`/`, `\`), no control character. Anything else could place what is
/// written outside the directory the user gave, so it is refused, naming `what` it is.
pub fn path_component<'a>(name: &'a str, what: &str) -> anyhow::Result<&'a str> {
    let bad = name.is_empty()
        || name == "."
        || name == ".."
        || name
            .chars()
            .any(|c| c == '/' || c == '\\' || c.is_control());
    anyhow::ensure!(
        !bad,
        "{what} {name:?}: expected one path segment (no '/', '\\', control characters, and not \
         '.' or '..'), since it names a directory or file that is written"
    );
    Ok(name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_single_segments_pass() {
        for ok in ["my_mug", "005_tomato_soup_can", "a.b", "..a", "mug v2"] {
            assert_eq!(path_component(ok, "name").unwrap(), ok);
        }
        for bad in [
            "", ".", "..", "../x", "a/b", "a\\b", "/abs", "x\u{0}", "tab\t",
        ] {
            let e = path_component(bad, "object name").unwrap_err().to_string();
            assert!(e.contains("object name"), "{e}");
        }
    }
}
