//! The particle filter.
