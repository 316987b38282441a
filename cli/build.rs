//! Exports the git revision the binaries were built from as
//! `CHAOMASK_GIT_REV` (`git rev-parse --short HEAD`, or `unknown` when git
//! or the repository is missing, as in a crate tarball), for `--version`.

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    if !out.status.success() {
        return None;
    }
    let s = String::from_utf8(out.stdout).ok()?.trim().to_string();
    (!s.is_empty()).then_some(s)
}

/// Watch a file git names, if it exists (a missing one would rerun this
/// script on every build).
fn watch(path: Option<String>) {
    if let Some(p) = path
        && std::path::Path::new(&p).exists()
    {
        println!("cargo:rerun-if-changed={p}");
    }
}

fn main() {
    let rev = git(&["rev-parse", "--short", "HEAD"]).unwrap_or_else(|| "unknown".into());
    println!("cargo:rustc-env=CHAOMASK_GIT_REV={rev}");
    // Rebuild when HEAD moves: HEAD itself (a checkout) and the branch it
    // names (a commit), wherever git keeps them (worktrees included).
    watch(git(&["rev-parse", "--git-path", "HEAD"]));
    if let Some(name) = git(&["symbolic-ref", "-q", "HEAD"]) {
        watch(git(&["rev-parse", "--git-path", &name]));
    }
    watch(git(&["rev-parse", "--git-path", "packed-refs"]));
    println!("cargo:rerun-if-changed=build.rs");
}
