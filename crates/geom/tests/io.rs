//! Readers, writers, sequences and bad-input errors.

mod common;

use std::path::Path;

use common::{TestRng, asset};
use glam::Vec3;
use meshstyle_geom::io::{
    self, Format, Input, Sampling, read_first_frame, read_input, read_mesh, sequence, write_mesh,
};
use meshstyle_geom::stats::MeshStats;
use meshstyle_geom::{GeomError, Mesh, shapes};

fn sample_mesh() -> Mesh {
    let mut mesh = shapes::icosphere(1);
    let mut rng = TestRng(7);
    let n = mesh.vertex_count();
    mesh.colors = Some((0..n).map(|_| (rng.vec3() + Vec3::ONE) * 0.5).collect());
    mesh.velocities = Some((0..n).map(|_| rng.vec3()).collect());
    mesh.attributes
        .insert("mask".into(), (0..n).map(|_| rng.next_f32()).collect());
    mesh
}

#[test]
fn obj_round_trip_is_exact() {
    let dir = tempfile::tempdir().unwrap();
    let mut mesh = sample_mesh();
    mesh.velocities = None;
    mesh.attributes.clear();
    let path = dir.path().join("m.obj");
    write_mesh(&path, &mesh, Format::Obj).unwrap();
    assert_eq!(read_mesh(&path).unwrap(), mesh);
}

#[test]
fn ply_round_trip_keeps_colours_velocities_and_attributes() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = sample_mesh();
    let path = dir.path().join("m.ply");
    write_mesh(&path, &mesh, Format::Ply).unwrap();
    let back = read_mesh(&path).unwrap();
    assert_eq!(back.positions, mesh.positions);
    assert_eq!(back.triangles, mesh.triangles);
    assert_eq!(back.velocities, mesh.velocities);
    assert_eq!(back.attributes, mesh.attributes);
    for (a, b) in back
        .colors
        .unwrap()
        .iter()
        .zip(mesh.colors.as_ref().unwrap())
    {
        assert!(
            (*a - *b).abs().max_element() <= 0.5 / 255.0 + 1e-6,
            "{a} vs {b}"
        );
    }
}

#[test]
fn off_round_trip_is_exact_with_and_without_colours() {
    let dir = tempfile::tempdir().unwrap();
    let mut mesh = sample_mesh();
    mesh.velocities = None;
    mesh.attributes.clear();
    let path = dir.path().join("m.off");
    write_mesh(&path, &mesh, Format::Off).unwrap();
    assert_eq!(read_mesh(&path).unwrap(), mesh);
    mesh.colors = None;
    write_mesh(&path, &mesh, Format::Off).unwrap();
    assert_eq!(read_mesh(&path).unwrap(), mesh);
}

/// Geomview's conventions as CGAL's files use them: comments, blank lines, the counts on the
/// keyword's line or the next, polygons fan-triangulated, integer colours out of 255, normals
/// skipped, face colours ignored.
#[test]
fn off_reads_comments_polygons_colours_and_normals() {
    let quad = io::off::parse(
        b"OFF\n# a unit square\n\n4 1 4\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3 255 0 0\n",
        Path::new("q.off"),
    )
    .unwrap();
    assert_eq!(quad.triangles, vec![[0, 1, 2], [0, 2, 3]]);
    assert_eq!(quad.positions[2], Vec3::new(1.0, 1.0, 0.0));
    assert_eq!(quad.colors, None);
    let coloured = io::off::parse(
        b"CNOFF 3 1 0\n0 0 0 0 0 1 255 0 0 255\n1 0 0 0 0 1 0 255 0 255\n0 1 0 0 0 1 0 0 51 255\n3 0 1 2\n",
        Path::new("c.off"),
    )
    .unwrap();
    let colours = coloured.colors.unwrap();
    assert_eq!(colours[0], Vec3::X);
    assert_eq!(colours[2], Vec3::new(0.0, 0.0, 0.2));
    let floats = io::off::parse(
        b"COFF\n3 1 0\n0 0 0 1 0.5 0\n1 0 0 0 1 0\n0 1 0 0 0 1\n3 0 1 2\n",
        Path::new("f.off"),
    )
    .unwrap();
    assert_eq!(floats.colors.unwrap()[0], Vec3::new(1.0, 0.5, 0.0));
}

/// A binary OFF: `header` (its keyword line), then big-endian words, integers or floats.
fn binary_off(header: &str, words: &[Word]) -> Vec<u8> {
    let mut bytes = header.as_bytes().to_vec();
    for word in words {
        match word {
            Word::Int(i) => bytes.extend_from_slice(&i.to_be_bytes()),
            Word::Float(x) => bytes.extend_from_slice(&x.to_be_bytes()),
        }
    }
    bytes
}

enum Word {
    Int(i32),
    Float(f32),
}

/// Binary OFF: a coloured, normal-carrying quad with a face colour, a plain triangle, and
/// truncated or out-of-range files as errors naming the file.
#[test]
fn binary_off_reads_like_its_text_form() {
    use Word::{Float as F, Int as I};
    let vertex = |x: f32, y: f32, rgb: [f32; 3]| {
        let [r, g, b] = rgb;
        [
            F(x),
            F(y),
            F(0.0),
            F(0.0),
            F(0.0),
            F(1.0),
            F(r),
            F(g),
            F(b),
            F(1.0),
        ]
    };
    let mut words = vec![I(4), I(1), I(0)];
    words.extend(vertex(0.0, 0.0, [1.0, 0.0, 0.0]));
    words.extend(vertex(1.0, 0.0, [0.0, 1.0, 0.0]));
    words.extend(vertex(1.0, 1.0, [0.0, 0.0, 1.0]));
    words.extend(vertex(0.0, 1.0, [0.5, 0.5, 0.5]));
    words.extend([I(4), I(0), I(1), I(2), I(3), I(3), F(1.0), F(0.0), F(0.0)]);
    let quad = binary_off("# a quad\nCNOFF BINARY\n", &words);
    let quad = io::off::parse(&quad, Path::new("q.off")).unwrap();
    assert_eq!(quad.triangles, vec![[0, 1, 2], [0, 2, 3]]);
    assert_eq!(quad.positions[2], Vec3::new(1.0, 1.0, 0.0));
    assert_eq!(quad.colors.as_ref().unwrap()[3], Vec3::splat(0.5));
    let mut words = vec![I(3), I(1), I(0)];
    words.extend([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0].map(F));
    words.extend([I(3), I(0), I(1), I(2), I(0)]);
    let triangle = io::off::parse(&binary_off("OFF BINARY\n", &words), Path::new("t.off"));
    let triangle = triangle.unwrap();
    assert_eq!((triangle.triangles.len(), triangle.colors), (1, None));
    let mut truncated = binary_off("OFF BINARY\n", &words);
    truncated.truncate(truncated.len() - 6);
    expect_error(&truncated, "cut.off", |e| {
        e.to_string()
            .contains("binary OFF: the file ends inside the faces")
    });
    let mut padded = binary_off("OFF BINARY\n", &words);
    padded.extend([0; 8]);
    assert!(io::off::parse(&padded, Path::new("padded.off")).is_ok());
    padded.extend([0, 0, 0, 3]);
    expect_message(
        &padded,
        "more.off",
        "more data after the last face (at byte",
    );
    let last = words.len() - 2;
    words[last] = I(7);
    expect_error(&binary_off("OFF BINARY\n", &words), "range.off", |e| {
        matches!(e, GeomError::IndexOutOfRange { index: 7, .. })
    });
}

/// STL stores every facet's corners apart; read back, they are welded into the surface, as
/// the mesh that was written.
#[test]
fn stl_binary_and_ascii_are_welded_into_the_surface() {
    let dir = tempfile::tempdir().unwrap();
    let sphere = shapes::icosphere(3);
    let path = dir.path().join("m.stl");
    write_mesh(&path, &sphere, Format::Stl).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(bytes.len(), 84 + 50 * sphere.triangles.len());
    let back = read_mesh(&path).unwrap();
    assert_eq!(back.positions.len(), sphere.positions.len());
    assert_eq!(back.triangles.len(), sphere.triangles.len());
    let corners = |m: &Mesh| -> Vec<[Vec3; 3]> {
        m.triangles
            .iter()
            .map(|t| t.map(|v| m.positions[v as usize]))
            .collect()
    };
    assert_eq!(corners(&back), corners(&sphere));
    assert_eq!(MeshStats::of(&back).boundary_edges, 0);
    // Zero bytes after the last facet are padding; anything else there is not.
    let mut padded = bytes.clone();
    padded.extend([0; 512]);
    let back = io::stl::parse(&padded, Path::new("padded.stl")).unwrap();
    assert_eq!(back.triangles.len(), sphere.triangles.len());
    padded.push(1);
    let garbage = io::stl::parse(&padded, Path::new("garbage.stl")).unwrap_err();
    let said = garbage.to_string();
    assert!(
        said.contains("513 bytes follow them that are not padding"),
        "{said}"
    );

    // A binary file whose header begins with "solid", as some exporters write it.
    let mut solid_header = bytes.clone();
    solid_header[..5].copy_from_slice(b"solid");
    let back = io::stl::parse(&solid_header, Path::new("s.stl")).unwrap();
    assert_eq!(back.positions.len(), sphere.positions.len());

    let mut ascii = String::from("solid tetra\n");
    for [a, b, c] in corners(&shapes::tetrahedron()) {
        ascii.push_str("  facet normal 0 0 0\n    outer loop\n");
        for p in [a, b, c] {
            ascii.push_str(&format!("      vertex {} {} {}\n", p.x, p.y, p.z));
        }
        ascii.push_str("    endloop\n  endfacet\n");
    }
    ascii.push_str("endsolid tetra\n");
    let tetra = io::stl::parse(ascii.as_bytes(), Path::new("t.stl")).unwrap();
    assert_eq!(corners(&tetra), corners(&shapes::tetrahedron()));
    assert_eq!(tetra.positions.len(), 4);
}

/// A binary STL of `facets` (corner triples) with the given attribute words and header.
fn binary_stl(header: &[u8], facets: &[([Vec3; 3], u16)]) -> Vec<u8> {
    let mut bytes = vec![b' '; 80];
    bytes[..header.len()].copy_from_slice(header);
    bytes.extend_from_slice(&(facets.len() as u32).to_le_bytes());
    for (corners, attribute) in facets {
        for p in std::iter::once(Vec3::ZERO).chain(corners.iter().copied()) {
            p.to_array()
                .iter()
                .for_each(|x| bytes.extend_from_slice(&x.to_le_bytes()));
        }
        bytes.extend_from_slice(&attribute.to_le_bytes());
    }
    bytes
}

/// Binary STL's two colour conventions are read, each vertex the mean of its facets' colours;
/// a file without either has no colours; a coloured mesh written as STL reads back with them.
#[test]
fn stl_facet_colours_are_read_in_both_conventions_and_written() {
    let (a, b, c, d) = (Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::new(1.0, 1.0, 0.0));
    let quad = |first: u16, second: u16| [([a, b, c], first), ([b, d, c], second)];
    let color_at = |mesh: &Mesh, p: Vec3| {
        let v = mesh.positions.iter().position(|&q| q == p).unwrap();
        mesh.colors.as_ref().unwrap()[v]
    };
    let near = |x: Vec3, y: Vec3| (x - y).abs().max_element() < 1e-6;
    // VisCAM: bit 15 marks a valid colour, red in bits 10–14. Red and blue facets: the
    // corners they share are purple.
    let red = 0x8000 | (31 << 10);
    let viscam = io::stl::parse(
        &binary_stl(b"", &quad(red, 0x8000 | 31)),
        Path::new("v.stl"),
    );
    let viscam = viscam.unwrap();
    assert!(near(color_at(&viscam, a), Vec3::X));
    assert!(near(color_at(&viscam, d), Vec3::Z));
    assert!(near(color_at(&viscam, b), Vec3::new(0.5, 0.0, 0.5)));
    // Magics: the part's colour after COLOR= in the header, for facets with bit 15 set; a
    // facet with it clear has its own, red in bits 0–4.
    let header = [b"COLOR=".as_slice(), &[0, 255, 0, 255]].concat();
    let magics = io::stl::parse(&binary_stl(&header, &quad(31, 0x8000)), Path::new("m.stl"));
    let magics = magics.unwrap();
    assert!(near(color_at(&magics, a), Vec3::X));
    assert!(near(color_at(&magics, d), Vec3::Y));
    // COLOR= at the header's end, without room for its bytes: still Magics, the part white.
    let late = [[b' '; 74].as_slice(), b"COLOR="].concat();
    let late = io::stl::parse(&binary_stl(&late, &quad(31, 0x8000)), Path::new("l.stl"));
    let late = late.unwrap();
    assert!(near(color_at(&late, a), Vec3::X));
    assert!(near(color_at(&late, d), Vec3::ONE));
    // Neither convention: no colours.
    let plain = io::stl::parse(&binary_stl(b"", &quad(0, 0)), Path::new("p.stl")).unwrap();
    assert_eq!(plain.colors, None);
    // Written and read back: a uniformly coloured sphere keeps its colour to 5 bits.
    let mut sphere = shapes::icosphere(2);
    let orange = Vec3::new(1.0, 0.5, 0.25);
    sphere.colors = Some(vec![orange; sphere.positions.len()]);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("c.stl");
    write_mesh(&path, &sphere, Format::Stl).unwrap();
    let back = read_mesh(&path).unwrap();
    let colors = back.colors.expect("colours read back");
    assert!(
        colors
            .iter()
            .all(|c| (*c - orange).abs().max_element() <= 0.5 / 31.0)
    );
}

/// Attribute words an exporter left unset flag about half the facets, each with a colour of
/// its own: not colours. Half the facets painted in two colours are.
#[test]
fn stl_garbage_attribute_words_are_not_colours() {
    let red = 0x8000 | (31 << 10);
    let strip = |word: &dyn Fn(u32) -> u16| -> Vec<([Vec3; 3], u16)> {
        (0..2000u32)
            .map(|i| {
                let x = i as f32;
                let corners = [
                    Vec3::new(x, 0.0, 0.0),
                    Vec3::new(x + 1.0, 0.0, 0.0),
                    Vec3::new(x, 1.0, 0.0),
                ];
                (corners, word(i))
            })
            .collect()
    };
    let garbage = |i: u32| (i.wrapping_mul(2_654_435_761) >> 16) as u16;
    let noisy = io::stl::parse(&binary_stl(b"", &strip(&garbage)), Path::new("g.stl")).unwrap();
    assert_eq!(
        noisy.colors, None,
        "garbage attribute words are not colours"
    );
    let painted = |i: u32| match i % 4 {
        0 => red,
        1 => 0x8000 | 31,
        _ => 0,
    };
    let painted = io::stl::parse(&binary_stl(b"", &strip(&painted)), Path::new("p2.stl")).unwrap();
    assert!(
        painted.colors.is_some(),
        "a partly painted file keeps its colours"
    );
}

/// glTF's COLOR_0 is linear: a mesh's display colours are written through the sRGB transfer
/// function and read back through its inverse (they were written as they were, so that other
/// viewers showed mid grey as 0.73).
#[test]
fn gltf_colours_are_written_linear() {
    let dir = tempfile::tempdir().unwrap();
    let mut mesh = shapes::icosphere(1);
    mesh.colors = Some(vec![Vec3::new(0.5, 1.0, 0.0); mesh.vertex_count()]);
    let path = dir.path().join("grey.glb");
    write_mesh(&path, &mesh, Format::Glb).unwrap();
    let (document, buffers, _) = gltf::import(&path).unwrap();
    let primitive = document
        .meshes()
        .next()
        .unwrap()
        .primitives()
        .next()
        .unwrap();
    let reader = primitive.reader(|b| Some(&buffers[b.index()]));
    let written: Vec<[f32; 3]> = reader.read_colors(0).unwrap().into_rgb_f32().collect();
    let [r, g, b] = written[0];
    assert!(
        (r - 0.2140).abs() < 1e-4 && g == 1.0 && b == 0.0,
        "{:?}",
        written[0]
    );
    let back = read_mesh(&path).unwrap().colors.unwrap();
    assert!(
        (back[0] - Vec3::new(0.5, 1.0, 0.0)).abs().max_element() < 1e-6,
        "{:?}",
        back[0]
    );
}

/// glTF keeps positions, triangles, colours and every attribute (as custom `_NAME` ones: a
/// scalar, a triple `dir_x dir_y dir_z` as one vector, and a triple beside a scalar of its
/// stem's name as three scalars); only the velocities are left out,
/// as `Format::unwritten` says.
#[test]
fn gltf_and_glb_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let mut mesh = sample_mesh();
    let mut rng = TestRng(11);
    for axis in ["x", "y", "z"] {
        let values = (0..mesh.vertex_count()).map(|_| rng.next_f32()).collect();
        mesh.attributes.insert(format!("dir_{axis}"), values);
    }
    // A triple beside a scalar of its stem's name: both kept (one `_pull` would hold only one).
    for axis in ["", "_x", "_y", "_z"] {
        let values = (0..mesh.vertex_count()).map(|_| rng.next_f32()).collect();
        mesh.attributes.insert(format!("pull{axis}"), values);
    }
    for format in [Format::Gltf, Format::Glb] {
        assert_eq!(format.unwritten(&mesh), ["velocities"], "{format:?}");
        let path = dir.path().join(format!("m.{}", format.extension()));
        write_mesh(&path, &mesh, format).unwrap();
        let back = read_mesh(&path).unwrap();
        assert_eq!(back.positions, mesh.positions, "{format:?}");
        assert_eq!(back.triangles, mesh.triangles, "{format:?}");
        // Written linear, as COLOR_0 is, and read back as display values (to f32 rounding).
        let (back_colors, colors) = (back.colors.unwrap(), mesh.colors.as_ref().unwrap());
        let apart = (back_colors.iter().zip(colors)).map(|(a, b)| (*a - *b).abs().max_element());
        assert!(apart.fold(0.0, f32::max) < 1e-6, "{format:?}");
        assert_eq!(back.attributes, mesh.attributes, "{format:?}");
        assert_eq!(back.velocities, None, "{format:?}");
    }
    for format in [Format::Obj, Format::Off, Format::Stl] {
        let names = [
            "velocities",
            "dir_x",
            "dir_y",
            "dir_z",
            "mask",
            "pull",
            "pull_x",
            "pull_y",
            "pull_z",
        ];
        assert_eq!(format.unwritten(&mesh), names, "{format:?}");
    }
    assert!(Format::Ply.unwritten(&mesh).is_empty());
}

#[test]
fn writes_are_atomic_and_leave_no_temporary_files() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("out.ply");
    write_mesh(&path, &shapes::unit_cube(), Format::Ply).unwrap();
    write_mesh(&path, &shapes::tetrahedron(), Format::Ply).unwrap();
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, vec![std::ffi::OsString::from("out.ply")]);
    assert_eq!(read_mesh(&path).unwrap().vertex_count(), 4);
    // A write into a missing directory fails with the path named, and creates nothing.
    let bad = dir.path().join("missing/out.obj");
    let error = write_mesh(&bad, &shapes::unit_cube(), Format::Obj).unwrap_err();
    assert!(
        error
            .to_string()
            .contains("missing/out.obj: cannot write it: ")
            && error.to_string().ends_with("missing does not exist"),
        "{error}"
    );
    // Into a "folder" that is a file: said so.
    let file = dir.path().join("plain");
    std::fs::write(&file, "").unwrap();
    let error = write_mesh(&file.join("out.obj"), &shapes::unit_cube(), Format::Obj).unwrap_err();
    assert!(
        error.to_string().ends_with("plain is a file, not a folder"),
        "{error}"
    );
}

#[test]
fn obj_welds_by_position_index_and_triangulates_polygons() {
    let text = b"v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvn 0 0 1\n\
                 g a\nusemtl one\nf 1/1/1 2/2/1 3/1/1 4/2/1\ng b\nusemtl two\nf -4//1 -1//1 -2//1\n";
    let mesh = io::obj::parse(text, Path::new("quad.obj")).unwrap();
    assert_eq!(mesh.vertex_count(), 4);
    assert_eq!(mesh.triangles, vec![[0, 1, 2], [0, 2, 3], [0, 3, 2]]);
    assert!(mesh.colors.is_none());
}

/// A line ending in `\` goes on in the next, and an error names the line it starts on.
#[test]
fn obj_lines_continue_after_a_backslash() {
    let text = b"v 0 0 \\\n 0\nv 1 0 0\nv 0 1 0\nf 1 \\\r\n2 \\\n3\n";
    let mesh = io::obj::parse(text, Path::new("cont.obj")).unwrap();
    assert_eq!(mesh.positions.len(), 3);
    assert_eq!(mesh.triangles, vec![[0, 1, 2]]);
    let bad = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 \\\n2 4\n";
    expect_message(bad, "cont.obj", "lines 4–5: the face refers to vertex 4");
    // A backslash inside a comment belongs to the comment: the next line is a vertex.
    let commented = b"# from C:\\models\\\nv 0 0 0 # first \\\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
    let mesh = io::obj::parse(commented, Path::new("comment.obj")).unwrap();
    assert_eq!((mesh.positions.len(), mesh.triangles.len()), (3, 1));
}

#[test]
fn obj_reads_vertex_colours() {
    let text = b"v 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 0 1 0 0 0 1\nf 1 2 3\n";
    let mesh = io::obj::parse(text, Path::new("c.obj")).unwrap();
    assert_eq!(mesh.colors.unwrap(), vec![Vec3::X, Vec3::Y, Vec3::Z]);
}

/// MeshLab's RGBA vertices: alpha is read in [0, 1] like the colours and written back as a
/// uchar beside them, not as a float property holding 0–255.
/// Old Mac OS line endings (CR alone) in OBJ, and ASCII STL's keywords in capitals, read as
/// the usual forms do.
#[test]
fn cr_line_endings_and_capital_stl_keywords_read() {
    let obj = b"v 0 0 0\rv 1 0 0\rv 0 1 0\rf 1 2 3\r";
    let mesh = io::obj::parse(obj, Path::new("mac.obj")).unwrap();
    assert_eq!((mesh.positions.len(), mesh.triangles.len()), (3, 1));
    let stl = b"SOLID part\nFACET NORMAL 0 0 1\nOUTER LOOP\nVERTEX 0 0 0\nVERTEX 1 0 0\n\
                VERTEX 0 1 0\nENDLOOP\nENDFACET\nENDSOLID part\n";
    let mesh = io::stl::parse(stl, Path::new("upper.stl")).unwrap();
    assert_eq!((mesh.positions.len(), mesh.triangles.len()), (3, 1));
}

/// A surface so small that its areas' squares underflow 32-bit floats is an error naming it.
#[test]
fn a_mesh_too_small_for_float32_is_an_error() {
    let tiny =
        b"v 0 0 0\nv 1e-12 0 0\nv 0 1e-12 0\nv 0 0 1e-12\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";
    let error = io::obj::parse(tiny, Path::new("tiny.obj"))
        .unwrap_err()
        .to_string();
    assert!(
        error.contains("tiny.obj") && error.contains("scale the mesh up"),
        "{error}"
    );
    let small =
        b"v 0 0 0\nv 1e-6 0 0\nv 0 1e-6 0\nv 0 0 1e-6\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";
    assert!(io::obj::parse(small, Path::new("small.obj")).is_ok());
}

/// PLY colours in integer types wider than a byte: 0–255 in any of them is a byte colour
/// (`int red` from exporters came out all but black), a 32-bit type's 0–65535 a 16-bit
/// colour, and a 16-bit type over 255 a true 16-bit colour; alpha likewise.
#[test]
fn wide_integer_ply_colours_read_by_the_range_they_use() {
    let ply = |ty: &str, first: &str| {
        let alpha = ty.split('/').nth(1).unwrap_or(ty);
        let ty = ty.split('/').next().unwrap();
        format!(
            "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n\
             property float z\nproperty {ty} red\nproperty {ty} green\nproperty {ty} blue\n\
             property {alpha} alpha\nelement face 1\nproperty list uchar int vertex_indices\n\
             end_header\n0 0 0 {first}\n1 0 0 0 0 0 0\n0 1 0 0 0 0 0\n3 0 1 2\n"
        )
    };
    // "colour type/alpha type" where they differ: one range over the colour and its alpha.
    for (ty, first, expected) in [
        ("ushort", "255 0 0 65535", [255.0 / 65535.0, 0.0, 0.0, 1.0]),
        ("uchar/ushort", "255 51 0 65535", [1.0, 0.2, 0.0, 1.0]),
        ("float/uchar", "1 0.2 0 255", [1.0, 0.2, 0.0, 1.0]),
        ("int", "255 51 0 255", [1.0, 0.2, 0.0, 1.0]),
        ("uint", "255 51 0 255", [1.0, 0.2, 0.0, 1.0]),
        ("short", "255 0 0 255", [1.0, 0.0, 0.0, 1.0]),
        (
            "short",
            "32767 6553 0 32767",
            [1.0, 6553.0 / 32767.0, 0.0, 1.0],
        ),
        ("char", "127 0 0 127", [1.0, 0.0, 0.0, 1.0]),
        ("ushort", "255 0 0 255", [1.0, 0.0, 0.0, 1.0]),
        ("ushort", "65535 13107 0 65535", [1.0, 0.2, 0.0, 1.0]),
        ("uint", "65535 13107 0 65535", [1.0, 0.2, 0.0, 1.0]),
    ] {
        let mesh = io::ply::parse(ply(ty, first).as_bytes(), Path::new("wide.ply")).unwrap();
        let colour = mesh.colors.unwrap()[0];
        let alpha = mesh.attributes["alpha"][0];
        let read = [colour.x, colour.y, colour.z, alpha];
        let close = read.iter().zip(expected).all(|(a, b)| (a - b).abs() < 1e-6);
        assert!(close, "{ty} {first}: {read:?}");
    }
    // A negative channel (a byte colour labelled `char`) is no colour.
    let negative = io::ply::parse(ply("char", "-56 0 0 127").as_bytes(), Path::new("neg.ply"));
    let said = negative.unwrap_err().to_string();
    assert!(
        said.contains("neg.ply")
            && said.contains("the 1st vertex, property red (char): the colour channel is -56"),
        "{said}"
    );
    // Past 65535 a 32-bit colour is on no scale the reader knows.
    let bright = io::ply::parse(
        ply("int", "70000 0 0 255").as_bytes(),
        Path::new("bright.ply"),
    );
    let said = bright.unwrap_err().to_string();
    assert!(
        said.contains("bright.ply") && said.contains("these reach 70000"),
        "{said}"
    );
}

/// Colours written on a 0–255 scale, whole numbers (as some OBJ and float PLY exporters do),
/// read into [0, 1]; colours outside both scales are an error naming the vertex.
#[test]
fn colours_on_a_byte_scale_read_as_unit_values() {
    let obj = b"v 0 0 0 255 51 0\nv 1 0 0 0 0 0\nv 0 1 0 102 102 102\nf 1 2 3\n";
    let mesh = io::obj::parse(obj, Path::new("bytes.obj")).unwrap();
    let colors = mesh.colors.unwrap();
    assert!(
        (colors[0] - Vec3::new(1.0, 0.2, 0.0)).length() < 1e-6,
        "{colors:?}"
    );
    assert!((colors[2] - Vec3::splat(0.4)).length() < 1e-6, "{colors:?}");
    let ply = b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n\
                property float z\nproperty float red\nproperty float green\nproperty float blue\n\
                element face 1\nproperty list uchar int vertex_indices\nend_header\n\
                0 0 0 255 51 0\n1 0 0 0 0 0\n0 1 0 0 0 255\n3 0 1 2\n";
    let mesh = io::ply::parse(ply, Path::new("floats.ply")).unwrap();
    assert_eq!(mesh.colors.unwrap()[2], Vec3::Z);
    // Fractional byte colours, as float exporters write them, are bytes too.
    let fractional = b"v 0 0 0 127.5 51 0\nv 1 0 0 0 0 0\nv 0 1 0 0 0 0\nf 1 2 3\n";
    let colors = io::obj::parse(fractional, Path::new("fractional.obj"))
        .unwrap()
        .colors
        .unwrap();
    assert!(
        (colors[0] - Vec3::new(0.5, 0.2, 0.0)).length() < 1e-6,
        "{colors:?}"
    );
    for (text, vertex) in [
        (
            &b"v 0 0 0 300 0 0\nv 1 0 0 0 0 0\nv 0 1 0 0 0 0\nf 1 2 3\n"[..],
            "the 1st vertex",
        ),
        (
            &b"v 0 0 0 1 1 1\nv 1 0 0 -0.5 0 0\nv 0 1 0 0 0 0\nf 1 2 3\n"[..],
            "the 2nd vertex",
        ),
        // A fractional channel just over 1 is on neither scale (every colour was divided by
        // 255, turning the mesh black).
        (
            &b"v 0 0 0 0.2 0.9 0.5\nv 1 0 0 1.01 0.3 0\nv 0 1 0 0 0 0\nf 1 2 3\n"[..],
            "the 2nd vertex",
        ),
    ] {
        let error = io::obj::parse(text, Path::new("bad.obj"))
            .unwrap_err()
            .to_string();
        assert!(
            error.contains("bad.obj") && error.contains(vertex) && error.contains("outside [0, 1]"),
            "{error}"
        );
    }
}

/// A PLY's normals are not carried as attributes: written back beside moved positions they
/// showed the input's shading. The writer gives the surface's own, area-weighted.
#[test]
fn ply_normals_are_dropped_on_reading_and_written_from_the_positions() {
    let text = b"ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n\
                 property float z\nproperty float nx\nproperty float ny\nproperty float nz\n\
                 element face 4\nproperty list uchar int vertex_indices\nend_header\n\
                 0 0 0 0 0 1\n1 0 0 0 0 1\n0 1 0 0 0 1\n0 0 1 0 0 1\n\
                 3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";
    let mesh = io::ply::parse(text, Path::new("normals.ply")).unwrap();
    assert!(mesh.attributes.is_empty(), "{:?}", mesh.attributes.keys());
    // PCL's names for them too.
    let pcl = String::from_utf8_lossy(text).replace("property float n", "property float normal_");
    let pcl = io::ply::parse(pcl.as_bytes(), Path::new("pcl.ply")).unwrap();
    assert!(pcl.attributes.is_empty(), "{:?}", pcl.attributes.keys());
    let bytes = io::ply::serialize(&mesh);
    let body = bytes
        .windows(11)
        .position(|w| w == b"end_header\n")
        .map(|p| p + 11)
        .unwrap();
    let header = String::from_utf8_lossy(&bytes[..body]);
    assert!(
        header
            .contains("property float x\nproperty float y\nproperty float z\nproperty float nx\n")
    );
    let expected = meshstyle_geom::normals::vertex_normals(&mesh.positions, &mesh.triangles);
    for (v, n) in expected.iter().enumerate() {
        let at = |k: usize| {
            let o = body + v * 24 + 12 + 4 * k;
            f32::from_le_bytes(bytes[o..o + 4].try_into().unwrap())
        };
        assert_eq!(Vec3::new(at(0), at(1), at(2)), *n, "vertex {v}");
    }
    // The corner at the origin faces away from the other three.
    assert!(expected[0].dot(Vec3::ONE) < -0.9, "{}", expected[0]);
}

#[test]
fn ply_alpha_reads_as_a_unit_value_and_writes_back_as_a_byte() {
    let ascii = b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n\
                  property float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n\
                  property uchar alpha\nelement face 1\nproperty list uchar int vertex_indices\n\
                  end_header\n0 0 0 255 0 0 255\n1 0 0 0 255 0 51\n0 1 0 0 0 255 0\n3 0 1 2\n";
    let mesh = io::ply::parse(ascii, Path::new("rgba.ply")).unwrap();
    let alpha = &mesh.attributes["alpha"];
    let expected = [1.0, 0.2, 0.0];
    assert!(
        alpha
            .iter()
            .zip(expected)
            .all(|(a, e)| (a - e).abs() < 1e-6),
        "{alpha:?}"
    );
    let bytes = io::ply::serialize(&mesh);
    let header_end = bytes.windows(10).position(|w| w == b"end_header").unwrap();
    let header = std::str::from_utf8(&bytes[..header_end]).unwrap();
    assert!(
        header.contains("property uchar blue\nproperty uchar alpha\n")
            && !header.contains("float alpha"),
        "{header}"
    );
    let back = io::ply::parse(&bytes, Path::new("back.ply")).unwrap();
    assert_eq!(back.attributes["alpha"], mesh.attributes["alpha"]);

    let alpha_only =
        b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n\
                       property float z\nproperty uchar alpha\nelement face 1\n\
                       property list uchar int vertex_indices\nend_header\n\
                       0 0 0 255\n1 0 0 51\n0 1 0 0\n3 0 1 2\n";
    let mesh = io::ply::parse(alpha_only, Path::new("alpha.ply")).unwrap();
    assert_eq!(
        mesh.attributes["alpha"],
        alpha.clone(),
        "scaled without colours too"
    );
    let bytes = io::ply::serialize(&mesh);
    let back = io::ply::parse(&bytes, Path::new("back.ply")).unwrap();
    assert_eq!(back.attributes["alpha"], mesh.attributes["alpha"]);
}

#[test]
fn ply_ascii_and_big_endian_with_extra_elements() {
    let ascii = b"ply\nformat ascii 1.0\ncomment test\nelement vertex 3\nproperty float x\nproperty float y\n\
                  property float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nproperty float temperature\n\
                  element face 1\nproperty list uchar int vertex_indices\nelement edge 1\nproperty int vertex1\nproperty int vertex2\n\
                  end_header\n0 0 0 255 0 0 1.5\n1 0 0 0 255 0 2.5\n0 1 0 0 0 255 3.5\n3 0 1 2\n0 1\n";
    let mesh = io::ply::parse(ascii, Path::new("a.ply")).unwrap();
    assert_eq!(mesh.triangles, vec![[0, 1, 2]]);
    assert_eq!(mesh.colors.as_ref().unwrap()[1], Vec3::Y);
    assert_eq!(mesh.attributes["temperature"], vec![1.5, 2.5, 3.5]);

    let mut big = b"ply\r\nformat binary_big_endian 1.0\r\nelement vertex 3\r\nproperty double x\r\nproperty double y\r\n\
                    property double z\r\nelement face 1\r\nproperty list uchar uint vertex_index\r\nend_header\r\n"
        .to_vec();
    for p in [[0.0f64, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 2.0, 0.0]] {
        for c in p {
            big.extend_from_slice(&c.to_be_bytes());
        }
    }
    big.push(3);
    for i in [0u32, 1, 2] {
        big.extend_from_slice(&i.to_be_bytes());
    }
    let mesh = io::ply::parse(&big, Path::new("b.ply")).unwrap();
    assert_eq!(mesh.positions[2], Vec3::new(0.0, 2.0, 0.0));
    assert_eq!(mesh.triangles, vec![[0, 1, 2]]);
}

fn expect_error(bytes: &[u8], name: &str, check: impl Fn(&GeomError) -> bool) {
    let path = Path::new(name);
    let result = match Format::from_path(path).unwrap() {
        Format::Obj => io::obj::parse(bytes, path),
        Format::Ply => io::ply::parse(bytes, path),
        Format::Off => io::off::parse(bytes, path),
        Format::Stl => io::stl::parse(bytes, path),
        Format::Gltf | Format::Glb => {
            io::gltf::parse(bytes, path, Sampling::Keyframes).map(|_| Mesh::default())
        }
    };
    let error = result.expect_err("bad input must be an error");
    assert!(check(&error), "unexpected error for {name}: {error:?}");
    assert!(
        error.to_string().contains(name),
        "the message must name the file: {error}"
    );
}

/// [`expect_error`] for an error whose message contains `text`.
fn expect_message(bytes: &[u8], name: &str, text: &str) {
    expect_error(bytes, name, |e| e.to_string().contains(text));
}

#[test]
fn bad_obj_gives_clear_errors() {
    expect_message(
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n",
        "range.obj",
        "line 4: the face refers to vertex 4, but 3 vertices come before it",
    );
    // A face before its vertices is told so by its line, not as an empty mesh.
    expect_message(
        b"f 1 2 3\nv 0 0 0\nv 1 0 0\nv 0 1 0\n",
        "early.obj",
        "line 1: the face refers to vertex 1, but 0 vertices come before it",
    );
    expect_error(b"v 0 0 0\nv 1 nan 0\nv 0 1 0\nf 1 2 3\n", "nan.obj", |e| {
        matches!(e, GeomError::NonFinite { vertex: 1, .. })
    });
    expect_error(b"v 0 0 0\nv 1 inf 0\nv 0 1 0\nf 1 2 3\n", "inf.obj", |e| {
        matches!(e, GeomError::NonFinite { .. })
    });
    expect_error(b"v 0 0 0\nv 1 0 0\nv 0 1 0\n", "empty.obj", |e| {
        matches!(e, GeomError::NoTriangles { .. })
    });
    expect_message(b"v 0 0 zero\n", "word.obj", "line 1");
    expect_message(
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n",
        "zero.obj",
        "OBJ counts from 1",
    );
    expect_message(
        b"v 3e38 0 0\nv -3e38 0 0\nv 0 1 0\nf 1 2 3\n",
        "vast.obj",
        "scale the mesh down",
    );
}

/// An ASCII PLY of the unit square's four corners (z = 0) with `elements` after the vertex
/// element's header lines, or before them where `first`, and `body` after the vertices' lines.
fn square_ply(elements: &str, body: &str, first: bool) -> Vec<u8> {
    let vertex = "element vertex 4\nproperty float x\nproperty float y\nproperty float z\n";
    let vertices = "0 0 0\n1 0 0\n1 1 0\n0 1 0\n";
    let (header, data) = if first {
        (format!("{elements}{vertex}"), format!("{body}{vertices}"))
    } else {
        (format!("{vertex}{elements}"), format!("{vertices}{body}"))
    };
    format!("ply\nformat ascii 1.0\n{header}end_header\n{data}").into_bytes()
}

/// [`square_ply`] read, which must succeed.
fn read_square(elements: &str, body: &str, first: bool) -> Mesh {
    let ply = square_ply(elements, body, first);
    io::ply::parse(&ply, Path::new("square.ply")).unwrap_or_else(|e| panic!("{e}"))
}

/// Each triangle's area vector, (b − a) × (c − a) / 2: its length the area, its direction the
/// normal its winding gives.
fn area_vectors(mesh: &Mesh) -> impl Iterator<Item = Vec3> + '_ {
    mesh.triangles.iter().map(|t| {
        let [a, b, c] = t.map(|v| mesh.positions[v as usize]);
        (b - a).cross(c - a) / 2.0
    })
}

#[test]
fn ply_faces_may_come_before_the_vertices() {
    let face = "element face 1\nproperty list uchar int vertex_indices\n";
    // Valid PLY either way.
    let before = read_square(face, "4 0 1 2 3\n", true);
    let after = read_square(face, "4 0 1 2 3\n", false);
    assert_eq!(before.positions, after.positions);
    assert_eq!(before.triangles, after.triangles);
    assert_eq!(before.triangles.len(), 2);
}

#[test]
fn ply_triangle_strips_read_as_triangles_wound_alike() {
    let strips = "element tristrips 1\nproperty list int int vertex_indices\n";
    // The square as the strip 0 1 3 2, then a restart and a strip of one repeated corner.
    let mesh = read_square(strips, "7 0 1 3 2 -1 2 2\n", false);
    assert_eq!(mesh.triangles, vec![[0, 1, 3], [3, 1, 2]]);
    let area: f32 = area_vectors(&mesh).map(|a| a.z).sum();
    assert!(
        (area - 1.0).abs() < 1e-6,
        "signed area {area}: both triangles face +z"
    );
}

#[test]
fn concave_ply_faces_are_cut_without_overlap() {
    // An L of three unit squares, as one hexagon starting next to its reflex corner (1, 1): a
    // fan from there covers part of the missing square.
    let ply = b"ply\nformat ascii 1.0\nelement vertex 6\nproperty float x\nproperty float y\nproperty float z\n\
        element face 1\nproperty list uchar int vertex_indices\nend_header\n\
        1 1 0\n1 2 0\n0 2 0\n0 0 0\n2 0 0\n2 1 0\n6 1 2 3 4 5 0\n";
    let mesh = io::ply::parse(ply, Path::new("l.ply")).expect("an L-shaped face reads");
    let unsigned: f32 = area_vectors(&mesh).map(Vec3::length).sum();
    assert!(
        (unsigned - 3.0).abs() < 1e-5,
        "the L's triangles cover {unsigned}, not 3"
    );
}

#[test]
fn bad_ply_gives_clear_errors() {
    expect_message(
        b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n\0\0",
        "short.ply", "ends before");
    expect_error(
        b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\n\
          property list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n",
        "range.ply",
        |e| {
            e.to_string()
                .contains("the 1st face, property vertex_indices: it refers to vertex 7, but there are only 3 vertices")
        },
    );
    expect_message(
        b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement tristrips 1\n\
          property list int int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n4 0 1 2 3\n",
        "strip_range.ply", "the 1st tristrips, property vertex_indices: it refers to vertex 3, but there are only 3 vertices");
    expect_message(
        b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\n\
          property list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1.5 2\n",
        "half.ply", "not a whole number");
    expect_message(
        b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\n\
          property list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n3 0 2 1\n",
        "more.ply", "more data than the header");
    expect_message(
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float x\nend_header\n0 0\n",
        "twice.ply", "property x is declared twice");
    expect_message(
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nelement vertex 1\nproperty float y\nend_header\n0\n0\n",
        "elements.ply", "element vertex is declared twice");
    expect_message(
        b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\n\
          property list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 -1 2\n",
        "negative.ply", "the 1st face, property vertex_indices: it has the negative vertex index -1");
    // A version after 1.0 may lay its body out otherwise: refused, not guessed at.
    expect_message(
        b"ply\nformat ascii 2.0\nelement vertex 1\nproperty float x\nend_header\n0\n",
        "later.ply",
        "PLY version \"2.0\": only 1.0 is read",
    );
    let ply = b"ply\nformat ascii 1\nelement vertex 3\nproperty float x\nproperty float y\n\
                property float z\nelement face 1\nproperty list uchar int vertex_indices\n\
                end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
    assert!(
        io::ply::parse(ply, Path::new("one.ply")).is_ok(),
        "\"1\" is 1.0"
    );
    expect_message(
        b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
          property uchar red\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n\
          0 0 0 10\n1 0 0 300\n0 1 0 10\n3 0 1 2\n",
        "uchar.ply", "the 2nd vertex, property red: \"300\" is not a whole number within uchar's 0..=255");
    // Where nothing keeps the value (a face's flag), it is read past.
    let flagged = b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n\
                    property float z\nelement face 1\nproperty list uchar int vertex_indices\n\
                    property uchar flags\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2 300\n";
    assert_eq!(
        io::ply::parse(flagged, Path::new("flags.ply"))
            .unwrap()
            .triangles
            .len(),
        1
    );
    // A NaN in an extra property (a scanner's confidence) leaves the mesh readable; a mask
    // made from it is refused at the vertex.
    let heat = b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n\
                 property float z\nproperty float heat\nelement face 1\n\
                 property list uchar int vertex_indices\nend_header\n\
                 0 0 0 1\n1 0 0 nan\n0 1 0 1\n3 0 1 2\n";
    let mesh = io::ply::parse(heat, Path::new("heat.ply")).unwrap();
    assert!(mesh.attributes["heat"][1].is_nan());
    let error = meshstyle_geom::mask::from_mesh(&mesh, "heat").unwrap_err();
    assert!(
        error.to_string().contains("NaN at the 2nd vertex"),
        "{error}"
    );
}

#[test]
fn bad_off_gives_clear_errors() {
    expect_error(
        b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n",
        "range.off",
        |e| matches!(e, GeomError::IndexOutOfRange { index: 3, .. }),
    );
    expect_message(b"OFF\n3 1 0\n0 0 0\n1 0 0\n", "short.off", "ends before");
    // A byte colour past 255 is named as written, on its line (it was named divided by 255).
    expect_message(
        b"COFF\n3 1 0\n0 0 0 300 0 0\n1 0 0 0 0 0\n0 1 0 0 0 0\n3 0 1 2\n",
        "bright.off",
        "line 3: the colour 300 0 0 is outside 0–255",
    );
    expect_error(
        b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n3 0 2 1\n",
        "more.off",
        |e| {
            e.to_string()
                .contains("line 7: more data after the last face")
        },
    );
    // A face count far beyond the file is an error, not an allocation.
    expect_error(b"OFF\n0 1000000000000 0\n", "huge.off", |_| true);
    expect_error(b"OFF\n0 1e30 0\n", "huge.off", |_| true);
    expect_message(b"4OFF\n1 0 0\n0 0 0 1\n", "four.off", "not supported");
    expect_message(b"PLY\n", "wrong.off", "not an OFF file");
    expect_message(
        b"OFF\n3 1 0\n0 0 0\n1 0 x\n0 1 0\n3 0 1 2\n",
        "word.off",
        "line 4",
    );
}

#[test]
fn bad_stl_gives_clear_errors() {
    let mut short_stl = vec![0u8; 80];
    short_stl.extend_from_slice(&2u32.to_le_bytes());
    short_stl.extend_from_slice(&[0; 60]);
    expect_message(&short_stl, "short.stl", "184 bytes, but the file has 144");
    let mut solid_binary = short_stl.clone();
    solid_binary[..5].copy_from_slice(b"solid");
    expect_error(&solid_binary, "solid.stl", |e| {
        e.to_string()
            .contains("as binary STL its 2 facets need 184 bytes")
    });
    expect_error(
        b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nendloop\nendfacet\n",
        "two.stl",
        |e| e.to_string().contains("line 7") && e.to_string().contains("3 vertices"),
    );
    expect_error(
        b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 nan 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid x\n",
        "nan.stl",
        |e| matches!(e, GeomError::NonFinite { vertex: 1, .. }),
    );
    // Cut between two facets, it read as a smaller mesh.
    expect_message(
        b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\n",
        "cut.stl",
        "the file ends without \"endsolid\": it may be cut short",
    );
    // So is a second solid cut short after a whole first one.
    let facet = "facet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\n";
    expect_message(
        format!("solid a\n{facet}endsolid a\nsolid b\n{facet}").as_bytes(),
        "second.stl",
        "the file ends without \"endsolid\"",
    );
}

#[test]
fn bad_gltf_gives_clear_errors() {
    expect_message(
        b"{\"asset\":{\"version\":\"2.0\"}}",
        "empty.gltf",
        "no scene",
    );
    expect_error(b"not json", "junk.glb", |e| {
        matches!(e, GeomError::Parse { .. })
    });
    // A buffer file that is not there is named, its URI decoded.
    let buffer =
        br#"{"asset":{"version":"2.0"},"buffers":[{"byteLength":12,"uri":"gone%20away.bin"}]}"#;
    expect_message(
        buffer,
        "buffer.gltf",
        "its buffer gone away.bin does not exist",
    );
    // The gltf crate's own "invalid glTF" is said once, without its trailing ';'.
    let dangling =
        br#"{"asset":{"version":"2.0"},"scene":0,"scenes":[{"nodes":[0]}],"nodes":[{"mesh":3}]}"#;
    expect_error(dangling, "dangling.gltf", |e| {
        let text = e.to_string();
        text.ends_with("invalid glTF: nodes[0].mesh: Index out of bounds")
            && !text.contains("invalid glTF: invalid glTF")
    });
}

/// What no reader keeps is found without reading the mesh: the animated cube's material, an
/// OBJ's `vt` lines and materials, a PLY's per-face texture coordinates, face colours and
/// edges, nothing in a plain OBJ or PLY or a file that is not there.
#[test]
fn unkept_data_is_found() {
    assert_eq!(
        io::unkept_data(Path::new(&asset("gltf/AnimatedMorphCube.gltf"))),
        vec!["materials"]
    );
    let dir = tempfile::tempdir().unwrap();
    let obj = dir.path().join("uv.obj");
    std::fs::write(&obj, "v 0 0 0\nvt 0 1\n  usemtl red\nf 1 1 1\n").unwrap();
    assert_eq!(
        io::unkept_data(&obj),
        vec!["texture coordinates", "materials"]
    );
    std::fs::write(&obj, "v 0 0 0\nvtx 1\nf 1 1 1\n").unwrap();
    assert!(io::unkept_data(&obj).is_empty());
    // A material library that no face uses assigns nothing.
    std::fs::write(&obj, "mtllib a.mtl\nv 0 0 0\nf 1 1 1\n").unwrap();
    assert!(io::unkept_data(&obj).is_empty());
    assert!(io::unkept_data(Path::new("/no/such.gltf")).is_empty());
    // A PLY keeps its vertex scalars and face indices; the rest of it is read past.
    let ply = dir.path().join("faces.ply");
    let header = |lines: &str| {
        format!(
            "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n\
             property float z\nproperty float s\n{lines}end_header\n"
        )
    };
    let plain = "element face 1\nproperty list uchar int vertex_indices\n";
    std::fs::write(&ply, header(plain)).unwrap();
    assert!(io::unkept_data(&ply).is_empty());
    let rich = "element face 1\nproperty list uchar int vertex_indices\n\
                property list uchar float texcoord\nproperty uchar red\n\
                element edge 2\nproperty int vertex1\nproperty int vertex2\n";
    std::fs::write(&ply, header(rich)).unwrap();
    assert_eq!(
        io::unkept_data(&ply),
        vec![
            "per-face texture coordinates",
            "per-face properties",
            "elements other than vertices and faces"
        ]
    );
}

/// A .gltf file that starts with a UTF-8 byte-order mark reads as without one, as the other
/// text formats do.
#[test]
fn a_gltf_with_a_byte_order_mark_reads() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bom.gltf");
    let sphere = shapes::icosphere(1);
    write_mesh(&path, &sphere, Format::Gltf).unwrap();
    let text = std::fs::read(&path).unwrap();
    std::fs::write(&path, [b"\xEF\xBB\xBF".as_slice(), &text].concat()).unwrap();
    let mesh = read_mesh(&path).unwrap();
    assert_eq!(mesh.positions.len(), sphere.positions.len());
}

#[test]
fn missing_or_unknown_files_give_clear_errors() {
    let missing = read_mesh(Path::new("/no/such/mesh.obj")).unwrap_err();
    assert!(
        matches!(missing, GeomError::Io { .. })
            && missing.to_string().contains("/no/such/mesh.obj")
    );
    let unsupported = read_mesh(Path::new("mesh.3ds")).unwrap_err();
    assert!(
        matches!(unsupported, GeomError::UnsupportedFormat { .. }),
        "{unsupported}"
    );
}

#[test]
fn defects_are_reported_not_fatal() {
    // Two triangles sharing an edge with a third (non-manifold), one collinear triangle,
    // a duplicate vertex and an unused vertex.
    let text = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 -1 0\nv 0 0 1\nv 2 0 0\nv 0 0 0\nv 5 5 5\n\
                 f 1 2 3\nf 2 1 4\nf 1 2 5\nf 1 2 6\n";
    let mesh = io::obj::parse(text, Path::new("defects.obj")).unwrap();
    let stats = MeshStats::of(&mesh);
    assert_eq!(stats.non_manifold_edges, 1);
    assert_eq!(stats.degenerate_triangles, 1);
    assert_eq!(stats.duplicate_vertices, 1);
    assert_eq!(stats.unreferenced_vertices, 2);
    assert_eq!(stats.components, 1);
}

/// A glob that also matches a file without a frame number (a collider beside the frames) is
/// an error naming it: it was taken in as the last frame. Unnumbered files alone keep their
/// names' order.
#[test]
fn a_glob_refuses_an_unnumbered_file_among_frames() {
    let dir = tempfile::tempdir().unwrap();
    let sphere = shapes::icosphere(0);
    for name in ["cloth_1.obj", "cloth_2.obj", "collider.obj"] {
        write_mesh(&dir.path().join(name), &sphere, Format::Obj).unwrap();
    }
    let d = dir.path().display();
    let error = read_input(&format!("{d}/*.obj"), Sampling::Keyframes).unwrap_err();
    assert!(
        error
            .to_string()
            .contains("collider.obj has no frame number"),
        "{error}"
    );
    assert!(read_input(&format!("{d}/cloth_*.obj"), Sampling::Keyframes).is_ok());
    assert!(read_input(&format!("{d}/c*r.obj"), Sampling::Keyframes).is_ok());
}

/// `render` takes a sequence's first frame without reading the others: a broken later
/// frame does not stop it.
#[test]
fn the_first_frame_is_read_alone() {
    let dir = tempfile::tempdir().unwrap();
    let sphere = shapes::icosphere(1);
    write_mesh(&dir.path().join("f_2.obj"), &sphere, Format::Obj).unwrap();
    std::fs::write(dir.path().join("f_3.obj"), "v 0 0 nan\nf 1 1 1\n").unwrap();
    let d = dir.path().display();
    for spec in [format!("{d}/f_%d.obj"), format!("{d}/f_*.obj")] {
        assert!(read_input(&spec, Sampling::Keyframes).is_err());
        let first = read_first_frame(&spec, Sampling::Keyframes).unwrap();
        assert_eq!(first.vertex_count(), sphere.vertex_count());
    }
    let file = dir.path().join("f_2.obj");
    let alone = read_first_frame(&file.display().to_string(), Sampling::Keyframes).unwrap();
    assert_eq!(alone.triangles, sphere.triangles);
}

#[test]
fn sequences_sort_numerically_for_patterns_and_globs() {
    let dir = tempfile::tempdir().unwrap();
    for (i, n) in [(1, 3usize), (2, 4), (10, 5), (9, 6)] {
        let mut mesh = shapes::icosphere(0);
        mesh.positions.truncate(n);
        mesh.triangles = (1..n as u32 - 1).map(|k| [0, k, k + 1]).collect();
        write_mesh(&dir.path().join(format!("f_{i}.obj")), &mesh, Format::Obj).unwrap();
    }
    let counts = |spec: String| match read_input(&spec, Sampling::Keyframes).unwrap() {
        Input::Sequence(s) => s.frames.iter().map(Mesh::vertex_count).collect::<Vec<_>>(),
        Input::Mesh(_) => panic!("a pattern is a sequence"),
    };
    let d = dir.path().display();
    assert_eq!(counts(format!("{d}/f_%d.obj")), vec![3, 4, 6, 5]);
    assert_eq!(counts(format!("{d}/f_*.obj")), vec![3, 4, 6, 5]);
    let none = read_input(&format!("{d}/g_%04d.obj"), Sampling::Keyframes).unwrap_err();
    assert!(none.to_string().contains("no files match"), "{none}");
    // %02d writes 1 as 01: f_1.obj is not its file, and taking f_10.obj alone would drop it.
    let padded = read_input(&format!("{d}/f_%02d.obj"), Sampling::Keyframes).unwrap_err();
    let said = padded.to_string();
    assert!(
        said.contains(
            "f_1.obj (and 2 more) has its number padded otherwise than the pattern's %02d"
        ) && !said.contains("f_10.obj"),
        "{said}"
    );
    for (spec, said) in [
        ("f_%s.obj", "%s is not a frame number's conversion"),
        ("f_%3i.obj", "%3i is not a frame number's conversion"),
        ("f_%ld.obj", "%ld is not a frame number's conversion"),
        ("f_%d_%d.obj", "it has 2 frame-number conversions"),
        ("f_%-4d.obj", "%-4d is not a frame number's conversion"),
        ("f_%+d.obj", "%+d is not"),
        ("f_%%%04d.obj", "%% is a literal %"),
        ("f_%.4d.obj", "%.4d is not"),
        ("50%done/f_%s.obj", "%s is not"),
    ] {
        let unknown = read_input(&format!("{d}/{spec}"), Sampling::Keyframes).unwrap_err();
        let unknown = unknown.to_string();
        assert!(
            unknown.contains("no such file; read as a pattern") && unknown.contains(said),
            "{spec}: {unknown}"
        );
    }
    // A folder's % is not the file name's conversion.
    let folder = read_input(&format!("{d}/50%2Fdone/f_1.obj"), Sampling::Keyframes).unwrap_err();
    assert!(
        !folder.to_string().contains("read as a pattern"),
        "{folder}"
    );
    let names = |names: &[&str]| {
        names
            .iter()
            .map(std::path::PathBuf::from)
            .collect::<Vec<_>>()
    };
    let missing = |files: &[&str]| {
        let found = sequence::missing_numbers(&names(files));
        (found.count, found.first)
    };
    assert_eq!(missing(&["f_1.obj", "f_2.obj", "f_4.obj"]), (1, vec![3]));
    assert_eq!(
        missing(&["a/f_10.obj", "a/f_20.obj", "a/f_50.obj"]),
        (2, vec![30, 40])
    );
    // Every other frame: the smallest step is the sequence's.
    assert_eq!(missing(&["f_3.obj", "f_5.obj", "f_9.obj"]), (1, vec![7]));
    assert_eq!(missing(&["f_1.obj", "f_2.obj", "still.obj"]), (0, vec![]));
    // A vast gap is counted, not walked.
    let far = sequence::missing_numbers(&names(&["f_1.obj", "f_2.obj", "f_999999999999.obj"]));
    assert_eq!(
        (far.count, far.first.len(), far.first[0]),
        (999_999_999_996, 10, 3)
    );
    assert_eq!(&far.listed()[..10], "3, 4, 5, 6");
    // A glob's names may all end in one number: they keep the paths' order.
    for stem in ["a_scan2", "b_scan2"] {
        std::fs::copy(
            dir.path().join("f_1.obj"),
            dir.path().join(format!("{stem}.obj")),
        )
        .unwrap();
    }
    assert_eq!(counts(format!("{d}/?_scan2.obj")), vec![3, 3]);
    // Two printf matches of one number differ only in padding: their order is unknown.
    std::fs::copy(dir.path().join("f_2.obj"), dir.path().join("f_02.obj")).unwrap();
    let twice = read_input(&format!("{d}/f_%d.obj"), Sampling::Keyframes).unwrap_err();
    assert!(
        twice.to_string().contains("both have the frame number 2"),
        "{twice}"
    );
    // So do a glob's: it took both, in the paths' order.
    let twice = read_input(&format!("{d}/f_*.obj"), Sampling::Keyframes).unwrap_err();
    assert!(
        twice.to_string().contains("f_02.obj and") && twice.to_string().contains("f_2.obj both"),
        "{twice}"
    );
    // And where the extensions differ too: one frame in two formats.
    std::fs::remove_file(dir.path().join("f_02.obj")).unwrap();
    std::fs::copy(dir.path().join("f_2.obj"), dir.path().join("f_02.off")).unwrap();
    let twice = read_input(&format!("{d}/f_*"), Sampling::Keyframes).unwrap_err();
    assert!(
        twice.to_string().contains("f_02.off and") && twice.to_string().contains("f_2.obj both"),
        "{twice}"
    );
    std::fs::remove_file(dir.path().join("f_02.off")).unwrap();
    // A file whose own name holds pattern characters is that file.
    for name in ["spot [v2].obj", "done_50%d.obj", "star*.obj"] {
        let path = dir.path().join(name);
        std::fs::copy(dir.path().join("f_1.obj"), &path).unwrap();
        match read_input(path.to_str().unwrap(), Sampling::Keyframes).unwrap() {
            Input::Mesh(mesh) => assert_eq!(mesh.vertex_count(), 3, "{name}"),
            Input::Sequence(_) => panic!("{name} is one file"),
        }
    }
}

fn load_sequence(spec: &str) -> meshstyle_geom::Sequence {
    match read_input(spec, Sampling::Keyframes).unwrap() {
        Input::Sequence(s) => s,
        Input::Mesh(_) => panic!("{spec} should be a sequence"),
    }
}

#[test]
fn real_files_have_the_documented_counts() {
    for (file, vertices, triangles) in [
        ("meshes/spot.obj", 2930, 5856),
        ("meshes/bunny.obj", 37706, 75408),
    ] {
        let stats = MeshStats::of(&read_mesh(&asset(file)).unwrap());
        assert_eq!(
            (stats.vertices, stats.triangles),
            (vertices, triangles),
            "{file}"
        );
        assert_eq!(
            (
                stats.components,
                stats.boundary_edges,
                stats.non_manifold_edges
            ),
            (1, 0, 0),
            "{file}"
        );
        assert!(stats.volume.unwrap() > 0.0, "{file} is outward oriented");
    }
    let cloth = load_sequence(
        &asset("sequences/cloth_drape/cloth_%04d.obj")
            .display()
            .to_string(),
    );
    assert_eq!(cloth.frames.len(), 60);
    assert!(cloth.has_constant_topology());
    let cloth0 = MeshStats::of(&cloth.frames[0]);
    assert_eq!(
        (cloth0.vertices, cloth0.triangles, cloth0.boundary_edges),
        (1681, 3200, 160)
    );

    let liquid = load_sequence(
        &asset("sequences/liquid_splash/liquid_*.obj")
            .display()
            .to_string(),
    );
    let counts: Vec<_> = liquid
        .frames
        .iter()
        .map(|f| (f.vertex_count(), f.triangles.len()))
        .collect();
    assert_eq!(
        counts,
        vec![(4334, 8664), (4350, 8696), (4346, 8688), (4320, 8636)]
    );
    assert!(!liquid.has_constant_topology());
}

#[test]
fn animated_gltf_morph_targets_are_sampled() {
    let cube = load_sequence(&asset("gltf/AnimatedMorphCube.gltf").display().to_string());
    assert_eq!(cube.frames.len(), 127, "one frame per keyframe");
    assert!(cube.has_constant_topology());
    assert_eq!(
        cube.frames[0].vertex_count(),
        8,
        "24 split corners weld to 8 vertices"
    );
    let volumes: Vec<f64> = cube
        .frames
        .iter()
        .map(meshstyle_geom::measure::enclosed_volume)
        .collect();
    let (lo, hi) = volumes
        .iter()
        .fold((f64::MAX, f64::MIN), |(lo, hi), &v| (lo.min(v), hi.max(v)));
    assert!(
        hi - lo > 0.1,
        "the morph animation changes the shape: volumes {lo}..{hi}"
    );

    let at_fps = match read_input(
        &asset("gltf/AnimatedMorphCube.gltf").display().to_string(),
        Sampling::FrameRate(10.0),
    )
    .unwrap()
    {
        Input::Sequence(s) => s,
        Input::Mesh(_) => panic!("animated"),
    };
    assert_eq!(at_fps.fps, Some(10.0));
    assert!(at_fps.frames.len() > 10);

    let cloth = load_sequence(
        &asset("gltf/cloth_morph_suzanne_rot.glb")
            .display()
            .to_string(),
    );
    assert_eq!(cloth.frames.len(), 11);
    assert!(cloth.has_constant_topology());
    let stats = MeshStats::of(&cloth.frames[0]);
    assert_eq!(stats.components, 2, "the cloth and Suzanne");
    assert_eq!(stats.vertices, 1681 + 505);
}

/// A one-triangle mesh skinned to one joint whose translation is animated from 0 to (1, 2, 3).
fn skinned_gltf() -> Vec<u8> {
    skinned_gltf_with([0.0, 1.0], 0, 2)
}

/// [`skinned_gltf`] with its two keyframe `times`, every vertex's `joint` (the skin has joint
/// 0 only) and the number of translation keyframes the animation's output accessor claims.
fn skinned_gltf_with(times: [f32; 2], joint: u16, translations: usize) -> Vec<u8> {
    use base64::Engine as _;
    let mut bin: Vec<u8> = Vec::new();
    let floats = |bin: &mut Vec<u8>, v: &[f32]| bin.extend(v.iter().flat_map(|f| f.to_le_bytes()));
    floats(&mut bin, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]); // 0: positions, 36 bytes
    bin.extend([joint; 12].iter().flat_map(|j| j.to_le_bytes())); // 36: joints, 24 bytes
    floats(
        &mut bin,
        &[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
    ); // 60: weights, 48
    floats(&mut bin, &glam::Mat4::IDENTITY.to_cols_array()); // 108: inverse bind, 64
    floats(&mut bin, &times); // 172: times, 8
    floats(&mut bin, &[0.0, 0.0, 0.0, 1.0, 2.0, 3.0]); // 180: translations, 24
    let uri = format!(
        "data:application/octet-stream;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(&bin)
    );
    let view = |offset: usize, length: usize| serde_json::json!({"buffer": 0, "byteOffset": offset, "byteLength": length});
    let json = serde_json::json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0, 1]}],
        "nodes": [{"mesh": 0, "skin": 0, "translation": [10.0, 0.0, 0.0]}, {"name": "joint"}],
        "skins": [{"joints": [1], "inverseBindMatrices": 3}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "JOINTS_0": 1, "WEIGHTS_0": 2}}]}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0.0, 0.0, 0.0], "max": [1.0, 1.0, 0.0]},
            {"bufferView": 1, "componentType": 5123, "count": 3, "type": "VEC4"},
            {"bufferView": 2, "componentType": 5126, "count": 3, "type": "VEC4"},
            {"bufferView": 3, "componentType": 5126, "count": 1, "type": "MAT4"},
            {"bufferView": 4, "componentType": 5126, "count": 2, "type": "SCALAR", "min": [0.0], "max": [1.0]},
            {"bufferView": 5, "componentType": 5126, "count": translations, "type": "VEC3"}
        ],
        "bufferViews": [view(0, 36), view(36, 24), view(60, 48), view(108, 64), view(172, 8), view(180, 24)],
        "buffers": [{"byteLength": bin.len(), "uri": uri}],
        "animations": [{"samplers": [{"input": 4, "output": 5, "interpolation": "LINEAR"}],
                        "channels": [{"sampler": 0, "target": {"node": 1, "path": "translation"}}]}]
    });
    serde_json::to_vec(&json).unwrap()
}

/// `--fps` samples from the first keyframe t₀ to the last: keyframes at 0.5 s and 1.5 s at
/// 2 fps give t = 0.5, 1, 1.5 (no frames held before the animation starts).
#[test]
fn frame_rate_sampling_starts_at_the_first_keyframe() {
    let bytes = skinned_gltf_with([0.5, 1.5], 0, 2);
    let sampled = io::gltf::parse(&bytes, Path::new("late.gltf"), Sampling::FrameRate(2.0));
    let Ok(io::Input::Sequence(sequence)) = sampled else {
        panic!("animated");
    };
    assert_eq!(sequence.times, Some(vec![0.5, 1.0, 1.5]));
    let shift = Vec3::new(1.0, 2.0, 3.0);
    for (frame, along) in sequence.frames.iter().zip([0.0, 0.5, 1.0]) {
        assert!((frame.positions[1] - (Vec3::X + shift * along)).length() < 1e-6);
    }
}

#[test]
fn skinned_gltf_follows_its_joints() {
    let path = Path::new("skinned.gltf");
    let sequence = match io::gltf::parse(&skinned_gltf(), path, Sampling::FrameRate(4.0)).unwrap() {
        io::Input::Sequence(s) => s,
        io::Input::Mesh(_) => panic!("animated"),
    };
    assert_eq!(sequence.frames.len(), 5, "t = 0, 0.25, …, 1");
    let shift = Vec3::new(1.0, 2.0, 3.0);
    for (k, frame) in sequence.frames.iter().enumerate() {
        let t = k as f32 / 4.0;
        // The skinned mesh ignores its own node transform (glTF 2.0 §3.7.3), so no +10 in x.
        assert!(
            (frame.positions[1] - (Vec3::X + shift * t)).length() < 1e-6,
            "frame {k}: {}",
            frame.positions[1]
        );
    }
}

#[test]
fn bad_gltf_keyframes_and_joints_are_errors_naming_the_file() {
    let cases = [
        (
            skinned_gltf_with([1.0, 0.0], 0, 2),
            "keyframe times are not increasing",
        ),
        (
            skinned_gltf_with([0.0, 1.0], 0, 1),
            "keyframe counts do not match",
        ),
        (
            skinned_gltf_with([0.0, 1.0], 1, 2),
            "the 1st vertex uses joint 1 outside its skin",
        ),
    ];
    for (bytes, problem) in cases {
        gltf_error(&bytes, "bad_skin.gltf", Sampling::FrameRate(4.0), problem);
    }
    // Keyframe values of a type the reader cannot take: the crate asserted on them.
    let mut json: serde_json::Value = serde_json::from_slice(&skinned_gltf()).unwrap();
    json["accessors"][5]["componentType"] = 5121.into();
    let bytes = serde_json::to_vec(&json).unwrap();
    let problem = "the keyframe values must be FLOAT VEC3, but accessor 5 is UNSIGNED_BYTE VEC3";
    gltf_error(&bytes, "bad_skin.gltf", Sampling::Keyframes, problem);
}

/// Reads glTF `bytes` as `name`, which must fail with an error naming the file and `problem`.
fn gltf_error(bytes: &[u8], name: &str, sampling: Sampling, problem: &str) {
    let error = match io::gltf::parse(bytes, Path::new(name), sampling) {
        Ok(_) => panic!("{problem}: read without an error"),
        Err(error) => error.to_string(),
    };
    assert!(
        error.contains(name) && error.contains(problem),
        "{problem}: {error}"
    );
}

/// A node graph that is not a forest: each other's children (a cycle, which used to hang the
/// reader), a node with two parents, and a cycle the scene does not reach.
#[test]
fn cyclic_or_shared_gltf_nodes_are_errors_naming_the_file() {
    let cases = [
        (
            serde_json::json!([{"children": [1]}, {"children": [0]}]),
            "cycle",
        ),
        (
            serde_json::json!([{"children": [2]}, {"children": [2]}, {}]),
            "more than one parent",
        ),
        (
            serde_json::json!([{}, {"children": [2]}, {"children": [1]}]),
            "cycle",
        ),
    ];
    for (nodes, expected) in cases {
        let json = serde_json::json!({
            "asset": {"version": "2.0"},
            "scene": 0,
            "scenes": [{"nodes": [0]}],
            "nodes": nodes,
        });
        let bytes = serde_json::to_vec(&json).unwrap();
        gltf_error(&bytes, "loop.gltf", Sampling::Keyframes, expected);
    }
}

/// Sampling a timeline into more frames than any sequence needs is an error, not hours of work.
#[test]
fn an_endless_gltf_timeline_is_an_error() {
    let path = Path::new("long.gltf");
    let error = match io::gltf::parse(&skinned_gltf(), path, Sampling::FrameRate(1e9)) {
        Ok(_) => panic!("a billion frames accepted"),
        Err(error) => error.to_string(),
    };
    assert!(
        error.contains("long.gltf") && error.contains("at most 100000"),
        "{error}"
    );
}

/// An animation whose frames would not fit in memory together is refused before any is posed:
/// the cloth's 0.83 s at 100,000 fps is 83,334 frames of 3,647 vertices.
#[test]
fn an_animation_too_large_to_hold_is_an_error() {
    let path = asset("gltf/cloth_morph_suzanne_rot.glb");
    let error = match read_input(&path.display().to_string(), Sampling::FrameRate(1e5)) {
        Ok(_) => panic!("304M posed vertices accepted"),
        Err(error) => error.to_string(),
    };
    let expected = "83334 frames of its 3647 vertices would hold 304M posed vertices";
    assert!(
        error.contains("cloth_morph_suzanne_rot.glb") && error.contains(expected),
        "{error}"
    );
}

#[test]
fn animated_glb_round_trips_frames_and_times() {
    let base = sample_mesh();
    let times = [0.25f32, 0.5, 1.0, 1.75];
    let frames: Vec<Mesh> = (0..times.len())
        .map(|k| {
            let mut rng = TestRng(11 + k as u64);
            let mut frame = base.clone();
            for p in &mut frame.positions {
                *p += rng.vec3() * 0.1;
            }
            frame
        })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("walk.glb");
    io::write_animation(&path, &frames, &times).unwrap();
    let back = load_sequence(&path.display().to_string());
    assert_eq!(back.times.as_deref(), Some(&times[..]));
    assert_eq!(back.frames.len(), frames.len());
    for (k, (read, written)) in back.frames.iter().zip(&frames).enumerate() {
        assert_eq!(read.triangles, written.triangles, "frame {k}");
        let worst = read
            .positions
            .iter()
            .zip(&written.positions)
            .map(|(a, b)| (*a - *b).length())
            .fold(0.0f32, f32::max);
        assert!(worst < 1e-5, "frame {k}: positions differ by {worst}");
    }
    let mut other = frames.clone();
    other[2].triangles.pop();
    let error = io::write_animation(&path, &other, &times).unwrap_err();
    assert!(
        error.to_string().contains("walk.glb") && error.to_string().contains("frame 2"),
        "{error}"
    );
    let error = io::write_animation(&path, &frames, &[0.0, 1.0, 1.0, 2.0]).unwrap_err();
    assert!(error.to_string().contains("increasing"), "{error}");
}

/// glTF custom attributes `_NAME`: a VEC3 becomes `NAME_x/_y/_z`, turned with its node; a
/// SCALAR keeps its name.
#[test]
fn gltf_custom_attributes_are_read_and_turned_with_their_node() {
    use base64::Engine as _;
    let mut bin: Vec<u8> = Vec::new();
    let floats = |bin: &mut Vec<u8>, v: &[f32]| bin.extend(v.iter().flat_map(|f| f.to_le_bytes()));
    floats(&mut bin, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]); // positions
    floats(&mut bin, &[1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 2.0]); // _FLOW
    floats(&mut bin, &[0.25, 0.5, 0.75]); // _heat
    let uri = format!(
        "data:application/octet-stream;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(&bin)
    );
    let view = |offset: usize, length: usize| serde_json::json!({"buffer": 0, "byteOffset": offset, "byteLength": length});
    let half = std::f32::consts::FRAC_1_SQRT_2;
    let json = serde_json::json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "rotation": [0.0, 0.0, half, half]}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "_FLOW": 1, "_heat": 2}}]}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0.0, 0.0, 0.0], "max": [1.0, 1.0, 0.0]},
            {"bufferView": 1, "componentType": 5126, "count": 3, "type": "VEC3"},
            {"bufferView": 2, "componentType": 5126, "count": 3, "type": "SCALAR"}
        ],
        "bufferViews": [view(0, 36), view(36, 36), view(72, 12)],
        "buffers": [{"byteLength": bin.len(), "uri": uri}]
    });
    let bytes = serde_json::to_vec(&json).unwrap();
    let mesh = match io::gltf::parse(&bytes, Path::new("flow.gltf"), Sampling::Keyframes).unwrap() {
        io::Input::Mesh(mesh) => mesh,
        io::Input::Sequence(_) => panic!("still"),
    };
    assert_eq!(mesh.attributes["heat"], vec![0.25, 0.5, 0.75]);
    // A quarter turn about Z takes +X to +Y.
    let flow = |v: usize| {
        Vec3::new(
            mesh.attributes["FLOW_x"][v],
            mesh.attributes["FLOW_y"][v],
            mesh.attributes["FLOW_z"][v],
        )
    };
    assert!(flow(0).distance(Vec3::Y) < 1e-6, "{}", flow(0));
    assert!(
        flow(2).distance(Vec3::new(0.0, 0.0, 2.0)) < 1e-6,
        "{}",
        flow(2)
    );
}

/// A tetrahedron as glTF (positions, then u16 indices, in one data-URI buffer), with `edit`
/// applied to its JSON.
fn tetrahedron_gltf(edit: impl FnOnce(&mut serde_json::Value)) -> Vec<u8> {
    use base64::Engine as _;
    let mut bin: Vec<u8> = [
        0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0,
    ]
    .iter()
    .flat_map(|f| f.to_le_bytes())
    .collect();
    bin.extend(
        [0u16, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3]
            .iter()
            .flat_map(|i| i.to_le_bytes()),
    );
    bin.extend([255u8, 0, 0, 255].repeat(4)); // 72: colours, UNSIGNED_BYTE VEC4
    let uri = format!(
        "data:application/octet-stream;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(&bin)
    );
    let mut json = serde_json::json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3", "min": [0.0, 0.0, 0.0], "max": [1.0, 1.0, 1.0]},
            {"bufferView": 1, "componentType": 5123, "count": 12, "type": "SCALAR"}
        ],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 48},
            {"buffer": 0, "byteOffset": 48, "byteLength": 24},
            {"buffer": 0, "byteOffset": 72, "byteLength": 16}
        ],
        "buffers": [{"byteLength": bin.len(), "uri": uri}],
    });
    edit(&mut json);
    serde_json::to_vec(&json).unwrap()
}

/// An edit of [`tetrahedron_gltf`]'s document.
type GltfEdit = fn(&mut serde_json::Value);

/// Each edit of the tetrahedron's glTF is an error naming the file and saying its problem.
fn assert_tetrahedron_errors(cases: &[(GltfEdit, &str)]) {
    for &(edit, problem) in cases {
        gltf_error(
            &tetrahedron_gltf(edit),
            "tetra.gltf",
            Sampling::Keyframes,
            problem,
        );
    }
}

/// Accessors out of their views, views out of their buffers and attributes of types their
/// semantics do not allow are errors naming the problem: the gltf crate's readers panicked on
/// some (a printed panic before the error) and read others as a primitive without indices.
#[test]
fn inconsistent_gltf_accessors_are_errors_naming_the_problem() {
    let path = Path::new("tetra.gltf");
    let read = |bytes: &[u8]| io::gltf::parse(bytes, path, Sampling::Keyframes);
    let still = |bytes: &[u8]| match read(bytes).unwrap() {
        io::Input::Mesh(mesh) => mesh,
        _ => panic!("a still mesh"),
    };
    assert_eq!(still(&tetrahedron_gltf(|_| {})).triangles.len(), 4);
    // Legal files the checks must let through: an explicit stride equal to the element,
    // UNSIGNED_BYTE colours normalised or not (the crate scales both by 255), and a broken
    // mesh no scene node uses.
    let colour = |normalized: bool| {
        move |j: &mut serde_json::Value| {
            j["bufferViews"][0]["byteStride"] = 12.into();
            j["accessors"].as_array_mut().unwrap().push(serde_json::json!(
                {"bufferView": 2, "componentType": 5121, "count": 4, "type": "VEC4", "normalized": normalized}
            ));
            j["meshes"][0]["primitives"][0]["attributes"]["COLOR_0"] = 2.into();
            j["meshes"].as_array_mut().unwrap().push(serde_json::json!(
                {"primitives": [{"attributes": {"POSITION": 0}, "indices": 2}]}
            ));
        }
    };
    for normalized in [true, false] {
        let mesh = still(&tetrahedron_gltf(colour(normalized)));
        assert_eq!(mesh.colors.unwrap()[0], Vec3::X, "normalized {normalized}");
    }
    let cases: [(GltfEdit, &str); 7] = [
        (
            |j| j["accessors"][1]["count"] = 11.into(),
            "a triangle list has 11 corners, not a whole number of triangles",
        ),
        (
            |j| j["bufferViews"][0]["byteStride"] = 4.into(),
            "byte stride of 4",
        ),
        (
            |j| j["accessors"][1]["count"] = 1000.into(),
            "accessor 1: its elements lie beyond",
        ),
        (
            |j| j["bufferViews"][1]["byteLength"] = 999.into(),
            "buffer view 1 lies beyond",
        ),
        (
            |j| j["accessors"][1]["componentType"] = 5122.into(),
            "the indices must be UNSIGNED_BYTE or UNSIGNED_SHORT or UNSIGNED_INT SCALAR, but \
             accessor 1 is SHORT SCALAR",
        ),
        (
            |j| j["accessors"][0]["type"] = "VEC2".into(),
            "POSITION must be FLOAT VEC3, but accessor 0 is FLOAT VEC2",
        ),
        (
            |j| j["accessors"][0]["byteOffset"] = 4.into(),
            "accessor 0: its elements lie beyond",
        ),
    ];
    assert_tetrahedron_errors(&cases);
}

/// A base64 data URI of `floats`, little-endian, for a buffer a test adds to a glTF.
fn float_buffer_uri(floats: &[f32]) -> String {
    use base64::Engine as _;
    let bytes: Vec<u8> = floats.iter().flat_map(|f| f.to_le_bytes()).collect();
    format!(
        "data:application/octet-stream;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(bytes)
    )
}

/// Node transforms that cannot pose a mesh are errors naming the node or keyframe: a zero
/// quaternion (it gave NaN positions when animated), a zero scale along an axis in a still
/// scene (it gave "no triangles", or a flat sheet). A rotation slightly off unit is normalised
/// (glTF 2.0 §3.5.3), rather than scaling the mesh.
#[test]
fn gltf_transforms_that_cannot_pose_a_mesh_are_errors_naming_the_node() {
    let path = Path::new("tetra.gltf");
    let still = |bytes: &[u8]| match io::gltf::parse(bytes, path, Sampling::Keyframes).unwrap() {
        io::Input::Mesh(mesh) => mesh,
        _ => panic!("a still mesh"),
    };
    // A half turn about z, its quaternion twice unit length.
    let turned = still(&tetrahedron_gltf(|j| {
        j["nodes"][0]["rotation"] = serde_json::json!([0.0, 0.0, 2.0, 0.0])
    }));
    let x = turned.positions.iter().find(|p| p.x.abs() > 0.5).unwrap();
    assert!((*x - Vec3::new(-1.0, 0.0, 0.0)).length() < 1e-6, "{x}");
    let zero_keys: GltfEdit = |j| {
        j["buffers"].as_array_mut().unwrap().push(serde_json::json!(
            {"byteLength": 40, "uri": float_buffer_uri(&[0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0])}
        ));
        let views = j["bufferViews"].as_array_mut().unwrap();
        views.push(serde_json::json!({"buffer": 1, "byteOffset": 0, "byteLength": 8}));
        views.push(serde_json::json!({"buffer": 1, "byteOffset": 8, "byteLength": 32}));
        let accessors = j["accessors"].as_array_mut().unwrap();
        accessors.push(serde_json::json!(
            {"bufferView": 3, "componentType": 5126, "count": 2, "type": "SCALAR", "min": [0.0], "max": [1.0]}
        ));
        accessors.push(
            serde_json::json!({"bufferView": 4, "componentType": 5126, "count": 2, "type": "VEC4"}),
        );
        j["animations"] = serde_json::json!([{
            "samplers": [{"input": 2, "output": 3}],
            "channels": [{"sampler": 0, "target": {"node": 0, "path": "rotation"}}]
        }]);
    };
    let cases: [(GltfEdit, &str); 4] = [
        (
            |j| j["nodes"][0]["rotation"] = serde_json::json!([0.0, 0.0, 0.0, 0.0]),
            "node 0: its rotation (0, 0, 0, 0) is not a unit quaternion",
        ),
        (
            |j| j["nodes"][0]["scale"] = serde_json::json!([1.0, 1.0, 0.0]),
            "node 0's transform (its scale is (1, 1, 0), with its parents') flattens its mesh",
        ),
        (
            |j| {
                j["nodes"] =
                    serde_json::json!([{"children": [1], "scale": [0.0, 0.0, 0.0]}, {"mesh": 0}]);
                j["scenes"][0]["nodes"] = serde_json::json!([0]);
            },
            "node 1's transform (its scale is (1, 1, 1), with its parents') flattens its mesh",
        ),
        (
            zero_keys,
            "animation 0 channel 0: keyframe 1: its rotation (0, 0, 0, 0) is not a unit quaternion",
        ),
    ];
    assert_tetrahedron_errors(&cases);
}

/// Text readers: a UTF-8 byte-order mark is skipped (it used to hide the first OBJ vertex and
/// shift every face onto the wrong vertices); "end_header" in a PLY comment does not end the
/// header; a binary PLY may end in zero padding.
#[test]
fn text_quirks_are_read_right() {
    let bom_obj = b"\xEF\xBB\xBFv 9 9 9\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 2 3 4\n";
    let mesh = io::obj::parse(bom_obj, Path::new("bom.obj")).unwrap();
    assert_eq!(mesh.positions.len(), 4);
    assert_eq!(mesh.positions[0], Vec3::splat(9.0));
    let bom_off = b"\xEF\xBB\xBFOFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
    assert_eq!(
        io::off::parse(bom_off, Path::new("bom.off"))
            .unwrap()
            .triangles
            .len(),
        1
    );
    let packed = b"OFF\n4 2 0\n0 0 0 1 0 0\n0 1 0 0 0 1\n3 0 1 2\n3 0 2 3\n";
    let mesh = io::off::parse(packed, Path::new("packed.off")).unwrap();
    assert_eq!(mesh.positions[3], Vec3::Z, "vertices packed two a line");
    let over = b"OFF\n2 1 0\n0 0 0 1 0 0 0 1 0\n3 0 1 1\n";
    let error = io::off::parse(over, Path::new("over.off")).unwrap_err();
    assert!(
        error
            .to_string()
            .contains("line 3: more vertices than the counts"),
        "{error}"
    );
    let ply = b"ply\nformat ascii 1.0\ncomment see end_header below\nelement vertex 3\n\
                property float x\nproperty float y\nproperty float z\nelement face 1\n\
                property list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
    assert_eq!(
        io::ply::parse(ply, Path::new("comment.ply"))
            .unwrap()
            .triangles
            .len(),
        1
    );
    let mut padded = b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n\
                       property float y\nproperty float z\nelement face 1\n\
                       property list uchar int vertex_indices\nend_header\n"
        .to_vec();
    for v in [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0] {
        padded.extend(v.to_le_bytes());
    }
    padded.push(3);
    for i in [0i32, 1, 2] {
        padded.extend(i.to_le_bytes());
    }
    padded.extend([0u8; 7]);
    assert_eq!(
        io::ply::parse(&padded, Path::new("padded.ply"))
            .unwrap()
            .triangles
            .len(),
        1
    );
    padded.extend([1u8, 2, 3]);
    let error = io::ply::parse(&padded, Path::new("padded.ply")).unwrap_err();
    assert!(
        error.to_string().contains("more data than the header"),
        "{error}"
    );
}

/// The formats whose readers weld coincident corners (STL, glTF) read back as written when
/// asked: two vertices a millionth of the mesh's size apart stay two, and the sliver between
/// them stays, where the weld merges them and drops it.
#[test]
fn stl_and_gltf_read_back_as_written_keep_vertices_the_weld_merges() {
    let dir = tempfile::tempdir().unwrap();
    let sliver = Mesh::new(
        vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::new(1.0, 0.0, 1e-8)],
        vec![[0, 1, 2], [1, 3, 2]],
    );
    for format in [Format::Stl, Format::Glb, Format::Gltf] {
        let path = dir.path().join(format!("sliver.{}", format.extension()));
        write_mesh(&path, &sliver, format).unwrap();
        let welded = read_mesh(&path).unwrap();
        assert_eq!(
            welded.triangles.len(),
            1,
            "{format:?}: the weld drops the sliver"
        );
        let written = io::read_mesh_as_written(&path).unwrap();
        assert_eq!(written.triangles.len(), 2, "{format:?}");
        let corners = |m: &Mesh| -> Vec<Vec3> {
            let corner = |&v: &u32| m.positions[v as usize];
            m.triangles.iter().flatten().map(corner).collect()
        };
        assert_eq!(corners(&written), corners(&sliver), "{format:?}");
    }
}
