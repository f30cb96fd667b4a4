//! harrier probe.
