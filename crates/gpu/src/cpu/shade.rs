//! Stage 3, shade: Blinn–Phong with the light at the camera (see [`Material`]), two-sided: a
//! surface seen from behind (an open sheet's back, or a file whose triangles wind inwards) is
//! lit as its front is, by κ = |n̂ · d|.

use glam::Vec3;

use crate::scene::Material;

/// The shaded colour of a surface point with unnormalised interpolated normal `m`, albedo
/// `albedo`, seen from direction `towards_camera` (unit).
pub fn shade(m: Vec3, albedo: Vec3, towards_camera: Vec3, material: &Material) -> Vec3 {
    let cosine = m.normalize_or_zero().dot(towards_camera).abs();
    albedo * (material.ambient + material.diffuse * cosine)
        + Vec3::splat(material.specular * cosine.powf(material.shininess))
}

/// Vector–Jacobian product of [`shade`]: given ∂f/∂c, returns (∂f/∂m, ∂f/∂albedo).
///
/// With n = m/‖m‖ and κ = |n·d|: ∂c/∂albedo = ambient + diffuse κ, ∂c/∂κ = diffuse albedo +
/// specular·shininess·κ^(shininess−1), ∂κ/∂n = sign(n·d) d (0 where n·d = 0), and ∂n/∂m =
/// (I − n nᵀ)/‖m‖.
pub fn shade_vjp(
    m: Vec3,
    albedo: Vec3,
    towards_camera: Vec3,
    material: &Material,
    grad: Vec3,
) -> (Vec3, Vec3) {
    let length = m.length();
    let n = if length > 0.0 { m / length } else { Vec3::ZERO };
    let raw = n.dot(towards_camera);
    let cosine = raw.abs();
    let grad_albedo = grad * (material.ambient + material.diffuse * cosine);
    if raw == 0.0 || length <= 0.0 {
        return (Vec3::ZERO, grad_albedo);
    }
    let specular_slope =
        material.specular * material.shininess * cosine.powf(material.shininess - 1.0);
    let grad_cosine =
        material.diffuse * grad.dot(albedo) + specular_slope * (grad.x + grad.y + grad.z);
    let grad_n = towards_camera * (grad_cosine * raw.signum());
    ((grad_n - n * n.dot(grad_n)) / length, grad_albedo)
}
