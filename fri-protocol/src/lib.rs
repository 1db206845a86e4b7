//! FRI 1.x datagrams (placeholder, being written).
