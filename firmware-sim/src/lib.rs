//! telestab-sim
