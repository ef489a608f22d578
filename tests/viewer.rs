//! The viewer window under a display (scripts/test starts Xvfb and sets DISPLAY): `view`'s
//! screenshot shows the mesh, `stylize --view` shows the result after the run and writes the
//! outputs, and without a display both fail with a clear error.

mod common;

use std::path::Path;
use std::process::{Command, Output};

use common::{assert_stylize_outputs, asset};

/// Runs the binary; with `display` false, DISPLAY and WAYLAND_DISPLAY are removed.
fn meshstyle(args: &[&str], display: bool) -> Output {
    let mut command = Command::new(env!("CARGO_BIN_EXE_meshstyle"));
    command.args(args);
    if display {
        assert!(
            std::env::var_os("DISPLAY").is_some(),
            "the viewer tests need an X display: run them through scripts/test, which starts \
             Xvfb (apt-get install xvfb), or set DISPLAY"
        );
    } else {
        command.env_remove("DISPLAY").env_remove("WAYLAND_DISPLAY");
    }
    command.output().expect("the binary runs")
}

fn check_success(output: &Output, what: &str) {
    assert!(
        output.status.success(),
        "{what} failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
}

/// The share of the screenshot's pixels that are neither the window's background nor the
/// pane's white: the mesh's shading (grey, darker than the white pane).
fn mesh_share(path: &Path) -> f64 {
    let image = image::open(path).expect("a PNG").to_rgb8();
    let shaded = image
        .pixels()
        .filter(|p| {
            let [r, g, b] = p.0.map(i32::from);
            let grey = (r - g).abs() < 24 && (g - b).abs() < 24;
            grey && (60..235).contains(&r)
        })
        .count();
    shaded as f64 / (image.width() * image.height()) as f64
}

#[test]
fn view_screenshot_shows_the_mesh() {
    let dir = tempfile::tempdir().unwrap();
    let shot = dir.path().join("view.png");
    let output = meshstyle(
        &[
            "view",
            &asset("meshes/spot.obj"),
            "--style",
            &asset("styles/great_wave.png"),
            "--screenshot",
            shot.to_str().unwrap(),
        ],
        true,
    );
    check_success(&output, "view --screenshot");
    let share = mesh_share(&shot);
    assert!(
        (0.05..0.6).contains(&share),
        "the mesh covers {:.1}% of the window",
        100.0 * share
    );
}

/// A screenshot's name must be a PNG's, as render's --out must (it wrote PNG data under a
/// .jpg name); one that cannot be written is said once (the OS error came twice).
#[test]
fn screenshot_paths_are_checked_and_their_errors_said_once() {
    let spot = asset("meshes/spot.obj");
    let jpg = meshstyle(&["view", &spot, "--screenshot", "shot.jpg"], false);
    let stderr = String::from_utf8_lossy(&jpg.stderr);
    assert!(
        !jpg.status.success() && stderr.contains("shot.jpg: the picture is written as PNG"),
        "{stderr}"
    );
    let unwritable = meshstyle(
        &["view", &spot, "--screenshot", "/no/such/dir/shot.png"],
        true,
    );
    let stderr = String::from_utf8_lossy(&unwritable.stderr);
    assert!(!unwritable.status.success(), "{stderr}");
    assert_eq!(
        stderr.matches("/no/such/dir does not exist").count(),
        1,
        "{stderr}"
    );
    assert!(!stderr.contains("No such file or directory"), "{stderr}");
}

/// A sequence (a glob) gets its timeline, compared with itself side by side.
#[test]
fn view_shows_a_sequence_beside_another() {
    let dir = tempfile::tempdir().unwrap();
    let shot = dir.path().join("sequence.png");
    let frames = asset("sequences/cloth_drape/cloth_*.obj");
    let output = meshstyle(
        &[
            "view",
            &frames,
            "--compare",
            &frames,
            "--screenshot",
            shot.to_str().unwrap(),
        ],
        true,
    );
    check_success(&output, "view PATTERN --compare PATTERN --screenshot");
    let share = mesh_share(&shot);
    assert!(share > 0.1, "the two cloths cover {:.1}%", 100.0 * share);
}

#[test]
fn stylize_view_shows_the_result_and_writes_the_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let (out, shot) = (dir.path().join("out"), dir.path().join("live.png"));
    let output = meshstyle(
        &[
            "stylize",
            "--preset",
            "tiny",
            "--backend",
            "cpu",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
            "--view",
            "--screenshot",
            shot.to_str().unwrap(),
        ],
        true,
    );
    check_success(&output, "stylize --view --screenshot");
    assert_stylize_outputs(
        &out,
        "spot_stylized.obj",
        &String::from_utf8_lossy(&output.stderr),
    );
    // Two panes (stylized and input) show a mesh each.
    let share = mesh_share(&shot);
    assert!(share > 0.1, "the meshes cover {:.1}%", 100.0 * share);
}

#[test]
fn no_display_is_a_clear_error() {
    let output = meshstyle(&["view", &asset("meshes/spot.obj")], false);
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("no display") && stderr.contains("Xvfb"),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    let output = meshstyle(&["stylize", "--preset", "tiny", "--view"], false);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        !output.status.success() && stderr.contains("no display"),
        "{stderr}"
    );
    // Built for X11 only: a Wayland session without XWayland is told so, not sent to winit.
    let output = Command::new(env!("CARGO_BIN_EXE_meshstyle"))
        .args(["view", &asset("meshes/spot.obj")])
        .env_remove("DISPLAY")
        .env("WAYLAND_DISPLAY", "wayland-0")
        .output()
        .expect("the binary runs");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        !output.status.success() && stderr.contains("without XWayland"),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    // The files are read first: a missing mesh is named, display or not.
    let missing = std::env::temp_dir().join("meshstyle-no-such-mesh.obj");
    let output = meshstyle(&["view", missing.to_str().unwrap()], false);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        !output.status.success() && stderr.contains("meshstyle-no-such-mesh.obj"),
        "{stderr}"
    );
}
