//! Helpers shared by the binary's end-to-end test crates (`cli.rs`, `viewer.rs`).

use std::path::{Path, PathBuf};

/// The path of `assets/RELATIVE` in this checkout.
pub fn asset(relative: &str) -> String {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("assets")
        .join(relative)
        .display()
        .to_string()
}

/// A finished `stylize` wrote its four outputs into `out`: the stylized mesh `mesh_file`,
/// `report.json`, `preview.png` and `loss.png`. `context` (the run's stderr) goes with a failure.
pub fn assert_stylize_outputs(out: &Path, mesh_file: &str, context: &str) {
    for name in [mesh_file, "report.json", "preview.png", "loss.png"] {
        assert!(
            out.join(name).is_file(),
            "{name} missing in {}: {context}",
            out.display()
        );
    }
}
