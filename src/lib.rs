//! Root package: holds the over-the-bus integration tests in `tests/`.
