//! The listening sockets: binding (the socket file, its lock, its mode and group; TCP on
//! loopback) and the accept loop for both.

use super::*;

/// The bound sockets (bind first, then [`run`]: a test learns the TCP port this way).
/// Dropping them removes the socket file (if it is still the one bound).
#[derive(Debug)]
pub struct Listeners {
    pub(super) unix: Option<(UnixListener, SocketFile)>,
    pub(super) tcp: Option<TcpListener>,
    pub(super) token: Option<String>,
}

/// A bound socket's file, removed on drop if it is still that socket (same inode); and the
/// lock beside it, held while the socket lives.
#[derive(Debug)]
pub(super) struct SocketFile {
    pub(super) path: PathBuf,
    pub(super) ino: Option<(u64, u64)>,
    pub(super) _lock: nix::fcntl::Flock<std::fs::File>,
}

/// The lock file beside a socket: `<socket>.lock`.
pub(super) fn lock_path(socket: &std::path::Path) -> PathBuf {
    let mut p = socket.as_os_str().to_owned();
    p.push(".lock");
    PathBuf::from(p)
}

impl Drop for SocketFile {
    fn drop(&mut self) {
        use std::os::unix::fs::MetadataExt;
        if let Ok(m) = std::fs::symlink_metadata(&self.path) {
            if Some((m.dev(), m.ino())) == self.ino {
                let _ = std::fs::remove_file(&self.path);
            }
        }
    }
}

impl Listeners {
    /// Binds what the configuration asks for. A stale socket file is replaced; anything
    /// else at the path (a file, a symlink, a live socket) is refused.
    pub async fn bind(cfg: &ServiceConfig) -> Result<Listeners, ServiceError> {
        let mut l = Listeners {
            unix: None,
            tcp: None,
            token: cfg.tcp_token()?,
        };
        // TCP first: a failure there leaves no socket file behind.
        if let Some(addr) = cfg.service.tcp {
            l.tcp = Some(
                TcpListener::bind(addr)
                    .await
                    .map_err(|source| ServiceError::Listen {
                        what: addr.to_string(),
                        source,
                    })?,
            );
        }
        let path = &cfg.service.socket;
        if !path.as_os_str().is_empty() {
            let what = path.display().to_string();
            let err = |source| ServiceError::Listen {
                what: what.clone(),
                source,
            };
            let refuse =
                |why: &str| err(std::io::Error::new(std::io::ErrorKind::AlreadyExists, why));
            if let Some(dir) = path.parent() {
                if !dir.as_os_str().is_empty() && !dir.exists() {
                    std::fs::create_dir_all(dir).map_err(err)?;
                }
            }
            // One server per socket: the lock beside it, held for the socket's life.
            let lock = lock_path(path);
            let lock_file = std::fs::OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(&lock)
                .or_else(|_| std::fs::File::open(&lock))
                .map_err(|source| ServiceError::Listen {
                    what: lock.display().to_string(),
                    source,
                })?;
            let lock =
                nix::fcntl::Flock::lock(lock_file, nix::fcntl::FlockArg::LockExclusiveNonblock)
                    .map_err(|(_, e)| {
                        err(std::io::Error::new(
                            std::io::ErrorKind::AddrInUse,
                            format!(
                                "another harrier serve holds {} ({e})",
                                lock_path(path).display()
                            ),
                        ))
                    })?;
            if let Ok(m) = std::fs::symlink_metadata(path) {
                use std::os::unix::fs::FileTypeExt;
                if !m.file_type().is_socket() {
                    return Err(refuse(
                        "the path exists and is not a socket; refusing to replace it",
                    ));
                }
                // Only a refused connection means nobody serves there; any other answer
                // (it accepts, EACCES: another user's live socket) leaves it alone.
                match std::os::unix::net::UnixStream::connect(path) {
                    Ok(_) => {
                        return Err(err(std::io::Error::new(
                            std::io::ErrorKind::AddrInUse,
                            "another server is listening there",
                        )))
                    }
                    Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => {}
                    Err(e) => {
                        return Err(err(std::io::Error::new(
                            e.kind(),
                            format!("a socket is there and connecting to it fails ({e}); it may be live, refusing to replace it"),
                        )))
                    }
                }
                std::fs::remove_file(path).map_err(err)?;
            }
            let mode = cfg.socket_mode()?;
            let gid = cfg.socket_gid()?;
            if mode & 0o002 != 0 {
                log::warn!(
                    "service.socket_mode = {:?} is world-writable: every local user can connect to {}",
                    cfg.service.socket_mode,
                    path.display()
                );
            }
            // The socket is created owner-only (no window in which anyone may connect):
            // the umask is narrowed around the bind, the group set, then the final mode.
            use nix::sys::stat::{umask, Mode};
            let old = umask(Mode::from_bits_truncate(0o077));
            let bound = UnixListener::bind(path);
            umask(old);
            let ul = bound.map_err(err)?;
            use std::os::unix::fs::{MetadataExt, PermissionsExt};
            let file = SocketFile {
                path: path.clone(),
                ino: std::fs::symlink_metadata(path)
                    .ok()
                    .map(|m| (m.dev(), m.ino())),
                _lock: lock,
            };
            if let Some(g) = gid {
                std::os::unix::fs::lchown(path, None, Some(g)).map_err(err)?;
            }
            std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode)).map_err(err)?;
            l.unix = Some((ul, file));
        }
        if l.unix.is_none() && l.tcp.is_none() {
            return Err(ServiceError::Config(crate::config::ConfigError::Invalid(
                "neither service.socket nor service.tcp is set".into(),
            )));
        }
        Ok(l)
    }

    /// The TCP address, if listening on TCP.
    pub fn tcp_addr(&self) -> Option<std::net::SocketAddr> {
        self.tcp.as_ref().and_then(|t| t.local_addr().ok())
    }
}

/// A listening socket: Unix or TCP, one accept loop for both.
pub(super) trait Listener: Send + 'static {
    type Stream: AsyncRead + AsyncWrite + Send + 'static;
    fn accept_stream(&self) -> impl Future<Output = std::io::Result<(Self::Stream, Peer)>> + Send;
    /// Writes what fits without waiting (a refusal to a client over the limit).
    fn try_write(s: &Self::Stream, b: &[u8]);
    /// The socket's descriptor where file descriptors can be passed on it (Unix).
    fn fd_passing(s: &Self::Stream) -> Option<std::os::fd::RawFd>;
}

impl Listener for UnixListener {
    type Stream = tokio::net::UnixStream;
    async fn accept_stream(&self) -> std::io::Result<(Self::Stream, Peer)> {
        let (s, _) = self.accept().await?;
        let peer = match s.peer_cred() {
            Ok(c) => Peer::Unix {
                uid: c.uid(),
                gid: c.gid(),
                pid: c.pid(),
            },
            Err(_) => Peer::Unknown,
        };
        Ok((s, peer))
    }
    fn try_write(s: &Self::Stream, b: &[u8]) {
        let _ = s.try_write(b);
    }
    fn fd_passing(s: &Self::Stream) -> Option<std::os::fd::RawFd> {
        use std::os::fd::AsRawFd;
        Some(s.as_raw_fd())
    }
}

impl Listener for TcpListener {
    type Stream = tokio::net::TcpStream;
    async fn accept_stream(&self) -> std::io::Result<(Self::Stream, Peer)> {
        let (s, a) = self.accept().await?;
        let _ = s.set_nodelay(true); // frame messages are small and latency matters
        Ok((s, Peer::Tcp(a)))
    }
    fn try_write(s: &Self::Stream, b: &[u8]) {
        let _ = s.try_write(b);
    }
    fn fd_passing(_: &Self::Stream) -> Option<std::os::fd::RawFd> {
        None
    }
}

/// Takes clients until `stop` changes, then waits for the ones it took to finish.
/// Finished clients are reaped as they end; accept errors (out of file descriptors, say)
/// back off, with one log line per burst.
pub(super) async fn accept_clients<L: Listener>(
    listener: L,
    sh: Arc<Shared>,
    mut stop: watch::Receiver<bool>,
) {
    let mut conns = tokio::task::JoinSet::new();
    let mut errors = 0u64;
    let mut backoff = Duration::from_millis(10);
    loop {
        tokio::select! {
            _ = stop.changed() => break,
            Some(_) = conns.join_next(), if !conns.is_empty() => {}
            a = listener.accept_stream() => match a {
                Ok((s, peer)) => {
                    if errors > 0 {
                        log::warn!("accept works again after {errors} errors");
                        errors = 0;
                        backoff = Duration::from_millis(10);
                    }
                    match admit(&sh, peer) {
                        Ok(slot) => {
                            let (sh, stop) = (sh.clone(), stop.clone());
                            let sock = L::fd_passing(&s);
                            conns.spawn(async move {
                                client(s, peer, sock, sh, stop).await;
                                drop(slot);
                            });
                        }
                        Err(why) => {
                            log::debug!("a client ({peer}) refused: {why}");
                            L::try_write(&s, &protocol::encode(&Message::Error {
                                code: code::BUSY,
                                message: why,
                            }));
                        }
                    }
                }
                Err(e) => {
                    if errors == 0 {
                        log::warn!("accept: {e}; backing off (further errors not logged until it works)");
                    }
                    errors += 1;
                    tokio::select! {
                        _ = stop.changed() => break,
                        _ = tokio::time::sleep(backoff) => {}
                    }
                    backoff = (backoff * 2).min(Duration::from_secs(1));
                }
            },
        }
    }
    while conns.join_next().await.is_some() {}
}
