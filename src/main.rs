//! The `meshstyle` command line: parses arguments and hands over to meshstyle-app.

use std::process::ExitCode;

use clap::{Parser, Subcommand};
use meshstyle_app::info::InfoReport;
use meshstyle_geom::io::Sampling;

/// Neural style transfer for static and animated triangle meshes
/// (Haetinger et al., SIGGRAPH 2024).
#[derive(Parser, Debug)]
#[command(name = "meshstyle", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Stylize a mesh or sequence with a style image (not built yet).
    Stylize,
    /// Render a mesh from one view or a contact sheet of views (not built yet).
    Render,
    /// Open the interactive preview (not built yet).
    View,
    /// Print counts, defects, bounding box, area and volume of a mesh or sequence.
    Info {
        /// A mesh (.obj, .ply, .gltf, .glb), a sequence pattern (cloth_%04d.obj) or a glob
        /// (quote it: 'liquid_*.obj').
        file: String,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
        /// Sample glTF animations at this frame rate instead of at their keyframes.
        #[arg(long, value_name = "FPS")]
        fps: Option<f32>,
    },
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Info { file, json, fps } => {
            let sampling = match fps {
                Some(fps) if fps.is_finite() && fps > 0.0 => Sampling::FrameRate(fps),
                Some(fps) => anyhow::bail!("--fps must be a positive number, got {fps}"),
                None => Sampling::Keyframes,
            };
            let report = InfoReport::load(&file, sampling)?;
            print!(
                "{}",
                if json {
                    report.to_json() + "\n"
                } else {
                    report.to_text()
                }
            );
            Ok(())
        }
        Command::Stylize => anyhow::bail!("`meshstyle stylize` is not built yet (see issue 5)"),
        Command::Render => anyhow::bail!("`meshstyle render` is not built yet (see issue 3)"),
        Command::View => anyhow::bail!("`meshstyle view` is not built yet"),
    }
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("error: {error:#}");
            ExitCode::FAILURE
        }
    }
}
