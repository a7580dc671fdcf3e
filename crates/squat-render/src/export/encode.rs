//! Frame encoders running on their own thread: GIF (gif crate, frames quantised in
//! parallel with rayon), MP4 (raw RGBA piped into `ffmpeg` / libx264) and numbered PNGs.
//!
//! The render loop hands frames to [`Encoder::push`] through a bounded channel, so
//! rendering the next frames overlaps encoding the previous ones. [`Encoder::finish`]
//! returns the time the encoder spent working (not waiting), for the timing report.

use std::fs::File;
use std::io::{BufWriter, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow, bail};
use image::RgbaImage;
use rayon::prelude::*;

/// Frames quantised / compressed together in one parallel batch (fewer for large frames).
const BATCH: usize = 8;
/// Bytes of frames a batch may hold; with the queue, at most twice this waits for the
/// encoder (so an 8192 × 8192 animation holds 2 frames of 256 MiB, not 24).
const BATCH_BYTES: usize = 256 << 20;

/// Frames per batch for frames of `size`: [`BATCH`], fewer when they would pass
/// [`BATCH_BYTES`], at least 1.
fn batch_len(size: [u32; 2]) -> usize {
    let frame = size[0] as usize * size[1] as usize * 4;
    (BATCH_BYTES / frame.max(1)).clamp(1, BATCH)
}
/// NeuQuant sampling factor of the GIF palette training (1 best … 30 fastest).
const GIF_SPEED: i32 = 10;

/// Animation container.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AnimFormat {
    /// Animated GIF, looping.
    Gif,
    /// H.264 in MP4 via ffmpeg.
    Mp4,
    /// A directory of `frame_00000.png`, ….
    PngDir,
}

/// A running encoder thread.
pub struct Encoder {
    tx: Option<SyncSender<RgbaImage>>,
    join: Option<JoinHandle<Result<Duration>>>,
    abort: Arc<AtomicBool>,
}

/// Locate an executable on `PATH`.
pub fn find_on_path(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|d| d.join(name))
        .find(|p| p.is_file())
}

impl Encoder {
    /// Start encoding `format` into `path` (a file, or a directory for PNG frames).
    pub fn spawn(format: AnimFormat, path: &Path, size: [u32; 2], fps: f64) -> Result<Self> {
        let batch = batch_len(size);
        let (tx, rx) = sync_channel::<RgbaImage>(2 * batch);
        let abort = Arc::new(AtomicBool::new(false));
        let path = path.to_path_buf();
        let ab = abort.clone();
        let join = match format {
            AnimFormat::Gif => {
                let file = File::create(&path)
                    .with_context(|| format!("cannot create {}", path.display()))?;
                std::thread::spawn(move || encode_gif(rx, BufWriter::new(file), size, fps, &ab))
            }
            AnimFormat::PngDir => std::thread::spawn(move || encode_png_dir(rx, &path, batch, &ab)),
            AnimFormat::Mp4 => {
                let child = spawn_ffmpeg(&path, size, fps)?;
                std::thread::spawn(move || encode_mp4(rx, child, size, &ab))
            }
        };
        Ok(Self {
            tx: Some(tx),
            join: Some(join),
            abort,
        })
    }

    /// Queue one frame (blocks while the encoder is a few batches behind).
    pub fn push(&mut self, frame: RgbaImage) -> Result<()> {
        let tx = self.tx.as_ref().expect("encoder already finished");
        if tx.send(frame).is_err() {
            // The thread stopped early: report its error.
            return Err(self
                .join_thread()
                .err()
                .unwrap_or_else(|| anyhow!("encoder stopped unexpectedly")));
        }
        Ok(())
    }

    /// Flush and close the output; returns the encoder's busy time.
    pub fn finish(mut self) -> Result<Duration> {
        self.tx = None;
        self.join_thread()
    }

    fn join_thread(&mut self) -> Result<Duration> {
        self.tx = None;
        match self.join.take() {
            Some(j) => j.join().map_err(|_| anyhow!("encoder thread panicked"))?,
            None => bail!("encoder already finished"),
        }
    }
}

impl Drop for Encoder {
    fn drop(&mut self) {
        if self.join.is_some() {
            self.abort.store(true, Ordering::SeqCst);
            let _ = self.join_thread();
        }
    }
}

/// Receive up to `n` frames; empty when the channel is closed.
fn next_batch(rx: &Receiver<RgbaImage>, n: usize) -> Vec<RgbaImage> {
    let mut batch = Vec::with_capacity(n);
    while batch.len() < n {
        match rx.recv() {
            Ok(f) => batch.push(f),
            Err(_) => break,
        }
    }
    batch
}

fn encode_gif(
    rx: Receiver<RgbaImage>,
    out: BufWriter<File>,
    size: [u32; 2],
    fps: f64,
    abort: &AtomicBool,
) -> Result<Duration> {
    let (w, h) = (
        u16::try_from(size[0]).context("GIF width must be at most 65535")?,
        u16::try_from(size[1]).context("GIF height must be at most 65535")?,
    );
    let mut enc = gif::Encoder::new(out, w, h, &[]).context("cannot start the GIF")?;
    enc.set_repeat(gif::Repeat::Infinite)?;
    let mut busy = Duration::ZERO;
    let mut index = 0u64;
    let mut previous: Option<RgbaImage> = None;
    // GIF delays are in 1/100 s: spread the rounding so the average rate is exact.
    let cs = |i: u64| (i as f64 * 100.0 / fps).round() as u64;
    loop {
        let batch = next_batch(&rx, batch_len(size));
        if batch.is_empty() || abort.load(Ordering::SeqCst) {
            break;
        }
        let t0 = Instant::now();
        let frames = quantize_batch(&batch, previous.as_ref(), w, h);
        for mut f in frames {
            f.delay = (cs(index + 1) - cs(index)).clamp(1, u16::MAX as u64) as u16;
            enc.write_lzw_pre_encoded_frame(&f)
                .context("writing a GIF frame")?;
            index += 1;
        }
        previous = batch.into_iter().last();
        busy += t0.elapsed();
    }
    let t0 = Instant::now();
    let mut out = enc.into_inner().context("finishing the GIF")?;
    out.flush().context("writing the GIF")?;
    out.get_ref().sync_all().context("writing the GIF")?;
    Ok(busy + t0.elapsed())
}

/// Palette index meaning "unchanged since the previous frame".
const GIF_TRANSPARENT: u8 = 255;

/// Quantise a batch of frames with one palette trained on all of them (so colours do not
/// flicker within a batch), map pixels through a 16-bit (r5 g6 b5) lookup table, mark
/// pixels equal to the previous source frame as transparent (the GIF keeps what was
/// there), and LZW-compress each frame — all in parallel. Deterministic.
fn quantize_batch(
    batch: &[RgbaImage],
    previous: Option<&RgbaImage>,
    w: u16,
    h: u16,
) -> Vec<gif::Frame<'static>> {
    let n_px = w as usize * h as usize;
    // Training sample: about 120k pixels spread evenly over the batch.
    let stride = (n_px * batch.len() / 120_000).max(1);
    let mut sample = Vec::with_capacity(n_px * batch.len() / stride * 4 + 4);
    for img in batch {
        for px in img.as_raw().chunks_exact(4).step_by(stride) {
            sample.extend_from_slice(px);
        }
    }
    let nq = color_quant::NeuQuant::new(GIF_SPEED, 255, &sample);
    let mut palette = nq.color_map_rgb();
    palette.resize(256 * 3, 0);
    // Look up only the colours that occur: a batch holds a few thousand of the 65536.
    let key = |p: &[u8]| {
        ((p[0] as usize >> 3) << 11) | ((p[1] as usize >> 2) << 5) | (p[2] as usize >> 3)
    };
    let mut used = vec![false; 65536];
    for img in batch {
        for p in img.as_raw().chunks_exact(4) {
            used[key(p)] = true;
        }
    }
    let keys: Vec<u32> = (0..65536u32).filter(|&k| used[k as usize]).collect();
    let values: Vec<u8> = keys
        .par_iter()
        .with_min_len(256)
        .map(|&k| {
            let r = ((k >> 11) & 31) as u8;
            let g = ((k >> 5) & 63) as u8;
            let b = (k & 31) as u8;
            let px = [
                (r << 3) | (r >> 2),
                (g << 2) | (g >> 4),
                (b << 3) | (b >> 2),
                255,
            ];
            nq.index_of(&px) as u8
        })
        .collect();
    let mut lut = vec![0u8; 65536];
    for (k, v) in keys.iter().zip(values) {
        lut[*k as usize] = v;
    }
    batch
        .par_iter()
        .enumerate()
        .map(|(i, img)| {
            let prev = if i == 0 {
                previous
            } else {
                Some(&batch[i - 1])
            };
            let cur = img.as_raw();
            let mut indices = Vec::with_capacity(n_px);
            match prev {
                Some(prev) => {
                    for (p, q) in cur.chunks_exact(4).zip(prev.as_raw().chunks_exact(4)) {
                        indices.push(if p == q { GIF_TRANSPARENT } else { lut[key(p)] });
                    }
                }
                None => indices.extend(cur.chunks_exact(4).map(|p| lut[key(p)])),
            }
            let transparent = prev.map(|_| GIF_TRANSPARENT);
            let mut f =
                gif::Frame::from_palette_pixels(w, h, indices, palette.clone(), transparent);
            f.dispose = gif::DisposalMethod::Keep;
            f.make_lzw_pre_encoded();
            f
        })
        .collect()
}

fn encode_png_dir(
    rx: Receiver<RgbaImage>,
    dir: &Path,
    batch_frames: usize,
    abort: &AtomicBool,
) -> Result<Duration> {
    let mut busy = Duration::ZERO;
    let mut index = 0usize;
    loop {
        let batch = next_batch(&rx, batch_frames);
        if batch.is_empty() || abort.load(Ordering::SeqCst) {
            break;
        }
        let t0 = Instant::now();
        let start = index;
        batch
            .par_iter()
            .enumerate()
            .try_for_each(|(k, img)| -> Result<()> {
                let p = dir.join(format!("frame_{:05}.png", start + k));
                save_png(img, &p)
            })?;
        index += batch.len();
        busy += t0.elapsed();
    }
    Ok(busy)
}

/// Write `img` as PNG to `path`.
pub fn save_png(img: &RgbaImage, path: &Path) -> Result<()> {
    let file = File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut w = BufWriter::new(file);
    img.write_to(&mut w, image::ImageFormat::Png)
        .with_context(|| format!("encoding {}", path.display()))?;
    w.flush()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

fn spawn_ffmpeg(path: &Path, size: [u32; 2], fps: f64) -> Result<Child> {
    let ffmpeg = find_on_path("ffmpeg").ok_or_else(|| {
        anyhow!(
            "MP4 export needs `ffmpeg` on PATH, and none was found; install it \
             (e.g. `apt-get install ffmpeg`) or export a .gif or a directory of PNG frames instead"
        )
    })?;
    let child = Command::new(ffmpeg)
        .args(["-hide_banner", "-loglevel", "error", "-nostdin", "-y"])
        .args(["-f", "rawvideo", "-pix_fmt", "rgba"])
        .args(["-s", &format!("{}x{}", size[0], size[1])])
        .args(["-r", &format!("{fps}")])
        .args(["-i", "pipe:0"])
        // yuv420p needs even dimensions.
        .args(["-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2"])
        .args([
            "-c:v", "libx264", "-preset", "veryfast", "-crf", "20", "-pix_fmt", "yuv420p",
        ])
        .args([
            "-threads",
            "2",
            "-map_metadata",
            "-1",
            "-fflags",
            "+bitexact",
            "-flags",
            "+bitexact",
        ])
        .args(["-movflags", "+faststart", "-f", "mp4"])
        .arg(path)
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .context("cannot start ffmpeg")?;
    Ok(child)
}

fn encode_mp4(
    rx: Receiver<RgbaImage>,
    mut child: Child,
    size: [u32; 2],
    abort: &AtomicBool,
) -> Result<Duration> {
    let mut stdin = child.stdin.take().expect("piped stdin");
    let mut busy = Duration::ZERO;
    let mut write_error = None;
    for img in rx.iter() {
        if abort.load(Ordering::SeqCst) {
            break;
        }
        debug_assert_eq!(img.dimensions(), (size[0], size[1]));
        let t0 = Instant::now();
        if let Err(e) = stdin.write_all(img.as_raw()) {
            write_error = Some(e);
            break;
        }
        busy += t0.elapsed();
    }
    drop(stdin);
    if abort.load(Ordering::SeqCst) {
        let _ = child.kill();
        let _ = child.wait();
        bail!("aborted");
    }
    let t0 = Instant::now();
    let mut stderr = String::new();
    if let Some(mut s) = child.stderr.take() {
        let _ = s.read_to_string(&mut stderr);
    }
    let status = child.wait().context("waiting for ffmpeg")?;
    busy += t0.elapsed();
    if !status.success() || write_error.is_some() {
        bail!(
            "ffmpeg failed ({status}){}: {}",
            write_error
                .map(|e| format!(", pipe: {e}"))
                .unwrap_or_default(),
            stderr.trim()
        );
    }
    Ok(busy)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn large_frames_are_batched_fewer_at_a_time() {
        assert_eq!(batch_len([1280, 720]), BATCH);
        assert_eq!(batch_len([8192, 8192]), 1);
        assert_eq!(batch_len([4096, 4096]), 4);
        for size in [[1, 1], [4096, 4096], [8192, 8192]] {
            let frame = size[0] as usize * size[1] as usize * 4;
            assert!(batch_len(size) * frame <= BATCH_BYTES.max(frame));
        }
    }
}
