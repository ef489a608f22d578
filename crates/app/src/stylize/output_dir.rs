//! The run's output directory: made before any work starts, so that an unwritable `--out`
//! fails at once, and taken away again when the run fails or is stopped before it has written
//! anything there, so that no empty folder is left behind.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use anyhow::{Context, Result, bail};

/// Creates `out` (and its parents) and tries a file in it.
pub(super) fn create(out: &Path) -> Result<()> {
    if out.exists() && !out.is_dir() {
        bail!(
            "the output directory {} is a file, not a directory",
            out.display()
        );
    }
    std::fs::create_dir_all(out)
        .with_context(|| format!("cannot create the output directory {}", out.display()))?;
    // A directory that exists but cannot be written to must fail now, not after the run.
    let probe = out.join(format!(".meshstyle-probe{}", std::process::id()));
    std::fs::write(&probe, b"")
        .with_context(|| format!("cannot write in the output directory {}", out.display()))?;
    std::fs::remove_file(&probe)
        .with_context(|| format!("cannot write in the output directory {}", out.display()))
}

/// The report and pictures a one-mesh run writes beside its mesh.
pub(super) const MESH_RUN_OUTPUTS: [&str; 3] = ["report.json", "preview.png", "loss.png"];

/// The report and pictures a sequence run writes beside its frames.
pub(super) const SEQUENCE_RUN_OUTPUTS: [&str; 3] = ["report.json", "preview.png", "preview.gif"];

/// Refuses, before any work, an output whose place a folder takes: the run's `fixed` outputs
/// in `out` ([`MESH_RUN_OUTPUTS`] or [`SEQUENCE_RUN_OUTPUTS`]) and its mesh `outputs` (found
/// when the file was written, it cost the whole run).
pub(super) fn check_not_folders(
    out: &Path,
    fixed: &[&str],
    outputs: impl IntoIterator<Item = PathBuf>,
) -> Result<()> {
    let fixed = fixed.iter().map(|name| out.join(name));
    match fixed.chain(outputs).find(|path| path.is_dir()) {
        Some(path) => bail!(
            "{}: a folder has the name of a file the run writes; move it or choose another --out",
            path.display()
        ),
        None => Ok(()),
    }
}

/// Refuses `inputs` (what each is, and its path) that the run would overwrite in `out`.
pub(super) fn check_inputs_kept<'a>(
    out: &Path,
    inputs: impl IntoIterator<Item = (&'a str, &'a Path)>,
) -> Result<()> {
    for (what, path) in inputs {
        let Ok(input) = path.canonicalize() else {
            continue;
        };
        // Either kind of run's: an input is kept whichever runs next in the folder.
        let written_over = (MESH_RUN_OUTPUTS.into_iter())
            .chain(SEQUENCE_RUN_OUTPUTS)
            .find(|name| out.join(name).canonicalize().is_ok_and(|o| o == input));
        if let Some(name) = written_over {
            bail!(
                "{}: the {what} would be overwritten by the run's {name}; choose another --out",
                path.display()
            );
        }
    }
    Ok(())
}

/// For each run in progress, the folders it may make for its outputs that did not exist
/// before, innermost first: removed where they are still empty when the process quits at once
/// (a second Ctrl-C, [`remove_new_empty_folders`]).
static NEW_FOLDERS: Mutex<Vec<Vec<PathBuf>>> = Mutex::new(Vec::new());

/// Runs `work`, which may [`create`] `out`. Where it fails, the folders of `out` that did not
/// exist before and are still empty are removed, innermost first.
pub(super) fn tidied_on_failure<T>(out: &Path, work: impl FnOnce() -> Result<T>) -> Result<T> {
    let missing: Vec<PathBuf> = out
        .ancestors()
        .take_while(|dir| !dir.as_os_str().is_empty() && !dir.exists())
        .map(Path::to_path_buf)
        .collect();
    new_folders().push(missing.clone());
    let result = work();
    if result.is_err() {
        remove_empty(&missing);
    }
    let mut registered = new_folders();
    if let Some(k) = registered.iter().position(|folders| *folders == missing) {
        registered.swap_remove(k);
    }
    result
}

/// [`NEW_FOLDERS`], locked (a panic elsewhere while it was held leaves it usable).
fn new_folders() -> std::sync::MutexGuard<'static, Vec<Vec<PathBuf>>> {
    NEW_FOLDERS.lock().unwrap_or_else(|e| e.into_inner())
}

/// Removes `folders`, innermost first, while they are empty: `remove_dir` refuses a folder
/// with anything in it, so what a run wrote stays.
fn remove_empty(folders: &[PathBuf]) {
    for dir in folders {
        if std::fs::remove_dir(dir).is_err() {
            break;
        }
    }
}

/// Removes the folders the runs in progress made for their outputs where they are still empty:
/// a process that quits at once leaves no empty output folder either.
pub fn remove_new_empty_folders() {
    new_folders()
        .iter()
        .for_each(|folders| remove_empty(folders));
}

#[cfg(test)]
mod tests {
    use super::*;

    fn failing(out: &Path, write: bool) -> Result<()> {
        create(out)?;
        if write {
            std::fs::write(out.join("done.txt"), b"finished")?;
        }
        bail!("the run failed")
    }

    #[test]
    fn a_failed_run_takes_away_the_empty_folders_it_made() {
        let root = tempfile::tempdir().unwrap();
        let out = root.path().join("a/b/c");
        assert!(tidied_on_failure(&out, || failing(&out, false)).is_err());
        assert!(!root.path().join("a").exists());
        assert!(root.path().exists());
    }

    #[test]
    fn a_failed_run_keeps_what_it_wrote_and_folders_that_were_there() {
        let root = tempfile::tempdir().unwrap();
        let out = root.path().join("a/b");
        assert!(tidied_on_failure(&out, || failing(&out, true)).is_err());
        assert!(out.join("done.txt").is_file());

        let existing = root.path().join("existing");
        std::fs::create_dir(&existing).unwrap();
        assert!(tidied_on_failure(&existing, || failing(&existing, false)).is_err());
        assert!(existing.is_dir());
    }

    #[test]
    fn a_finished_run_keeps_its_folder_even_when_empty() {
        let root = tempfile::tempdir().unwrap();
        let out = root.path().join("new");
        tidied_on_failure(&out, || create(&out)).unwrap();
        assert!(out.is_dir());
    }
}
