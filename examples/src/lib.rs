//! Holder crate for the numbered examples; see examples/README.md.
