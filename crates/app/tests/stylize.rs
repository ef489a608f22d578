//! `meshstyle stylize` end to end on the `tiny` preset: the loss falls in every level, on the
//! CPU and on the GPU backend (lavapipe in CI: without an adapter the GPU test fails with the
//! message saying how to get one); vertex counts, finiteness, reproducibility, masks, the
//! colour stage with palette matching, and the config rules.

use std::path::Path;

use meshstyle_app::render::Backend;
use meshstyle_app::style_image::default_style;
use meshstyle_app::stylize::config::{
    Config, PRESETS, SequenceFraming, Stage, Subdivide, apply_toml, preset,
};
use meshstyle_app::stylize::optimize::{Flow, Progress};
use meshstyle_app::stylize::palette::oklab;
use meshstyle_app::stylize::progress::Mode;
use meshstyle_app::stylize::stage::MeshState;
use meshstyle_app::stylize::views::Framing;
use meshstyle_app::stylize::{
    MaskSource, Options, Summary, check_limits, load_mesh, run, run_observed,
};
use meshstyle_geom::io::{Format, Sampling, read_mesh, write_mesh};
use meshstyle_geom::measure::enclosed_volume;
use meshstyle_geom::subdivision::{SharpFeatures, mean_edge_length};
use meshstyle_geom::weld::Welding;
use meshstyle_geom::winding::Winding;
use meshstyle_geom::{Mesh, shapes};

fn options(out: &Path) -> Options {
    Options {
        mesh: None,
        style: None,
        out: out.to_path_buf(),
        preset: "tiny".into(),
        config: None,
        seed: 0,
        backend: Backend::Cpu,
        mask: None,
        stages: None,
        loss: None,
        format: None,
        weights: None,
        subdivide: None,
        style_scale: None,
        palette_matching: true,
        orientation: None,
        sampling: Sampling::Keyframes,
        progress: Mode::Quiet,
    }
}

/// The finest level's evaluation loss falls, and no level's rises by more than 0.5%. tiny's
/// coarse level (8 iterations at λ 5 with a fifth of the vertices pinned) moves its loss by
/// −0.6% to +0.1% over seeds 0–5, within the noise of its random views; the finest level
/// falls by 1.7–2.6% for each of them.
fn check_levels_descend(summary: &Summary) {
    let levels = &summary.level_losses;
    for (level, (before, after)) in levels.iter().enumerate() {
        assert!(
            *after < before * 1.005,
            "level {}: loss {before} → {after}",
            level + 1
        );
    }
    let (before, after) = levels.last().expect("a level ran");
    assert!(after < before, "the finest level: loss {before} → {after}");
}

/// The report.json a run wrote to `out`.
fn report(out: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap()
}

/// The embedded default mesh, as `stylize` reads it.
fn embedded_spot() -> Mesh {
    meshstyle_geom::io::obj::parse(meshstyle_app::stylize::DEFAULT_MESH, Path::new("spot.obj"))
        .unwrap()
}

fn output_mesh(summary: &Summary) -> Mesh {
    let mesh = read_mesh(&summary.mesh_path).unwrap();
    assert!(mesh.positions.iter().all(|p| p.is_finite()), "no NaN");
    mesh
}

#[test]
fn tiny_on_the_cpu_descends_and_is_reproducible() {
    let dir = tempfile::tempdir().unwrap();
    let first = run(&options(&dir.path().join("a"))).unwrap();
    check_levels_descend(&first);
    let a = output_mesh(&first);
    assert_eq!(a.positions.len(), 2930);
    let second = run(&options(&dir.path().join("b"))).unwrap();
    assert_eq!(
        a,
        output_mesh(&second),
        "the same seed gives the same output"
    );
    let mut other = options(&dir.path().join("c"));
    other.seed = 1;
    assert_ne!(
        a,
        output_mesh(&run(&other).unwrap()),
        "another seed, another output"
    );
}

/// The cotangent Laplacian (config `laplacian`) runs and descends as the combinatorial does, to
/// another result, and report.json records it.
#[test]
fn the_cotangent_laplacian_descends_too() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("cot.toml");
    std::fs::write(&config, "laplacian = \"cotangent\"\n").unwrap();
    let mut options = options(&dir.path().join("cot"));
    options.config = Some(config);
    let summary = run(&options).unwrap();
    check_levels_descend(&summary);
    assert_eq!(report(&options.out)["config"]["laplacian"], "cotangent");
    let combinatorial = run(&self::options(&dir.path().join("comb"))).unwrap();
    assert_ne!(output_mesh(&summary), output_mesh(&combinatorial));
}

#[test]
fn tiny_on_the_gpu_descends() {
    let dir = tempfile::tempdir().unwrap();
    // Up to relu3_1, two held-out views and the evaluations at the levels' ends only, to keep
    // lavapipe's share short.
    let config = dir.path().join("gpu.toml");
    std::fs::write(
        &config,
        "layers = [\"relu2_1\", \"relu3_1\"]\nheld_out_views = 2\nevaluation_points = 1\n",
    )
    .unwrap();
    let mut options = options(&dir.path().join("out"));
    options.backend = Backend::Gpu;
    options.config = Some(config);
    let summary = run(&options).unwrap_or_else(|e| {
        panic!("{e:#}\nRun the tests with scripts/test: it installs a software adapter")
    });
    assert!(!summary.backend.starts_with("CPU"), "{}", summary.backend);
    // A software adapter (lavapipe here, Cpu in its description) is warned about.
    let report = report(&dir.path().join("out"));
    let warned = report["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .any(|w| w.as_str().unwrap().contains("runs on a software adapter"));
    assert_eq!(warned, summary.backend.ends_with(", Cpu)"), "{report}");
    // Mesa's software adapters (lavapipe and llvmpipe name their device llvmpipe) are that.
    assert!(warned || !summary.backend.contains("llvmpipe"), "{report}");
    check_levels_descend(&summary);
    assert_eq!(output_mesh(&summary).positions.len(), 2930);
}

#[test]
fn fully_masked_vertices_do_not_move() {
    let dir = tempfile::tempdir().unwrap();
    let input = embedded_spot();
    // The front half (z > 0) keeps the input; a smooth ramp around z = 0.
    let weights: Vec<f32> = input
        .positions
        .iter()
        .map(|p| (p.z * 10.0 + 0.5).clamp(0.0, 1.0))
        .collect();
    let mask = dir.path().join("mask.txt");
    let text: String = weights.iter().map(|w| format!("{w}\n")).collect();
    std::fs::write(&mask, text).unwrap();
    let mut options = options(&dir.path().join("out"));
    options.mask = Some(MaskSource::File(mask));
    // Colours too, through the palette matching after the colour stage.
    options.stages = Some(vec![Stage::Displacement, Stage::Color]);
    let output = output_mesh(&run(&options).unwrap());
    let colors = output
        .colors
        .as_ref()
        .expect("the colour stage writes colours");
    let (mut moved_free, mut recoloured_free) = (0, 0);
    for (v, w) in weights.iter().enumerate() {
        let (p, q) = (input.positions[v], output.positions[v]);
        let grey = glam::Vec3::splat(0.8);
        if *w == 1.0 {
            assert!(
                (p - q).length() < 1e-6,
                "a pinned vertex moved from {p} to {q}"
            );
            assert!(
                (colors[v] - grey).abs().max_element() < 1e-3,
                "a pinned vertex's colour became {}",
                colors[v]
            );
        } else if *w == 0.0 {
            moved_free += usize::from((p - q).length() > 1e-4);
            recoloured_free += usize::from((colors[v] - grey).abs().max_element() > 1e-2);
        }
    }
    assert!(
        moved_free > 100 && recoloured_free > 100,
        "only {moved_free} unmasked vertices moved and {recoloured_free} recoloured"
    );
}

/// A mask of weight 1 everywhere changes nothing, and says so (it ran without a word).
#[test]
fn a_mask_that_keeps_every_vertex_is_warned_about() {
    let dir = tempfile::tempdir().unwrap();
    let mask = dir.path().join("ones.txt");
    std::fs::write(&mask, "1\n".repeat(embedded_spot().positions.len())).unwrap();
    let mut options = options(&dir.path().join("out"));
    options.mask = Some(MaskSource::File(mask));
    let summary = run(&options).unwrap();
    let report = report(&options.out);
    let warned = report["warnings"].as_array().unwrap().iter();
    let warned = warned
        .filter_map(|w| w.as_str())
        .any(|w| w.contains("weight 1 at every vertex"));
    assert!(warned, "{report}");
    assert_eq!(output_mesh(&summary).positions, embedded_spot().positions);
}

/// A partial weight keeps a share of the change: a uniform 0.5 used to leave 0.6% of it, as
/// the parameters were pulled halfway back at every step.
#[test]
fn a_partial_mask_weight_keeps_a_share_of_the_change() {
    let dir = tempfile::tempdir().unwrap();
    let input = embedded_spot();
    let mean_change = |mask: Option<f32>| {
        let mut options = options(&dir.path().join(format!("{mask:?}")));
        if let Some(w) = mask {
            let path = dir.path().join("half.txt");
            std::fs::write(&path, format!("{w}\n").repeat(input.positions.len())).unwrap();
            options.mask = Some(MaskSource::File(path));
        }
        let output = output_mesh(&run(&options).unwrap());
        let total: f32 = input
            .positions
            .iter()
            .zip(&output.positions)
            .map(|(p, q)| p.distance(*q))
            .sum();
        total / input.positions.len() as f32
    };
    let (free, half) = (mean_change(None), mean_change(Some(0.5)));
    let share = half / free;
    assert!(
        (0.25..0.75).contains(&share),
        "weight 0.5 kept {share} of the change"
    );
}

/// A triangle soup (a vertex per face corner, as STL-style exporters write) is welded back
/// into one closed surface before stylizing, a vertex no triangle uses (far away, where it
/// would shrink the mesh in every view) is dropped, and a mask file of the soup's vertices
/// follows: the result is the sphere's vertices, with no boundary, and the pinned half kept.
#[test]
fn a_triangle_soup_is_welded_unused_vertices_dropped_and_its_mask_follows() {
    let dir = tempfile::tempdir().unwrap();
    let sphere = shapes::icosphere(3);
    let corners: Vec<u32> = sphere.triangles.iter().flatten().copied().collect();
    let mut soup = Mesh::new(
        corners
            .iter()
            .map(|&v| sphere.positions[v as usize])
            .collect(),
        (0..sphere.triangles.len() as u32)
            .map(|t| [3 * t, 3 * t + 1, 3 * t + 2])
            .collect(),
    );
    soup.positions.push(glam::Vec3::splat(100.0));
    let mesh = dir.path().join("soup.obj");
    write_mesh(&mesh, &soup, Format::Obj).unwrap();
    let pinned = |p: &glam::Vec3| p.y > 0.3;
    let text: String = soup
        .positions
        .iter()
        .map(|p| if pinned(p) { "1\n" } else { "0\n" })
        .collect();
    let mask = dir.path().join("mask.txt");
    std::fs::write(&mask, text).unwrap();
    let mut options = options(&dir.path().join("out"));
    options.mesh = Some(mesh);
    options.mask = Some(MaskSource::File(mask));
    let summary = run(&options).unwrap();
    let n = sphere.positions.len();
    assert_eq!(summary.vertices_input, soup.positions.len());
    assert_eq!(summary.vertices_merged, soup.positions.len() - 1 - n);
    assert_eq!(summary.vertices_unused, 1);
    let output = output_mesh(&summary);
    assert_eq!(output.positions.len(), n);
    let stats = meshstyle_geom::stats::MeshStats::of(&output);
    assert_eq!(
        (stats.boundary_edges, stats.components),
        (0, 1),
        "one closed surface"
    );
    // Vertex i of the result is the welded soup's vertex i (the soup's first at its position).
    let welded = Welding::of(&soup).mesh(&soup);
    let (mut kept, mut moved) = (0, 0);
    for (p, q) in welded.positions.iter().zip(&output.positions) {
        if pinned(p) {
            assert_eq!(p, q, "a pinned vertex moved");
            kept += 1;
        } else {
            moved += usize::from((*p - *q).length() > 1e-4);
        }
    }
    assert!(kept > 100 && moved > 100, "{kept} kept, {moved} moved");
}

/// A sphere with a patch wound the other way is optimised wound outwards (report.json's
/// volumes are the sphere's, positive) and written back in the input's winding: refined once,
/// the children of each flipped triangle come out flipped.
#[test]
fn a_patch_wound_the_other_way_is_optimised_outwards_and_written_back_as_it_was() {
    let dir = tempfile::tempdir().unwrap();
    let sphere = shapes::icosphere(3);
    let mut patched = sphere.clone();
    let mut flipped = 0;
    for tri in &mut patched.triangles {
        if sphere.positions[tri[0] as usize].x > 0.3 {
            tri.swap(1, 2);
            flipped += 1;
        }
    }
    let mesh = dir.path().join("patched.obj");
    write_mesh(&mesh, &patched, Format::Obj).unwrap();
    let mut options = options(&dir.path().join("out"));
    options.mesh = Some(mesh);
    options.subdivide = Some(Subdivide::Times(1));
    let summary = run(&options).unwrap();
    let report = report(&dir.path().join("out"));
    assert_eq!(report["triangles_rewound"], flipped);
    let sphere_volume = enclosed_volume(&sphere);
    let before = report["volume_before"].as_f64().unwrap();
    assert!(
        (before / sphere_volume - 1.0).abs() < 1e-4,
        "{before} vs {sphere_volume}"
    );
    let output = output_mesh(&summary);
    let rewound = Winding::of(&output);
    assert_eq!(
        rewound.flipped_count(),
        4 * flipped,
        "the input's winding kept"
    );
    let outward = enclosed_volume(&rewound.applied(&output));
    assert!(
        (outward / before - 1.0).abs() < 0.02,
        "{outward} vs {before}"
    );
}

/// A thin torus (tube radius 0.08 of the ring's): stochastic masks of 60% keep its volume
/// closer to the input's than no masks.
/// `tiny` on `mesh` with the TOML `config` (written as `NAME.toml`), into `dir/NAME`.
fn run_with_config(dir: &Path, mesh: &Path, name: &str, config: &str) -> Summary {
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, config).unwrap();
    let mut options = options(&dir.join(name));
    options.mesh = Some(mesh.to_path_buf());
    options.config = Some(path);
    run(&options).unwrap()
}

/// A thin torus (minor radius 0.08) written as `dir/torus.obj`.
fn thin_torus(dir: &Path) -> (Mesh, std::path::PathBuf) {
    let torus = shapes::torus(96, 24, 0.08);
    let path = dir.join("torus.obj");
    write_mesh(&path, &torus, Format::Obj).unwrap();
    (torus, path)
}

#[test]
fn stochastic_masks_conserve_volume_on_a_thin_mesh() {
    let dir = tempfile::tempdir().unwrap();
    let (torus, path) = thin_torus(dir.path());
    let volume = enclosed_volume(&torus);
    let change = |ratio: f32, name: &str| {
        let levels: String = preset("tiny")
            .unwrap()
            .levels
            .iter()
            .map(|l| {
                format!(
                    "{{ scale = {}, lambda = {}, learning_rate = 0.02, iterations = 8, mask_ratio = {ratio}, color_iterations = 0 }},",
                    l.scale, l.lambda
                )
            })
            .collect();
        // The masks alone: without the volume constraint or the thin parts' bound.
        let config =
            format!("keep_volume = false\nrelief_thickness_share = 0.0\nlevels = [{levels}]\n");
        let summary = run_with_config(dir.path(), &path, name, &config);
        (summary.volume_after.unwrap() - volume).abs() / volume
    };
    let (masked, free) = (change(0.6, "masked"), change(0.0, "free"));
    assert!(
        masked < free,
        "volume change with masks {masked}, without {free}"
    );
}

/// On a thin tube (a torus of minor radius 0.08: 0.16 thick), `tiny`'s 2 px bound is over a
/// third of the thickness; with the thickness share every vertex stays within 0.2 of it, and
/// without it the relief goes deeper.
#[test]
fn thin_parts_keep_their_relief_within_a_share_of_their_thickness() {
    let dir = tempfile::tempdir().unwrap();
    let (torus, path) = thin_torus(dir.path());
    let deepest = |share: f32, name: &str| {
        // Large steps, so that the relief reaches the bounds within tiny's few iterations.
        let levels = "{ scale = 0.75, lambda = 5.0, learning_rate = 0.02, iterations = 8, mask_ratio = 0.0, color_iterations = 0 }, \
                      { scale = 1.0, lambda = 0.5, learning_rate = 0.02, iterations = 8, mask_ratio = 0.0, color_iterations = 0 }";
        let config = format!("relief_thickness_share = {share}\nlevels = [{levels}]\n");
        let out = output_mesh(&run_with_config(dir.path(), &path, name, &config));
        out.positions
            .iter()
            .zip(&torus.positions)
            .map(|(p, q)| p.distance(*q))
            .fold(0.0, f32::max)
    };
    let bound = 0.2 * 0.16;
    let (shared, plain) = (deepest(0.2, "shared"), deepest(0.0, "plain"));
    assert!(
        shared <= bound * 1.02,
        "deepest relief {shared} beyond 0.2 of the thickness ({bound})"
    );
    assert!(
        plain > 1.5 * bound,
        "without the share the relief ({plain}) should go past it ({bound})"
    );
}

#[test]
fn the_colour_stage_matches_the_style_palette() {
    let dir = tempfile::tempdir().unwrap();
    let mut options = options(&dir.path().join("out"));
    options.stages = Some(vec![Stage::Color]);
    let output = output_mesh(&run(&options).unwrap());
    // report.json gives the rate the colour levels ran at, not the displacement's.
    let tiny = preset("tiny").unwrap();
    for level in report(&options.out)["levels"].as_array().unwrap() {
        assert_eq!(level["stage"], "color");
        let rate = level["learning_rate"].as_f64().unwrap() as f32;
        assert_eq!(rate, tiny.color_learning_rate, "{level}");
    }
    let colors = output.colors.expect("the colour stage writes colours");
    let mean = |cs: &mut dyn Iterator<Item = glam::Vec3>| {
        let (sum, n) = cs.fold((glam::Vec3::ZERO, 0), |(s, n), c| (s + oklab(c), n + 1));
        sum / n as f32
    };
    let style = default_style();
    let style_mean = mean(
        &mut style
            .pixels()
            .map(|p| glam::Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32) / 255.0),
    );
    let mesh_mean = mean(&mut colors.iter().copied());
    assert!(
        (style_mean - mesh_mean).abs().max_element() < 0.03,
        "{mesh_mean} vs {style_mean}"
    );
}

#[test]
fn every_preset_is_valid_and_configs_override_fields() {
    for name in PRESETS {
        preset(name).unwrap().validate().unwrap();
    }
    let spot = preset("spot").unwrap();
    assert_eq!(spot.resolution, 1000);
    assert_eq!(
        spot.levels.iter().map(|l| l.scale).collect::<Vec<_>>(),
        [0.4, 0.8, 1.5]
    );
    assert_eq!(
        spot.levels.iter().map(|l| l.lambda).collect::<Vec<_>>(),
        [20.0, 5.0, 1.0]
    );
    let overridden: Config =
        apply_toml(&spot, "resolution = 500\nloss = \"gram\"\n", "x.toml").unwrap();
    assert_eq!(overridden.resolution, 500);
    assert_eq!(overridden.levels, spot.levels);
    let unknown = apply_toml(&spot, "resolutoin = 5\n", "x.toml").unwrap_err();
    assert!(
        format!("{unknown:#}").contains("x.toml") && format!("{unknown:#}").contains("resolutoin")
    );
    let range = apply_toml(&spot, "orientation_rotations = 40\n", "y.toml").unwrap_err();
    assert!(
        format!("{range:#}").contains("orientation_rotations"),
        "{range:#}"
    );
    // A value of the wrong type is named by its key, even inside a table or array.
    let mistyped = "resolution = 512\nviews_per_iteration = \"two\"\n";
    let wrong = apply_toml(&spot, mistyped, "z.toml")
        .unwrap_err()
        .to_string();
    assert!(
        wrong.starts_with("z.toml: views_per_iteration: invalid type"),
        "{wrong}"
    );
    let nested = "levels = [{ scale = 1.0, lambda = \"x\", learning_rate = 0.01, iterations = 5, \
                  mask_ratio = 0.0, color_iterations = 0 }]\n";
    let wrong = apply_toml(&spot, nested, "z.toml").unwrap_err().to_string();
    assert!(
        wrong.starts_with("z.toml: level 1: lambda: invalid type"),
        "{wrong}"
    );
    let shot = apply_toml(&spot, "sequence_framing = \"shot\"\n", "s.toml").unwrap();
    assert_eq!(shot.sequence_framing, SequenceFraming::Shot);
    assert_eq!(spot.sequence_framing, SequenceFraming::Frame);
    let wrong = apply_toml(&spot, "sequence_framing = \"world\"\n", "s.toml")
        .unwrap_err()
        .to_string();
    assert!(
        wrong.starts_with("s.toml: sequence_framing: unknown variant") && wrong.contains("shot"),
        "{wrong}"
    );
}

/// Values out of their key's range are errors naming the file and the key, before any work:
/// they used to panic (a colour stage with no iterations), fail deep inside (a Cholesky of
/// I + λL at shape_scale 1e10), or run on silently (a learning rate of 1e30 left the mesh as
/// it was).
#[test]
fn out_of_range_config_values_are_errors_naming_the_key() {
    let draft = preset("draft").unwrap();
    let level = |key: &str| {
        let mut fields = vec![
            "scale = 1.0",
            "lambda = 1.0",
            "learning_rate = 0.002",
            "iterations = 4",
            "mask_ratio = 0.0",
            "color_iterations = 0",
        ];
        let name = key.split(" = ").next().unwrap();
        fields.retain(|f| !f.starts_with(&format!("{name} ")));
        fields.push(key);
        format!("levels = [{{ {} }}]\n", fields.join(", "))
    };
    let cases = [
        (
            format!("stages = [\"color\"]\n{}", level("color_iterations = 0")),
            "stages: the color stage has no iterations (color_iterations is 0 at every level)",
        ),
        (
            level("iterations = 0"),
            "the displacement stage has no iterations",
        ),
        (
            level("scale = nan"),
            "level 1: scale must be a finite number > 0, got NaN",
        ),
        (
            level("scale = -1.0"),
            "level 1: scale must be a finite number > 0",
        ),
        (
            level("scale = 1e30"),
            "level 1: the render size resolution × scale = 1.280e32 px must be between 16 and",
        ),
        (
            level("lambda = 1e12"),
            "level 1: lambda must be between 0 and 10000",
        ),
        (
            level("iterations = 1000000000000"),
            "level 1: iterations must be at most 1000000, got 1000000000000",
        ),
        (
            level("color_iterations = 2000000"),
            "level 1: color_iterations must be at most 1000000",
        ),
        (
            format!(
                "views_per_iteration = 64\n{}",
                level("iterations = 1000000")
            ),
            "the run would take 64000000 views",
        ),
        (
            level("learning_rate = 1e30"),
            "level 1: learning_rate must be > 0 and at most 1",
        ),
        (
            "style_scale = 1e9\n".into(),
            "style_scale must be > 0 and at most 16",
        ),
        (
            "shape_scale = 1e10\n".into(),
            "shape_scale must be between 0 and 1000 pixels",
        ),
        (
            "lambda_edge_pixels = 1e30\n".into(),
            "lambda_edge_pixels must be between 0 and 1000",
        ),
        (
            "color_learning_rate = 5.0\n".into(),
            "color_learning_rate must be > 0 and at most 1",
        ),
        (
            "evaluation_points = 0\n".into(),
            "evaluation_points must be at least 1",
        ),
        (
            "subdivide = -1\n".into(),
            "subdivide: expected a whole number of Loop steps",
        ),
        (
            "layers = [\"relu2_1\", \"relu3_1\", \"relu2_1\"]\n".into(),
            "layers: relu2_1 is listed twice",
        ),
        (
            "stages = [\"displacement\", \"color\", \"displacement\"]\n".into(),
            "stages: displacement is listed twice",
        ),
        (
            "elevation = [1.0, 2.0, 3.0]\n".into(),
            "elevation: expected two angles [low, high] in degrees, got 3 numbers",
        ),
    ];
    for (text, expected) in cases {
        let error = apply_toml(&draft, &text, "r.toml").unwrap_err();
        let error = format!("{error:#}");
        assert!(
            error.starts_with("r.toml") && error.contains(expected),
            "{text}: {error}"
        );
    }
}

/// The TOML example in README.md is a valid config.
#[test]
fn the_readme_config_example_is_valid() {
    let readme =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../README.md")).unwrap();
    let block = readme
        .split("```toml\n")
        .nth(1)
        .and_then(|rest| rest.split("```").next())
        .expect("README has a TOML example");
    let config = apply_toml(&preset("draft").unwrap(), block, "README.md").unwrap();
    assert_eq!(config.resolution, 256);
    assert_eq!(config.levels.len(), 2);
}

/// A mesh or render too large for the adapter is refused with the limit's name.
#[test]
fn work_beyond_the_adapters_limits_is_refused() {
    let mut limits = meshstyle_gpu::wgpu::Limits::downlevel_defaults();
    let triangles = shapes::icosphere(3).triangles.len();
    let config = preset("tiny").unwrap();
    check_limits(&limits, triangles, &config).unwrap();
    limits.max_storage_buffer_binding_size = 1000;
    let error = check_limits(&limits, triangles, &config)
        .unwrap_err()
        .to_string();
    assert!(
        error.contains("max_storage_buffer_binding_size of 1000"),
        "{error}"
    );
    // 64 px renders' relu1 takes 1 MiB; the style at twice their size takes 4 MiB.
    limits.max_storage_buffer_binding_size = 2 << 20;
    check_limits(&limits, triangles, &config).unwrap();
    let scaled = Config {
        style_scale: 2.0,
        ..config.clone()
    };
    let error = check_limits(&limits, triangles, &scaled)
        .unwrap_err()
        .to_string();
    assert!(error.contains("of the style image (style_scale"), "{error}");
    limits.max_texture_dimension_2d = 32;
    let error = check_limits(&limits, triangles, &config)
        .unwrap_err()
        .to_string();
    assert!(error.contains("max_texture_dimension_2d of 32"), "{error}");
}

fn write_config(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// The regression test of the optimiser: on Spot and the Great Wave at 64 px, the neural-
/// neighbour distance on the 8 held-out views falls clearly and the volume holds.
#[test]
fn stylize_brings_held_out_views_closer_to_the_style_and_keeps_the_volume() {
    let dir = tempfile::tempdir().unwrap();
    let mut options = options(&dir.path().join("out"));
    options.config = Some(write_config(
        dir.path(),
        "regression.toml",
        "levels = [{ scale = 1.0, lambda = 0.5, learning_rate = 0.004, iterations = 80, \
         mask_ratio = 0.0, color_iterations = 0 }]\n",
    ));
    let summary = run(&options).unwrap();
    let held_out = summary.held_out.expect("measured");
    assert_eq!(held_out.views, 8);
    assert!(
        held_out.ratio < 0.97,
        "held-out distance {} → {} (ratio {})",
        held_out.input,
        held_out.output,
        held_out.ratio
    );
    let change = (summary.volume_after.unwrap() / summary.volume_before.unwrap() - 1.0).abs();
    assert!(change < 0.02, "volume changed by {change}");
    let report = report(&dir.path().join("out"));
    assert!((report["held_out"]["ratio"].as_f64().unwrap() - held_out.ratio).abs() < 1e-12);
    let evaluations = report["levels"][0]["evaluations"].as_array().unwrap();
    assert!(evaluations.len() > 2, "loss.png has an evaluation curve");
}

#[test]
fn subdivide_refines_the_mesh_and_the_report_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let mut options = options(&dir.path().join("out"));
    options.subdivide = Some(Subdivide::Times(1));
    let summary = run(&options).unwrap();
    assert_eq!((summary.vertices_input, summary.vertices), (2930, 11714));
    assert_eq!(output_mesh(&summary).positions.len(), 11714);
    let report = report(&dir.path().join("out"));
    assert_eq!(report["vertices_input"], 2930);
    assert_eq!(report["subdivisions"], 1);
    assert_eq!(report["vertices"], 11714);
    let (input, _, _) = load_mesh(None).unwrap();
    let sharp = SharpFeatures::of(&input).crease_count();
    assert!(sharp > 0, "Spot has a few folds over 60°");
    assert_eq!(report["sharp_edges"], sharp);
}

/// A mesh denser than `lambda_edge_pixels` gets each level's λ scaled by (pixels per edge)⁻²
/// at that level's render size; a coarser one (Spot at 64 px) keeps the preset's λ.
#[test]
fn lambda_grows_on_meshes_denser_than_a_pixel() {
    let dir = tempfile::tempdir().unwrap();
    // 40,962 vertices, edges of about half a pixel at tiny's 64 px.
    let ball = shapes::icosphere(6);
    let mesh_path = dir.path().join("ball.obj");
    write_mesh(&mesh_path, &ball, Format::Obj).unwrap();
    let short = dir.path().join("short.toml");
    let levels = "levels = [\
        { scale = 0.75, lambda = 5.0, learning_rate = 0.002, iterations = 1, mask_ratio = 0.2, color_iterations = 0 },\
        { scale = 1.0, lambda = 0.5, learning_rate = 0.002, iterations = 1, mask_ratio = 0.0, color_iterations = 0 }]\nheld_out_views = 1\n";
    std::fs::write(&short, levels).unwrap();
    let off = dir.path().join("off.toml");
    std::fs::write(&off, format!("{levels}lambda_edge_pixels = 0.0\n")).unwrap();
    let lambdas = |mesh: Option<&Path>, config: &Path, out: &str| -> Vec<f64> {
        let mut options = options(&dir.path().join(out));
        options.mesh = mesh.map(Path::to_path_buf);
        options.config = Some(config.to_path_buf());
        run(&options).unwrap();
        let report = report(&options.out);
        let levels = report["levels"].as_array().unwrap();
        levels
            .iter()
            .map(|l| l["lambda"].as_f64().unwrap())
            .collect()
    };
    let framing = Framing::of(&ball.positions);
    let edge = mean_edge_length(&ball);
    let scaled = lambdas(Some(&mesh_path), &short, "ball");
    for ((lambda, given), size) in scaled.iter().zip([5.0, 0.5]).zip([48, 64]) {
        let pixels_per_edge = edge / framing.pixel(size);
        assert!(pixels_per_edge < 0.6, "{pixels_per_edge} px");
        let expected = given / f64::from(pixels_per_edge * pixels_per_edge);
        assert!(
            (lambda / expected - 1.0).abs() < 1e-5,
            "{size} px: λ {lambda}, expected {expected}"
        );
    }
    assert_eq!(lambdas(Some(&mesh_path), &off, "ball_off"), [5.0, 0.5]);
    assert_eq!(lambdas(None, &short, "spot"), [5.0, 0.5]);
}

#[test]
fn auto_style_refines_further_for_a_textured_style() {
    let dir = tempfile::tempdir().unwrap();
    // 642 vertices, edges of about 6 px at tiny's 64 px: auto:4 refines once, auto:2 twice.
    let mesh_path = dir.path().join("ball.obj");
    write_mesh(&mesh_path, &shapes::icosphere(3), Format::Obj).unwrap();
    let one_step = dir.path().join("one.toml");
    std::fs::write(
        &one_step,
        "levels = [{ scale = 1.0, lambda = 1.0, learning_rate = 0.001, iterations = 1, \
         mask_ratio = 0.0, color_iterations = 0 }]\nheld_out_views = 1\n",
    )
    .unwrap();
    let gravel = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/styles/gravel.png");
    for (style, rule, vertices) in [(None, "auto:4", 2562), (Some(gravel), "auto:2", 10242)] {
        let mut options = options(&dir.path().join(rule.replace(':', "_")));
        (options.mesh, options.style) = (Some(mesh_path.clone()), style);
        options.config = Some(one_step.clone());
        options.subdivide = Some(Subdivide::AutoForStyle);
        let summary = run(&options).unwrap();
        assert_eq!(summary.vertices, vertices, "{rule}");
        let report = report(&options.out);
        assert_eq!(report["config"]["subdivide"], rule);
    }
}

/// A [`Progress`] that stops the run after `stop_after` iterations and counts what it saw.
struct StopAfter {
    stop_after: usize,
    seen: std::cell::Cell<usize>,
    inputs: std::cell::Cell<usize>,
}

impl Progress for StopAfter {
    fn input(&self, mesh: &Mesh) {
        assert_eq!(mesh.positions.len(), 2930);
        self.inputs.set(self.inputs.get() + 1);
    }

    fn start(&self, _: &str, _: usize) {}

    fn iteration(&self, loss: f64, current: &dyn Fn() -> MeshState) -> Flow {
        assert!(loss.is_finite());
        assert_eq!(current().positions.len(), 2930);
        self.seen.set(self.seen.get() + 1);
        if self.seen.get() == self.stop_after {
            Flow::Stop
        } else {
            Flow::Continue
        }
    }

    fn finish(&self) {}
}

/// Stop and save (the viewer's button, and closing its window): the run ends after the
/// iteration that asked, skips the remaining levels and writes every output of the state so
/// far, marked in report.json.
#[test]
fn a_progress_that_stops_the_run_gets_the_outputs_so_far() {
    let dir = tempfile::tempdir().unwrap();
    let options = options(&dir.path().join("out"));
    let progress = StopAfter {
        stop_after: 3,
        seen: Default::default(),
        inputs: Default::default(),
    };
    let summary = run_observed(&options, &progress).unwrap();
    assert!(summary.stopped_early);
    assert_eq!((progress.seen.get(), progress.inputs.get()), (3, 1));
    let report = report(&dir.path().join("out"));
    assert_eq!(report["stopped_early"], true);
    let levels = report["levels"].as_array().unwrap();
    assert_eq!(levels.len(), 1, "the second level is skipped");
    assert_eq!(levels[0]["losses"].as_array().unwrap().len(), 3);
    for file in ["spot_stylized.obj", "preview.png", "loss.png"] {
        assert!(dir.path().join("out").join(file).is_file(), "{file}");
    }
    let plain = run(&options).unwrap();
    assert!(!plain.stopped_early);
}
