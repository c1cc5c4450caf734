//! The commit `windhover --version` names: the one the binary was built
//! from, or "unknown commit" where there is no git (a source tarball).

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn main() {
    let commit = match git(&["rev-parse", "--short=10", "HEAD"]) {
        Some(hash) if !hash.is_empty() => format!("commit {hash}"),
        _ => "unknown commit".to_string(),
    };
    println!("cargo:rustc-env=WINDHOVER_COMMIT={commit}");
    // A new commit or checkout moves HEAD or the ref it names.
    for p in [".git/HEAD", ".git/refs/heads", ".git/packed-refs"] {
        if std::path::Path::new(p).exists() {
            println!("cargo:rerun-if-changed={p}");
        }
    }
}
