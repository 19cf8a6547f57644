//! telestab-trace
