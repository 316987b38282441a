//! `chaomask keygen --out DIR`: a receiver identity for sealed
//! transmissions. An age X25519 identity (age-encryption.org/v1,
//! through `chaomask-seal`) written to `DIR/identity.txt` with mode 0600,
//! never over an existing one; its public recipient (`age1…`) is printed
//! and kept beside it in `DIR/recipient.txt`, which is not secret. The
//! chaos key file is a separate thing and stays what it is.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use chaomask_cli::Verbosity;
use clap::Args;

#[derive(Args, Debug)]
pub struct KeygenArgs {
    /// Folder for identity.txt (the secret, mode 0600) and recipient.txt
    /// (the public key to give senders); created if missing. An existing
    /// identity there is never replaced.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Print {"identity": PATH, "recipient": "age1…"} as JSON on stdout.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub verbosity: Verbosity,
}

pub fn run(a: &KeygenArgs) -> Result<()> {
    let identity = a.out.join("identity.txt");
    let recipient_file = a.out.join("recipient.txt");
    for p in [&identity, &recipient_file] {
        if p.exists() {
            bail!(
                "{} already exists: keygen never replaces a key (move it away or choose another --out)",
                p.display()
            );
        }
    }
    let (id, recipient) = chaomask_seal::keygen();
    let public = recipient.to_string();
    in_new_folders(&a.out, || {
        chaomask_seal::write_identity_file(&identity, &id)?;
        let written = chaomask_channel::atomic::write_atomic(
            &recipient_file,
            format!("{public}\n").as_bytes(),
            false,
        );
        if let Err(e) = written {
            // Keep the pair together: no identity without its recipient file.
            std::fs::remove_file(&identity).ok();
            return Err(e).with_context(|| format!("writing {}", recipient_file.display()));
        }
        Ok(())
    })?;
    if a.json {
        let j = serde_json::json!({
            "identity": identity.display().to_string(),
            "recipient": public,
        });
        say(&format!("{j}\n"));
    } else {
        say(&format!("{public}\n"));
        if a.verbosity.normal() {
            eprintln!(
                "chaomask keygen: identity {} (mode 0600: keep it secret), public recipient above and in {}",
                identity.display(),
                recipient_file.display()
            );
        }
    }
    Ok(())
}

/// Runs `write` in `dir`, creating the folders it needs; when `write`
/// fails, the folders this call created are removed again (a failed
/// keygen, on a full disk say, leaves no empty folder behind).
fn in_new_folders(dir: &Path, write: impl FnOnce() -> Result<()>) -> Result<()> {
    // The folders that do not exist yet, deepest first.
    let created: Vec<&Path> = dir
        .ancestors()
        .take_while(|p| !p.as_os_str().is_empty() && !p.exists())
        .collect();
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let result = write();
    if result.is_err() {
        for d in created {
            // Only if empty: never anything that something else put there.
            let _ = std::fs::remove_dir(d);
        }
    }
    result
}

/// Standard output; a closed one (`| head`) is not an error: the files
/// are written either way.
fn say(text: &str) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    let _ = out.write_all(text.as_bytes()).and_then(|()| out.flush());
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failed_write_leaves_no_folder_it_made() {
        let base = tempfile::tempdir().unwrap();
        let deep = base.path().join("a").join("b");
        let r = in_new_folders(&deep, || bail!("disk full"));
        assert!(r.is_err());
        assert!(!base.path().join("a").exists(), "left a folder behind");
        // A folder that was there stays, with what it holds.
        std::fs::create_dir(base.path().join("kept")).unwrap();
        let inside = base.path().join("kept").join("new");
        assert!(in_new_folders(&inside, || bail!("disk full")).is_err());
        assert!(base.path().join("kept").is_dir() && !inside.exists());
        // A success keeps them.
        in_new_folders(&deep, || Ok(())).unwrap();
        assert!(deep.is_dir());
    }
}
