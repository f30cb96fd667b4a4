//! Files passed on the Unix socket (SCM_RIGHTS, the Ring message's frame ring): the
//! client's reading side, which reads with `recvmsg` and keeps each file that comes with
//! the bytes it reads, in order. A plain `read` would close them.

use std::collections::VecDeque;
use std::io;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};
use std::pin::Pin;
use std::sync::{Arc, Mutex};
use std::task::{ready, Context, Poll};

use nix::sys::socket::{recvmsg, ControlMessageOwned, MsgFlags};
use tokio::io::{AsyncRead, Interest, ReadBuf};
use tokio::net::unix::OwnedReadHalf;

/// The most files one read takes (a Ring message brings one).
const MAX_FILES: usize = 4;

/// A Unix socket's reading half that keeps the files passed with its bytes.
#[derive(Debug)]
pub struct FdReader {
    half: OwnedReadHalf,
    fds: Arc<Mutex<VecDeque<OwnedFd>>>,
}

impl FdReader {
    /// Reads `half`, putting each file that comes into `fds`.
    pub fn new(half: OwnedReadHalf, fds: Arc<Mutex<VecDeque<OwnedFd>>>) -> Self {
        FdReader { half, fds }
    }
}

impl AsyncRead for FdReader {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        let this = self.get_mut();
        let stream: &tokio::net::UnixStream = this.half.as_ref();
        loop {
            ready!(stream.poll_read_ready(cx))?;
            let unfilled = buf.initialize_unfilled();
            match stream.try_io(Interest::READABLE, || {
                recv(stream.as_raw_fd(), unfilled, &this.fds)
            }) {
                Ok(n) => {
                    buf.advance(n);
                    return Poll::Ready(Ok(()));
                }
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => continue,
                Err(e) => return Poll::Ready(Err(e)),
            }
        }
    }
}

/// One `recvmsg`: the bytes into `buf`, the files passed with them into `fds`.
fn recv(sock: RawFd, buf: &mut [u8], fds: &Mutex<VecDeque<OwnedFd>>) -> io::Result<usize> {
    let mut space = nix::cmsg_space!([RawFd; MAX_FILES]);
    let mut iov = [io::IoSliceMut::new(buf)];
    let msg = recvmsg::<()>(
        sock,
        &mut iov,
        Some(&mut space),
        MsgFlags::MSG_CMSG_CLOEXEC | MsgFlags::MSG_DONTWAIT,
    )
    .map_err(io::Error::from)?;
    let n = msg.bytes;
    if msg.flags.contains(MsgFlags::MSG_CTRUNC) {
        log::warn!("more than {MAX_FILES} files came with one read: the kernel closed the rest");
    }
    let mut got = fds.lock().unwrap_or_else(|p| p.into_inner());
    for c in msg.cmsgs()? {
        if let ControlMessageOwned::ScmRights(raw) = c {
            for fd in raw {
                // SAFETY: the kernel installed `fd` in this process's table for this
                // message (SCM_RIGHTS); nothing else knows it, so the OwnedFd made here is
                // its one owner and closes it.
                got.push_back(unsafe { OwnedFd::from_raw_fd(fd) });
            }
        }
    }
    Ok(n)
}
