//! Where a frame's time goes, for screenshot mode's printout: in-process timers around the
//! parts of a frame the GUI itself runs (panel layout, scene building), and the CPU time of
//! every thread of the process by role (UI thread, the rasteriser threads of a software
//! Vulkan driver such as lavapipe, the simulation worker), read from
//! `/proc/self/task/*/schedstat` (nanoseconds on the CPU) on Linux.
//!
//! CPU time per frame moves much less with the machine's load than wall-clock frame time,
//! so it is the figure to compare between builds on a shared machine. [`FrameStats`] keeps
//! the frame intervals themselves (smoothed, mean and percentiles) for the HUD.

use std::collections::BTreeMap;
use std::time::Instant;

/// CPU time of this process's threads, ns, summed by role.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ThreadTimes {
    /// Role → nanoseconds on the CPU.
    pub by_role: BTreeMap<&'static str, u64>,
}

/// The role of a thread from its name (`comm`) and whether it is the main thread.
fn role(comm: &str, main: bool) -> &'static str {
    if main {
        "ui"
    } else if comm.starts_with("llvmpipe") || comm.starts_with("lp:") {
        "raster"
    } else if comm.starts_with("squat-sim") {
        "sim"
    } else {
        "other"
    }
}

impl ThreadTimes {
    /// The threads' CPU times now; empty where `/proc` cannot be read (not Linux).
    pub fn now() -> Self {
        Self::now_of(|_| true)
    }

    /// The CPU times now of the threads whose name `keep` accepts.
    fn now_of(keep: impl Fn(&str) -> bool) -> Self {
        let mut out = Self::default();
        let pid = std::process::id();
        let Ok(dir) = std::fs::read_dir("/proc/self/task") else {
            return out;
        };
        for entry in dir.flatten() {
            let path = entry.path();
            let tid: Option<u32> = entry.file_name().to_str().and_then(|s| s.parse().ok());
            let comm = std::fs::read_to_string(path.join("comm")).unwrap_or_default();
            if !keep(comm.trim()) {
                continue;
            }
            let ns = std::fs::read_to_string(path.join("schedstat"))
                .ok()
                .and_then(|s| s.split_whitespace().next()?.parse::<u64>().ok());
            if let Some(ns) = ns {
                *out.by_role
                    .entry(role(comm.trim(), tid == Some(pid)))
                    .or_default() += ns;
            }
        }
        out
    }

    /// CPU time spent since `earlier`, ns by role (threads that ended in between are lost,
    /// so a role never goes negative).
    pub fn since(&self, earlier: &Self) -> Self {
        let by_role = self
            .by_role
            .iter()
            .map(|(k, v)| (*k, v.saturating_sub(*earlier.by_role.get(k).unwrap_or(&0))))
            .collect();
        Self { by_role }
    }
}

/// Accumulated in-process timers over the counted frames.
#[derive(Clone, Debug, Default)]
pub struct FrameProfile {
    /// Thread times when counting started.
    start: Option<(ThreadTimes, Instant, u64)>,
    /// Frames counted.
    frames: u64,
    /// Sum of the UI layout (the whole `ui` call, scene building included), ms.
    layout_ms: f64,
    /// Sum of scene building (recorded frame → `Scene`), ms.
    scene_ms: f64,
}

impl FrameProfile {
    /// Start counting at frame `frame` (call once, after the warm-up).
    pub fn start(&mut self, frame: u64) {
        if self.start.is_none() {
            self.start = Some((ThreadTimes::now(), Instant::now(), frame));
        }
    }

    /// Add one frame's timers, ms.
    pub fn add(&mut self, layout_ms: f64, scene_ms: f64) {
        if self.start.is_some() {
            self.frames += 1;
            self.layout_ms += layout_ms;
            self.scene_ms += scene_ms;
        }
    }

    /// One line: per frame, the layout and scene-building time and each role's CPU time,
    /// from the start of counting to `frame`.
    pub fn report(&self, frame: u64) -> Option<String> {
        let (t0, _, f0) = self.start.as_ref()?;
        let frames = frame.saturating_sub(*f0).max(1) as f64;
        let per = |ns: u64| ns as f64 * 1e-6 / frames;
        let cpu = ThreadTimes::now().since(t0);
        let n = self.frames.max(1) as f64;
        let mut s = format!(
            "per frame: layout {:.1} ms (scene {:.2} ms)",
            self.layout_ms / n,
            self.scene_ms / n,
        );
        if !cpu.by_role.is_empty() {
            let total: u64 = cpu.by_role.values().sum();
            s.push_str(&format!("; CPU {:.1} ms =", per(total)));
            for (k, v) in &cpu.by_role {
                s.push_str(&format!(" {k} {:.1}", per(*v)));
            }
        }
        Some(s)
    }
}

/// User and system CPU time of the calling thread, ms (`getrusage(RUSAGE_THREAD)`, µs
/// resolution); `None` where unavailable (not Linux).
fn thread_cpu_ms() -> Option<(f64, f64)> {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: `getrusage` writes the struct it is given and nothing else.
        let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
        let rc = unsafe { libc::getrusage(libc::RUSAGE_THREAD, &mut ru) };
        if rc != 0 {
            return None;
        }
        let ms = |t: libc::timeval| t.tv_sec as f64 * 1e3 + t.tv_usec as f64 * 1e-3;
        Some((ms(ru.ru_utime), ms(ru.ru_stime)))
    }
    #[cfg(not(target_os = "linux"))]
    {
        None
    }
}

/// One frame of a [`FrameLog`]: readings taken when the frame starts.
#[derive(Clone, Debug)]
struct FrameMark {
    frame: u64,
    at: Instant,
    threads: ThreadTimes,
    ui: Option<(f64, f64)>,
    layout_ms: f64,
    render_scale: f32,
    sim_time_s: f64,
}

/// Screenshot mode's per-frame log (`squat gui --frame-log FILE.csv`): for every frame,
/// its interval and where the CPU time went in it, by thread role, with the UI thread's
/// time split into user and system (kernel) time. A slow frame can then be put down to
/// the rasteriser, the UI thread's own work, the kernel (e.g. the copy of each presented
/// frame to the X server) or the simulation worker. Its length is bounded by the frames of
/// the run ([`squat_core::limits::FRAMES`] plus the screenshot's patience).
#[derive(Clone, Debug, Default)]
pub struct FrameLog {
    marks: Vec<FrameMark>,
}

/// Header of [`FrameLog::write_csv`]'s table.
pub const FRAME_LOG_HEADER: &str = "frame,start_ms,interval_ms,layout_ms,ui_cpu_ms,ui_user_ms,ui_sys_ms,raster_cpu_ms,sim_cpu_ms,other_cpu_ms,render_scale,sim_time_s";

impl FrameLog {
    /// Mark the start of frame `frame` (the readings cost a few hundred µs: only when logging).
    pub fn start_frame(&mut self, frame: u64, render_scale: f32, sim_time_s: f64) {
        self.marks.push(FrameMark {
            frame,
            at: Instant::now(),
            threads: ThreadTimes::now(),
            ui: thread_cpu_ms(),
            layout_ms: f64::NAN,
            render_scale,
            sim_time_s,
        });
    }

    /// The layout time of the frame marked last, ms.
    pub fn end_frame(&mut self, layout_ms: f64) {
        if let Some(m) = self.marks.last_mut() {
            m.layout_ms = layout_ms;
        }
    }

    /// Frames marked so far.
    pub fn len(&self) -> usize {
        self.marks.len()
    }

    /// Whether no frame is marked.
    pub fn is_empty(&self) -> bool {
        self.marks.is_empty()
    }

    /// The table: one row per frame that has a next one (its interval runs to the next
    /// frame's start); times in ms, empty cells where a reading is unavailable.
    pub fn write_csv(&self, w: &mut dyn std::io::Write) -> std::io::Result<()> {
        writeln!(w, "{FRAME_LOG_HEADER}")?;
        let Some(first) = self.marks.first() else {
            return Ok(());
        };
        for pair in self.marks.windows(2) {
            let (a, b) = (&pair[0], &pair[1]);
            let cpu = b.threads.since(&a.threads);
            let role = |k: &str| {
                if cpu.by_role.is_empty() {
                    String::new()
                } else {
                    format!("{:.3}", *cpu.by_role.get(k).unwrap_or(&0) as f64 * 1e-6)
                }
            };
            let (user, sys) = match (a.ui, b.ui) {
                (Some(x), Some(y)) => (format!("{:.3}", y.0 - x.0), format!("{:.3}", y.1 - x.1)),
                _ => (String::new(), String::new()),
            };
            writeln!(
                w,
                "{},{:.3},{:.3},{:.3},{},{user},{sys},{},{},{},{:.2},{:.4}",
                a.frame,
                (a.at - first.at).as_secs_f64() * 1e3,
                (b.at - a.at).as_secs_f64() * 1e3,
                a.layout_ms,
                role("ui"),
                role("raster"),
                role("sim"),
                role("other"),
                a.render_scale,
                a.sim_time_s,
            )?;
        }
        Ok(())
    }
}

/// Frame intervals left out of [`FrameStats::mean_ms`]: start-up (shader compilation,
/// first uploads) makes the first frames slow.
pub const WARMUP_FRAMES: u64 = 5;

/// Frame timing, for the HUD and the benchmark printout (constant memory however long it runs).
#[derive(Clone, Debug, Default)]
pub struct FrameStats {
    last: Option<Instant>,
    /// Smoothed frame time, ms.
    pub frame_ms: f64,
    /// Frames drawn.
    pub frames: u64,
    sum_ms: f64,
    counted: u64,
    max_ms: f64,
    /// Counts of the counted frame intervals by 0.1 ms bin (the last bin holds all longer
    /// ones): percentiles in constant memory.
    histogram: Vec<u32>,
}

/// Bins of [`FrameStats`]' histogram: 0.1 ms each, up to 1 s.
const HISTOGRAM_BINS: usize = 10_000;

impl FrameStats {
    /// Record the start of a frame; returns the real time since the previous frame, s
    /// (0 for the first).
    pub fn tick(&mut self, now: Instant) -> f64 {
        self.frames += 1;
        let dt = self.last.map_or(0.0, |l| (now - l).as_secs_f64());
        self.last = Some(now);
        if self.frames > 1 {
            let ms = dt * 1e3;
            // Interval k ends frame k + 1; the first WARMUP_FRAMES intervals are skipped.
            if self.frames > WARMUP_FRAMES + 1 {
                self.sum_ms += ms;
                self.counted += 1;
                self.max_ms = self.max_ms.max(ms);
                if self.histogram.is_empty() {
                    self.histogram = vec![0; HISTOGRAM_BINS];
                }
                let bin = ((ms * 10.0) as usize).min(HISTOGRAM_BINS - 1);
                self.histogram[bin] += 1;
            }
            self.frame_ms = if self.frame_ms == 0.0 {
                ms
            } else {
                self.frame_ms * 0.9 + ms * 0.1
            };
        }
        dt
    }

    /// Frames per second from the smoothed frame time.
    pub fn fps(&self) -> f64 {
        if self.frame_ms > 0.0 {
            1e3 / self.frame_ms
        } else {
            0.0
        }
    }

    /// Mean frame interval after the first [`WARMUP_FRAMES`] intervals, ms.
    pub fn mean_ms(&self) -> Option<f64> {
        (self.counted > 0).then(|| self.sum_ms / self.counted as f64)
    }

    /// Longest frame interval after the warm-up, ms.
    pub fn max_ms(&self) -> Option<f64> {
        (self.counted > 0).then_some(self.max_ms)
    }

    /// Frame interval not exceeded by a fraction `q` of the intervals after the warm-up
    /// (nearest 0.1 ms bin, upper edge; capped by the longest), ms.
    pub fn quantile_ms(&self, q: f64) -> Option<f64> {
        if self.counted == 0 {
            return None;
        }
        let want = ((q.clamp(0.0, 1.0) * self.counted as f64).ceil() as u64).max(1);
        let mut seen = 0u64;
        for (i, n) in self.histogram.iter().enumerate() {
            seen += u64::from(*n);
            if seen >= want {
                return Some(((i + 1) as f64 * 0.1).min(self.max_ms));
            }
        }
        Some(self.max_ms)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn frame_stats_skip_warmup_and_average() {
        let mut f = FrameStats::default();
        let t0 = Instant::now();
        assert_eq!(f.tick(t0), 0.0);
        // Five slow warm-up intervals, then ten of 20 ms.
        let mut t = t0;
        for _ in 0..WARMUP_FRAMES {
            t += Duration::from_millis(500);
            f.tick(t);
        }
        assert_eq!(f.mean_ms(), None);
        for _ in 0..10 {
            t += Duration::from_millis(20);
            f.tick(t);
        }
        assert!((f.mean_ms().unwrap() - 20.0).abs() < 1e-9);
        assert_eq!(f.frames, 16);
        // One slow frame in 100: the max sees it, p99 of 100 intervals does not.
        for k in 0..90 {
            t += Duration::from_millis(if k == 40 { 70 } else { 20 });
            f.tick(t);
        }
        assert!((f.max_ms().unwrap() - 70.0).abs() < 1e-6);
        assert!((f.quantile_ms(0.99).unwrap() - 20.0).abs() < 0.11);
        assert!((f.quantile_ms(1.0).unwrap() - 70.0).abs() < 1e-6);
        assert!(f.fps() > 1.0);
    }

    #[test]
    fn roles_follow_thread_names() {
        assert_eq!(role("whatever", true), "ui");
        assert_eq!(role("llvmpipe-1", false), "raster");
        assert_eq!(role("squat-sim", false), "sim");
        assert_eq!(role("tokio", false), "other");
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn a_busy_thread_is_counted_under_its_role() {
        // Only this test's thread is read: other tests of this binary run their own sim
        // workers at the same time, and those that end in between would be lost.
        let ours = |comm: &str| comm == "squat-sim-test";
        let a = ThreadTimes::now_of(ours);
        // A thread named like the sim worker spins for 60 ms of wall time, then blocks
        // (its CPU time is brought up to date when it leaves the CPU) until we have read it.
        let (done_tx, done_rx) = std::sync::mpsc::channel::<()>();
        let (go_tx, go_rx) = std::sync::mpsc::channel::<()>();
        let worker = std::thread::Builder::new()
            .name("squat-sim-test".into())
            .spawn(move || {
                let t0 = Instant::now();
                let mut x = 0u64;
                while t0.elapsed().as_millis() < 60 {
                    x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
                }
                done_tx.send(()).unwrap();
                go_rx.recv().ok();
            })
            .unwrap();
        done_rx.recv().unwrap();
        std::thread::sleep(std::time::Duration::from_millis(5));
        let d = ThreadTimes::now_of(ours).since(&a);
        go_tx.send(()).unwrap();
        worker.join().unwrap();
        let sim_ms = *d.by_role.get("sim").unwrap_or(&0) as f64 * 1e-6;
        // On the CPU for up to its 60 ms (a loaded machine takes much of it away: at a
        // load of 12 on 2 cores it got 8 ms), and never more than the wall time allows.
        assert!((0.5..70.0).contains(&sim_ms), "{d:?}");
    }

    #[test]
    fn the_frame_log_has_one_row_per_finished_frame() {
        let mut log = FrameLog::default();
        let mut out = Vec::new();
        log.write_csv(&mut out).unwrap();
        assert_eq!(String::from_utf8(out).unwrap().trim(), FRAME_LOG_HEADER);
        for k in 0..3u64 {
            log.start_frame(k, 0.8, k as f64 / 60.0);
            // Some work on this thread, so its CPU time moves.
            let t0 = Instant::now();
            let mut x = 1u64;
            while t0.elapsed().as_millis() < 3 {
                x = std::hint::black_box(x.wrapping_mul(3).wrapping_add(7));
            }
            log.end_frame(1.5);
        }
        let mut out = Vec::new();
        log.write_csv(&mut out).unwrap();
        let text = String::from_utf8(out).unwrap();
        let rows: Vec<Vec<&str>> = text
            .lines()
            .skip(1)
            .map(|l| l.split(',').collect())
            .collect();
        assert_eq!(rows.len(), 2, "{text}");
        let cols = FRAME_LOG_HEADER.split(',').count();
        for (k, r) in rows.iter().enumerate() {
            assert_eq!(r.len(), cols, "{text}");
            assert_eq!(r[0], k.to_string());
            let interval: f64 = r[2].parse().unwrap();
            // At least the 3 ms of work; a loaded machine may stretch it, not shrink it.
            assert!((3.0..1000.0).contains(&interval), "{text}");
            assert_eq!(r[3], "1.500");
            assert_eq!(r[10], "0.80");
            #[cfg(target_os = "linux")]
            {
                let user: f64 = r[5].parse().unwrap();
                let sys: f64 = r[6].parse().unwrap();
                assert!(
                    user >= 0.0 && sys >= 0.0 && user + sys <= interval + 5.0,
                    "{text}"
                );
            }
        }
    }
}
