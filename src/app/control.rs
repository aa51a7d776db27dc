//! The control server: `[control] socket` (a Unix socket) and `[control] tcp` (a TCP listener
//! with a bearer token) take `springride ctl` requests ([`crate::codec::control`]: JSON Lines)
//! and hand each command to the daemon's loop as a [`ControlRequest`] over a bounded queue; the
//! loop answers it between bursts ([`crate::app::daemon::DaemonCore::control`]).
//!
//! Nothing here can stall the recording: the server runs in its own tasks, every read and
//! write has a timeout, a request is handed over with `try_send` (a full queue is a "busy"
//! reply), and the daemon answers synchronously from what it has.
//!
//! Who may control:
//! - The Unix socket is mode 0660 (owner and group; `group` chowns it) in a directory of its
//!   own (systemd's `RuntimeDirectory=springride`, 0750). A connecting peer is checked by its
//!   credentials (`SO_PEERCRED`, and its supplementary groups from `/proc/<pid>/status`):
//!   root, the daemon's user, or a member of the socket's group; anyone else gets an error
//!   reply and is closed (logged).
//! - The TCP listener: every request carries `"token"`, compared in constant time with the
//!   first line of `token_file` (which must not be readable by others); a missing or wrong
//!   token gets an error reply and the connection is closed (logged).
//!
//! Limits per connection: lines of at most [`MAX_LINE_BYTES`] (longer: an error reply, then
//! closed), [`RATE_PER_S`] requests/s with bursts of [`RATE_BURST`] (beyond: an error reply),
//! a partial line must be completed within `read_timeout_s` (else closed; an idle connection
//! within ten times that), a reply must be taken within [`WRITE_TIMEOUT`]. At most
//! `max_connections` at once (more: an error reply, closed).
//!
//! The same commands as the live view's WebSocket services (`[live] allow_control`):
//! [`services`]. A call goes the same way (the bounded queue, [`submit`], [`await_answer`]).

use std::net::SocketAddr;
use std::os::unix::fs::{FileTypeExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};
use tokio::sync::{mpsc, oneshot, Semaphore};
use tokio::task::JoinSet;

use crate::codec::control::{
    constant_time_eq, reply_line, Command, Reply, Request, RequestDecoder, RequestStep,
    MAX_LINE_BYTES,
};
use crate::config::ControlConfig;

pub mod services;

/// Commands queued between the server and the daemon's loop.
pub const COMMAND_QUEUE: usize = 32;
/// Requests per second a connection may send on average.
pub const RATE_PER_S: f64 = 20.0;
/// Requests a connection may send at once.
pub const RATE_BURST: f64 = 40.0;
/// A reply not taken by the client within this closes the connection.
pub const WRITE_TIMEOUT: Duration = Duration::from_secs(2);
/// The daemon's loop answers within this, or the request gets an error reply.
pub const ANSWER_TIMEOUT: Duration = Duration::from_secs(10);

/// The socket's mode: owner and group read and write.
pub const SOCKET_MODE: u32 = 0o660;

/// A command for the daemon's loop and where its answer goes.
#[derive(Debug)]
pub struct ControlRequest {
    pub command: Command,
    pub reply: oneshot::Sender<Reply>,
}

/// The bearer token of `[control] token_file`: its first line, trimmed. The file must not be
/// readable by others (errors name `control.token_file`).
pub fn load_token(cfg: &ControlConfig) -> anyhow::Result<Option<String>> {
    cfg.token_file
        .as_deref()
        .map(|p| load_token_file(p, "control.token_file"))
        .transpose()
}

/// A bearer token file's first line, trimmed: at least 16 characters, the file not readable
/// by others (errors name `field`: `control.token_file`, `live.token_file`).
pub fn load_token_file(path: &Path, field: &str) -> anyhow::Result<String> {
    let meta = std::fs::metadata(path).with_context(|| format!("{field}: {}", path.display()))?;
    anyhow::ensure!(
        meta.permissions().mode() & 0o004 == 0,
        "{field}: {} is readable by every user (chmod 0600 or 0640)",
        path.display()
    );
    let text =
        std::fs::read_to_string(path).with_context(|| format!("{field}: {}", path.display()))?;
    let token = text.lines().next().unwrap_or("").trim().to_string();
    anyhow::ensure!(
        token.len() >= 16,
        "{field}: {} must hold a token of at least 16 characters on its first line",
        path.display()
    );
    Ok(token)
}

/// The gid of group `name` (a number, or a name from `/etc/group`).
fn group_gid(name: &str) -> anyhow::Result<u32> {
    if let Ok(gid) = name.parse::<u32>() {
        return Ok(gid);
    }
    let groups = std::fs::read_to_string("/etc/group").context("control.group: /etc/group")?;
    groups
        .lines()
        .filter_map(|l| {
            let mut f = l.split(':');
            let n = f.next()?;
            let gid = f.nth(1)?.parse::<u32>().ok()?;
            (n == name).then_some(gid)
        })
        .next()
        .with_context(|| format!("control.group: no group {name:?} in /etc/group"))
}

/// Who may use the Unix socket.
#[derive(Debug, Clone, Copy)]
struct Access {
    daemon_uid: u32,
    socket_gid: u32,
}

impl Access {
    /// Root, the daemon's user, or a member (primary or supplementary) of the socket's group.
    fn check(&self, uid: u32, gid: u32, pid: Option<i32>) -> Result<(), String> {
        if uid == 0 || uid == self.daemon_uid || gid == self.socket_gid {
            return Ok(());
        }
        if pid.is_some_and(|p| supplementary_groups(p).contains(&self.socket_gid)) {
            return Ok(());
        }
        Err(format!(
            "permission denied: uid {uid} is neither root, the daemon's user (uid {}) nor in the \
             socket's group (gid {})",
            self.daemon_uid, self.socket_gid
        ))
    }
}

/// A process's supplementary groups (`Groups:` in `/proc/<pid>/status`; empty if unreadable).
fn supplementary_groups(pid: i32) -> Vec<u32> {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|s| {
            s.lines().find_map(|l| l.strip_prefix("Groups:")).map(|g| {
                g.split_whitespace()
                    .filter_map(|n| n.parse().ok())
                    .collect()
            })
        })
        .unwrap_or_default()
}

/// The running control server; [`ControlServer::stop`] (or dropping it) ends its tasks and
/// removes the socket file.
pub struct ControlServer {
    tasks: JoinSet<()>,
    socket: Option<PathBuf>,
    tcp_addr: Option<SocketAddr>,
}

/// What every connection needs.
#[derive(Clone)]
struct Serve {
    tx: mpsc::Sender<ControlRequest>,
    /// TCP: the bearer token every request must carry.
    token: Option<Arc<str>>,
    read_timeout: Duration,
}

impl ControlServer {
    /// Bind the configured socket and listener and serve them (inside a tokio runtime). A
    /// stale socket file is removed (only a socket, and only when no daemon answers on it).
    pub fn start(
        cfg: &ControlConfig,
        token: Option<String>,
        tx: mpsc::Sender<ControlRequest>,
    ) -> anyhow::Result<ControlServer> {
        let mut server = ControlServer {
            tasks: JoinSet::new(),
            socket: None,
            tcp_addr: None,
        };
        let limit = Arc::new(Semaphore::new(cfg.max_connections));
        let read_timeout = Duration::from_secs_f64(cfg.read_timeout_s);
        if let Some(path) = &cfg.socket {
            let listener = bind_socket(path)?;
            server.socket = Some(path.clone());
            // SAFETY: plain getters.
            let (uid, gid) = unsafe { (libc::geteuid(), libc::getegid()) };
            let socket_gid = match &cfg.group {
                Some(g) => {
                    let gid = group_gid(g)?;
                    std::os::unix::fs::chown(path, None, Some(gid)).with_context(|| {
                        format!("control.group: chown {} to group {g}", path.display())
                    })?;
                    gid
                }
                None => gid,
            };
            let access = Access {
                daemon_uid: uid,
                socket_gid,
            };
            let serve = Serve {
                tx: tx.clone(),
                token: None,
                read_timeout,
            };
            server
                .tasks
                .spawn(accept_unix(listener, access, serve, limit.clone()));
            tracing::info!(socket = %path.display(), "control socket open (springride ctl)");
        }
        if let Some(addr) = &cfg.tcp {
            let token = token.context("control.token_file: the TCP listener needs a token")?;
            let std_listener = std::net::TcpListener::bind(addr)
                .with_context(|| format!("control.tcp: binding {addr}"))?;
            std_listener.set_nonblocking(true)?;
            let listener = tokio::net::TcpListener::from_std(std_listener)?;
            server.tcp_addr = Some(listener.local_addr()?);
            let serve = Serve {
                tx,
                token: Some(Arc::from(token)),
                read_timeout,
            };
            server.tasks.spawn(accept_tcp(listener, serve, limit));
            tracing::info!(addr = %server.tcp_addr.unwrap_or_else(|| ([0, 0, 0, 0], 0).into()), "control TCP listener open (token required)");
        }
        Ok(server)
    }

    /// The TCP listener's address (its port when `tcp` asked for port 0).
    pub fn tcp_addr(&self) -> Option<SocketAddr> {
        self.tcp_addr
    }

    /// End every connection and listener and remove the socket file.
    pub fn stop(self) {
        drop(self);
    }
}

impl Drop for ControlServer {
    fn drop(&mut self) {
        self.tasks.abort_all();
        if let Some(p) = self.socket.take() {
            if std::fs::symlink_metadata(&p).is_ok_and(|m| m.file_type().is_socket()) {
                let _ = std::fs::remove_file(&p);
            }
        }
    }
}

/// Bind `path` with mode [`SOCKET_MODE`], removing a stale socket first.
fn bind_socket(path: &Path) -> anyhow::Result<tokio::net::UnixListener> {
    match std::fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_socket() => {
            anyhow::ensure!(
                std::os::unix::net::UnixStream::connect(path).is_err(),
                "control.socket: {} is in use (another springride running?)",
                path.display()
            );
            std::fs::remove_file(path)
                .with_context(|| format!("control.socket: removing stale {}", path.display()))?;
        }
        Ok(_) => anyhow::bail!(
            "control.socket: {} exists and is not a socket (not removed)",
            path.display()
        ),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => {
            return Err(anyhow::Error::new(e).context(format!("control.socket: {}", path.display())))
        }
    }
    let listener = tokio::net::UnixListener::bind(path)
        .with_context(|| format!("control.socket: binding {}", path.display()))?;
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(SOCKET_MODE))
        .with_context(|| format!("control.socket: chmod {}", path.display()))?;
    Ok(listener)
}

/// Answer `msg` as an error and close (a refused or surplus connection).
async fn refuse<S: AsyncWrite + Unpin>(mut stream: S, msg: String) {
    let line = reply_line(None, &Err(msg));
    let _ = tokio::time::timeout(WRITE_TIMEOUT, stream.write_all(line.as_bytes())).await;
    let _ = stream.shutdown().await;
}

/// Reap finished connection tasks.
fn reap(conns: &mut JoinSet<()>) {
    while conns.try_join_next().is_some() {}
}

async fn accept_unix(
    listener: tokio::net::UnixListener,
    access: Access,
    serve: Serve,
    limit: Arc<Semaphore>,
) {
    let mut conns = JoinSet::new();
    loop {
        let stream = match listener.accept().await {
            Ok((s, _)) => s,
            Err(e) => {
                tracing::warn!("control socket: accept: {e}");
                tokio::time::sleep(Duration::from_millis(100)).await;
                continue;
            }
        };
        reap(&mut conns);
        let cred = stream.peer_cred();
        let allowed = match &cred {
            Ok(c) => access.check(c.uid(), c.gid(), c.pid()),
            Err(e) => Err(format!("permission denied: no peer credentials ({e})")),
        };
        if let Err(msg) = allowed {
            tracing::warn!(peer = ?cred.ok(), "control socket: refused: {msg}");
            conns.spawn(refuse(stream, msg));
            continue;
        }
        let Ok(permit) = limit.clone().try_acquire_owned() else {
            tracing::warn!("control socket: too many connections: refused");
            conns.spawn(refuse(stream, "too many control connections".into()));
            continue;
        };
        let peer = cred.map_or_else(|_| "?".into(), |c| format!("uid {}", c.uid()));
        let s = serve.clone();
        conns.spawn(async move {
            s.connection(stream, peer).await;
            drop(permit);
        });
    }
}

async fn accept_tcp(listener: tokio::net::TcpListener, serve: Serve, limit: Arc<Semaphore>) {
    let mut conns = JoinSet::new();
    loop {
        let (stream, addr) = match listener.accept().await {
            Ok(s) => s,
            Err(e) => {
                tracing::warn!("control TCP: accept: {e}");
                tokio::time::sleep(Duration::from_millis(100)).await;
                continue;
            }
        };
        reap(&mut conns);
        let Ok(permit) = limit.clone().try_acquire_owned() else {
            tracing::warn!(%addr, "control TCP: too many connections: refused");
            conns.spawn(refuse(stream, "too many control connections".into()));
            continue;
        };
        let s = serve.clone();
        conns.spawn(async move {
            s.connection(stream, addr.to_string()).await;
            drop(permit);
        });
    }
}

/// A token bucket: `RATE_PER_S` per second, at most `RATE_BURST` saved.
struct Bucket {
    tokens: f64,
    at: Instant,
}

impl Bucket {
    fn new() -> Self {
        Bucket {
            tokens: RATE_BURST,
            at: Instant::now(),
        }
    }

    fn take(&mut self) -> bool {
        let now = Instant::now();
        let dt = now.duration_since(self.at).as_secs_f64();
        self.at = now;
        self.tokens = (self.tokens + dt * RATE_PER_S).min(RATE_BURST);
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            false
        }
    }
}

/// Why a connection is closed after a reply.
enum After {
    KeepOpen,
    Close,
}

impl Serve {
    /// Serve one connection until it closes, errs, times out or must be closed.
    async fn connection<S: AsyncRead + AsyncWrite + Unpin>(&self, mut stream: S, peer: String) {
        let mut dec = RequestDecoder::new();
        let mut bucket = Bucket::new();
        let mut buf = vec![0u8; MAX_LINE_BYTES];
        let (mut off, mut n) = (0usize, 0usize);
        loop {
            let (id, reply, after) = match dec.poll() {
                RequestStep::Request(req) => {
                    let id = req.id;
                    let (reply, after) = self.answer(req, &mut bucket, &peer).await;
                    (id, reply, after)
                }
                RequestStep::Error(e) => {
                    let after = if e.is_fatal() {
                        tracing::warn!(%peer, "control: {e}: closing the connection");
                        After::Close
                    } else {
                        After::KeepOpen
                    };
                    (e.id(), Err(e.to_string()), after)
                }
                RequestStep::End => return,
                RequestStep::NeedData => {
                    if off < n {
                        off += dec.push(&buf[off..n]);
                        continue;
                    }
                    let wait = if dec.has_partial_line() {
                        self.read_timeout
                    } else {
                        self.read_timeout * 10
                    };
                    match tokio::time::timeout(wait, stream.read(&mut buf)).await {
                        Ok(Ok(0)) => dec.finish(),
                        Ok(Ok(got)) => (off, n) = (0, got),
                        Ok(Err(_)) => return,
                        Err(_) => {
                            tracing::info!(%peer, timeout_s = wait.as_secs_f64(), "control: no complete request in time: closing the connection");
                            return;
                        }
                    }
                    continue;
                }
            };
            let line = reply_line(id, &reply);
            match tokio::time::timeout(WRITE_TIMEOUT, stream.write_all(line.as_bytes())).await {
                Ok(Ok(())) => {}
                _ => {
                    tracing::info!(%peer, "control: the reply was not taken: closing the connection");
                    return;
                }
            }
            if let After::Close = after {
                let _ = tokio::time::timeout(WRITE_TIMEOUT, stream.shutdown()).await;
                return;
            }
        }
    }

    /// Check the token and the rate, hand the command to the daemon, wait for its answer.
    async fn answer(&self, req: Request, bucket: &mut Bucket, peer: &str) -> (Reply, After) {
        if let Err(why) = check_token(self.token.as_deref(), req.token.as_deref()) {
            tracing::warn!(%peer, "control TCP: {why}: closing the connection");
            return (Err(format!("permission denied: {why}")), After::Close);
        }
        if !bucket.take() {
            return (
                Err(format!(
                    "rate limit: at most {RATE_PER_S} requests/s (bursts of {RATE_BURST})"
                )),
                After::KeepOpen,
            );
        }
        let name = req.command.name();
        let rx = match submit(&self.tx, req.command) {
            Ok(rx) => rx,
            Err(msg) => return (Err(msg), After::KeepOpen),
        };
        let reply = await_answer(rx).await;
        tracing::info!(%peer, cmd = name, ok = reply.is_ok(), "control request");
        (reply, After::KeepOpen)
    }
}

/// The bearer-token check (constant time): `Err` says why not.
fn check_token(want: Option<&str>, given: Option<&str>) -> Result<(), &'static str> {
    let Some(want) = want else { return Ok(()) };
    match given {
        None => Err("token required"),
        Some(t) if constant_time_eq(t.as_bytes(), want.as_bytes()) => Ok(()),
        Some(_) => Err("wrong token"),
    }
}

/// Hand `command` to the daemon's loop without waiting (`try_send`: a full queue is an error,
/// never a wait); its answer comes on the receiver ([`await_answer`]).
pub fn submit(
    tx: &mpsc::Sender<ControlRequest>,
    command: Command,
) -> Result<oneshot::Receiver<Reply>, String> {
    let (reply, rx) = oneshot::channel();
    tx.try_send(ControlRequest { command, reply })
        .map_err(|e| match e {
            mpsc::error::TrySendError::Full(_) => "the daemon is busy; try again".to_string(),
            mpsc::error::TrySendError::Closed(_) => "the daemon is stopping".to_string(),
        })?;
    Ok(rx)
}

/// The daemon's answer, or an error after [`ANSWER_TIMEOUT`] or when it stops.
pub async fn await_answer(rx: oneshot::Receiver<Reply>) -> Reply {
    match tokio::time::timeout(ANSWER_TIMEOUT, rx).await {
        Ok(Ok(r)) => r,
        Ok(Err(_)) => Err("the daemon is stopping".into()),
        Err(_) => Err(format!(
            "the daemon did not answer within {} s",
            ANSWER_TIMEOUT.as_secs()
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn access_allows_root_the_daemon_and_the_group_only() {
        let a = Access {
            daemon_uid: 1000,
            socket_gid: 2000,
        };
        assert!(a.check(0, 5, None).is_ok());
        assert!(a.check(1000, 5, None).is_ok());
        assert!(a.check(1234, 2000, None).is_ok());
        let e = a.check(65534, 65534, None).unwrap_err();
        assert!(e.contains("uid 65534"), "{e}");
    }

    #[test]
    fn the_bucket_allows_a_burst_then_the_rate() {
        let mut b = Bucket::new();
        let n = (0..100).filter(|_| b.take()).count();
        assert!((40..=41).contains(&n), "{n}");
    }

    #[test]
    fn groups_are_names_or_numbers() {
        assert_eq!(group_gid("0").unwrap(), 0);
        assert_eq!(group_gid("root").unwrap(), 0);
        assert!(group_gid("no-such-group-here")
            .unwrap_err()
            .to_string()
            .contains("control.group"));
    }
}
