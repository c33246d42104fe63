//! osif wire types (being written).
