//! The revision this build was made from (recorded by `build.rs`): what a trained file's
//! provenance names as the code that produced it, whatever directory the binary runs in.

/// `git rev-parse HEAD` when this crate was built, or `unknown`.
pub const GIT_REV: &str = env!("CROSSWAY_GIT_REV");

/// `true`, `false` or `unknown`: whether the code of this build (its sources, manifest and
/// message definitions) differed from [`GIT_REV`] when it was built.
const GIT_DIRTY: &str = env!("CROSSWAY_GIT_DIRTY");

/// Whether the build's code differed from [`GIT_REV`]; `None` when that was not known (no
/// git at build time).
pub fn git_dirty() -> Option<bool> {
    match GIT_DIRTY {
        "true" => Some(true),
        "false" => Some(false),
        _ => None,
    }
}

/// The revision for a provenance record: [`GIT_REV`] and whether the build was dirty (an
/// unknown state counts as dirty, so a file never claims a clean build it cannot show).
pub fn provenance_revision() -> (String, bool) {
    (GIT_REV.to_string(), git_dirty().unwrap_or(true))
}

/// `VERSION (REVISION[, dirty])` for `--version`.
pub const VERSION: &str = concat!(
    env!("CARGO_PKG_VERSION"),
    " (",
    env!("CROSSWAY_GIT_REV"),
    ", code dirty: ",
    env!("CROSSWAY_GIT_DIRTY"),
    ")"
);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_build_names_a_commit_or_says_it_does_not_know() {
        assert!(
            GIT_REV == "unknown"
                || (GIT_REV.len() == 40 && GIT_REV.chars().all(|c| c.is_ascii_hexdigit())),
            "{GIT_REV}"
        );
        let (rev, dirty) = provenance_revision();
        assert_eq!(rev, GIT_REV);
        assert_eq!(dirty, git_dirty() != Some(false));
        assert!(VERSION.contains(GIT_REV));
    }
}
