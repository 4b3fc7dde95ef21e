//! Shared helpers for the cross-crate tests live in terrain_replay.
