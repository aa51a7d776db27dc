//! `springride run` (the real binary) under faults: SIGTERM at several moments of its start-up
//! (a clean stop every time: exit 0, every file finalised), and a disk writer that stops
//! answering — the recorder's thread itself stopped with ptrace, the rest of the daemon
//! running — so that its queue overflows: the drop is counted (`ctl status`, the summary, a
//! `queue_drop` diagnostic in the file, the sequence gap), reported (the log) and `run` exits
//! non-zero.

use std::path::{Path, PathBuf};
use std::process::{Child, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use crate::common::springride;

fn mcap_files(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|d| d.map(|e| e.unwrap().path()).collect())
        .unwrap_or_default();
    v.retain(|p| p.extension().is_some_and(|x| x == "mcap"));
    v.sort();
    v
}

/// Wait for `child` to exit, at most `limit` (then it is killed and the test fails).
fn wait_for(child: &mut Child, limit: Duration, what: &str) -> ExitStatus {
    let t0 = Instant::now();
    loop {
        if let Some(st) = child.try_wait().unwrap() {
            return st;
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{what}: still running after {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// A hex signal mask of /proc/PID/status (`SigBlk`, `SigCgt`), for the main thread.
fn signal_mask(pid: u32, field: &str) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with(field))?;
    u64::from_str_radix(line.split_whitespace().nth(1)?, 16).ok()
}

/// The process runs springride's own code: SIGTERM is held (blocked in `main`'s first line)
/// or caught (the daemon's handler). Before that, between `exec` and `main`, the kernel's
/// default action applies to any program.
fn in_main(pid: u32) -> bool {
    let term = 1u64 << (libc::SIGTERM - 1);
    signal_mask(pid, "SigBlk").is_some_and(|m| m & term != 0)
        || signal_mask(pid, "SigCgt").is_some_and(|m| m & term != 0)
}

/// SIGTERM at several moments of the start-up — as soon as `main` runs (before the command
/// line is parsed), and 1 to 300 ms later (the config loaded, the evaluator built, the
/// recorder opening its first file, the first samples) — stops the daemon cleanly every time:
/// exit 0 (not killed by the signal), "SIGTERM: finishing" in the log, and every recording
/// file finalised (`complete`).
#[test]
fn sigterm_at_any_moment_of_the_start_up_stops_cleanly() {
    for delay_ms in [0u64, 1, 5, 20, 50, 100, 300] {
        let dir = tempfile::tempdir().unwrap();
        let rec = dir.path().join("rec");
        let log_path = dir.path().join("daemon.log");
        let mut child = springride()
            .args(["run", "--output-dir"])
            .arg(&rec)
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log_path).unwrap())
            .spawn()
            .unwrap();
        let pid = child.id();
        let t0 = Instant::now();
        while !in_main(pid) {
            assert!(
                t0.elapsed() < Duration::from_secs(30),
                "springride never reached main"
            );
            std::hint::spin_loop();
        }
        std::thread::sleep(Duration::from_millis(delay_ms));
        // SAFETY: signalling our own child.
        unsafe {
            libc::kill(pid as i32, libc::SIGTERM);
        }
        let status = wait_for(&mut child, Duration::from_secs(60), "after SIGTERM");
        let log = std::fs::read_to_string(&log_path).unwrap_or_default();
        use std::os::unix::process::ExitStatusExt;
        assert!(
            status.success(),
            "SIGTERM {delay_ms} ms into main: {status:?} (signal {:?})\n{log}",
            status.signal()
        );
        assert!(log.contains("SIGTERM: finishing"), "{delay_ms} ms: {log}");
        for f in mcap_files(&rec) {
            let r = springride::recording::inspect_file(&f).unwrap();
            assert_eq!(
                r.status,
                "complete",
                "{delay_ms} ms: {}\n{log}",
                f.display()
            );
        }
    }
}

/// PTRACE_SEIZE + PTRACE_INTERRUPT on one thread: only that thread stops (a whole-process
/// SIGSTOP would stop the source and the control socket too); [`Stall::release`] (or the
/// tracer's end) lets it go on where it was.
struct Stall {
    tid: i32,
}

impl Stall {
    fn stop(tid: i32) -> Stall {
        let null = std::ptr::null_mut::<libc::c_void>();
        // SAFETY: ptrace requests on a thread of our own child, from this one thread.
        unsafe {
            let r = libc::ptrace(libc::PTRACE_SEIZE, tid, null, null);
            assert_eq!(
                r,
                0,
                "PTRACE_SEIZE of the recorder thread: {}",
                std::io::Error::last_os_error()
            );
            let r = libc::ptrace(libc::PTRACE_INTERRUPT, tid, null, null);
            assert_eq!(
                r,
                0,
                "PTRACE_INTERRUPT: {}",
                std::io::Error::last_os_error()
            );
            let mut st = 0;
            let w = libc::waitpid(tid, &mut st, libc::__WALL);
            assert_eq!(w, tid, "waitpid: {}", std::io::Error::last_os_error());
        }
        Stall { tid }
    }

    fn release(self) {
        let null = std::ptr::null_mut::<libc::c_void>();
        // SAFETY: the thread is in a ptrace stop by us.
        let r = unsafe { libc::ptrace(libc::PTRACE_DETACH, self.tid, null, null) };
        assert_eq!(r, 0, "PTRACE_DETACH: {}", std::io::Error::last_os_error());
    }
}

/// The thread of `pid` whose name starts with `name` (Linux keeps 15 bytes of it).
fn thread_named(pid: u32, name: &str) -> Option<i32> {
    std::fs::read_dir(format!("/proc/{pid}/task"))
        .ok()?
        .filter_map(|e| e.ok())
        .find(|e| {
            std::fs::read_to_string(e.path().join("comm"))
                .is_ok_and(|c| c.trim_end() == &name[..name.len().min(15)])
        })
        .and_then(|e| e.file_name().to_str()?.parse().ok())
}

/// The number after `key` on the log's "springride stopped" line.
fn stopped_field(log: &str, key: &str) -> u64 {
    log.lines()
        .find(|l| l.contains("springride stopped"))
        .and_then(|l| l.split(key).nth(1))
        .and_then(|t| t.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no {key} on the stop line: {log}"))
}

/// `status` over the control socket, waiting at most 3 s for the answer.
fn status(socket: &Path) -> Option<serde_json::Value> {
    use std::io::{BufRead, Write};
    let mut s = std::os::unix::net::UnixStream::connect(socket).ok()?;
    s.set_read_timeout(Some(Duration::from_secs(3))).ok()?;
    s.write_all(b"{\"cmd\":\"status\"}\n").ok()?;
    let mut line = String::new();
    std::io::BufReader::new(s).read_line(&mut line).ok()?;
    serde_json::from_str(&line).ok()
}

/// The recorder's writer thread stopped (ptrace) under a paced synthetic road at 20× real time
/// (20 000 samples/s, a 4096-event queue: full in 0.2 s) while the source, the evaluator and
/// the control socket go on: `ctl status` shows the drops growing while it is stopped; released
/// and stopped with SIGTERM, `run` exits 1 naming the dropped events, the log says "recording
/// INCOMPLETE" with the count, the summary has `recorder_queue_drops`, the file a `queue_drop`
/// diagnostic, and every received sample not in the file is counted as dropped.
#[test]
fn a_stopped_disk_writer_overflows_the_queue_and_run_exits_non_zero() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("rec");
    let socket = dir.path().join("ctl.sock");
    let cfg = dir.path().join("stall.toml");
    std::fs::write(
        &cfg,
        format!(
            "[vehicle]\nname = \"stall\"\n[source]\nkind = \"synthetic\"\n\
             [source.synthetic]\nspeed = 20.0\n[recorder]\nqueue_capacity = 4096\n\
             max_file_duration_s = 86400.0\n\
             [analysis]\nsegment = \"fixed\"\nsegment_s = 10.0\nstiffness_n_per_mm = [20.0]\n\
             [control]\nsocket = {:?}\n",
            socket.display().to_string()
        ),
    )
    .unwrap();
    let log_path = dir.path().join("daemon.log");
    let mut child = springride()
        .args(["run", "--config"])
        .arg(&cfg)
        .arg("--output-dir")
        .arg(&rec)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&log_path).unwrap())
        .spawn()
        .unwrap();
    let pid = child.id();
    let log = || std::fs::read_to_string(&log_path).unwrap_or_default();
    let drops_of = |v: &serde_json::Value| v["queue_drops"].as_u64().unwrap();
    // Running and recording: the socket answers, samples flow. (A loaded machine may drop a
    // few in the start-up burst already; the stall must add many more.)
    let t0 = Instant::now();
    let before = loop {
        assert!(t0.elapsed() < Duration::from_secs(60), "{}", log());
        if let Some(v) = status(&socket) {
            if v["samples"].as_u64().unwrap_or(0) > 2_000 {
                break drops_of(&v);
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let tid = thread_named(pid, "springride-recorder").expect("the recorder's thread");
    // Stop the writer. The one way this could hang the rest of the daemon is the stop landing
    // while the writer holds a lock the loop needs (the allocator's, for nanoseconds): then
    // `status` does not answer, and the stop is retried.
    let mut stopped_at = None;
    for _attempt in 0..5 {
        let stall = Stall::stop(tid);
        let t1 = Instant::now();
        let mut seen = None;
        while t1.elapsed() < Duration::from_secs(20) {
            match status(&socket) {
                Some(v) if drops_of(&v) > before + 10_000 => {
                    seen = Some(v);
                    break;
                }
                Some(_) => std::thread::sleep(Duration::from_millis(50)),
                None => break,
            }
        }
        stall.release();
        if seen.is_some() {
            stopped_at = seen;
            break;
        }
        std::thread::sleep(Duration::from_millis(500));
    }
    let during = stopped_at.unwrap_or_else(|| panic!("no drops seen\n{}", log()));
    // Released: it records again (the drops stop growing, samples are written).
    std::thread::sleep(Duration::from_millis(500));
    let after = status(&socket).expect("status after the release");
    assert!(drops_of(&after) >= drops_of(&during), "{during} {after}");
    // SAFETY: signalling our own child.
    unsafe {
        libc::kill(pid as i32, libc::SIGTERM);
    }
    let exit = wait_for(&mut child, Duration::from_secs(60), "after SIGTERM");
    let log = log();
    assert_eq!(exit.code(), Some(1), "{log}");
    let drops = stopped_field(&log, "queue_drops=");
    assert!(drops >= drops_of(&after), "{drops} vs {after}");
    assert!(log.contains("recording INCOMPLETE"), "{log}");
    assert!(
        log.contains(&format!("{drops} dropped with the recorder's queue full")),
        "the exit error names the count: {log}"
    );
    let received = stopped_field(&log, " samples=");
    let summary = std::fs::read_dir(&rec)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.to_string_lossy().ends_with(".summary.json"))
        .expect("a summary");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(summary).unwrap()).unwrap();
    assert_eq!(summary["recorder_queue_drops"], drops, "{summary}");
    let (mut recorded, mut missing, mut drop_diagnostics) = (0, 0, 0);
    for f in mcap_files(&rec) {
        let r = springride::recording::inspect_file(&f).unwrap();
        assert_eq!(r.status, "complete", "{}", f.display());
        recorded += r.sample_count;
        missing += r.seq_missing;
        drop_diagnostics += r.diagnostics.get("queue_drop").copied().unwrap_or(0);
    }
    assert!(drop_diagnostics >= 1, "a queue_drop diagnostic is recorded");
    assert!(
        missing > 0 && missing <= drops,
        "{missing} missing, {drops} dropped"
    );
    // Every received sample is in the file, or in its gaps, or (dropped after the last one
    // recorded, when a loaded machine still drops while the writer catches up) counted.
    assert!(
        recorded + missing <= received,
        "{recorded} recorded + {missing} missing vs {received} received: {log}"
    );
    assert!(
        received - recorded <= drops,
        "every sample not recorded is counted as dropped: {received} received, {recorded} \
         recorded, {drops} dropped: {log}"
    );
}
