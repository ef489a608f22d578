//! Property-based fuzzing of the readers: arbitrary bytes and mutations of valid files must
//! give a mesh or an error, never a panic. Each reader also accepts its own writer's output.

mod common;

use std::path::Path;

use meshstyle_geom::io::{self, Sampling};
use meshstyle_geom::shapes;
use proptest::prelude::*;

fn parse_all(bytes: &[u8]) {
    let _ = io::obj::parse(bytes, Path::new("fuzz.obj"));
    let _ = io::ply::parse(bytes, Path::new("fuzz.ply"));
    let _ = io::gltf::parse(bytes, Path::new("fuzz.glb"), Sampling::Keyframes);
    let _ = io::gltf::parse(bytes, Path::new("fuzz.gltf"), Sampling::FrameRate(24.0));
}

/// Valid files of every format, to be mutated.
fn seeds() -> Vec<Vec<u8>> {
    let mut mesh = shapes::icosphere(0);
    mesh.colors = Some(vec![glam::Vec3::splat(0.5); mesh.vertex_count()]);
    mesh.attributes
        .insert("w".into(), vec![0.25; mesh.vertex_count()]);
    vec![
        io::obj::serialize(&mesh),
        io::ply::serialize(&mesh),
        io::gltf_write::serialize(&mesh, true),
        io::gltf_write::serialize(&mesh, false),
        b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
          element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"
            .to_vec(),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
        parse_all(&bytes);
    }

    #[test]
    fn mutated_valid_files_never_panic(
        seed in 0usize..5,
        edits in proptest::collection::vec((any::<usize>(), any::<u8>()), 1..8),
        cut in any::<usize>(),
    ) {
        let mut bytes = seeds()[seed].clone();
        for (position, value) in edits {
            let i = position % bytes.len();
            bytes[i] = value;
        }
        bytes.truncate(cut % (bytes.len() + 1) + 1);
        parse_all(&bytes);
    }

    #[test]
    fn obj_text_with_random_faces_never_panics(
        lines in proptest::collection::vec(
            prop_oneof![
                "v( -?[0-9]{1,3}(\\.[0-9])?){3,7}",
                "f( -?[0-9]{1,2}(/[0-9]?){0,2}){1,5}",
                "(vn|vt|g|o|s|usemtl) [a-z0-9 ]{0,8}",
                "[ -~]{0,16}",
            ],
            0..40,
        )
    ) {
        let _ = io::obj::parse(lines.join("\n").as_bytes(), Path::new("fuzz.obj"));
    }
}

#[test]
fn writers_output_is_accepted_by_readers() {
    for (k, bytes) in seeds().iter().enumerate().take(4) {
        let name = ["s.obj", "s.ply", "s.glb", "s.gltf"][k];
        let path = Path::new(name);
        let mesh = match k {
            0 => io::obj::parse(bytes, path).unwrap(),
            1 => io::ply::parse(bytes, path).unwrap(),
            _ => match io::gltf::parse(bytes, path, Sampling::Keyframes).unwrap() {
                io::Input::Mesh(m) => m,
                io::Input::Sequence(_) => panic!("still"),
            },
        };
        assert_eq!(mesh.vertex_count(), 12, "{name}");
    }
}
