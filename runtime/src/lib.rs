//! # harrier-runtime
