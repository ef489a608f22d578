//! `meshstyle info`: load a mesh or sequence and summarise it.

use std::fmt::Write as _;

use meshstyle_geom::Mesh;
use meshstyle_geom::io::{Input, Sampling, read_input, read_mesh, sequence};
use meshstyle_geom::stats::MeshStats;

use crate::precision::{coarse_coordinate_grid, coarse_grid_said, collapsed_far_away};
use crate::words::other_frames;

/// What `meshstyle info` reports: the statistics of the (first) frame, and for sequences the
/// frame count, whether topology is constant and a line per frame.
#[derive(Clone, Debug, serde::Serialize)]
pub struct InfoReport {
    /// The file or pattern that was read.
    pub source: String,
    #[serde(flatten)]
    pub stats: MeshStats,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub frames: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub constant_topology: Option<bool>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub per_frame: Option<Vec<FrameSummary>>,
    /// For a pattern's or glob's files: the frame numbers they skip where their numbers step
    /// evenly elsewhere (the first few, [`sequence::missing_numbers`]), and how many in all.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub missing_numbers: Option<sequence::MissingNumbers>,
    /// What the numbers above do not say: a mesh so far from the origin that 32-bit floats
    /// hold it coarsely, or collapsed it ([`precision_warning`]); empty for most meshes.
    pub warnings: Vec<String>,
}

/// One frame of a sequence in brief: its file (for a pattern's or glob's), size, area, volume
/// and the defects [`MeshStats`] counts.
#[derive(Clone, Debug, serde::Serialize)]
pub struct FrameSummary {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub file: Option<String>,
    pub vertices: usize,
    pub triangles: usize,
    pub area: f64,
    /// `None` for an open surface ([`MeshStats::volume`]).
    pub volume: Option<f64>,
    pub non_manifold_edges: usize,
    pub degenerate_triangles: usize,
    pub misoriented_triangles: usize,
}

impl FrameSummary {
    fn of(stats: &MeshStats, file: Option<String>) -> Self {
        Self {
            file,
            vertices: stats.vertices,
            triangles: stats.triangles,
            area: stats.area,
            volume: stats.volume,
            non_manifold_edges: stats.non_manifold_edges,
            degenerate_triangles: stats.degenerate_triangles,
            misoriented_triangles: stats.misoriented_triangles,
        }
    }

    /// The frame's defects in words ("3 non-manifold edges, 1 degenerate triangle"), if any.
    fn defects(&self) -> Option<String> {
        let counted = [
            (self.non_manifold_edges, "non-manifold edge"),
            (self.degenerate_triangles, "degenerate triangle"),
            (self.misoriented_triangles, "misoriented triangle"),
        ];
        let said: Vec<String> = counted
            .iter()
            .filter(|(n, _)| *n > 0)
            .map(|(n, what)| format!("{n} {what}{}", if *n == 1 { "" } else { "s" }))
            .collect();
        (!said.is_empty()).then(|| said.join(", "))
    }
}

/// The most frames with defects `info`'s text names.
const LISTED_DEFECTIVE_FRAMES: usize = 5;

impl InfoReport {
    /// Reads `spec` (a file, a `%04d` pattern, a glob, or an animated glTF sampled with
    /// `sampling`) and computes its report.
    pub fn load(spec: &str, sampling: Sampling) -> anyhow::Result<Self> {
        if sequence::is_pattern(spec) {
            return Self::of_pattern(spec);
        }
        Ok(match read_input(spec, sampling)? {
            Input::Mesh(mesh) => Self {
                source: spec.to_string(),
                stats: MeshStats::of(&mesh),
                frames: None,
                constant_topology: None,
                per_frame: None,
                missing_numbers: None,
                warnings: precision_warning(&mesh).into_iter().collect(),
            },
            Input::Sequence(sequence) => {
                let stats: Vec<MeshStats> = sequence.frames.iter().map(MeshStats::of).collect();
                let warned = sequence.frames.iter().map(precision_warning);
                Self {
                    source: spec.to_string(),
                    stats: stats[0].clone(),
                    frames: Some(sequence.frames.len()),
                    constant_topology: Some(sequence.has_constant_topology()),
                    per_frame: Some(stats.iter().map(|s| FrameSummary::of(s, None)).collect()),
                    missing_numbers: None,
                    warnings: first_of_frames(warned, |t| format!("frame {t}")),
                }
            }
        })
    }

    /// The report of a pattern's or glob's files, read one at a time, so that a long shot of a
    /// large mesh never sits in memory at once.
    fn of_pattern(spec: &str) -> anyhow::Result<Self> {
        let paths = sequence::resolve(spec)?;
        let file = |t: usize| Some(paths[t].display().to_string());
        let mut previous = read_mesh(&paths[0])?;
        let stats = MeshStats::of(&previous);
        let mut per_frame = vec![FrameSummary::of(&stats, file(0))];
        let mut constant_topology = true;
        let mut warned = vec![precision_warning(&previous)];
        for (t, path) in paths.iter().enumerate().skip(1) {
            let mesh = read_mesh(path)?;
            constant_topology &= mesh.same_topology(&previous);
            per_frame.push(FrameSummary::of(&MeshStats::of(&mesh), file(t)));
            warned.push(precision_warning(&mesh));
            previous = mesh;
        }
        Ok(Self {
            source: spec.to_string(),
            stats,
            frames: Some(paths.len()),
            constant_topology: Some(constant_topology),
            per_frame: Some(per_frame),
            missing_numbers: Some(sequence::missing_numbers(&paths)),
            warnings: first_of_frames(warned.into_iter(), |t| {
                file_name(&paths[t].to_string_lossy())
            }),
        })
    }

    /// The report as one JSON object.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("plain data serialises")
    }

    /// The report as aligned human-readable lines.
    pub fn to_text(&self) -> String {
        let s = &self.stats;
        let mut out = String::new();
        let mut line = |k: &str, v: String| {
            let _ = writeln!(out, "{k:<22} {v}");
        };
        line("source", self.source.clone());
        if let (Some(frames), Some(constant)) = (self.frames, self.constant_topology) {
            line("frames", frames.to_string());
            line(
                "constant topology",
                if constant {
                    "yes"
                } else {
                    "no (changes between frames)"
                }
                .into(),
            );
            line("(first frame below)", String::new());
        }
        line("vertices", s.vertices.to_string());
        line("triangles", s.triangles.to_string());
        line("components", s.components.to_string());
        line("boundary edges", s.boundary_edges.to_string());
        line("non-manifold edges", s.non_manifold_edges.to_string());
        line("degenerate triangles", s.degenerate_triangles.to_string());
        line("duplicate vertices", s.duplicate_vertices.to_string());
        line("unreferenced vertices", s.unreferenced_vertices.to_string());
        line("misoriented triangles", s.misoriented_triangles.to_string());
        let v3 = |v: [f32; 3]| format!("({:.6}, {:.6}, {:.6})", v[0], v[1], v[2]);
        line("bbox min", v3(s.bbox_min));
        line("bbox max", v3(s.bbox_max));
        line("area", significant(s.area));
        let volume = match s.volume {
            None => "none (an open surface: what it would hold depends on where it lies)".into(),
            Some(v) if s.misoriented_triangles > 0 => format!(
                "{} (the signed sum over triangles as they are wound; see misoriented triangles)",
                significant(v)
            ),
            Some(v) => significant(v),
        };
        line("volume", volume);
        if let Some(frames) = &self.per_frame {
            let (lo, hi) = frames.iter().fold((usize::MAX, 0), |(lo, hi), f| {
                (lo.min(f.vertices), hi.max(f.vertices))
            });
            line("vertices over frames", format!("{lo} – {hi}"));
            if let Some(said) = defective_frames(frames) {
                line("frames with defects", said);
            }
        }
        if let Some(missing) = self.missing_numbers.as_ref().filter(|m| m.count > 0) {
            line("missing frame numbers", missing.listed());
        }
        for warning in &self.warnings {
            line("warning", warning.clone());
        }
        out
    }
}

/// The first [`LISTED_DEFECTIVE_FRAMES`] frames with defects, each named by its file (or its
/// index, for an animated glTF's), and how many there are in all; `None` when none has any.
fn defective_frames(frames: &[FrameSummary]) -> Option<String> {
    let defective: Vec<String> = (frames.iter().enumerate())
        .filter_map(|(t, f)| {
            let name = f.file.as_deref().map_or(format!("frame {t}"), file_name);
            Some(format!("{name}: {}", f.defects()?))
        })
        .collect();
    if defective.is_empty() {
        return None;
    }
    let mut said = defective[..defective.len().min(LISTED_DEFECTIVE_FRAMES)].join("; ");
    if defective.len() > LISTED_DEFECTIVE_FRAMES {
        let _ = write!(said, "; … ({} frames in all)", defective.len());
    }
    Some(said)
}

/// What 32-bit floats do to `mesh` far from the origin: it collapsed there
/// ([`collapsed_far_away`]) or its vertices lie on a coarse grid ([`coarse_coordinate_grid`]).
fn precision_warning(mesh: &Mesh) -> Option<String> {
    collapsed_far_away(mesh).or_else(|| {
        let said = coarse_grid_said(coarse_coordinate_grid(mesh)?);
        Some(format!(
            "{said}: moved near the origin it keeps its full precision"
        ))
    })
}

/// The first frame's warning among `warned` (one per frame), named by `name(t)`, with how many
/// other frames have one.
fn first_of_frames(
    warned: impl Iterator<Item = Option<String>>,
    name: impl Fn(usize) -> String,
) -> Vec<String> {
    let warned: Vec<(usize, String)> = warned
        .enumerate()
        .filter_map(|(t, w)| Some((t, w?)))
        .collect();
    let Some((first, said)) = warned.first() else {
        return Vec::new();
    };
    let others = other_frames(warned.len() - 1);
    vec![format!("{}{others}: {said}", name(*first))]
}

/// The last component of `path`.
fn file_name(path: &str) -> String {
    std::path::Path::new(path)
        .file_name()
        .map_or(path.into(), |n| n.to_string_lossy().into_owned())
}

/// `x` to five significant digits: in fixed point from 0.001 to a million ("4.1590",
/// "0.0062000"), in scientific notation beyond ("4.1888e-12"), so that a mesh in small or
/// large units shows its area and volume rather than "0.0000".
pub fn significant(x: f64) -> String {
    // Rounded to five digits first: 9.99996 has the magnitude of 10.000.
    let magnitude: f64 = format!("{:.4e}", x.abs()).parse().unwrap_or(f64::NAN);
    if magnitude == 0.0 || !magnitude.is_finite() {
        format!("{x}")
    } else if (1e-3..1e6).contains(&magnitude) {
        let decimals = (4 - magnitude.log10().floor() as i32).max(0) as usize;
        format!("{x:.decimals$}")
    } else {
        format!("{x:.4e}")
    }
}

#[cfg(test)]
mod tests {
    use super::significant;

    #[test]
    fn quantities_keep_five_significant_digits_at_any_scale() {
        assert_eq!(significant(4.158970072), "4.1590");
        assert_eq!(significant(-0.00620004), "-0.0062000");
        assert_eq!(significant(-0.000620004), "-6.2000e-4");
        assert_eq!(significant(9.99996), "10.000");
        assert_eq!(significant(999999.7), "1.0000e6");
        assert_eq!(significant(123456.7), "123457");
        assert_eq!(significant(4.18879e-12), "4.1888e-12");
        assert_eq!(significant(-4_637_184_354.5), "-4.6372e9");
        assert_eq!(significant(0.0), "0");
    }
}
