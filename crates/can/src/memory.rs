//! An in-memory CAN bus for tests and simulation: every endpoint receives what the other
//! endpoints send (no loopback to the sender), stamped with the bus's settable clock. Tests
//! can inject frames with explicit times and source errors (link down, bus-off).

use std::collections::VecDeque;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use crate::error::{SinkError, SourceError};
use crate::frame::{Frame, TimedFrame};
use crate::source::{FrameSink, FrameSource, SourceStats};

enum Item {
    Frame(TimedFrame),
    Error(SourceError),
}

#[derive(Default)]
struct State {
    queues: Vec<VecDeque<Item>>,
    now_ns: u64,
    closed: bool,
}

#[derive(Default)]
struct Shared {
    state: Mutex<State>,
    ready: Condvar,
}

/// The bus. Cheap to clone; clones are the same bus.
#[derive(Clone, Default)]
pub struct MemoryBus {
    shared: Arc<Shared>,
}

impl std::fmt::Debug for MemoryBus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("MemoryBus")
    }
}

impl MemoryBus {
    /// An empty bus at time 0.
    pub fn new() -> MemoryBus {
        MemoryBus::default()
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        // A panic while holding the lock cannot leave the queues inconsistent: keep going.
        self.shared.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// A new endpoint (receives frames sent from now on by the others).
    pub fn endpoint(&self) -> MemoryEndpoint {
        let mut s = self.lock();
        s.queues.push(VecDeque::new());
        MemoryEndpoint {
            bus: self.clone(),
            index: s.queues.len() - 1,
            stats: SourceStats {
                link_up: true,
                ..SourceStats::default()
            },
        }
    }

    /// Sets the time, ns, that frames sent through endpoints are stamped with.
    pub fn set_now_ns(&self, t_ns: u64) {
        self.lock().now_ns = t_ns;
    }

    /// Delivers a frame with an explicit time to every endpoint.
    pub fn inject(&self, frame: TimedFrame) {
        let mut s = self.lock();
        for q in &mut s.queues {
            q.push_back(Item::Frame(frame));
        }
        self.shared.ready.notify_all();
    }

    /// Makes an endpoint's next `recv` (after the frames already queued) return `error`.
    pub fn inject_error(&self, endpoint: &MemoryEndpoint, error: SourceError) {
        let mut s = self.lock();
        if let Some(q) = s.queues.get_mut(endpoint.index) {
            q.push_back(Item::Error(error));
        }
        self.shared.ready.notify_all();
    }

    /// Closes the bus: endpoints drain their queues, then get [`SourceError::Ended`].
    pub fn close(&self) {
        self.lock().closed = true;
        self.shared.ready.notify_all();
    }
}

/// One node on a [`MemoryBus`].
#[derive(Debug)]
pub struct MemoryEndpoint {
    bus: MemoryBus,
    index: usize,
    stats: SourceStats,
}

impl FrameSource for MemoryEndpoint {
    fn recv(&mut self, timeout: Duration) -> Result<Option<TimedFrame>, SourceError> {
        let deadline = Instant::now() + timeout;
        let mut s = self.bus.lock();
        loop {
            match s.queues[self.index].pop_front() {
                Some(Item::Frame(f)) => {
                    self.stats.frames += 1;
                    return Ok(Some(f));
                }
                Some(Item::Error(e)) => return Err(e),
                None if s.closed => return Err(SourceError::Ended),
                None => {}
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(None);
            }
            s = self
                .bus
                .shared
                .ready
                .wait_timeout(s, deadline - now)
                .unwrap_or_else(|p| p.into_inner())
                .0;
        }
    }

    fn stats(&self) -> SourceStats {
        self.stats
    }
}

impl FrameSink for MemoryEndpoint {
    fn send(&mut self, frame: &Frame) -> Result<(), SinkError> {
        let mut s = self.bus.lock();
        let t_ns = s.now_ns;
        for (i, q) in s.queues.iter_mut().enumerate() {
            if i != self.index {
                q.push_back(Item::Frame(TimedFrame {
                    t_ns,
                    frame: *frame,
                }));
            }
        }
        self.bus.shared.ready.notify_all();
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::CanId;

    #[test]
    fn endpoints_receive_what_others_send_with_bus_time() {
        let bus = MemoryBus::new();
        let mut a = bus.endpoint();
        let mut b = bus.endpoint();
        bus.set_now_ns(42);
        let f = Frame::new(CanId::standard(0x123).unwrap(), &[1, 2]).unwrap();
        a.send(&f).unwrap();
        assert_eq!(
            b.recv(Duration::ZERO).unwrap(),
            Some(TimedFrame { t_ns: 42, frame: f })
        );
        assert_eq!(
            a.recv(Duration::ZERO).unwrap(),
            None,
            "no loopback to the sender"
        );
        assert_eq!(b.stats().frames, 1);
    }

    #[test]
    fn injected_errors_and_close_are_delivered_in_order() {
        let bus = MemoryBus::new();
        let mut a = bus.endpoint();
        let f = TimedFrame {
            t_ns: 7,
            frame: Frame::new(CanId::standard(1).unwrap(), &[]).unwrap(),
        };
        bus.inject(f);
        bus.inject_error(
            &a,
            SourceError::BusOff {
                iface: "mem".into(),
            },
        );
        bus.close();
        assert_eq!(a.recv(Duration::ZERO).unwrap(), Some(f));
        assert!(matches!(
            a.recv(Duration::ZERO),
            Err(SourceError::BusOff { .. })
        ));
        assert!(matches!(a.recv(Duration::ZERO), Err(SourceError::Ended)));
    }

    #[test]
    fn recv_waits_for_a_frame_from_another_thread() {
        let bus = MemoryBus::new();
        let mut a = bus.endpoint();
        let mut b = bus.endpoint();
        let t = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(20));
            b.send(&Frame::new(CanId::standard(5).unwrap(), &[9]).unwrap())
                .unwrap();
        });
        let got = a.recv(Duration::from_secs(10)).unwrap().unwrap();
        assert_eq!(got.frame.data(), &[9]);
        t.join().unwrap();
        assert_eq!(a.recv(Duration::from_millis(1)).unwrap(), None);
    }
}
