//! The `meshstyle` command line: parses arguments and hands over to meshstyle-app.

use std::process::ExitCode;

use std::path::PathBuf;

use clap::{Parser, Subcommand, ValueEnum};
use meshstyle_app::info::InfoReport;
use meshstyle_app::render::{Backend, Framing, render_to_png};
use meshstyle_geom::camera::ViewDirection;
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
    /// Render a mesh from one view, or a contact sheet of Poisson-sampled views, to PNG.
    Render {
        /// A mesh, sequence pattern or glob (its first frame is rendered).
        file: String,
        /// The PNG to write.
        #[arg(long, value_name = "PNG")]
        out: PathBuf,
        /// Image width and height of each view, in pixels.
        #[arg(long, default_value_t = 512)]
        size: u32,
        /// Azimuth of the view in degrees (0 looks from +Z, 90 from +X; Y is up).
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
        azimuth: f32,
        /// Elevation of the view in degrees (90 looks from above).
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
        elevation: f32,
        /// Render a contact sheet of this many Poisson-disk views instead of one view.
        #[arg(long, value_name = "N", conflicts_with_all = ["azimuth", "elevation"])]
        views: Option<usize>,
        /// Seed of the Poisson views.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Which implementation renders.
        #[arg(long, value_enum, default_value_t = BackendArg::Auto)]
        backend: BackendArg,
    },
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

/// `--backend` values.
#[derive(Clone, Copy, Debug, ValueEnum)]
enum BackendArg {
    Cpu,
    Gpu,
    /// The GPU with a hardware adapter, else the CPU.
    Auto,
}

impl From<BackendArg> for Backend {
    fn from(arg: BackendArg) -> Self {
        match arg {
            BackendArg::Cpu => Self::Cpu,
            BackendArg::Gpu => Self::Gpu,
            BackendArg::Auto => Self::Auto,
        }
    }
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
        Command::Render {
            file,
            out,
            size,
            azimuth,
            elevation,
            views,
            seed,
            backend,
        } => {
            let framing = match views {
                Some(views) => Framing::Sheet { views, seed },
                None => Framing::Single(ViewDirection::new(azimuth, elevation)),
            };
            let device = render_to_png(&file, &out, size, framing, backend.into())?;
            eprintln!("wrote {} (rendered on {device})", out.display());
            Ok(())
        }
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
