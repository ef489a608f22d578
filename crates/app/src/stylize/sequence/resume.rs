//! What `--resume` checks: report.json's settings against this run's, and the record of a
//! frame kept from an earlier run.

use anyhow::{Context, Result, bail};

use crate::stylize::Options;
use crate::stylize::config::Config;
use crate::stylize::stamp::FrameStamp;

use super::report::StyleName;
use super::shot::Loaded;

/// Refuses to resume into an output directory whose report.json (of the run that wrote its
/// frames) names another style (path or pixels), seed, configuration, mask, orientation field
/// or weights: its frames would be kept beside frames made another way. A report.json that is
/// not a report is refused too. Without one, each frame's stamp still checks it.
pub(super) fn check_resumable(options: &Options, config: &Config, style: &StyleName) -> Result<()> {
    let path = options.out.join("report.json");
    let bytes = match std::fs::read(&path) {
        Ok(bytes) => bytes,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => bail!("--resume: cannot read {}: {e}", path.display()),
    };
    let earlier = serde_json::from_slice::<serde_json::Value>(&bytes)
        .ok()
        // A report names its config; another JSON object (`{"x": 1}`) is no report.
        .filter(|report| {
            report
                .get("config")
                .is_some_and(serde_json::Value::is_object)
        })
        .with_context(|| {
            format!(
                "--resume: {} is not a report of meshstyle's; remove it or give another --out",
                path.display()
            )
        })?;
    // A key an earlier report lacks was unset then (reports before `fps` have none).
    let unset = serde_json::Value::Null;
    let differing: Vec<String> = resume_settings(options, config, style)?
        .iter()
        .filter(|(key, value)| earlier.get(key).unwrap_or(&unset) != value)
        .map(|(key, value)| differing_setting(key, value, earlier.get(key)))
        .collect();
    if !differing.is_empty() {
        bail!(
            "--resume: {} says its frames were made with another {}; resume with the same \
             settings, or give another --out",
            path.display(),
            differing.join(" and ")
        );
    }
    Ok(())
}

/// The settings report.json records that a frame's output depends on, as it records them.
pub(super) fn resume_settings(
    options: &Options,
    config: &Config,
    style: &StyleName,
) -> Result<Vec<(&'static str, serde_json::Value)>> {
    let steering = crate::stylize::Steering::of(options);
    Ok(vec![
        ("style", serde_json::json!(style.name)),
        ("style_pixels", serde_json::json!(style.pixels)),
        ("seed", serde_json::json!(options.seed)),
        // Through text, as the report was written: a float's JSON value differs from its text's.
        (
            "config",
            serde_json::from_slice(&serde_json::to_vec(config)?)?,
        ),
        ("mask", serde_json::json!(steering.mask)),
        ("orientation", serde_json::json!(steering.orientation)),
        ("weights", serde_json::json!(steering.weights)),
        ("fps", serde_json::json!(steering.fps)),
    ])
}

/// A setting of report.json's that differs from this run's, as the refusal names it: the
/// config with the keys that differ.
fn differing_setting(
    key: &str,
    now: &serde_json::Value,
    earlier: Option<&serde_json::Value>,
) -> String {
    match (
        key,
        now.as_object(),
        earlier.and_then(serde_json::Value::as_object),
    ) {
        ("style_pixels", ..) => "style image (the file at that path holds other pixels)".into(),
        ("config", Some(now), Some(earlier)) => {
            let keys: Vec<&str> = now
                .iter()
                .filter(|(k, v)| earlier.get(*k) != Some(*v))
                .map(|(k, _)| k.as_str())
                .collect();
            format!("config ({})", keys.join(", "))
        }
        _ => key.to_string(),
    }
}

/// The warning for a run whose first frame t > 0 is stylized without temporal coherency,
/// because frame t − 1 has no output in `options.out` to couple it to (Eq. 5–6). With
/// `--resume`, a first frame whose stamp says it was made uncoupled is taken as kept (the run
/// checks the rest of the stamp, and that it reads back, only when it reaches it).
pub(super) fn uncoupled_start(
    options: &Options,
    loaded: &Loaded,
    config: &Config,
    resume: bool,
) -> Option<String> {
    let start = *loaded.range.start();
    let previous = start.checked_sub(1)?;
    // Kept only where its stamp says it was made uncoupled too.
    let kept = resume
        && FrameStamp::read(&loaded.output(&options.out, start))
            .is_some_and(|s| s.made_from.coupled_to.is_none());
    let before = loaded.output(&options.out, previous);
    (config.temporal_alpha > 0.0 && !before.is_file() && !kept).then(|| {
        format!(
            "frame {start} is stylized without temporal coherency: frame {previous}'s output, \
             {}, is not there to couple it to; stylize the frames before it first (from frame 0) \
             for a coherent shot",
            before.display()
        )
    })
}
