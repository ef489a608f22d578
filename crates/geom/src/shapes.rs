//! Procedural meshes for tests and benchmarks: a cube (also unevenly tessellated), a
//! tetrahedron, icospheres and a torus
//! (see [`crate::subdivision`] to make any mesh larger).

use glam::Vec3;

use crate::mesh::Mesh;

/// The unit cube [0, 1]³, 8 vertices and 12 outward-facing triangles.
pub fn unit_cube() -> Mesh {
    let positions = (0..8)
        .map(|i| Vec3::new((i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32))
        .collect();
    let triangles = vec![
        [0, 2, 1],
        [1, 2, 3], // z = 0
        [4, 5, 6],
        [5, 7, 6], // z = 1
        [0, 1, 4],
        [1, 5, 4], // y = 0
        [2, 6, 3],
        [3, 6, 7], // y = 1
        [0, 4, 2],
        [2, 4, 6], // x = 0
        [1, 3, 5],
        [3, 7, 5], // x = 1
    ];
    Mesh::new(positions, triangles)
}

/// The unit cube with its z = 1 face an n × n grid (n ≥ 2) and its sides fans of long
/// slivers from their bottom corners up to the grid's edges: an uneven, CAD-like tessellation.
pub fn uneven_cube(n: u32) -> Mesh {
    let mut mesh = unit_cube();
    // Keep the bottom face only: the top becomes the grid, the sides fans reaching it.
    mesh.triangles.retain(|t| t.iter().all(|&v| v < 4));
    let mut grid_vertex = Vec::with_capacity(((n + 1) * (n + 1)) as usize);
    for j in 0..=n {
        for i in 0..=n {
            if i.is_multiple_of(n) && j.is_multiple_of(n) {
                grid_vertex.push(4 + i / n + 2 * (j / n));
            } else {
                grid_vertex.push(mesh.positions.len() as u32);
                mesh.positions
                    .push(Vec3::new(i as f32 / n as f32, j as f32 / n as f32, 1.0));
            }
        }
    }
    let grid = |i: u32, j: u32| grid_vertex[(j * (n + 1) + i) as usize];
    for j in 0..n {
        for i in 0..n {
            let [a, b, c, d] =
                [(i, j), (i + 1, j), (i, j + 1), (i + 1, j + 1)].map(|(i, j)| grid(i, j));
            mesh.triangles.extend([[a, b, d], [a, d, c]]);
        }
    }
    // Each side's top edge, from above its first bottom corner to above its second.
    let top = |side: usize, k: u32| match side {
        0 => grid(k, 0),
        1 => grid(n - k, n),
        2 => grid(n, k),
        _ => grid(0, n - k),
    };
    for (side, [from, to]) in [[0, 1], [3, 2], [1, 3], [2, 0]].into_iter().enumerate() {
        let half = n / 2;
        for k in 0..half {
            mesh.triangles.push([from, top(side, k + 1), top(side, k)]);
        }
        mesh.triangles.push([from, to, top(side, half)]);
        for k in half..n {
            mesh.triangles.push([to, top(side, k + 1), top(side, k)]);
        }
    }
    mesh
}

/// A regular tetrahedron inscribed in the unit sphere, outward-facing.
pub fn tetrahedron() -> Mesh {
    let s = 1.0 / 3f32.sqrt();
    let positions = vec![
        Vec3::new(s, s, s),
        Vec3::new(s, -s, -s),
        Vec3::new(-s, s, -s),
        Vec3::new(-s, -s, s),
    ];
    Mesh::new(positions, vec![[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]])
}

/// An icosahedron subdivided `subdivisions` times, projected to the unit sphere:
/// 10·4^s + 2 vertices, 20·4^s triangles.
pub fn icosphere(subdivisions: u32) -> Mesh {
    let t = (1.0 + 5f32.sqrt()) / 2.0;
    let positions = [
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ]
    .map(|p| Vec3::from(p).normalize())
    .to_vec();
    let triangles = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    let mut mesh = Mesh::new(positions, triangles);
    for _ in 0..subdivisions {
        mesh = crate::subdivision::midpoint(&mesh);
        for p in &mut mesh.positions {
            *p = p.normalize();
        }
    }
    mesh
}

/// A torus around the Y axis with major radius 1 and minor radius `minor`, `around` × `across`
/// vertices, 2 · around · across outward-facing triangles.
pub fn torus(around: u32, across: u32, minor: f32) -> Mesh {
    let mut positions = Vec::with_capacity((around * across) as usize);
    for i in 0..around {
        let phi = i as f32 / around as f32 * std::f32::consts::TAU;
        for j in 0..across {
            let theta = j as f32 / across as f32 * std::f32::consts::TAU;
            let ring = 1.0 + minor * theta.cos();
            positions.push(Vec3::new(
                ring * phi.cos(),
                minor * theta.sin(),
                ring * phi.sin(),
            ));
        }
    }
    let index = |i: u32, j: u32| (i % around) * across + (j % across);
    let mut triangles = Vec::with_capacity((2 * around * across) as usize);
    for i in 0..around {
        for j in 0..across {
            let (a, b, c, d) = (
                index(i, j),
                index(i + 1, j),
                index(i + 1, j + 1),
                index(i, j + 1),
            );
            triangles.extend([[a, c, b], [a, d, c]]);
        }
    }
    Mesh::new(positions, triangles)
}
