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

use std::path::Path;

use tokio::io::{AsyncRead, AsyncWrite, AsyncWriteExt};

use crate::protocol::{self, CameraInfo, Message, MessageReader, ReadError};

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
}

/// A connection to `harrier serve`.
pub struct Client {
    rd: Rd,
    reader: MessageReader,
    wr: Wr,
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
        let (r, w) = tokio::io::split(s);
        Self::hello(Box::new(r), Box::new(w), name, None).await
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
    /// (under a timeout, say): nothing read is lost.
    pub async fn next(&mut self) -> Result<Option<Message>, ClientError> {
        Ok(self.reader.next(&mut self.rd).await?)
    }

    /// Says goodbye and closes.
    pub async fn bye(mut self) -> Result<(), ClientError> {
        self.send(&Message::Bye).await?;
        self.wr.shutdown().await?;
        Ok(())
    }
}
