//! A Rust client of the feature service.
//!
//! ```no_run
//! # async fn demo() -> Result<(), harrier_runtime::client::ClientError> {
//! use harrier_runtime::client::Client;
//! use harrier_runtime::protocol::Message;
//!
//! let mut c = Client::connect_unix("/run/harrier/harrier.sock", "my-vo").await?;
//! c.subscribe(&[]).await?; // every camera
//! while let Some(msg) = c.next().await? {
//!     match msg {
//!         Message::Frame(f) => println!("camera {} frame {}: {} corners", f.camera, f.seq, f.corners.len()),
//!         Message::Shutdown { .. } => break,
//!         _ => {}
//!     }
//! }
//! # Ok(()) }
//! ```

use std::collections::VecDeque;
use std::os::fd::OwnedFd;
use std::path::Path;
use std::sync::{Arc, Mutex};

use tokio::io::{AsyncRead, AsyncWrite, AsyncWriteExt};

use crate::protocol::{self, CameraInfo, Message, MessageReader, ReadError};
use crate::ring::{FrameRing, RingError};

type Rd = Box<dyn AsyncRead + Send + Unpin>;
type Wr = Box<dyn AsyncWrite + Send + Unpin>;

/// Why the client failed.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// Could not connect or the connection broke.
    #[error("connection: {0}")]
    Io(#[from] std::io::Error),
    /// The server sent something that is not a message.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// The server refused us.
    #[error("the server said: {message} (code {code})")]
    Refused {
        /// Error code.
        code: u16,
        /// Its message.
        message: String,
    },
    /// The server answered Hello with something other than Welcome.
    #[error("unexpected answer to hello: {0}")]
    Unexpected(String),
    /// The frame ring's file is not a ring, or came without its file.
    #[error(transparent)]
    Ring(#[from] RingError),
}

/// A connection to `harrier serve`.
pub struct Client {
    rd: Rd,
    reader: MessageReader,
    wr: Wr,
    /// Files the server passed (SCM_RIGHTS, the Unix socket), oldest first: one comes with
    /// each Ring message.
    fds: Arc<Mutex<VecDeque<OwnedFd>>>,
    /// Messages read while waiting for another ([`Client::open_ring`]), given first.
    pending: VecDeque<Message>,
    /// The server's name.
    pub server: String,
    /// The cameras it offers.
    pub cameras: Vec<CameraInfo>,
}

impl std::fmt::Debug for Client {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Client")
            .field("server", &self.server)
            .field("cameras", &self.cameras)
            .finish()
    }
}

impl Client {
    /// Connects over a Unix socket and says hello.
    pub async fn connect_unix(path: impl AsRef<Path>, name: &str) -> Result<Client, ClientError> {
        let s = tokio::net::UnixStream::connect(path).await?;
        let (r, w) = s.into_split();
        let fds = Arc::new(Mutex::new(VecDeque::new()));
        let r = crate::protocol::fdpass::FdReader::new(r, fds.clone());
        let mut c = Self::hello(Box::new(r), Box::new(w), name, None).await?;
        c.fds = fds;
        Ok(c)
    }

    /// Connects over TCP and says hello without a token (a server that asks for one
    /// refuses this: see [`Client::connect_tcp_token`]).
    pub async fn connect_tcp(
        addr: std::net::SocketAddr,
        name: &str,
    ) -> Result<Client, ClientError> {
        Self::connect_tcp_inner(addr, name, None).await
    }

    /// Connects over TCP, says hello and gives the token (`service.tcp_token_file`).
    pub async fn connect_tcp_token(
        addr: std::net::SocketAddr,
        name: &str,
        token: &str,
    ) -> Result<Client, ClientError> {
        Self::connect_tcp_inner(addr, name, Some(token)).await
    }

    async fn connect_tcp_inner(
        addr: std::net::SocketAddr,
        name: &str,
        token: Option<&str>,
    ) -> Result<Client, ClientError> {
        let s = tokio::net::TcpStream::connect(addr).await?;
        s.set_nodelay(true)?;
        let (r, w) = tokio::io::split(s);
        Self::hello(Box::new(r), Box::new(w), name, token).await
    }

    async fn hello(
        mut rd: Rd,
        mut wr: Wr,
        name: &str,
        token: Option<&str>,
    ) -> Result<Client, ClientError> {
        let mut b = protocol::encode(&Message::Hello {
            version: protocol::VERSION,
            client: name.into(),
        });
        if let Some(t) = token {
            b.extend(protocol::encode(&Message::Auth { token: t.into() }));
        }
        wr.write_all(&b).await?;
        let mut reader = MessageReader::default();
        match reader.next(&mut rd).await? {
            Some(Message::Welcome {
                server, cameras, ..
            }) => Ok(Client {
                rd,
                reader,
                wr,
                fds: Default::default(),
                pending: VecDeque::new(),
                server,
                cameras,
            }),
            Some(Message::Error { code, message }) => Err(ClientError::Refused { code, message }),
            Some(m) => Err(ClientError::Unexpected(format!("{m:?}"))),
            None => Err(ClientError::Unexpected(
                "the server closed the connection".into(),
            )),
        }
    }

    /// Receives these cameras from now on (empty: every camera).
    pub async fn subscribe(&mut self, cameras: &[u32]) -> Result<(), ClientError> {
        self.send(&Message::Subscribe {
            cameras: cameras.to_vec(),
        })
        .await
    }

    /// Asks for the `size` x `size` pixels around each corner: a Patches message after each
    /// Frame with corners (odd, at most the server's `service.max_patch`; 0 stops them).
    pub async fn request_patches(&mut self, size: u8) -> Result<(), ClientError> {
        self.send(&Message::PatchRequest { size }).await
    }

    /// Asks for a Stats message (it comes among the frames).
    pub async fn request_stats(&mut self) -> Result<(), ClientError> {
        self.send(&Message::StatsRequest).await
    }

    /// Sends any message (tests use it to misbehave).
    pub async fn send(&mut self, m: &Message) -> Result<(), ClientError> {
        protocol::write_message(&mut self.wr, m).await?;
        Ok(())
    }

    /// Sends raw bytes.
    pub async fn send_raw(&mut self, b: &[u8]) -> Result<(), ClientError> {
        self.wr.write_all(b).await?;
        Ok(())
    }

    /// The next message; `None` when the server has closed the connection. Cancel-safe
    /// (under a timeout, say): nothing read is lost. A Ring message that comes here (not
    /// through [`Client::open_ring`]) has its file closed.
    pub async fn next(&mut self) -> Result<Option<Message>, ClientError> {
        if let Some(m) = self.pending.pop_front() {
            return Ok(Some(m));
        }
        let m = self.reader.next(&mut self.rd).await?;
        if let Some(Message::Ring(_)) = m {
            self.take_fd();
        }
        Ok(m)
    }

    fn take_fd(&self) -> Option<OwnedFd> {
        self.fds
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .pop_front()
    }

    /// Asks for `camera`'s frame ring (protocol 3, the Unix socket only) and waits for it:
    /// the pixels of that camera's last frames, read by sequence number
    /// ([`FrameRing::read`]) with no copy through the socket. Messages that come first are
    /// kept for [`Client::next`]; an Error NO_RING (over TCP, no ring kept, an unknown
    /// camera) is [`ClientError::Refused`].
    pub async fn open_ring(&mut self, camera: u32) -> Result<FrameRing, ClientError> {
        self.send(&Message::RingRequest { camera }).await?;
        loop {
            match self.reader.next(&mut self.rd).await? {
                Some(Message::Ring(r)) if r.camera == camera => {
                    let fd = self.take_fd().ok_or_else(|| {
                        RingError::Format("the Ring message came without its file".into())
                    })?;
                    let ring = FrameRing::open(fd)?;
                    let s = ring.shape();
                    if (s.camera, s.slots, s.slot_bytes, s.frame_bytes)
                        != (r.camera, r.slots, r.slot_bytes, r.frame_bytes)
                    {
                        return Err(RingError::Format(format!(
                            "the file's header {s:?} is not the message's {r:?}"
                        ))
                        .into());
                    }
                    return Ok(ring);
                }
                Some(Message::Ring(_)) => {
                    self.take_fd();
                }
                Some(Message::Error {
                    code: protocol::code::NO_RING,
                    message,
                }) => {
                    return Err(ClientError::Refused {
                        code: protocol::code::NO_RING,
                        message,
                    })
                }
                Some(m) => self.pending.push_back(m),
                None => {
                    return Err(ClientError::Unexpected(
                        "the server closed the connection".into(),
                    ))
                }
            }
        }
    }

    /// Says goodbye and closes.
    pub async fn bye(mut self) -> Result<(), ClientError> {
        self.send(&Message::Bye).await?;
        self.wr.shutdown().await?;
        Ok(())
    }
}
