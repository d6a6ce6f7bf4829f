//! Records the revision the binary is built from, so that the files it writes (trained
//! policies, experiment cells) name the code that made them rather than whatever checkout
//! the binary happens to run in. `CROSSWAY_GIT_REV` is `git rev-parse HEAD` at build time
//! (`unknown` outside a git checkout); `CROSSWAY_GIT_DIRTY` says whether the files that
//! make the binary ([`CODE_PATHS`]) differed from that commit (`unknown` without git).

use std::path::Path;
use std::process::Command;

/// The tracked paths the binary is built from: a change to any of them is a dirty build.
const CODE_PATHS: [&str; 5] = ["src", "build.rs", "Cargo.toml", "Cargo.lock", "msgs"];

/// `git ARGS` in the package's directory, its trimmed output if it succeeded.
fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git")
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn main() {
    let rev = git(&["rev-parse", "HEAD"])
        .filter(|r| r.len() == 40 && r.chars().all(|c| c.is_ascii_hexdigit()))
        .unwrap_or_else(|| "unknown".into());
    let mut status = vec!["status", "--porcelain", "--untracked-files=no", "--"];
    status.extend(CODE_PATHS);
    let dirty = match git(&status) {
        Some(s) if s.is_empty() => "false",
        Some(_) => "true",
        None => "unknown",
    };
    println!("cargo:rustc-env=CROSSWAY_GIT_REV={rev}");
    println!("cargo:rustc-env=CROSSWAY_GIT_DIRTY={dirty}");
    for p in CODE_PATHS {
        println!("cargo:rerun-if-changed={p}");
    }
    // A commit, a checkout or staging moves HEAD, the branch it points to, or the index.
    let git_path = |name: &str| git(&["rev-parse", "--git-path", name]);
    let mut watched: Vec<String> = ["HEAD", "index", "packed-refs"]
        .iter()
        .filter_map(|n| git_path(n))
        .collect();
    if let Some(branch) = git(&["symbolic-ref", "-q", "HEAD"]) {
        watched.extend(git_path(&branch));
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    for w in watched {
        let p = root.join(&w);
        if p.exists() {
            println!("cargo:rerun-if-changed={}", p.display());
        }
    }
}
