//! The distributor: every result of the pipeline to every subscribed client's bounded
//! queue (a full queue loses that client's frame, counted), and a notice to all when a
//! core is taken out of the pool.

use std::sync::atomic::Ordering;
use std::sync::Arc;

use crate::protocol::{self, code, FrameMsg, Message};
use crate::result::FrameResult;
use crate::scheduler::Results;

use super::client::{Charged, ClientSlot, Outgoing};
use super::Shared;

/// Runs until the results end (the pipeline has stopped).
pub(super) fn spawn(results: Results, sh: Arc<Shared>) -> tokio::task::JoinHandle<()> {
    tokio::spawn(async move {
        let mut retired = 0usize;
        while let Some(r) = results.recv_async().await {
            to_subscribers(&r, &sh);
            retired = tell_retired(&sh, retired);
        }
    })
}

/// One result, encoded once, to each client subscribed to its camera.
fn to_subscribers(r: &FrameResult, sh: &Shared) {
    let bytes = Arc::new(protocol::encode(&Message::Frame(FrameMsg::from_result(r))));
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
        let queued = Charged::new(bytes.clone(), &c.queued_bytes, sh)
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
