//! The distributor: every result of the pipeline to every subscribed client's bounded
//! queue (a full queue loses that client's frame, counted), with the patches around its
//! corners for the clients that asked, and a notice to all when a core is taken out of
//! the pool.

use std::sync::atomic::Ordering;
use std::sync::Arc;

use crate::protocol::{self, code, FrameMsg, Message, PatchesMsg};
use crate::result::FrameResult;
use crate::scheduler::Results;

use super::client::{Charged, ClientSlot, Outgoing};
use super::Shared;

/// Runs until the results end (the pipeline has stopped).
pub(super) fn spawn(results: Results, sh: Arc<Shared>) -> tokio::task::JoinHandle<()> {
    tokio::spawn(async move {
        let mut retired = 0usize;
        let mut oversize = std::collections::HashSet::new();
        while let Some(r) = results.recv_async().await {
            to_ring(&r, &sh, &mut oversize);
            to_subscribers(&r, &sh);
            retired = tell_retired(&sh, retired);
        }
    })
}

/// A frame's pixels into its camera's ring, before its Frame message goes out (so that a
/// client that reads the message finds the frame). A frame larger than a slot is left
/// out, logged once per camera.
fn to_ring(r: &FrameResult, sh: &Shared, oversize: &mut std::collections::HashSet<u32>) {
    let (Some(frame), Some(Ok(ring))) = (&r.frame, sh.rings.get(&r.camera)) else {
        return;
    };
    match ring.write(r.seq, r.capture_ns(), r.clock(), frame) {
        Ok(true) => {}
        Ok(false) => {
            if oversize.insert(r.camera) {
                log::warn!(
                    "camera {}: a {}x{} frame is larger than a ring slot \
                     (service.ring_frame_bytes = {}): left out of the ring",
                    r.camera,
                    frame.width,
                    frame.height,
                    ring.shape().frame_bytes
                );
            }
        }
        Err(e) => log::warn!("camera {}: frame ring: {e}", r.camera),
    }
}

/// One result, encoded once, to each client subscribed to its camera; a client that asked
/// for patches gets the Frame and its Patches as one queued item (both or neither).
fn to_subscribers(r: &FrameResult, sh: &Shared) {
    let msg = FrameMsg::from_result(r);
    let bytes = Arc::new(protocol::encode(&Message::Frame(msg.clone())));
    // Encoded once per patch size asked for.
    let mut with_patches: Vec<(u8, Arc<Vec<u8>>)> = Vec::new();
    let clients: Vec<Arc<ClientSlot>> = sh
        .clients
        .lock()
        .expect("clients")
        .values()
        .cloned()
        .collect();
    for c in clients {
        let want = match &*c.subs.lock().expect("subs") {
            None => false,
            Some(s) => s.is_empty() || s.contains(&r.camera),
        };
        if !want {
            continue;
        }
        let size = c.patch.load(Ordering::Relaxed);
        let item = match (&r.frame, size) {
            (Some(frame), 1..) if !msg.corners.is_empty() => {
                match with_patches.iter().find(|(s, _)| *s == size) {
                    Some((_, b)) => b.clone(),
                    None => {
                        let p = PatchesMsg::cut(
                            msg.camera,
                            msg.seq,
                            size,
                            (frame.width, frame.height, &frame.pixels),
                            msg.corners.iter().map(|c| (c.0 as f64, c.1 as f64)),
                        );
                        let mut b = (*bytes).clone();
                        b.extend_from_slice(&protocol::encode(&Message::Patches(p)));
                        let b = Arc::new(b);
                        with_patches.push((size, b.clone()));
                        b
                    }
                }
            }
            _ => bytes.clone(),
        };
        let queued = Charged::new(item, &c.queued_bytes, sh)
            .is_some_and(|f| c.frames.try_send(Outgoing::Frame(f)).is_ok());
        if !queued {
            c.counts.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// Tells every client when more cores than `retired` have been taken out of the pool;
/// the count now.
fn tell_retired(sh: &Shared, retired: usize) -> usize {
    let st = sh.handle.stats();
    let now_retired: Vec<_> = st.cores.iter().filter(|c| c.retired.is_some()).collect();
    if now_retired.len() <= retired {
        return retired;
    }
    let msg = Message::Error {
        code: code::CORE_RETIRED,
        message: format!(
            "{} of {} cores taken out of the pool: {}",
            now_retired.len(),
            st.cores.len(),
            now_retired
                .iter()
                .map(|c| format!("core {}: {}", c.id, c.retired.as_deref().unwrap_or("")))
                .collect::<Vec<_>>()
                .join("; ")
        ),
    };
    sh.tell_all(&msg);
    now_retired.len()
}
