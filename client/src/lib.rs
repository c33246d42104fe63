//! The osif client library (being written).
