//! Who controls the instrument: at most one client at a time.
//!
//! An operator (a client that presented the token) becomes the controller
//! when nobody controls; any other operator takes control over explicitly
//! with `take_control`. When the controller disconnects, nobody controls
//! (a running scan goes on: the bridge owns it).

use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

#[derive(Debug, Default)]
pub struct Control {
    next_id: AtomicU64,
    controller: Mutex<Option<u64>>,
}

impl Control {
    /// A new client id (1, 2, …).
    pub fn new_client(&self) -> u64 {
        self.next_id.fetch_add(1, Ordering::Relaxed) + 1
    }

    pub fn controller(&self) -> Option<u64> {
        self.controller.lock().map(|c| *c).unwrap_or(None)
    }

    /// Makes `client` the controller if nobody is; returns the controller
    /// and whether it changed.
    pub fn claim_if_free(&self, client: u64) -> (Option<u64>, bool) {
        match self.controller.lock() {
            Ok(mut c) if c.is_none() => {
                *c = Some(client);
                (*c, true)
            }
            Ok(c) => (*c, false),
            Err(_) => (None, false),
        }
    }

    /// Makes `client` the controller; true when it changed.
    pub fn take(&self, client: u64) -> bool {
        match self.controller.lock() {
            Ok(mut c) => c.replace(client) != Some(client),
            Err(_) => false,
        }
    }

    /// Releases control if `client` holds it; true when it did.
    pub fn release(&self, client: u64) -> bool {
        match self.controller.lock() {
            Ok(mut c) if *c == Some(client) => {
                *c = None;
                true
            }
            _ => false,
        }
    }

    pub fn is_controller(&self, client: u64) -> bool {
        self.controller() == Some(client)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_controller_taken_over_explicitly() {
        let c = Control::default();
        let (a, b) = (c.new_client(), c.new_client());
        assert_ne!(a, b);
        assert_eq!(c.claim_if_free(a), (Some(a), true));
        assert_eq!(c.claim_if_free(b), (Some(a), false));
        assert!(c.take(b));
        assert!(c.is_controller(b) && !c.is_controller(a));
        assert!(!c.release(a));
        assert!(c.release(b));
        assert_eq!(c.controller(), None);
    }
}
