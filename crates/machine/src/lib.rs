//! telestab-machine
