//! What each optimisation stage (Sec. 4.1) optimises: its parameter, its step size, its mask,
//! the scene it renders and the gradient it follows. The level runner knows none of this.

use glam::Vec3;
use meshstyle_geom::Mesh;
use meshstyle_geom::mask::{fully_kept, stochastic, union};
use meshstyle_geom::normals::vertex_normals;
use meshstyle_gpu::SceneGradient;

use super::config::{Config, Level, Stage};

/// The positions and colours the levels hand on.
#[derive(Clone, Debug)]
pub struct MeshState {
    pub positions: Vec<Vec3>,
    pub colors: Option<Vec<Vec3>>,
}

impl Stage {
    /// The stage's name in progress lines.
    pub fn label(self) -> &'static str {
        match self {
            Stage::Displacement => "displacement",
            Stage::Color => "colour",
        }
    }

    /// Its iterations at `level`.
    pub fn iterations(self, level: &Level) -> usize {
        match self {
            Stage::Displacement => level.iterations,
            Stage::Color => level.color_iterations,
        }
    }

    /// The current value of its parameter x (positions, or colours: the material's base colour
    /// where the mesh has none).
    pub fn parameter(self, state: &MeshState, base_color: Vec3) -> Vec<Vec3> {
        match self {
            Stage::Displacement => state.positions.clone(),
            Stage::Color => state
                .colors
                .clone()
                .unwrap_or_else(|| vec![base_color; state.positions.len()]),
        }
    }

    /// The input's value of its parameter, which the user mask pins to.
    pub fn original(self, mesh: &Mesh, base_color: Vec3) -> Vec<Vec3> {
        match self {
            Stage::Displacement => mesh.positions.clone(),
            Stage::Color => mesh
                .colors
                .clone()
                .unwrap_or_else(|| vec![base_color; mesh.positions.len()]),
        }
    }

    /// The state with x as its parameter (colours clamped to [0, 1]).
    pub fn with_parameter(self, state: &MeshState, x: &[Vec3]) -> MeshState {
        match self {
            Stage::Displacement => MeshState {
                positions: x.to_vec(),
                colors: state.colors.clone(),
            },
            Stage::Color => MeshState {
                positions: state.positions.clone(),
                colors: Some(x.iter().map(|c| c.clamp(Vec3::ZERO, Vec3::ONE)).collect()),
            },
        }
    }

    /// AdamW's step size and weight decay: displacements in units of the bounding radius, so
    /// that a step shrinks the displacement by `learning_rate · weight_decay` at any size.
    pub fn step(self, level: &Level, config: &Config, radius: f32) -> (f32, f32) {
        let rate = self.learning_rate(level, config);
        match self {
            Stage::Displacement => (rate * radius, config.weight_decay / radius),
            Stage::Color => (rate, 0.0),
        }
    }

    /// The learning rate as configured: the level's (bounding radii per step) for the
    /// displacement, `color_learning_rate` for the colours.
    pub fn learning_rate(self, level: &Level, config: &Config) -> f32 {
        match self {
            Stage::Displacement => level.learning_rate,
            Stage::Color => config.color_learning_rate,
        }
    }

    /// AdamW's ε in the gradient's units: a displacement's gradient scales as 1 / the bounding
    /// radius, so that a mesh of any size (Spot at 10⁵ or 10⁸ units) takes the same steps.
    pub fn adam_epsilon(self, radius: f32) -> f32 {
        match self {
            Stage::Displacement => super::adam::EPSILON / radius,
            Stage::Color => super::adam::EPSILON,
        }
    }

    /// Whether it moves vertices (and so keeps the shape constraints).
    pub fn moves_vertices(self) -> bool {
        self == Stage::Displacement
    }

    /// The stochastic mask ratio it uses at `level` (colours have none).
    pub fn mask_ratio(self, level: &Level) -> f32 {
        match self {
            Stage::Displacement => level.mask_ratio,
            Stage::Color => 0.0,
        }
    }

    /// The parameters pinned at level `l` (Algorithm 1, line 5): the stochastic mask of ratio
    /// r_ℓ united with the user mask's fully kept vertices for displacements; those alone for
    /// colours. A partial weight w is not pinned in u: it scales the vertex's change in x by
    /// 1 − w ([`super::optimize`]'s `Parameter::solve`), where pinning u at every step would
    /// shrink its change geometrically (w = 0.5 kept 0.6% of it).
    pub fn mask(
        self,
        level: &Level,
        l: usize,
        user: Option<&[f32]>,
        n: usize,
        seed: u64,
    ) -> anyhow::Result<Vec<f32>> {
        Ok(match self {
            Stage::Displacement => {
                let random = stochastic(n, level.mask_ratio, seed ^ (l as u64 + 1))?;
                match user {
                    Some(user) => union(&[&random, &fully_kept(user)]),
                    None => random,
                }
            }
            Stage::Color => user.map_or(vec![0.0; n], fully_kept),
        })
    }

    /// ∂L/∂x of its parameter. With `along_normals`, a position gradient keeps only its
    /// component along the vertex normals of `state`: relief is displacement along the normal,
    /// and the tangential part only slides the surface over itself.
    pub fn gradient(
        self,
        gradient: SceneGradient,
        state: &MeshState,
        triangles: &[[u32; 3]],
        along_normals: bool,
    ) -> Vec<Vec3> {
        match self {
            Stage::Displacement if along_normals => {
                let normals = vertex_normals(&state.positions, triangles);
                gradient
                    .positions
                    .iter()
                    .zip(&normals)
                    .map(|(g, n)| g.dot(*n) * *n)
                    .collect()
            }
            Stage::Displacement => gradient.positions,
            Stage::Color => gradient.colors,
        }
    }
}
