//! `springride ctl` against a running `springride run` (a replay of fixtures/residential.mcap
//! at real time, `segment = "markers"`, a control socket in a temporary directory): marks and
//! an end make segments with those labels at the marked sample, a split makes two files whose
//! samples concatenate to the source exactly, a note is recorded on `/notes`, `status --json`
//! has every documented key; and the refusals: the socket's mode, another user (by the mode,
//! then by the peer's credentials), malformed JSON, a 10 MB line, a slow client, the TCP
//! listener without or with a wrong token.

use std::io::{BufRead, BufReader, Read, Write};
use std::os::unix::fs::PermissionsExt;
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use springride::event::SourceEvent;
use springride::recording::{read_events, RecordedEvent};

use crate::common::{repo, springride, text};

/// A `springride run` in a temporary directory, killed (SIGTERM) when dropped.
struct Daemon {
    dir: tempfile::TempDir,
    child: Option<Child>,
    socket: PathBuf,
}

impl Daemon {
    /// Start the replay with `[control]` = `control` (the socket's line is added).
    fn start(control: &str) -> Daemon {
        let dir = tempfile::tempdir().unwrap();
        // Others may enter (tempdir makes it 0700): the socket's own mode is what is tested.
        std::fs::set_permissions(dir.path(), std::fs::Permissions::from_mode(0o755)).unwrap();
        let socket = dir.path().join("control.sock");
        let cfg = dir.path().join("ctl.toml");
        std::fs::write(
            &cfg,
            format!(
                "[vehicle]\nname = \"ctltest\"\n[source]\nkind = \"replay\"\n[source.replay]\n\
                 files = [{:?}]\nspeed = 1.0\n[analysis]\nsegment = \"markers\"\n\
                 stiffness_n_per_mm = [20.0]\n[control]\nsocket = {:?}\nread_timeout_s = 1.0\n\
                 {control}",
                repo("fixtures/residential.mcap").display().to_string(),
                socket.display().to_string()
            ),
        )
        .unwrap();
        let rec = dir.path().join("rec");
        std::fs::create_dir(&rec).unwrap();
        let child = springride()
            .args(["run", "--config"])
            .arg(&cfg)
            .arg("--output-dir")
            .arg(&rec)
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(dir.path().join("daemon.log")).unwrap())
            .spawn()
            .unwrap();
        let d = Daemon {
            dir,
            child: Some(child),
            socket,
        };
        // Wait for the socket and the first samples.
        let t0 = Instant::now();
        loop {
            assert!(t0.elapsed() < Duration::from_secs(60), "{}", d.log());
            if d.socket.exists() {
                if let Ok(v) = d.status() {
                    if v["samples"].as_u64().unwrap_or(0) > 100 {
                        break;
                    }
                }
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        d
    }

    fn log(&self) -> String {
        std::fs::read_to_string(self.dir.path().join("daemon.log")).unwrap_or_default()
    }

    fn rec_dir(&self) -> PathBuf {
        self.dir.path().join("rec")
    }

    /// `springride ctl --socket S ARGS`: stdout, or the failure's stderr.
    fn ctl(&self, args: &[&str]) -> Result<String, String> {
        let out = springride()
            .arg("ctl")
            .arg("--socket")
            .arg(&self.socket)
            .args(args)
            .output()
            .unwrap();
        if out.status.success() {
            Ok(text(&out.stdout))
        } else {
            assert_eq!(out.status.code(), Some(1), "{}", text(&out.stderr));
            Err(text(&out.stderr))
        }
    }

    fn ctl_json(&self, args: &[&str]) -> serde_json::Value {
        let mut a = args.to_vec();
        a.push("--json");
        let out = self.ctl(&a).unwrap_or_else(|e| panic!("ctl {args:?}: {e}"));
        assert_eq!(out.lines().count(), 1, "one JSON object: {out}");
        serde_json::from_str(&out).unwrap()
    }

    /// A status request over a raw connection (no process: for polling).
    fn status(&self) -> std::io::Result<serde_json::Value> {
        let mut c = Conn::open(&self.socket)?;
        let r = c.ask("{\"cmd\":\"status\"}\n")?;
        Ok(serde_json::from_str(&r).unwrap_or_default())
    }

    /// SIGTERM, wait for the finalised recording.
    fn stop(mut self) -> (tempfile::TempDir, String) {
        let child = self.child.take().unwrap();
        unsafe {
            libc::kill(child.id() as i32, libc::SIGTERM);
        }
        let out = child.wait_with_output().unwrap();
        let log = self.log();
        assert!(out.status.success(), "{log}");
        let dir = std::mem::replace(&mut self.dir, tempfile::tempdir().unwrap());
        (dir, log)
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// A raw client connection.
struct Conn {
    w: UnixStream,
    r: BufReader<UnixStream>,
}

impl Conn {
    fn open(p: &Path) -> std::io::Result<Conn> {
        let w = UnixStream::connect(p)?;
        w.set_read_timeout(Some(Duration::from_secs(20)))?;
        let r = BufReader::new(w.try_clone()?);
        Ok(Conn { w, r })
    }

    fn line(&mut self) -> std::io::Result<String> {
        let mut s = String::new();
        self.r.read_line(&mut s)?;
        Ok(s)
    }

    fn ask(&mut self, req: &str) -> std::io::Result<String> {
        self.w.write_all(req.as_bytes())?;
        self.line()
    }
}

fn json(s: &str) -> serde_json::Value {
    serde_json::from_str(s).unwrap_or_else(|e| panic!("{s:?}: {e}"))
}

/// The recording's samples (files in name order) and its markers' labels.
fn recorded(dir: &Path) -> (Vec<springride::Sample>, Vec<String>, Vec<PathBuf>) {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    files.sort();
    let (mut samples, mut markers) = (Vec::new(), Vec::new());
    for f in &files {
        for ev in read_events(f).unwrap() {
            match ev.unwrap() {
                RecordedEvent::Source(SourceEvent::Sample(s)) => samples.push(s),
                RecordedEvent::Source(SourceEvent::Marker(m)) => markers.push(m.label),
                _ => {}
            }
        }
    }
    (samples, markers, files)
}

/// The sequence numbers of a file's samples.
fn samples_of(path: &Path) -> Vec<u64> {
    read_events(path)
        .unwrap()
        .filter_map(|ev| match ev.unwrap() {
            RecordedEvent::Source(SourceEvent::Sample(s)) => Some(s.seq),
            _ => None,
        })
        .collect()
}

#[test]
fn ctl_marks_ends_notes_and_splits_a_running_recording() {
    let d = Daemon::start("");
    let mode = std::fs::metadata(&d.socket).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o660, "the socket's mode");

    let a = d.ctl_json(&["mark", "A"]);
    assert_eq!(a["ok"], true, "{a}");
    assert_eq!(a["label"], "A");
    std::thread::sleep(Duration::from_millis(1500));
    let note = d.ctl(&["note", "pothole,", "keep", "it"]).unwrap();
    assert!(note.contains("note recorded"), "{note}");
    let b = d.ctl_json(&["mark", "B"]);
    assert_eq!(b["segment"], a["segment"].as_u64().unwrap() + 1, "{a} {b}");
    std::thread::sleep(Duration::from_millis(1000));
    let end = d.ctl_json(&["end"]);
    assert_eq!(end["closed"], "B", "{end}");
    std::thread::sleep(Duration::from_millis(500));
    let split = d.ctl_json(&["split"]);
    let (closed, file) = (
        split["closed"].as_str().unwrap().to_string(),
        split["file"].as_str().unwrap().to_string(),
    );
    assert_ne!(closed, file);
    std::thread::sleep(Duration::from_millis(1000));
    let status = d.ctl_json(&["status"]);
    for key in [
        "ok",
        "source",
        "samples",
        "file",
        "segment",
        "free_disk_bytes",
        "queue_drops",
        "live_drops",
        "alarms",
    ] {
        assert!(status.get(key).is_some(), "status has {key}: {status}");
    }
    assert_eq!(status["source"], "connected");
    assert_eq!(status["alarms"], serde_json::json!([]));
    assert_eq!(status["queue_drops"], 0);
    let readable = d.ctl(&["status"]).unwrap();
    assert!(
        readable.contains("samples:") && readable.contains("file:"),
        "{readable}"
    );
    // The last 2 s from the recorder's ring, as a separate finalised file.
    let snap = d.ctl(&["snapshot", "--before", "2"]).unwrap();
    let snap_file = snap
        .split_whitespace()
        .find(|w| w.ends_with(".mcap"))
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| panic!("snapshot names its file: {snap}"));
    let bad = d.ctl(&["mark", " "]).unwrap_err();
    assert!(bad.contains("non-empty"), "{bad}");

    let rec = d.rec_dir();
    let socket = d.socket.clone();
    let (_dir, log) = d.stop();
    assert!(!socket.exists(), "the socket is removed at stop");
    let snap_samples = samples_of(&snap_file);
    assert!(
        (1990..=2001).contains(&snap_samples.len()),
        "2 s at 1 kHz in {}: {}",
        snap_file.display(),
        snap_samples.len()
    );
    // Consecutive samples (nothing lost inside the window).
    assert!(snap_samples.windows(2).all(|w| w[1] == w[0] + 1));

    // Segments: the first (unlabelled), A, B, then unlabelled again after `end`.
    let results = std::fs::read_dir(&rec)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.to_string_lossy().ends_with("_results.jsonl"))
        .unwrap_or_else(|| panic!("no results: {log}"));
    let segs: Vec<serde_json::Value> = std::fs::read_to_string(results)
        .unwrap()
        .lines()
        .map(json)
        .collect();
    let labels: Vec<&str> = segs.iter().map(|s| s["label"].as_str().unwrap()).collect();
    assert_eq!(labels, ["ctltest", "A", "B", "ctltest"], "{log}");
    // The first sample's time: segments' start_s count from it.
    let t0 = read_events(&repo("fixtures/residential.mcap"))
        .unwrap()
        .find_map(|e| match e.unwrap() {
            RecordedEvent::Source(SourceEvent::Sample(s)) => Some(s.time_s()),
            _ => None,
        })
        .unwrap();
    let dt = 1e-3;
    for (seg, mark) in [(&segs[1], &a), (&segs[2], &b), (&segs[3], &end)] {
        let at = mark["time_s"].as_f64().unwrap() - t0;
        let start = seg["start_s"].as_f64().unwrap();
        // The segment starts at the sample after the marked one.
        assert!(
            (start - (at + dt)).abs() <= dt + 1e-9,
            "segment {} starts at {start} s, marked at {at} s",
            seg["label"]
        );
        assert_eq!(seg["segment"], mark["segment"].as_u64().unwrap_or(3));
    }
    assert_eq!(segs[1]["segment"], a["segment"]);

    // The split: two files whose samples are the source's, in order, none lost or doubled.
    let (samples, markers, files) = recorded(&rec);
    assert_eq!(files.len(), 2, "{files:?}");
    assert_eq!(files[0].to_string_lossy(), closed);
    let source: Vec<springride::Sample> = read_events(&repo("fixtures/residential.mcap"))
        .unwrap()
        .filter_map(|e| match e.unwrap() {
            RecordedEvent::Source(SourceEvent::Sample(s)) => Some(s),
            _ => None,
        })
        .take(samples.len())
        .collect();
    assert_eq!(samples.len(), source.len());
    assert!(samples.len() > 4000, "{}", samples.len());
    for (i, (r, s)) in samples.iter().zip(&source).enumerate() {
        assert_eq!(r.seq, s.seq, "sample {i}");
        assert_eq!(r.az_mps2.to_bits(), s.az_mps2.to_bits(), "sample {i}");
    }
    let first_in_second = read_events(&files[1])
        .unwrap()
        .filter_map(|e| match e.unwrap() {
            RecordedEvent::Source(SourceEvent::Sample(s)) => Some(s.seq),
            _ => None,
        })
        .next()
        .unwrap();
    assert!(first_in_second > samples[0].seq, "the second file goes on");
    assert_eq!(markers, ["A", "B", ""], "/markers: the marks and the end");
    // The note: counted by inspect, ignored by analyze.
    let notes: u64 = files
        .iter()
        .map(|f| {
            springride::recording::inspect_file(f)
                .unwrap()
                .channels
                .iter()
                .filter(|c| c.topic == "/notes")
                .map(|c| c.message_count)
                .sum::<u64>()
        })
        .sum();
    assert_eq!(notes, 1);
    let out = springride()
        .args(["analyze", "--segment", "whole"])
        .args(&files)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", text(&out.stderr));
}

/// A forked child as user `nobody` connects to the socket (and, if it gets in, asks for the
/// status): 0 = connected and refused by the daemon, else the connect's errno, or 255 for
/// any other answer. Only async-signal-safe calls in the child.
fn connect_as_nobody(socket: &Path) -> i32 {
    use std::os::unix::ffi::OsStrExt;
    let path = socket.as_os_str().as_bytes().to_vec();
    let mut addr: libc::sockaddr_un = unsafe { std::mem::zeroed() };
    addr.sun_family = libc::AF_UNIX as libc::sa_family_t;
    for (d, s) in addr.sun_path.iter_mut().zip(&path) {
        *d = *s as libc::c_char;
    }
    unsafe {
        let pid = libc::fork();
        assert!(pid >= 0);
        if pid == 0 {
            if libc::setgid(65534) != 0 || libc::setuid(65534) != 0 {
                libc::_exit(254);
            }
            let fd = libc::socket(libc::AF_UNIX, libc::SOCK_STREAM, 0);
            let rc = libc::connect(
                fd,
                &addr as *const libc::sockaddr_un as *const libc::sockaddr,
                std::mem::size_of::<libc::sockaddr_un>() as libc::socklen_t,
            );
            if rc != 0 {
                libc::_exit(*libc::__errno_location());
            }
            let req = b"{\"cmd\":\"status\"}\n";
            libc::write(fd, req.as_ptr() as *const libc::c_void, req.len());
            let mut buf = [0u8; 512];
            let mut n = 0usize;
            loop {
                let r = libc::read(
                    fd,
                    buf[n..].as_mut_ptr() as *mut libc::c_void,
                    buf.len() - n,
                );
                if r <= 0 {
                    break;
                }
                n += r as usize;
            }
            let want = b"permission denied";
            let found = buf[..n].windows(want.len()).any(|w| w == want);
            let not_ok = !buf[..n].windows(9).any(|w| w == b"\"ok\":true");
            libc::_exit(if found && not_ok { 0 } else { 255 });
        }
        let mut status = 0;
        libc::waitpid(pid, &mut status, 0);
        libc::WEXITSTATUS(status)
    }
}

#[test]
fn ctl_refuses_other_users_bad_requests_and_slow_clients_without_stalling_the_recording() {
    let token_file = tempfile::NamedTempFile::new().unwrap();
    std::fs::write(token_file.path(), "s3cret-token-0123456789\n").unwrap();
    std::fs::set_permissions(token_file.path(), std::fs::Permissions::from_mode(0o600)).unwrap();
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let tcp = format!("127.0.0.1:{port}");
    let d = Daemon::start(&format!(
        "tcp = {tcp:?}\ntoken_file = {:?}\n",
        token_file.path().display().to_string()
    ));
    let samples = |d: &Daemon| d.status().unwrap()["samples"].as_u64().unwrap();

    // Another user: the mode keeps it out; with the mode opened, the credentials do.
    if unsafe { libc::geteuid() } == 0 {
        assert_eq!(connect_as_nobody(&d.socket), libc::EACCES, "mode 0660");
        std::fs::set_permissions(&d.socket, std::fs::Permissions::from_mode(0o666)).unwrap();
        assert_eq!(
            connect_as_nobody(&d.socket),
            0,
            "refused by its credentials"
        );
        std::fs::set_permissions(&d.socket, std::fs::Permissions::from_mode(0o660)).unwrap();
    } else {
        eprintln!("not root: the other-user checks need setuid, skipped");
    }

    // Malformed JSON: an error reply, the connection goes on.
    let mut c = Conn::open(&d.socket).unwrap();
    let r = json(&c.ask("{\"cmd\":\"status\"\n").unwrap());
    assert_eq!(r["ok"], false, "{r}");
    let r = json(&c.ask("{\"id\":9,\"cmd\":\"fly\"}\n").unwrap());
    assert_eq!((r["ok"].clone(), r["id"].clone()), (false.into(), 9.into()));
    let r = json(&c.ask("{\"id\":10,\"cmd\":\"status\"}\n").unwrap());
    assert_eq!((r["ok"].clone(), r["id"].clone()), (true.into(), 10.into()));

    // A 10 MB line: an error reply, then closed; the daemon goes on recording.
    let before = samples(&d);
    let mut big = Conn::open(&d.socket).unwrap();
    let w = big.w.try_clone().unwrap();
    let writer = std::thread::spawn(move || {
        let mut w = w;
        let chunk = vec![b'x'; 1 << 20];
        for _ in 0..10 {
            if w.write_all(&chunk).is_err() {
                return;
            }
        }
        let _ = w.write_all(b"\n");
    });
    let r = json(&big.line().unwrap());
    assert_eq!(r["ok"], false);
    assert!(r["error"].as_str().unwrap().contains("longer than"), "{r}");
    let mut rest = Vec::new();
    let _ = big.r.read_to_end(&mut rest);
    assert!(rest.is_empty(), "closed after the reply");
    writer.join().unwrap();

    // A slow client: part of a line, then nothing: closed after read_timeout_s (1 s).
    let mut slow = Conn::open(&d.socket).unwrap();
    slow.w.write_all(b"{\"cmd\":\"sta").unwrap();
    let t = Instant::now();
    let mut rest = Vec::new();
    let _ = slow.r.read_to_end(&mut rest);
    let waited = t.elapsed();
    assert!(
        waited >= Duration::from_millis(900) && waited < Duration::from_secs(5),
        "{waited:?}"
    );
    // Recording went on all along: a 1 kHz replay, and at least the 0.9 s above passed (the
    // count moves by bursts, so half the rate is the bound: a stall of half a second fails it).
    let after = samples(&d);
    assert!(after > before + 450, "{before} → {after}");

    // TCP: no token, a wrong token: error, closed; the right token: answered.
    let tcp_ask = |line: &str| -> (serde_json::Value, Vec<u8>) {
        let s = std::net::TcpStream::connect(&tcp).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
        let mut w = s.try_clone().unwrap();
        w.write_all(line.as_bytes()).unwrap();
        let mut r = BufReader::new(s);
        let mut l = String::new();
        r.read_line(&mut l).unwrap();
        let mut rest = Vec::new();
        if json(&l)["ok"] == false {
            let _ = r.read_to_end(&mut rest);
        }
        (json(&l), rest)
    };
    let (r, rest) = tcp_ask("{\"cmd\":\"status\"}\n{\"cmd\":\"status\"}\n");
    assert_eq!(r["error"], "permission denied: token required");
    assert!(rest.is_empty(), "closed");
    let (r, _) = tcp_ask("{\"cmd\":\"status\",\"token\":\"s3cret-token-0123456788\"}\n");
    assert_eq!(r["error"], "permission denied: wrong token");
    let (r, _) = tcp_ask("{\"cmd\":\"status\",\"token\":\"s3cret-token-0123456789\"}\n");
    assert_eq!(r["ok"], true, "{r}");
    let out = springride()
        .args(["ctl", "--tcp", &tcp, "--token-file"])
        .arg(token_file.path())
        .args(["status", "--json"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", text(&out.stderr));

    let (_dir, log) = d.stop();
    assert!(log.contains("refused"), "{log}");
    assert!(log.contains("wrong token"), "{log}");
}

/// `[live] allow_control = true` on a live bind that is not loopback, without `[live]
/// token_file`: `run` and `validate` refuse, naming `live.allow_control`, `live.bind` and
/// `live.token_file` (also when `--live` moves a loopback bind off loopback); on loopback,
/// or with a token file, the config is valid.
#[test]
fn live_control_off_loopback_needs_a_token_or_run_refuses_to_start() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("live.toml");
    let write = |live: &str| {
        std::fs::write(
            &cfg,
            format!(
                "[source]\nkind = \"replay\"\n[source.replay]\nfiles = [{:?}]\n[live]\n{live}",
                repo("fixtures/residential.mcap").display().to_string()
            ),
        )
        .unwrap()
    };
    let run = |extra: &[&str]| {
        springride()
            .args(["run", "--duration", "1", "--config"])
            .arg(&cfg)
            .arg("--output-dir")
            .arg(dir.path())
            .args(extra)
            .output()
            .unwrap()
    };
    let validate = || {
        springride()
            .args(["validate", "--config"])
            .arg(&cfg)
            .output()
            .unwrap()
    };
    let refused = |out: std::process::Output| {
        assert!(!out.status.success());
        let err = text(&out.stderr);
        for key in ["live.allow_control", "live.bind", "live.token_file"] {
            assert!(err.contains(key), "{key}: {err}");
        }
    };
    write("bind = \"0.0.0.0:0\"\nallow_control = true\n");
    refused(run(&[]));
    refused(validate());
    write("bind = \"127.0.0.1:0\"\nallow_control = true\n");
    assert!(validate().status.success(), "{}", text(&validate().stderr));
    refused(run(&["--live", "0.0.0.0:0"]));
    let token = dir.path().join("live.token");
    std::fs::write(&token, "a-live-view-token-0123456789\n").unwrap();
    std::fs::set_permissions(&token, std::fs::Permissions::from_mode(0o600)).unwrap();
    write(&format!(
        "bind = \"0.0.0.0:0\"\nallow_control = true\ntoken_file = {:?}\n",
        token.display().to_string()
    ));
    let v = validate();
    assert!(v.status.success(), "{}", text(&v.stderr));
    // A token file others can read is refused at start.
    std::fs::set_permissions(&token, std::fs::Permissions::from_mode(0o644)).unwrap();
    let out = run(&[]);
    assert!(!out.status.success());
    assert!(
        text(&out.stderr).contains("live.token_file"),
        "{}",
        text(&out.stderr)
    );
}
