//! telestab: the daemon and command line.
