//! Checks on finished outputs before they are moved into place. (Staging the outputs
//! themselves — temporaries, renames, cleanup on errors and signals — is
//! [`squat_core::util::Staging`].)

use std::io::Read;
use std::path::Path;

use anyhow::{Context, Result, bail};

/// Check that `path` is a whole MP4 file, as ffmpeg writes it: a sequence of top-level
/// boxes that starts with `ftyp`, holds a `moov` (the index) and a non-empty `mdat` (the
/// frames), and whose sizes add up to the file's length. An encoder that exits 0 but wrote
/// nothing, or a truncated file, fails here, so the old output is kept.
pub fn check_mp4(path: &Path) -> Result<()> {
    let mut file =
        std::fs::File::open(path).with_context(|| format!("cannot read {}", path.display()))?;
    let len = file.metadata()?.len();
    if len == 0 {
        bail!("the encoder wrote an empty file (exit status 0): no MP4 written");
    }
    let mut pos = 0u64;
    let (mut moov, mut mdat, mut first) = (false, false, true);
    while pos < len {
        let mut head = [0u8; 8];
        file.read_exact(&mut head)
            .with_context(|| format!("the MP4 is truncated: a box header at byte {pos}"))?;
        let mut size = u64::from(u32::from_be_bytes([head[0], head[1], head[2], head[3]]));
        let kind = [head[4], head[5], head[6], head[7]];
        let mut header = 8;
        if size == 1 {
            let mut large = [0u8; 8];
            file.read_exact(&mut large)
                .with_context(|| format!("the MP4 is truncated at byte {pos}"))?;
            size = u64::from_be_bytes(large);
            header = 16;
        } else if size == 0 {
            size = len - pos;
        }
        if size < header || pos + size > len {
            bail!(
                "the MP4 is truncated or damaged: box `{}` at byte {pos} claims {size} bytes of a {len}-byte file",
                String::from_utf8_lossy(&kind)
            );
        }
        if first && &kind != b"ftyp" {
            bail!(
                "not an MP4 file: it starts with `{}`",
                String::from_utf8_lossy(&kind)
            );
        }
        first = false;
        moov |= &kind == b"moov";
        mdat |= &kind == b"mdat" && size > header;
        pos += size;
        std::io::copy(&mut (&mut file).take(size - header), &mut std::io::sink())?;
    }
    if !moov || !mdat {
        bail!(
            "the MP4 is incomplete: {} (the encoder exited 0)",
            if moov {
                "no frames (mdat)"
            } else {
                "no index (moov)"
            }
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mp4_box(kind: &[u8; 4], payload: usize) -> Vec<u8> {
        let mut b = ((8 + payload) as u32).to_be_bytes().to_vec();
        b.extend_from_slice(kind);
        b.resize(8 + payload, 7);
        b
    }

    #[test]
    fn whole_mp4_passes_and_empty_truncated_or_partial_ones_fail() {
        let dir = std::env::temp_dir().join(format!("squat-mp4-check-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("a.mp4");
        let whole = [
            mp4_box(b"ftyp", 24),
            mp4_box(b"moov", 100),
            mp4_box(b"mdat", 500),
        ]
        .concat();
        std::fs::write(&p, &whole).unwrap();
        check_mp4(&p).unwrap();
        for (bytes, says) in [
            (Vec::new(), "empty"),
            (whole[..whole.len() - 10].to_vec(), "truncated"),
            (whole[..whole.len() - 500].to_vec(), "truncated"),
            (whole[..whole.len() - 508].to_vec(), "mdat"),
            (
                [mp4_box(b"ftyp", 24), mp4_box(b"mdat", 50)].concat(),
                "moov",
            ),
            (
                [mp4_box(b"ftyp", 24), mp4_box(b"moov", 50)].concat(),
                "mdat",
            ),
            (mp4_box(b"moov", 24), "starts with"),
        ] {
            std::fs::write(&p, &bytes).unwrap();
            let e = format!("{:#}", check_mp4(&p).unwrap_err());
            assert!(e.contains(says), "{says}: {e}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
