//! Readers and writers (placeholder until the io work lands).
