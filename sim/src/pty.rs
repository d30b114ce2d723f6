//! The simulation behind a pseudo-terminal, in real time: the host opens its path like a USB
//! adapter's (`/dev/pts/N` instead of `/dev/ttyUSB0`) and talks to the servos over a real tty.
//!
//! A pty moves bytes instantly, so the wire's timing is added here: an answer leaves after the
//! request's bytes would have crossed the wire at the configured baud rate (10 bits a byte:
//! start, 8 data, stop), plus the servos' Return Delay Times, plus the answer's own bytes. The
//! physics runs on the wall clock between packets.

use std::io;
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use firmware_shared::dynamixel::{Parser, wire_time_s};
use serial2::SerialPort;

use crate::bus::{PACKET_CAPACITY, VirtualBus};
use crate::world::{SimError, Simulation};

/// How long the device thread waits for bytes before it steps the physics on its own.
const POLL: Duration = Duration::from_millis(2);
/// The last stretch of a wait is spun rather than slept, for sub-millisecond timing.
const SPIN: Duration = Duration::from_micros(300);

/// A [`Simulation`] served on a pseudo-terminal by a background thread, until dropped.
pub struct PtyServos {
    path: PathBuf,
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
    // Held open so that the tty stays up while the host closes and reopens it.
    _device_side: SerialPort,
}

struct Shared {
    sim: Mutex<Simulation>,
    received: Mutex<Vec<u8>>,
    stop: AtomicBool,
    failure: Mutex<Option<SimError>>,
}

fn lock<T>(mutex: &Mutex<T>) -> MutexGuard<'_, T> {
    // A panic in the device thread leaves plain data behind; keep serving it.
    mutex.lock().unwrap_or_else(PoisonError::into_inner)
}

impl PtyServos {
    /// Serves servos without a robot (each on a free shaft) with no wire timing.
    pub fn spawn(bus: VirtualBus) -> io::Result<Self> {
        Self::serve(Simulation::servos_only(bus), None)
    }

    /// Serves `sim` with the wire timing of `baud` (bit/s; `None`: answers at once).
    pub fn serve(sim: Simulation, baud: Option<u32>) -> io::Result<Self> {
        let (controller, device_side) = SerialPort::pair()?;
        let path = std::fs::read_link(format!("/proc/self/fd/{}", device_side.as_raw_fd()))?;
        let shared = Arc::new(Shared {
            sim: Mutex::new(sim),
            received: Mutex::new(Vec::new()),
            stop: AtomicBool::new(false),
            failure: Mutex::new(None),
        });
        let thread = {
            let shared = shared.clone();
            std::thread::Builder::new()
                .name("virtual-servos".into())
                .spawn(move || serve(controller, &shared, baud))?
        };
        Ok(Self {
            path,
            shared,
            thread: Some(thread),
            _device_side: device_side,
        })
    }

    /// The tty to open, e.g. `/dev/pts/3`.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Runs `f` on the servos (to inject faults or look at their tables).
    pub fn with_bus<R>(&self, f: impl FnOnce(&mut VirtualBus) -> R) -> R {
        f(lock(&self.shared.sim).bus_mut())
    }

    /// Runs `f` on the whole simulation.
    pub fn with_simulation<R>(&self, f: impl FnOnce(&mut Simulation) -> R) -> R {
        f(&mut lock(&self.shared.sim))
    }

    /// Whether the device thread still serves (not after a closed port or a physics failure).
    pub fn is_serving(&self) -> bool {
        self.thread.as_ref().is_some_and(|t| !t.is_finished())
    }

    /// Why the physics stopped, if it did.
    pub fn failure(&self) -> Option<SimError> {
        lock(&self.shared.failure).clone()
    }

    /// Every byte the host has sent so far, in order.
    pub fn received(&self) -> Vec<u8> {
        lock(&self.shared.received).clone()
    }

    /// Forgets the bytes received so far.
    pub fn clear_received(&self) {
        lock(&self.shared.received).clear();
    }
}

impl Drop for PtyServos {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// Sleeps, then spins, until `deadline`.
fn wait_until(deadline: Instant) {
    loop {
        let now = Instant::now();
        if now >= deadline {
            return;
        }
        let left = deadline - now;
        if left > SPIN {
            std::thread::sleep(left - SPIN);
        } else {
            std::hint::spin_loop();
        }
    }
}

fn serve(mut port: SerialPort, shared: &Shared, baud: Option<u32>) {
    let mut parser = Parser::<PACKET_CAPACITY>::new();
    let mut buf = [0u8; 512];
    let mut wire = Vec::new();
    let start = Instant::now();
    // Simulated time follows the wall clock from the start.
    let catch_up = |sim: &mut Simulation| -> Result<(), SimError> {
        let behind = start.elapsed().as_secs_f64() - sim.time_s();
        sim.advance(behind)
    };
    let wire_s = |bytes: usize| {
        Duration::from_secs_f64(baud.map_or(0.0, |b| f64::from(wire_time_s(bytes, b))))
    };
    // The answer on its way (its bytes, and when its last byte has crossed the wire). The
    // port is read meanwhile: an instruction that comes first is heard by every servo, and
    // the answers not yet sent are lost, as on a half-duplex bus where a late servo does not
    // hold the wire while it waits (queuing them instead let a busy bus fall further and
    // further behind, until the host's writes blocked on the full pseudo-terminal).
    let mut pending: Option<(Instant, Vec<u8>)> = None;
    // When the wire is free of the host's requests and the servos' answers.
    let mut wire_free = Instant::now();
    while !shared.stop.load(Ordering::Relaxed) {
        if let Some((due, _)) = &pending {
            let left = due.saturating_duration_since(Instant::now());
            // serial2 waits whole milliseconds: the last of the wait is slept and spun.
            if left < Duration::from_millis(2) {
                wait_until(*due);
                if let Some((_, answer)) = pending.take() {
                    let _ = port.write_all(&answer);
                }
            }
        }
        let wait = pending.as_ref().map_or(POLL, |(due, _)| {
            due.saturating_duration_since(Instant::now())
                .saturating_sub(Duration::from_millis(1))
                .min(POLL)
        });
        let _ = port.set_read_timeout(wait);
        let n = match port.read(&mut buf) {
            Ok(n) => n,
            Err(e)
                if e.kind() == io::ErrorKind::TimedOut || e.kind() == io::ErrorKind::WouldBlock =>
            {
                0
            }
            // The host side closed: wait for it to reopen.
            Err(_) => {
                std::thread::sleep(POLL);
                0
            }
        };
        let arrived = Instant::now();
        lock(&shared.received).extend_from_slice(&buf[..n]);
        let mut failed = None;
        let mut closed = false;
        parser.feed(&buf[..n], |result| {
            let Ok(packet) = result else { return };
            if packet.is_status() || failed.is_some() || closed {
                return;
            }
            match pending.take() {
                // Sent before this request came, however late this thread saw it.
                Some((due, answer)) if due <= arrived => {
                    let _ = port.write_all(&answer);
                }
                // Cut off: the wire is the host's.
                Some(_) => wire_free = arrived,
                None => {}
            }
            let mut sim = lock(&shared.sim);
            if let Err(e) = catch_up(&mut sim) {
                failed = Some(e);
                return;
            }
            closed = sim.port_closed();
            if closed {
                return;
            }
            wire.clear();
            let reply = sim.bus_mut().handle(&packet, &mut wire);
            drop(sim);
            if baud.is_none() {
                let _ = port.write_all(&wire);
                return;
            }
            // The request as sent (header, ID, length, instruction, parameters, CRC; byte
            // stuffing ignored) once the wire is free, the servos' delays, the answers' bytes.
            let sent = arrived.max(wire_free) + wire_s(10 + packet.params.len());
            wire_free = sent;
            if !wire.is_empty() {
                wire_free += Duration::from_secs_f64(reply.delay_us * 1e-6) + wire_s(wire.len());
                pending = Some((wire_free, std::mem::take(&mut wire)));
            }
        });
        let mut sim = lock(&shared.sim);
        let result = match failed {
            Some(e) => Err(e),
            None => catch_up(&mut sim),
        };
        if let Err(e) = result {
            *lock(&shared.failure) = Some(e);
            return;
        }
        if closed || sim.port_closed() {
            // Dropping the controller side hangs the tty up for the host.
            return;
        }
    }
}
