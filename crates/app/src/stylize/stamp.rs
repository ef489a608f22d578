//! A sequence frame's stamp (`--resume`): digests of what its output was made from, written
//! beside the outputs in `.meshstyle/` once the frame is written. A resumed run keeps an
//! output only where the stamp says it would make the same one again: the same refined input
//! (positions, triangles, per-vertex data, user mask), the same settings and framing, and the
//! same coupling (Eq. 5–6): to the same output of frame t − 1, or to none in both runs.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use meshstyle_geom::io::write_atomically;
use serde::{Deserialize, Serialize};

use meshstyle_geom::Mesh;

use super::HeldOut;
use crate::refine::Refined;

/// The folder of the stamps, inside the output directory.
pub const STAMP_FOLDER: &str = ".meshstyle";

/// One frame's output: what it was made from, and what a resumed run's report repeats of it.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct FrameStamp {
    pub made_from: MadeFrom,
    /// The output file's digest, as written: a file replaced since is not the one stamped.
    pub output: String,
    /// The held-out measure of the frame, when it was made.
    pub held_out: Option<HeldOut>,
    /// The backend that made it.
    pub backend: String,
}

/// What a frame's output was made from, as digests ([`Digest`]).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct MadeFrom {
    /// The refined input frame ([`input_digest`]).
    pub input: String,
    /// The settings report.json records, the whole shot's input frames (which its framing,
    /// refinement and masks may depend on) and the frame's framing.
    pub settings: String,
    /// The output file of frame t − 1 the frame was coupled to; `None` when it was not.
    pub coupled_to: Option<String>,
}

/// Refuses an output directory whose stamp folder is not a folder (before any frame is made,
/// rather than after the first).
pub fn check_folder(out: &Path) -> Result<()> {
    let folder = out.join(STAMP_FOLDER);
    if folder.exists() && !folder.is_dir() {
        anyhow::bail!(
            "{} is not a folder: it is where the frames' stamps go (what --resume checks them \
             by); remove it or give another --out",
            folder.display()
        );
    }
    Ok(())
}

impl FrameStamp {
    /// Where the stamp of the frame written to `output` lies.
    fn path(output: &Path) -> PathBuf {
        let folder = output.parent().unwrap_or(Path::new(".")).join(STAMP_FOLDER);
        let name = output.file_name().unwrap_or_default().to_string_lossy();
        folder.join(format!("{name}.json"))
    }

    /// The stamp of the frame written to `output`, where it has a readable one that names
    /// that file as it is now.
    pub fn read(output: &Path) -> Option<Self> {
        Self::stamped(output).ok()
    }

    /// [`FrameStamp::read`], or why there is none to go by.
    fn stamped(output: &Path) -> Result<Self, Remade> {
        let stamp: Self = std::fs::read(Self::path(output))
            .ok()
            .and_then(|bytes| serde_json::from_slice(&bytes).ok())
            .ok_or(Remade::NoStamp)?;
        match file_digest(output).is_some_and(|d| d == stamp.output) {
            true => Ok(stamp),
            false => Err(Remade::OutputChanged),
        }
    }

    /// The stamp of the frame written to `output`, where a run that makes it from `made_from`
    /// keeps it; otherwise why it makes the frame again.
    pub fn keeping(output: &Path, made_from: &MadeFrom) -> Result<Self, Remade> {
        let stamp = Self::stamped(output)?;
        // Field by field, every one of them: a field added to MadeFrom must be compared here.
        let MadeFrom {
            input,
            settings,
            coupled_to,
        } = &stamp.made_from;
        if *input != made_from.input {
            Err(Remade::InputChanged)
        } else if *settings != made_from.settings {
            Err(Remade::SettingsChanged)
        } else {
            match (coupled_to, &made_from.coupled_to) {
                (None, Some(_)) => Err(Remade::MadeUncoupled),
                (Some(_), None) => Err(Remade::PreviousGone),
                (earlier, now) if earlier != now => Err(Remade::CoupledToAnother),
                _ => Ok(stamp),
            }
        }
    }

    /// The stamp of the frame just written to `output`, made from `made_from` (a held-out
    /// measure that is not finite is left out: JSON cannot hold it).
    pub fn of(
        output: &Path,
        made_from: MadeFrom,
        held_out: Option<HeldOut>,
        backend: &str,
    ) -> Result<Self> {
        let output = file_digest(output)
            .with_context(|| format!("cannot read back {}", output.display()))?;
        let finite = |h: &HeldOut| [h.input, h.output, h.ratio].iter().all(|v| v.is_finite());
        Ok(Self {
            made_from,
            output,
            held_out: held_out.filter(finite),
            backend: backend.to_string(),
        })
    }

    /// Writes the stamp of the frame written to `output`, atomically.
    pub fn write(&self, output: &Path) -> Result<()> {
        let path = Self::path(output);
        let folder = path.parent().expect("a stamp lies in its folder");
        std::fs::create_dir_all(folder)
            .with_context(|| format!("cannot create {}", folder.display()))?;
        write_atomically(&path, &serde_json::to_vec_pretty(self)?)?;
        Ok(())
    }
}

/// Why a resumed run makes a frame again whose output is there.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Remade {
    /// No readable stamp beside the output.
    NoStamp,
    /// The output is not the file its stamp names.
    OutputChanged,
    /// The refined input frame or its user mask differs.
    InputChanged,
    /// The settings, the shot's input frames or the frame's framing differ.
    SettingsChanged,
    /// Made without frame t − 1's output, which is there now.
    MadeUncoupled,
    /// Coupled to frame t − 1's output, which is gone.
    PreviousGone,
    /// Coupled to another output of frame t − 1 than the one there now.
    CoupledToAnother,
    /// The output does not hold the refined frame's triangles.
    NotThisFrame,
}

impl Remade {
    /// Why, as the run says it.
    pub fn reason(self) -> &'static str {
        match self {
            Self::NoStamp => {
                "its output has no stamp of how it was made (an output from elsewhere, or a run \
                 stopped between the two)"
            }
            Self::OutputChanged => "its output changed after it was made (replaced or edited)",
            Self::InputChanged => "its input frame or its mask changed",
            Self::SettingsChanged => "the settings, the shot's input frames or its framing changed",
            Self::MadeUncoupled => {
                "it was made without the previous frame's output (temporal coherency), which is \
                 there now"
            }
            Self::PreviousGone => {
                "the previous frame's output, which it was coupled to, is not there any more"
            }
            Self::CoupledToAnother => {
                "the previous frame's output is not the one it was coupled to"
            }
            Self::NotThisFrame => "its output does not hold this frame's refined triangles",
        }
    }
}

/// FNV-1a (64 bits) over what it is fed, in order: a stable digest that tells whether inputs
/// changed (not a defence against forgery).
#[derive(Clone, Copy, Debug)]
pub struct Digest(u64);

impl Default for Digest {
    fn default() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
}

impl Digest {
    pub fn bytes(mut self, bytes: &[u8]) -> Self {
        for &b in bytes {
            self.0 = (self.0 ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
        self
    }

    /// A count, so that the values after it cannot be taken for part of what came before.
    pub fn count(self, n: usize) -> Self {
        self.bytes(&(n as u64).to_le_bytes())
    }

    /// The values' bits, after their count.
    pub fn floats(self, values: &[f32]) -> Self {
        values
            .iter()
            .fold(self.count(values.len()), |d, v| d.bytes(&v.to_le_bytes()))
    }

    /// The vectors' components' bits, after their count.
    pub fn vectors(self, values: &[glam::Vec3]) -> Self {
        values.iter().fold(self.count(values.len()), |d, v| {
            d.bytes(&v.x.to_le_bytes())
                .bytes(&v.y.to_le_bytes())
                .bytes(&v.z.to_le_bytes())
        })
    }

    pub fn hex(self) -> String {
        format!("{:016x}", self.0)
    }
}

/// The digest of a refined frame: its mesh ([`Digest::mesh`]) and the user mask.
pub fn input_digest(refined: &Refined) -> String {
    let digest = Digest::default().mesh(&refined.mesh);
    match &refined.mask {
        Some(mask) => digest.count(1).floats(mask),
        None => digest.count(0),
    }
    .hex()
}

impl Digest {
    /// `mesh`'s positions, triangles, colours, velocities and every attribute by name.
    pub fn mesh(self, mesh: &Mesh) -> Self {
        let corners: Vec<u8> = mesh
            .triangles
            .iter()
            .flatten()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let optional = |d: Self, values: Option<&Vec<glam::Vec3>>| match values {
            Some(values) => d.count(1).vectors(values),
            None => d.count(0),
        };
        let mut digest = self
            .vectors(&mesh.positions)
            .count(mesh.triangles.len())
            .bytes(&corners);
        digest = optional(digest, mesh.colors.as_ref());
        digest = optional(digest, mesh.velocities.as_ref());
        for (name, values) in &mesh.attributes {
            digest = digest
                .count(name.len())
                .bytes(name.as_bytes())
                .floats(values);
        }
        digest
    }
}

/// The digest of the file at `path`'s bytes, where it can be read.
pub fn file_digest(path: &Path) -> Option<String> {
    Some(Digest::default().bytes(&std::fs::read(path).ok()?).hex())
}

#[cfg(test)]
mod tests {
    use super::{Digest, FrameStamp, MadeFrom, Remade};

    fn made_from(input: &str, settings: &str, coupled_to: Option<&str>) -> MadeFrom {
        MadeFrom {
            input: input.into(),
            settings: settings.into(),
            coupled_to: coupled_to.map(String::from),
        }
    }

    /// A stamp keeps its frame only where the output is the file it names and everything it
    /// was made from is the same; otherwise it says why, the output's own state first.
    #[test]
    fn a_stamp_keeps_its_frame_or_says_why_not() {
        let dir = tempfile::tempdir().unwrap();
        let output = dir.path().join("f_1.obj");
        std::fs::write(&output, "v 0 0 0\n").unwrap();
        let keeping = |now: &MadeFrom| FrameStamp::keeping(&output, now).map(|_| ());
        let coupled = made_from("a", "s", Some("p"));
        assert_eq!(keeping(&coupled), Err(Remade::NoStamp));
        let stamp = FrameStamp::of(&output, coupled.clone(), None, "CPU").unwrap();
        stamp.write(&output).unwrap();
        assert_eq!(keeping(&coupled), Ok(()));
        let cases = [
            (made_from("b", "t", None), Remade::InputChanged),
            (made_from("a", "t", None), Remade::SettingsChanged),
            (made_from("a", "s", None), Remade::PreviousGone),
            (made_from("a", "s", Some("q")), Remade::CoupledToAnother),
        ];
        for (now, why) in cases {
            assert_eq!(keeping(&now), Err(why), "{now:?}");
        }
        let uncoupled = made_from("a", "s", None);
        FrameStamp::of(&output, uncoupled.clone(), None, "CPU")
            .unwrap()
            .write(&output)
            .unwrap();
        assert_eq!(keeping(&uncoupled), Ok(()));
        assert_eq!(keeping(&coupled), Err(Remade::MadeUncoupled));
        std::fs::write(&output, "v 0 0 1\n").unwrap();
        assert_eq!(keeping(&uncoupled), Err(Remade::OutputChanged));
        std::fs::write(FrameStamp::path(&output), "{").unwrap();
        assert_eq!(keeping(&uncoupled), Err(Remade::NoStamp));
    }

    /// The digest is FNV-1a's: its published value for "a", and a change of one bit or of where
    /// a run of values ends changes it.
    #[test]
    fn the_digest_is_fnv1a_and_sees_every_change() {
        assert_eq!(Digest::default().bytes(b"a").hex(), "af63dc4c8601ec8c");
        let base = Digest::default().floats(&[1.0, 2.0]).floats(&[3.0]).hex();
        assert_ne!(
            base,
            Digest::default().floats(&[1.0]).floats(&[2.0, 3.0]).hex()
        );
        assert_ne!(
            base,
            Digest::default()
                .floats(&[1.0, f32::from_bits(2f32.to_bits() ^ 1)])
                .floats(&[3.0])
                .hex()
        );
    }
}
