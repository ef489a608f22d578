//! Orientation control end to end (Sec. 3.3): a stripe style on a sphere, steered by a field.
//! The relief's direction is read off the structure tensor of the difference between the
//! output's and the input's renders from a fixed view.

use std::path::{Path, PathBuf};

use glam::{Vec2, Vec3};
use meshstyle_app::render::Backend;
use meshstyle_app::stylize::progress::Mode;
use meshstyle_app::stylize::views::Framing;
use meshstyle_app::stylize::{Options, run};
use meshstyle_geom::camera::ViewDirection;
use meshstyle_geom::io::{Format, Sampling, read_mesh, write_mesh};
use meshstyle_geom::orientation::OrientationSpec;
use meshstyle_geom::{Mesh, shapes};
use meshstyle_gpu::{Material, Scene, cpu};

/// Render size of the runs and of the measuring views.
const SIZE: u32 = 96;

/// Horizontal stripes of period 8 px, a pattern with one clear direction.
fn write_stripes(path: &Path) {
    let image = image::RgbImage::from_fn(128, 128, |_, y| {
        let v = 0.5 + 0.5 * (std::f32::consts::TAU * y as f32 / 8.0).sin();
        image::Rgb([(255.0 * v) as u8; 3])
    });
    image.save(path).unwrap();
}

/// How a test stylizes on the CPU: at what size, on which VGG16 layers, how fast and for how long.
struct Budget {
    resolution: u32,
    layers: &'static str,
    learning_rate: f32,
    iterations: usize,
}

/// The CPU's: 96 px, relu2_1 to relu4_1, 60 iterations at 0.003.
const CPU: Budget = Budget {
    resolution: SIZE,
    layers: r#""relu2_1", "relu3_1", "relu4_1""#,
    learning_rate: 0.003,
    iterations: 60,
};

/// A sphere stylized with the stripes under `orientation` within `budget`: one level, K = 4,
/// relief within 2 px, at a constant step size (the budgets were measured with one).
fn stylize_sphere(dir: &Path, orientation: &str, budget: &Budget) -> (Mesh, Mesh) {
    let (mesh_path, style) = (dir.join("sphere.ply"), dir.join("stripes.png"));
    let sphere = shapes::icosphere(4);
    if !mesh_path.exists() {
        write_mesh(&mesh_path, &sphere, Format::Ply).unwrap();
        write_stripes(&style);
    }
    let out: PathBuf = dir.join(orientation.replace([':', ','], "_"));
    std::fs::create_dir_all(&out).unwrap();
    let config = out.join("budget.toml");
    std::fs::write(
        &config,
        format!(
            "resolution = {}\nlayers = [{}]\norientation_rotations = 4\nheld_out_views = 1\n\
             evaluation_points = 1\nrelief_depth = 2.0\nfinal_rate = 1.0\nsubdivide = 0\nlevels = [{{ scale = 1.0, \
             lambda = 1.0, learning_rate = {}, iterations = {}, mask_ratio = 0.0, \
             color_iterations = 0 }}]\n",
            budget.resolution,
            budget.layers,
            budget.learning_rate,
            budget.iterations
        ),
    )
    .unwrap();
    let options = Options {
        mesh: Some(mesh_path),
        style: Some(style),
        out,
        preset: "draft".into(),
        config: Some(config),
        seed: 1,
        backend: Backend::Cpu,
        mask: None,
        stages: None,
        loss: None,
        format: None,
        weights: None,
        subdivide: None,
        style_scale: None,
        palette_matching: true,
        orientation: Some(orientation.parse::<OrientationSpec>().unwrap()),
        sampling: Sampling::Keyframes,
        progress: Mode::Quiet,
    };
    let summary = run(&options).unwrap_or_else(|e| {
        panic!("{e:#}\nRun the tests with scripts/test: it installs a software adapter")
    });
    (sphere, read_mesh(&summary.mesh_path).unwrap())
}

/// The gradient of the grey-level difference of the output's and the input's renders from
/// `direction`, at every pixel well inside both silhouettes.
fn difference_gradients(input: &Mesh, output: &Mesh, direction: ViewDirection) -> Vec<Vec2> {
    let view = Framing::of(&input.positions).view(direction, SIZE);
    let render = |mesh: &Mesh| {
        let opposite = meshstyle_geom::topology::opposite_across_edges(&mesh.triangles);
        let scene = Scene::of_mesh(mesh, &opposite);
        let rendered = cpu::render(&scene, &[view], &Material::default()).remove(0);
        let background = Material::default().background;
        let inside: Vec<bool> = rendered
            .image
            .pixels
            .iter()
            .map(|p| *p != background)
            .collect();
        let grey: Vec<f32> = rendered
            .image
            .pixels
            .iter()
            .map(|p| p.dot(Vec3::ONE) / 3.0)
            .collect();
        (grey, inside)
    };
    let ((a, inside_a), (b, inside_b)) = (render(input), render(output));
    let n = SIZE as usize;
    let well_inside = |x: usize, y: usize| {
        (y.saturating_sub(3)..=(y + 3).min(n - 1)).all(|yy| {
            (x.saturating_sub(3)..=(x + 3).min(n - 1))
                .all(|xx| inside_a[yy * n + xx] && inside_b[yy * n + xx])
        })
    };
    let d = |x: usize, y: usize| b[y * n + x] - a[y * n + x];
    let mut out = Vec::new();
    for y in 1..n - 1 {
        for x in 1..n - 1 {
            if well_inside(x, y) {
                out.push(Vec2::new(d(x + 1, y) - d(x - 1, y), d(x, y + 1) - d(x, y - 1)) * 0.5);
            }
        }
    }
    assert!(out.len() > 1000, "only {} pixels inside", out.len());
    out
}

/// The direction (degrees in [0, 180), image axes with y up) along which the relief's
/// stripes run: perpendicular to the structure tensor's dominant gradient direction; and the
/// tensor's coherence (λ₁ − λ₂)/(λ₁ + λ₂).
fn stripe_direction(gradients: &[Vec2]) -> (f32, f32) {
    let (mut xx, mut xy, mut yy) = (0.0f64, 0.0f64, 0.0f64);
    for g in gradients {
        let (gx, gy) = (g.x as f64, -g.y as f64);
        xx += gx * gx;
        xy += gx * gy;
        yy += gy * gy;
    }
    let gradient_angle = 0.5 * (2.0 * xy).atan2(xx - yy);
    let coherence = ((xx - yy).powi(2) + 4.0 * xy * xy).sqrt() / (xx + yy);
    let stripes = (gradient_angle.to_degrees() + 90.0).rem_euclid(180.0);
    (stripes as f32, coherence as f32)
}

/// The share of the relief's gradient along `field` on the surface: with h the output's
/// displacement along the input's normals, the area-weighted mean of (∇h · f̂)² over |∇h|² on
/// the triangles the training views see well (|y| < 0.7 of the unit sphere). Stripes running
/// along the field have their gradient across it: near 0; no preferred direction: 1/2.
fn share_along(input: &Mesh, output: &Mesh, field: impl Fn(Vec3) -> Vec3) -> f32 {
    let normals = meshstyle_geom::normals::vertex_normals(&input.positions, &input.triangles);
    let height: Vec<f32> = (0..input.positions.len())
        .map(|v| (output.positions[v] - input.positions[v]).dot(normals[v]))
        .collect();
    let (mut along, mut total) = (0.0f64, 0.0f64);
    for t in &input.triangles {
        let p = t.map(|v| input.positions[v as usize]);
        let h = t.map(|v| height[v as usize]);
        let normal = (p[1] - p[0]).cross(p[2] - p[0]);
        let area2 = normal.length();
        let centre = (p[0] + p[1] + p[2]) / 3.0;
        if area2 <= 0.0 || centre.y.abs() > 0.7 {
            continue;
        }
        let n = normal / area2;
        // ∇h = Σ_i h_i (n × e_i) / (2A), e_i the edge opposite corner i, counter-clockwise.
        let gradient = (0..3)
            .map(|i| h[i] * n.cross(p[(i + 2) % 3] - p[(i + 1) % 3]))
            .sum::<Vec3>()
            / area2;
        let f = field(centre);
        let f = (f - f.dot(n) * n).normalize_or_zero();
        along += (area2 * gradient.dot(f).powi(2)) as f64;
        total += (area2 * gradient.length_squared()) as f64;
    }
    (along / total) as f32
}

/// The direction in degrees (0° along x, 90° along y) of the relief's stripes on the sphere
/// stylized under `field` within `budget`, seen from the front; checked to be clear.
fn stripe_angle(dir: &Path, field: &str, budget: &Budget) -> f32 {
    let (input, output) = stylize_sphere(dir, field, budget);
    let front = ViewDirection::new(0.0, 0.0);
    let (angle, coherence) = stripe_direction(&difference_gradients(&input, &output, front));
    eprintln!("{field}: stripes at {angle:.1}°, coherence {coherence:.2}");
    assert!(
        coherence > 0.15,
        "{field}: no clear direction (coherence {coherence:.2})"
    );
    angle
}

/// Under constant:1,0,0 the style's horizontal stripes run along x; under constant:0,1,0 they
/// turn by 90° ± 20°.
#[test]
fn a_constant_field_turns_the_relief_with_it() {
    let dir = tempfile::tempdir().unwrap();
    let along_x = stripe_angle(dir.path(), "constant:1,0,0", &CPU);
    let along_y = stripe_angle(dir.path(), "constant:0,1,0", &CPU);
    let turn = (along_y - along_x).rem_euclid(180.0);
    assert!(
        (70.0..=110.0).contains(&turn),
        "x field: stripes at {along_x:.1}°, y field: {along_y:.1}°: a turn of {turn:.1}°, not 90° ± 20°"
    );
    assert!(
        !(20.0..=160.0).contains(&along_x),
        "the x field's stripes run along x: {along_x:.1}°"
    );
}

#[test]
fn an_around_field_gives_rings_about_its_axis() {
    let dir = tempfile::tempdir().unwrap();
    let circles = |p: Vec3| Vec3::Y.cross(p);
    let (input, around) = stylize_sphere(dir.path(), "around:0,1,0", &CPU);
    let rings = share_along(&input, &around, circles);
    // Meridians, the stripes of a field along Y, cross those circles everywhere.
    let (_, meridians) = stylize_sphere(dir.path(), "constant:0,1,0", &CPU);
    let across = share_along(&input, &meridians, circles);
    eprintln!(
        "share of the relief's gradient along circles about Y: around {rings:.2}, \
         constant:0,1,0 {across:.2}"
    );
    assert!(
        rings < 0.3 && across > 0.6,
        "around:0,1,0: {rings:.2} of the relief's gradient runs along the circles about Y \
         (rings have it across them: near 0), constant:0,1,0 {across:.2} (meridians: near 1)"
    );
}

#[test]
fn pixel_weights_prefer_the_rotation_along_the_field() {
    use meshstyle_app::stylize::orientation::OrientationGuide;
    let guide = OrientationGuide::new(Vec::new(), 8);
    // Pixels (y down): along +x, along 45° (up and right), nothing, vertical but on background.
    let screen = [
        Vec2::new(1.0, 0.0),
        Vec2::new(0.7, -0.7),
        Vec2::ZERO,
        Vec2::new(0.0, 1.0),
    ];
    let coverage = [true, true, true, false];
    let weights = guide.weights(&screen, Some(&coverage), 2);
    let at = |k: usize, i: usize| weights.data[k * 4 + i];
    for i in 0..3 {
        let total: f32 = (0..8).map(|k| at(k, i)).sum();
        assert!(
            (total - 1.0).abs() < 1e-5,
            "pixel {i}: weights sum to {total}"
        );
    }
    assert!(at(0, 0) > 0.8, "+x: rotation 0 ({})", at(0, 0));
    assert!(
        (at(1, 0) - 0.1 * at(0, 0)).abs() < 1e-3,
        "a neighbour weighs a tenth"
    );
    assert!(at(4, 0) == 0.0, "the opposite direction weighs nothing");
    assert!(
        at(1, 1) > 0.8,
        "45° counter-clockwise: rotation 1 ({})",
        at(1, 1)
    );
    assert!(
        (0..8).all(|k| (at(k, 2) - 0.125).abs() < 1e-6),
        "no field: uniform"
    );
    assert!((0..8).all(|k| at(k, 3) == 0.0), "background: nothing");
    // A short projection (the field nearly along the view) fades towards uniform.
    let faded = guide.weights(&[Vec2::new(0.1, 0.0)], None, 1);
    assert!(faded.data[0] < at(0, 0) && faded.data[0] > 0.125);
}

/// The neural-neighbour target at relu2_1 and relu3_1 of `images` in `groups`.
fn nn_target<S: meshstyle_gpu::style::StyleBackend>(
    style: &S,
    images: &[meshstyle_gpu::vgg::FeatureMap],
    groups: &[usize],
) -> S::Target {
    use meshstyle_gpu::style::{LossKind, Subsample};
    style
        .target(
            LossKind::NeuralNeighbour,
            &[2, 4],
            images,
            groups,
            Subsample::default(),
        )
        .unwrap()
}

/// An icosphere stretched and rippled along x, so that no view sees a symmetric shape.
fn wavy_ellipsoid() -> meshstyle_geom::Mesh {
    let mut sphere = shapes::icosphere(3);
    for p in &mut sphere.positions {
        *p *= Vec3::new(1.0, 0.8, 0.9) * (1.0 + 0.1 * (5.0 * p.x).sin());
    }
    sphere
}

/// The inputs of the guided-loss comparison: a wavy ellipsoid under an `around` field, one
/// 48 px view and four rotations of a stripe style.
struct GuidedCase {
    sphere: Mesh,
    opposite: Vec<[Option<u32>; 3]>,
    guide: meshstyle_app::stylize::orientation::OrientationGuide,
    views: Vec<meshstyle_gpu::View>,
    images: Vec<meshstyle_gpu::vgg::FeatureMap>,
    groups: Vec<usize>,
}

impl GuidedCase {
    fn new(dir: &Path) -> Self {
        use meshstyle_app::stylize::orientation::OrientationGuide;
        use meshstyle_geom::orientation::orientation_field;
        let stripes = dir.join("stripes.png");
        write_stripes(&stripes);
        let style = image::open(&stripes).unwrap().to_rgb8();
        let sphere = wavy_ellipsoid();
        let field = orientation_field(&sphere, &"around:0,1,0".parse().unwrap()).unwrap();
        let size = 48;
        let views = Framing::of(&sphere.positions).views(&[ViewDirection::new(30.0, 20.0)], size);
        let opposite = meshstyle_geom::topology::opposite_across_edges(&sphere.triangles);
        let (images, groups) =
            meshstyle_app::style_image::style_set(&style, size, 4, true).unwrap();
        Self {
            sphere,
            opposite,
            guide: OrientationGuide::new(field, 4),
            views,
            images,
            groups,
        }
    }

    /// The mean loss over the views with the style's rotations in `groups`.
    fn loss<R, S>(
        &self,
        renderer: &R,
        style: &S,
        groups: &[usize],
        weighting: meshstyle_app::stylize::evaluate::Weighting,
    ) -> anyhow::Result<f64>
    where
        R: meshstyle_gpu::DifferentiableRenderer,
        S: meshstyle_gpu::style::StyleBackend,
    {
        use meshstyle_app::stylize::evaluate::mean_loss;
        let scene = Scene::of_mesh(&self.sphere, &self.opposite);
        let target = nn_target(style, &self.images, groups);
        mean_loss(renderer, style, &target, &scene, &self.views, weighting)
    }

    /// The guided loss with the style's rotations in `groups` and its gradient w.r.t. the
    /// vertex positions (Eq. 2 through the renderer's backward pass, as an iteration takes it).
    fn gradient<R, S>(&self, renderer: &R, style: &S, groups: &[usize]) -> (f64, Vec<Vec3>)
    where
        R: meshstyle_gpu::DifferentiableRenderer,
        S: meshstyle_gpu::style::StyleBackend,
    {
        use meshstyle_app::stylize::evaluate::{Weighting, view_losses};
        let scene = Scene::of_mesh(&self.sphere, &self.opposite);
        let target = nn_target(style, &self.images, groups);
        let weighting = Weighting {
            background: false,
            orientation: Some(&self.guide),
        };
        let losses = view_losses(
            renderer,
            style,
            &target,
            &scene,
            &self.views,
            weighting,
            &mut 0,
        )
        .unwrap();
        let gradient = renderer
            .backward(
                &scene,
                &self.views,
                &Material::default(),
                &losses.rendered,
                &losses.grad_images,
            )
            .unwrap();
        (losses.loss, gradient.positions)
    }
}

/// The guided loss (the field rendered flat on the device, K = 4 groups weighted per pixel) and
/// its gradient w.r.t. the vertex positions are the same on wgpu as on the CPU, and the loss
/// differs from the unguided union of the same rotations. (The end-to-end runs above are on the
/// CPU: on lavapipe an iteration takes about 9 s.)
#[test]
fn the_guided_loss_and_its_gradient_agree_between_the_backends() {
    use meshstyle_app::stylize::evaluate::Weighting;
    use meshstyle_gpu::cpu::style::CpuStyle;
    use meshstyle_gpu::vgg::VggWeights;
    use meshstyle_gpu::wgpu_backend::style::GpuStyle;
    use meshstyle_gpu::{CpuRenderer, WgpuRenderer};

    let dir = tempfile::tempdir().unwrap();
    let case = GuidedCase::new(dir.path());
    let weights = VggWeights::embedded();
    let guided = Weighting {
        background: false,
        orientation: Some(&case.guide),
    };
    let cpu_style = CpuStyle::new(&weights);
    let cpu = case
        .loss(&CpuRenderer, &cpu_style, &case.groups, guided)
        .unwrap();
    let mismatched = case.loss(&CpuRenderer, &cpu_style, &case.groups, Weighting::default());
    assert!(
        mismatched.is_err_and(|e| e.to_string().contains("1 groups")),
        "one plane of weights against four groups is an error"
    );
    let union_groups = vec![0; case.groups.len()];
    let union = case
        .loss(
            &CpuRenderer,
            &cpu_style,
            &union_groups,
            Weighting::default(),
        )
        .unwrap();
    let gpu_renderer = WgpuRenderer::new().unwrap_or_else(|e| {
        panic!("{e}\nRun the tests with scripts/test: it installs a software adapter")
    });
    let gpu_style = GpuStyle::new(std::sync::Arc::clone(&gpu_renderer.context), &weights).unwrap();
    let gpu = case
        .loss(&gpu_renderer, &gpu_style, &case.groups, guided)
        .unwrap();
    eprintln!("guided loss: CPU {cpu:.6}, GPU {gpu:.6}; the union of the rotations {union:.6}");
    assert!(
        (cpu - gpu).abs() <= 1e-3 * cpu.abs(),
        "CPU {cpu} against GPU {gpu}"
    );
    assert!(
        (cpu - union).abs() > 1e-3,
        "the field changes the loss: {cpu} vs {union}"
    );
    let (cpu_loss, cpu_gradient) = case.gradient(&CpuRenderer, &cpu_style, &case.groups);
    let (gpu_loss, gpu_gradient) = case.gradient(&gpu_renderer, &gpu_style, &case.groups);
    assert!(
        (cpu_loss - gpu_loss).abs() <= 1e-3 * cpu_loss.abs(),
        "with the gradient: CPU {cpu_loss} against GPU {gpu_loss}"
    );
    assert_gradients_agree(&cpu_gradient, &gpu_gradient);
}

/// The GPU's position gradient is within 0.5% of the CPU's largest entry, entry by entry.
fn assert_gradients_agree(cpu: &[Vec3], gpu: &[Vec3]) {
    let largest = cpu
        .iter()
        .map(|g| g.abs().max_element())
        .fold(0.0, f32::max);
    let error = cpu
        .iter()
        .zip(gpu)
        .map(|(c, g)| (*c - *g).abs().max_element())
        .fold(0.0, f32::max);
    eprintln!("position gradient: largest entry {largest:e}, largest difference {error:e}");
    assert!(largest > 0.0, "the guided loss moves the vertices");
    assert!(
        error <= 5e-3 * largest,
        "GPU and CPU position gradients differ by {error:e}, {:.2}% of the largest entry",
        100.0 * error / largest
    );
}
