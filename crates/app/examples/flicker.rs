//! Flicker of a stylized sequence: the mean over frames t of
//! mean_v |d_t − T(d_{t−1})| / mean_v |d_t|, with d_t the per-vertex displacement of frame t's
//! output from its input and T the transport of Eq. 6 (the identity with constant topology;
//! Shepard interpolation from the previous frame's vertices, traced back by the velocities,
//! when the vertices change).
//!
//! ```sh
//! cargo run --release -p meshstyle-app --example flicker -- 'frames/cloth_%04d.obj' OUT_DIR
//! ```
//!
//! Each output is `OUT_DIR/<input file name>`; frames without an output are skipped. Where the
//! run refined the frames (`subdivide`), each input is Loop-subdivided as the run did until its
//! vertex count is the output's.

use anyhow::{Context, Result, bail};
use glam::Vec3;
use meshstyle_geom::Mesh;
use meshstyle_geom::io::{read_mesh, sequence};
use meshstyle_geom::shepard::ShepardInterpolator;
use meshstyle_geom::subdivision::{SharpFeatures, loop_subdivide_with};
use meshstyle_geom::transport::{semi_lagrangian, velocities};

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [pattern, out] = args.as_slice() else {
        bail!("usage: flicker INPUT_PATTERN OUTPUT_DIR");
    };
    let mut previous: Option<(Mesh, Vec<Vec3>)> = None;
    let mut ratios = Vec::new();
    let paths = sequence::resolve(pattern)?;
    let inputs = paths
        .iter()
        .map(|path| read_mesh(path))
        .collect::<Result<Vec<_>, _>>()?;
    // As `stylize` refines a shot: with the first frame's sharp features when all frames share
    // its topology, each frame's own otherwise.
    let shared = inputs
        .windows(2)
        .all(|pair| pair[0].same_topology(&pair[1]))
        .then(|| SharpFeatures::of(&inputs[0]));
    for (path, input) in paths.iter().zip(inputs) {
        let name = path.file_name().context("a file name")?;
        let output = std::path::Path::new(out).join(name);
        if !output.is_file() {
            previous = None;
            continue;
        }
        let stylized = read_mesh(&output)?;
        let features = shared.clone().unwrap_or_else(|| SharpFeatures::of(&input));
        let input = refined_like(input, features, &stylized)
            .with_context(|| output.display().to_string())?;
        let displacement = difference(&stylized.positions, &input.positions);
        if let Some((before, before_displacement)) = &previous {
            let carried = transported(before, before_displacement, &input)?;
            let change = mean_length(&difference(&displacement, &carried));
            let ratio = change / mean_length(&displacement);
            println!("{}: change {:.1}%", name.to_string_lossy(), 100.0 * ratio);
            ratios.push(ratio);
        }
        previous = Some((input, displacement));
    }
    if ratios.is_empty() {
        bail!("no two consecutive frames have outputs in {out}");
    }
    let flicker = ratios.iter().sum::<f32>() / ratios.len() as f32;
    println!(
        "flicker {:.1}% over {} frame pairs",
        100.0 * flicker,
        ratios.len()
    );
    Ok(())
}

/// `input` Loop-subdivided, keeping `features`, until it has as many vertices as `stylized` (as
/// `subdivide` refines each frame before stylizing it).
fn refined_like(mut input: Mesh, mut features: SharpFeatures, stylized: &Mesh) -> Result<Mesh> {
    while input.positions.len() < stylized.positions.len() {
        let (finer, finer_features) = loop_subdivide_with(&input, &features);
        if finer.positions.len() == input.positions.len() {
            break;
        }
        (input, features) = (finer, finer_features);
    }
    if input.positions.len() != stylized.positions.len() {
        bail!("other vertices than its input, refined or not");
    }
    Ok(input)
}

/// T(d_{t−1}) on `frame`'s vertices.
fn transported(previous: &Mesh, displacement: &[Vec3], frame: &Mesh) -> Result<Vec<Vec3>> {
    let (velocity, _) = velocities(frame, Some(previous));
    if frame.same_topology(previous) {
        return Ok(displacement.to_vec());
    }
    let interpolator = ShepardInterpolator::new(&previous.positions)?;
    Ok(semi_lagrangian(
        &interpolator,
        displacement,
        &frame.positions,
        &velocity,
        1.0,
    )?)
}

fn difference(a: &[Vec3], b: &[Vec3]) -> Vec<Vec3> {
    a.iter().zip(b).map(|(a, b)| *a - *b).collect()
}

fn mean_length(v: &[Vec3]) -> f32 {
    v.iter().map(|d| d.length()).sum::<f32>() / v.len().max(1) as f32
}
