//! Orientation fields (Sec. 3.3): a unit tangent vector per vertex that says which way the
//! style's patterns should run there, or zero where there is no preference.
//!
//! Every field is projected onto the vertex's tangent plane, t = f − (f·n) n, and normalised;
//! where |t| vanishes (the field is along the normal, or zero) the vertex gets the zero vector.

use std::str::FromStr;

use glam::Vec3;

use crate::error::{GeomError, Result, ordinal};
use crate::mesh::Mesh;
use crate::normals::vertex_normals;

/// How to make an orientation field, as `--orientation` spells it.
#[derive(Clone, Debug, PartialEq)]
pub enum OrientationSpec {
    /// `constant:X,Y,Z`: one world direction.
    Constant(Vec3),
    /// `around:X,Y,Z`: circles about the axis through the mesh's centre (a swirl),
    /// f(p) = a × (p − c).
    Around(Vec3),
    /// `curl:SCALE[,SEED]`: curl noise ∇ × ψ of a smooth random potential ψ whose features are
    /// about `scale` × the mesh's bounding radius across (Bridson et al. 2007).
    Curl { scale: f32, seed: u64 },
    /// `attribute:NAME`: a per-vertex 3-vector read from the mesh (PLY properties `NAME_x
    /// NAME_y NAME_z`, glTF attribute `_NAME`).
    Attribute(String),
}

impl std::fmt::Display for OrientationSpec {
    /// The spec as `--orientation` spells it (directions as parsed: unit vectors).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Constant(d) => write!(f, "constant:{},{},{}", d.x, d.y, d.z),
            Self::Around(a) => write!(f, "around:{},{},{}", a.x, a.y, a.z),
            Self::Curl { scale, seed } => write!(f, "curl:{scale},{seed}"),
            Self::Attribute(name) => write!(f, "attribute:{name}"),
        }
    }
}

impl FromStr for OrientationSpec {
    type Err = String;

    fn from_str(text: &str) -> std::result::Result<Self, String> {
        let (kind, rest) = text.split_once(':').ok_or_else(|| {
            format!("{text:?}: expected constant:X,Y,Z, around:X,Y,Z, curl:SCALE[,SEED] or attribute:NAME")
        })?;
        let numbers = || -> std::result::Result<Vec<f32>, String> {
            rest.split(',')
                .map(|v| match v.trim().parse::<f32>() {
                    Ok(x) if x.is_finite() => Ok(x),
                    Ok(_) => Err(format!(
                        "{text:?}: {v:?} is not a finite 32-bit number (within ±3.4e38)"
                    )),
                    Err(_) => Err(format!("{text:?}: {v:?} is not a number")),
                })
                .collect()
        };
        let vector = || -> std::result::Result<Vec3, String> {
            match numbers()?.as_slice() {
                [x, y, z] if Vec3::new(*x, *y, *z) != Vec3::ZERO => {
                    Ok(balanced(Vec3::new(*x, *y, *z)).normalize())
                }
                [_, _, _] => Err(format!("{text:?}: the direction is zero")),
                _ => Err(format!("{text:?}: expected three numbers X,Y,Z")),
            }
        };
        match kind {
            "constant" => Ok(Self::Constant(vector()?)),
            "around" => Ok(Self::Around(vector()?)),
            "curl" => curl_spec(text, rest),
            "attribute" if !rest.trim().is_empty() => Ok(Self::Attribute(rest.trim().into())),
            _ => Err(format!(
                "{text:?}: expected constant:X,Y,Z, around:X,Y,Z, curl:SCALE[,SEED] or attribute:NAME"
            )),
        }
    }
}

/// `curl:SCALE[,SEED]` from its `rest` after the colon (`text` the whole spec, for errors): the
/// seed is read as a whole 64-bit number, so that every seed is its own noise.
fn curl_spec(text: &str, rest: &str) -> std::result::Result<OrientationSpec, String> {
    let expected = || {
        format!(
            "{text:?}: expected curl:SCALE[,SEED] with SCALE between {} and {} (the noise's \
             features across, in bounding radii) and a whole SEED from 0 to {}",
            CURL_SCALES.start(),
            CURL_SCALES.end(),
            u64::MAX
        )
    };
    let (scale, seed) = match rest.split_once(',') {
        Some((scale, seed)) => (scale, Some(seed)),
        None => (rest, None),
    };
    let scale = scale
        .trim()
        .parse::<f32>()
        .ok()
        .filter(|s| CURL_SCALES.contains(s))
        .ok_or_else(expected)?;
    let seed = match seed {
        Some(seed) => seed.trim().parse::<u64>().map_err(|_| expected())?,
        None => 0,
    };
    Ok(OrientationSpec::Curl { scale, seed })
}

/// The curl noise's feature sizes that `curl:SCALE` may ask for, in bounding radii: finer
/// than a thousandth of the mesh, the noise varies within a triangle; coarser than a thousand
/// times it, the field is one direction.
const CURL_SCALES: std::ops::RangeInclusive<f32> = 1e-3..=1e3;

/// `v` scaled so that its largest component is ±1 (zero stays zero), so that squaring its
/// components neither overflows nor underflows: (1e20, 1e20, 1e20) has a direction, though
/// its squared length is beyond f32.
fn balanced(v: Vec3) -> Vec3 {
    let largest = v.abs().max_element();
    if largest > 0.0 && largest.is_finite() {
        v / largest
    } else {
        v
    }
}

/// The orientation field of `spec` on `mesh`: unit tangent vectors, zero where it vanishes.
pub fn orientation_field(mesh: &Mesh, spec: &OrientationSpec) -> Result<Vec<Vec3>> {
    orientation_field_advected(mesh, spec, RestFrame::of(&mesh.positions))
}

/// Where a frame's vertices were in the first frame of its shot, and the radius that sizes
/// curl noise: the first frame's bounding radius, the same for every frame, so that the
/// noise keeps its scale when the carried rest positions change extent.
#[derive(Clone, Copy, Debug)]
pub struct RestFrame<'a> {
    pub positions: &'a [Vec3],
    pub radius: f32,
}

impl<'a> RestFrame<'a> {
    /// `positions` at rest, sized by their own bounding radius (a single mesh, or a shot's
    /// first frame).
    pub fn of(positions: &'a [Vec3]) -> Self {
        Self {
            positions,
            radius: crate::camera::bounding_sphere(positions).1,
        }
    }
}

/// [`orientation_field`] on a frame of a sequence, with curl noise carried along by the motion
/// (Fig. 14): the noise is sampled at each vertex's `rest` position (where the flow brought
/// it from, in the first frame), so the field moves with the surface instead of the surface
/// sliding through it. The other kinds are fields of the world (or of the frame's own data)
/// and ignore `rest`.
pub fn orientation_field_advected(
    mesh: &Mesh,
    spec: &OrientationSpec,
    rest: RestFrame,
) -> Result<Vec<Vec3>> {
    if rest.positions.len() != mesh.positions.len() {
        return Err(GeomError::LengthMismatch {
            what: "rest positions of an orientation field".into(),
            expected: mesh.positions.len(),
            actual: rest.positions.len(),
        });
    }
    let raw = raw_field(mesh, spec, rest)?;
    let normals = vertex_normals(&mesh.positions, &mesh.triangles);
    Ok(raw
        .iter()
        .zip(&normals)
        .map(|(f, n)| tangent_direction(*f, *n))
        .collect())
}

/// f projected onto the plane normal to `n` and normalised; zero where that is (nearly) zero
/// against |f|.
pub fn tangent_direction(f: Vec3, n: Vec3) -> Vec3 {
    let f = balanced(f);
    let t = f - f.dot(n) * n;
    if t.length() > 1e-4 * f.length().max(f32::MIN_POSITIVE) {
        t.normalize()
    } else {
        Vec3::ZERO
    }
}

fn raw_field(mesh: &Mesh, spec: &OrientationSpec, rest: RestFrame) -> Result<Vec<Vec3>> {
    let n = mesh.positions.len();
    Ok(match spec {
        OrientationSpec::Constant(d) => vec![*d; n],
        OrientationSpec::Around(axis) => {
            let (centre, _) = crate::camera::bounding_sphere(&mesh.positions);
            mesh.positions
                .iter()
                .map(|p| axis.normalize().cross(*p - centre))
                .collect()
        }
        OrientationSpec::Curl { scale, seed } => {
            let noise = CurlNoise::new(*seed, scale * rest.radius.max(f32::MIN_POSITIVE));
            rest.positions.iter().map(|p| noise.at(*p)).collect()
        }
        OrientationSpec::Attribute(name) => attribute_vectors(mesh, name)?,
    })
}

/// The per-vertex vectors of attributes `NAME_x`, `NAME_y`, `NAME_z`; an error naming the
/// attributes there are where one is missing.
pub fn attribute_vectors(mesh: &Mesh, name: &str) -> Result<Vec<Vec3>> {
    let component = |axis: &str| mesh.attributes.get(&format!("{name}_{axis}"));
    let (Some(x), Some(y), Some(z)) = (component("x"), component("y"), component("z")) else {
        return Err(GeomError::InvalidArgument(format!(
            "the mesh has no per-vertex vector {name:?} for an orientation field: it needs \
             {name}_x, {name}_y and {name}_z ({})",
            available_vectors(mesh)
        )));
    };
    let vectors: Vec<Vec3> = (0..mesh.positions.len())
        .map(|v| Vec3::new(x[v], y[v], z[v]))
        .collect();
    match vectors.iter().position(|v| !v.is_finite()) {
        Some(vertex) => Err(GeomError::InvalidArgument(format!(
            "the orientation vector {name:?} is not finite at the {} vertex ({})",
            ordinal(vertex + 1),
            vectors[vertex]
        ))),
        None => Ok(vectors),
    }
}

/// The vectors a mesh's attributes hold (each NAME with NAME_x, NAME_y and NAME_z) and its
/// other attributes, for an error message.
fn available_vectors(mesh: &Mesh) -> String {
    let has = |key: String| mesh.attributes.contains_key(&key);
    let mut vectors: Vec<&str> = mesh
        .attributes
        .keys()
        .filter_map(|key| key.strip_suffix("_x"))
        .filter(|stem| has(format!("{stem}_y")) && has(format!("{stem}_z")))
        .collect();
    vectors.sort_unstable();
    let in_vector = |key: &str| {
        ["_x", "_y", "_z"]
            .iter()
            .any(|axis| key.strip_suffix(axis).is_some_and(|s| vectors.contains(&s)))
    };
    let mut others: Vec<&str> = mesh
        .attributes
        .keys()
        .map(String::as_str)
        .filter(|key| !in_vector(key))
        .collect();
    others.sort_unstable();
    let list = |names: &[&str]| match names {
        [] => "none".to_string(),
        names => names.join(", "),
    };
    format!(
        "vectors there: {}; other attributes: {}",
        list(&vectors),
        list(&others)
    )
}

/// Curl noise: the curl of a potential ψ whose three components are independent smooth
/// gradient noises (Perlin 2002's quintic fade) of feature size `scale`; the curl of any ψ is
/// divergence free, so the field swirls without sources or sinks. The curl is taken by central
/// differences of ψ at a hundredth of the feature size.
pub struct CurlNoise {
    seeds: [u64; 3],
    frequency: f32,
}

impl CurlNoise {
    pub fn new(seed: u64, scale: f32) -> Self {
        Self {
            seeds: [0, 1, 2].map(|k| splitmix(seed.wrapping_mul(3).wrapping_add(k))),
            frequency: 1.0 / scale.max(f32::MIN_POSITIVE),
        }
    }

    /// ∇ × ψ at `p`.
    pub fn at(&self, p: Vec3) -> Vec3 {
        let q = p * self.frequency;
        let h = 0.01;
        let d = |component: usize, axis: Vec3| {
            (gradient_noise(q + h * axis, self.seeds[component])
                - gradient_noise(q - h * axis, self.seeds[component]))
                / (2.0 * h)
        };
        Vec3::new(
            d(2, Vec3::Y) - d(1, Vec3::Z),
            d(0, Vec3::Z) - d(2, Vec3::X),
            d(1, Vec3::X) - d(0, Vec3::Y),
        )
    }
}

/// Gradient noise at `p`: on the integer lattice, pseudo-random unit gradients g_c (hashed from
/// the cell corner and `seed`) and the trilinear blend with quintic fades of g_c · (p − c).
fn gradient_noise(p: Vec3, seed: u64) -> f32 {
    let cell = p.floor();
    let f = p - cell;
    let fade = |t: f32| t * t * t * (t * (t * 6.0 - 15.0) + 10.0);
    let (u, v, w) = (fade(f.x), fade(f.y), fade(f.z));
    let corner = |dx: f32, dy: f32, dz: f32| {
        let c = cell + Vec3::new(dx, dy, dz);
        lattice_gradient(c, seed).dot(p - c)
    };
    let lerp = |a: f32, b: f32, t: f32| a + (b - a) * t;
    let x00 = lerp(corner(0.0, 0.0, 0.0), corner(1.0, 0.0, 0.0), u);
    let x10 = lerp(corner(0.0, 1.0, 0.0), corner(1.0, 1.0, 0.0), u);
    let x01 = lerp(corner(0.0, 0.0, 1.0), corner(1.0, 0.0, 1.0), u);
    let x11 = lerp(corner(0.0, 1.0, 1.0), corner(1.0, 1.0, 1.0), u);
    lerp(lerp(x00, x10, v), lerp(x01, x11, v), w)
}

/// A pseudo-random unit vector for lattice point `c`, uniform on the sphere.
fn lattice_gradient(c: Vec3, seed: u64) -> Vec3 {
    let key = [c.x, c.y, c.z]
        .iter()
        .fold(seed, |h, &x| splitmix(h ^ (x as i64 as u64)));
    let (a, b) = (key >> 40, (key >> 16) & 0xFF_FFFF);
    let z = a as f32 / (1u64 << 24) as f32 * 2.0 - 1.0;
    let phi = b as f32 / (1u64 << 24) as f32 * std::f32::consts::TAU;
    let r = (1.0 - z * z).max(0.0).sqrt();
    Vec3::new(r * phi.cos(), r * phi.sin(), z)
}

/// SplitMix64's finaliser: a well-mixed 64-bit hash.
fn splitmix(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}
