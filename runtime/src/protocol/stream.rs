//! Messages over an async byte stream: a reader bounded by what has arrived, and a writer.

use super::*;

/// Reads one message from an async reader: `Ok(None)` at a clean end of stream. Not
/// cancel-safe (bytes read before a cancellation are lost); keep a [`MessageReader`] for that.
pub async fn read_message<Rd: tokio::io::AsyncRead + Unpin>(
    r: &mut Rd,
) -> Result<Option<Message>, ReadError> {
    MessageReader::default().next(r).await
}

/// Reads messages from a stream into a buffer that grows with the bytes that have arrived
/// (never by what a length prefix claims), so a peer that announces 1 MiB and sends 1 byte
/// costs 1 byte. Cancel-safe: what was read stays buffered for the next call.
#[derive(Debug)]
pub struct MessageReader {
    buf: Vec<u8>,
    limit: usize,
}

impl Default for MessageReader {
    fn default() -> Self {
        Self::with_limit(MAX_MESSAGE)
    }
}

impl MessageReader {
    /// A reader that refuses messages longer than `limit` (at most [`MAX_MESSAGE`]) as soon
    /// as their length prefix has arrived: the server reads clients with
    /// [`MAX_CLIENT_MESSAGE`].
    pub fn with_limit(limit: usize) -> Self {
        MessageReader {
            buf: Vec::new(),
            limit: limit.min(MAX_MESSAGE),
        }
    }

    /// The length prefix's claim, checked against the limit, once it has arrived.
    fn claimed(&self) -> Result<Option<usize>, ProtocolError> {
        if self.buf.len() < 4 {
            return Ok(None);
        }
        let n = check_length(u32::from_le_bytes(self.buf[..4].try_into().expect("4")))?;
        if n > self.limit {
            return Err(ProtocolError::TooLong {
                len: n,
                max: self.limit,
            });
        }
        Ok(Some(n))
    }

    /// The next whole message in the buffer, if there is one (no I/O).
    pub fn try_next(&mut self) -> Result<Option<Message>, ProtocolError> {
        self.claimed()?;
        match decode_framed(&self.buf)? {
            Some((m, used)) => {
                self.buf.drain(..used);
                if self.buf.capacity() > 64 * 1024 && self.buf.len() < 1024 {
                    self.buf.shrink_to(1024);
                }
                Ok(Some(m))
            }
            None => Ok(None),
        }
    }

    /// Bytes of an incomplete message held.
    pub fn buffered(&self) -> usize {
        self.buf.len()
    }

    /// Reads what has arrived (at most the rest of the current message, 64 KiB at a time).
    /// `Ok(false)` at the end of the stream.
    pub async fn fill<Rd: tokio::io::AsyncRead + Unpin>(
        &mut self,
        r: &mut Rd,
    ) -> Result<bool, ReadError> {
        use tokio::io::AsyncReadExt;
        let want = match self.claimed()? {
            None => 4 - self.buf.len(),
            Some(n) => (4 + n).saturating_sub(self.buf.len()).max(1),
        };
        // Room for what is due (more only by the Vec's growth): the buffer is never much
        // larger than what arrived. `read_buf` is cancel-safe.
        self.buf.reserve(want.min(64 * 1024));
        let got = r.read_buf(&mut self.buf).await?;
        Ok(got > 0)
    }

    /// The next message, reading as needed: `Ok(None)` at a clean end of stream (one that
    /// does not cut a message).
    pub async fn next<Rd: tokio::io::AsyncRead + Unpin>(
        &mut self,
        r: &mut Rd,
    ) -> Result<Option<Message>, ReadError> {
        loop {
            if let Some(m) = self.try_next()? {
                return Ok(Some(m));
            }
            if !self.fill(r).await? {
                return if self.buf.is_empty() {
                    Ok(None)
                } else {
                    Err(ReadError::Io(std::io::ErrorKind::UnexpectedEof.into()))
                };
            }
        }
    }
}

/// Writes one message.
pub async fn write_message<Wr: tokio::io::AsyncWrite + Unpin>(
    w: &mut Wr,
    m: &Message,
) -> std::io::Result<()> {
    use tokio::io::AsyncWriteExt;
    w.write_all(&encode(m)).await
}

/// Why a message could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The connection failed.
    #[error("i/o: {0}")]
    Io(#[from] std::io::Error),
    /// The bytes are not a message.
    #[error("protocol: {0}")]
    Protocol(#[from] ProtocolError),
}
