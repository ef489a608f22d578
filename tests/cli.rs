//! End-to-end tests of the `meshstyle` binary.

mod common;

use std::path::Path;
use std::process::Command;

use common::{assert_stylize_outputs, asset};

fn meshstyle(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_meshstyle"))
        .args(args)
        .output()
        .expect("the binary runs")
}

/// The command failed and its stderr says `text`.
fn assert_fails_with(output: &std::process::Output, text: &str) {
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        !output.status.success() && stderr.contains(text),
        "{stderr}"
    );
}

/// A config that keeps a `tiny` run quick: three held-out views, evaluations at the end only.
fn quick_config(dir: &std::path::Path) -> std::path::PathBuf {
    let config = dir.join("quick.toml");
    std::fs::write(&config, "held_out_views = 3\nevaluation_points = 1\n").unwrap();
    config
}

/// `dir`'s report.json.
fn read_report(dir: &std::path::Path) -> serde_json::Value {
    let path = dir.join("report.json");
    let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_slice(&bytes).unwrap()
}

/// `stylize --mesh MESH --preset tiny --config CONFIG --backend cpu --quiet --out OUT EXTRA…`,
/// which must succeed; its stderr.
fn stylize_tiny(
    mesh: &str,
    config: &std::path::Path,
    out: &std::path::Path,
    extra: &[&str],
) -> String {
    let mut args = vec![
        "stylize",
        "--mesh",
        mesh,
        "--preset",
        "tiny",
        "--config",
        config.to_str().unwrap(),
        "--backend",
        "cpu",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let output = meshstyle(&args);
    assert!(
        output.status.success(),
        "stylize {mesh} {extra:?} failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    String::from_utf8_lossy(&output.stderr).into_owned()
}

fn info_json(spec: &str) -> serde_json::Value {
    let out = meshstyle(&["info", spec, "--json"]);
    assert!(
        out.status.success(),
        "info {spec} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("one JSON object")
}

#[test]
fn info_json_has_every_key_and_the_right_counts() {
    let spot = info_json(&asset("meshes/spot.obj"));
    for key in [
        "vertices",
        "triangles",
        "components",
        "boundary_edges",
        "non_manifold_edges",
        "degenerate_triangles",
        "bbox_min",
        "bbox_max",
        "area",
        "volume",
        "warnings",
    ] {
        assert!(spot.get(key).is_some(), "missing key {key}");
    }
    assert_eq!(spot["vertices"], 2930);
    assert_eq!(spot["triangles"], 5856);
    assert_eq!(spot["components"], 1);
    assert_eq!(spot["boundary_edges"], 0);
    assert!(
        spot.get("frames").is_none(),
        "a single mesh has no frame count"
    );
    let bunny = info_json(&asset("meshes/bunny.obj"));
    assert_eq!(
        (bunny["vertices"].as_u64(), bunny["triangles"].as_u64()),
        (Some(37706), Some(75408))
    );
}

#[test]
fn info_on_sequences_reports_frames_and_topology() {
    let cloth = info_json(&asset("sequences/cloth_drape/cloth_%04d.obj"));
    assert_eq!(cloth["frames"], 60);
    assert_eq!(cloth["constant_topology"], true);
    assert_eq!(cloth["vertices"], 1681);
    assert_eq!(cloth["triangles"], 3200);
    let liquid = info_json(&asset("sequences/liquid_splash/liquid_*.obj"));
    assert_eq!(liquid["frames"], 4);
    assert_eq!(liquid["constant_topology"], false);
    assert_eq!(liquid["vertices"], 4334);
    let cube = info_json(&asset("gltf/AnimatedMorphCube.gltf"));
    assert_eq!(
        (cube["frames"].as_u64(), cube["vertices"].as_u64()),
        (Some(127), Some(8))
    );
    let glb = info_json(&asset("gltf/cloth_morph_suzanne_rot.glb"));
    assert_eq!(
        (glb["frames"].as_u64(), glb["constant_topology"].as_bool()),
        (Some(11), Some(true))
    );
}

/// `info` on a pattern names the later frames' defects and files and the frame numbers the files
/// skip (it gave frame 0's counts alone, and no gaps).
#[test]
fn info_on_a_sequence_names_later_frames_defects_and_gaps() {
    use meshstyle_geom::io::{Format, write_mesh};
    let dir = tempfile::tempdir().unwrap();
    let sphere = meshstyle_geom::shapes::icosphere(1);
    let mut fin = sphere.clone();
    // A third triangle on the edge of the first: one non-manifold edge.
    let [a, b, _] = fin.triangles[0];
    fin.positions.push(glam::Vec3::new(3.0, 3.0, 3.0));
    fin.triangles.push([a, b, fin.positions.len() as u32 - 1]);
    for (t, mesh) in [(0, &sphere), (1, &fin), (3, &sphere)] {
        write_mesh(&dir.path().join(format!("f_{t}.obj")), mesh, Format::Obj).unwrap();
    }
    let pattern = dir.path().join("f_%d.obj");
    let pattern = pattern.to_str().unwrap();
    let text = String::from_utf8(meshstyle(&["info", pattern]).stdout).unwrap();
    assert!(
        text.contains("frames with defects    f_1.obj: 1 non-manifold edge\n"),
        "{text}"
    );
    assert!(text.contains("missing frame numbers  2\n"), "{text}");
    let json = info_json(pattern);
    assert_eq!(json["non_manifold_edges"], 0, "frame 0's");
    let second = &json["per_frame"][1];
    assert_eq!(second["non_manifold_edges"], 1);
    assert!(
        second["file"].as_str().unwrap().ends_with("f_1.obj"),
        "{second}"
    );
    assert_eq!(
        json["missing_numbers"],
        serde_json::json!({"count": 1, "first": [2]})
    );
}

/// `info` on a mesh far from the origin says what 32-bit floats do to it there: a cube 10⁷ out
/// lies on a grid of 57.7% of its size, a face of it 10⁸ out collapsed (it was reported as
/// degenerate triangles alone); in a pattern, the first such frame is named and the others counted. The
/// cube at the origin has no warnings.
#[test]
fn info_warns_about_a_mesh_far_from_the_origin() {
    use meshstyle_geom::io::{Format, write_mesh};
    let dir = tempfile::tempdir().unwrap();
    let cube_at = |name: &str, offset: f32| {
        let mut cube = meshstyle_geom::shapes::unit_cube();
        cube.positions.iter_mut().for_each(|p| p.x += offset);
        let path = dir.path().join(name);
        write_mesh(&path, &cube, Format::Obj).unwrap();
        path.to_str().unwrap().to_string()
    };
    let near = info_json(&cube_at("f_0.obj", 0.0));
    assert_eq!(near["warnings"], serde_json::json!([]), "{near}");
    let coarse = info_json(&cube_at("f_1.obj", 1e7));
    let warned = coarse["warnings"][0].as_str().unwrap_or_default();
    assert!(warned.contains("a grid of 57.74% of its size"), "{coarse}");
    // 10⁸ out, where floats lie 8 apart, the cube's face across x has no area left.
    let mut face = meshstyle_geom::shapes::unit_cube();
    face.positions.iter_mut().for_each(|p| p.x += 1e8);
    let corners = face.positions.clone();
    face.triangles
        .retain(|t| t.iter().all(|&v| corners[v as usize].z == 0.0));
    let collapsed = dir.path().join("face.obj");
    write_mesh(&collapsed, &face, Format::Obj).unwrap();
    let text = String::from_utf8(meshstyle(&["info", collapsed.to_str().unwrap()]).stdout).unwrap();
    assert!(
        text.contains(
            "warning                its coordinates reach 1e8, where 32-bit floats lie 8 apart"
        ),
        "{text}"
    );
    cube_at("f_2.obj", 1e8);
    let pattern = dir.path().join("f_%d.obj");
    let frames = info_json(pattern.to_str().unwrap());
    let warned = frames["warnings"][0].as_str().unwrap_or_default();
    assert!(
        warned.starts_with("f_1.obj (and 1 other frame): its coordinates are large"),
        "{frames}"
    );
}

#[test]
fn info_text_output_is_readable() {
    let out = meshstyle(&["info", &asset("meshes/spot.obj")]);
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("vertices") && text.contains("2930") && text.contains("volume"),
        "{text}"
    );
}

/// `info --fps` on what has no animation to sample says that it is not used (it was ignored
/// silently); on an animated glTF it is used, without the warning.
#[test]
fn info_says_when_fps_is_not_used() {
    let still = meshstyle(&["info", &asset("meshes/spot.obj"), "--fps", "24"]);
    let stderr = String::from_utf8_lossy(&still.stderr);
    assert!(still.status.success(), "{stderr}");
    assert!(
        stderr
            .contains("spot.obj is a still mesh, whose frames are as they are: --fps is not used"),
        "{stderr}"
    );
    let huge = meshstyle(&[
        "info",
        &asset("gltf/AnimatedMorphCube.gltf"),
        "--fps",
        "1e300",
    ]);
    assert_fails_with(
        &huge,
        "a positive, finite number of frames per second, got inf",
    );
    let animated = meshstyle(&["info", &asset("gltf/AnimatedMorphCube.gltf"), "--fps", "4"]);
    let stderr = String::from_utf8_lossy(&animated.stderr);
    assert!(
        animated.status.success() && !stderr.contains("--fps is not used"),
        "{stderr}"
    );
}

#[test]
fn bad_input_fails_with_a_message_naming_the_file() {
    for (spec, expected) in [
        ("/no/such/file.obj", "/no/such/file.obj"),
        ("mesh.3ds", "unsupported mesh format"),
        ("/no/such/dir/frame_%04d.obj", "/no/such/dir"),
        ("/", "/: a folder, not a mesh file"),
    ] {
        let out = meshstyle(&["info", spec]);
        assert!(!out.status.success(), "{spec} should fail");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            stderr.starts_with("error: ") && stderr.contains(expected),
            "{spec}: {stderr}"
        );
        assert!(!stderr.contains("panicked"), "{stderr}");
    }
}

/// Without a login session (no XDG_RUNTIME_DIR) the GPU backend opens without the driver's
/// "XDG_RUNTIME_DIR is invalid" lines: the process gets a private folder of its own under
/// $TMPDIR (mode 0700).
#[test]
fn the_gpu_backend_opens_quietly_without_a_login_session() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("spot.png");
    let spot = asset("meshes/spot.obj");
    let args = [
        "render",
        &spot,
        "--out",
        png.to_str().unwrap(),
        "--size",
        "32",
    ];
    let output = Command::new(env!("CARGO_BIN_EXE_meshstyle"))
        .args(args)
        .args(["--backend", "gpu"])
        .env_remove("XDG_RUNTIME_DIR")
        .env("TMPDIR", dir.path())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        output.status.success(),
        "needs a wgpu adapter (scripts/test installs lavapipe): {stderr}"
    );
    assert!(!stderr.contains("XDG_RUNTIME_DIR"), "{stderr}");
    let runtime = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| {
            p.file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with("meshstyle-runtime-")
        })
        .expect("a runtime folder under TMPDIR");
    let mode = std::fs::metadata(&runtime).unwrap().permissions().mode();
    assert_eq!(mode & 0o777, 0o700, "{}", runtime.display());
}

/// Renders spot from (−30°, 15°) at 48² with `backend` into `out`, which must succeed.
fn render_spot_view(out: &std::path::Path, backend: &str) {
    let spot = asset("meshes/spot.obj");
    let args = [
        "render",
        &spot,
        "--out",
        out.to_str().unwrap(),
        "--size",
        "48",
        "--azimuth",
        "-30",
        "--elevation",
        "15",
    ];
    let result = meshstyle(&[&args[..], &["--backend", backend]].concat());
    assert!(
        result.status.success(),
        "{}",
        String::from_utf8_lossy(&result.stderr)
    );
}

#[test]
fn render_writes_a_view_the_same_on_both_backends() {
    let dir = tempfile::tempdir().unwrap();
    let single = dir.path().join("spot.png");
    render_spot_view(&single, "cpu");
    let image = image::open(&single).unwrap().to_rgb8();
    assert_eq!(image.dimensions(), (48, 48));
    assert_eq!(
        image.get_pixel(0, 0).0,
        [255, 255, 255],
        "the corner is background"
    );
    let centre = image.get_pixel(24, 24).0;
    assert!(centre != [255, 255, 255], "the mesh covers the centre");
    // The GPU backend (lavapipe in CI) renders the same picture.
    let gpu = dir.path().join("gpu.png");
    render_spot_view(&gpu, "gpu");
    let b = image::open(&gpu).unwrap().to_rgb8();
    let differing = image
        .pixels()
        .zip(b.pixels())
        .filter(|(p, q)| p.0.iter().zip(q.0).any(|(x, y)| x.abs_diff(y) > 1))
        .count();
    assert!(
        differing <= 12,
        "{differing} of 2304 pixels differ between the CPU and GPU renders"
    );
}

#[test]
fn render_writes_a_contact_sheet() {
    let dir = tempfile::tempdir().unwrap();
    let sheet = dir.path().join("sheet.png");
    let out = meshstyle(&[
        "render",
        &asset("meshes/spot.obj"),
        "--out",
        sheet.to_str().unwrap(),
        "--size",
        "32",
        "--views",
        "5",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        image::open(&sheet).unwrap().to_rgb8().dimensions(),
        (96, 64),
        "3 columns, 2 rows"
    );
}

#[test]
fn render_refuses_bad_arguments_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    for (args, expected) in [
        (vec!["--size", "2"], "--size"),
        (vec!["--views", "0"], "--views"),
        (
            vec!["--views", "5000", "--size", "512"],
            "at most 67108864 pixels",
        ),
        (vec!["--azimuth", "nan"], "not an angle in degrees"),
        (vec!["--elevation", "100"], "within -90 to 90 degrees"),
    ] {
        let spot = asset("meshes/spot.obj");
        let target = dir.path().join("never.png");
        let mut all = vec!["render", spot.as_str(), "--out", target.to_str().unwrap()];
        all.extend(args);
        let out = meshstyle(&all);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && stderr.contains(expected),
            "{all:?}: {stderr}"
        );
        assert!(!target.exists(), "a failed render writes nothing");
    }
    let jpeg = dir.path().join("view.jpg");
    let spot = asset("meshes/spot.obj");
    let out = meshstyle(&["render", &spot, "--out", jpeg.to_str().unwrap()]);
    assert_fails_with(
        &out,
        "view.jpg: the picture is written as PNG; give --out a .png name",
    );
    assert!(!jpeg.exists());
    let missing = meshstyle(&["render", "/no/such/mesh.ply", "--out", "x.png"]);
    assert!(String::from_utf8_lossy(&missing.stderr).contains("/no/such/mesh.ply"));
    // A surface of no area is refused, not drawn as a white picture.
    for (name, corners) in [
        ("point.obj", "0 0 0\nv 0 0 0\nv 0 0 0"),
        ("line.obj", "0 0 0\nv 1 0 0\nv 2 0 0"),
    ] {
        let mesh = dir.path().join(name);
        std::fs::write(&mesh, format!("v {corners}\nf 1 2 3\n")).unwrap();
        let target = dir.path().join("flat.png");
        let out = meshstyle(&[
            "render",
            mesh.to_str().unwrap(),
            "--out",
            target.to_str().unwrap(),
        ]);
        assert_fails_with(&out, &format!("{name}: the surface has no area"));
        assert!(!target.exists(), "{name}");
    }
    // A cube 10⁸ out has collapsed as 32-bit floats: the refusal says so.
    let far = dir.path().join("far.obj");
    let cube: String = (0..8)
        .map(|i| {
            format!(
                "v {} {} {}\n",
                1e8 + f64::from(i & 1),
                (i >> 1) & 1,
                (i >> 2) & 1
            )
        })
        .collect();
    std::fs::write(&far, format!("{cube}f 1 2 4 3\nf 5 6 8 7\n")).unwrap();
    let out = meshstyle(&["render", far.to_str().unwrap(), "--out", "never.png"]);
    assert_fails_with(
        &out,
        "its coordinates reach 1e8, where 32-bit floats lie 8 apart",
    );
}

/// An open sheet encloses no volume: the closing line says so instead of a change of
/// "+inf%" (the embedded default's line, above, gives the percentage), and report.json gives
/// none, as `info` does. The sheet lies off the origin, where its signed volume is not zero.
#[test]
fn stylize_an_open_sheet_says_it_has_no_enclosed_volume() {
    let dir = tempfile::tempdir().unwrap();
    let n = 12u32;
    let positions = (0..(n + 1) * (n + 1))
        .map(|i| glam::Vec3::new((i % (n + 1)) as f32, 3.0, (i / (n + 1)) as f32))
        .collect();
    let triangles = (0..n * n)
        .flat_map(|c| {
            let v = c / n * (n + 1) + c % n;
            [[v, v + n + 2, v + 1], [v, v + n + 1, v + n + 2]]
        })
        .collect();
    let sheet = dir.path().join("sheet.obj");
    let mesh = meshstyle_geom::Mesh::new(positions, triangles);
    meshstyle_geom::io::write_mesh(&sheet, &mesh, meshstyle_geom::io::Format::Obj).unwrap();
    let config = quick_config(dir.path());
    let stderr = stylize_tiny(
        sheet.to_str().unwrap(),
        &config,
        &dir.path().join("out"),
        &[],
    );
    assert!(
        stderr.contains("no enclosed volume (an open surface)"),
        "{stderr}"
    );
    assert!(!stderr.contains("inf"), "{stderr}");
    let report = std::fs::read_to_string(dir.path().join("out/report.json")).unwrap();
    let report: serde_json::Value = serde_json::from_str(&report).unwrap();
    assert!(report["volume_before"].is_null(), "{report}");
}

/// The embedded default (Spot and the Great Wave) end to end through the binary, on the tiny
/// preset and the CPU backend: all four outputs, in the requested format.
#[test]
fn stylize_the_embedded_default_writes_all_four_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let result = meshstyle(&[
        "stylize",
        "--preset",
        "tiny",
        "--backend",
        "cpu",
        "--format",
        "ply",
        "--out",
        out.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(result.status.success(), "{stderr}");
    assert!(stderr.contains("loss per level"), "{stderr}");
    assert!(
        stderr.contains("style distance on 8 held-out views"),
        "{stderr}"
    );
    assert_stylize_outputs(&out, "spot_stylized.ply", &stderr);
    let report = read_report(&out);
    assert_eq!(report["vertices"], 2930);
    assert_eq!(report["levels"].as_array().unwrap().len(), 2);
    assert_eq!(report["levels"][0]["losses"].as_array().unwrap().len(), 8);
    let preview = image::open(out.join("preview.png")).unwrap();
    // Three views of 384² px, the input above the result.
    assert_eq!((preview.width(), preview.height()), (1152, 768));
    assert!(report["held_out"]["ratio"].as_f64().unwrap() > 0.0);
    let mesh = meshstyle_geom_free_vertex_count(&out.join("spot_stylized.ply"));
    assert_eq!(mesh, 2930);
}

/// An STL file (a soup: three corners of its own per facet) is read welded into Spot's 2,930
/// vertices, stylized and written as OFF with them.
#[test]
fn stylize_reads_stl_and_writes_off() {
    let dir = tempfile::tempdir().unwrap();
    let spot = meshstyle_geom::io::read_mesh(Path::new(&asset("meshes/spot.obj"))).unwrap();
    let stl = dir.path().join("spot.stl");
    meshstyle_geom::io::write_mesh(&stl, &spot, meshstyle_geom::io::Format::Stl).unwrap();
    let out = dir.path().join("out");
    let config = quick_config(dir.path());
    let stderr = stylize_tiny(stl.to_str().unwrap(), &config, &out, &["--format", "off"]);
    assert_stylize_outputs(&out, "spot_stylized.off", &stderr);
    let result = meshstyle_geom::io::read_mesh(&out.join("spot_stylized.off")).unwrap();
    assert_eq!(result.positions.len(), 2930);
    assert_eq!(result.triangles.len(), 5856);
    let report = read_report(&out);
    assert_eq!(
        report["vertices_input"], 2930,
        "STL's corners are welded as read"
    );
    assert_eq!(report["vertices_merged"], 0);
}

/// The vertex count in a PLY header.
fn meshstyle_geom_free_vertex_count(path: &std::path::Path) -> usize {
    let bytes = std::fs::read(path).unwrap();
    let header = String::from_utf8_lossy(&bytes[..bytes.len().min(2000)]);
    header
        .lines()
        .find_map(|l| l.strip_prefix("element vertex "))
        .unwrap()
        .trim()
        .parse()
        .unwrap()
}

#[test]
fn stylize_bad_input_fails_before_any_work_naming_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let tiny_style = dir.path().join("tiny.png");
    image::RgbImage::new(12, 12).save(&tiny_style).unwrap();
    let config = dir.path().join("bad.toml");
    std::fs::write(&config, "resolution = 64\nlearning_rat = 3\n").unwrap();
    let mask = dir.path().join("mask.txt");
    std::fs::write(&mask, "1\n0\n0.5\n").unwrap();
    let mask_255 = dir.path().join("mask_255.txt");
    std::fs::write(&mask_255, "255\n0\n").unwrap();
    let many_views = dir.path().join("views.toml");
    std::fs::write(&many_views, "held_out_views = 1000000000\n").unwrap();
    // A tetrahedron 1000 long and 0.001 wide, whose welding collapses every triangle.
    let needle = dir.path().join("needle.obj");
    let needle_text = "v 0 0 0\nv 1000 0 0\nv 0 0.001 0\nv 0 0 0.001\n\
                       f 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";
    std::fs::write(&needle, needle_text).unwrap();
    // Two unit cubes 10³ apart: specks in every view.
    let specks = dir.path().join("specks.obj");
    let cubes = two_unit_cubes(1e3);
    meshstyle_geom::io::write_mesh(&specks, &cubes, meshstyle_geom::io::Format::Obj).unwrap();
    // 8192² px renders need some 100 GB on the CPU.
    let huge = dir.path().join("huge.toml");
    std::fs::write(&huge, "resolution = 8192\n").unwrap();
    let garbage = dir.path().join("garbage.png");
    std::fs::write(&garbage, "not a picture").unwrap();
    let spot = asset("meshes/spot.obj");
    // A mesh whose vertices all coincide, alone and as the second frame of a sequence.
    let point = "v 0.1 0.2 0.3\n".repeat(4) + "f 1 2 3\nf 1 3 4\nf 1 4 2\nf 2 4 3\n";
    std::fs::write(dir.path().join("s_0001.obj"), &point).unwrap();
    std::fs::copy(&spot, dir.path().join("s_0000.obj")).unwrap();
    let point_mesh = dir.path().join("s_0001.obj");
    let frames = dir.path().join("s_%04d.obj");
    let folder = dir.path().to_str().unwrap();
    // A field that is zero at every vertex, and a level that pins every vertex.
    let mut unturned = meshstyle_geom::shapes::icosphere(2);
    for axis in ["dir_x", "dir_y", "dir_z"] {
        unturned
            .attributes
            .insert(axis.into(), vec![0.0; unturned.vertex_count()]);
    }
    let unturned_path = dir.path().join("unturned.ply");
    meshstyle_geom::io::write_mesh(&unturned_path, &unturned, meshstyle_geom::io::Format::Ply)
        .unwrap();
    let negative = dir.path().join("negative.toml");
    std::fs::write(
        &negative,
        "[[levels]]\nscale = 1.0\nlambda = 1.0\nlearning_rate = 0.01\niterations = -3\n\
         mask_ratio = 0.0\ncolor_iterations = 0\n",
    )
    .unwrap();
    let one_turn = dir.path().join("one_turn.toml");
    std::fs::write(&one_turn, "orientation_rotations = 1\n").unwrap();
    let pinned = dir.path().join("pinned.toml");
    std::fs::write(
        &pinned,
        "[[levels]]\nscale = 1.0\nlambda = 1.0\nlearning_rate = 0.01\niterations = 2\n\
         mask_ratio = 1.0\ncolor_iterations = 0\n",
    )
    .unwrap();
    // One part, a rod 2000 long and 1 across: a thread in every view.
    let rod = dir.path().join("rod.obj");
    let mut rod_mesh = meshstyle_geom::shapes::icosphere(2);
    rod_mesh
        .positions
        .iter_mut()
        .for_each(|p| *p *= glam::Vec3::new(1000.0, 0.5, 0.5));
    meshstyle_geom::io::write_mesh(&rod, &rod_mesh, meshstyle_geom::io::Format::Obj).unwrap();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["--mesh", "/no/mesh.obj"], "/no/mesh.obj"),
        (
            vec!["--mesh", rod.to_str().unwrap()],
            "rod.obj: it fills about 1.12 of the 64² pixels of each view at the finest level: \
             it is too thin beside its length",
        ),
        // Negative numbers reach their own checks (clap took them for flags).
        (
            vec!["--style-scale", "-1"],
            "style_scale must be > 0 and at most 16, got -1",
        ),
        // A huge number is shown as one (it was 31 digits).
        (
            vec!["--style-scale", "1e30"],
            "style_scale must be > 0 and at most 16, got 1e30",
        ),
        (
            vec!["--mesh", point_mesh.to_str().unwrap()],
            "s_0001.obj: the surface has no area",
        ),
        (
            vec!["--mesh", frames.to_str().unwrap()],
            "s_0001.obj: the surface has no area",
        ),
        (vec!["--style", "/no/style.png"], "/no/style.png"),
        (
            vec!["--mesh", needle.to_str().unwrap()],
            "needle.obj: every triangle collapses once the vertices at one place",
        ),
        (
            vec!["--mesh", specks.to_str().unwrap()],
            "specks.obj: it fills about 0.01 of the 64² pixels of each view",
        ),
        (
            vec!["--subdivide", "6"],
            // The limit is 8M vertices, or fewer where the machine's memory holds fewer.
            "subdivide: 6 times would make about 12001280 vertices of the mesh's 2930, more \
             than the ",
        ),
        (
            vec!["--style", tiny_style.to_str().unwrap()],
            "tiny.png: too small for level 1: the style image (12×12 px) resized to a long side \
             of 24 px (at most 2× its own size) is 24×24, under the 32 px that VGG16's relu4 \
             layers need; use a larger style image",
        ),
        (vec!["--preset", "huge"], "unknown preset \"huge\""),
        (
            vec!["--style", garbage.to_str().unwrap()],
            "garbage.png: Format error decoding Png: Invalid PNG signature.",
        ),
        (
            vec!["--config", config.to_str().unwrap()],
            "unknown field `learning_rat`",
        ),
        (
            vec!["--mesh", &spot, "--mask", mask.to_str().unwrap()],
            "length 3 does not match the mesh's 2930 vertices",
        ),
        (
            vec!["--mesh", &spot, "--mask", mask_255.to_str().unwrap()],
            "mask_255.txt: line 1: \"255\" is not a weight in [0, 1]",
        ),
        (
            vec!["--config", many_views.to_str().unwrap()],
            "held_out_views must be between 1 and 64, got 1000000000",
        ),
        (
            vec!["--config", huge.to_str().unwrap()],
            "level 2's renders of 8192² px (resolution 8192 × scale 1) need about 109 GB",
        ),
        (vec!["--mask-field", "roughness"], "roughness"),
        (
            vec!["--loss", "gram", "--orientation", "constant:1,0,0"],
            "--orientation needs the neural-neighbour loss",
        ),
        (
            vec![
                "--config",
                one_turn.to_str().unwrap(),
                "--orientation",
                "around:0,1,0",
            ],
            "--orientation needs orientation_rotations of at least 2",
        ),
        (
            vec!["--style-scale", "0"],
            "style_scale must be > 0 and at most 16, got 0",
        ),
        (
            vec!["--weights", "/no/weights.safetensors"],
            "cannot read the VGG16 weights /no/weights.safetensors",
        ),
        // A folder where a file belongs says which file it should be.
        (
            vec!["--mesh", folder],
            "a folder, not a mesh file; name the frames of a sequence in it by a pattern",
        ),
        (vec!["--mask", folder], "cannot read the mask file"),
        (
            vec![
                "--mesh",
                unturned_path.to_str().unwrap(),
                "--orientation",
                "attribute:dir",
            ],
            "--orientation attribute:dir: the field has no direction along the surface at any \
             vertex",
        ),
        (
            vec!["--config", negative.to_str().unwrap()],
            "negative.toml: level 1: iterations: invalid value: integer `-3`, expected usize",
        ),
        (
            vec!["--config", pinned.to_str().unwrap()],
            "level 1: mask_ratio must be in [0, 1) (at 1 every vertex is pinned",
        ),
    ];
    for (extra, expected) in cases {
        assert_fails_before_work(&out, &extra, expected);
    }
}

/// Runs a tiny `stylize` into `out` with `extra` and asserts one error line containing
/// `expected` (its last cause once), no panic, no report written and no output folder left
/// where there was none.
fn assert_fails_before_work(out: &Path, extra: &[&str], expected: &str) {
    let existed = out.exists();
    let mut args = vec!["stylize", "--backend", "cpu", "--preset", "tiny", "--out"];
    args.push(out.to_str().unwrap());
    args.extend(extra.iter().copied());
    let result = meshstyle(&args);
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(!result.status.success(), "{extra:?} should fail");
    assert!(
        stderr.starts_with("error: ") && stderr.contains(expected),
        "{extra:?}: {stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "one line: {stderr}");
    let last = expected.rsplit(": ").next().unwrap();
    assert_eq!(
        stderr.matches(last).count(),
        1,
        "no cause repeated: {stderr}"
    );
    assert!(
        !out.join("report.json").exists(),
        "{extra:?} did work before failing"
    );
    assert!(
        existed || !out.exists(),
        "{extra:?} left an empty output folder"
    );
}

#[test]
fn stylize_refuses_a_file_as_the_output_directory() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("a_file");
    std::fs::write(&file, "").unwrap();
    assert_fails_before_work(&file, &[], "a_file is a file, not a directory");
}

/// A folder with the name of an output (report.json, the stylized mesh, a sequence's frame or
/// preview.gif) is refused before any work: it was found when the file was written, after the
/// whole run. One named as what the run does not write is no obstacle.
#[test]
fn stylize_refuses_a_folder_in_the_place_of_an_output() {
    let dir = tempfile::tempdir().unwrap();
    let frames = asset("sequences/cloth_drape/cloth_%04d.obj");
    let spot = asset("meshes/spot.obj");
    for (mesh, name) in [
        (&spot, "report.json"),
        (&spot, "spot_stylized.obj"),
        (&frames, "cloth_0001.obj"),
        (&frames, "preview.gif"),
    ] {
        let out = dir.path().join(name.replace('.', "_"));
        std::fs::create_dir_all(out.join(name)).unwrap();
        let mut args = vec![
            "stylize",
            "--backend",
            "cpu",
            "--preset",
            "tiny",
            "--mesh",
            mesh,
        ];
        args.extend(["--out", out.to_str().unwrap()]);
        if mesh == &frames {
            args.extend(["--frames", "0..0"]);
        }
        assert_fails_with(
            &meshstyle(&args),
            &format!("{name}: a folder has the name of a file the run writes"),
        );
        assert!(!out.join("preview.png").exists(), "{name}: work was done");
    }
    // A folder named as what only the other kind of run writes is left alone.
    let out = dir.path().join("mesh_run");
    std::fs::create_dir_all(out.join("preview.gif")).unwrap();
    let args = [
        "stylize",
        "--backend",
        "cpu",
        "--preset",
        "tiny",
        "--quiet",
        "--out",
    ];
    let run = meshstyle(&[&args[..], &[out.to_str().unwrap()]].concat());
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
}

/// A sequence stylized as frames 0..9 in one go equals the same run as 0..4 followed by 5..9
/// resumed (frame 5's coherency is recomputed from frame 4's output): byte for byte.
#[test]
fn a_resumed_sequence_equals_one_run() {
    let dir = tempfile::tempdir().unwrap();
    let config = quick_config(dir.path());
    let frames = asset("sequences/cloth_drape/cloth_%04d.obj");
    let run = |out: &std::path::Path, extra: &[&str]| stylize_tiny(&frames, &config, out, extra);
    let (whole, parts) = (dir.path().join("whole"), dir.path().join("parts"));
    run(&whole, &["--frames", "0..9"]);
    let first_part = run(&parts, &["--frames", "0..4"]);
    let counted = "done: 5 of frames 0..4 (60 in the sequence)";
    assert!(first_part.contains(counted), "{first_part}");
    // A frame cut short (its last faces lost, as by a copy that failed) is stylized again.
    let cut = parts.join("cloth_0005.obj");
    let text = std::fs::read_to_string(&cut).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    std::fs::write(&cut, lines[..lines.len() - 10].join("\n")).unwrap();
    let mut other_seed = vec!["stylize", "--mesh", &frames, "--preset", "tiny", "--config"];
    other_seed.extend([config.to_str().unwrap(), "--backend", "cpu", "--seed", "5"]);
    other_seed.extend(["--resume", "--out", parts.to_str().unwrap()]);
    assert_fails_with(
        &meshstyle(&other_seed),
        "says its frames were made with another seed",
    );
    let resumed = run(&parts, &["--frames", "0..9", "--resume"]);
    let counted =
        "done: 10 of frames 0..9 (60 in the sequence), 4 of them kept from an earlier run";
    assert!(resumed.contains(counted), "{resumed}");
    let uncoupled = "without temporal coherency";
    assert!(!first_part.contains(uncoupled) && !resumed.contains(uncoupled));
    // A run that starts past frame 0 with no output of the frame before it says so.
    let alone = run(&dir.path().join("alone"), &["--frames", "3..3"]);
    assert!(
        alone.contains("frame 3 is stylized without temporal coherency: frame 2's output"),
        "{alone}"
    );
    for t in 1..=10 {
        let name = format!("cloth_{t:04}.obj");
        let (a, b) = (
            std::fs::read(whole.join(&name)).unwrap(),
            std::fs::read(parts.join(&name)).unwrap(),
        );
        assert!(
            a == b,
            "{name} differs between the whole and the resumed run"
        );
    }
    assert!(!whole.join("cloth_0011.obj").exists(), "only frames 0..9");
    for dir in [&whole, &parts] {
        let sheet = image::open(dir.join("preview.png")).unwrap();
        assert_eq!(
            (sheet.width(), sheet.height()),
            (8 * 256, 2 * 256),
            "8 frames, 2 rows"
        );
        let gif = std::fs::read(dir.join("preview.gif")).unwrap();
        assert!(gif.starts_with(b"GIF89a"), "an animated GIF");
    }
    let report = read_report(&parts);
    let records = report["frames"].as_array().unwrap();
    assert_eq!(records.len(), 10);
    assert_eq!(records[3]["resumed"], true);
    assert_eq!(
        records[4]["resumed"], false,
        "the cut frame is stylized again"
    );
    assert_eq!(records[4]["made_again"], "output_changed");
    assert_eq!(records[5]["resumed"], false);
    assert_eq!(
        records[5]["made_again"],
        serde_json::Value::Null,
        "made the first time"
    );
    assert_eq!(records[5]["velocities"], "first-order differences");
    // A chunk run before the one ahead of it (a farm task that failed) makes frame 3 without
    // coherency; resumed once frame 2 exists, frame 3 is made again, coupled, as in one run.
    let gap = dir.path().join("gap");
    run(&gap, &["--frames", "0..1"]);
    run(&gap, &["--frames", "3..3", "--resume"]);
    let mended = run(&gap, &["--frames", "0..3", "--resume"]);
    assert!(mended.contains("2 of them kept"), "{mended}");
    let report = read_report(&gap);
    assert_eq!(report["frames"][3]["made_again"], "made_uncoupled");
    for name in ["cloth_0003.obj", "cloth_0004.obj"] {
        let (a, b) = (
            std::fs::read(whole.join(name)).unwrap(),
            std::fs::read(gap.join(name)).unwrap(),
        );
        assert!(
            a == b,
            "{name} differs between the whole run and the mended one"
        );
    }
    // A first frame whose input changed at the same path is made again, and so is the frame
    // coupled to its output.
    let inputs = dir.path().join("inputs");
    std::fs::create_dir(&inputs).unwrap();
    for name in ["cloth_0001.obj", "cloth_0002.obj"] {
        let from = std::path::Path::new(&frames).with_file_name(name);
        std::fs::copy(from, inputs.join(name)).unwrap();
    }
    let copied = inputs.join("cloth_%04d.obj");
    let copied = copied.to_str().unwrap();
    let changed = dir.path().join("changed");
    stylize_tiny(copied, &config, &changed, &["--frames", "0..1"]);
    // Moves an OBJ's first vertex up by 0.01.
    let nudge = |path: &std::path::Path| {
        let text = std::fs::read_to_string(path).unwrap();
        let mut moved_one = false;
        let lines: Vec<String> = text
            .lines()
            .map(|line| match line.strip_prefix("v ") {
                Some(rest) if !moved_one => {
                    moved_one = true;
                    let xyz: Vec<f32> = rest
                        .split_whitespace()
                        .map(|v| v.parse().unwrap())
                        .collect();
                    format!("v {} {} {}", xyz[0], xyz[1] + 0.01, xyz[2])
                }
                _ => line.to_string(),
            })
            .collect();
        std::fs::write(path, lines.join("\n")).unwrap();
    };
    nudge(&inputs.join("cloth_0001.obj"));
    stylize_tiny(copied, &config, &changed, &["--frames", "0..1", "--resume"]);
    let report = read_report(&changed);
    for t in 0..2 {
        assert_eq!(report["frames"][t]["resumed"], false, "frame {t}");
    }
    // Frame 1's own input is unchanged, but the shot it belongs to is not.
    assert_eq!(report["frames"][0]["made_again"], "input_changed");
    assert_eq!(report["frames"][1]["made_again"], "settings_changed");
    // All kept: the report repeats their held-out measures and the backend that made them.
    stylize_tiny(copied, &config, &changed, &["--frames", "0..1", "--resume"]);
    let report = read_report(&changed);
    assert_eq!(report["frames"][1]["resumed"], true);
    assert!(
        report["frames"][1]["held_out"]["ratio"].is_number(),
        "{report}"
    );
    assert!(
        report["backend"].as_str().unwrap().starts_with("CPU"),
        "{report}"
    );
    // An output edited by hand is not the one its stamp names: made again.
    nudge(&changed.join("cloth_0002.obj"));
    stylize_tiny(copied, &config, &changed, &["--frames", "0..1", "--resume"]);
    let report = read_report(&changed);
    assert_eq!(report["frames"][0]["resumed"], true);
    assert_eq!(report["frames"][1]["resumed"], false, "the edited output");
    assert_eq!(report["frames"][1]["made_again"], "output_changed");
    // A frame outside the range changed: the shot's framing, refinement and masks may depend on
    // it, so frame 0 is made again.
    nudge(&inputs.join("cloth_0002.obj"));
    stylize_tiny(copied, &config, &changed, &["--frames", "0..0", "--resume"]);
    let report = read_report(&changed);
    assert_eq!(report["frames"][0]["resumed"], false, "the shot changed");
    assert_eq!(report["frames"][0]["made_again"], "settings_changed");
}

/// Velocities per second (24 times the motion from frame to frame) are warned about before
/// the run: the transport takes them per frame, so it would trace back 24 frames' worth.
#[test]
fn velocities_per_second_are_warned_about() {
    use meshstyle_geom::io::{Format, write_mesh};
    let dir = tempfile::tempdir().unwrap();
    let sphere = meshstyle_geom::shapes::icosphere(2);
    let step = glam::Vec3::new(0.0, 0.01, 0.0);
    for (t, scale) in [(1, 0.0), (2, 1.0)] {
        let mut frame = sphere.clone();
        frame.positions.iter_mut().for_each(|p| *p += scale * step);
        frame.velocities = Some(vec![24.0 * step; sphere.positions.len()]);
        write_mesh(
            &dir.path().join(format!("ball_{t}.ply")),
            &frame,
            Format::Ply,
        )
        .unwrap();
    }
    let frames = dir.path().join("ball_%d.ply");
    let config = quick_config(dir.path());
    let out = dir.path().join("out");
    let stderr = stylize_tiny(frames.to_str().unwrap(), &config, &out, &[]);
    assert!(
        stderr
            .contains("the frames' velocity attribute is 24.000× their motion from frame to frame"),
        "{stderr}"
    );
}

/// Without temporal coherency (`temporal_alpha = 0`) a frame does not read the frame before
/// it, so an unreadable output there is no error (it stopped the run).
#[test]
fn an_uncoupled_frame_does_not_read_the_frame_before() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("uncoupled.toml");
    std::fs::write(
        &config,
        "held_out_views = 3\nevaluation_points = 1\ntemporal_alpha = 0.0\n",
    )
    .unwrap();
    let frames = asset("sequences/cloth_drape/cloth_%04d.obj");
    let out = dir.path().join("out");
    stylize_tiny(&frames, &config, &out, &["--frames", "0..0"]);
    std::fs::write(out.join("cloth_0001.obj"), "v 0 0 0\n").unwrap();
    stylize_tiny(&frames, &config, &out, &["--frames", "1..1"]);
    let report = read_report(&out);
    assert_eq!(report["frames"][0]["frame"], 1);
    assert!(
        report["frames"][0]["velocities"].is_null(),
        "no previous frame was read"
    );
    // A file where the stamps' folder goes is refused before any frame is made.
    let blocked = dir.path().join("blocked");
    std::fs::create_dir(&blocked).unwrap();
    std::fs::write(blocked.join(".meshstyle"), "").unwrap();
    let mut args = vec![
        "stylize", "--mesh", &frames, "--preset", "tiny", "--frames", "0..0",
    ];
    args.extend(["--out", blocked.to_str().unwrap()]);
    assert_fails_with(&meshstyle(&args), ".meshstyle is not a folder");
    assert!(
        !blocked.join("cloth_0001.obj").exists(),
        "no frame was made"
    );
}

/// A frame's coherency reads the previous frame's output back whatever its format: STL's
/// reader welds the corners in the order it meets them, which renumbered the vertices, so the
/// carried displacement landed on the wrong ones (frame 1 moved 0.065 against 0.0185). A
/// previous output that is another mesh is an error, not a silent pull towards it.
#[test]
fn coherency_reads_the_previous_frame_in_any_format() {
    let dir = tempfile::tempdir().unwrap();
    let config = quick_config(dir.path());
    let frames = asset("sequences/cloth_drape/cloth_%04d.obj");
    let run = |name: &str, format: &str| {
        let out = dir.path().join(name);
        stylize_tiny(
            &frames,
            &config,
            &out,
            &["--frames", "0..1", "--format", format],
        );
        meshstyle_geom::io::read_mesh(&out.join(format!("cloth_0002.{format}"))).unwrap()
    };
    let (obj, stl) = (run("obj", "obj"), run("stl", "stl"));
    assert_eq!(obj.triangles.len(), stl.triangles.len());
    let largest = obj
        .triangles
        .iter()
        .zip(&stl.triangles)
        .flat_map(|(a, b)| {
            (0..3).map(|k| (obj.positions[a[k] as usize] - stl.positions[b[k] as usize]).length())
        })
        .fold(0.0f32, f32::max);
    assert!(
        largest < 1e-5,
        "frame 1 differs by {largest} between OBJ and STL"
    );

    let stale = dir.path().join("stale");
    std::fs::create_dir(&stale).unwrap();
    std::fs::copy(asset("meshes/spot.obj"), stale.join("cloth_0002.obj")).unwrap();
    let mut args = vec![
        "stylize",
        "--mesh",
        &frames,
        "--preset",
        "tiny",
        "--backend",
        "cpu",
    ];
    args.extend([
        "--quiet",
        "--frames",
        "2..2",
        "--out",
        stale.to_str().unwrap(),
    ]);
    assert_fails_with(
        &meshstyle(&args),
        "frame 1's output does not hold its refined triangles",
    );
}

/// A run's outputs may not overwrite its inputs (a style image or mask kept in the output
/// folder under an output's name, a shot stylized into its own folder) or one another (frames
/// of one name from two folders, numbered or not).
#[test]
fn a_run_refuses_outputs_that_overwrite_inputs_or_each_other() {
    let dir = tempfile::tempdir().unwrap();
    let cloth = asset("sequences/cloth_drape/cloth_0001.obj");
    for sub in ["a", "b"] {
        std::fs::create_dir(dir.path().join(sub)).unwrap();
        std::fs::copy(&cloth, dir.path().join(sub).join("f_0001.obj")).unwrap();
        std::fs::copy(&cloth, dir.path().join(sub).join("still.obj")).unwrap();
    }
    std::fs::copy(&cloth, dir.path().join("a").join("f_0002.obj")).unwrap();
    // A style image or mask kept in the output folder under an output's name.
    let kept = dir.path().join("kept");
    std::fs::create_dir(&kept).unwrap();
    std::fs::copy(asset("styles/brick.png"), kept.join("preview.png")).unwrap();
    std::fs::write(kept.join("loss.png"), "1\n".repeat(2930)).unwrap();
    let style_copy = kept.join("preview.png");
    assert_fails_before_work(
        &kept,
        &["--style", style_copy.to_str().unwrap()],
        "preview.png: the style image would be overwritten by the run's preview.png",
    );
    let mask_copy = kept.join("loss.png");
    assert_fails_before_work(
        &kept,
        &["--mask", mask_copy.to_str().unwrap()],
        "loss.png: the mask would be overwritten by the run's loss.png",
    );
    let in_place = dir.path().join("a");
    let pattern = in_place.join("f_%04d.obj");
    let before = std::fs::read(in_place.join("f_0001.obj")).unwrap();
    assert_fails_before_work(
        &in_place,
        &["--mesh", pattern.to_str().unwrap()],
        "f_0001.obj: the output would overwrite this input; choose another --out",
    );
    assert_eq!(std::fs::read(in_place.join("f_0001.obj")).unwrap(), before);
    for name in ["f_0001.obj", "still.obj"] {
        let glob = dir.path().join("*").join(name);
        assert_fails_before_work(
            &dir.path().join("out"),
            &["--mesh", glob.to_str().unwrap()],
            "would both be written to",
        );
    }
}

#[test]
fn sequence_flags_are_checked() {
    let frames = asset("sequences/cloth_drape/cloth_%04d.obj");
    let out = meshstyle(&["stylize", "--mesh", &frames, "--frames", "5..70", "--quiet"]);
    assert_fails_with(&out, "frames 0..59");
    let out = meshstyle(&["stylize", "--frames", "0..2"]);
    assert_fails_with(&out, "embedded spot.obj is one still mesh");
    let spot = asset("meshes/spot.obj");
    let out = meshstyle(&["stylize", "--mesh", &spot, "--resume"]);
    assert_fails_with(&out, &format!("{spot} is one still mesh"));
    let out = meshstyle(&["stylize", "--mesh", &frames, "--frames", "3..1"]);
    assert_fails_with(&out, "after the last");
    // A negative number reaches the flag's own parser (clap took it for a flag).
    let out = meshstyle(&["stylize", "--mesh", &frames, "--frames", "-1..2"]);
    assert_fails_with(&out, "\"-1\" is not a frame index");
    let out = meshstyle(&["stylize", "--subdivide", "-1"]);
    assert_fails_with(&out, "expected a number of times");
}

/// A sequence warns before its first frame when a frame is small in the shot's views (a
/// cube at half size beside a whole one, at tiny's 64 px), and its report gives each frame's
/// refinement: one Loop step keeping the cube's 12 edges sharp.
#[test]
fn a_sequence_warns_before_it_starts_and_reports_each_frames_refinement() {
    use meshstyle_geom::io::{Format, write_mesh};
    let dir = tempfile::tempdir().unwrap();
    let (frames, out) = (dir.path().join("frames"), dir.path().join("out"));
    std::fs::create_dir_all(&frames).unwrap();
    for (t, scale) in [0.5, 1.0].into_iter().enumerate() {
        let mut mesh = meshstyle_geom::shapes::unit_cube();
        mesh.positions.iter_mut().for_each(|p| *p *= scale);
        write_mesh(&frames.join(format!("cube_{t}.ply")), &mesh, Format::Ply).unwrap();
    }
    let pattern = frames.join("cube_%d.ply");
    let run = |config: &Path, out: &Path| {
        let output = meshstyle(&[
            "stylize",
            "--mesh",
            pattern.to_str().unwrap(),
            "--preset",
            "tiny",
            "--subdivide",
            "1",
            "--config",
            config.to_str().unwrap(),
            "--backend",
            "cpu",
            "--out",
            out.to_str().unwrap(),
        ]);
        let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
        assert!(output.status.success(), "{stderr}");
        let report = read_report(out);
        (stderr, report)
    };
    // Under one rig for the shot, the half-size frame is small in the views.
    let shot = dir.path().join("shot.toml");
    std::fs::write(
        &shot,
        "held_out_views = 3\nevaluation_points = 1\nsequence_framing = \"shot\"\n",
    )
    .unwrap();
    let (stderr, report) = run(&shot, &out);
    let warning = stderr
        .find("warning: 1 of the frames asked for, from 0 to 0")
        .expect("frame 0 named as small");
    let first_frame = stderr.find("frame 0 (1/2)").expect("a line per frame");
    assert!(warning < first_frame, "warned before the work: {stderr}");
    assert_eq!(report["warnings"].as_array().unwrap().len(), 1);
    for record in report["frames"].as_array().unwrap() {
        assert_eq!(record["subdivisions"], 1);
        assert_eq!(record["sharp_edges"], 12);
    }
    // Framed frame by frame (the default), each fills its views: no warning.
    let (stderr, report) = run(&quick_config(dir.path()), &dir.path().join("own"));
    assert!(!stderr.contains("warning"), "{stderr}");
    assert!(report["warnings"].as_array().unwrap().is_empty());
}

/// A user mask on a sequence is a vertex property read from each frame: 1 everywhere keeps
/// every frame's input; a mask file (one mesh's vertices) is refused.
#[test]
fn a_sequence_takes_its_user_mask_from_each_frame() {
    use meshstyle_geom::io::{Format, read_mesh, write_mesh};
    let dir = tempfile::tempdir().unwrap();
    let (frames, out) = (dir.path().join("frames"), dir.path().join("out"));
    std::fs::create_dir_all(&frames).unwrap();
    for t in 0..3 {
        let mut mesh = meshstyle_geom::shapes::icosphere(2);
        let shift = glam::Vec3::new(0.1 * t as f32, 0.0, 0.0);
        mesh.positions.iter_mut().for_each(|p| *p += shift);
        mesh.attributes
            .insert("keep".into(), vec![1.0; mesh.positions.len()]);
        write_mesh(&frames.join(format!("ball_{t:02}.ply")), &mesh, Format::Ply).unwrap();
    }
    let pattern = frames.join("ball_%02d.ply");
    let args = |mask: &[&str]| {
        let mut args = vec![
            "stylize",
            "--mesh",
            pattern.to_str().unwrap(),
            "--preset",
            "tiny",
            "--backend",
            "cpu",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(mask);
        meshstyle(&args)
    };
    let output = args(&["--mask-field", "keep"]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    for t in 0..3 {
        let name = format!("ball_{t:02}.ply");
        let (input, result) = (
            read_mesh(&frames.join(&name)).unwrap(),
            read_mesh(&out.join(&name)).unwrap(),
        );
        let moved = input
            .positions
            .iter()
            .zip(&result.positions)
            .map(|(a, b)| a.distance(*b))
            .fold(0.0f32, f32::max);
        assert!(
            moved < 1e-5,
            "{name}: a mask of 1 kept it, yet it moved {moved}"
        );
    }
    let mask_file = dir.path().join("mask.txt");
    std::fs::write(&mask_file, "1\n").unwrap();
    let output = args(&["--mask", mask_file.to_str().unwrap()]);
    assert_fails_with(&output, "--mask-field");
}

/// With `fixed_mask` the stochastic mask is sampled once and pins the same vertices in every
/// frame; without it each frame pins its own. At λ = 0 (u = x) the pinned vertices are
/// exactly the unmoved ones.
#[test]
fn fixed_mask_pins_the_same_vertices_in_every_frame() {
    use meshstyle_geom::io::{Format, read_mesh, write_mesh};
    let dir = tempfile::tempdir().unwrap();
    let frames = dir.path().join("frames");
    std::fs::create_dir_all(&frames).unwrap();
    let mut inputs = Vec::new();
    for t in 0..3 {
        let mut mesh = meshstyle_geom::shapes::icosphere(2);
        let shift = glam::Vec3::new(0.05 * t as f32, 0.0, 0.0);
        mesh.positions.iter_mut().for_each(|p| *p += shift);
        write_mesh(&frames.join(format!("ball_{t}.ply")), &mesh, Format::Ply).unwrap();
        inputs.push(mesh);
    }
    let pinned_sets = |fixed: bool| -> Vec<Vec<usize>> {
        let out = dir.path().join(format!("out_{fixed}"));
        let config = dir.path().join(format!("mask_{fixed}.toml"));
        std::fs::write(
            &config,
            format!(
                "fixed_mask = {fixed}\ntemporal_alpha = 0.0\nkeep_volume = false\n\
                 held_out_views = 1\nevaluation_points = 1\n\
                 [[levels]]\nscale = 1.0\nlambda = 0.0\nlearning_rate = 0.01\n\
                 iterations = 6\nmask_ratio = 0.5\ncolor_iterations = 0\n"
            ),
        )
        .unwrap();
        let pattern = frames.join("ball_%d.ply");
        stylize_tiny(pattern.to_str().unwrap(), &config, &out, &[]);
        (0..3)
            .map(|t| {
                let result = read_mesh(&out.join(format!("ball_{t}.ply"))).unwrap();
                let unmoved: Vec<usize> = (0..result.positions.len())
                    .filter(|&v| result.positions[v] == inputs[t].positions[v])
                    .collect();
                let n = result.positions.len();
                assert!(
                    unmoved.len() >= n / 2 && unmoved.len() < n,
                    "frame {t}: {} of {n} vertices unmoved, yet half are pinned",
                    unmoved.len()
                );
                unmoved
            })
            .collect()
    };
    let fixed = pinned_sets(true);
    assert!(
        fixed[1] == fixed[0] && fixed[2] == fixed[0],
        "one mask for all frames"
    );
    let free = pinned_sets(false);
    assert!(free[1] != free[0], "each frame samples its own mask");
}

/// An animated glTF gives, besides a file per frame, one animated GLB with the input's
/// keyframe times whose frames are the per-frame outputs; only once every frame exists, made
/// with the same settings.
#[test]
fn an_animated_gltf_gives_an_animated_glb() {
    use meshstyle_geom::io::{Input, Sampling, read_input, read_mesh};
    let sequence = |path: &str| match read_input(path, Sampling::Keyframes).unwrap() {
        Input::Sequence(sequence) => sequence,
        Input::Mesh(_) => panic!("{path}: not animated"),
    };
    let dir = tempfile::tempdir().unwrap();
    let config = quick_config(dir.path());
    let input = asset("gltf/cloth_morph_suzanne_rot.glb");
    let out = dir.path().join("out");
    let run = |frames: &[&str]| stylize_tiny(&input, &config, &out, frames);
    let animation = out.join("cloth_morph_suzanne_rot.glb");
    // Frames 5..10 first (frame 5 without coherency), then 0..4: every frame exists with
    // this run's settings, but frame 5 is not coupled to frame 4's output, so no animation
    // until a resume makes 5..10 again.
    run(&["--frames", "5..10"]);
    assert!(!animation.exists(), "frames 0..4 are still missing");
    run(&["--frames", "0..4"]);
    assert!(!animation.exists(), "frame 5 is not coupled to frame 4");
    run(&["--resume"]);
    let (source, result) = (sequence(&input), sequence(animation.to_str().unwrap()));
    assert_eq!(result.times, source.times, "the input's timing");
    assert_eq!(result.frames.len(), 11);
    for (t, frame) in result.frames.iter().enumerate() {
        let written = read_mesh(&out.join(format!("cloth_morph_suzanne_rot_{t:04}.glb"))).unwrap();
        assert_eq!(frame.triangles, written.triangles, "frame {t}");
        let worst = frame
            .positions
            .iter()
            .zip(&written.positions)
            .map(|(a, b)| a.distance(*b))
            .fold(0.0f32, f32::max);
        assert!(worst < 1e-5, "frame {t} differs by {worst}");
    }
    let report = read_report(&out);
    assert_eq!(report["animation"], animation.display().to_string());
    // Frame 0 made again with another seed sits beside frames of the earlier seed: no
    // animation mixes them.
    std::fs::remove_file(&animation).unwrap();
    run(&["--frames", "0..0", "--seed", "3"]);
    assert!(!animation.exists(), "frames 1..10 were made with seed 0");
}

/// A 6-frame shot's farm script (chunks of 2) writing to `farm`, and the same frames stylized
/// in one run into `whole`; each frame Loop-subdivided once, so a chunk refines the frame
/// before its first for coherency as the whole run does.
struct FarmShot {
    _dir: tempfile::TempDir,
    script: std::path::PathBuf,
    farm: std::path::PathBuf,
    whole: std::path::PathBuf,
}

impl FarmShot {
    fn new() -> Self {
        let dir = tempfile::tempdir().unwrap();
        let config = dir.path().join("quick.toml");
        std::fs::write(&config, "held_out_views = 3\nevaluation_points = 1\n").unwrap();
        let frames = asset("sequences/cloth_drape/cloth_%04d.obj");
        let (farm, whole) = (dir.path().join("farm"), dir.path().join("whole"));
        let stylize = |out: &std::path::Path| {
            vec![
                "--mesh".to_string(),
                frames.clone(),
                "--preset".into(),
                "tiny".into(),
                "--config".into(),
                config.display().to_string(),
                "--backend".into(),
                "cpu".into(),
                "--quiet".into(),
                "--subdivide".into(),
                "1".into(),
                "--out".into(),
                out.display().to_string(),
            ]
        };
        let script = dir.path().join("shot.sbatch");
        let mut args: Vec<String> = [
            "farm", "slurm", "--chunk", "2", "--frames", "0..5", "--script",
        ]
        .map(String::from)
        .to_vec();
        args.push(script.display().to_string());
        args.push("--".into());
        args.extend(stylize(&farm));
        let mut whole_args = vec!["stylize".to_string()];
        whole_args.extend(stylize(&whole));
        whole_args.extend(["--frames".into(), "0..5".into()]);
        for args in [args, whole_args] {
            let output = meshstyle(&args.iter().map(String::as_str).collect::<Vec<_>>());
            assert!(
                output.status.success(),
                "{args:?}: {}",
                String::from_utf8_lossy(&output.stderr)
            );
        }
        Self {
            _dir: dir,
            script,
            farm,
            whole,
        }
    }

    /// The farm's frames are the whole run's, byte for byte.
    fn assert_farm_equals_whole(&self) {
        for t in 1..=6 {
            let name = format!("cloth_{t:04}.obj");
            let (a, b) = (
                std::fs::read(self.whole.join(&name)).unwrap(),
                std::fs::read(self.farm.join(&name)).unwrap(),
            );
            assert!(a == b, "{name}: the chunked run differs from the whole one");
        }
    }
}

/// `farm slurm` writes a job array of chunks, one task at a time, each `stylize --frames
/// FIRST..LAST --resume`; running its tasks in order (as Slurm does with `%1`, one after the
/// other) gives the same frames as one whole run.
#[test]
fn farm_slurm_chunks_equal_one_run() {
    let shot = FarmShot::new();
    let text = std::fs::read_to_string(&shot.script).unwrap();
    for line in [
        "#SBATCH --array=0-2%1",
        "--frames \"$first..$last\" --resume",
        "#SBATCH --output=",
    ] {
        assert!(text.contains(line), "{line} in\n{text}");
    }
    for task in 0..3 {
        let run = Command::new("bash")
            .arg(&shot.script)
            .env("SLURM_ARRAY_TASK_ID", task.to_string())
            .output()
            .unwrap();
        assert!(
            run.status.success(),
            "task {task}: {}",
            String::from_utf8_lossy(&run.stderr)
        );
    }
    shot.assert_farm_equals_whole();
    let report = read_report(&shot.whole);
    // The cloth's 41 × 41 grid, subdivided once: 81 × 81 vertices.
    assert_eq!(report["frames"][0]["vertices"], 6561);
    let bad = meshstyle(&["farm", "slurm", "--", "--mesh", &asset("meshes/spot.obj")]);
    assert_fails_with(&bad, "farm runs a sequence");
}

/// `farm slurm` refuses arguments that would break the script or every task, and escapes
/// what Slurm would expand.
#[test]
fn farm_slurm_checks_its_arguments() {
    let frames = asset("sequences/cloth_drape/cloth_%04d.obj");
    let farm = |extra: &[&str], stylize: &[&str]| {
        let mut args = vec!["farm", "slurm"];
        args.extend(extra);
        args.extend(["--", "--mesh", &frames]);
        args.extend(stylize);
        meshstyle(&args)
    };
    assert_fails_with(&farm(&["--chunk", "0"], &[]), "--chunk");
    assert_fails_with(
        &farm(&["--job-name", "a\nb"], &[]),
        "a job name is one non-empty line",
    );
    assert_fails_with(&farm(&[], &["--view"]), "a farm task has no display");
    // A folder as the script is refused before the output folder is made.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let script = dir.path().to_str().unwrap();
    let refused = farm(&["--script", script], &["--out", out.to_str().unwrap()]);
    assert_fails_with(&refused, "a folder, not a file to write");
    assert!(!out.exists(), "the output folder was made");
    // Settings every task would fail on are refused before the script is written.
    for (stylize, expected) in [
        (
            ["--style", "/no/style.png"],
            "cannot read the style image /no/style.png",
        ),
        (
            ["--config", "/no/c.toml"],
            "cannot read the config file /no/c.toml",
        ),
        (["--preset", "huge"], "unknown preset \"huge\""),
    ] {
        let refused = farm(&[], &stylize);
        assert!(refused.stdout.is_empty(), "no script for {stylize:?}");
        assert_fails_with(
            &refused,
            &format!("the stylize options after --: {expected}"),
        );
    }
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("shot 100%x");
    let script = farm(&[], &["--out", out.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&script.stdout);
    assert!(
        script.status.success() && text.contains("shot 100%%x"),
        "{text}"
    );
}

/// The farm script submitted to a real (one-node) Slurm, `sbatch --wait`, gives the same
/// frames as one whole run.
#[test]
fn farm_script_runs_under_slurm() {
    let answers = Command::new("sinfo")
        .arg("-h")
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(
        answers,
        "this test submits to Slurm, and no Slurm answers (sinfo): scripts/test starts a \
         one-node one with scripts/slurm-local (Debian: slurm-wlm and munge), or export \
         SLURM_CONF for yours"
    );
    let shot = FarmShot::new();
    let run = Command::new("timeout")
        .args(["600", "sbatch", "--wait"])
        .arg(&shot.script)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "sbatch --wait: {}{}",
        String::from_utf8_lossy(&run.stdout),
        String::from_utf8_lossy(&run.stderr)
    );
    shot.assert_farm_equals_whole();
}

/// Under `--subdivide auto:2` an unevenly tessellated cube (a grid on top, slivers on the
/// sides), wound some one way and some the other, has its long edges bisected, and the output
/// keeps the input's winding: about the flipped input triangles' share of the area winds
/// against the rest (Loop's smooth rule moves vertices within the faces, so the shares differ
/// a little; `tests/shape.rs` checks the winding triangle by triangle).
#[test]
fn bisected_triangles_keep_the_input_winding() {
    use meshstyle_geom::io::{Format, read_mesh, write_mesh};
    use meshstyle_geom::measure::triangle_area;
    use meshstyle_geom::winding::Winding;
    let dir = tempfile::tempdir().unwrap();
    let mut cube = meshstyle_geom::shapes::uneven_cube(8);
    let flipped_area: f64 = cube
        .triangles
        .iter_mut()
        .enumerate()
        .filter(|(t, _)| t % 5 == 0)
        .map(|(_, tri)| {
            tri.swap(1, 2);
            tri
        })
        .map(|tri| triangle_area(tri.map(|v| cube.positions[v as usize])))
        .sum();
    let input = dir.path().join("cube.obj");
    write_mesh(&input, &cube, Format::Obj).unwrap();
    let out = dir.path().join("out");
    let config = quick_config(dir.path());
    stylize_tiny(
        input.to_str().unwrap(),
        &config,
        &out,
        &["--subdivide", "auto:2"],
    );
    let report = read_report(&out);
    assert!(
        report["vertices_bisected"].as_u64().unwrap() > 0,
        "{report}"
    );
    let written = read_mesh(&out.join("cube_stylized.obj")).unwrap();
    let winding = Winding::of(&written);
    let rewound = winding.applied(&written).triangles;
    let area = |flipped: bool| -> f64 {
        (0..written.triangles.len())
            .filter(|&t| (rewound[t] != written.triangles[t]) == flipped)
            .map(|t| triangle_area(written.corners(t)))
            .sum()
    };
    let share = area(true) / (area(true) + area(false));
    let input_share = flipped_area / 6.0;
    assert!(
        (share - input_share).abs() < 0.25 * input_share,
        "{share} of the area against {input_share}"
    );
}

/// A mesh far from the origin beside its size (a cube moved 10⁵ away, whose 32-bit positions
/// lie on a grid of 0.45% of it) is stylized with a warning in report.json naming the file, as
/// is one of two cubes 25 apart, which fill 0.4% of each view; the same cube at the origin
/// gets none.
#[test]
fn a_mesh_far_from_the_origin_is_warned_about() {
    use meshstyle_geom::io::{Format, write_mesh};
    let dir = tempfile::tempdir().unwrap();
    let config = quick_config(dir.path());
    for (name, offset) in [("near", 0.0), ("far", 1e5), ("apart", 25.0)] {
        let cube = if name == "apart" {
            two_unit_cubes(offset)
        } else {
            let mut cube = meshstyle_geom::shapes::unit_cube();
            cube.positions.iter_mut().for_each(|p| p.x += offset);
            cube
        };
        let input = dir.path().join(format!("{name}.obj"));
        write_mesh(&input, &cube, Format::Obj).unwrap();
        let out = dir.path().join(name);
        let stderr = stylize_tiny(input.to_str().unwrap(), &config, &out, &[]);
        let report = read_report(&out);
        let warnings = report["warnings"].as_array().unwrap();
        let text = warnings
            .first()
            .and_then(|w| w.as_str())
            .unwrap_or_default();
        // --quiet (as stylize_tiny runs) silences the progress, not the warnings.
        assert_eq!(stderr.contains("warning: "), !text.is_empty(), "{stderr}");
        assert!(stderr.contains(text), "{stderr}");
        match name {
            "near" => assert!(warnings.is_empty(), "{warnings:?}"),
            "far" => assert!(text.contains("far.obj") && text.contains("0.45%"), "{text}"),
            _ => assert!(
                text.contains("apart.obj") && text.contains("its parts lie too far apart"),
                "{text}"
            ),
        }
    }
    // So far out that its 32-bit grid is over half its size, no view renders it: refused
    // (it ran, moved its vertices by noise and measured a distance ratio of NaN).
    let mut cube = meshstyle_geom::shapes::unit_cube();
    cube.positions.iter_mut().for_each(|p| p.x += 1e7);
    let input = dir.path().join("farther.obj");
    write_mesh(&input, &cube, Format::Obj).unwrap();
    let args = [
        "stylize",
        "--mesh",
        input.to_str().unwrap(),
        "--preset",
        "tiny",
    ];
    assert_fails_with(
        &meshstyle(&args),
        "farther.obj: its coordinates are so large beside its size that as 32-bit floats its \
         vertices lie on a grid of 57.7% of its size",
    );
    // `render` draws what its 32-bit positions hold (here the cube itself, as 10⁷ + 1 is a
    // float), with the warning: the same picture as the cube at the origin. Its cameras'
    // transforms used to squash it.
    let render = |mesh: &std::path::Path, png: &std::path::Path| {
        let args = [
            "render",
            mesh.to_str().unwrap(),
            "--out",
            png.to_str().unwrap(),
        ];
        meshstyle(&[&args[..], &["--size", "32", "--backend", "cpu"]].concat())
    };
    let (far_png, near_png) = (dir.path().join("far.png"), dir.path().join("near.png"));
    let output = render(&input, &far_png);
    let said = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{said}");
    assert!(
        said.contains("warning: ") && said.contains("grid of 57.7"),
        "{said}"
    );
    let near = dir.path().join("cube.obj");
    write_mesh(&near, &meshstyle_geom::shapes::unit_cube(), Format::Obj).unwrap();
    assert!(render(&near, &near_png).status.success());
    let pixels = |png: &std::path::Path| image::open(png).unwrap().to_rgb8().into_raw();
    assert!(
        pixels(&far_png) == pixels(&near_png),
        "the far cube renders as the near one"
    );
}

/// An output format that has no place for the input's attributes says so before the run
/// (they were dropped silently); PLY keeps them, and is not warned about.
#[test]
fn attributes_the_output_format_cannot_hold_are_warned_about() {
    use meshstyle_geom::io::{Format, read_mesh, write_mesh};
    let dir = tempfile::tempdir().unwrap();
    let config = quick_config(dir.path());
    let mut cube = meshstyle_geom::shapes::unit_cube();
    let heat = (0..cube.vertex_count()).map(|i| i as f32 / 8.0).collect();
    cube.attributes.insert("heat".into(), heat);
    let input = dir.path().join("cube.ply");
    write_mesh(&input, &cube, Format::Ply).unwrap();
    for (format, warned) in [("obj", true), ("ply", false)] {
        let out = dir.path().join(format);
        let stderr = stylize_tiny(
            input.to_str().unwrap(),
            &config,
            &out,
            &["--format", format],
        );
        let warning = "cube.ply: the output format, OBJ, has no place for its heat";
        assert_eq!(stderr.contains(warning), warned, "{format}: {stderr}");
        if format == "ply" {
            let written = read_mesh(&out.join("cube_stylized.ply")).unwrap();
            assert!(
                written.attributes.contains_key("heat"),
                "{:?}",
                written.attributes.keys()
            );
        }
    }
}

/// A textured model's UVs and materials, which no output keeps, are warned about before the
/// run (they were dropped silently), and a plain mesh is not.
#[test]
fn texture_coordinates_and_materials_are_warned_about() {
    let dir = tempfile::tempdir().unwrap();
    let config = quick_config(dir.path());
    let spot = std::fs::read_to_string(asset("meshes/spot.obj")).unwrap();
    let textured = dir.path().join("textured.obj");
    std::fs::write(
        &textured,
        format!("mtllib spot.mtl\nvt 0.5 0.5\nusemtl skin\n{spot}"),
    )
    .unwrap();
    let warning = "its texture coordinates and materials are not kept";
    let stderr = stylize_tiny(
        textured.to_str().unwrap(),
        &config,
        &dir.path().join("a"),
        &[],
    );
    assert!(
        stderr.contains(&format!("textured.obj: {warning}")),
        "{stderr}"
    );
    let stderr = stylize_tiny(
        &asset("meshes/spot.obj"),
        &config,
        &dir.path().join("b"),
        &[],
    );
    assert!(!stderr.contains(warning), "{stderr}");
}

/// A style_scale under what the style image can be used at says so (0.1, 0.25 and 0.5 gave
/// byte-identical meshes, silently); at 1 there is no warning (the near cube of
/// `a_mesh_far_from_the_origin_is_warned_about`).
#[test]
fn a_style_scale_the_style_cannot_take_is_warned_about() {
    let dir = tempfile::tempdir().unwrap();
    let config = quick_config(dir.path());
    let out = dir.path().join("small");
    let stderr = stylize_tiny(
        &asset("meshes/spot.obj"),
        &config,
        &out,
        &["--style-scale", "0.1"],
    );
    let warning = "style_scale 0.1 × the finest level's 64 px asks for the style image at a \
                   long side of 6 px; it is used at 48 px, the least that keeps its short side \
                   at 32 px for VGG16's relu4 layers: a smaller style_scale gives the same";
    assert!(stderr.contains(warning), "{stderr}");
    // An image too narrow for the renders' size at style_scale 1 is told its shape is why.
    let strip = dir.path().join("strip.png");
    image::RgbImage::from_fn(400, 16, |x, _| image::Rgb([(x % 256) as u8, 90, 200]))
        .save(&strip)
        .unwrap();
    let narrow = stylize_tiny(
        &asset("meshes/spot.obj"),
        &config,
        &dir.path().join("narrow"),
        &["--style", strip.to_str().unwrap()],
    );
    assert!(
        narrow.contains("it is used at 800 px, the least that keeps the short side of so narrow an image (400×16)"),
        "{narrow}"
    );
    let report = read_report(&out);
    let warnings = report["warnings"].as_array().unwrap();
    assert!(
        warnings
            .iter()
            .any(|w| w.as_str().unwrap().contains(warning)),
        "{warnings:?}"
    );
}

/// The result does not depend on the mesh's units: Spot scaled by 10⁶ moves as far, relative
/// to its size, as Spot itself (AdamW's ε is in units of the bounding radius; at an absolute
/// 1e-8 the steps of a mesh 10⁵ across were 7 times shorter, and 10⁸ across none at all), with
/// a weight decay too (it shrank a step's displacement by lr · radius · decay, and diverged).
#[test]
fn a_mesh_is_stylized_alike_at_any_scale() {
    use meshstyle_geom::io::{Format, read_mesh, write_mesh};
    let dir = tempfile::tempdir().unwrap();
    let plain = quick_config(dir.path());
    let decayed = dir.path().join("decayed.toml");
    std::fs::write(
        &decayed,
        "held_out_views = 3\nevaluation_points = 1\nweight_decay = 20.0\n",
    )
    .unwrap();
    let spot = read_mesh(Path::new(&asset("meshes/spot.obj"))).unwrap();
    let relative_change = |scale: f32, config: &Path| {
        let mut input = spot.clone();
        input.positions.iter_mut().for_each(|p| *p *= scale);
        let path = dir.path().join(format!("spot_{scale}.obj"));
        write_mesh(&path, &input, Format::Obj).unwrap();
        let out = dir.path().join(format!("out_{scale}"));
        stylize_tiny(path.to_str().unwrap(), config, &out, &[]);
        let output = read_mesh(&out.join(format!("spot_{scale}_stylized.obj"))).unwrap();
        let moved: f32 = input
            .positions
            .iter()
            .zip(&output.positions)
            .map(|(a, b)| a.distance(*b))
            .sum();
        moved / input.positions.len() as f32 / scale
    };
    let mut unit_changes = Vec::new();
    for config in [&plain, &decayed] {
        let (unit, large) = (relative_change(1.0, config), relative_change(1e6, config));
        assert!(unit > 0.0, "the run moved nothing");
        assert!(
            (large / unit - 1.0).abs() < 0.05,
            "{}: {large} against {unit}",
            config.display()
        );
        unit_changes.push(unit);
    }
    assert!(
        unit_changes[1] < 0.9 * unit_changes[0],
        "the weight decay kept {} of {}",
        unit_changes[1],
        unit_changes[0]
    );
}

/// The unit cube and a copy of it `apart` units along x, as one mesh.
fn two_unit_cubes(apart: f32) -> meshstyle_geom::Mesh {
    let mut cubes = meshstyle_geom::shapes::unit_cube();
    let n = cubes.positions.len() as u32;
    let far: Vec<glam::Vec3> = cubes
        .positions
        .iter()
        .map(|p| *p + glam::Vec3::X * apart)
        .collect();
    let shifted: Vec<[u32; 3]> = cubes.triangles.iter().map(|t| t.map(|v| v + n)).collect();
    cubes.positions.extend(far);
    cubes.triangles.extend(shifted);
    cubes
}

/// A config under which a `tiny` run never finishes on its own: one level of a million
/// iterations, and then a few of the colour stage.
fn endless_config(dir: &Path) -> std::path::PathBuf {
    let config = dir.join("endless.toml");
    let level = "{ scale = 1.0, lambda = 1.0, learning_rate = 0.005, iterations = 1000000, \
                 mask_ratio = 0.0, color_iterations = 5 }";
    let text = format!("held_out_views = 3\nevaluation_points = 1\nlevels = [{level}]\n");
    std::fs::write(&config, text).unwrap();
    config
}

/// When [`interrupted`] sends its signals.
#[cfg(unix)]
enum SignalWhen {
    /// This long after the start.
    After(std::time::Duration),
    /// Once stderr has a line containing this text.
    Line(&'static str),
}

/// Runs `meshstyle ARGS`, sends it SIGINT `signals` times `when` it should, `gap` apart, and
/// waits (at most two minutes) for it to exit: its exit code and stderr.
#[cfg(unix)]
fn interrupted(
    args: &[&str],
    when: SignalWhen,
    (signals, gap): (usize, std::time::Duration),
) -> (Option<i32>, String) {
    use std::io::BufRead;
    use std::time::{Duration, Instant};
    let mut child = Command::new(env!("CARGO_BIN_EXE_meshstyle"))
        .args(args)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("the binary runs");
    let stderr = std::io::BufReader::new(child.stderr.take().unwrap());
    let (lines, received) = std::sync::mpsc::channel();
    let reader = std::thread::spawn(move || {
        let mut all = String::new();
        for line in stderr.lines().map(Result::unwrap) {
            all += &format!("{line}\n");
            let _ = lines.send(line);
        }
        all
    });
    match when {
        SignalWhen::After(delay) => std::thread::sleep(delay),
        SignalWhen::Line(text) => loop {
            match received.recv_timeout(Duration::from_secs(120)) {
                Ok(line) if line.contains(text) => break,
                Ok(_) => {}
                Err(error) => {
                    let _ = child.kill();
                    panic!("{args:?}: no line with {text:?} ({error})");
                }
            }
        },
    }
    // Without a gap, one `kill` sends them all, microseconds apart.
    let pid = child.id().to_string();
    let (commands, per_command) = match gap.is_zero() {
        true => (1, signals),
        false => (signals, 1),
    };
    for _ in 0..commands {
        let pids = vec![pid.as_str(); per_command];
        let sent = Command::new("kill")
            .arg("-INT")
            .args(&pids)
            .status()
            .unwrap();
        assert!(sent.success(), "kill -INT {pids:?}");
        std::thread::sleep(gap);
    }
    let deadline = Instant::now() + Duration::from_secs(120);
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if Instant::now() > deadline {
            child.kill().unwrap();
            panic!("{args:?} did not stop within two minutes of SIGINT");
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    (status.code(), reader.join().unwrap())
}

/// The names of the files in `dir`; none where it does not exist.
fn files_in(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .map(|entries| {
            entries
                .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default()
}

/// No temporary file of an atomic write is left in `dir`.
fn assert_no_temporaries(dir: &Path) {
    let left: Vec<String> = files_in(dir)
        .into_iter()
        .filter(|name| name.contains(".tmp"))
        .collect();
    assert!(left.is_empty(), "temporaries left: {left:?}");
}

/// Ctrl-C stops `stylize` after the current iteration: one mesh's outputs are written for the
/// state so far; a sequence keeps its finished frames, not the one stopped at (`--resume`
/// redoes it), and writes nothing when none was finished; the exit status is 130 either way.
/// A second Ctrl-C ends the process at once, leaving no empty output folder; the first
/// delivered twice does not.
#[cfg(unix)]
#[test]
fn ctrl_c_stops_the_run_and_writes_what_it_has() {
    use std::time::Duration;
    let dir = tempfile::tempdir().unwrap();
    let config = endless_config(dir.path());
    let config = config.to_str().unwrap();
    let out = dir.path().join("mesh");
    let spot = asset("meshes/spot.obj");
    let run = |mesh: &str, out: &Path, signals: (usize, Duration)| {
        let owned = out.to_str().unwrap().to_string();
        let mut args = vec!["stylize", "--preset", "tiny", "--backend", "cpu"];
        args.extend(["--config", config, "--mesh", mesh, "--out", &owned]);
        // Stopped before the colour stage, whose palette matching wanted its colours.
        args.extend(["--stages", "displacement,color"]);
        interrupted(&args, SignalWhen::Line("displacement level 1/1"), signals)
    };
    let (code, stderr) = run(&spot, &out, ONE);
    assert_eq!(code, Some(130), "{stderr}");
    assert!(
        stderr.contains("stopping after the current step"),
        "{stderr}"
    );
    let report = read_report(&out);
    assert_eq!(report["stopped_early"], true);
    assert!(
        report["held_out"].is_null() && stderr.contains("held-out measure is left out"),
        "not measured, to end soon: {stderr}"
    );
    let info = meshstyle(&["info", out.join("spot_stylized.obj").to_str().unwrap()]);
    assert!(info.status.success(), "the result so far reads back");
    assert!(out.join("preview.png").is_file());
    assert_no_temporaries(&out);

    // A sequence stopped in its first frame has finished nothing, and writes nothing.
    let frames = asset("sequences/cloth_drape/cloth_%04d.obj");
    let sequence_out = dir.path().join("sequence");
    let (code, stderr) = run(&frames, &sequence_out, ONE);
    assert_eq!(code, Some(130), "{stderr}");
    assert!(stderr.contains("nothing was written"), "{stderr}");
    assert!(
        !sequence_out.join("cloth_0001.obj").exists() && !sequence_out.join("report.json").exists(),
        "an unfinished frame is not written"
    );
    assert_no_temporaries(&sequence_out);

    // Stopped as its second frame starts, it keeps the first and reports where it stopped.
    let two = dir.path().join("two");
    let mut args = vec![
        "stylize",
        "--preset",
        "tiny",
        "--backend",
        "cpu",
        "--mesh",
        &frames,
    ];
    args.extend(["--frames", "0..1", "--out", two.to_str().unwrap()]);
    let (code, stderr) = interrupted(&args, SignalWhen::Line("frame 1 (2/2)"), ONE);
    assert_eq!(code, Some(130), "{stderr}");
    assert!(
        stderr.contains("stopped at frame 1") && stderr.contains("--resume to go on from it"),
        "{stderr}"
    );
    assert!(two.join("cloth_0001.obj").is_file() && !two.join("cloth_0002.obj").exists());
    let report = read_report(&two);
    assert_eq!(report["interrupted"], 1);
    assert_eq!(report["frames"].as_array().map(Vec::len), Some(1));
    assert_no_temporaries(&two);

    let twice = dir.path().join("twice");
    let (code, stderr) = run(&spot, &twice, (2, Duration::from_millis(50)));
    assert_eq!(code, Some(130), "{stderr}");
    assert!(
        stderr.contains("interrupted again: quitting at once")
            && !stderr.contains("stopped before"),
        "quit at once: {stderr}"
    );
    // Quit at once before anything was written, it leaves no temporary file, nor the empty
    // output folder it made.
    assert_no_temporaries(&twice);
    assert!(!twice.exists(), "{stderr}");

    // One request delivered twice at once (as `timeout -s INT` does, to the command and its
    // group) is one request: the outputs so far are written (the second used to quit at once,
    // writing nothing). The kernel may merge the two signals, so the echo rule itself is
    // tested in `interrupt`'s unit test.
    let echoed = dir.path().join("echoed");
    let (code, stderr) = run(&spot, &echoed, (2, Duration::ZERO));
    assert_eq!(code, Some(130), "{stderr}");
    assert!(!stderr.contains("interrupted again"), "{stderr}");
    assert_eq!(read_report(&echoed)["stopped_early"], true);
}

/// One SIGINT, for [`interrupted`].
#[cfg(unix)]
const ONE: (usize, std::time::Duration) = (1, std::time::Duration::ZERO);

/// A stop asked for after the last iteration skips the held-out measure (slowed here: the style
/// at 4× with every column) and writes the finished result at once, exiting 0; so does one
/// while the measure runs.
#[cfg(unix)]
#[test]
fn a_stop_after_the_last_iteration_writes_without_measuring() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("slow_held_out.toml");
    let level = "{ scale = 1.0, lambda = 1.0, learning_rate = 0.002, iterations = 1, \
                 mask_ratio = 0.0, color_iterations = 0 }";
    let text = format!(
        "style_scale = 4.0\nmax_style_columns = 0\nmax_render_columns = 0\n\
         evaluation_points = 1\nlevels = [{level}]\n"
    );
    std::fs::write(&config, &text).unwrap();
    let out = dir.path().join("out");
    let mut args = vec!["stylize", "--preset", "tiny", "--backend", "cpu"];
    args.extend(["--config", config.to_str().unwrap()]);
    args.extend(["--out", out.to_str().unwrap()]);
    let (code, stderr) = interrupted(&args, SignalWhen::Line("1/1 loss"), ONE);
    assert_eq!(code, Some(0), "the work was whole: {stderr}");
    assert!(stderr.contains("held-out measure is left out"), "{stderr}");
    let report = read_report(&out);
    assert!(report["held_out"].is_null() && report["stopped_early"] == false);
    assert!(out.join("spot_stylized.obj").is_file());

    // Asked for while the measure runs (64 views), it leaves the measure out as well.
    std::fs::write(&config, format!("held_out_views = 64\n{text}")).unwrap();
    let measuring = SignalWhen::Line("measuring the result from 64 held-out views");
    let (code, stderr) = interrupted(&args, measuring, ONE);
    assert_eq!(code, Some(0), "the work was whole: {stderr}");
    assert!(stderr.contains("held-out measure is left out"), "{stderr}");
    assert!(read_report(&out)["held_out"].is_null(), "{stderr}");
}

/// A stop asked for while the run is still preparing (here refining Spot to 187K vertices, which
/// takes seconds in a debug build) ends it there, before any iteration, with nothing written.
#[cfg(unix)]
#[test]
fn a_stop_while_preparing_ends_at_once_with_nothing_written() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("new/out");
    let spot = asset("meshes/spot.obj");
    let mut args = vec!["stylize", "--preset", "tiny", "--backend", "cpu", "--quiet"];
    args.extend(["--subdivide", "3", "--mesh", &spot]);
    args.extend(["--out", out.to_str().unwrap()]);
    let delay = std::time::Duration::from_millis(500);
    let (code, stderr) = interrupted(&args, SignalWhen::After(delay), ONE);
    assert_eq!(code, Some(130), "{stderr}");
    assert!(stderr.contains("nothing was written"), "{stderr}");
    // Nor is an empty output folder left, wherever the stop came.
    assert!(!dir.path().join("new").exists(), "{stderr}");
}

/// A sequence's report.json is written after every frame, so a run killed outright leaves one
/// that `--resume` checks its settings by; without it, each frame's stamp checks the frame.
#[cfg(unix)]
#[test]
fn a_killed_sequence_leaves_a_report_that_resume_checks() {
    use std::time::{Duration, Instant};
    let dir = tempfile::tempdir().unwrap();
    let config = quick_config(dir.path());
    let frames = asset("sequences/cloth_drape/cloth_%04d.obj");
    let out = dir.path().join("killed");
    let args = |extra: &[&str]| {
        let mut args = vec!["stylize", "--mesh", &frames, "--preset", "tiny", "--quiet"];
        args.extend(["--config", config.to_str().unwrap(), "--backend", "cpu"]);
        args.extend(["--out", out.to_str().unwrap()]);
        args.extend(extra.iter().copied());
        args.into_iter().map(str::to_string).collect::<Vec<_>>()
    };
    let mut child = Command::new(env!("CARGO_BIN_EXE_meshstyle"))
        .args(args(&["--frames", "0..20"]))
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(120);
    while !out.join("report.json").exists() {
        assert!(
            Instant::now() < deadline,
            "no report.json within two minutes"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(
        child.try_wait().unwrap().is_none(),
        "report.json came before the run's end"
    );
    child.kill().unwrap();
    child.wait().unwrap();
    let run = |extra: &[&str]| {
        let args = args(extra);
        meshstyle(&args.iter().map(String::as_str).collect::<Vec<_>>())
    };
    assert_fails_with(
        &run(&["--frames", "0..1", "--resume", "--seed", "9"]),
        "says its frames were made with another seed",
    );
    // Another config (quarter turns, which tiny settles on with a field anyway) and a field.
    let turned = dir.path().join("turned.toml");
    let quick = std::fs::read_to_string(&config).unwrap();
    std::fs::write(&turned, format!("{quick}orientation_rotations = 4\n")).unwrap();
    let (turned, field) = (turned.to_str().unwrap(), "constant:1,0,0");
    assert_fails_with(
        &run(&[
            "--frames",
            "0..1",
            "--resume",
            "--config",
            turned,
            "--orientation",
            field,
        ]),
        "made with another config (orientation_rotations) and orientation",
    );
    // Without the report each frame's stamp still says how it was made: the frames of seed 0
    // are stylized again under seed 9, not kept.
    std::fs::remove_file(out.join("report.json")).unwrap();
    // Without --quiet, the run says why it makes each frame again.
    let mut loud = args(&["--frames", "0..1", "--resume", "--seed", "9"]);
    loud.retain(|arg| arg != "--quiet");
    let restamped = meshstyle(&loud.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(restamped.status.success());
    let said = String::from_utf8_lossy(&restamped.stderr);
    assert!(
        said.contains("making frame 0 again: the settings, the shot's input frames"),
        "{said}"
    );
    let report = read_report(&out);
    assert_eq!(
        report["frames"][0]["resumed"], false,
        "frame 0, made with seed 0"
    );
    assert_eq!(report["frames"][0]["made_again"], "settings_changed");
    // A style file rewritten in place with other pixels is another style, though its path is
    // the same; a report.json that is not a report is refused, not taken for a missing one.
    let style = dir.path().join("style.png");
    std::fs::copy(asset("styles/gravel.png"), &style).unwrap();
    let style = style.to_str().unwrap();
    assert!(
        run(&["--frames", "0..0", "--style", style, "--seed", "9"])
            .status
            .success()
    );
    std::fs::copy(asset("styles/brick.png"), style).unwrap();
    assert_fails_with(
        &run(&[
            "--frames", "0..1", "--resume", "--style", style, "--seed", "9",
        ]),
        "made with another style image (the file at that path holds other pixels)",
    );
    // Neither text that is not JSON nor a JSON object that is not a report is a report.
    for text in ["{not json", r#"{"x": 1}"#] {
        std::fs::write(out.join("report.json"), text).unwrap();
        assert_fails_with(
            &run(&["--frames", "0..1", "--resume", "--seed", "9"]),
            "report.json is not a report of meshstyle's",
        );
    }
}

/// With a field and no orientation_rotations, tiny's small renders take quarter turns (the
/// default K = 8's 45° copies of the style would be too small for relu4), where they used to
/// fail the run; report.json says the K used, chosen or not.
#[test]
fn a_field_on_small_renders_takes_quarter_turns() {
    let dir = tempfile::tempdir().unwrap();
    let config = quick_config(dir.path());
    let out = dir.path().join("turned");
    stylize_tiny(
        &asset("meshes/spot.obj"),
        &config,
        &out,
        &["--orientation", "constant:1,0,0"],
    );
    let report = read_report(&out);
    assert_eq!(report["config"]["orientation_rotations"], 4);
    assert_eq!(report["orientation"], "constant:1,0,0");
    // With the style at twice the render size the default K = 8 fits, and is said too (the
    // report said null).
    let out = dir.path().join("eighths");
    let extra = ["--orientation", "constant:1,0,0", "--style-scale", "2"];
    stylize_tiny(&asset("meshes/spot.obj"), &config, &out, &extra);
    let report = read_report(&out);
    assert_eq!(report["config"]["orientation_rotations"], 8);
}

/// An `--orientation attribute:NAME` that a later frame lacks fails before any frame is
/// written, naming that frame (it used to fail when the run reached it).
#[test]
fn a_missing_field_attribute_fails_before_the_first_frame() {
    let dir = tempfile::tempdir().unwrap();
    let tetrahedron = |with_field: bool| {
        let field = if with_field {
            "property float dir_x\nproperty float dir_y\nproperty float dir_z\n"
        } else {
            ""
        };
        let value = if with_field { " 1 0 0" } else { "" };
        let vertices: String = ["0 0 0", "1 0 0", "0 1 0", "0 0 1"]
            .iter()
            .map(|p| format!("{p}{value}\n"))
            .collect();
        format!(
            "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n\
             property float z\n{field}element face 4\nproperty list uchar int vertex_indices\n\
             end_header\n{vertices}3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n"
        )
    };
    std::fs::write(dir.path().join("t_0.ply"), tetrahedron(true)).unwrap();
    std::fs::write(dir.path().join("t_1.ply"), tetrahedron(false)).unwrap();
    let frames = dir.path().join("t_%d.ply");
    let out = dir.path().join("out");
    let run = |steering: [&str; 2]| {
        let mut args = vec!["stylize", "--mesh", frames.to_str().unwrap()];
        args.extend(["--preset", "tiny", "--backend", "cpu"]);
        args.extend(steering);
        meshstyle(&[&args[..], &["--out", out.to_str().unwrap()]].concat())
    };
    // The frame is named by its file, folder and all.
    let file = dir.path().join("t_1.ply");
    let output = run(["--orientation", "attribute:dir"]);
    assert_fails_with(&output, &format!("{}: --orientation", file.display()));
    assert!(!out.join("t_0.ply").exists(), "no frame was written first");
    let output = run(["--mask-field", "dir_x"]);
    assert_fails_with(&output, &format!("{}", file.display()));
    assert_fails_with(&output, "dir_x");
}

/// A reader that has gone (`meshstyle info … | head`, `stylize 2>&1 | head -1`) does not make
/// the binary panic, and a run still writes its outputs and succeeds.
#[test]
fn closed_pipes_neither_panic_nor_lose_a_run() {
    use std::process::Stdio;
    let spawn = |args: &[&str], closed_stdout: bool| {
        let mut child = Command::new(env!("CARGO_BIN_EXE_meshstyle"))
            .args(args)
            .stdout(if closed_stdout {
                Stdio::piped()
            } else {
                Stdio::null()
            })
            .stderr(Stdio::piped())
            .spawn()
            .expect("the binary runs");
        // Close the read ends at once: every write to them fails with a broken pipe.
        drop(child.stdout.take());
        drop(child.stderr.take());
        child.wait().expect("the binary ends")
    };
    let spot = asset("meshes/spot.obj");
    let status = spawn(&["info", &spot, "--json"], true);
    assert!(status.success(), "info to a closed pipe: {status}");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let config = quick_config(dir.path());
    let args = [
        "stylize",
        "--mesh",
        &spot,
        "--preset",
        "tiny",
        "--backend",
        "cpu",
    ];
    let mut args = args.to_vec();
    args.extend([
        "--config",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let status = spawn(&args, true);
    assert!(status.success(), "stylize to closed pipes: {status}");
    assert!(out.join("spot_stylized.obj").is_file() && out.join("report.json").is_file());
}

/// A sequence warns about the frames it runs, not the others: of two cubes, frame 0 has a
/// vertex no triangle uses and frame 1 a triangle with a repeated corner, and each run of one
/// frame names only its own (they named a frame the run never wrote, or called frame 0's
/// welding the shot's).
#[test]
fn a_sequence_warns_only_about_the_frames_asked_for() {
    use meshstyle_geom::io::{Format, write_mesh};
    let dir = tempfile::tempdir().unwrap();
    let config = quick_config(dir.path());
    for t in 0..2 {
        let mut cube = meshstyle_geom::shapes::unit_cube();
        if t == 0 {
            cube.positions.push(glam::Vec3::splat(0.5));
        } else {
            cube.triangles.push([0, 0, 1]);
        }
        write_mesh(
            &dir.path().join(format!("cube_{t}.ply")),
            &cube,
            Format::Ply,
        )
        .unwrap();
    }
    let frames = dir.path().join("cube_%d.ply");
    let frames = frames.to_str().unwrap();
    let run = |range: &str| {
        stylize_tiny(
            frames,
            &config,
            &dir.path().join(range),
            &["--frames", range],
        )
    };
    let dropped = "cube_1.ply: 1 of its triangles has two corners at one vertex";
    let unused = "cube_0.ply: 1 of its vertices is used by no triangle";
    let first = run("0..0");
    assert!(
        !first.contains(dropped) && first.contains(unused),
        "{first}"
    );
    let second = run("1..1");
    assert!(
        second.contains(dropped) && !second.contains("used by no triangle"),
        "{second}"
    );
}

/// `stylize --fps` samples an animated glTF at that rate (AnimatedMorphCube: 127 keyframes, 9
/// frames at 2 fps), report.json records it, a resume at another rate is refused, and a
/// still mesh or a pattern of files refuses it.
#[test]
fn an_animated_gltf_is_stylized_at_a_frame_rate() {
    let dir = tempfile::tempdir().unwrap();
    let config = quick_config(dir.path());
    let cube = asset("gltf/AnimatedMorphCube.gltf");
    let out = dir.path().join("out");
    let stderr = stylize_tiny(&cube, &config, &out, &["--fps", "2", "--frames", "0..1"]);
    assert!(
        stderr.contains("done: 2 of frames 0..1 (9 in the sequence)"),
        "{stderr}"
    );
    let report = read_report(&out);
    assert_eq!(report["fps"], 2.0);
    let mut other_rate = vec!["stylize", "--mesh", &cube, "--preset", "tiny", "--fps", "3"];
    other_rate.extend(["--config", config.to_str().unwrap(), "--backend", "cpu"]);
    other_rate.extend(["--resume", "--out", out.to_str().unwrap(), "--quiet"]);
    assert_fails_with(&meshstyle(&other_rate), "made with another fps");
    let spot = asset("meshes/spot.obj");
    let still = meshstyle(&["stylize", "--mesh", &spot, "--fps", "2"]);
    assert_fails_with(&still, "is one still mesh");
    let files = asset("sequences/cloth_drape/cloth_%04d.obj");
    let pattern = meshstyle(&["stylize", "--mesh", &files, "--fps", "2"]);
    assert_fails_with(&pattern, "names files, whose frames are as they are");
}
