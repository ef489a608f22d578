//! Render-farm scripts: a sequence's frames are sequential (each frame's coherency reads the
//! previous frame's output), so the farm's unit is a chunk of frames run one after the other,
//! and independent shots run side by side as separate jobs.

use std::ops::RangeInclusive;
use std::path::Path;

/// A Slurm batch script stylizing `frames` of a sequence in chunks of `chunk` frames: a job
/// array with one task per chunk, throttled to one task at a time (`%1`), each task running
/// `binary stylize STYLIZE_ARGS --frames FIRST..LAST --resume` in `workdir` (where relative
/// paths in the arguments start), so that a failed or cancelled chunk can simply be submitted
/// again. Slurm writes each task's log into `log_dir`.
pub fn slurm_script(
    binary: &Path,
    stylize_args: &[String],
    frames: RangeInclusive<usize>,
    chunk: usize,
    job_name: &str,
    workdir: &Path,
    log_dir: &Path,
) -> String {
    let chunk = chunk.max(1);
    let (first, last) = (*frames.start(), *frames.end());
    let tasks = (last - first) / chunk + 1;
    // A chunk longer than the frames holds them all; the last may hold fewer.
    let count = last - first + 1;
    let chunk_frames = chunk.min(count);
    let chunks = crate::words::agreeing(tasks, ["chunk"], ["chunks"])[0];
    let frames_each = crate::words::agreeing(chunk_frames, ["frame"], ["frames"])[0];
    let last_chunk = match count % chunk_frames {
        0 => String::new(),
        rest => format!(" (the last of {rest})"),
    };
    let command: Vec<String> = std::iter::once(binary.display().to_string())
        .chain(std::iter::once("stylize".to_string()))
        .chain(stylize_args.iter().cloned())
        .map(|arg| shell_quote(&arg))
        .collect();
    format!(
        "#!/usr/bin/env bash\n\
         # meshstyle: frames {first}..{last} in {tasks} {chunks} of {chunk_frames} {frames_each}{last_chunk}, one at a time.\n\
         #SBATCH --job-name={name}\n\
         #SBATCH --array=0-{max}%1\n\
         #SBATCH --output={logs}/{pattern_name}-%A_%a.log\n\
         set -euo pipefail\n\
         cd {workdir}\n\
         task=${{SLURM_ARRAY_TASK_ID:?run this script with sbatch (or set SLURM_ARRAY_TASK_ID)}}\n\
         first=$(( {first} + task * {chunk} ))\n\
         last=$(( first + {chunk} - 1 ))\n\
         if (( last > {last} )); then last={last}; fi\n\
         exec {command} --frames \"$first..$last\" --resume\n",
        name = shell_quote(job_name),
        pattern_name = shell_quote(&job_name.replace('%', "%%")),
        max = tasks - 1,
        // Slurm expands `%` in --output (`%A`, `%a`, `%x`, …): a literal one is `%%`.
        logs = shell_quote(&log_dir.display().to_string().replace('%', "%%")),
        workdir = shell_quote(&workdir.display().to_string()),
        command = command.join(" "),
    )
}

/// `text` as one shell word: single-quoted, with each `'` closed, escaped and reopened.
fn shell_quote(text: &str) -> String {
    if !text.is_empty()
        && text
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./=:%".contains(c))
    {
        return text.to_string();
    }
    format!("'{}'", text.replace('\'', r"'\''"))
}

#[cfg(test)]
mod tests {
    use super::slurm_script;
    use std::path::Path;

    /// The script's first comment counts its chunks in words that agree ("1 chunks" was said).
    #[test]
    fn the_script_counts_its_chunks() {
        let script = |frames, chunk| {
            let (binary, dir) = (Path::new("/bin/meshstyle"), Path::new("/work"));
            slurm_script(binary, &[], frames, chunk, "shot", dir, dir)
        };
        assert!(script(0..=39, 1000).contains("frames 0..39 in 1 chunk of 40 frames,"));
        assert!(script(0..=5, 2).contains("frames 0..5 in 3 chunks of 2 frames,"));
        assert!(script(0..=5, 1).contains("in 6 chunks of 1 frame,"));
        assert!(script(0..=59, 7).contains("in 9 chunks of 7 frames (the last of 4),"));
    }
}
