//! `[upload]` against a real S3 server on loopback (moto, as the fleet tests use), through a
//! TCP fault proxy written here: connections cut mid-part, the server unreachable and back,
//! 403s, a bucket that does not exist, a restart mid-file, a file deleted while queued; and the
//! daemon end to end (`springride run` with `[upload]`, the bucket as `springride-fleet` reads
//! it).
//!
//! moto comes from the tests' venv (`tests/python/requirements.txt`, first on `PATH` under
//! `.ci/test`), or `SPRINGRIDE_MOTO_PYTHON`. Without it the tests are skipped with a message,
//! except under CI (`CI` set), where they fail.

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use object_store::aws::{AmazonS3, AmazonS3Builder};
use object_store::path::Path as ObjectPath;
use object_store::{ObjectStore, ObjectStoreExt};
use sha2::{Digest, Sha256};
use springride::upload::journal::{read_entries, Entry};
use springride::upload::{UploadConfig, UploadDirs, UploadHandle, Uploader};
use tokio::io::{AsyncReadExt, AsyncWriteExt};

use crate::common::repo;

const MOTO: &str = r#"
import sys, boto3
from moto.server import ThreadedMotoServer
s = ThreadedMotoServer(ip_address="127.0.0.1", port=0, verbose=False)
s.start()
host, port = s.get_host_and_port()
c = boto3.client("s3", endpoint_url=f"http://{host}:{port}", region_name="us-east-1",
                 aws_access_key_id="testing", aws_secret_access_key="testing")
for b in sys.argv[1:]:
    c.create_bucket(Bucket=b)
print(port, flush=True)
sys.stdin.read()
s.stop()
"#;

/// A Python with moto, or `None` (skipped) outside CI.
fn moto_python() -> Option<String> {
    let mut candidates = Vec::new();
    if let Ok(p) = std::env::var("SPRINGRIDE_MOTO_PYTHON") {
        candidates.push(p);
    }
    candidates.push("python3".into());
    candidates.push(repo("target/pyenv/tests/bin/python3").display().to_string());
    for c in candidates {
        let ok = Command::new(&c)
            .args(["-c", "import moto.server, boto3"])
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        if ok {
            return Some(c);
        }
    }
    assert!(
        std::env::var_os("CI").is_none(),
        "CI: no python3 with moto[server]: `bash .ci/test setup` installs tests/python/requirements.txt"
    );
    eprintln!("SKIPPED: no python3 with moto[server] (run `bash .ci/test setup`, or set SPRINGRIDE_MOTO_PYTHON)");
    None
}

/// moto on a loopback port, with `buckets` made; stopped when dropped.
struct Moto {
    child: Child,
    port: u16,
}

impl Moto {
    fn start(py: &str, buckets: &[&str]) -> Moto {
        let mut child = Command::new(py)
            .args(["-c", MOTO])
            .args(buckets)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("start moto");
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .unwrap();
        let port = line
            .trim()
            .parse()
            .unwrap_or_else(|_| panic!("moto said {line:?}"));
        Moto { child, port }
    }
}

impl Drop for Moto {
    fn drop(&mut self) {
        drop(self.child.stdin.take());
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// What the proxy does to the next connections.
#[derive(Default)]
struct Faults {
    /// Connections are accepted and closed at once (the server is unreachable).
    down: AtomicBool,
    /// Every request is answered 403 AccessDenied.
    forbid: AtomicBool,
    /// Cut this many of the next connections after `cut_after` bytes from the client.
    cuts_left: AtomicU64,
    cut_after: AtomicU64,
    /// All connections together may carry this many bytes from the client, then the proxy
    /// goes down (0: no budget).
    budget: AtomicU64,
    sent: AtomicU64,
    cuts_done: AtomicU64,
}

/// A TCP proxy in front of `upstream` with [`Faults`].
async fn proxy(upstream: u16, faults: Arc<Faults>) -> u16 {
    let l = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let port = l.local_addr().unwrap().port();
    tokio::spawn(async move {
        loop {
            let Ok((mut client, _)) = l.accept().await else {
                return;
            };
            let f = faults.clone();
            tokio::spawn(async move {
                if f.down.load(Ordering::SeqCst) {
                    return;
                }
                if f.forbid.load(Ordering::SeqCst) {
                    let mut buf = vec![0u8; 1 << 16];
                    let _ = client.read(&mut buf).await;
                    let body = "<?xml version=\"1.0\" encoding=\"UTF-8\"?><Error><Code>AccessDenied</Code><Message>Access Denied</Message></Error>";
                    let _ = client
                        .write_all(
                            format!(
                                "HTTP/1.1 403 Forbidden\r\nContent-Type: application/xml\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
                                body.len()
                            )
                            .as_bytes(),
                        )
                        .await;
                    return;
                }
                let cut = Some(f.cut_after.load(Ordering::SeqCst)).filter(|&c| c > 0);
                let Ok(server) = tokio::net::TcpStream::connect(("127.0.0.1", upstream)).await
                else {
                    return;
                };
                let (mut cr, mut cw) = client.into_split();
                let (mut sr, mut sw) = server.into_split();
                let up = {
                    let f = f.clone();
                    async move {
                        let mut buf = vec![0u8; 64 * 1024];
                        let mut n_conn = 0u64;
                        loop {
                            let n = match cr.read(&mut buf).await {
                                Ok(0) | Err(_) => return,
                                Ok(n) => n,
                            };
                            n_conn += n as u64;
                            // A connection that carries more than `cut_after` is cut, while
                            // cuts are left (short requests never reach it).
                            if cut.is_some_and(|c| n_conn > c)
                                && f.cuts_left
                                    .fetch_update(Ordering::SeqCst, Ordering::SeqCst, |n| {
                                        n.checked_sub(1)
                                    })
                                    .is_ok()
                            {
                                f.cuts_done.fetch_add(1, Ordering::SeqCst);
                                return;
                            }
                            let total = f.sent.fetch_add(n as u64, Ordering::SeqCst) + n as u64;
                            let budget = f.budget.load(Ordering::SeqCst);
                            if f.down.load(Ordering::SeqCst) || (budget > 0 && total > budget) {
                                f.down.store(true, Ordering::SeqCst);
                                return;
                            }
                            if sw.write_all(&buf[..n]).await.is_err() {
                                return;
                            }
                        }
                    }
                };
                let down = async move {
                    let _ = tokio::io::copy(&mut sr, &mut cw).await;
                };
                // Either side ending ends the connection (a cut drops both halves).
                tokio::select! { _ = up => {}, _ = down => {} }
            });
        }
    });
    port
}

fn store(port: u16, bucket: &str) -> AmazonS3 {
    #[allow(deprecated)] // ring: builds statically with only cc; no post-quantum key exchange
    let _ = rustls::crypto::ring::default_provider().install_default();
    AmazonS3Builder::new()
        .with_endpoint(format!("http://127.0.0.1:{port}"))
        .with_allow_http(true)
        .with_bucket_name(bucket)
        .with_region("us-east-1")
        .with_access_key_id("testing")
        .with_secret_access_key("testing")
        .build()
        .unwrap()
}

fn creds() -> AmazonS3Builder {
    AmazonS3Builder::new()
        .with_access_key_id("testing")
        .with_secret_access_key("testing")
        .with_region("us-east-1")
}

fn config(port: u16, bucket: &str, dir: &Path) -> UploadConfig {
    UploadConfig {
        bucket: bucket.into(),
        prefix: "raw".into(),
        endpoint_url: Some(format!("http://127.0.0.1:{port}")),
        region: Some("us-east-1".into()),
        part_size_bytes: 5 * 1024 * 1024,
        retry_initial_s: 0.05,
        retry_max_s: 0.4,
        journal: Some(dir.join(".upload-journal")),
        ..UploadConfig::default()
    }
}

fn dirs(dir: &Path) -> UploadDirs {
    UploadDirs {
        recording_dir: dir.to_path_buf(),
        snapshot_dir: None,
        vehicle: "car7".into(),
    }
}

/// The uploader on `dir` with the test's credentials.
fn start(cfg: &UploadConfig, dir: &Path) -> UploadHandle {
    Uploader::start_with(cfg, dirs(dir), Uploader::configure(creds(), cfg)).unwrap()
}

/// Wait (at most 30 s) until the uploader's state is `state`.
async fn wait_for_state(up: &UploadHandle, state: &str) {
    let t0 = Instant::now();
    while up.status().state != state {
        assert!(t0.elapsed() < Duration::from_secs(30), "{:?}", up.status());
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// A file of `len` pseudo-random bytes; its SHA-256.
fn write_file(path: &Path, len: usize, seed: u64) -> Vec<u8> {
    let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let data: Vec<u8> = (0..len)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x as u8
        })
        .collect();
    std::fs::write(path, &data).unwrap();
    Sha256::digest(&data).to_vec()
}

/// Every object in the folder `prefix` (which has no subfolders): key → (size, SHA-256 of its
/// bytes).
async fn objects(s: &AmazonS3, prefix: &str) -> Vec<(String, u64, Vec<u8>)> {
    let l = s
        .list_with_delimiter(Some(&ObjectPath::from(prefix)))
        .await
        .unwrap();
    assert!(l.common_prefixes.is_empty(), "{:?}", l.common_prefixes);
    let mut out = Vec::new();
    for m in l.objects {
        let bytes = s.get(&m.location).await.unwrap().bytes().await.unwrap();
        out.push((
            m.location.to_string(),
            m.size,
            Sha256::digest(&bytes).to_vec(),
        ));
    }
    out.sort();
    out
}

fn journal(dir: &Path) -> Vec<Entry> {
    read_entries(&dir.join(".upload-journal")).unwrap()
}

fn done_files(entries: &[Entry]) -> Vec<String> {
    let mut v: Vec<String> = entries
        .iter()
        .filter_map(|e| match e {
            Entry::Done { file, .. } => Some(file.clone()),
            _ => None,
        })
        .collect();
    v.sort();
    v.dedup();
    v
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cuts_mid_part_and_an_outage_every_file_once_verified_then_deleted() {
    let Some(py) = moto_python() else { return };
    let moto = Moto::start(&py, &["drives"]);
    let faults = Arc::new(Faults::default());
    let port = proxy(moto.port, faults.clone()).await;
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("rec");
    std::fs::create_dir(&dir).unwrap();
    let files = [
        ("car7_20260101T000000Z_000.mcap", 12 * 1024 * 1024 + 3),
        ("car7_20260101T000000Z_results.jsonl", 1000),
        ("car7_20260101T001000Z_001.mcap", 6 * 1024 * 1024),
    ];
    let mut sums = Vec::new();
    for (i, (name, len)) in files.iter().enumerate() {
        sums.push(write_file(&dir.join(name), *len, i as u64 + 1));
    }
    // The first three connections are cut 2 MiB in: inside a 5 MiB part.
    faults.cut_after.store(2 * 1024 * 1024, Ordering::SeqCst);
    faults.cuts_left.store(3, Ordering::SeqCst);
    let cfg = UploadConfig {
        delete_after_upload: true,
        ..config(port, "drives", &dir)
    };
    let up = start(&cfg, &dir);
    // Then the server is unreachable for a while, and back.
    tokio::time::sleep(Duration::from_millis(300)).await;
    faults.down.store(true, Ordering::SeqCst);
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let during = up.status();
    faults.down.store(false, Ordering::SeqCst);
    assert!(
        up.wait_idle(Duration::from_secs(120)).await,
        "{:?}",
        up.status()
    );
    let st = up.stop(Duration::ZERO).await;
    assert_eq!(st.done, 3, "{st:?}");
    assert_eq!(st.failed, 0, "{st:?}");
    assert!(
        st.retries > 0,
        "the faults were seen: {st:?} (during the outage: {during:?})"
    );
    assert!(faults.cuts_done.load(Ordering::SeqCst) >= 1);
    // Exactly one object per file, under its name, with its bytes.
    let s = store(moto.port, "drives");
    let got = objects(&s, "raw/car7").await;
    let mut want: Vec<(String, u64, Vec<u8>)> = files
        .iter()
        .zip(&sums)
        .map(|((n, len), sha)| (format!("raw/car7/{n}"), *len as u64, sha.clone()))
        .collect();
    want.sort();
    assert_eq!(got, want);
    // Journalled done, and deleted only after that.
    let entries = journal(&dir);
    assert_eq!(done_files(&entries).len(), 3);
    for (name, _) in files {
        let f = dir.join(name).to_string_lossy().into_owned();
        assert!(!dir.join(name).exists(), "{name} deleted");
        let done = entries
            .iter()
            .position(|e| matches!(e, Entry::Done { file, .. } if *file == f));
        let del = entries
            .iter()
            .position(|e| matches!(e, Entry::Deleted { file } if *file == f));
        assert!(
            done.is_some() && del.is_some() && done < del,
            "{name}: {entries:?}"
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_restart_mid_file_resumes_the_multipart_upload_under_the_same_name() {
    let Some(py) = moto_python() else { return };
    let moto = Moto::start(&py, &["drives"]);
    let faults = Arc::new(Faults::default());
    let port = proxy(moto.port, faults.clone()).await;
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().to_path_buf();
    let name = "car7_20260101T000000Z_000.mcap";
    let len = 21 * 1024 * 1024 + 17;
    let sha = write_file(&dir.join(name), len, 9);
    // Two parts and a bit get through, then the link dies.
    faults.budget.store(11 * 1024 * 1024, Ordering::SeqCst);
    let cfg = config(port, "drives", &dir);
    let up = start(&cfg, &dir);
    let t0 = Instant::now();
    while journal(&dir)
        .iter()
        .filter(|e| matches!(e, Entry::Part { .. }))
        .count()
        < 2
    {
        assert!(t0.elapsed() < Duration::from_secs(60), "{:?}", up.status());
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    tokio::time::sleep(Duration::from_millis(300)).await;
    let first = up.stop(Duration::ZERO).await;
    assert_eq!(first.done, 0, "{first:?}");
    // The daemon starts again; the link is back.
    faults.budget.store(0, Ordering::SeqCst);
    faults.down.store(false, Ordering::SeqCst);
    let up = start(&cfg, &dir);
    assert!(
        up.wait_idle(Duration::from_secs(120)).await,
        "{:?}",
        up.status()
    );
    let second = up.stop(Duration::ZERO).await;
    assert_eq!(second.done, 1, "{second:?}");
    // Resumed: the parts already in S3 were not sent again.
    assert!(
        second.bytes_uploaded <= len as u64 - 2 * 5 * 1024 * 1024,
        "resumed, not restarted: {second:?}"
    );
    let got = objects(&store(moto.port, "drives"), "raw/car7").await;
    assert_eq!(got, [(format!("raw/car7/{name}"), len as u64, sha)]);
    assert!(dir.join(name).exists(), "kept without delete_after_upload");
    // A third start uploads nothing again.
    let up = start(&cfg, &dir);
    assert!(up.wait_idle(Duration::from_secs(10)).await);
    let third = up.stop(Duration::ZERO).await;
    assert_eq!((third.done, third.bytes_uploaded), (0, 0), "{third:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn refused_credentials_and_a_missing_bucket_are_clear_and_nothing_is_deleted() {
    let Some(py) = moto_python() else { return };
    let moto = Moto::start(&py, &["drives"]);
    let faults = Arc::new(Faults::default());
    faults.forbid.store(true, Ordering::SeqCst);
    let port = proxy(moto.port, faults.clone()).await;
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().to_path_buf();
    let name = "car7_20260101T000000Z_000.mcap";
    write_file(&dir.join(name), 1000, 3);

    let cfg = UploadConfig {
        delete_after_upload: true,
        ..config(port, "drives", &dir)
    };
    let up = start(&cfg, &dir);
    wait_for_state(&up, "refused").await;
    let st = up.stop(Duration::ZERO).await;
    let e = st.last_error.unwrap_or_default();
    assert!(
        e.contains("upload.bucket") && e.contains("credentials") && e.contains("403"),
        "{e}"
    );
    assert!(dir.join(name).exists());

    // Straight to moto, a bucket that is not there.
    let cfg = UploadConfig {
        delete_after_upload: true,
        ..config(moto.port, "nosuch", &dir)
    };
    let up = start(&cfg, &dir);
    wait_for_state(&up, "bucket_missing").await;
    let st = up.stop(Duration::ZERO).await;
    let e = st.last_error.unwrap_or_default();
    assert!(
        e.contains("upload.bucket = \"nosuch\"") && e.contains("NoSuchBucket"),
        "{e}"
    );
    assert!(dir.join(name).exists());
    assert!(done_files(&journal(&dir)).is_empty());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_file_deleted_while_queued_is_dropped_with_a_warning() {
    let Some(py) = moto_python() else { return };
    let moto = Moto::start(&py, &["drives"]);
    let faults = Arc::new(Faults::default());
    faults.down.store(true, Ordering::SeqCst);
    let port = proxy(moto.port, faults.clone()).await;
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().to_path_buf();
    let (a, b) = (
        "car7_20260101T000000Z_000.mcap",
        "car7_20260101T001000Z_001.mcap",
    );
    write_file(&dir.join(a), 1000, 1);
    write_file(&dir.join(b), 2000, 2);
    let cfg = UploadConfig {
        max_concurrent: 1,
        ..config(port, "drives", &dir)
    };
    let up = start(&cfg, &dir);
    wait_for_state(&up, "retrying").await;
    std::fs::remove_file(dir.join(b)).unwrap();
    faults.down.store(false, Ordering::SeqCst);
    assert!(
        up.wait_idle(Duration::from_secs(30)).await,
        "{:?}",
        up.status()
    );
    let st = up.stop(Duration::ZERO).await;
    assert_eq!((st.done, st.failed), (1, 1), "{st:?}");
    assert!(st
        .last_error
        .unwrap_or_default()
        .contains("deleted before it was uploaded"));
    let gone = dir.join(b).to_string_lossy().into_owned();
    assert!(journal(&dir)
        .iter()
        .any(|e| matches!(e, Entry::Gone { file } if *file == gone)));
    let got = objects(&store(moto.port, "drives"), "raw/car7").await;
    assert_eq!(got.len(), 1);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn throughput_to_loopback_moto_with_and_without_a_bandwidth_cap() {
    let Some(py) = moto_python() else { return };
    let moto = Moto::start(&py, &["drives"]);
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().to_path_buf();
    let mb = 40;
    write_file(
        &dir.join("car7_20260101T000000Z_000.mcap"),
        mb * 1024 * 1024,
        5,
    );
    let cfg = config(moto.port, "drives", &dir);
    let t0 = Instant::now();
    let up = start(&cfg, &dir);
    assert!(up.wait_idle(Duration::from_secs(120)).await);
    let s = t0.elapsed().as_secs_f64();
    let st = up.stop(Duration::ZERO).await;
    assert_eq!(st.done, 1);
    eprintln!(
        "upload throughput to loopback moto: {:.1} MB/s ({mb} MiB in {s:.2} s, SHA-256 and HEAD included)",
        st.bytes_uploaded as f64 / 1e6 / s
    );
    // Capped at 4 MB/s: 12 MiB more takes ≥ (12.6 MB − 4 MB of burst) / 4 MB/s ≈ 2.1 s.
    write_file(
        &dir.join("car7_20260101T001000Z_001.mcap"),
        12 * 1024 * 1024,
        6,
    );
    let cfg = UploadConfig {
        bandwidth_limit_bytes_per_s: Some(4_000_000),
        ..cfg
    };
    let t0 = Instant::now();
    let up = start(&cfg, &dir);
    assert!(up.wait_idle(Duration::from_secs(120)).await);
    let s = t0.elapsed().as_secs_f64();
    let st = up.stop(Duration::ZERO).await;
    assert_eq!(st.done, 1);
    eprintln!(
        "capped at 4 MB/s: {:.2} MB/s",
        st.bytes_uploaded as f64 / 1e6 / s
    );
    assert!(s >= 2.0, "the cap holds: {s} s");
}

/// `springride run` with `[upload]`: every recording file (rotated every 10 s of data), the
/// results and the summary end up under `<prefix>/<vehicle>/`, byte for byte; `ctl`-less, the
/// status is in the log.
#[test]
fn the_daemon_uploads_every_finalised_file() {
    let Some(py) = moto_python() else { return };
    let moto = Moto::start(&py, &["fleet"]);
    let tmp = tempfile::tempdir().unwrap();
    let rec = tmp.path().join("rec");
    let cfg_path = tmp.path().join("up.toml");
    let mut f = std::fs::File::create(&cfg_path).unwrap();
    write!(
        f,
        "[vehicle]\nname = \"uptest\"\n[source]\nkind = \"replay\"\n[source.replay]\n\
         files = [{:?}]\nspeed = 0.0\n[recorder]\nmax_file_duration_s = 10.0\n\
         [analysis]\nstiffness_n_per_mm = [20.0]\n\
         [upload]\nbucket = \"fleet\"\nprefix = \"raw\"\nendpoint_url = \"http://127.0.0.1:{}\"\n\
         region = \"us-east-1\"\nretry_initial_s = 0.1\ndrain_on_stop_s = 60\n",
        repo("fixtures/residential.mcap").display().to_string(),
        moto.port
    )
    .unwrap();
    drop(f);
    let out = Command::new(env!("CARGO_BIN_EXE_springride"))
        .args(["run", "--config"])
        .arg(&cfg_path)
        .arg("--output-dir")
        .arg(&rec)
        .env("AWS_ACCESS_KEY_ID", "testing")
        .env("AWS_SECRET_ACCESS_KEY", "testing")
        .env_remove("AWS_SESSION_TOKEN")
        .output()
        .unwrap();
    let log = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{log}");
    let mut local: Vec<PathBuf> = std::fs::read_dir(&rec)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file() && !p.file_name().unwrap().to_string_lossy().starts_with('.'))
        .collect();
    local.sort();
    assert!(
        local
            .iter()
            .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
            .count()
            >= 2,
        "{local:?}"
    );
    let rt = tokio::runtime::Runtime::new().unwrap();
    let got = rt.block_on(objects(&store(moto.port, "fleet"), "raw/uptest"));
    let want: Vec<(String, u64, Vec<u8>)> = local
        .iter()
        .map(|p| {
            let bytes = std::fs::read(p).unwrap();
            (
                format!("raw/uptest/{}", p.file_name().unwrap().to_string_lossy()),
                bytes.len() as u64,
                Sha256::digest(&bytes).to_vec(),
            )
        })
        .collect();
    assert_eq!(got, want, "{log}");
    assert_eq!(
        log.matches("uploaded and verified").count(),
        want.len(),
        "{log}"
    );
}
