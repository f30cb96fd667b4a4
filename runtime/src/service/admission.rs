//! Who may connect: the peer (uid or address), its slots among `max_clients` (per uid,
//! per address, those kept for the Unix socket) and the TCP token.

use super::*;

/// Who is at the other end of a connection.
#[derive(Debug, Clone, Copy)]
pub(super) enum Peer {
    /// `SO_PEERCRED` of a Unix socket.
    Unix {
        uid: u32,
        gid: u32,
        pid: Option<i32>,
    },
    /// A TCP address.
    Tcp(std::net::SocketAddr),
    /// Not known (the kernel would not say).
    Unknown,
}

impl Peer {
    /// What the per-peer limit counts by: the uid, or the address without its port.
    pub(super) fn key(&self) -> Option<PeerKey> {
        match *self {
            Peer::Unix { uid, .. } => Some(PeerKey::Uid(uid)),
            Peer::Tcp(a) => Some(PeerKey::Ip(a.ip())),
            Peer::Unknown => None,
        }
    }
}

impl std::fmt::Display for Peer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Peer::Unix { uid, gid, pid } => {
                write!(f, "uid {uid} gid {gid}")?;
                if let Some(p) = pid {
                    write!(f, " pid {p}")?;
                }
                Ok(())
            }
            Peer::Tcp(a) => write!(f, "tcp {a}"),
            Peer::Unknown => write!(f, "an unknown peer"),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(super) enum PeerKey {
    Uid(u32),
    Ip(std::net::IpAddr),
}

/// The clients connected: in all, on TCP, per peer.
#[derive(Default)]
pub(super) struct SlotCounts {
    pub(super) total: usize,
    pub(super) tcp: usize,
    pub(super) per_peer: HashMap<PeerKey, usize>,
}

/// The limits of [`SlotCounts`].
#[derive(Debug, Clone, Copy)]
pub(super) struct SlotLimits {
    pub(super) total: usize,
    pub(super) tcp: usize,
    pub(super) per_uid: usize,
    pub(super) per_address: usize,
}

/// One client's slot, given back on drop.
pub(super) struct SlotGuard {
    pub(super) sh: Arc<Shared>,
    pub(super) peer: Peer,
}

impl Drop for SlotGuard {
    fn drop(&mut self) {
        let mut c = self.sh.slots.lock().expect("slots");
        c.total -= 1;
        if matches!(self.peer, Peer::Tcp(_)) {
            c.tcp -= 1;
        }
        if let Some(k) = self.peer.key() {
            if let Some(n) = c.per_peer.get_mut(&k) {
                *n -= 1;
                if *n == 0 {
                    c.per_peer.remove(&k);
                }
            }
        }
    }
}

/// A slot for a new connection from `peer`, or why there is none.
pub(super) fn admit(sh: &Arc<Shared>, peer: Peer) -> Result<SlotGuard, String> {
    let l = sh.limits;
    let mut c = sh.slots.lock().expect("slots");
    if c.total >= l.total {
        return Err(format!("the server has its {} clients; try later", l.total));
    }
    let tcp = matches!(peer, Peer::Tcp(_));
    if tcp && c.tcp >= l.tcp {
        return Err(format!(
            "TCP has its {} clients (the other {} are kept for the Unix socket); try later",
            l.tcp,
            l.total - l.tcp
        ));
    }
    if let Some(k) = peer.key() {
        let max = if tcp { l.per_address } else { l.per_uid };
        let n = c.per_peer.entry(k).or_insert(0);
        if *n >= max {
            return Err(format!("{peer} has its {max} clients already; try later"));
        }
        *n += 1;
    }
    c.total += 1;
    if tcp {
        c.tcp += 1;
    }
    Ok(SlotGuard {
        sh: sh.clone(),
        peer,
    })
}

/// Equal bytes, in time that depends only on their lengths (a token is not guessed a
/// byte at a time).
pub(super) fn same_token(given: &[u8], want: &[u8]) -> bool {
    let mut diff = (given.len() != want.len()) as u8;
    for (i, w) in want.iter().enumerate() {
        diff |= w ^ given.get(i).copied().unwrap_or(!w);
    }
    std::hint::black_box(diff) == 0
}
